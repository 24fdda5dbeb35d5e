# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""The whole tracker on synthetic frames, with tiny models trained by the session fixture."""

from __future__ import annotations

import numpy as np
import pytest

from ihpe_ros.camera import Intrinsics
from ihpe_ros.errors import ModelFileError
from ihpe_ros.tracker import HandTracker, TrackerConfig, clamp_to_frustum, depth_to_mm


@pytest.fixture(scope='module')
def tracker(tiny_models_dir):
    return HandTracker(tiny_models_dir)


def test_depth_to_mm_follows_rep_118():
    mm = depth_to_mm(np.array([[0, 500]], np.uint16))
    np.testing.assert_array_equal(mm, [[0.0, 500.0]])
    metres = depth_to_mm(np.array([[np.nan, 0.5, -1.0, np.inf]], np.float32))
    np.testing.assert_allclose(metres, [[0.0, 500.0, 0.0, 0.0]])
    with pytest.raises(ValueError, match='dtype'):
        depth_to_mm(np.zeros((2, 2), np.int32))


def test_clamp_to_frustum_keeps_joints_in_view():
    camera = Intrinsics(200.0, 200.0, 80.0, 60.0, 160, 120)
    joints = np.array([[0.0, 0.0, 300.0], [5000.0, 0.0, 300.0], [0.0, 0.0, -10.0]])
    out = clamp_to_frustum(joints, camera, 50.0, 2000.0)
    uvz = camera.project(out)
    assert np.all(uvz[:, 0] >= -0.5) and np.all(uvz[:, 0] <= 159.5)
    assert np.all(uvz[:, 2] >= 50.0)
    np.testing.assert_allclose(out[0], joints[0], atol=1e-4)


def test_clamp_to_frustum_puts_joints_behind_the_camera_on_the_near_plane():
    # A gross estimate at z <= 0 is projected as if on the near plane: finite, in the image.
    camera = Intrinsics(200.0, 200.0, 80.0, 60.0, 160, 120)
    joints = np.array([[10.0, -5.0, 0.0], [0.0, 0.0, 0.0], [-51.8, 211.1, -175.3]])
    out = clamp_to_frustum(joints, camera, 50.0, 2000.0)
    assert np.all(np.isfinite(out)) and np.all(out[:, 2] == 50.0)
    # The first: the pixel it has at 50 mm, kept, at 50 mm.
    np.testing.assert_allclose(out[0], [10.0, -5.0, 50.0], atol=1e-4)
    np.testing.assert_allclose(out[1], [0.0, 0.0, 50.0], atol=1e-6)
    # The third lands beyond the image bottom at 50 mm and is clipped onto its last row.
    uvz = camera.project(out[2:])
    np.testing.assert_allclose(uvz[0, 1], 119.5, atol=1e-3)
    assert -0.5 <= uvz[0, 0] <= 159.5


def test_tracks_a_synthetic_hand(tracker, test_frames):
    frame = test_frames[0]
    result = tracker.track(frame.depth_mm, frame.intrinsics)
    assert result.hand, result.reason
    assert result.joints_mm.shape == (21, 3) and result.joints_mm.dtype == np.float32
    assert np.all(np.isfinite(result.joints_mm))
    # Tiny models (trained in seconds) only have to put the estimate on the hand: a mean error
    # below the hand's length. The shipped models are held to a real bound below.
    error = np.linalg.norm(result.joints_mm - frame.joints_mm, axis=1).mean()
    assert error < 150.0
    assert result.baseline_joints_mm.shape == (21, 3)
    assert set(result.timings_ms) >= {'segmentation', 'cascade', 'total'}
    assert np.all((result.confidence >= 0) & (result.confidence <= 1))


def test_metres_and_millimetres_give_the_same_result(tracker, test_frames):
    frame = test_frames[1]
    in_mm = tracker.track(frame.depth_mm, frame.intrinsics)
    in_m = tracker.track(frame.depth_mm.astype(np.float32) / 1000.0, frame.intrinsics)
    np.testing.assert_allclose(in_mm.joints_mm, in_m.joints_mm, atol=0.5)


def test_refinement_touches_only_detected_stretched_fingers(tracker, test_frames):
    from ihpe_ros.joints import FINGER_JOINTS

    for frame in test_frames:
        result = tracker.track(frame.depth_mm, frame.intrinsics)
        if not result.hand:
            continue
        allowed = np.zeros(21, bool)
        for finger in np.flatnonzero(result.stretched):
            allowed[FINGER_JOINTS[finger, 1:]] = True
        assert not (result.refined & ~allowed).any()
        unchanged = ~allowed
        np.testing.assert_array_equal(result.joints_mm[unchanged],
                                      result.baseline_joints_mm[unchanged])


