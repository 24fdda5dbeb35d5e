# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Tests of ihpe_ros.segmentation: constructed depth scenes, the synthetic engine, real frames."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ihpe_ros.camera import MSRA_INTRINSICS, Intrinsics
from ihpe_ros.errors import ImageDecodeError
from ihpe_ros.segmentation import (
    HandSegment,
    SegmentationParams,
    fit_plane,
    palm_from_mask,
    plane_rms_mm,
    regrow_fingers,
    segment_hand,
    surface_points_mm,
    working_step,
)

REAL = Path(__file__).resolve().parents[1].parent / 'shared' / 'real'


def synthetic_hand_mask(intr: Intrinsics, z_mm: float, centre_uv=(160.0, 100.0),
                        fingers: int = 4, forearm: bool = True, angle_deg: float = 0.0):
    """A palm disk, finger rectangles pointing up, a forearm down to the bottom border.

    Returns (hand_mask, forearm_mask, tip_uvs), sizes in mm converted through the focal length.
    """
    h, w = intr.height, intr.width
    ppm = intr.fx / z_mm
    hand = np.zeros((h, w), np.uint8)
    arm = np.zeros((h, w), np.uint8)
    cu, cv_ = centre_uv
    cv2.circle(hand, (int(cu), int(cv_)), int(round(40 * ppm)), 1, -1)
    tips = []
    a = np.deg2rad(angle_deg)
    for k in range(fingers):
        off = (k - (fingers - 1) / 2) * 22 * ppm
        phi = a + np.deg2rad((k - (fingers - 1) / 2) * 12)
        base = np.array([cu + off, cv_ - 25 * ppm])
        d = np.array([np.sin(phi), -np.cos(phi)])
        tip = base + d * 80 * ppm
        cv2.line(hand, tuple(int(x) for x in base), tuple(int(x) for x in tip), 1,
                 max(2, int(round(16 * ppm))))
        tips.append(tip - d * 8 * ppm)
    if forearm:
        top = (int(cu), int(cv_ + 45 * ppm))
        cv2.line(arm, top, (int(cu), h + 50), 1, int(round(60 * ppm)))
        # the wrist: a narrower neck between palm and forearm
        cv2.line(hand, (int(cu), int(cv_)), top, 1, int(round(55 * ppm)))
        arm[hand.astype(bool)] = 0
    return hand.astype(bool), arm.astype(bool), np.array(tips)


def scene_depth(intr: Intrinsics, hand: np.ndarray, arm: np.ndarray, z_hand: float,
                body_mm: float | None = 900.0, rng=None, noise_mm: float = 0.0) -> np.ndarray:
    h, w = intr.height, intr.width
    d = np.zeros((h, w), np.float32)
    if body_mm is not None:
        d[:, :] = 0.0
        d[int(0.15 * h):, int(0.1 * w):int(0.9 * w)] = body_mm
    vv = np.arange(h, dtype=np.float32)[:, None]
    v_top = float(np.nonzero(arm.any(axis=1))[0].min()) if arm.any() else 0.0
    # the forearm recedes smoothly from the wrist (0.4 mm per mm down the image)
    arm_depth = z_hand + np.maximum(vv - v_top, 0) * (0.4 * z_hand / intr.fy) * \
        np.ones((1, w), np.float32)
    d = np.where(arm, arm_depth, d)
    d = np.where(hand, np.float32(z_hand), d)
    if rng is not None and noise_mm > 0:
        d = np.where(d > 0, d + rng.normal(0, noise_mm, d.shape).astype(np.float32), 0)
    return d.astype(np.float32)


def iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum()) / max(float((a | b).sum()), 1.0)


