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
    bridge_dropout_gaps,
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


def _pieces(mask: np.ndarray) -> int:
    return cv2.connectedComponents(mask.astype(np.uint8), connectivity=8)[0] - 1


@pytest.mark.parametrize('gap', [1, 2, 3, 4])
def test_bridge_joins_a_piece_cut_off_by_dropout(gap):
    mask = np.zeros((40, 60), bool)
    mask[10:30, 5:25] = True                      # the hand
    mask[17:23, 25 + gap:50] = True               # a finger beyond a gap of `gap` columns
    depth = np.where(mask, np.float32(450.0), np.float32(0.0))     # the gap is dropout
    bridged = bridge_dropout_gaps(mask, depth, 2)
    assert _pieces(bridged) == 1
    added = bridged & ~mask
    assert added.any() and not (depth[added] > 0).any()
    assert np.array_equal(bridged | mask, bridged)    # nothing of the mask is lost


def test_bridge_leaves_real_gaps_and_single_pieces_alone():
    mask = np.zeros((40, 60), bool)
    mask[10:30, 5:25] = True
    mask[17:23, 28:50] = True                     # 3 px gap ...
    background = np.full(mask.shape, np.float32(900.0))   # ... of valid (background) depth
    assert _pieces(bridge_dropout_gaps(mask, background, 2)) == 2
    dropout = np.where(mask, np.float32(450.0), np.float32(np.nan))  # NaN counts as no reading
    assert _pieces(bridge_dropout_gaps(mask, dropout, 2)) == 1
    assert _pieces(bridge_dropout_gaps(mask, dropout, 2, min_piece_px2=200.0)) == 2  # speckle
    far = np.zeros_like(mask)
    far[10:30, 5:25] = True
    far[17:23, 31:50] = True                      # 6 px of dropout: wider than 2 * gap_px
    assert _pieces(bridge_dropout_gaps(far, np.where(far, 450.0, 0.0), 2)) == 2
    one = np.zeros_like(mask)
    one[10:30, 5:25] = True
    one[10:30, 26:40] = True                      # two fingers of one piece, 1 px apart ...
    one[29, 25] = True                            # ... joined at the bottom
    assert bridge_dropout_gaps(one, np.zeros(one.shape), 2) is one     # one piece: untouched
    assert bridge_dropout_gaps(mask, np.zeros(mask.shape), 0) is mask


def test_bridge_closes_only_next_to_the_cut_off_piece():
    mask = np.zeros((60, 80), bool)
    mask[30:55, 5:60] = True                      # the palm
    for u0 in (8, 20, 32):                        # three fingers, 2 px of dropout between them
        mask[5:30, u0:u0 + 10] = True
    mask[5:20, 44:54] = True                      # a fourth finger, its base cut off ...
    mask[22:30, 44:54] = True                     # ... by a 2 px seam
    depth = np.where(mask, np.float32(450.0), np.float32(0.0))
    bridged = bridge_dropout_gaps(mask, depth, 2)
    added = bridged & ~mask
    assert _pieces(bridged) == 1
    assert added[20:22, 44:54].all()              # the seam is closed
    # The dropout between the three other fingers stays open (no piece is near it).
    assert not added[:, :42].any()


def test_bridge_takes_any_mask_layout():
    mask = np.zeros((40, 60), bool)
    mask[10:30, 5:25] = True
    mask[17:23, 27:50] = True
    depth = np.where(mask, np.float32(450.0), np.float32(0.0))
    want = bridge_dropout_gaps(mask, depth, 2)
    for layout in (np.asfortranarray(mask), mask.astype(np.uint8) * 255,
                   np.asfortranarray(mask.astype(np.uint8))):
        got = bridge_dropout_gaps(layout, np.asfortranarray(depth), 2)
        assert got.dtype == bool and np.array_equal(got, want)
    # Nothing to add (the gap has a reading): the mask itself comes back.
    assert bridge_dropout_gaps(mask, np.full(mask.shape, np.float32(900.0)), 2) is mask


