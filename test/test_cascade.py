# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Tests of the cascaded hierarchical regressor on small synthetic data."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from numpy.testing import assert_allclose

from ihpe_ros.camera import MSRA_INTRINSICS
from ihpe_ros.cascade import CascadedHandRegressor, segment_from_mask
from ihpe_ros.errors import ModelFileError
from ihpe_ros.frames import LabelledFrame
from ihpe_ros.joints import ICVL16, MSRA21, convert_joints

synth = pytest.importorskip('ihpe_ros.synth')

GESTURES = ('1', '5', 'Y', 'I', 'MP', 'TIP')
SMALL = dict(n_trees=3, max_depth=10, n_candidates=150, finger_candidates=100,
             max_features=40, n_init=2,
             segmentation='mask', update_folds=0, random_state=0)


def _frames(intrinsics=MSRA_INTRINSICS, subjects=('0', '1'), n=2, seed=0):
    return list(synth.generate_frames(list(subjects), n, seed, intrinsics=intrinsics,
                                      noise=False, gestures=GESTURES))


def _errors(model, frames):
    pred = model.predict_frames(frames, use_mask=True)
    truth = np.stack([f.joints_mm for f in frames])
    return np.linalg.norm(pred - truth, axis=-1)


@pytest.fixture(scope='module')
def trained():
    frames = _frames()
    return CascadedHandRegressor(**SMALL).fit(frames), frames


def test_fit_predict_improves_on_initial_pose(trained):
    model, frames = trained
    pred = model.predict(frames[0].depth_mm, frames[0].intrinsics,
                         segment=segment_from_mask(frames[0].depth_mm, frames[0].intrinsics,
                                                   frames[0].mask))
    assert pred.shape == (21, 3) and pred.dtype == np.float32 and np.isfinite(pred).all()
    errors = _errors(model, frames)
    # The initial pose: mean shapes at the mask centroid.
    init = CascadedHandRegressor(**dict(SMALL, n_palm_stages=0, n_finger_stages=0))
    init.fit(frames)
    assert errors.mean() < 0.7 * _errors(init, frames).mean()
    assert len(model.palm_stages_) == 3 and len(model.finger_stages_) == 3


@pytest.mark.parametrize('palm, fingers', [(0, 0), (1, 0), (0, 1), (2, 1)])
def test_any_stage_counts_fit_allows_save_and_load(trained, tmp_path, palm, fingers):
    # (The load checks that the manifest's counts name exactly the stages stored.)
    _, frames = trained
    model = CascadedHandRegressor(**dict(SMALL, n_palm_stages=palm, n_finger_stages=fingers))
    model.fit(frames[:6]).save(tmp_path)
    loaded = CascadedHandRegressor.load(tmp_path)
    assert (len(loaded.palm_stages_), len(loaded.finger_stages_)) == (palm, fingers)
    assert_allclose(loaded.predict_frames(frames[:2], use_mask=True),
                    model.predict_frames(frames[:2], use_mask=True), atol=1e-4)


def test_fit_is_reproducible(trained):
    model, frames = trained
    again = CascadedHandRegressor(**SMALL).fit(frames)
    assert_allclose(again.predict_frames(frames[:3], use_mask=True),
                    model.predict_frames(frames[:3], use_mask=True))


def test_save_load_roundtrip_and_corruption(trained, tmp_path):
    model, frames = trained
    npz, js = model.save(tmp_path / 'm', extra_manifest={'training_data': 'synthetic test'})
    loaded = CascadedHandRegressor.load(tmp_path / 'm')
    assert_allclose(loaded.predict_frames(frames[:4], use_mask=True),
                    model.predict_frames(frames[:4], use_mask=True), atol=1e-4)
    assert loaded.layout_ is MSRA21
    npz.write_bytes(npz.read_bytes()[:100])
    with pytest.raises(ModelFileError, match='sha256'):
        CascadedHandRegressor.load(tmp_path / 'm')
    with pytest.raises(ModelFileError, match='does not exist'):
        CascadedHandRegressor.load(tmp_path / 'nothing')


def test_other_camera_resolution_and_focal_length(trained):
    """The same hands seen at 640x480, f=483 (2x upsampled) give the same estimates."""
    model, frames = trained
    held_out = _frames(subjects=('8',), n=1, seed=3)
    big = []
    for f in held_out:
        depth = cv2.resize(f.depth_mm, None, fx=2, fy=2, interpolation=cv2.INTER_NEAREST)
        mask = cv2.resize(f.mask.view(np.uint8), None, fx=2, fy=2,
                          interpolation=cv2.INTER_NEAREST).astype(bool)
        big.append(LabelledFrame(depth, f.intrinsics.scaled(2.0), f.joints_mm, mask=mask))
    assert big[0].depth_mm.shape == (480, 640)
    small_pred = model.predict_frames(held_out, use_mask=True)
    big_pred = model.predict_frames(big, use_mask=True)
    diff = np.linalg.norm(small_pred - big_pred, axis=-1)
    e_small = _errors(model, held_out).mean()
    assert np.median(diff) < 3.0 and diff.mean() < 0.3 * e_small, (diff.mean(), e_small)


