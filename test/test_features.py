# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Tests of the depth-difference features."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from ihpe_ros.camera import Intrinsics
from ihpe_ros.features import (
    BACKGROUND_MM,
    pad_feature_image,
    pixel_features,
    pose_indexed_features,
    prepare_feature_image,
    random_offset_pairs,
    random_pose_features,
    read_feature_image,
)


def _ramp(h: int = 40, w: int = 50) -> np.ndarray:
    """Depth that encodes the pixel: 1000 + 10 * u + 1000 * v... kept in a plane-like ramp."""
    v, u = np.mgrid[0:h, 0:w]
    return (300.0 + u + 100.0 * v).astype(np.float32)


def test_prepare_feature_image_background_and_mask():
    depth = np.array([[0, 500], [600, 700]], dtype=np.uint16)
    mask = np.array([[True, True], [False, True]])
    image = prepare_feature_image(depth, mask)
    assert image.dtype == np.float32
    assert_allclose(image, [[BACKGROUND_MM, 500], [BACKGROUND_MM, 700]])
    assert_allclose(prepare_feature_image(depth), [[BACKGROUND_MM, 500], [600, 700]])


@pytest.mark.parametrize('dtype', [np.float32, np.float64, np.uint16, np.int32])
def test_prepare_feature_image_equals_its_definition(dtype):
    rng = np.random.default_rng(2)
    depth = (rng.random((30, 40)) * 1200 - 200).astype(dtype)
    if depth.dtype.kind == 'f':
        depth[0, :5] = [np.nan, np.inf, -np.inf, -0.0, 1e-50]
    mask = rng.random((30, 40)) < 0.6
    image32 = depth.astype(np.float32)
    for m in (None, mask, mask.astype(np.uint8)):
        keep = np.isfinite(image32) & (image32 > 0) & (True if m is None else m.astype(bool))
        expected = np.where(keep, image32, np.float32(BACKGROUND_MM))
        image = prepare_feature_image(depth, m)
        assert image.dtype == np.float32 and not np.shares_memory(image, depth)
        np.testing.assert_array_equal(image, expected)


def test_prepare_feature_image_rejects_bad_shapes():
    with pytest.raises(ValueError, match='mask shape'):
        prepare_feature_image(np.ones((3, 3)), np.ones((2, 3), bool))
    with pytest.raises(ValueError, match=r'\(H, W\)'):
        prepare_feature_image(np.ones(3))


def test_random_offset_pairs_in_disc_and_seeded():
    a = random_offset_pairs(1000, 50.0, np.random.default_rng(3), p_zero=0.5)
    b = random_offset_pairs(1000, 50.0, np.random.default_rng(3), p_zero=0.5)
    assert a.shape == (1000, 2, 2) and a.dtype == np.float32
    assert_allclose(a, b)
    assert np.linalg.norm(a, axis=-1).max() <= 50.0 + 1e-4
    zero = np.all(a[:, 1] == 0, axis=1).mean()
    assert 0.4 < zero < 0.6


def test_pixel_features_value_and_depth_scaling():
    image = _ramp()
    pixels = np.array([[10, 10], [20, 5]])
    depth = np.array([500.0, 1000.0])
    # Offsets in pixel*mm: 1000 pixel*mm = 2 px at 500 mm, 1 px at 1000 mm.
    offsets = np.array([[[1000.0, 0.0], [0.0, 0.0]], [[0.0, 1000.0], [0.0, -1000.0]]])
    f = pixel_features(image, pixels, depth, offsets)
    assert f.shape == (2, 2) and f.dtype == np.float32
    assert_allclose(f[:, 0], [2.0, 1.0])
    assert_allclose(f[:, 1], [400.0, 200.0])


def test_pixel_features_out_of_image_and_focal_scaling():
    image = _ramp()
    pixels = np.array([[0, 0]])
    offsets = np.array([[[-10.0, 0.0], [0.0, 0.0]], [[10.0, 0.0], [0.0, 0.0]]])
    f = pixel_features(image, pixels, np.array([500.0]), offsets, focal_px=500.0)
    assert_allclose(f[0, 0], BACKGROUND_MM - 300.0)     # 10 px to the left: outside
    assert_allclose(f[0, 1], 10.0)                       # 10 mm * 500 px / 500 mm = 10 px