@pytest.mark.parametrize('depth, reason', [
    (np.zeros((240, 320), np.uint16), 'depth'),
    (np.full((240, 320), np.nan, np.float32), 'depth'),
    (np.zeros((0, 0), np.uint16), 'shape'),
    (np.zeros((10, 10), np.uint16), 'camera info'),
    (np.zeros((240, 320, 3), np.uint16), 'depth image'),
])
def test_bad_frames_give_no_hand_with_a_reason(tracker, depth, reason):
    from ihpe_ros.camera import MSRA_INTRINSICS

    result = tracker.track(depth, MSRA_INTRINSICS)
    assert not result.hand
    assert reason in result.reason
    assert np.all(result.joints_mm == 0)


def test_missing_model_folder_is_a_clear_error(tmp_path):
    with pytest.raises(ModelFileError, match='cascade'):
        HandTracker(tmp_path)


def test_shipped_models_on_the_held_out_subject(test_frames):
    """The shipped models on held-out subject 8 (17 frames): mean joint error bound, mm."""
    tracker = HandTracker()
    errors = []
    for frame in test_frames:
        result = tracker.track(frame.depth_mm, frame.intrinsics)
        if result.hand:
            errors.append(np.linalg.norm(result.joints_mm - frame.joints_mm, axis=1).mean())
    assert len(errors) >= 15
    # Measured about 32 mm on 204 such frames (README); the bound leaves room for 17 frames.
    assert np.mean(errors) < 45.0


def test_more_cascade_starts_lower_the_shipped_models_error():
    """Five starts fused by the median: a lower mean joint error than one, on 34 scene frames of
    the held-out subject (measured 1.1-2.6 mm lower on each of ten such sets, seeds 20-29; on
    the clean frames of ``test_frames`` it is neutral)."""
    from ihpe_ros.synth import generate_frames
    from ihpe_ros.tracker import TrackerConfig

    frames = list(generate_frames(['8'], 2, 20, scene=True))
    errors = {}
    for starts in (1, 5):
        tracker = HandTracker(config=TrackerConfig(cascade_starts=starts, refine=False))
        errors[starts] = [np.linalg.norm(r.joints_mm - f.joints_mm, axis=1).mean()
                          for f in frames
                          for r in [tracker.track(f.depth_mm, f.intrinsics)] if r.hand]
    assert len(errors[1]) == len(errors[5]) >= 30
    assert np.mean(errors[5]) < np.mean(errors[1])


def test_cascade_starts_is_checked_up_front(tiny_models_dir, test_frames):
    from ihpe_ros.cascade import CascadedHandRegressor
    from ihpe_ros.tracker import TrackerConfig

    for bad in (0, 10, 5.0, 2.5, True, '3'):
        with pytest.raises(ValueError, match='cascade_starts'):
            TrackerConfig(cascade_starts=bad)
    assert TrackerConfig(cascade_starts=np.int64(3)).cascade_starts == 3

    class NoStarts:
        """A cascade of another kind: predict without n_starts."""

        def __init__(self, inner):
            self.inner = inner

        def predict(self, depth, intrinsics, segment=None):
            return self.inner.predict(depth, intrinsics, segment=segment)

    inner = CascadedHandRegressor.load(tiny_models_dir)
    # With one start, such a cascade is called as before (without n_starts).
    plain = HandTracker(tiny_models_dir, cascade=NoStarts(inner))
    result = plain.track(test_frames[0].depth_mm, test_frames[0].intrinsics)
    assert result.hand, result.reason
    with pytest.raises(ValueError, match='n_starts'):
        HandTracker(tiny_models_dir, config=TrackerConfig(cascade_starts=3),
                    cascade=NoStarts(inner))


@pytest.mark.parametrize('size, focal, factor', [((424, 240), 211.0, 1), ((848, 480), 421.0, 3),
                                                 ((640, 480), 385.2, 2), ((320, 240), 241.42, 1)])
def test_the_tracker_decimates_by_its_config(monkeypatch, tiny_models_dir, size, focal, factor):
    """HandTracker decimates as TrackerConfig.decimation_for says (the focal-length floor too)."""
    import ihpe_ros.tracker as tracker_module

    factors = []
    real = tracker_module.decimate

    def spy(depth, intrinsics, k):
        factors.append(k)
        return real(depth, intrinsics, k)

    monkeypatch.setattr(tracker_module, 'decimate', spy)
    w, h = size
    camera = Intrinsics(focal, focal, (w - 1) / 2.0, (h - 1) / 2.0, w, h)
    HandTracker(tiny_models_dir).track_mm(np.full((h, w), 600.0, np.float32), camera)
    assert factors == ([factor] if factor > 1 else [])