def test_finger_cut_by_a_dropout_seam_keeps_its_tip():
    intr, z = MSRA_INTRINSICS, 450.0
    mask, tips = hand_mask(intr, z, stretched=(True, False, False, False, False))
    depth = depth_for(mask, z)
    whole = detect_stretched_fingers(mask, depth, intr, FingerParams(bridge_gap_px=0))
    assert len(whole) == 1
    # A 2 px dropout seam across the index, a third of the way from its tip to the palm centre.
    seam_v = int(round(tips[0, 1] + 0.35 * (intr.height * 0.6 - tips[0, 1])))
    cut = mask.copy()
    cut[seam_v:seam_v + 2] = False
    depth[~cut] = 0.0
    plain = detect_stretched_fingers(cut, depth, intr, FingerParams(bridge_gap_px=0))
    bridged = detect_stretched_fingers(cut, depth, intr, FingerParams(bridge_gap_px=2))
    assert len(bridged) == 1
    assert np.hypot(*(bridged[0].tip_uv - whole[0].tip_uv)) < 3.0
    # Without the bridge the finger ends at the seam (or is not found at all).
    assert all(np.hypot(*(f.tip_uv - whole[0].tip_uv)) > 10.0 for f in plain)


def test_empty_or_invalid_inputs_give_no_fingers():
    intr = MSRA_INTRINSICS
    empty = np.zeros((240, 320), bool)
    assert detect_stretched_fingers(empty, np.zeros((240, 320), np.float32), intr) == []
    mask, _ = hand_mask(intr, 450.0)
    assert detect_stretched_fingers(mask, np.full((240, 320), np.nan, np.float32), intr) == []
    # A depth image of another shape (one with a channel axis too) gives none, not an error.
    depth = np.full((240, 320), 450.0, np.float32)
    assert detect_stretched_fingers(mask, depth[:, :, None], intr) == []
    assert detect_stretched_fingers(mask, depth[:200], intr) == []
    # Any array-like mask is taken.
    found = detect_stretched_fingers(mask, depth, intr)
    assert found and len(detect_stretched_fingers(mask.tolist(), depth, intr)) == len(found)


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
        assert len(direct) - 1 <= len(passed) <= len(direct) + 1
    assert strict > 10 and agree >= 0.9 * strict


@pytest.mark.parametrize('name, threshold, passing, failing', [
    ('visible_length_mm', 'min_finger_length_mm', 41.0, 39.0),
    ('width_mm', 'min_finger_width_mm', 1.5, 0.5),
    ('width_mm', 'max_finger_width_mm', 25.0, 27.0),
    ('tip_distance_mm', 'tip_min_dist_mm', 56.0, 54.0),
    ('tip_distance_r', 'tip_min_dist_r', 1.8, 1.6),
    ('tip_cos', 'max_tip_angle_deg', 0.36, 0.33),       # cos 70 deg = 0.342
])
def test_each_threshold_decides_on_its_own(name, threshold, passing, failing):
    from ihpe_ros.fingers import CANDIDATE_FEATURES, thresholds_met

    params = FingerParams()
    assert getattr(params, threshold)                     # the rule under test is set
    good = {'visible_length_mm': 60.0, 'width_mm': 15.0, 'tip_distance_mm': 90.0,
            'tip_distance_r': 3.0, 'tip_cos': 0.9}
    rows = []
    for value in (passing, failing, np.nan):
        row = np.zeros(len(CANDIDATE_FEATURES))
        for key, v in {**good, name: value}.items():
            row[CANDIDATE_FEATURES.index(key)] = v
        rows.append(row)
    assert thresholds_met(np.array(rows), params).tolist() == [True, False, False]


# ------------------------------------------------------------------ the detector, finger by finger
def _ref_width_across(contour, tip, arc, axis):
    n = contour.shape[0]
    across = contour[(tip - arc) % n] - contour[(tip + arc) % n]
    return abs(float(across[0] * -axis[1] + across[1] * axis[0]))