def test_icvl_layout():
    frames = []
    for f in _frames(n=1):
        j = convert_joints(f.joints_mm, MSRA21, ICVL16)
        j[0] = 0.5 * (f.joints_mm[0] + f.joints_mm[5])     # ICVL's palm centre
        frames.append(LabelledFrame(f.depth_mm, f.intrinsics, j.astype(np.float32), ICVL16,
                                    mask=f.mask))
    model = CascadedHandRegressor(**dict(SMALL, n_palm_stages=1, n_finger_stages=1))
    model.fit(frames)
    pred = model.predict_frames(frames[:2], use_mask=True)
    assert pred.shape == (2, 16, 3) and np.isfinite(pred).all()


def test_no_hand_gives_nan_and_unfitted_raises(trained):
    model, _ = trained
    empty = np.zeros((240, 320), np.uint16)
    seg = segment_from_mask(empty, MSRA_INTRINSICS, np.zeros((240, 320), bool))
    assert not seg.found
    assert np.isnan(model.predict(empty, MSRA_INTRINSICS, segment=seg)).all()
    with pytest.raises(RuntimeError, match='not fitted'):
        CascadedHandRegressor().predict(empty, MSRA_INTRINSICS, segment=seg)


@pytest.mark.parametrize('change, message', [
    ({'n_init': 0}, 'n_init must be an integer >= 1'),
    ({'n_init': True}, 'n_init must be an integer >= 1'),
    ({'update_folds': -1}, 'update_folds must be an integer >= 0'),
    ({'n_palm_stages': 1.5}, 'n_palm_stages must be an integer'),
    ({'finger_candidates': 0}, 'finger_candidates must be None or an integer >= 1'),
    ({'segmentation': 'gt'}, "segmentation must be 'auto'")])
def test_fit_names_a_setting_it_cannot_train_with(change, message):
    # Before the frames are touched (n_init=0 used to end in an IndexError after segmenting).
    with pytest.raises(ValueError, match=message):
        CascadedHandRegressor(**dict(SMALL, **change)).fit(iter(()))


def test_fit_rejects_too_few_frames():
    with pytest.raises(ValueError, match='at least 2'):
        CascadedHandRegressor(**SMALL).fit(_frames(subjects=('0',), n=1)[:1])


def _train_tiny_baseline(out, *data_args: str) -> dict:
    """``ihpe-ros train baseline --format synthetic DATA_ARGS``, tiny forests; the manifest."""
    import argparse
    import json

    from ihpe_ros.commands import train

    parser = argparse.ArgumentParser()
    train.add_arguments(parser)
    args = parser.parse_args(['baseline', '--format', 'synthetic', *data_args,
                              '--frames-per-gesture', '1', '--trees', '2', '--candidates', '60',
                              '--finger-candidates', '40', '--max-features', '20',
                              '--n-init', '1', '--max-depth', '6', '--out', str(out)])
    assert train.run(args) == 0
    return json.loads((out / 'cascade.json').read_text())


def test_train_command_synthetic(tmp_path, capsys):
    from ihpe_ros.commands import train

    assert train.parse_subjects('0-2,5') == ['0', '1', '2', '5']
    manifest = _train_tiny_baseline(tmp_path / 'model', '--subjects', '0', '--test-subject', '8',
                                    '--test-frames-per-gesture', '1')
    assert manifest['kind'] == 'cascade' and manifest['layout'] == 'msra'
    assert manifest['training_data']['subjects'] == ['0']
    assert manifest['held_out']['subject'] == '8'
    assert manifest['held_out']['metrics']['gt_mask']['mean_mm'] > 0
    assert 'held-out subject 8' in capsys.readouterr().out
    model = CascadedHandRegressor.load(tmp_path / 'model')
    assert model.n_trees == 2


def test_train_command_needs_data_for_real_formats(tmp_path):
    import argparse

    from ihpe_ros.commands import train
    from ihpe_ros.errors import IhpeError

    parser = argparse.ArgumentParser()
    train.add_arguments(parser)
    args = parser.parse_args(['baseline', '--format', 'msra', '--out', str(tmp_path)])
    with pytest.raises(IhpeError, match='--data DIR is required'):
        train.run(args)


