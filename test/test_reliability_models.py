# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Corrupt, truncated, wrong-version and tampered model files: a ModelFileError naming the file.

Nothing may be loaded with pickle: ``pickle.load``/``pickle.loads`` are made to fail for the
whole module, and an ``.npz`` holding an object array (which only pickle can read) is refused.
"""

from __future__ import annotations

import hashlib
import json
import pickle
import shutil

import numpy as np
import pytest

from ihpe_ros.cascade import CascadedHandRegressor
from ihpe_ros.errors import ModelFileError
from ihpe_ros.tracker import HandTracker
from ihpe_ros.voting import VotingForest

NAMES = ('cascade', 'voting')


@pytest.fixture(autouse=True)
def no_pickle(monkeypatch):
    """Any use of pickle while loading models fails the test."""
    def refuse(*args, **kwargs):
        raise AssertionError('pickle must not be used to load models')

    monkeypatch.setattr(pickle, 'load', refuse)
    monkeypatch.setattr(pickle, 'loads', refuse)
    real_load = np.load

    def checked_load(*args, **kwargs):
        assert kwargs.get('allow_pickle', False) is False, 'np.load with allow_pickle'
        return real_load(*args, **kwargs)

    monkeypatch.setattr(np, 'load', checked_load)


@pytest.fixture
def models(tmp_path, tiny_models_dir):
    folder = tmp_path / 'models'
    shutil.copytree(tiny_models_dir, folder)
    return folder


def load_all(folder):
    return HandTracker(folder)


def _reseal(json_path, npz_path):
    """Make the manifest's checksum match the (changed) npz, to reach the archive checks."""
    manifest = json.loads(json_path.read_text())
    manifest['npz_sha256'] = hashlib.sha256(npz_path.read_bytes()).hexdigest()
    json_path.write_text(json.dumps(manifest))


def test_intact_models_load_without_pickle(models):
    tracker = load_all(models)
    assert tracker.cascade is not None and tracker.voting is not None