def _ref_inside(mask, uv, search):
    h, w = mask.shape
    u, v = int(round(float(uv[0]))), int(round(float(uv[1])))
    if 0 <= u < w and 0 <= v < h and mask[v, u]:
        return uv
    y0, y1 = max(0, v - search), min(h, v + search + 1)
    x0, x1 = max(0, u - search), min(w, u + search + 1)
    if y0 >= y1 or x0 >= x1:
        return uv
    yy, xx = np.nonzero(mask[y0:y1, x0:x1])
    if yy.size == 0:
        return uv
    d2 = (xx + x0 - uv[0]) ** 2 + (yy + y0 - uv[1]) ** 2
    k = int(np.argmin(d2))
    return np.array([xx[k] + x0, yy[k] + y0], np.float64)


def _ref_finger(tip_c, base, axis, vis_len, width_px, box, params):
    """One finger's joints, written point by point (the detector's arithmetic, unvectorised)."""
    from ihpe_ros.array_stats import median_float as _median
    from ihpe_ros.fingers import _local_depth

    tip = tip_c + axis * min(0.5 * width_px, 0.5 * vis_len)
    radius = params.root_radius_r * box.palm_r_px
    wv = tip - box.palm_uv
    b = float(wv[0] * axis[0] + wv[1] * axis[1])
    disc = b * b - (float(wv[0] * wv[0] + wv[1] * wv[1]) - radius * radius)
    root = None
    if disc >= 0 and -b - np.sqrt(disc) > 0:
        root = tip + axis * (-b - np.sqrt(disc))
    if root is None or float(np.sum((root - tip) * axis)) < float(np.sum((base - tip) * axis)):
        root = base + axis * params.root_extension * vis_len
    uv = tip[None, :] * box.fractions[:, None] + root[None, :] * (1.0 - box.fractions[:, None])
    search = max(2, int(round(width_px)))
    uv = np.stack([_ref_inside(box.mask, p, search) for p in uv])
    half = max(params.depth_window_px, int(round(0.25 * width_px)))
    zs = np.array([_local_depth(box.depth, box.valid, p, half) for p in uv])
    zs = np.where(np.isfinite(zs), zs, box.z_ref)
    width_mm = width_px * _median(zs) / box.f_mean
    zs = zs + 0.5 * width_mm
    length_mm = float(np.hypot(*(uv[3] - uv[0]))) * _median(zs) / box.f_mean
    uv = uv + box.offset
    intr = box.intrinsics
    xyz = np.stack([(uv[:, 0] - intr.cx) * zs / intr.fx, (uv[:, 1] - intr.cy) * zs / intr.fy, zs],
                   axis=1)
    return DetectedFinger(
        tip_uv=uv[3].astype(np.float32), root_uv=uv[0].astype(np.float32),
        joints_uv=uv.astype(np.float32), joints_mm=xyz.astype(np.float32),
        width_mm=float(width_mm), length_mm=length_mm,
        contour_tip_uv=(tip_c + box.offset).astype(np.float32),
        base_uv=(base + box.offset).astype(np.float32))


