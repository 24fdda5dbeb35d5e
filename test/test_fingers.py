# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Tests of ihpe_ros.fingers: stretched-finger detection on constructed masks, Eq. 3 naming."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from ihpe_ros.camera import MSRA_INTRINSICS, Intrinsics
from ihpe_ros.fingers import (
    DetectedFinger,
    FingerParams,
    assign_fingers,
    detect_stretched_fingers,
)
from ihpe_ros.joints import FINGER_JOINTS


def hand_mask(intr: Intrinsics, z_mm: float, stretched=(True, True, True, True, True),
              centre=None, stub: bool = False):
    """Palm disk (r 40 mm), four fingers up (80 mm), a thumb to the left (65 mm).

    Returns the mask and the (5, 2) fingertip joint pixels (index, middle, ring, little, thumb);
    the index is the leftmost of the four, next to the thumb.
    """
    ppm = intr.fx / z_mm
    if centre is None:
        centre = (intr.width / 2, intr.height * 0.6)
    cu, cv_ = centre
    m = np.zeros((intr.height, intr.width), np.uint8)
    cv2.circle(m, (int(round(cu)), int(round(cv_))), int(round(40 * ppm)), 1, -1)
    tips = []
    for k in range(4):
        off = (k - 1.5) * 22 * ppm
        phi = np.deg2rad((k - 1.5) * 10)
        d = np.array([np.sin(phi), -np.cos(phi)])
        base = np.array([cu + off, cv_ - 30 * ppm])
        length = (85 - 8 * abs(k - 1)) * ppm if stretched[k] else 12 * ppm
        tip = base + d * length
        cv2.line(m, tuple(int(round(x)) for x in base), tuple(int(round(x)) for x in tip), 1,
                 max(2, int(round(16 * ppm))))
        tips.append(tip - d * 8 * ppm)
    d = np.array([-np.cos(np.deg2rad(30)), -np.sin(np.deg2rad(30))])
    base = np.array([cu - 30 * ppm, cv_ + 5 * ppm])
    tip = base + d * (70 * ppm if stretched[4] else 10 * ppm)
    cv2.line(m, tuple(int(round(x)) for x in base), tuple(int(round(x)) for x in tip), 1,
             max(2, int(round(20 * ppm))))
    tips.append(tip - d * 10 * ppm)
    if stub:  # a cut forearm stub below the palm
        cv2.rectangle(m, (int(cu - 25 * ppm), int(cv_)), (int(cu + 25 * ppm), int(cv_ + 65 * ppm)),
                      1, -1)
    return m.astype(bool), np.array(tips)


def depth_for(mask: np.ndarray, z_mm: float) -> np.ndarray:
    return np.where(mask, np.float32(z_mm), np.float32(0.0)).astype(np.float32)


def match(dets: list[DetectedFinger], tips: np.ndarray, tol_px: float) -> int:
    got = 0
    for t in tips:
        if any(np.hypot(*(f.tip_uv - t)) < tol_px for f in dets):
            got += 1
    return got


@pytest.mark.parametrize('intr, z', [
    (MSRA_INTRINSICS, 400.0),
    (MSRA_INTRINSICS, 600.0),
    (Intrinsics(380.0, 380.0, 320.0, 240.0, 640, 480), 500.0),
    (Intrinsics(620.0, 620.0, 320.0, 240.0, 640, 480), 700.0),
])
def test_open_hand_gives_five_fingers_at_any_resolution(intr, z):
    mask, tips = hand_mask(intr, z)
    dets = detect_stretched_fingers(mask, depth_for(mask, z), intr)
    assert len(dets) == 5
    ppm = intr.fx / z
    assert match(dets, tips, 15 * ppm) == 5
    for f in dets:
        assert f.joints_uv.shape == (4, 2) and f.joints_uv.dtype == np.float32
        assert f.joints_mm.shape == (4, 3) and f.joints_mm.dtype == np.float32
        for u, v in f.joints_uv:
            assert mask[int(round(v)), int(round(u))]
        # root -> tip ordered and roughly collinear
        seg = np.diff(f.joints_uv, axis=0)
        assert np.all(seg @ (f.tip_uv - f.root_uv) > 0)
        # depth: the surface plus about the finger's radius
        assert np.allclose(f.joints_mm[:, 2], z + 0.5 * f.width_mm, atol=1.0)
        assert 10.0 < f.width_mm < 25.0
        assert 40.0 < f.length_mm < 140.0


@pytest.mark.parametrize('stretched', [
    (True, False, False, False, False),
    (True, True, False, False, False),
    (False, False, False, False, True),
    (True, False, False, True, True),
    (False, False, False, False, False),
])
def test_only_stretched_fingers_are_detected(stretched):
    intr, z = MSRA_INTRINSICS, 450.0
    mask, tips = hand_mask(intr, z, stretched)
    dets = detect_stretched_fingers(mask, depth_for(mask, z), intr)
    assert len(dets) == sum(stretched)
    assert match(dets, tips[np.array(stretched)], 15 * intr.fx / z) == sum(stretched)


def test_forearm_stub_is_dropped_with_the_forearm_direction():
    intr, z = MSRA_INTRINSICS, 450.0
    mask, tips = hand_mask(intr, z, (True, True, False, False, False), stub=True)
    dets = detect_stretched_fingers(mask, depth_for(mask, z), intr,
                                    forearm_dir_uv=np.array([0.0, 1.0]))
    assert len(dets) == 2
    assert all(f.tip_uv[1] < intr.height * 0.6 for f in dets)


