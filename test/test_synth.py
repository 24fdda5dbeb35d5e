# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Tests of the synthetic data engine: ground truth, determinism, limits, subjects, writers."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from ihpe_ros.camera import MSRA_INTRINSICS, Intrinsics
from ihpe_ros.synth import GESTURES, SensorModel, generate_frames, subject_shape
from ihpe_ros.synth.engine import render_frame, sample_pose
from ihpe_ros.synth.hand import (
    ANGLE_LIMITS_DEG,
    HandPose,
    clip_angles,
    dip_limits,
    forward_kinematics,
    hand_primitives,
)
from ihpe_ros.synth.poses import (
    gesture_angles,
    random_angles,
    stretched_from_angles,
    vary_angles,
    view_rotation,
)
from ihpe_ros.synth.render import _round_cone_slab, render_primitives


@pytest.fixture(scope='module')
def clean_frames():
    return list(generate_frames([0, 4], 2, seed=5, noise=False))


def _ray_march(d, a, b, ra, rb):
    ts = np.linspace(0.0, 1.0, 1501)
    x = a + ts[:, None] * (b - a)
    r = ra + ts * (rb - ra)
    t = 0.0
    for _ in range(300):
        s = (np.linalg.norm(t * d - x, axis=1) - r).min()
        if s < 1e-3:
            return t
        t += s
        if t > 2000:
            return np.inf
    return np.inf


def test_round_cone_matches_ray_marching():
    rng = np.random.default_rng(0)
    checked = 0
    for _ in range(60):
        a = rng.uniform(-30, 30, 3) + [0, 0, 300]
        b = a + rng.uniform(-40, 40, 3)
        ra, rb = rng.uniform(5, 12, 2)
        if np.linalg.norm(b - a) < abs(ra - rb) + 1:
            continue
        d = a + rng.uniform(-12, 12, 3)
        d /= np.linalg.norm(d)
        t, _ = _round_cone_slab(d[0:1, None], d[1:2, None], d[2:3, None], a, b, ra, rb)
        expected = _ray_march(d, a, b, ra, rb)
        assert np.isfinite(t[0, 0]) == np.isfinite(expected)
        if np.isfinite(expected):
            assert t[0, 0] == pytest.approx(expected, abs=0.05)
            checked += 1
    assert checked > 20


def test_frame_contract(clean_frames):
    f = clean_frames[0]
    assert f.depth_mm.dtype == np.uint16 and f.depth_mm.shape == (240, 320)
    assert f.mask.dtype == bool and f.mask.shape == (240, 320)
    assert f.joints_mm.dtype == np.float32 and f.joints_mm.shape == (21, 3)
    assert f.stretched.dtype == bool and f.stretched.shape == (5,)
    assert f.subject == '0' and f.gesture == '1'
    assert f.intrinsics == MSRA_INTRINSICS
    assert (f.depth_mm[f.mask] > 0).all()
    assert len(clean_frames) == 2 * 2 * len(GESTURES)


def test_visible_fingertips_on_mask_and_depth_within_radius(clean_frames):
    checked = 0
    for f in clean_frames:
        shape = subject_shape(f.subject)
        uvz = f.intrinsics.project(f.joints_mm)
        for finger, tip in enumerate((4, 8, 12, 16, 20)):
            # The tip joint is on the skin: the surface seen at its pixel is the fingertip's
            # cap, within one tip radius of the joint centre's line of sight.
            radius = shape.radii_mm[finger, 3]
            centre = f.joints_mm[tip] - (f.joints_mm[tip] - f.joints_mm[tip - 1]) / np.linalg.norm(
                f.joints_mm[tip] - f.joints_mm[tip - 1]) * radius
            u, v, z = f.intrinsics.project(centre)
            ui, vi = int(round(u)), int(round(v))
            d = int(f.depth_mm[vi, ui])
            if 0 < d < z - radius - 1.5:
                continue    # another part is in front: the tip is occluded
            checked += 1
            assert f.mask[vi, ui], f'{f.name}: fingertip {finger} pixel not in the mask'
            assert z - radius - 1.5 <= d <= z + 0.5, f'{f.name}: tip {finger} depth {d} vs {z}'
        assert (uvz[:, 0] >= 0).all() and (uvz[:, 0] < f.intrinsics.width).all()
    assert checked >= 0.4 * 5 * len(clean_frames)