def _reference_detect(mask, depth_mm, intr, params, palm_center_uv=None, forearm_dir_uv=None):
    """The detector written candidate by candidate (its first, loop form), for comparison."""
    from ihpe_ros.array_stats import median_float as _median
    from ihpe_ros.fingers import _BoxView, _local_depth, _sliding_max
    from ihpe_ros.segmentation import palm_from_mask

    m = np.ascontiguousarray(mask, dtype=bool)
    if not m.any():
        return []
    ys, xs = np.nonzero(m.any(axis=1))[0], np.nonzero(m.any(axis=0))[0]
    bx0, by0 = max(0, int(xs[0]) - 1), max(0, int(ys[0]) - 1)
    box = (slice(by0, int(ys[-1]) + 2), slice(bx0, int(xs[-1]) + 2))
    boff = np.array([bx0, by0], np.float64)
    m = np.ascontiguousarray(m[box])
    m8 = m.view(np.uint8)
    d = np.asarray(depth_mm[box], dtype=np.float32)
    with np.errstate(invalid='ignore'):
        valid = m & (d > 0) & np.isfinite(d)
    if not valid.any():
        return []
    z_ref = _median(d[valid])
    f_mean = 0.5 * (float(intr.fx) + float(intr.fy))
    px_per_mm = f_mean / z_ref
    m = bridge_dropout_gaps(m, d, params.bridge_gap_px,
                            params.bridge_min_piece_mm2 * px_per_mm * px_per_mm)
    m8 = m.view(np.uint8)
    c_dt, r_px = palm_from_mask(m8)
    c = (c_dt.astype(np.float64) if palm_center_uv is None
         else np.asarray(palm_center_uv, np.float64).reshape(2) - boff)
    if not np.all(np.isfinite(c)) or r_px <= 0:
        return []
    contours, _ = cv2.findContours(m8.copy(), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        return []
    cont = max(contours, key=len).reshape(-1, 2).astype(np.float64)
    n = cont.shape[0]
    if n < 12:
        return []
    step_px = max(float(np.hypot(*(np.roll(cont, -1, axis=0) - cont).T).mean()), 1e-6)

    def arc_idx(mm):
        return max(1, int(round(mm * px_per_mm / step_px)))

    ks = [min(arc_idx(params.curvature_step_mm * f), n // 4) for f in (1.0, 1.5)]
    dist = np.hypot(cont[:, 0] - c[0], cont[:, 1] - c[1])
    thresh = max(params.tip_min_dist_r * r_px, params.tip_min_dist_mm * px_per_mm)
    nms = arc_idx(params.nms_arc_mm)
    is_max = dist >= _sliding_max(dist, nms) - 1e-3
    cosang = np.full(n, -1.0)
    for k in ks:
        a = np.roll(cont, k, axis=0) - cont
        b = np.roll(cont, -k, axis=0) - cont
        cosk = np.sum(a * b, axis=1) / np.maximum(np.hypot(*a.T) * np.hypot(*b.T), 1e-9)
        cosang = np.maximum(cosang, cosk)
    sharp = cosang >= np.cos(np.deg2rad(params.max_tip_angle_deg))
    cand = np.flatnonzero(is_max & sharp & (dist >= thresh))
    if forearm_dir_uv is not None and cand.size:
        fd = np.asarray(forearm_dir_uv, np.float64).reshape(2)
        rel = cont[cand] - c
        cosf = (rel[:, 0] * fd[0] + rel[:, 1] * fd[1]) / np.maximum(np.hypot(*rel.T), 1e-9)
        cand = cand[cosf <= params.forearm_max_cos]
    kept = []
    for i in cand[np.argsort(-dist[cand], kind='stable')]:
        if all(min(abs(i - j), n - abs(i - j)) > nms for j in kept):
            kept.append(int(i))
    max_arc = min(arc_idx(params.max_finger_arc_mm), n // 2 - 1)
    fr = np.cumsum((0.0,) + tuple(params.segment_fractions))
    view = _BoxView(mask=m, depth=d, valid=valid, offset=boff, z_ref=z_ref, f_mean=f_mean,
                    palm_uv=c, palm_r_px=float(r_px), fractions=fr / fr[-1], intrinsics=intr)
    palm_z = _local_depth(d, valid, c, max(2, int(round(0.5 * r_px))))
    palm_z = z_ref if not np.isfinite(palm_z) else palm_z
    fingers = []
    for rank, i in enumerate(kept):
        offs = np.arange(1, max_arc + 1)
        left, right = dist[(i - offs) % n], dist[(i + offs) % n]
        jl, jr = int(np.argmin(left)) + 1, int(np.argmin(right)) + 1
        j = min(jl, jr)
        if j < 2:
            continue
        tip_c = cont[i]
        base = 0.5 * (cont[(i - j) % n] + cont[(i + j) % n])
        axis = base - tip_c
        vis_len = float(np.hypot(*axis))
        if vis_len < 1e-6:
            continue
        axis /= vis_len
        width_px = _ref_width_across(cont, i, max(1, j // 2), axis)
        if vis_len / px_per_mm < params.min_finger_length_mm:
            continue
        if not (params.min_finger_width_mm <= width_px / px_per_mm <= params.max_finger_width_mm):
            continue
        finger = _ref_finger(tip_c, base, axis, vis_len, width_px, view, params)
        widths = [_ref_width_across(cont, i, max(1, jj), axis) for jj in (j // 4, (3 * j) // 4)]
        tip_z, root_z = float(finger.joints_mm[3, 2]), float(finger.joints_mm[0, 2])
        finger.features = np.array([
            vis_len / px_per_mm, width_px / px_per_mm, widths[0] / px_per_mm,
            widths[1] / px_per_mm, dist[i] / px_per_mm, dist[i] / r_px, cosang[i],
            min(float(left[jl - 1]), float(right[jr - 1])) / max(float(dist[i]), 1e-6),
            r_px / px_per_mm, float(np.linalg.norm(finger.joints_mm[3] - finger.joints_mm[0])),
            tip_z - root_z, tip_z - palm_z, len(kept), rank, px_per_mm], np.float32)
        fingers.append(finger)
        if len(fingers) >= params.max_fingers:
            break
    return fingers


_FINGER_FIELDS = ('tip_uv', 'root_uv', 'joints_uv', 'joints_mm', 'width_mm', 'length_mm',
                  'contour_tip_uv', 'base_uv', 'features')


def test_detector_equals_the_candidate_by_candidate_algorithm(test_frames):
    from ihpe_ros.finger_verifier import CANDIDATE_PARAMS
    from ihpe_ros.segmentation import segment_hand

    rng = np.random.default_rng(3)
    compared = 0
    for k, frame in enumerate(test_frames):
        depth = frame.depth_mm.astype(np.float32)
        if k % 3 == 0:                       # holes and NaN on the hand
            depth = depth.copy()
            holes = frame.mask & (rng.random(depth.shape) < 0.15)
            depth[holes] = np.where(rng.random(int(holes.sum())) < 0.5, 0.0, np.nan)
        segment = segment_hand(depth, frame.intrinsics)
        mask = segment.mask if segment.found else frame.mask
        palm = segment.palm_center_uv if segment.found else None
        forearm = segment.forearm_dir_uv if k % 2 else None
        for params in (FingerParams(), CANDIDATE_PARAMS, FingerParams(max_fingers=2)):
            got = detect_stretched_fingers(mask, depth, frame.intrinsics, params, palm, forearm)
            want = _reference_detect(mask, depth, frame.intrinsics, params, palm, forearm)
            assert len(got) == len(want)
            for a, b in zip(got, want):
                for name in _FINGER_FIELDS:
                    np.testing.assert_array_equal(getattr(a, name), getattr(b, name), name)
            compared += len(got)
    assert compared > 50


def test_window_helpers_equal_the_point_by_point_ones():
    from ihpe_ros.fingers import _BoxView, _inside_many, _local_depth, _local_depths

    rng = np.random.default_rng(8)
    mask, _ = hand_mask(MSRA_INTRINSICS, 450.0)
    depth = depth_for(mask, 450.0) + rng.normal(0, 2, mask.shape).astype(np.float32)
    depth[rng.random(mask.shape) < 0.3] = np.nan
    valid = mask & (depth > 0) & np.isfinite(depth)
    box = _BoxView(mask=mask, depth=depth, valid=valid, offset=np.zeros(2), z_ref=450.0,
                   f_mean=241.0, palm_uv=np.zeros(2), palm_r_px=10.0,
                   fractions=np.linspace(0, 1, 4), intrinsics=MSRA_INTRINSICS)
    h, w = mask.shape
    # Points on and off the hand, on the borders and outside the image, some at half pixels.
    uv = np.concatenate([rng.uniform(-20, [w + 20, h + 20], (300, 2)),
                         np.round(rng.uniform(0, [w, h], (60, 2))) + 0.5,
                         [[-1, -1], [w, h], [-3.5, 10], [w - 0.5, h + 2.5]]])
    half = rng.integers(1, 6, len(uv))
    want = np.array([_local_depth(depth, valid, p, int(s)) for p, s in zip(uv, half)])
    np.testing.assert_array_equal(_local_depths(box, uv, half), want)
    same = np.full(len(uv), 3)
    np.testing.assert_array_equal(
        _local_depths(box, uv, same), [_local_depth(depth, valid, p, 3) for p in uv])
    search = rng.integers(2, 9, len(uv))
    want = np.stack([_ref_inside(mask, p.copy(), int(s)) for p, s in zip(uv, search)])
    np.testing.assert_array_equal(_inside_many(mask, uv, search), want)


def test_farthest_apart_suppresses_across_the_contour_start():
    from ihpe_ros.fingers import _farthest_apart

    dist = np.zeros(40)
    cand = np.array([0, 1, 20, 22, 30, 36, 39], np.intp)
    dist[cand] = [5.0, 6.0, 4.0, 4.0, 1.0, 3.0, 5.5]
    # 39 is 2 points from 1 round the start, 0 is next to 1; 20 and 22 tie (the earlier in
    # contour order is kept); 36 is 5 points from 1 round the start.
    kept = _farthest_apart(cand, dist, 2)
    assert kept.dtype == np.intp
    assert kept.tolist() == [1, 20, 36, 30]
    assert _farthest_apart(cand, dist, 1).tolist() == [1, 39, 20, 22, 36, 30]


def test_has_reading_is_finite_and_positive_for_any_dtype():
    from ihpe_ros.fingers import _has_reading

    floats = np.array([0.0, -1.0, np.nan, np.inf, -np.inf, 1e-3, 500.0])
    want = [False, False, False, False, False, True, True]
    for dtype in (np.float16, np.float32, np.float64):
        assert _has_reading(floats.astype(dtype)).tolist() == want
    assert _has_reading(np.array([0, 1, 65535], np.uint16)).tolist() == [False, True, True]


@pytest.mark.parametrize('rows, cols', [((20, 30), (40, 52)), ((0, 5), (0, 9)),
                                        ((50, 60), (70, 80)), ((0, 60), (0, 80))])
def test_hand_crop_is_the_mask_box_grown_by_one_pixel_within_the_image(rows, cols):
    from ihpe_ros.fingers import _hand_crop

    mask = np.zeros((60, 80), bool)
    mask[rows[0]:rows[1], cols[0]:cols[1]] = True
    depth = depth_for(mask, 500.0)
    m, d, offset = _hand_crop(mask, depth)
    v0, v1 = max(0, rows[0] - 1), min(60, rows[1] + 1)
    u0, u1 = max(0, cols[0] - 1), min(80, cols[1] + 1)
    np.testing.assert_array_equal(offset, [u0, v0])
    np.testing.assert_array_equal(m, mask[v0:v1, u0:u1])
    np.testing.assert_array_equal(d, depth[v0:v1, u0:u1])
    assert m.flags.c_contiguous and d.dtype == np.float32


@pytest.mark.parametrize('change', [
    {'curvature_step_mm': float('nan')}, {'curvature_step_mm': 0.0}, {'tip_min_dist_mm': -1.0},
    {'max_tip_angle_deg': 0.0}, {'max_tip_angle_deg': 200.0}, {'forearm_max_cos': 1.5},
    {'bridge_gap_px': 2.5}, {'bridge_gap_px': True}, {'depth_window_px': 10**9},
    {'max_fingers': -1}, {'segment_fractions': (1.0,)}, {'segment_fractions': (0.5, 0.5, 0.5)},
    {'min_finger_length_mm': float('inf')}, {'nms_arc_mm': '20'},
])
def test_finger_params_refuse_values_the_detector_cannot_use(change):
    # (They would raise on every frame, or allocate without bound, inside the detector.)
    with pytest.raises(ValueError, match='FingerParams'):
        FingerParams(**change)
    assert FingerParams(bridge_gap_px=0, max_fingers=8, segment_fractions=(0.4, 0.35, 0.25))

