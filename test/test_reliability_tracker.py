# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Property tests over the whole tracker, and the newest-frame-wins logic under a fast camera.

``HandTracker.track`` / ``track_mm`` must never raise and never return NaN or joints outside the
camera frustum, whatever the depth image: random sizes (0x0, 1x1, ...), dtypes, NaN/inf/negative,
all-zero, salt noise, two hands, a hand and a ball, a hand cut by the border, a hand at 100 mm
and at 3 m, intrinsics that do not match the image.
"""

from __future__ import annotations

import sys
import warnings
from collections import Counter
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

sys.path.insert(0, str(Path(__file__).resolve().parent / 'fake_rclpy'))

from ihpe_test_doubles import BlobTracker  # noqa: E402

from ihpe_ros.camera import Intrinsics  # noqa: E402
from ihpe_ros.ros.image_codec import encode_depth  # noqa: E402
from ihpe_ros.ros.messages import RosbagsFactory  # noqa: E402
from ihpe_ros.ros.node_core import TrackerCore  # noqa: E402
from ihpe_ros.tracker import HandTracker  # noqa: E402

F = RosbagsFactory()
SETTINGS = settings(max_examples=120, deadline=None, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
SEEN: Counter = Counter()


@pytest.fixture(scope='module')
def tracker(tiny_models_dir):
    return HandTracker(tiny_models_dir)


@pytest.fixture(scope='module')
def hands(test_frames):
    """A few synthetic hand frames (MSRA 320x240 camera), float32 mm."""
    return [(f.depth_mm.astype(np.float32), f.intrinsics) for f in test_frames[:6]]


def check_result(result, intrinsics, tracker):
    """The tracker's output contract: finite joints inside the frustum, or no hand."""
    assert isinstance(result.reason, str)
    SEEN['hand' if result.hand else 'no_hand'] += 1
    event('hand' if result.hand else 'no hand')
    if not result.hand:
        return
    joints = np.asarray(result.joints_mm)
    assert joints.shape == (21, 3) and joints.dtype == np.float32
    assert np.isfinite(joints).all()
    assert np.isfinite(result.confidence).all()
    uvz = intrinsics.project(joints.astype(np.float64))
    near, far = tracker.config.near_mm, tracker.config.far_mm
    assert (uvz[:, 2] >= near - 1e-2).all() and (uvz[:, 2] <= far + 1e-2).all()
    assert (uvz[:, 0] >= -0.5 - 1e-3).all() and (uvz[:, 0] <= intrinsics.width - 0.5 + 1e-3).all()
    assert (uvz[:, 1] >= -0.5 - 1e-3).all() and (uvz[:, 1] <= intrinsics.height - 0.5 + 1e-3).all()