def test_pixel_features_rejects_bad_shapes():
    with pytest.raises(ValueError, match='offsets'):
        pixel_features(_ramp(), np.zeros((3, 2), int), np.ones(3), np.zeros((4, 2)))
    with pytest.raises(ValueError, match='depth_at_pixels'):
        pixel_features(_ramp(), np.zeros((3, 2), int), np.ones(2), np.zeros((4, 2, 2)))


def test_pose_indexed_features_metric_rotation_and_lazy():
    intr = Intrinsics(200.0, 200.0, 25.0, 20.0, 50, 40)
    image = _ramp()
    # A joint at 400 mm straight at pixel (25, 20); 10 mm = 5 px there.
    joints = np.array([[[0.0, 0.0, 400.0]], [[0.0, 0.0, 400.0]]])
    angles = np.array([0.0, np.pi / 2])
    joint = np.array([0, 0, 0])
    offsets = np.array([[[10.0, 0.0], [0.0, 0.0]],
                        [[0.0, 0.0], [0.0, 0.0]],
                        [[0.0, 0.0], [0.0, 0.0]]], dtype=np.float32)
    use_ref = np.array([False, True, False])
    f = pose_indexed_features(image, intr, joints, angles, joint, offsets, use_ref)
    assert f.shape == (2, 3)
    assert_allclose(f[0, 0], 5.0)                       # +5 px in u
    assert_allclose(f[1, 0], 500.0)                     # rotated by 90 deg: +5 px in v
    centre = image[20, 25]
    assert_allclose(f[:, 1], centre - 400.0)            # reference-depth feature
    assert_allclose(f[:, 2], 0.0)
    lazy = pose_indexed_features(image, intr, joints, angles, joint, offsets, use_ref,
                                 sample_idx=np.array([1, 0, 1]))
    assert_allclose(lazy, [f[1, 0], f[0, 1], f[1, 2]])


def test_pose_indexed_features_same_metric_probe_on_other_camera():
    """The same 3D surface seen by two cameras gives the same features (metric offsets)."""
    def render(intr: Intrinsics) -> np.ndarray:
        # A tilted plane z = 400 + 0.5 x (mm) seen through ``intr``.
        v, u = np.mgrid[0:intr.height, 0:intr.width].astype(np.float64)
        a = (u - intr.cx) / intr.fx
        return (400.0 / (1.0 - 0.5 * a)).astype(np.float32)

    rng = np.random.default_rng(0)
    bank = random_pose_features(200, 1, 40.0, rng)
    joints = np.array([[[0.0, 0.0, 400.0]]])
    values = []
    for intr in (Intrinsics(241.42, 241.42, 160, 120, 320, 240),
                 Intrinsics(600.0, 600.0, 320, 240, 640, 480)):
        values.append(pose_indexed_features(render(intr), intr, joints, np.zeros(1),
                                            bank['joint'], bank['offsets'],
                                            bank['use_ref_depth']))
    # Rounding to the pixel grid differs; on a smooth plane the error stays ~1 px * slope.
    assert np.abs(values[0] - values[1]).max() < 2.0


def test_single_sample_fast_path_equals_general_path():
    rng = np.random.default_rng(4)
    intr = Intrinsics(241.42, 241.42, 160.0, 120.0, 320, 240)
    image = pad_feature_image(_ramp(240, 320) / 10.0)
    bank = random_pose_features(300, 4, 60.0, rng)
    joints = np.array([[[-20.0, 10.0, 420.0], [5.0, -30.0, 400.0], [30.0, 0.0, 410.0],
                        [0.0, 40.0, 390.0]]])
    angle = np.array([0.7])
    one = pose_indexed_features(image, intr, joints, angle, bank['joint'], bank['offsets'],
                                bank['use_ref_depth'], padded=True)
    two = pose_indexed_features(image, intr, np.repeat(joints, 2, axis=0), np.repeat(angle, 2),
                                bank['joint'], bank['offsets'], bank['use_ref_depth'],
                                padded=True)
    assert one.shape == (1, 300)
    assert_allclose(two, np.repeat(one, 2, axis=0), atol=1e-3)