def test_holes_and_nan_depth_give_finite_joints():
    intr, z = MSRA_INTRINSICS, 450.0
    mask, _ = hand_mask(intr, z)
    rng = np.random.default_rng(0)
    d = depth_for(mask, z) + rng.normal(0, 2, mask.shape).astype(np.float32) * mask
    d[rng.random(d.shape) < 0.2] = 0.0
    d[rng.random(d.shape) < 0.1] = np.nan
    dets = detect_stretched_fingers(mask, d, intr)
    assert len(dets) == 5
    assert all(np.all(np.isfinite(f.joints_mm)) for f in dets)
    assert all(abs(float(np.median(f.joints_mm[:, 2])) - z) < 20 for f in dets)


def test_empty_or_invalid_inputs_give_no_fingers():
    intr = MSRA_INTRINSICS
    empty = np.zeros((240, 320), bool)
    assert detect_stretched_fingers(empty, np.zeros((240, 320), np.float32), intr) == []
    mask, _ = hand_mask(intr, 450.0)
    assert detect_stretched_fingers(mask, np.full((240, 320), np.nan, np.float32), intr) == []


def test_stricter_threshold_detects_fewer():
    intr, z = MSRA_INTRINSICS, 450.0
    mask, _ = hand_mask(intr, z)
    d = depth_for(mask, z)
    loose = detect_stretched_fingers(mask, d, intr)
    strict = detect_stretched_fingers(mask, d, intr, FingerParams(tip_min_dist_mm=110.0))
    assert 1 <= len(strict) < len(loose)


def _finger(joints_mm: np.ndarray) -> DetectedFinger:
    j = np.asarray(joints_mm, np.float32)
    return DetectedFinger(tip_uv=np.zeros(2, np.float32), root_uv=np.zeros(2, np.float32),
                          joints_uv=np.zeros((4, 2), np.float32), joints_mm=j,
                          width_mm=15.0, length_mm=80.0)


def _baseline() -> np.ndarray:
    joints = np.zeros((21, 3), np.float32)
    for f in range(5):
        x = -40.0 + 20.0 * f
        for k in range(4):
            joints[FINGER_JOINTS[f, k]] = (x, -30.0 * k, 500.0)
    return joints


def test_assign_fingers_by_eq3():
    base = _baseline()
    dets = [_finger(base[FINGER_JOINTS[f]] + np.float32(3.0)) for f in (3, 0, 4)]
    named = assign_fingers(dets, base)
    assert sorted(named) == [0, 3, 4]
    assert named[3] is dets[0] and named[0] is dets[1] and named[4] is dets[2]


def test_assign_fingers_never_claims_a_finger_twice():
    base = _baseline()
    # Two detections both nearest to the middle finger: one must go to a neighbour.
    a = _finger(base[FINGER_JOINTS[1]] + np.array([2.0, 0, 0], np.float32))
    b = _finger(base[FINGER_JOINTS[1]] + np.array([12.0, 0, 0], np.float32))
    named = assign_fingers([a, b], base)
    assert len(named) == 2
    assert named[1] is a and named[2] is b
    assert assign_fingers([], base) == {}


def test_synthetic_frames_precision():
    synth = pytest.importorskip('ihpe_ros.synth')
    from ihpe_ros.joints import FINGERTIPS
    frames = list(synth.generate_frames([8], 3, seed=5, scene=False))  # 51 frames
    tp = fp = fn = 0
    for fr in frames:
        dets = detect_stretched_fingers(fr.mask, fr.depth_mm.astype(np.float32), fr.intrinsics)
        tips = fr.joints_mm[FINGERTIPS]
        used = set()
        for f in dets:
            dd = np.linalg.norm(tips - f.joints_mm[3], axis=1)
            cand = [k for k in np.argsort(dd) if fr.stretched[k] and dd[k] < 20 and k not in used]
            if cand:
                used.add(cand[0])
                tp += 1
            else:
                fp += 1
        fn += int(fr.stretched.sum()) - len(used)
    # Measured on this set with ground-truth masks: precision 0.85, recall 0.71 (125 stretched
    # fingers; the previous 5 mm minimum width gave recall 0.67). Misses are mostly fingers
    # broken off the palm or thinned to 1-3 px by the sensor noise of far hands.
    assert tp / max(tp + fp, 1) >= 0.8
    assert tp / max(tp + fn, 1) >= 0.68


def test_thresholds_applied_to_loose_candidates_match_the_strict_detector(test_frames):
    from ihpe_ros.finger_verifier import CANDIDATE_PARAMS
    from ihpe_ros.fingers import meets_thresholds

    strict, agree = 0, 0
    for frame in test_frames:
        depth = frame.depth_mm.astype(np.float32)
        direct = detect_stretched_fingers(frame.mask, depth, frame.intrinsics, FingerParams())
        loose = detect_stretched_fingers(frame.mask, depth, frame.intrinsics, CANDIDATE_PARAMS)
        passed = [f for f in loose if meets_thresholds(f, FingerParams())]
        strict += len(direct)
        for finger in direct:
            agree += any(np.allclose(finger.contour_tip_uv, f.contour_tip_uv) for f in passed)
        assert len(passed) >= len(direct) - 1
    assert strict > 10 and agree >= 0.9 * strict