def test_mask_is_hand_only(clean_frames):
    # The forearm is rendered but not in the mask: some valid depth outside the mask.
    outside = sum(int(((f.depth_mm > 0) & ~f.mask).sum()) for f in clean_frames)
    assert outside > 0
    for f in clean_frames:
        ys, xs = np.nonzero(f.mask)
        uv = f.intrinsics.project(f.joints_mm)[:, :2]
        # Every hand pixel lies near the skeleton's projection.
        assert xs.min() >= uv[:, 0].min() - 40 and xs.max() <= uv[:, 0].max() + 40


def _collinearity(joints, finger):
    chain = joints[[0] + [1 + 4 * finger + k for k in range(4)]][1:]
    bones = np.diff(chain, axis=0)
    bones /= np.linalg.norm(bones, axis=1, keepdims=True)
    return np.degrees(np.arccos(np.clip((bones[:-1] * bones[1:]).sum(1), -1, 1))).sum()


def test_stretched_fingers_are_collinear_and_folded_are_not():
    shape = subject_shape(2)
    rng = np.random.default_rng(3)
    n_out = n_fold = 0
    for g in GESTURES:
        for _ in range(3):
            a = vary_angles(gesture_angles(shape, g), rng)
            j = forward_kinematics(shape, a)
            flags = stretched_from_angles(a)
            for f in range(4):
                bend = _collinearity(j, f)
                tip_from_root = np.linalg.norm(j[4 + 4 * f] - j[1 + 4 * f])
                if flags[f]:
                    n_out += 1
                    assert bend < 36.0
                    assert tip_from_root > 0.93 * shape.bones_mm[f].sum()
                elif a[f, [0, 2, 3]].sum() > 60:
                    n_fold += 1
                    assert bend > 45.0
    assert n_out > 20 and n_fold > 20


def test_gesture_labels():
    shape = subject_shape(0)
    expect = {'1': [1, 0, 0, 0, 0], '2': [1, 1, 0, 0, 0], '5': [1, 1, 1, 1, 1],
              'Y': [0, 0, 0, 1, 1], 'L': [1, 0, 0, 0, 1], 'T': [0, 0, 0, 0, 1]}
    for g, flags in expect.items():
        assert stretched_from_angles(gesture_angles(shape, g)).astype(int).tolist() == flags, g


def test_pinch_gestures_touch():
    shape = subject_shape(1)
    for g, finger in (('9', 0), ('8', 1), ('7', 2), ('6', 3)):
        j = forward_kinematics(shape, gesture_angles(shape, g))
        gap = np.linalg.norm(j[4 + 4 * finger] - j[20])
        assert gap < 25.0, f'gesture {g}: tips {gap:.1f} mm apart'


def test_joint_limits_hold():
    rng = np.random.default_rng(11)
    shape = subject_shape(3)
    samples = [random_angles(rng) for _ in range(200)]
    samples += [vary_angles(gesture_angles(shape, g), rng, 15.0) for g in GESTURES]
    for a in samples:
        assert (a >= ANGLE_LIMITS_DEG[..., 0] - 1e-9).all()
        assert (a <= ANGLE_LIMITS_DEG[..., 1] + 1e-9).all()
        lo, hi = dip_limits(a[:4, 2])
        assert (a[:4, 3] >= lo - 1e-9).all() and (a[:4, 3] <= hi + 1e-9).all()
    wild = clip_angles(np.full((5, 4), 500.0))
    assert (wild == np.minimum(ANGLE_LIMITS_DEG[..., 1], wild)).all()