def test_padded_reads_equal_bounds_checked_reads():
    image = _ramp()
    u = np.array([-3.0, -0.6, -0.5, 0.0, 49.4, 49.5, 80.0, 10.2])
    v = np.array([0.0, 5.0, 5.0, 39.5, 39.0, 2.0, 2.0, -0.51])
    got = read_feature_image(pad_feature_image(image), u, v, padded=True)
    expected = []
    for uu, vv in zip(u, v):
        ui, vi = int(np.floor(uu + 0.5)), int(np.floor(vv + 0.5))
        inside = 0 <= ui < 50 and 0 <= vi < 40
        expected.append(image[vi, ui] if inside else BACKGROUND_MM)
    assert_allclose(got, expected)
    assert_allclose(read_feature_image(image, u, v), expected)


def test_batched_pose_indexed_features_equal_one_sample_at_a_time():
    """The batched path (several starts, training) reads what the one-sample path reads, for
    float32 and float64 offsets, with one angle per sample or one for all."""
    rng = np.random.default_rng(4)
    intr = Intrinsics(240.0, 240.0, 40.0, 30.0, 80, 60)
    image = (400.0 + 50.0 * rng.random((60, 80))).astype(np.float32)
    joints = np.stack([np.column_stack([rng.normal(0, 20, 21), rng.normal(0, 20, 21),
                                        rng.uniform(350, 450, 21)]) for _ in range(4)])
    angles = rng.uniform(-1.0, 1.0, 4)
    bank = random_pose_features(300, 21, 60.0, rng)
    for offsets in (bank['offsets'].astype(np.float32), bank['offsets'].astype(np.float64)):
        batch = pose_indexed_features(image, intr, joints, angles, bank['joint'], offsets,
                                      bank['use_ref_depth'])
        for k in range(4):
            one = pose_indexed_features(image, intr, joints[k:k + 1], angles[k:k + 1],
                                        bank['joint'], offsets, bank['use_ref_depth'])
            np.testing.assert_array_equal(batch[k], one[0])
    # A float64 probe just short of a pixel edge (2.4999999999 px) is read, as everywhere, at
    # its float32 rounding (2.5: the next pixel).
    edge_image = np.arange(100, dtype=np.float32).reshape(10, 10)
    camera = Intrinsics(500.0, 500.0, 0.0, 0.0, 8, 8)
    at_500 = np.zeros((2, 1, 3))
    at_500[..., 2] = 500.0
    near_edge = np.array([[[2.4999999999, 0.0], [0.0, 0.0]]])
    both = pose_indexed_features(edge_image, camera, at_500, np.zeros(2), np.array([0]),
                                 near_edge, np.array([False]), padded=True)
    one = pose_indexed_features(edge_image, camera, at_500[:1], np.zeros(1), np.array([0]),
                                near_edge, np.array([False]), padded=True)
    np.testing.assert_array_equal(both, np.repeat(one, 2, axis=0))
    shared = pose_indexed_features(image, intr, joints, angles[:1], bank['joint'],
                                   bank['offsets'], bank['use_ref_depth'])
    np.testing.assert_array_equal(shared, pose_indexed_features(
        image, intr, joints, np.repeat(angles[:1], 4), bank['joint'], bank['offsets'],
        bank['use_ref_depth']))


def test_prepare_feature_image_into_a_given_image_is_the_same_image():
    from ihpe_ros.features import BACKGROUND_MM, prepare_feature_image

    rng = np.random.default_rng(5)
    depth = rng.uniform(-50, 900, (7, 9)).astype(np.float32)
    depth[0, :3] = [np.nan, np.inf, -np.inf]
    mask = rng.random((7, 9)) < 0.6
    fresh = prepare_feature_image(depth, mask)
    out = np.full((11, 12), np.float32(BACKGROUND_MM), np.float32)
    view = out[2:9, 1:10]                       # a crop of a bigger image, as voting writes it
    assert prepare_feature_image(depth, mask, out=view) is view
    np.testing.assert_array_equal(view, fresh)
    assert (out[:2] == np.float32(BACKGROUND_MM)).all()
    with pytest.raises(ValueError, match='float32 image of shape'):
        prepare_feature_image(depth, mask, out=np.zeros((7, 9)))