@pytest.mark.parametrize('name', NAMES)
def test_tampered_forest_caught_by_checksum(models, name):
    npz = models / f'{name}.npz'
    data = bytearray(npz.read_bytes())
    data[len(data) // 2] ^= 0x40
    npz.write_bytes(bytes(data))
    with pytest.raises(ModelFileError, match=rf'{name}\.npz.*sha256.*corrupt'):
        load_all(models)


@pytest.mark.parametrize('name', NAMES)
@pytest.mark.parametrize('keep', [0.0, 0.1, 0.5, 0.99])
def test_truncated_npz(models, name, keep):
    npz = models / f'{name}.npz'
    data = npz.read_bytes()
    npz.write_bytes(data[:int(len(data) * keep)])
    with pytest.raises(ModelFileError, match=rf'{name}\.npz.*sha256'):
        load_all(models)
    _reseal(models / f'{name}.json', npz)  # a consistent manifest: the archive itself is bad
    with pytest.raises(ModelFileError, match=rf'{name}\.npz'):
        load_all(models)


@pytest.mark.parametrize('name', NAMES)
def test_corrupt_npz_with_matching_checksum(models, name):
    npz = models / f'{name}.npz'
    rng = np.random.default_rng(0)
    npz.write_bytes(b'PK\x03\x04' + rng.integers(0, 256, 5000, dtype=np.uint8).tobytes())
    _reseal(models / f'{name}.json', npz)
    with pytest.raises(ModelFileError, match=rf'{name}\.npz.*cannot be read'):
        load_all(models)


@pytest.mark.parametrize('name', NAMES)
def test_object_array_is_refused_not_unpickled(models, name):
    """An npz whose array needs pickle (object dtype) must be refused, never unpickled."""
    npz = models / f'{name}.npz'
    with np.load(npz) as archive:
        arrays = {k: archive[k] for k in archive.files}
    key = sorted(arrays)[0]
    arrays[key] = np.array([{'evil': 1}, None], dtype=object)
    np.savez(npz, **arrays)  # writes a pickled array (savez allows it)
    _reseal(models / f'{name}.json', npz)
    with pytest.raises(ModelFileError, match=rf'{name}\.npz'):
        load_all(models)


@pytest.mark.parametrize('name', NAMES)
def test_a_bare_npy_array_in_place_of_the_archive(models, name):
    """np.load reads a .npy file as one array: refused with the file named, not an
    AttributeError."""
    npz = models / f'{name}.npz'
    with open(npz, 'wb') as fh:
        np.save(fh, np.arange(12, dtype=np.float32))
    _reseal(models / f'{name}.json', npz)
    with pytest.raises(ModelFileError, match=rf'{name}\.npz.*single \.npy array'):
        load_all(models)


@pytest.mark.parametrize('name', NAMES)
@pytest.mark.parametrize('table', [[1, 2], None, 3, {'roots': [1]}, {'roots': None},
                                   {'shape': 5}, {'shape': None}, {'shape': [3.5]},
                                   {'shape': True}, {'shape': [True]}, {'dtype': 7}])
def test_a_malformed_array_table_in_the_manifest(models, name, table):
    path = models / f'{name}.json'
    manifest = json.loads(path.read_text())
    if isinstance(table, dict) and set(table) & {'shape', 'dtype'}:
        # One entry of an otherwise good table spoilt.
        key = sorted(manifest['arrays'])[0]
        manifest['arrays'][key] = {**manifest['arrays'][key], **table}
    else:
        manifest['arrays'] = table
    path.write_text(json.dumps(manifest))
    with pytest.raises(ModelFileError, match=rf'{name}\.npz.*malformed array table'):
        load_all(models)


@pytest.mark.parametrize('name', NAMES)
@pytest.mark.parametrize('version', [0, 2, '1', None, 99])
def test_wrong_format_version(models, name, version):
    path = models / f'{name}.json'
    manifest = json.loads(path.read_text())
    manifest['format_version'] = version
    path.write_text(json.dumps(manifest))
    with pytest.raises(ModelFileError, match=rf'{name}\.json.*format_version'):
        load_all(models)


@pytest.mark.parametrize('name', NAMES)
@pytest.mark.parametrize('text', ['', '{', 'null', '[1, 2]', '\xff\xfe', '{"format_version": 1}'])
def test_corrupt_manifest(models, name, text):
    path = models / f'{name}.json'
    path.write_bytes(text.encode('latin-1'))
    with pytest.raises(ModelFileError, match=rf'{name}\.(json|npz)'):
        load_all(models)


@pytest.mark.parametrize('name', NAMES)
@pytest.mark.parametrize('suffix', ['npz', 'json'])
def test_missing_file(models, name, suffix):
    (models / f'{name}.{suffix}').unlink()
    with pytest.raises(ModelFileError, match=rf'{name}\.{suffix}.*does not exist'):
        load_all(models)


def test_swapped_models_wrong_kind(models):
    for suffix in ('npz', 'json'):
        (models / f'cascade.{suffix}').rename(models / f'tmp.{suffix}')
        (models / f'voting.{suffix}').rename(models / f'cascade.{suffix}')
        (models / f'tmp.{suffix}').rename(models / f'voting.{suffix}')
    with pytest.raises(ModelFileError, match='kind'):
        CascadedHandRegressor.load(models)
    with pytest.raises(ModelFileError, match='kind'):
        VotingForest.load(models)


@pytest.mark.parametrize('name', NAMES)
def test_array_shape_changed_in_manifest(models, name):
    path = models / f'{name}.json'
    manifest = json.loads(path.read_text())
    key = sorted(manifest['arrays'])[0]
    manifest['arrays'][key]['shape'] = [7, 7, 7]
    path.write_text(json.dumps(manifest))
    with pytest.raises(ModelFileError, match=rf'{name}\.npz.*manifest'):
        load_all(models)


@pytest.mark.parametrize('name', ['cascade', 'voting'])
def test_array_removed_and_resealed(models, name):
    """A consistent manifest + archive that lacks an array the model needs."""
    npz = models / f'{name}.npz'
    path = models / f'{name}.json'
    with np.load(npz) as archive:
        arrays = {k: archive[k] for k in archive.files}
    key = sorted(arrays)[-1]
    del arrays[key]
    np.savez_compressed(npz, **arrays)
    manifest = json.loads(path.read_text())
    del manifest['arrays'][key]
    path.write_text(json.dumps(manifest))
    _reseal(path, npz)
    with pytest.raises(ModelFileError, match=rf'{name}'):
        load_all(models)


def test_model_dir_is_a_file_or_missing(tmp_path):
    # The message names the folder the user gave (not a file inside it) and the way out.
    with pytest.raises(ModelFileError, match=r"model folder '.*nope' does not exist.*shipped"):
        HandTracker(tmp_path / 'nope')
    (tmp_path / 'file').write_text('x')
    with pytest.raises(ModelFileError, match='is not a folder'):
        HandTracker(tmp_path / 'file')


def _edit_manifest(path, edit):
    manifest = json.loads(path.read_text())
    edit(manifest)
    path.write_text(json.dumps(manifest))


def _set(keys, value):
    def edit(manifest):
        node = manifest
        for key in keys[:-1]:
            node = node[key]
        node[keys[-1]] = value
    return edit


@pytest.mark.parametrize('keys, value', [
    (('mean_palm_length_mm',), float('nan')),      # (json writes NaN; Python reads it back)
    (('mean_palm_length_mm',), 0.0),
    (('params', 'n_palm_stages'), 1),              # the file holds 3 palm stages
    (('params', 'n_palm_stages'), 0),
    (('params', 'n_finger_stages'), 0),
    (('params', 'n_finger_stages'), 7),
    (('params', 'n_palm_stages'), 2.5),
    (('params', 'init_scale'), -1.0),
    (('params',), None),
])
def test_cascade_manifest_values_that_do_not_fit_its_arrays(models, keys, value):
    """A hand-edited manifest (its sha256 covers the archive only) is refused at load, not
    loaded to give other poses or to fail on every frame."""
    _edit_manifest(models / 'cascade.json', _set(keys, value))
    with pytest.raises(ModelFileError, match='cascade'):
        CascadedHandRegressor.load(models)


@pytest.mark.parametrize('keys, value', [(('params',), None), (('training',), None),
                                         (('training',), [1, 2])])
def test_voting_manifest_with_null_sections(models, keys, value):
    _edit_manifest(models / 'voting.json', _set(keys, value))
    with pytest.raises(ModelFileError, match='voting'):
        VotingForest.load(models)


@pytest.mark.parametrize('name', NAMES)
def test_an_archive_member_that_is_not_a_npy_array(models, name):
    import zipfile

    npz, path = models / f'{name}.npz', models / f'{name}.json'
    with zipfile.ZipFile(npz, 'a') as archive:
        archive.writestr('notes.txt', b'not an array')
    _edit_manifest(path, lambda m: m['arrays'].update(notes={'shape': [], 'dtype': '<f4'}))
    _reseal(path, npz)
    with pytest.raises(ModelFileError, match=r"member 'notes.txt' is not a \.npy array"):
        load_all(models)


@pytest.fixture
def shipped_verifier(tmp_path):
    from ihpe_ros.resources import models_dir

    folder = tmp_path / 'verifier'
    folder.mkdir()
    for suffix in ('npz', 'json'):
        shutil.copy(models_dir() / f'finger_verifier.{suffix}', folder)
    return folder


@pytest.mark.parametrize('keys, value', [
    (('threshold',), -1.0), (('threshold',), float('inf')), (('threshold',), float('nan')),
    (('match_mm',), 0.0), (('candidate_params',), None),
    (('candidate_params', 'curvature_step_mm'), float('nan')),
    (('candidate_params', 'bridge_gap_px'), 2.5),
    (('candidate_params', 'segment_fractions'), [1.0]),
    (('candidate_params', 'depth_window_px'), 10**9),
])
def test_finger_verifier_manifest_values(shipped_verifier, keys, value):
    from ihpe_ros.finger_verifier import FingerVerifier

    FingerVerifier.load(shipped_verifier)           # intact: loads
    _edit_manifest(shipped_verifier / 'finger_verifier.json', _set(keys, value))
    with pytest.raises(ModelFileError, match='finger verifier'):
        FingerVerifier.load(shipped_verifier)