def test_hand_in_front_of_body_is_segmented_without_body():
    intr = MSRA_INTRINSICS
    hand, arm, _ = synthetic_hand_mask(intr, 500.0)
    d = scene_depth(intr, hand, arm, 500.0)
    seg = segment_hand(d, intr)
    assert seg.found, seg.reason
    assert iou(seg.mask, hand) > 0.8  # the test's wrist neck is longer than the cut keeps
    body = (d > 850)
    assert not (seg.mask & body).any()
    assert seg.forearm_dir_uv is not None
    assert seg.forearm_dir_uv[1] > 0.9  # the forearm goes down
    assert seg.wrist_uv is not None and seg.wrist_uv[1] > seg.palm_center_uv[1]
    assert abs(seg.depth_ref_mm - 500.0) < 1.0
    assert seg.center_mm.dtype == np.float32 and seg.center_mm.shape == (3,)
    assert abs(seg.center_mm[2] - 500.0) < 1.0
    x0, y0, x1, y1 = seg.bbox
    ys, xs = np.nonzero(seg.mask)
    assert (x0, y0, x1, y1) == (xs.min(), ys.min(), xs.max() + 1, ys.max() + 1)


@pytest.mark.parametrize('scale, z', [(1.0, 450.0), (2.0, 700.0), (2.0, 400.0)])
def test_resolution_and_distance_invariance(scale, z):
    intr = MSRA_INTRINSICS.scaled(scale)
    hand, arm, _ = synthetic_hand_mask(intr, z, centre_uv=(intr.width / 2, intr.height * 0.4))
    d = scene_depth(intr, hand, arm, z, rng=np.random.default_rng(0), noise_mm=2.0)
    seg = segment_hand(d, intr)
    assert seg.found, seg.reason
    assert iou(seg.mask, hand) > 0.85


def test_fingers_kept_when_pointing_to_the_image_border():
    intr = MSRA_INTRINSICS
    hand, arm, tips = synthetic_hand_mask(intr, 450.0, centre_uv=(160.0, 70.0))
    assert tips[:, 1].min() < 20  # fingers reach near the top border
    d = scene_depth(intr, hand, arm, 450.0)
    seg = segment_hand(d, intr)
    assert seg.found
    for t in tips:
        assert seg.mask[int(t[1]), int(t[0])]


def test_holes_nan_and_noise_are_tolerated():
    intr = MSRA_INTRINSICS
    rng = np.random.default_rng(1)
    hand, arm, _ = synthetic_hand_mask(intr, 500.0)
    d = scene_depth(intr, hand, arm, 500.0, rng=rng, noise_mm=3.0)
    holes = rng.random(d.shape) < 0.05
    d[holes] = 0.0
    d[rng.random(d.shape) < 0.02] = np.nan
    d[rng.random(d.shape) < 0.001] = np.inf
    speckle = rng.random(d.shape) < 0.002
    d[speckle] = 200.0  # isolated flying pixels nearer than the hand
    seg = segment_hand(d, intr)
    assert seg.found, seg.reason
    assert iou(seg.mask, hand) > 0.75


@pytest.mark.parametrize('depth, reason', [
    (np.zeros((240, 320), np.float32), 'no valid depth'),
    (np.full((240, 320), np.nan, np.float32), 'no valid depth'),
    (np.full((240, 320), 5000.0, np.float32), 'no valid depth'),
])
def test_no_hand_is_a_result_not_an_error(depth, reason):
    seg = segment_hand(depth, MSRA_INTRINSICS)
    assert isinstance(seg, HandSegment)
    assert not seg.found
    assert reason in seg.reason
    assert seg.mask is None


@settings(max_examples=60, deadline=None)
@given(h=st.integers(0, 40), w=st.integers(0, 40), seed=st.integers(0, 2**16),
       dtype=st.sampled_from([np.float32, np.float64, np.uint16, np.int32]))
def test_arbitrary_values_never_raise(h, w, seed, dtype):
    rng = np.random.default_rng(seed)
    vals = rng.choice(np.array([0.0, np.nan, np.inf, -np.inf, -5.0, 300.0, 500.0, 1e9]),
                      size=(h, w))
    vals = np.where(rng.random((h, w)) < 0.5, rng.uniform(100, 1500, (h, w)), vals)
    if np.issubdtype(dtype, np.integer):
        vals = np.nan_to_num(vals, nan=0, posinf=0, neginf=0).clip(0, 60000)
    seg = segment_hand(vals.astype(dtype), MSRA_INTRINSICS)
    assert isinstance(seg, HandSegment)
    assert seg.found == (seg.mask is not None)


def test_too_small_blob_is_no_hand():
    d = np.zeros((240, 320), np.float32)
    d[100:104, 100:104] = 500.0
    seg = segment_hand(d, MSRA_INTRINSICS)
    assert not seg.found
    assert 'mm^2' in seg.reason


