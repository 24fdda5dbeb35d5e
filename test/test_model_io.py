# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Tests of model files: round trip and every failure mode."""

from __future__ import annotations

import json

import numpy as np
import pytest
from numpy.testing import assert_array_equal

from ihpe_ros.errors import ModelFileError
from ihpe_ros.model_io import FORMAT_VERSION, load_model, model_paths, save_model


def _save(tmp_path):
    arrays = {'a': np.arange(6, dtype=np.int32).reshape(2, 3),
              'b': np.linspace(0, 1, 5, dtype=np.float16)}
    npz, js = save_model(tmp_path, arrays, {'kind': 'test', 'layout': 'msra',
                                            'metrics': {'mean_mm': np.float32(12.5)}},
                         name='m')
    return arrays, npz, js


def test_roundtrip_and_manifest(tmp_path):
    arrays, npz, js = _save(tmp_path)
    assert npz == tmp_path / 'm.npz' and js == tmp_path / 'm.json'
    loaded, manifest = load_model(tmp_path, kind='test', name='m',
                                  expected={'a': ((2, None), 'i'), 'b': (None, 'f')})
    for key in arrays:
        assert_array_equal(loaded[key], arrays[key])
        assert loaded[key].dtype == arrays[key].dtype
    assert manifest['format_version'] == FORMAT_VERSION
    assert manifest['metrics']['mean_mm'] == 12.5
    assert manifest['arrays']['a'] == {'shape': [2, 3], 'dtype': '<i4'}
    assert 'numpy' in manifest['library_versions']
    # Same model by any of its paths.
    for path in (tmp_path / 'm', npz, js):
        assert set(load_model(path)[0]) == {'a', 'b'}
    assert model_paths(tmp_path / 'x.npz') == (tmp_path / 'x.npz', tmp_path / 'x.json')


def test_missing_file(tmp_path):
    _, npz, js = _save(tmp_path)
    npz.unlink()
    with pytest.raises(ModelFileError, match=r'm\.npz.*does not exist'):
        load_model(tmp_path / 'm')
    with pytest.raises(ModelFileError, match='does not exist'):
        load_model(tmp_path / 'other')


def test_truncated_or_corrupt_archive(tmp_path):
    _, npz, js = _save(tmp_path)
    data = npz.read_bytes()
    npz.write_bytes(data[:len(data) // 2])
    manifest = json.loads(js.read_text())
    with pytest.raises(ModelFileError, match='sha256'):
        load_model(tmp_path / 'm')
    # Even with a matching checksum, a truncated zip is a clear error.
    import hashlib
    manifest['npz_sha256'] = hashlib.sha256(npz.read_bytes()).hexdigest()
    js.write_text(json.dumps(manifest))
    with pytest.raises(ModelFileError, match=r'cannot be read as an \.npz'):
        load_model(tmp_path / 'm')


def test_wrong_version_and_kind(tmp_path):
    _, npz, js = _save(tmp_path)
    with pytest.raises(ModelFileError, match="kind 'test', expected 'cascade'"):
        load_model(tmp_path / 'm', kind='cascade')
    manifest = json.loads(js.read_text())
    manifest['format_version'] = 99
    js.write_text(json.dumps(manifest))
    with pytest.raises(ModelFileError, match='format_version 99'):
        load_model(tmp_path / 'm')


def test_bad_json(tmp_path):
    _, npz, js = _save(tmp_path)
    js.write_text('{not json')
    with pytest.raises(ModelFileError, match='not valid JSON'):
        load_model(tmp_path / 'm')


def test_shape_and_dtype_mismatch(tmp_path):
    _, npz, js = _save(tmp_path)
    with pytest.raises(ModelFileError, match=r"array 'a'.*expected \(3, 3\)"):
        load_model(tmp_path / 'm', expected={'a': ((3, 3), None)})
    with pytest.raises(ModelFileError, match="array 'b'.*expected kind 'i'"):
        load_model(tmp_path / 'm', expected={'b': (None, 'i')})
    with pytest.raises(ModelFileError, match="lacks array 'c'"):
        load_model(tmp_path / 'm', expected={'c': (None, None)})
    # The number of dimensions counts, also where every given size matches or is free.
    with pytest.raises(ModelFileError, match=r"array 'a'.*expected \(2, 3, None\)"):
        load_model(tmp_path / 'm', expected={'a': ((2, 3, None), None)})
    with pytest.raises(ModelFileError, match=r"array 'a'.*expected \(None,\)"):
        load_model(tmp_path / 'm', expected={'a': ((None,), None)})
    arrays, _ = load_model(tmp_path / 'm', expected={'a': ((2, None), 'i'), 'b': ((5,), 'f')})
    assert arrays['a'].shape == (2, 3)
    manifest = json.loads(js.read_text())
    manifest['arrays']['a']['shape'] = [3, 2]
    js.write_text(json.dumps(manifest))
    with pytest.raises(ModelFileError, match="array 'a'.*manifest says"):
        load_model(tmp_path / 'm')


def test_array_set_mismatch(tmp_path):
    _, npz, js = _save(tmp_path)
    manifest = json.loads(js.read_text())
    del manifest['arrays']['b']
    js.write_text(json.dumps(manifest))
    with pytest.raises(ModelFileError, match='its manifest lists'):
        load_model(tmp_path / 'm')


def test_no_pickle_and_kind_required(tmp_path):
    with pytest.raises(ValueError, match='only numeric arrays'):
        save_model(tmp_path / 'x', {'o': np.array([{}], dtype=object)}, {'kind': 'k'})
    with pytest.raises(ValueError, match='kind'):
        save_model(tmp_path / 'x', {}, {})


def test_inconsistent_model_names_the_model_and_folder():
    from ihpe_ros.model_io import inconsistent_model

    for err in (KeyError('params'), TypeError('bad type'), ValueError('bad shape')):
        with pytest.raises(ModelFileError, match=r"voting model in '/m' is inconsistent"):
            with inconsistent_model('voting model', '/m'):
                raise err
    with pytest.raises(RuntimeError):          # anything else is not a file problem
        with inconsistent_model('voting model', '/m'):
            raise RuntimeError('bug')