def test_train_command_msra_leave_one_subject_out(tmp_path):
    import argparse
    import json

    from ihpe_ros.commands import train
    from ihpe_ros.datasets.msra import MsraWriter

    with MsraWriter(tmp_path / 'msra') as writer:
        for frame in synth.generate_frames(['0', '1', '2'], 1, 0, gestures=GESTURES):
            writer.write(frame)
    parser = argparse.ArgumentParser()
    train.add_arguments(parser)
    args = parser.parse_args(['baseline', '--format', 'msra', '--data', str(tmp_path / 'msra'),
                              '--subjects', '0-2', '--test-subject', '2', '--trees', '2',
                              '--candidates', '60', '--finger-candidates', '40',
                              '--max-features', '20', '--n-init', '1',
                              '--max-depth', '6', '--update-folds', '0',
                              '--out', str(tmp_path / 'model')])
    assert train.run(args) == 0
    manifest = json.loads((tmp_path / 'model' / 'cascade.json').read_text())
    assert manifest['training_data']['subjects'] == ['0', '1']
    assert manifest['training_data']['n_frames'] == 2 * len(GESTURES)
    held = manifest['held_out']['metrics']
    assert held['n_frames'] == len(GESTURES) and held['segmenter']['mean_mm'] > 0


def test_train_command_gestures(tmp_path):
    import argparse

    from ihpe_ros.commands import train
    from ihpe_ros.synth.poses import ALL_GESTURES

    assert train.parse_gestures('all') == ALL_GESTURES
    assert train.parse_gestures('msra') == synth.GESTURES
    assert train.parse_gestures('5,click') == ('5', 'click')
    with pytest.raises(argparse.ArgumentTypeError, match='unknown gestures'):
        train.parse_gestures('5,pinch')
    manifest = _train_tiny_baseline(tmp_path / 'model', '--subjects', '0,1',
                                    '--gestures', 'click,zoom,5')
    assert manifest['training_data']['gestures'] == ['click', 'zoom', '5']
    assert manifest['n_training_frames'] == 6



def test_start_perturbations_follow_the_training_scale(trained):
    model, _ = trained
    r, t, s = np.radians(model.init_rotation_deg), model.init_translation_mm, model.init_scale
    np.testing.assert_allclose(model.start_perturbations(9), [
        [0, 1, 0, 0], [r, 1, 0, 0], [-r, 1, 0, 0], [0, 1, t, 0], [0, 1, -t, 0],
        [0, 1, 0, t], [0, 1, 0, -t], [0, 1 + s, 0, 0], [0, 1 - s, 0, 0]])
    np.testing.assert_array_equal(model.start_perturbations(3), model.start_perturbations(9)[:3])
    for bad in (0, 10):
        with pytest.raises(ValueError, match='n_starts'):
            model.start_perturbations(bad)
    with pytest.raises(TypeError):
        model.start_perturbations(2.5)
    # Checked before the segment: also on a frame without a hand.
    empty = np.zeros((240, 320), np.uint16)
    no_hand = segment_from_mask(empty, MSRA_INTRINSICS, np.zeros((240, 320), bool))
    with pytest.raises(ValueError, match='n_starts'):
        model.predict(empty, MSRA_INTRINSICS, segment=no_hand, n_starts=0)


def test_initial_palms_are_perturbed_as_in_training(trained):
    """Without stages, each start's pose is its initial palm: rotated and scaled about the
    segment's centre, then shifted, as ``fit`` perturbs its initialisations."""
    import copy

    from ihpe_ros.cascade import _rotate

    model, frames = trained
    bare = copy.copy(model)
    bare.palm_stages_, bare.finger_stages_ = [], []
    frame = frames[0]
    seg = segment_from_mask(frame.depth_mm, frame.intrinsics, frame.mask)
    palm, _ = model._initial_palm(seg)
    center = np.asarray(seg.center_mm, np.float64)
    starts = model.start_perturbations(9)
    palms = bare._initial_palms(seg, starts)
    for (angle, scale, dx, dy), got in zip(starts, palms):
        want = center + scale * _rotate(palm - center, np.array(angle)) + [dx, dy, 0.0]
        assert_allclose(got, want, atol=1e-9)
    assert_allclose(palms[0], palm)
    pose = bare.predict(frame.depth_mm, frame.intrinsics, segment=seg, n_starts=9)
    assert_allclose(pose[model._palm_idx], np.median(palms, axis=0), atol=1e-4)