def test_a_hand_sized_blob_of_a_few_pixels_is_no_hand():
    # A 16x7 image with a 12.8 px focal length: one pixel at 0.5 m covers 1500 mm^2, so a blob
    # of two pixels is hand-sized. Such crops of one to four pixels used to reach OpenCV calls
    # that take a 1x1 array for a scalar, and segment_hand raised (found by the tracker fuzz).
    rng = np.random.default_rng(0)
    depth = rng.uniform(0, 6000, (7, 16)).astype(np.uint16).astype(np.float32)
    tiny = Intrinsics(12.8, 12.8, 8.0, 3.5, 16, 7)
    seg = segment_hand(depth, tiny)
    assert not seg.found and 'pixels' in seg.reason
    bigger = np.zeros((40, 40), np.float32)
    bigger[10:14, 10:14] = 500.0                      # 16 pixels of 1500 mm^2: a hand's area
    seg = segment_hand(bigger, Intrinsics(12.8, 12.8, 20.0, 20.0, 40, 40))
    assert seg.found == (seg.mask is not None)
    assert not seg.found or seg.mask.sum() >= SegmentationParams().min_hand_pixels


def test_wall_only_is_no_hand():
    d = np.full((240, 320), 800.0, np.float32)
    seg = segment_hand(d, MSRA_INTRINSICS)
    assert not seg.found
    # The reason says what was there: all of the valid depth was one large structure.
    assert 'wider than a palm' in seg.reason


def test_integer_depth_accepted_and_params_used():
    intr = MSRA_INTRINSICS
    hand, arm, _ = synthetic_hand_mask(intr, 500.0)
    d = scene_depth(intr, hand, arm, 500.0).astype(np.uint16)
    assert segment_hand(d, intr).found
    seg = segment_hand(d, intr, SegmentationParams(max_depth_mm=400.0))
    assert not seg.found


@pytest.mark.parametrize('bad, match', [
    (np.zeros((4, 4, 3), np.float32), '2-D'),
    (np.zeros((240, 320), bool), 'dtype'),
    (np.zeros((240, 320), np.complex64), 'dtype'),
    ([[1.0, 2.0]], 'numpy array'),
])
def test_wrong_array_raises(bad, match):
    with pytest.raises(ImageDecodeError, match=match):
        segment_hand(bad, MSRA_INTRINSICS)


def test_synthetic_scene_iou():
    synth = pytest.importorskip('ihpe_ros.synth')
    frames = list(synth.generate_frames([8], 1, seed=3, scene=True))  # 17 gestures
    ious = []
    for fr in frames:
        seg = segment_hand(fr.depth_mm.astype(np.float32), fr.intrinsics)
        ious.append(iou(seg.mask, fr.mask) if seg.found else 0.0)
    ious = np.array(ious)
    # Measured on this set: mean 0.68, 13/17 >= 0.5 (on 153 frames of subject 8 with scene,
    # seeds 7-9: mean 0.77, 87 % >= 0.5). The nearest-blob-only version gave mean 0.5 here.
    assert ious.mean() > 0.6
    assert np.mean(ious >= 0.5) >= 0.7


def test_bare_arm_nearer_than_the_hand_loses_to_the_hand():
    intr = MSRA_INTRINSICS
    hand, arm, _ = synthetic_hand_mask(intr, 600.0, centre_uv=(130.0, 100.0))
    d = scene_depth(intr, hand, arm, 600.0, body_mm=None)
    # another arm hanging beside the body, 80 mm nearer than the hand, without fingers
    d[60:200, 270:300] = 520.0
    seg = segment_hand(d, intr)
    assert seg.found, seg.reason
    assert iou(seg.mask, hand) > 0.7
    assert not seg.mask[:, 270:].any()