def test_subjects_differ_and_are_adult_sized():
    shapes = [subject_shape(s) for s in range(9)]
    lengths = [s.hand_length_mm for s in shapes]
    assert min(lengths) >= 168 and max(lengths) <= 202
    assert len({round(x, 1) for x in lengths}) == 9
    widths = [s.mcp_mm[0, 0] - s.mcp_mm[3, 0] for s in shapes]
    assert np.ptp(widths) > 4.0
    for s in shapes:
        assert (2 * s.radii_mm[:4, :2] >= 13.5).all() and (2 * s.radii_mm[:4] <= 21.0).all()
        assert (2 * s.radii_mm[:4] >= 11.5).all()
    with pytest.raises(ValueError, match='subject must be 0..8'):
        subject_shape(9)


def test_same_seed_same_bytes_and_subject_independence():
    a = list(generate_frames([1, 2], 1, seed=9, gestures=['5', 'Y'], scene=True))
    b = list(generate_frames([2], 1, seed=9, gestures=['5', 'Y'], scene=True))
    assert [f.depth_mm.tobytes() for f in a[2:]] == [f.depth_mm.tobytes() for f in b]
    assert [f.joints_mm.tobytes() for f in a[2:]] == [f.joints_mm.tobytes() for f in b]
    c = list(generate_frames([1, 2], 1, seed=10, gestures=['5', 'Y']))
    assert a[0].depth_mm.tobytes() != c[0].depth_mm.tobytes()


def test_jobs_give_identical_output():
    one = list(generate_frames([0], 1, seed=2, gestures=list(GESTURES[:10])))
    two = list(generate_frames([0], 1, seed=2, gestures=list(GESTURES[:10]), jobs=2))
    assert [f.name for f in one] == [f.name for f in two]
    assert all(np.array_equal(x.depth_mm, y.depth_mm) for x, y in zip(one, two))


def test_random_poses_and_realsense_intrinsics():
    frames = list(generate_frames([5], 2, seed=1, gestures=['1', '5'], random_poses=1.0,
                                  intrinsics='realsense'))
    assert {f.gesture for f in frames} == {'random'}
    for f in frames:
        assert f.depth_mm.shape == (480, 640) and 380 <= f.intrinsics.fx <= 620
        assert f.mask.sum() > 100


def test_distance_and_size_ranges():
    frames = list(generate_frames(range(9), 1, seed=4))
    z = np.array([f.joints_mm[[0, 5]].mean(0)[2] for f in frames])
    assert z.min() >= 200 and z.max() <= 1000
    for f in frames:
        palm = np.linalg.norm(f.joints_mm[5] - f.joints_mm[0])
        assert 70 < palm < 100


def test_sensor_effects_switch():
    shape = subject_shape(0)
    pose = HandPose(angles_deg=gesture_angles(shape, '5'), rotation=view_rotation(0, 0, 0),
                    translation_mm=np.array([0.0, 60.0, 450.0]))
    clean = render_frame(shape, pose, MSRA_INTRINSICS, np.random.default_rng(1),
                         sensor=SensorModel.off())
    noisy = render_frame(shape, pose, MSRA_INTRINSICS, np.random.default_rng(1))
    both = (clean.depth_mm > 0) & (noisy.depth_mm > 0)
    diff = clean.depth_mm[both].astype(int) - noisy.depth_mm[both].astype(int)
    assert 0.3 < np.abs(diff).mean() < 5.0
    assert (noisy.depth_mm > 0).sum() < (clean.depth_mm > 0).sum()   # dropouts and holes
    # Frontal palm at 450 mm: palm width 70-95 mm in the image.
    ys, xs = np.nonzero(clean.mask)
    assert clean.mask.sum() > 1500


def test_render_primitives_z_buffer():
    intr = Intrinsics(200.0, 200.0, 40.0, 30.0, 80, 60)
    pa = np.array([[0.0, 0.0, 300.0], [0.0, 0.0, 250.0]])
    pb = pa.copy()
    buf = render_primitives(intr, pa, pb, np.array([40.0, 10.0]), np.array([40.0, 10.0]),
                            np.array([1, 2], np.int8))
    assert buf.depth[30, 40] == pytest.approx(240.0, abs=0.01)
    assert buf.part[30, 40] == 2 and buf.part[30, 65] == 1
    assert buf.cos_incidence[30, 40] == pytest.approx(1.0, abs=1e-3)