def test_decimation_keeps_pixels_and_their_rays():
    from ihpe_ros.tracker import decimate, decimation_factor

    assert decimation_factor(640, 400) == 2 and decimation_factor(320, 400) == 1
    assert decimation_factor(1280, 400) == 4 and decimation_factor(640, 0) == 1
    # The focal-length floor lowers the factor: 424x240 (f 211) stays whole, 848x480 (f 421)
    # goes to 283 columns at 140 px; a 640x480 camera of the training range goes to 320.
    assert decimation_factor(424, 400, 211.0, 120.0) == 1
    assert decimation_factor(848, 400, 421.0, 120.0) == 3
    assert decimation_factor(848, 400, 421.0, 150.0) == 2
    assert decimation_factor(640, 400, 380.0, 120.0) == 2
    assert decimation_factor(1280, 400, 640.0, 120.0) == 4
    assert decimation_factor(1280, 400, 300.0, 200.0) == 1
    assert TrackerConfig().decimation_for(Intrinsics(211.0, 211.0, 211.5, 119.5, 424, 240)) == 1
    assert TrackerConfig().decimation_for(Intrinsics(385.2, 385.2, 319.5, 239.5, 640, 480)) == 2
    camera = Intrinsics(600.0, 610.0, 319.5, 241.0, 640, 480)
    depth = np.arange(480 * 640, dtype=np.float32).reshape(480, 640)
    small, small_camera = decimate(depth, camera, 2)
    assert small.shape == (240, 320) and (small_camera.width, small_camera.height) == (320, 240)
    assert small[10, 20] == depth[20, 40]
    # The same 3D point projects onto corresponding pixels.
    point = np.array([[30.0, -20.0, 500.0]])
    np.testing.assert_allclose(small_camera.project(point)[0, :2] * 2,
                               camera.project(point)[0, :2])


def test_640x480_frames_are_tracked_at_half_resolution_with_a_full_mask(tracker):
    from ihpe_ros.synth import REALSENSE, generate_frames

    frame = next(generate_frames(['8'], 1, seed=5, intrinsics=REALSENSE, gestures=['5']))
    result = tracker.track(frame.depth_mm, frame.intrinsics)
    assert result.hand, result.reason
    assert result.mask.shape == frame.depth_mm.shape
    assert (result.mask & frame.mask).sum() > 0.5 * frame.mask.sum()


@pytest.mark.parametrize('cx', [1e39, 1e12, -2.0**21])
def test_a_principal_point_beyond_float32_precision_is_no_hand_with_the_reason(cx):
    tracker = HandTracker()
    depth = np.full((240, 320), 600.0, np.float32)
    result = tracker.track_mm(depth, Intrinsics(241.42, 241.42, cx, 120.0, 320, 240))
    assert not result.hand and 'principal point' in result.reason


@pytest.mark.parametrize('cx', [-2000.0, 3000.0])
def test_a_window_camera_with_its_principal_point_off_the_window_is_not_refused(test_frames, cx):
    # An roi window's or a crop's camera may have its principal point far outside the image.
    frame = next(f for f in test_frames if f.stretched is not None)
    k = frame.intrinsics
    window = Intrinsics(k.fx, k.fy, cx, k.cy, k.width, k.height)
    assert window.principal_point_problem() == ''
    result = HandTracker().track_mm(frame.depth_mm, window)
    assert result.hand and 'principal point' not in result.reason


def test_a_non_finite_vote_keeps_the_placed_joint_and_the_other_votes(tracker, test_frames,
                                                                      monkeypatch):
    # A vote that comes out NaN (a forest bug, a degenerate ballot) must not leak into the
    # output, nor throw away the votes that were fine: that joint alone keeps its pre-vote
    # (detected, interpolated) position, unrefined.
    frame = next(f for f in test_frames
                 if tracker.track(f.depth_mm, f.intrinsics).refined.sum() >= 2)
    real = tracker.track(frame.depth_mm, frame.intrinsics)
    voted_real = np.flatnonzero(real.refined)
    spoiled = int(voted_real[-1])
    seen = {}
    original = HandTracker._voted_joints

    def spoiling(self, depth_mm, mask, intrinsics, joints, update):
        seen['placed'] = joints.copy()
        voted, refined, spread = original(self, depth_mm, mask, intrinsics, joints, update)
        voted = voted.copy()
        voted[spoiled] = np.nan
        return voted, refined, spread

    monkeypatch.setattr(HandTracker, '_voted_joints', spoiling)
    result = tracker.track(frame.depth_mm, frame.intrinsics)
    assert result.hand and np.all(np.isfinite(result.joints_mm))
    assert not result.refined[spoiled]
    np.testing.assert_allclose(result.joints_mm[spoiled], seen['placed'][spoiled], atol=1e-3)
    # The other votes stand, and the finger stays stretched.
    others = voted_real[voted_real != spoiled]
    assert result.refined[others].all()
    np.testing.assert_allclose(result.joints_mm[others], real.joints_mm[others], atol=1e-4)
    np.testing.assert_array_equal(result.stretched, real.stretched)