def test_hand_whose_forearm_joins_a_table_is_found():
    intr = MSRA_INTRINSICS
    hand, arm, _ = synthetic_hand_mask(intr, 450.0, centre_uv=(160.0, 80.0))
    d = scene_depth(intr, hand, arm, 450.0, body_mm=None)
    # a table in the lower part of the image, receding upwards, nearer than the hand at the
    # bottom and touching the forearm in depth where the two meet
    vv = np.arange(intr.height, dtype=np.float32)[:, None] * np.ones((1, intr.width), np.float32)
    table = vv >= 170
    z_table = 540.0 - (vv - 170.0) * 3.0
    d = np.where(table & ~arm, z_table, d).astype(np.float32)
    assert d[table].min() < 450.0  # the table's near edge is nearer than the hand
    seg = segment_hand(d, intr)
    assert seg.found, seg.reason
    assert iou(seg.mask, hand) > 0.7
    assert not (seg.mask & table).any()


def test_plane_fit_and_rms_are_the_distance_to_the_best_plane():
    rng = np.random.default_rng(3)
    intr = MSRA_INTRINSICS
    u = rng.uniform(0, 320, 3000)
    v = rng.uniform(0, 240, 3000)
    # A tilted plane n . X = 420 mm seen through the camera: z = 420 / (n . ray).
    n = np.array([0.2, -0.8, 0.56])
    n /= np.linalg.norm(n)
    ray = np.stack([(u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy, np.ones_like(u)])
    z_plane = 420.0 / (n @ ray)
    noise = rng.normal(0.0, 0.7, u.size)

    def points(z):
        return surface_points_mm(u, v, z, intr.fx, intr.fy, intr.cx, intr.cy)

    assert np.allclose(points(z_plane), ray * z_plane)
    rms = plane_rms_mm(points(z_plane + noise))
    centred = points(z_plane + noise).T - points(z_plane + noise).mean(axis=1)
    reference = np.sqrt(np.linalg.eigvalsh(centred.T @ centred / len(centred))[0])
    assert rms == pytest.approx(reference, rel=1e-6)
    # Depth noise of 0.7 mm moves the points ~0.7 |n_z| mm off the plane.
    assert 0.3 < rms < 0.7
    assert plane_rms_mm(points(z_plane)) < 1e-3    # float rounding of a covariance ~1e5 mm^2
    centroid, normal = fit_plane(points(z_plane))
    assert abs(abs(normal @ n) - 1.0) < 1e-9 and abs(n @ centroid - 420.0) < 1e-6
    # Every 6th point gives the same answer to within the noise (the segmentation samples so).
    assert plane_rms_mm(points(z_plane + noise)[:, ::6]) == pytest.approx(rms, rel=0.15)
    assert plane_rms_mm(points(z_plane + 10.0 * np.sin(u / 15.0))) > 4.0
    assert plane_rms_mm(points(z_plane)[:, :2]) == np.inf


# Frames in which a patch of the table's near edge, cut off the rest of the table by dropouts and
# nearer than the hand, was taken for the hand (IoU 0; in the first, its blob also held the hand:
# IoU 0.11): (subject, seed, camera, gesture, frame). The first five are of the live-like
# evaluation set (``ihpe-ros evaluate --synthetic --scene --cameras both``, seed 8008); in the
# last two (a training subject's unseen frame, and subject 8 with another seed) the hand was
# found, but the band then moved to the table's speckle, which looked like fingers beyond it.
TABLE_PATCH_FRAMES = ((8, 8008, 'msra', '2', 2), (8, 8008, 'msra', 'MP', 0),
                      (8, 8008, 'realsense', 'I', 1), (8, 8008, 'realsense', 'RP', 4),
                      (8, 8008, 'realsense', 'Y', 0), (1, 77, 'realsense', '4', 0),
                      (8, 2, 'realsense', '1', 0))


@pytest.mark.parametrize('subject, seed, camera, gesture, k', TABLE_PATCH_FRAMES)
def test_a_flat_patch_nearer_than_the_hand_is_not_the_hand(subject, seed, camera, gesture, k):
    synth = pytest.importorskip('ihpe_ros.synth')
    from ihpe_ros.tracker import TrackerConfig, decimate

    seed, intr = (seed, MSRA_INTRINSICS) if camera == 'msra' else (seed + 7919, 'realsense')
    frame = list(synth.generate_frames([subject], k + 1, seed, intrinsics=intr, scene=True,
                                       gestures=[gesture]))[k]
    depth, intr = frame.depth_mm.astype(np.float32), frame.intrinsics
    factor = TrackerConfig().decimation_for(intr)
    truth = frame.mask[::factor, ::factor]
    if factor > 1:
        depth, intr = decimate(depth, intr, factor)
    without = segment_hand(depth, intr, SegmentationParams(max_flat_rms_mm=0.0))
    assert not without.found or iou(without.mask, truth) < 0.2
    seg = segment_hand(depth, intr)
    assert seg.found, seg.reason
    assert iou(seg.mask, truth) > 0.45


@pytest.mark.parametrize('width, focal, step', [
    (320, 192.6, 2), (320, 241.42, 2), (320, 190.0, 2), (320, 310.0, 2),  # 640x480, MSRA15
    (283, 140.33, 1),   # 848x480 decimated by 3: by the width (rounding 283 / 160 gave 2)
    (320, 160.0, 1),    # 1280x720 and 960x540 decimated to 320 columns: by the focal length
    (640, 385.2, 4), (400, 300.0, 2), (159, 500.0, 1), (3, 10.0, 1)])
def test_working_step_keeps_both_floors(width, focal, step):
    assert working_step(width, focal, 160, 90.0) == step
    # The largest such step: one more breaks a floor.
    assert width // (step + 1) < 160 or focal / (step + 1) < 90.0


# Frames at D4xx resolutions in which the blob search at half the tracker's resolution lost the
# hand (IoU 0 to 0.15: it kept the forearm's far end or a piece of the body); the working image's
# focal length was 70 or 80 pixels there. (camera, scene, gesture, frame), subject 8, seed 8008.
COARSE_LOSS_FRAMES = (('848x480:421', False, '5', 0), ('848x480:421', True, '5', 2),
                      ('848x480:421', True, 'MP', 0), ('1280x720:640', False, 'T', 0),
                      ('1280x720:640', True, 'T', 1), ('1280x720:640', True, 'Y', 2))


@pytest.mark.parametrize('camera, scene, gesture, k', COARSE_LOSS_FRAMES)
def test_hands_at_d4xx_resolutions_are_found_on_a_fine_enough_working_image(camera, scene,
                                                                            gesture, k):
    synth = pytest.importorskip('ihpe_ros.synth')
    from ihpe_ros.tracker import TrackerConfig, decimate

    size, _, focal = camera.partition(':')
    w, h = (int(x) for x in size.split('x'))
    f = float(focal)
    intr = Intrinsics(f, f, (w - 1) / 2.0, (h - 1) / 2.0, w, h)
    frame = list(synth.generate_frames([8], k + 1, 8008, intrinsics=intr, scene=scene,
                                       gestures=[gesture]))[k]
    factor = TrackerConfig().decimation_for(intr)
    depth, intr = decimate(frame.depth_mm.astype(np.float32), intr, factor)
    truth = frame.mask[::factor, ::factor]
    coarse = segment_hand(depth, intr, SegmentationParams(work_width=intr.width // 2,
                                                          min_work_focal_px=0.0))
    assert not coarse.found or iou(coarse.mask, truth) < 0.2
    seg = segment_hand(depth, intr)
    assert seg.found, seg.reason
    assert iou(seg.mask, truth) > 0.6


def _real_frames():
    if not REAL.is_dir():
        pytest.skip(f'real frames not found at {REAL}')
    out = []
    sr = Intrinsics(476.007, 476.007, 313.683, 242.755, 640, 480)
    for p in sorted((REAL / 'sr305_realsense').glob('*/*.png')):
        out.append((p, cv2.imread(str(p), cv2.IMREAD_UNCHANGED).astype(np.float32) / 8.0, sr))
    bh = REAL / 'bighand_sr300' / 'image_D00000030.png'
    if bh.exists():
        out.append((bh, cv2.imread(str(bh), cv2.IMREAD_UNCHANGED).astype(np.float32),
                    Intrinsics(475.07, 475.07, 315.94, 245.29, 640, 480)))
    if not out:
        pytest.skip(f'no real frames in {REAL}')
    return out


def test_real_frames_hand_without_body():
    for path, d, intr in _real_frames():
        seg = segment_hand(d, intr)
        assert seg.found, (path, seg.reason)
        # hand + cut forearm: small (< 25000 mm^2), never the body
        z = d[seg.mask]
        area = float(np.sum(z.astype(np.float64) ** 2)) / (intr.fx * intr.fy)
        assert 4000 < area < 25000, (path, area)
        assert seg.wrist_uv is not None, path


def _random_blobs(rng, h, w):
    m = np.zeros((h, w), np.uint8)
    for _ in range(int(rng.integers(0, 4))):
        c = (int(rng.integers(-5, w + 5)), int(rng.integers(-5, h + 5)))
        ax = (int(rng.integers(1, 20)), int(rng.integers(1, 20)))
        cv2.ellipse(m, c, ax, float(rng.uniform(0, 180)), 0, 360, 1, -1)
    return m.astype(bool)


def test_nonzero_matches_numpy():
    from ihpe_ros.segmentation import _nonzero
    rng = np.random.default_rng(3)
    for _ in range(50):
        m = _random_blobs(rng, int(rng.integers(1, 40)), int(rng.integers(1, 40)))
        yy, xx = _nonzero(m)
        want = np.nonzero(m)
        assert np.array_equal(yy, want[0]) and np.array_equal(xx, want[1])


def test_palm_from_mask_equals_the_transform_of_the_whole_image():
    """palm_from_mask works on the mask's box: same centre and radius as on the padded image."""
    rng = np.random.default_rng(4)
    for _ in range(100):
        m = _random_blobs(rng, int(rng.integers(5, 80)), int(rng.integers(5, 80)))
        uv, r = palm_from_mask(m)
        if not m.any():
            assert r == 0.0 and np.all(np.isnan(uv))
            continue
        padded = cv2.copyMakeBorder(m.view(np.uint8), 1, 1, 1, 1, cv2.BORDER_CONSTANT, value=0)
        dt = cv2.distanceTransform(padded, cv2.DIST_L2, 5)
        _, vmax, _, loc = cv2.minMaxLoc(dt)
        assert r == float(vmax)
        assert tuple(uv) == (loc[0] - 1, loc[1] - 1)


def test_finger_pieces_on_the_box_equal_those_on_the_whole_crop():
    from ihpe_ros.segmentation import _finger_pieces, _thin_parts
    params = SegmentationParams()
    rng = np.random.default_rng(6)
    for _ in range(60):
        region = _random_blobs(rng, int(rng.integers(5, 90)), int(rng.integers(5, 90)))
        z_ref = float(rng.uniform(300, 900))
        got = _finger_pieces(region, z_ref, 150.0, 150.0, params)
        thin = _thin_parts(region, params.finger_max_width_mm * 0.5 * (150.0 / z_ref))
        n, lab, st, _ = cv2.connectedComponentsWithStats(thin.view(np.uint8), connectivity=8)
        keep = st[:, cv2.CC_STAT_AREA] * (z_ref * z_ref) / (150.0 * 150.0) \
            >= params.min_finger_piece_mm2
        keep[0] = False
        assert np.array_equal(got, keep[lab])


def test_regrow_fingers_returns_a_new_mask():
    intr = MSRA_INTRINSICS
    hand, arm, _ = synthetic_hand_mask(intr, 450.0)
    depth = scene_depth(intr, hand, arm, 450.0)
    seg = segment_hand(depth, intr)
    assert seg.found
    before = seg.mask.copy()
    out = regrow_fingers(seg, depth, intr, SegmentationParams())
    assert out.mask is not seg.mask
    assert np.array_equal(seg.mask, before)
    # It only adds pixels.
    assert np.all(out.mask >= seg.mask)


def test_regrow_fingers_stays_in_the_disc_and_on_the_hand_side_of_the_wrist():
    """Regrowth into a flat band of depth: only within the reach and before the wrist line."""
    intr = Intrinsics(width=320, height=240, fx=290.0, fy=290.0, cx=160.0, cy=120.0)
    params = SegmentationParams()
    rng = np.random.default_rng(8)
    for _ in range(20):
        z = float(rng.uniform(350, 800))
        depth = np.full((240, 320), z, np.float32)
        mask = np.zeros((240, 320), bool)
        cu, cv_ = (float(x) for x in rng.uniform(60, 180, 2))
        mask[int(cv_) - 5:int(cv_) + 6, int(cu) - 5:int(cu) + 6] = True
        ang = float(rng.uniform(0, 2 * np.pi))
        fdir = np.array([np.cos(ang), np.sin(ang)], np.float32)
        wrist = np.array([cu, cv_], np.float32) + 12.0 * fdir
        seg = HandSegment(found=True, mask=mask, depth_ref_mm=z, wrist_uv=wrist,
                          forearm_dir_uv=fdir, palm_center_uv=np.array([cu, cv_], np.float32))
        out = regrow_fingers(seg, depth, intr, params)
        reach = params.regrow_reach_mm * intr.fx / z
        vv, uu = np.nonzero(out.mask & ~mask)
        assert vv.size > 0
        assert np.all(np.hypot(uu - cu, vv - cv_) <= reach + 1.0)
        assert np.all((uu - wrist[0]) * fdir[0] + (vv - wrist[1]) * fdir[1] <= 1.0)
        # Nearly all the band pixels of the disc on the hand side are added.
        dd = np.hypot(*np.meshgrid(np.arange(320) - cu, np.arange(240) - cv_))
        side = (np.arange(320)[None, :] - wrist[0]) * fdir[0] + \
            (np.arange(240)[:, None] - wrist[1]) * fdir[1]
        want = (dd <= reach - 1.0) & (side <= -1.0)
        assert np.all(out.mask[want])


def test_the_same_frame_gives_the_same_segment_twice():
    intr = MSRA_INTRINSICS
    hand, arm, _ = synthetic_hand_mask(intr, 450.0)
    depth = scene_depth(intr, hand, arm, 450.0)
    a, b = segment_hand(depth, intr), segment_hand(depth.copy(), intr)
    assert a.found and b.found
    assert np.array_equal(a.mask, b.mask)
    assert np.array_equal(a.palm_center_uv, b.palm_center_uv)


def _structures_reference(fg, dz, f, params):
    """The structure removal written from its definition, on the whole image."""
    fg8 = fg.view(np.uint8)
    dt = cv2.distanceTransform(fg8, cv2.DIST_L2, 3)
    r = np.float32(params.structure_radius_mm * f) / np.maximum(dz, np.float32(1.0))
    centre = fg & (dt >= r)
    if not centre.any():
        return fg, None
    _, blob = cv2.connectedComponents(fg8, connectivity=8, ltype=cv2.CV_32S)
    dc, lab = cv2.distanceTransformWithLabels((~centre).view(np.uint8), cv2.DIST_L2, 3,
                                              labelType=cv2.DIST_LABEL_PIXEL)
    thr = np.zeros(lab.max() + 1, np.float32)
    centre_blob = np.zeros(lab.max() + 1, np.int32)
    thr[lab[centre]] = r[centre] + np.float32(1.0)
    centre_blob[lab[centre]] = blob[centre]
    big = fg & (dc <= thr[lab]) & (centre_blob[lab] == blob)
    return fg & ~big, big


def _random_scene(rng, h=120, w=160):
    """Ellipses on slanted depth planes (some split by a gap): blobs with and without centres."""
    fg = np.zeros((h, w), np.uint8)
    dz = np.full((h, w), 1e6, np.float32)
    for _ in range(int(rng.integers(1, 6))):
        m = np.zeros((h, w), np.uint8)
        c = (int(rng.integers(0, w)), int(rng.integers(0, h)))
        ax = (int(rng.integers(3, 60)), int(rng.integers(3, 50)))
        cv2.ellipse(m, c, ax, float(rng.uniform(0, 180)), 0, 360, 1, -1)
        z0, gu, gv = rng.uniform(350, 1100), *rng.uniform(-3, 3, 2)
        zz = z0 + gu * (np.arange(w)[None, :] - c[0]) + gv * (np.arange(h)[:, None] - c[1])
        dz = np.where(m > 0, np.clip(zz, 200, 1200), dz).astype(np.float32)
        fg |= m
        if rng.random() < 0.5:
            cv2.line(fg, (int(rng.integers(0, w)), 0), (int(rng.integers(0, w)), h), 0,
                     int(rng.integers(1, 3)))
    return fg.astype(bool), dz


def test_structure_removal_equals_its_definition():
    """The cropped, shortcut removal gives the pixels of the whole-image definition."""
    from ihpe_ros.segmentation import _drop_big_structures
    params = SegmentationParams()
    rng = np.random.default_rng(11)
    removed = 0
    for _ in range(60):
        fg, dz = _random_scene(rng)
        got, got_big = _drop_big_structures(fg, dz, 120.0, params)
        want, want_big = _structures_reference(fg, dz, 120.0, params)
        assert np.array_equal(got, want)
        assert (got_big is None) == (want_big is None)
        if want_big is not None:
            assert np.array_equal(got_big, want_big)
            removed += 1
    assert removed > 30


def test_one_blob_fast_path_equals_the_per_blob_test():
    """One blob holding all the disk centres: the fast path removes the general path's pixels."""
    from ihpe_ros.segmentation import (
        _centres_box,
        _disk_centres,
        _near_centres_in_one_blob,
        _near_centres_in_own_blobs,
        _nearest_centre,
    )
    rng = np.random.default_rng(14)
    checked = 0
    for _ in range(80):
        fg, dz = _random_scene(rng)
        fg8 = fg.view(np.uint8)
        disks = _disk_centres(fg8, dz, np.float32(50.0 * 120.0), None)
        if disks is None:
            continue
        centres, r_c = disks
        _, blob = cv2.connectedComponents(fg8, connectivity=8, ltype=cv2.CV_32S)
        blob_c = blob.ravel()[centres]
        if blob_c.min() != blob_c.max():
            continue
        sl, c_box = _centres_box(centres, r_c, fg.shape)
        dc, near_lab, lab_c = _nearest_centre(c_box, fg8[sl].shape)
        thr_c = r_c + np.float32(1.0)
        in_blob = (blob[sl] == blob_c[0]).view(np.uint8)
        fast = _near_centres_in_one_blob(dc, near_lab, lab_c, thr_c, in_blob)
        general = _near_centres_in_own_blobs(dc, near_lab, lab_c, thr_c, blob_c, blob[sl],
                                             fg8[sl])
        assert fast.dtype == np.uint8 and np.array_equal(fast, general)
        assert fast.reshape(-1)[c_box].all()
        checked += 1
    assert checked > 10


def test_grown_crops_equal_two_dilations():
    from ihpe_ros.segmentation import _grown_crop, _grown_crops
    rng = np.random.default_rng(12)
    for _ in range(60):
        m = _random_blobs(rng, int(rng.integers(5, 60)), int(rng.integers(5, 60)))
        h, w = m.shape
        y0, x0 = int(rng.integers(0, h)), int(rng.integers(0, w))
        sl = (slice(y0, int(rng.integers(y0 + 1, h + 1))),
              slice(x0, int(rng.integers(x0 + 1, w + 1))))
        radius = int(rng.integers(0, 5))
        one, grown = _grown_crops(m, sl, radius)
        assert np.array_equal(one, _grown_crop(m, sl, 1))
        assert np.array_equal(grown, _grown_crop(m, sl, radius))


def test_regrow_of_one_piece_equals_the_general_case():
    """Regrowth told that the mask is one piece (the segmenter's case) adds the same pixels."""
    from ihpe_ros.segmentation import _regrow_into
    params = SegmentationParams()
    rng = np.random.default_rng(13)
    checked = 0
    for _ in range(12):
        intr = MSRA_INTRINSICS
        z = float(rng.uniform(350, 700))
        hand, arm, _ = synthetic_hand_mask(intr, z, centre_uv=tuple(rng.uniform(120, 200, 2)),
                                           angle_deg=float(rng.uniform(-30, 30)))
        depth = scene_depth(intr, hand, arm, z, rng=rng, noise_mm=3.0)
        seg = segment_hand(depth, intr, replace(params, regrow_reach_mm=0.0))
        if not seg.found:
            continue
        args = (seg.depth_ref_mm, seg.palm_center_uv, seg.wrist_uv, seg.forearm_dir_uv, depth,
                intr, params)
        a, b = seg.mask.copy(), seg.mask.copy()
        assert _regrow_into(a, *args) == _regrow_into(b, *args, seg.bbox)
        assert np.array_equal(a, b)
        checked += 1
    assert checked >= 8