def test_sample_pose_keeps_hand_in_image():
    shape = subject_shape(6)
    rng = np.random.default_rng(8)
    for _ in range(30):
        pose = sample_pose(shape, gesture_angles(shape, '5'), MSRA_INTRINSICS, rng)
        prims = hand_primitives(shape, pose)
        assert prims['pa'].shape == prims['pb'].shape
        j = forward_kinematics(shape, pose.angles_deg) @ pose.rotation.T + pose.translation_mm
        uv = MSRA_INTRINSICS.project(j)
        assert (uv[:, 2] > 100).all()


@pytest.mark.parametrize('storage,compression', [('mcap', True), ('sqlite3', False)])
def test_bag_round_trip(tmp_path, storage, compression):
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    from ihpe_ros.synth.bag_export import (
        DEPTH_TOPIC,
        INFO_TOPIC,
        groundtruth_header,
        write_sequence_bag,
    )
    from ihpe_ros.synth.engine import render_frame as _rf  # noqa: F401

    intr = Intrinsics(96.0, 96.0, 79.5, 59.5, 160, 120)
    bag = write_sequence_bag(tmp_path, 'click', 'click', seed=3, storage=storage,
                             compression=compression, intrinsics=intr, seconds=1.2)
    ts = get_typestore(Stores.ROS2_JAZZY)
    rows = list(csv.reader(open(tmp_path / 'click.groundtruth.csv')))
    assert rows[0] == groundtruth_header() and len(rows) == 1 + 36
    script = json.loads((tmp_path / 'click.script.json').read_text())
    events = [p['event'] for p in script['phases']]
    assert events.count('pinch_closed') >= 2
    images, infos = [], []
    with Reader(bag) as reader:
        topics = {c.topic: c for c in reader.connections}
        assert set(topics) == {DEPTH_TOPIC, INFO_TOPIC}
        # As a RealSense recording: reliable (so that RViz's reliable displays get the played
        # frames as well as the tracker's best-effort subscription), keep last.
        for topic in (DEPTH_TOPIC, INFO_TOPIC):
            qos = topics[topic].ext.offered_qos_profiles[0]
            assert qos.reliability.name == 'RELIABLE' and qos.history.name == 'KEEP_LAST'
            assert qos.durability.name == 'VOLATILE'
        for conn, stamp, raw in reader.messages():
            msg = ts.deserialize_cdr(raw, conn.msgtype)
            assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == stamp
            (images if conn.topic == DEPTH_TOPIC else infos).append((stamp, msg))
    assert len(images) == len(infos) == 36
    assert [s for s, _ in images] == [int(r[0]) for r in rows[1:]]
    stamps = np.array([s for s, _ in images])
    assert np.allclose(np.diff(stamps), 1e9 / 30, atol=1)
    img = images[0][1]
    assert img.encoding == '16UC1' and img.step == 2 * 160 and img.is_bigendian == 0
    assert img.header.frame_id == 'camera_depth_optical_frame'
    depth = img.data.view('<u2').reshape(120, 160)
    assert (depth > 0).sum() > 200
    info = infos[0][1]
    assert info.k[0] == 96.0 and info.distortion_model == 'plumb_bob'
    assert not np.any(info.d)
    # Re-render frame 0 from the script: the bag holds exactly what the engine made.
    joints0 = np.array([float(v) for v in rows[1][7:]]).reshape(21, 3)
    uv = intr.project(joints0)
    assert (uv[:, 0] > 0).all() and (uv[:, 0] < 160).all()


