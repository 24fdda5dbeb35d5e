# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Tests of model files: round trip and every failure mode."""

from __future__ import annotations

import json
from pathlib import Path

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


# --------------------------------------------------- model files that are consistent but wrong
def _tampered(tmp_path, source, name, change):
    """A copy of the models in ``source`` with ``change(arrays, manifest)`` applied to
    ``name``'s files, re-saved (so the checksum and the array table agree: only the content is
    wrong)."""
    import shutil

    from ihpe_ros.model_io import load_model

    folder = tmp_path / 'models'
    shutil.copytree(source, folder)
    arrays, manifest = load_model(folder, name=name)
    arrays = {k: np.array(v) for k, v in arrays.items()}
    change(arrays, manifest)
    for stale in (folder / f'{name}.npz', folder / f'{name}.json'):
        stale.unlink()
    save_model(folder, arrays, manifest, name=name)
    return folder


def _set(key, value):
    def change(arrays, manifest):
        arrays[key] = np.full_like(arrays[key], value)
    return change


@pytest.mark.parametrize('name, change, message', [
    ('cascade', _set('palm0_values', np.nan), 'values must be finite'),
    ('cascade', _set('finger0_values', np.inf), 'values must be finite'),
    ('cascade', _set('mean_palm', np.nan), 'mean_palm and mean_fingers must be finite'),
    ('cascade', _set('palm0_threshold', np.nan), 'thresholds must be numbers'),
    ('cascade', _set('palm0_offsets', np.nan), 'offsets must be finite'),
    ('cascade', _set('palm0_joint', -1), 'joint outside the layout'),
    ('cascade', _set('finger0_tree_group', 0), 'expected 5 of'),
    ('voting', _set('forest_values', np.nan), 'values must be finite'),
    ('voting', lambda a, m: m.update(joint_layout='icvl'), "joint_layout is 'icvl'"),
])
def test_a_model_file_with_wrong_content_is_refused_at_load(tmp_path, tiny_models_dir, name,
                                                            change, message):
    # Such files used to load and then give NaN or silently other poses on every frame.
    from ihpe_ros.errors import ModelFileError
    from ihpe_ros.tracker import HandTracker

    folder = _tampered(tmp_path, tiny_models_dir, name, change)
    with pytest.raises(ModelFileError, match=message) as caught:
        HandTracker(folder)
    assert str(folder) in str(caught.value) or name in str(caught.value)


SHIPPED = Path(__file__).resolve().parents[1] / 'models'


@pytest.mark.parametrize('name, change, message', [
    ('finger_verifier', lambda a, m: m.update(joint_layout='icvl'), "joint_layout is 'icvl'"),
    ('finger_verifier', _set('forest_values', np.nan), 'values must be finite'),
    ('finger_namer', _set('coef', np.nan), 'must be finite'),
    ('finger_namer', lambda a, m: m.update(joint_layout='nyu'), "joint_layout is 'nyu'"),
])
def test_a_verifier_or_namer_with_wrong_content_is_refused(tmp_path, name, change, message):
    from ihpe_ros.errors import ModelFileError
    from ihpe_ros.finger_namer import FingerNamer
    from ihpe_ros.finger_verifier import FingerVerifier

    folder = _tampered(tmp_path, SHIPPED, name, change)
    loader = FingerVerifier if name == 'finger_verifier' else FingerNamer
    with pytest.raises(ModelFileError, match=message):
        loader.load(folder)


def test_a_cascade_of_another_layout_or_half_a_model_is_refused(tmp_path, tiny_models_dir):
    import shutil

    from ihpe_ros.errors import ModelFileError
    from ihpe_ros.tracker import HandTracker

    folder = tmp_path / 'partial'
    shutil.copytree(tiny_models_dir, folder)
    shutil.copy(SHIPPED / 'finger_namer.npz', folder)  # a partial copy: the manifest missing
    with pytest.raises(ModelFileError, match='finger_namer.json'):
        HandTracker(folder)

    class IcvlCascade:
        layout_ = type('Layout', (), {'name': 'icvl'})()

    with pytest.raises(ModelFileError, match="gives 'icvl' joints"):
        HandTracker(tiny_models_dir, cascade=IcvlCascade())
    # A cascade trained on another layout (ICVL's 16 joints) found "no finite estimate" on
    # every frame; now it is refused when the tracker is made.

    class IcvlCascade:
        layout_ = type('Layout', (), {'name': 'icvl'})()

    with pytest.raises(ModelFileError, match="gives 'icvl' joints"):
        HandTracker(tiny_models_dir, cascade=IcvlCascade())