def test_starts_run_batched_as_alone_and_fuse_by_the_median(trained):
    """The batch of starts (features, forests and rotations) runs each start as it runs alone."""
    from ihpe_ros.cascade import _crop

    model, frames = trained
    for frame in frames[:4]:
        seg = segment_from_mask(frame.depth_mm, frame.intrinsics, frame.mask)
        image, intr = _crop(np.asarray(frame.depth_mm), seg.mask, frame.intrinsics, seg.bbox)
        starts = model.start_perturbations(5)
        batch = np.zeros((5, 21, 3))
        batch[:, model._palm_idx] = model._initial_palms(seg, starts)
        alone = batch.copy()
        model._run_stages(image, intr, batch)
        for k in range(5):
            one = alone[k:k + 1].copy()
            model._run_stages(image, intr, one)
            # One start takes the scalar path: the same cascade up to rounding.
            assert_allclose(batch[k], one[0], atol=1e-3)
        single = model.predict(frame.depth_mm, frame.intrinsics, segment=seg)
        assert_allclose(single, batch[0], atol=1e-3)
        several = model.predict(frame.depth_mm, frame.intrinsics, segment=seg, n_starts=5)
        assert several.dtype == np.float32
        assert_allclose(several, np.median(batch, axis=0), atol=1e-4)
        assert not np.allclose(several, single)

@pytest.mark.parametrize('kind', ['baseline', 'voting', 'fingers', 'names'])
@pytest.mark.parametrize('fmt, subject, message', [
    ('synthetic', '9', r'--test-subject: subject must be 0\.\.8'),
    ('msra', '3', r'--test-subject 3: .*P3 does not exist'),
    ('icvl', '1', '--test-subject is for synthetic and msra data|needs MSRA-layout joints'),
])
def test_train_command_refuses_an_unusable_test_subject_before_training(
        tmp_path, monkeypatch, kind, fmt, subject, message):
    # The held-out check runs after training (an hour for the shipped set): a subject it
    # cannot use must stop the command first, not at the end (ICVL would even score the
    # training frames as held out).
    import argparse

    from ihpe_ros.commands import train
    from ihpe_ros.errors import IhpeError

    (tmp_path / 'data' / 'P0').mkdir(parents=True)

    def no_frames(*args, **kwargs):
        raise AssertionError('training started')

    monkeypatch.setattr(train, '_frames', no_frames)
    parser = argparse.ArgumentParser()
    train.add_arguments(parser)
    args = parser.parse_args([kind, '--format', fmt, '--data', str(tmp_path / 'data'),
                              '--test-subject', subject, '--out', str(tmp_path / 'out')])
    with pytest.raises(IhpeError, match=message):
        train.run(args)


@pytest.mark.parametrize('subjects, test, expected', [
    ('0-2', 'P1', ['0', '2']), ('0-2', '1', ['0', '2']), ('P0,P1', 'p1', ['P0']),
    ('0-7', '8', [str(i) for i in range(8)]),
])
def test_the_held_out_subject_is_left_out_of_training_however_it_is_named(subjects, test,
                                                                          expected):
    # '--test-subject P8' with '--subjects 0-8' used to train on subject 8 too (strings compared).
    import argparse

    from ihpe_ros.commands import train

    args = argparse.Namespace(subjects=subjects, test_subject=test)
    assert train.training_subjects(args) == expected


def test_manifests_describe_the_training_data_and_the_command_as_run(tmp_path):
    # The command came from sys.argv (the host process's when called from Python, unquoted);
    # the baseline did not record how its frames were rendered, the voting forest no held-out
    # subject.
    import json

    from ihpe_ros.cli import main

    out = tmp_path / 'my models'
    argv = ['train', 'voting', '--subjects', '0', '--test-subject', '8', '--frames-per-gesture',
            '1', '--trees', '1', '--max-depth', '4', '--candidates', '20', '--max-features', '10',
            '--scene', '--out', str(out)]
    assert main(argv) == 0
    manifest = json.loads((out / 'voting.json').read_text())
    assert manifest['command'] == 'ihpe-ros ' + ' '.join(
        a if ' ' not in a else f"'{a}'" for a in argv)
    data = manifest['training_data']
    assert (data['scene'], data['cameras'], data['random_poses']) == (True, 'msra', 0.0)
    assert data['subjects'] == ['0'] and manifest['held_out']['subject'] == '8'
    base = _train_tiny_baseline(tmp_path / 'b', '--subjects', '0', '--scene')
    assert base['training_data']['scene'] is True and base['training_data']['cameras'] == 'msra'


def test_the_refinement_models_refuse_icvl_data_up_front(tmp_path):
    import argparse

    from ihpe_ros.commands import train
    from ihpe_ros.errors import IhpeError

    parser = argparse.ArgumentParser()
    train.add_arguments(parser)
    for kind in ('voting', 'fingers', 'names'):
        args = parser.parse_args([kind, '--format', 'icvl', '--data', str(tmp_path),
                                  '--out', str(tmp_path / 'o')])
        with pytest.raises(IhpeError, match='needs MSRA-layout joints'):
            train.run(args)
