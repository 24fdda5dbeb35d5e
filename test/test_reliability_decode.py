# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Property tests: any ``sensor_msgs/Image`` / ``CameraInfo`` is decoded or rejected with a reason.

The expected outcome of every generated message is computed by an independent oracle
(:func:`expected_reason`); the node logic (:class:`TrackerCore`) must count exactly that reason.
Run with ``--hypothesis-show-statistics`` to see the inputs tried and the reasons seen.
"""

from __future__ import annotations

import array
import math
import sys
from collections import Counter
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

sys.path.insert(0, str(Path(__file__).resolve().parent / 'fake_rclpy'))

from ihpe_test_doubles import BlobTracker  # noqa: E402

from ihpe_ros.errors import ImageDecodeError, IntrinsicsError  # noqa: E402
from ihpe_ros.ros.image_codec import (  # noqa: E402
    DECODE_REASONS,
    ENCODINGS,
    MAX_PIXELS,
    decode_depth,
    intrinsics_from_camera_info,
)
from ihpe_ros.ros.messages import RosbagsFactory  # noqa: E402
from ihpe_ros.ros.node_core import REJECT_REASONS, TrackerCore  # noqa: E402

F = RosbagsFactory()
SETTINGS = settings(max_examples=200, deadline=None, database=None,
                    suppress_health_check=[HealthCheck.too_slow])
INVALID_ENCODINGS = ['', '16uc1', '16UC', 'depth', 'mono 16', '32FC1 ', '\x00', 'ünïcode',
                     '16UC1;32FC1', 'z16', 'Y16']
ALL_ENCODINGS = sorted(ENCODINGS) + INVALID_ENCODINGS
#: Outcomes seen by the property tests in this session (reason or 'ok'), for the coverage check.
SEEN: Counter = Counter()
INFO_SEEN: Counter = Counter()


def expected_reason(height, width, encoding, step, nbytes):
    """What decode_depth must do, derived from the documented contract (None = decode)."""
    enc = ENCODINGS.get(encoding)
    if enc is None or enc.mm_per_unit is None:
        return 'encoding'
    if height == 0 or width == 0:
        return 'empty'
    if height * width > MAX_PIXELS:
        return 'size'
    if step < width * enc.pixel_bytes:
        return 'step'
    if nbytes != step * height:
        return 'size'
    return None


def header(sec=1):
    return SimpleNamespace(stamp=SimpleNamespace(sec=sec, nanosec=0), frame_id='cam')


@st.composite
def image_messages(draw):
    """A message with random size, encoding, step, data length, byte order and container."""
    size = st.sampled_from([0, 1] + list(range(1, 13)) * 3)
    height, width = draw(size), draw(size)
    encoding = draw(st.sampled_from(['16UC1', '32FC1', 'mono16'] * 30 + ALL_ENCODINGS))
    pixel = ENCODINGS[encoding].pixel_bytes if encoding in ENCODINGS else 2
    step = max(0, width * pixel + draw(st.sampled_from([0] * 6 + list(range(-3, 7)))))
    nbytes = max(0, step * height + draw(st.sampled_from([0] * 12 + list(range(-5, 6)))))
    if encoding == '32FC1' and draw(st.booleans()):
        special = st.sampled_from([np.nan, np.inf, -np.inf, -1.0, -0.0, 0.0, 1e-30, 3.0e38,
                                   1e-3, 0.45, 2.5, 65.0])
        values = draw(st.lists(special, min_size=nbytes // 4 + 1, max_size=nbytes // 4 + 1))
        big = draw(st.booleans())
        raw = np.asarray(values, dtype='>f4' if big else '<f4').tobytes()
        raw = (raw + bytes(4))[:nbytes]
    else:
        big = draw(st.booleans())
        raw = draw(st.binary(min_size=nbytes, max_size=nbytes))
    container = draw(st.sampled_from(['bytes', 'numpy', 'array', 'bytearray', 'memoryview']))
    data = {'bytes': bytes, 'numpy': lambda b: np.frombuffer(b, np.uint8).copy(),
            'array': lambda b: array.array('B', b), 'bytearray': bytearray,
            'memoryview': memoryview}[container](raw)
    return SimpleNamespace(header=header(), height=height, width=width, encoding=encoding,
                           is_bigendian=int(big), step=step, data=data)


def reference_decode(msg):
    """Independent decode of a valid message: float32 mm, 0 for invalid."""
    buf = bytes(msg.data)
    enc = ENCODINGS[msg.encoding]
    order = '>' if msg.is_bigendian else '<'
    rows = [buf[r * msg.step:r * msg.step + msg.width * enc.pixel_bytes]
            for r in range(msg.height)]
    values = np.frombuffer(b''.join(rows), dtype=order + enc.dtype).reshape(msg.height, msg.width)
    with np.errstate(over='ignore', invalid='ignore'):
        mm = values.astype(np.float32) * np.float32(enc.mm_per_unit)
    mm[~np.isfinite(mm) | (mm < 0)] = 0
    return mm


@SETTINGS
@given(msg=image_messages())
def test_decode_depth_decodes_or_rejects_with_the_documented_reason(msg):
    reason = expected_reason(msg.height, msg.width, msg.encoding, msg.step, len(bytes(msg.data)))
    event(f'outcome: {reason or "ok"}')
    SEEN[reason or 'ok'] += 1
    if reason is not None:
        with pytest.raises(ImageDecodeError) as info:
            decode_depth(msg)
        assert info.value.reason == reason, str(info.value)
        return
    depth = decode_depth(msg)
    assert depth.dtype == np.float32 and depth.shape == (msg.height, msg.width)
    assert np.isfinite(depth).all() and (depth >= 0).all()
    np.testing.assert_array_equal(depth, reference_decode(msg))


@SETTINGS
@given(msg=image_messages())
def test_node_counts_each_rejection_by_reason(msg):
    reason = expected_reason(msg.height, msg.width, msg.encoding, msg.step, len(bytes(msg.data)))
    logged = []
    core = TrackerCore(F, tracker=BlobTracker(min_pixels=1),
                       log=lambda r, text: logged.append((r, text)))
    if msg.height and msg.width:
        core.on_camera_info(SimpleNamespace(width=msg.width, height=msg.height,
                                            k=[50.0, 0, msg.width / 2, 0, 50, msg.height / 2,
                                               0, 0, 1]))
    out = core.process(msg)
    if reason is None:
        assert out is not None and core.stats.processed == 1 and not core.stats.rejected
        assert np.isfinite(out.result.joints_mm).all()
    else:
        assert out is None
        assert dict(core.stats.rejected) == {reason: 1}
        assert [r for r, _ in logged] == [reason] and logged[0][1]
        diag = core.diagnostics(2 * 10**9)
        values = {kv.key: kv.value for kv in diag.status[0].values}
        assert values[f'rejected.{reason}'] == '1' and values['frames_rejected'] == '1'
        assert diag.status[0].level == 1  # WARN


@pytest.mark.parametrize('change, reason', [
    ({'height': -1}, 'data'), ({'width': 2.5}, 'data'), ({'step': None}, 'data'),
    ({'height': True}, 'data'), ({'encoding': None}, 'data'), ({'encoding': b'16UC1'}, 'data'),
    ({'data': None}, 'data'), ({'data': 'abcd' * 8}, 'data'),
    ({'data': np.zeros(16, np.uint16)}, 'data'),
    ({'data': [300] * 32}, 'data'),
    ({'data': array.array('H', [0] * 16)}, 'data'),
    ({'height': 5000, 'width': 5000, 'step': 10000}, 'size'),
])
def test_malformed_fields_are_rejected_as_data(change, reason):
    fields = dict(header=header(), height=4, width=4, encoding='16UC1', is_bigendian=0, step=8,
                  data=bytes(32))
    fields.update(change)
    msg = SimpleNamespace(**fields)
    with pytest.raises(ImageDecodeError) as info:
        decode_depth(msg)
    assert info.value.reason == reason
    core = TrackerCore(F, tracker=BlobTracker())
    assert core.process(msg) is None and dict(core.stats.rejected) == {reason: 1}


def test_missing_fields_and_header():
    core = TrackerCore(F, tracker=BlobTracker())
    core.process(SimpleNamespace(height=1, width=1, encoding='16UC1', step=2, data=bytes(2)))
    core.process(SimpleNamespace(header=header(), width=1, encoding='16UC1', step=2,
                                 data=bytes(2)))
    core.process(object())
    assert dict(core.stats.rejected) == {'header': 2, 'data': 1}
    assert set(core.stats.rejected) <= set(REJECT_REASONS)


def test_all_zero_frame_is_processed_as_no_hand():
    core = TrackerCore(F, tracker=BlobTracker())
    core.on_camera_info(SimpleNamespace(width=8, height=6, k=[5.0, 0, 4, 0, 5, 3, 0, 0, 1]))
    for encoding, data in (('16UC1', bytes(96)), ('32FC1', np.full(48, np.nan, '<f4').tobytes())):
        out = core.process(SimpleNamespace(header=header(), height=6, width=8, encoding=encoding,
                                           is_bigendian=0, step=len(data) // 6, data=data))
        assert out is not None and not out.result.hand and out.joints.poses == []
    assert not core.stats.rejected


finite_or_not = st.one_of(st.floats(-1e6, 1e6, allow_nan=False),
                          st.sampled_from([0.0, -0.0, np.nan, np.inf, -np.inf, 1e-300, 1e300]))


@st.composite
def camera_infos(draw):
    k = draw(st.one_of(
        st.lists(finite_or_not, min_size=9, max_size=9),
        st.just([0.0] * 9),
        st.builds(lambda f, c: [f, 0, c, 0, f, c, 0, 0, 1], finite_or_not, finite_or_not),
        st.lists(finite_or_not, min_size=0, max_size=12),
        st.sampled_from([None, 'K', [[1, 2], [3]]])))
    p = draw(st.one_of(st.just([0.0] * 12), st.lists(finite_or_not, min_size=12, max_size=12),
                       st.just([60.0, 0, 40, 0, 0, 60, 30, 0, 0, 0, 1, 0]), st.none()))
    width = draw(st.sampled_from([0, 1, 80, -1]))
    height = draw(st.sampled_from([0, 1, 60]))
    return SimpleNamespace(k=k, p=p, width=width, height=height)


@st.composite
def camera_windows(draw):
    """A usable camera matrix with an roi and binning: windows inside the calibrated image
    (drawn from its size) and outside it, binnings from 0 to past MAX_BINNING, Python and numpy
    integers and things that are no integers."""
    width, height = draw(st.integers(1, 64)), draw(st.integers(1, 48))
    if draw(st.integers(0, 3)):
        # Inside the image (a size of 0 is the whole image).
        x0, y0 = draw(st.integers(0, width - 1)), draw(st.integers(0, height - 1))
        w, h = draw(st.integers(0, width - x0)), draw(st.integers(0, height - y0))
    else:
        x0, y0 = draw(st.integers(0, width + 2)), draw(st.integers(0, height + 2))
        w, h = draw(st.integers(0, width + 2)), draw(st.integers(0, height + 2))
    kind = draw(st.sampled_from([int, np.uint32, np.int64]))
    bx, by = (draw(st.one_of(st.integers(0, 4).map(kind), st.integers(0, 18).map(kind),
                             st.sampled_from([True, 2.0, -1]))) for _ in range(2))
    roi = SimpleNamespace(x_offset=kind(x0), y_offset=kind(y0), width=kind(w), height=kind(h),
                          do_rectify=draw(st.booleans()))
    k = [50.0, 0, draw(st.floats(-10, 70)), 0, 52.0, draw(st.floats(-10, 50)), 0, 0, 1]
    return SimpleNamespace(k=k, p=[0.0] * 12, width=width, height=height, binning_x=bx,
                           binning_y=by, roi=roi)


def _camera(values, size):
    """(fx, fy, cx, cy) of a K (size 9) or P (12), or None when not usable."""
    try:
        m = np.asarray(values, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        return None
    if m.size != size:
        return None
    s = 3 if size == 9 else 4
    fx, cx, fy, cy = m[0], m[2], m[s + 1], m[s + 2]
    ok = all(math.isfinite(v) for v in (fx, fy, cx, cy)) and fx > 0 and fy > 0
    return (fx, fy, cx, cy) if ok else None


@SETTINGS
@given(info=camera_infos())
def test_camera_info_with_zeros_or_nan_in_k(info):
    camera = _camera(info.p, 12) or _camera(info.k, 9)        # P first, as the node reads it
    w, h = info.width, info.height
    usable = (camera is not None and w > 0 and h > 0
              and abs(camera[2]) <= 2**20 and abs(camera[3]) <= 2**20)
    INFO_SEEN['usable' if usable else 'rejected'] += 1
    event('camera_info usable' if usable else 'camera_info rejected')
    if usable:
        intr = intrinsics_from_camera_info(info)
        values = (intr.fx, intr.fy, intr.cx, intr.cy)
        assert all(math.isfinite(v) for v in values) and intr.fx > 0 and intr.fy > 0
    else:
        with pytest.raises((IntrinsicsError, ValueError, TypeError)):
            intrinsics_from_camera_info(info)
    core = TrackerCore(F, tracker=BlobTracker())
    core.on_camera_info(info)  # never raises
    assert dict(core.stats.rejected) == ({} if usable else {'camera_info': 1})
    assert (core.camera_info is not None) == usable


@SETTINGS
@given(info=camera_windows())
def test_a_window_is_the_roi_binned_or_is_dropped_with_a_note(info):
    """Accepted windows are the roi (whole image when its size is 0) divided by the binning, and
    a point falls on the window pixel of its full-resolution pixel; other roi/binning values are
    dropped with a note, the calibrated camera kept. The message itself is always usable."""
    from ihpe_ros.ros.image_codec import camera_model_from_camera_info

    model = camera_model_from_camera_info(info)
    cal = model.calibrated
    assert (cal.fx, cal.cx, cal.width, cal.height) == (50.0, info.k[2], info.width, info.height)
    r = info.roi
    ok_int = [not isinstance(b, (bool, float)) and 0 <= int(b) <= 16
              for b in (info.binning_x, info.binning_y)]
    bx, by = (max(1, int(b)) if ok else 0 for b, ok in zip((info.binning_x, info.binning_y),
                                                          ok_int))
    full = int(r.width) == 0 or int(r.height) == 0
    w, h = (info.width, info.height) if full else (int(r.width), int(r.height))
    x0, y0 = (0, 0) if full else (int(r.x_offset), int(r.y_offset))
    inside = full or (x0 + w <= info.width and y0 + h <= info.height)
    fits = all(ok_int) and inside and w >= bx and h >= by
    event('window ' + ('dropped' if not fits else 'none' if (x0, y0, w, h, bx, by) == (
        0, 0, info.width, info.height, 1, 1) else 'applied'))
    if not fits:
        assert model.window is None and model.note
        return
    assert model.note == ''
    if model.window is None:
        return
    win = model.window
    assert (win.width, win.height) == (w // bx, h // by)
    point = np.array([[3.0, -2.0, 400.0]])
    u_full, v_full, _ = cal.project(point)[0]
    u, v, _ = win.project(point)[0]
    assert u == pytest.approx((u_full - x0 + 0.5) / bx - 0.5)
    assert v == pytest.approx((v_full - y0 + 0.5) / by - 0.5)
    assert model.for_image(win.width, win.height) == win


def test_camera_info_k_nan_falls_back_to_p_and_mismatch_is_counted():
    p = [60.0, 0, 40, 0, 0, 60, 30, 0, 0, 0, 1, 0]
    intr = intrinsics_from_camera_info(SimpleNamespace(k=[np.nan] * 9, p=p, width=80, height=60))
    assert (intr.fx, intr.cy) == (60.0, 30.0)
    with pytest.raises(IntrinsicsError, match='no usable camera matrix'):
        intrinsics_from_camera_info(SimpleNamespace(k=[0.0] * 9, p=[0.0] * 12, width=80,
                                                    height=60))
    core = TrackerCore(F, tracker=BlobTracker())
    core.on_camera_info(SimpleNamespace(k=[60.0, 0, 40, 0, 60, 30, 0, 0, 1], width=80, height=60))
    msg = SimpleNamespace(header=header(), height=45, width=70, encoding='16UC1', is_bigendian=0,
                          step=140, data=bytes(140 * 45))
    assert core.process(msg) is None
    half = SimpleNamespace(header=header(), height=30, width=40, encoding='16UC1',
                           is_bigendian=0, step=80, data=bytes(80 * 30))
    assert core.process(half) is not None  # a binned stream: intrinsics scaled
    assert dict(core.stats.rejected) == {'camera_info_mismatch': 1}


def test_zz_property_tests_saw_every_reason(capsys):
    """Coverage of the generators above (runs after them; skipped when run alone)."""
    if not SEEN:
        pytest.skip('the property tests did not run in this session')
    with capsys.disabled():
        print(f'\n[reliability] decode inputs: {sum(SEEN.values())}, outcomes {dict(SEEN)}; '
              f'camera_info inputs: {dict(INFO_SEEN)}')
    assert set(DECODE_REASONS) - {'data'} <= set(SEEN)
    assert SEEN['ok'] > 0
    if INFO_SEEN:
        assert INFO_SEEN['usable'] and INFO_SEEN['rejected']