def sphere(shape, intr, centre_mm, radius_mm):
    """Depth (mm) of a ball: the front surface of a sphere at centre_mm."""
    h, w = shape
    v, u = np.mgrid[:h, :w].astype(np.float64)
    x, y = (u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy
    # ray (x, y, 1) t; |t r - c|^2 = R^2
    c = np.asarray(centre_mm, float)
    a = x * x + y * y + 1
    b = -2 * (x * c[0] + y * c[1] + c[2])
    disc = b * b - 4 * a * (c @ c - radius_mm ** 2)
    t = (-b - np.sqrt(np.maximum(disc, 0))) / (2 * a)
    return np.where(disc > 0, t, 0.0).astype(np.float32)


def min_valid(a, b):
    """Pixelwise nearest valid depth of two images (0 = invalid)."""
    a = np.where(a > 0, a, np.inf)
    b = np.where(b > 0, b, np.inf)
    out = np.minimum(a, b)
    return np.where(np.isfinite(out), out, 0).astype(np.float32)


SCENARIOS = ('plain', 'two_hands', 'hand_ball', 'cut_left', 'cut_right', 'cut_top', 'cut_bottom',
             'crop', 'near_100mm', 'far_3m', 'salt', 'holes', 'nan_inf_neg', 'all_zero',
             'constant', 'wrong_intrinsics')


@pytest.mark.parametrize('scenario', SCENARIOS)
@settings(SETTINGS, max_examples=12)
@given(a=st.integers(0, 5), b=st.integers(0, 5),
       amount=st.floats(0.0, 1.0), seed=st.integers(0, 2**16), refine=st.booleans())
def test_tracker_on_hard_synthetic_scenes(tracker, hands, scenario, a, b, amount, seed, refine):
    depth, intr = hands[a]
    depth = depth.copy()
    rng = np.random.default_rng(seed)
    h, w = depth.shape
    if scenario == 'two_hands':
        other = np.roll(hands[b][0], (int(amount * 60) - 30, int(amount * 160) - 80), (0, 1))
        depth = min_valid(depth, other * (0.8 + 0.4 * amount))
    elif scenario == 'hand_ball':
        hand = depth[depth > 0]
        z = float(np.median(hand)) if hand.size else 500.0
        depth = min_valid(depth, sphere(depth.shape, intr, (amount * 200 - 100, 40.0,
                                                            z + 200 * amount - 100), 60.0))
    elif scenario.startswith('cut_'):
        shift = int(40 + amount * 150)
        axis, sign = {'cut_left': (1, -1), 'cut_right': (1, 1), 'cut_top': (0, -1),
                      'cut_bottom': (0, 1)}[scenario]
        depth = np.roll(depth, sign * shift, axis)
        if axis == 1:
            depth[:, :shift] = 0 if sign > 0 else depth[:, :shift]
        depth = depth.copy()
    elif scenario == 'crop':
        top, left = int(amount * h * 0.6), int(amount * w * 0.6)
        depth = np.ascontiguousarray(depth[top:top + h // 2, left:left + w // 2])
        intr = Intrinsics(intr.fx, intr.fy, intr.cx - left, intr.cy - top, depth.shape[1],
                          depth.shape[0])
    elif scenario == 'near_100mm':
        valid = depth > 0
        if valid.any():
            depth[valid] *= 100.0 / float(depth[valid].min())
    elif scenario == 'far_3m':
        valid = depth > 0
        if valid.any():
            depth[valid] *= 3000.0 / float(depth[valid].min())
    elif scenario == 'salt':
        salt = rng.random(depth.shape) < amount * 0.3
        depth[salt] = rng.uniform(1, 8000, salt.sum())
    elif scenario == 'holes':
        depth[rng.random(depth.shape) < amount] = 0
    elif scenario == 'nan_inf_neg':
        pick = rng.random(depth.shape)
        depth[pick < amount * 0.3] = np.nan
        depth[(pick > 0.5) & (pick < 0.5 + amount * 0.2)] = np.inf
        depth[pick > 1 - amount * 0.2] = -500
    elif scenario == 'all_zero':
        depth[:] = 0
    elif scenario == 'constant':
        depth[:] = 200 + amount * 3000
    elif scenario == 'wrong_intrinsics':
        intr = Intrinsics(intr.fx * (0.2 + 3 * amount), intr.fy, intr.cx * 2 * amount,
                          intr.cy, intr.width, intr.height)
    SEEN[f'scenario:{scenario}'] += 1
    result = tracker.track_mm(depth, intr, refine=refine)
    check_result(result, intr, tracker)
    # the REP 118 entry point: uint16 mm and float32 m
    if scenario not in ('nan_inf_neg',):
        as_u16 = np.clip(np.nan_to_num(depth, posinf=0), 0, 65535).astype(np.uint16)
        check_result(tracker.track(as_u16, intr), intr, tracker)
    with np.errstate(invalid='ignore'):
        check_result(tracker.track(depth / np.float32(1000.0), intr), intr, tracker)


@SETTINGS
@given(height=st.sampled_from([0, 1, 2, 3, 7, 16, 33]),
       width=st.sampled_from([0, 1, 2, 5, 16, 40]),
       kind=st.sampled_from(['uint16', 'float32_m', 'float64_m', 'int32', 'bool', 'float16',
                             'uint8', '3d', '1d']),
       fill=st.sampled_from(['zero', 'random', 'nan', 'blob', 'extreme']),
       size_matches=st.booleans(), seed=st.integers(0, 2**16))
def test_tracker_never_raises_on_random_images(tracker, height, width, kind, fill, size_matches,
                                               seed):
    rng = np.random.default_rng(seed)
    shape = (height, width)
    if fill == 'zero':
        mm = np.zeros(shape)
    elif fill == 'random':
        mm = rng.uniform(0, 6000, shape)
    elif fill == 'nan':
        mm = np.where(rng.random(shape) < 0.5, np.nan, rng.uniform(100, 900, shape))
    elif fill == 'extreme':
        mm = rng.choice([0.0, 1.0, 49.0, 5001.0, 65535.0, 1e9, -1e9], shape)
    else:
        mm = np.zeros(shape)
        top, left = height // 4, width // 4
        mm[top:top + max(1, height // 2), left:left + max(1, width // 2)] = 450.0
    arr = {'uint16': lambda: np.clip(np.nan_to_num(mm), 0, 65535).astype(np.uint16),
           'float32_m': lambda: (mm / 1000).astype(np.float32),
           'float64_m': lambda: mm / 1000,
           'int32': lambda: np.nan_to_num(mm).astype(np.int32),
           'bool': lambda: mm > 0,
           'float16': lambda: np.clip(mm / 1000, -6e4, 6e4).astype(np.float16),
           'uint8': lambda: np.clip(np.nan_to_num(mm), 0, 255).astype(np.uint8),
           '3d': lambda: np.stack([mm, mm], -1).astype(np.float32),
           '1d': lambda: mm.reshape(-1).astype(np.float32)}[kind]()
    iw, ih = (max(width, 1), max(height, 1)) if size_matches else (width + 3, height + 1)
    intr = Intrinsics(max(iw, 1) * 0.8, max(iw, 1) * 0.8, iw / 2, ih / 2, iw, ih)
    SEEN[f'random:{kind}'] += 1
    with np.errstate(all='ignore'):
        check_result(tracker.track(arr, intr), intr, tracker)
        if arr.dtype.kind in 'fiu' and arr.ndim == 2:
            check_result(tracker.track_mm(arr.astype(np.float32), intr), intr, tracker)


def test_node_core_with_real_tracker_finds_the_hand(tracker, hands):
    depth, intr = hands[0]
    assert tracker.track_mm(depth, intr).hand
    core = TrackerCore(F, tracker=tracker)
    core.on_camera_info(SimpleNamespace(width=intr.width, height=intr.height,
                                        k=intr.k_matrix().reshape(-1)))
    fields = encode_depth(depth, '16UC1')
    msg = SimpleNamespace(header=SimpleNamespace(stamp=SimpleNamespace(sec=1, nanosec=0),
                                                 frame_id='cam'), **fields)
    out = core.process(msg)
    assert out is not None and out.result.hand, out.result.reason


def test_node_core_with_real_tracker_never_rejects_as_tracker_error(tracker, hands):
    """Bad-content frames through the node logic: processed (maybe no hand), never a crash."""
    core = TrackerCore(F, tracker=tracker)
    depth, intr = hands[1]
    core.on_camera_info(SimpleNamespace(width=intr.width, height=intr.height,
                                        k=intr.k_matrix().reshape(-1)))
    rng = np.random.default_rng(3)
    images = [depth, np.zeros_like(depth), np.full_like(depth, 100.0),
              np.where(rng.random(depth.shape) < 0.2, 7000.0, depth), depth * 6]
    for k, img in enumerate(images):
        for enc in ('16UC1', '32FC1'):
            fields = encode_depth(np.clip(img, 0, 65535), enc, bigendian=bool(k % 2))
            msg = SimpleNamespace(header=SimpleNamespace(
                stamp=SimpleNamespace(sec=k, nanosec=0), frame_id='cam'), **fields)
            out = core.process(msg)
            assert out is not None
            poses = out.joints.poses
            assert len(poses) in (0, 21)
            assert all(np.isfinite([p.position.x, p.position.y, p.position.z]).all()
                       for p in poses)
    assert not core.stats.rejected
    assert core.stats.processed == 2 * len(images)


class SlowTracker(BlobTracker):
    """Takes ``cost_ns`` of simulated time per frame (advances the injected clock)."""

    def __init__(self, clock, cost_ns):
        super().__init__(min_pixels=1)
        self.clock, self.cost_ns = clock, cost_ns

    def track_mm(self, depth, intrinsics):
        self.clock[0] += self.cost_ns
        return super().track_mm(depth, intrinsics)


@pytest.mark.parametrize('cost_ms', [30.0, 11.0, 5.0, 95.0])
def test_newest_frame_wins_under_a_90hz_camera(cost_ms):
    """Event simulation: camera at 90 Hz, tracker ``cost_ms`` per frame, simulated clock."""
    clock = [0]
    period = int(1e9 / 90)
    cost = int(cost_ms * 1e6)
    core = TrackerCore(F, tracker=SlowTracker(clock, cost))
    core.on_camera_info(SimpleNamespace(width=80, height=60, k=[60.0, 0, 40, 0, 60, 30, 0, 0, 1]))
    frames = 900  # 10 s of camera
    offered = {}  # stamp -> offer time
    processed = []  # (stamp, start, end)
    newest = None
    next_frame = 0
    from ihpe_test_doubles import disk, image
    while next_frame < frames or core.has_pending():
        # deliver every camera frame due by now (the executor runs the image callback)
        while next_frame < frames and next_frame * period <= clock[0]:
            t = next_frame * period
            msg = image(disk(450.0 + next_frame % 7), sec=t // 10**9, nanosec=t % 10**9)
            core.offer(msg, now_ns=t)
            offered[t] = t
            newest = t
            next_frame += 1
        if core.has_pending():
            start = clock[0]
            newest_at_start = newest
            out = core.process_pending(now_ns=start)
            assert out is not None
            assert out.stamp.ns == newest_at_start  # the newest frame wins
            processed.append((out.stamp.ns, start, clock[0]))
        else:
            clock[0] = next_frame * period  # idle until the next frame
    st_ = core.stats
    assert st_.received == frames
    assert st_.processed + st_.dropped == frames and not st_.rejected
    assert [p[0] for p in processed] == sorted({p[0] for p in processed})
    ages = [start - stamp for stamp, start, _ in processed]
    latencies = [end - stamp for stamp, _, end in processed]
    # waiting time is at most one processing time (the frame came while the worker was busy)
    assert max(ages) <= max(cost, period)
    assert max(latencies) <= max(cost, period) + cost
    if cost > period:
        expected = frames * period / cost
        assert st_.processed == pytest.approx(expected, rel=0.1)
        assert st_.dropped > 0
    else:
        assert st_.dropped == 0 and st_.processed == frames
    diag = core.diagnostics(clock[0])
    values = {kv.key: kv.value for kv in diag.status[0].values}
    assert int(values['frames_dropped']) == st_.dropped
    assert int(values['window_frames_processed']) == st_.processed


def test_offer_replaces_pending_and_counts_drops():
    core = TrackerCore(F, tracker=BlobTracker())
    assert core.process_pending() is None
    assert core.offer('a', 1) is False
    assert core.offer('b', 2) is True and core.offer('c', 3) is True
    assert core.stats.dropped == 2 and core.has_pending()
    core.process_pending()  # 'c' is not an image: rejected, but consumed
    assert not core.has_pending() and core.stats.rejected['header'] == 1


def test_zz_tracker_properties_report(capsys):
    if not SEEN:
        pytest.skip('the property tests did not run in this session')
    with capsys.disabled():
        print(f'\n[reliability] tracker inputs: {dict(sorted(SEEN.items()))}')
    assert SEEN['hand'] and SEEN['no_hand']


def test_soak_smoke():
    from ihpe_ros.soak import soak

    result = soak(frames=40, pool=10, warmup=10, tracker=BlobTracker(min_pixels=1))
    assert result['frames'] == 40 and result['rss_after_warmup_mb'] > 0
    assert result['hands'] > 0 and set(result['rejected']) <= {'size'}
    assert result['first_decile_median_ms'] > 0 and 'RSS after warm-up' in result.text()
    with pytest.raises(ValueError, match='at least 10'):
        soak(frames=3, tracker=BlobTracker())
    with pytest.raises(ValueError, match='warmup must be at least 0'):
        soak(frames=40, pool=10, warmup=-1, tracker=BlobTracker())


@pytest.mark.parametrize('dtype', [np.complex64, np.bool_, object])
def test_track_mm_refuses_arrays_that_are_not_depth(tracker, hands, dtype):
    depth, intr = hands[0]
    assert tracker.track_mm(depth, intr).hand
    with warnings.catch_warnings():
        warnings.simplefilter('error')            # no ComplexWarning: refused, not truncated
        result = tracker.track_mm(depth.astype(dtype), intr)
    assert not result.hand and 'dtype' in result.reason