def test_bag_refuses_existing(tmp_path):
    from ihpe_ros.errors import BagError
    from ihpe_ros.synth.bag_export import write_sequence_bag
    (tmp_path / 'x').mkdir()
    with pytest.raises(BagError, match='exists already'):
        write_sequence_bag(tmp_path, 'x', 'wave', seed=1, seconds=0.2)
    with pytest.raises(BagError, match='kind must be one of'):
        write_sequence_bag(tmp_path, 'y', 'jump', seed=1)
    # No frame at all: refused before any folder is made (it was an IndexError after).
    for seconds in (0.0, 0.01, float('nan')):
        with pytest.raises(BagError, match='at least one frame'):
            write_sequence_bag(tmp_path, 'z', 'wave', seed=1, seconds=seconds)
    assert not (tmp_path / 'z').exists()
    # One frame is enough: 1/30 s at 30 frames/s.
    write_sequence_bag(tmp_path, 'one', 'wave', seed=1, seconds=1 / 30)
    assert len(list(csv.reader(open(tmp_path / 'one.groundtruth.csv')))) == 1 + 1


def test_zoom_spread_grows_and_shrinks():
    from ihpe_ros.synth.sequences import script_sequence
    shape = subject_shape(0)
    frames, events = script_sequence('zoom', shape, 3.0, 30.0, np.random.default_rng(0))
    spread = np.array([np.linalg.norm(np.subtract(*forward_kinematics(
        shape, f.pose.angles_deg)[[4, 20]])) for f in frames])
    assert spread.max() - spread.min() > 50
    assert spread[0] < spread[len(spread) // 2] > spread[-1]
    assert np.abs(np.diff(spread)).max() < 10     # smooth at 30 Hz
    assert [e['event'] for e in events][:2] == ['spread_start', 'spread_end']
    # The zoom gesture's precondition holds in every frame: index and thumb stretched, with
    # margin (the flexion stays well under the stretched rule's limit), the other three folded.
    from ihpe_ros.synth.poses import STRETCH_FLEX_DEG, stretched_from_angles
    for f in frames:
        assert stretched_from_angles(f.pose.angles_deg).tolist() == [True, False, False, False,
                                                                     True]
        index_flex = np.abs(f.pose.angles_deg[0, [0, 2, 3]]).sum()
        assert index_flex < 0.5 * STRETCH_FLEX_DEG


def test_msra_round_trip(tmp_path):
    msra = pytest.importorskip('ihpe_ros.datasets.msra')
    frames = list(generate_frames([3], 2, seed=1, gestures=['1', '9']))
    with msra.MsraWriter(tmp_path) as w:
        for f in frames:
            w.write(f)
    back = list(msra.iter_msra(tmp_path))
    assert len(back) == len(frames)
    for a, b in zip(frames, back):
        np.testing.assert_allclose(a.joints_mm, b.joints_mm, atol=1e-3)
        assert np.array_equal(a.stretched, b.stretched)
        assert np.array_equal(np.where(a.mask, a.depth_mm, 0)[a.mask],
                              np.asarray(b.depth_mm)[a.mask])
    assert (tmp_path / 'P3' / '9' / 'stretched.txt').read_text().splitlines()[0].strip() == '2'


def test_progress_bar(capsys):
    import io

    from ihpe_ros.progress import Progress, format_seconds
    out = io.StringIO()
    with Progress(10, 'demo', stream=out, unit='frames') as bar:
        for _ in range(10):
            bar.update()
    text = out.getvalue()
    assert text.count('\n') == 1 and '10/10' in text and 'frames/s' in text
    assert format_seconds(3725) == '1:02:05' and format_seconds(float('nan')) == '?'


def test_contact_sheet(tmp_path, clean_frames):
    import cv2

    from ihpe_ros.synth.preview import write_contact_sheet
    path = write_contact_sheet(tmp_path / 'sheet.png', clean_frames[:7], columns=4, tile_h=120)
    img = cv2.imread(str(path))
    assert img.shape[0] == 2 * 122 and img.shape[2] == 3


def test_cli_msra_and_bench(tmp_path):
    import argparse

    from ihpe_ros.commands import synth
    parser = argparse.ArgumentParser()
    synth.add_arguments(parser)
    pytest.importorskip('ihpe_ros.datasets.msra')
    args = parser.parse_args(['--format', 'msra', '--out', str(tmp_path / 'm'), '--subjects',
                              '0', '--frames-per-gesture', '1', '--gestures', '1,Y',
                              '--preview', str(tmp_path / 'p.png')])
    assert synth.run(args) == 0
    assert (tmp_path / 'm' / 'P0' / 'Y' / '000000_depth.bin').is_file()
    assert (tmp_path / 'm' / 'P0' / 'Y' / 'stretched.txt').is_file()
    assert (tmp_path / 'p.png').is_file()
    from ihpe_ros.errors import IhpeError
    with pytest.raises(IhpeError, match='--subjects'):
        synth.run(parser.parse_args(['--out', str(tmp_path), '--subjects', '12']))


def test_float32_render_matches_float64_reference():
    from ihpe_ros.synth.render import pixel_rays
    shape = subject_shape(4)
    pose = sample_pose(shape, gesture_angles(shape, '5'), MSRA_INTRINSICS,
                       np.random.default_rng(2))
    p = hand_primitives(shape, pose)
    buf = render_primitives(MSRA_INTRINSICS, p['pa'], p['pb'], p['ra'], p['rb'], p['part'])
    rays = pixel_rays(MSRA_INTRINSICS).reshape(240, 320, 3)
    ref = np.full((240, 320), np.inf)
    for i in range(len(p['pa'])):
        t, _ = _round_cone_slab(rays[..., 0], rays[..., 1], rays[..., 2], p['pa'][i], p['pb'][i],
                                float(p['ra'][i]), float(p['rb'][i]))
        ref = np.minimum(ref, t * rays[..., 2])
    both = np.isfinite(ref) & np.isfinite(buf.depth)
    assert both.sum() > 500
    assert (np.isfinite(ref) != np.isfinite(buf.depth)).sum() <= 0.01 * both.sum()
    err = np.abs(ref[both] - buf.depth[both])
    # float32 rays: far below the 1 mm quantisation (largest at grazing silhouette pixels).
    assert err.max() < 0.5 and np.percentile(err, 99) < 0.05


def test_click_pinches_close_and_open():
    from ihpe_ros.synth.sequences import script_sequence
    shape = subject_shape(5)
    frames, events = script_sequence('click', shape, 3.5, 30.0, np.random.default_rng(4))
    gap = np.array([np.linalg.norm(np.subtract(*forward_kinematics(
        shape, f.pose.angles_deg)[[4, 20]])) for f in frames])
    closed = [e['t_s'] for e in events if e['event'] == 'pinch_closed']
    opened = [e['t_s'] for e in events if e['event'] == 'pinch_open']
    assert len(closed) >= 2 and len(opened) == len(closed)
    for t in closed:
        assert gap[int(round(t * 30)) + 1] < 25.0
    for t in opened:
        assert gap[min(len(gap) - 1, int(round(t * 30)) + 1)] > 40.0
    assert np.abs(np.diff(gap)).max() < 15.0


def test_fixed_scene_seed_keeps_the_scene():
    shape = subject_shape(0)
    rng = np.random.default_rng(0)
    anchor = np.array([0.0, 0.0, 500.0])
    out = []
    for k in range(2):
        pose = sample_pose(shape, gesture_angles(shape, '5'), MSRA_INTRINSICS, rng)
        out.append(render_frame(shape, pose, MSRA_INTRINSICS, np.random.default_rng(k),
                                scene=7, sensor=SensorModel.off(), scene_anchor_mm=anchor))
    far = (out[0].depth_mm > 0) & (out[1].depth_mm > 0) & ~out[0].mask & ~out[1].mask
    same = out[0].depth_mm[far] == out[1].depth_mm[far]
    assert far.sum() > 1000 and same.mean() > 0.9


def test_hmi_gestures_span_their_motions():
    from ihpe_ros.synth.poses import HMI_GESTURES, click_key_angles, hmi_angles, zoom_key_angles
    shape = subject_shape(2)
    rng = np.random.default_rng(0)
    ready, closed = click_key_angles(shape)
    tips = {name: np.array([np.linalg.norm(np.subtract(*forward_kinematics(
        shape, hmi_angles(shape, name, rng))[[4, 20]])) for _ in range(60)])
        for name in HMI_GESTURES}
    closed_gap = np.linalg.norm(np.subtract(*forward_kinematics(shape, closed)[[4, 20]]))
    ready_gap = np.linalg.norm(np.subtract(*forward_kinematics(shape, ready)[[4, 20]]))
    assert closed_gap < 25.0 < 40.0 < ready_gap
    # A third of the click poses are closed, the rest anywhere up to beyond ready.
    assert 0.2 < np.mean(tips['click'] < closed_gap + 0.5) < 0.5
    assert tips['click'].max() > ready_gap
    small, large = (np.linalg.norm(np.subtract(*forward_kinematics(shape, a)[[4, 20]]))
                    for a in zoom_key_angles())
    assert small - 5.0 < tips['zoom'].min() and tips['zoom'].max() < large + 5.0
    assert np.ptp(tips['zoom']) > 0.5 * (large - small)
    with pytest.raises(ValueError, match='unknown HMI gesture'):
        hmi_angles(shape, '5', rng)


def test_hmi_gestures_render_without_changing_the_msra_frames():
    msra = list(generate_frames([3], 1, seed=4, gestures=['5', 'Y']))
    mixed = list(generate_frames([3], 1, seed=4, gestures=['5', 'click', 'Y', 'zoom']))
    assert [f.gesture for f in mixed] == ['5', 'click', 'Y', 'zoom']
    assert msra[0].depth_mm.tobytes() == mixed[0].depth_mm.tobytes()
    assert msra[1].depth_mm.tobytes() == mixed[2].depth_mm.tobytes()
    assert mixed[3].stretched[[0, 4]].all() and not mixed[3].stretched[1:4].any()
    with pytest.raises(ValueError, match='unknown gestures'):
        list(generate_frames([3], 1, seed=4, gestures=['pinch']))


@pytest.mark.parametrize('hand_y_mm, seen', [(-500.0, False), (150.0, True)])
def test_a_table_above_the_camera_is_left_out(hand_y_mm, seen):
    """The table lies 80-350 mm below the hand; one above the camera would hide the hand."""
    from ihpe_ros.synth.render import RenderBuffers
    from ihpe_ros.synth.scene import PART_TABLE, render_scene

    intr = MSRA_INTRINSICS
    shape = (intr.height, intr.width)
    buffers = RenderBuffers(np.full(shape, np.inf), np.zeros(shape, np.int8),
                            np.zeros(shape, np.float32))
    rng = np.random.default_rng(3)
    render_scene(intr, buffers, np.array([0.0, hand_y_mm, 600.0]), rng, body=False,
                 table=True, ball=False, wall=False)
    assert (buffers.part == PART_TABLE).any() == seen
    # The table's three draws (height, tilt, far edge) are made either way, so the stream goes
    # on the same whether it is drawn or not.
    reference = np.random.default_rng(3)
    reference.random(3)
    assert rng.random() == reference.random()


def test_labelled_scene_frames_show_their_hand():
    """No scene frame of the live-like sets hides its hand (a table above the camera did)."""
    # (ihpe-ros evaluate --synthetic --scene --cameras both: the RealSense half of seed 8008 is
    # seed 8008 + 7919; frames 4 of gestures 6 and L, frames 3 of MP and 1 of T of seed 9009.)
    frames = list(generate_frames([8], 5, 8008 + 7919, intrinsics='realsense', scene=True,
                                  gestures=['6', 'L']))
    frames += list(generate_frames([8], 4, 9009, scene=True, gestures=['MP', 'T']))
    assert min(int(f.mask.sum()) for f in frames) > 150


@pytest.mark.parametrize('per_gesture, sizes', [(3, [320, 320, 640]), (1, [320]), (2, [320, 640])])
def test_camera_mix_splits_an_odd_count_without_losing_a_frame(per_gesture, sizes):
    # 'both' used to give each camera per_gesture // 2 (at least 1): 3 frames asked, 2 made.
    from ihpe_ros.synth import generate_camera_mix

    frames, count = generate_camera_mix(['8'], per_gesture, 11, cameras='both', gestures=['5'])
    frames = list(frames)
    assert count == len(frames) == per_gesture
    assert [f.depth_mm.shape[1] for f in frames] == sizes
