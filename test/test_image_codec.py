# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Decoding of depth images and CameraInfo: every encoding, both byte orders, padded rows."""

from __future__ import annotations

import array
from types import SimpleNamespace

import numpy as np
import pytest

from ihpe_ros.errors import ImageDecodeError, IntrinsicsError
from ihpe_ros.ros.image_codec import (
    DEPTH_ENCODINGS,
    camera_model_from_camera_info,
    decode_depth,
    encode_depth,
    image_fields,
    intrinsics_from_camera_info,
)
from ihpe_ros.ros.messages import RosbagsFactory

RNG = np.random.default_rng(7)
DEPTH = np.round(RNG.uniform(200, 3000, size=(7, 5)))
DEPTH[0, 0] = 0


def _msg(**fields):
    return SimpleNamespace(**fields)


@pytest.mark.parametrize('encoding', ['16UC1', 'mono16', '32FC1'])
@pytest.mark.parametrize('bigendian', [False, True])
@pytest.mark.parametrize('padding', [0, 6])
def test_roundtrip_every_depth_encoding(encoding, bigendian, padding):
    fields = encode_depth(DEPTH, encoding, bigendian=bigendian, row_padding=padding)
    assert fields['step'] == 5 * (2 if encoding != '32FC1' else 4) + padding
    depth = decode_depth(_msg(**fields))
    assert depth.dtype == np.float32 and depth.shape == (7, 5)
    np.testing.assert_allclose(depth, DEPTH, rtol=1e-6)
    assert depth[0, 0] == 0


@pytest.mark.parametrize('container', [bytes, bytearray, memoryview,
                                       lambda b: array.array('B', b),
                                       lambda b: np.frombuffer(b, np.uint8), list])
def test_data_containers(container):
    fields = encode_depth(DEPTH, '16UC1')
    fields['data'] = container(fields['data'])
    np.testing.assert_array_equal(decode_depth(_msg(**fields)), DEPTH)


def test_rosbags_message_class():
    f = RosbagsFactory()
    fields = encode_depth(DEPTH, '32FC1', bigendian=True)
    fields['data'] = f.uint8_array(fields['data'])
    msg = f.new('sensor_msgs/msg/Image', **fields)
    np.testing.assert_allclose(decode_depth(msg), DEPTH, rtol=1e-6)


def test_float_invalid_values_become_zero():
    metres = np.array([[np.nan, np.inf, -np.inf, -0.5, 0.0, 0.75, 1e38]], np.float32)
    raw = {'height': 1, 'width': 7, 'encoding': '32FC1', 'is_bigendian': 0, 'step': 28,
           'data': metres.tobytes()}
    depth = decode_depth(_msg(**raw))
    np.testing.assert_array_equal(depth, [[0, 0, 0, 0, 0, 750, 0]])
    assert np.isfinite(depth).all()


def test_decode_returns_a_copy():
    fields = encode_depth(DEPTH, '16UC1')
    buf = bytearray(fields['data'])
    fields['data'] = buf
    depth = decode_depth(_msg(**fields))
    buf[:] = bytes(len(buf))
    assert depth.max() > 0


@pytest.mark.parametrize('change, reason', [
    ({'encoding': 'rgb8'}, 'encoding'),
    ({'encoding': 'bogus'}, 'encoding'),
    ({'encoding': None}, 'data'),
    ({'height': 0}, 'empty'),
    ({'width': 0, 'step': 0}, 'empty'),
    ({'step': 9}, 'step'),
    ({'step': 11}, 'size'),
    ({'data': b'\x00' * 69}, 'size'),
    ({'data': b'\x00' * 71}, 'size'),
    ({'data': b''}, 'size'),
    ({'data': 'not bytes'}, 'data'),
    ({'data': np.zeros(70, np.float32)}, 'data'),
    ({'data': array.array('H', [0] * 35)}, 'data'),
    ({'height': -1}, 'data'),
    ({'height': 2.5}, 'data'),
    ({'height': 100000, 'width': 100000, 'step': 200000}, 'size'),
])
def test_bad_images_raise_with_reason(change, reason):
    fields = encode_depth(DEPTH, '16UC1')
    fields.update(change)
    with pytest.raises(ImageDecodeError) as info:
        decode_depth(_msg(**fields))
    assert info.value.reason == reason


def test_missing_field():
    with pytest.raises(ImageDecodeError, match='no field') as info:
        decode_depth(_msg(height=1, width=1))
    assert info.value.reason == 'data'


def test_depth_encodings_listed():
    assert set(DEPTH_ENCODINGS) == {'16UC1', 'mono16', '32FC1'}


def test_image_fields_bgr8():
    img = RNG.integers(0, 255, size=(4, 3, 3), dtype=np.uint8)
    fields = image_fields(img)
    assert fields['step'] == 9 and fields['data'] == img.tobytes()
    with pytest.raises(ValueError, match='channels'):
        image_fields(img[:, :, 0], 'bgr8')


def _info(k=None, p=None, width=640, height=480):
    return SimpleNamespace(k=np.zeros(9) if k is None else np.asarray(k, float),
                           p=np.zeros(12) if p is None else np.asarray(p, float),
                           width=width, height=height)


def test_camera_info_k():
    intr = intrinsics_from_camera_info(_info([380, 0, 320, 0, 381, 240, 0, 0, 1]))
    assert (intr.fx, intr.fy, intr.cx, intr.cy, intr.width) == (380, 381, 320, 240, 640)


def test_camera_info_p_first_for_the_rectified_image():
    # A rectified topic's camera matrix is P (CameraInfo.msg); K is the raw image's.
    k = [380, 0, 320, 0, 381, 240, 0, 0, 1]
    p = [390, 0, 321, 0, 0, 391, 241, 0, 0, 0, 1, 0]
    intr = intrinsics_from_camera_info(_info(k, p))
    assert (intr.fx, intr.fy, intr.cx, intr.cy) == (390, 391, 321, 241)
    intr = intrinsics_from_camera_info(_info(p=p))
    assert (intr.fx, intr.fy, intr.cx, intr.cy) == (390, 391, 321, 241)


@pytest.mark.parametrize('k', [np.zeros(9), [np.nan, 0, 320, 0, 380, 240, 0, 0, 1],
                               [-1, 0, 320, 0, 380, 240, 0, 0, 1], [1, 2, 3]])
def test_camera_info_bad_k(k):
    with pytest.raises(IntrinsicsError, match='no usable camera matrix'):
        intrinsics_from_camera_info(_info(k))


@pytest.mark.parametrize('cx, cy', [(1e39, 240), (-2e6, 240), (320, 1e12), (320, -2.0**21)])
def test_camera_info_with_a_principal_point_beyond_float32_precision(cx, cy):
    # (1e39 overflows float32: the tracker would index with NaN; 1e12 puts the joints far off
    # the image.) A wrong calibration is an IntrinsicsError, counted as a camera_info rejection.
    with pytest.raises(IntrinsicsError, match='principal point'):
        intrinsics_from_camera_info(_info([380, 0, cx, 0, 381, cy, 0, 0, 1]))
    # A small roi window far from the sensor's centre, written into K: kept.
    intr = intrinsics_from_camera_info(_info([380, 0, -560, 0, 381, 2300, 0, 0, 1], width=64,
                                             height=64))
    assert (intr.cx, intr.cy) == (-560, 2300)


@pytest.mark.parametrize('change', [{'fx': '380'}, {'fy': None}, {'cx': True},
                                    {'width': '640'}, {'width': None}, {'height': float('nan')},
                                    {'width': float('inf')}, {'width': 640.5}, {'height': True}])
def test_intrinsics_of_the_wrong_type_are_an_intrinsics_error(change):
    from ihpe_ros.camera import Intrinsics

    good = dict(fx=380.0, fy=381.0, cx=320.0, cy=240.0, width=640, height=480)
    with pytest.raises(IntrinsicsError):
        Intrinsics(**{**good, **change})
    intr = Intrinsics(**{**good, 'width': np.int64(640), 'height': 480.0})
    assert (intr.width, intr.height) == (640, 480) and type(intr.height) is int


def test_camera_info_size():
    with pytest.raises(IntrinsicsError, match='no image size'):
        intrinsics_from_camera_info(_info([1, 0, 1, 0, 1, 1, 0, 0, 1], width=0, height=0))
    intr = intrinsics_from_camera_info(_info([1, 0, 1, 0, 1, 1, 0, 0, 1], width=0, height=0),
                                       image_size=(8, 6))
    assert (intr.width, intr.height) == (8, 6)


def _window_info(roi=(0, 0, 0, 0), binning=(0, 0), width=640, height=480):
    info = _info([380, 0, 320, 0, 381, 240, 0, 0, 1], width=width, height=height)
    info.roi = SimpleNamespace(x_offset=roi[0], y_offset=roi[1], width=roi[2], height=roi[3],
                               do_rectify=False)
    info.binning_x, info.binning_y = binning
    return info


@pytest.mark.parametrize('roi, binning', [((0, 0, 0, 0), (2, 4)), ((100, 40, 320, 200), (0, 0)),
                                          ((101, 41, 320, 200), (2, 2)),
                                          ((0, 0, 640, 480), (1, 1))])
def test_roi_and_binning_give_the_camera_of_the_window(roi, binning):
    """A point lands on the window's pixel that shows it: the full-resolution pixel (u, v) is
    ((u - x_offset + 0.5) / bx - 0.5, ...) of the binned window."""
    intr = intrinsics_from_camera_info(_window_info(roi, binning))
    full = intrinsics_from_camera_info(_info([380, 0, 320, 0, 381, 240, 0, 0, 1]))
    bx, by = max(1, binning[0]), max(1, binning[1])
    x0, y0, w, h = roi if roi[2] else (0, 0, 640, 480)
    assert (intr.width, intr.height) == (w // bx, h // by)
    points = np.array([[10.0, -25.0, 500.0], [-60.0, 30.0, 800.0]])
    u_full, v_full, _ = full.project(points).T
    u, v, _ = intr.project(points).T
    np.testing.assert_allclose(u, (u_full - x0 + 0.5) / bx - 0.5)
    np.testing.assert_allclose(v, (v_full - y0 + 0.5) / by - 0.5)


@pytest.mark.parametrize('change, message', [
    ({'roi': (400, 0, 320, 200)}, 'outside the calibrated 640x480'),
    ({'roi': (0, 300, 320, 200)}, 'outside the calibrated 640x480'),
    ({'roi': (-1, 0, 320, 200)}, 'non-negative integers'),
    ({'roi': (0.5, 0, 320, 200)}, 'non-negative integers'),
    ({'binning': (17, 1)}, 'outside 0..16'),
    ({'binning': (True, 1)}, 'must be an integer'),
    ({'binning': (1, 2.0)}, 'must be an integer'),
    ({'roi': (0, 0, 3, 3), 'binning': (4, 4)}, 'smaller than its binning'),
    ({'roi': (0, 0, 1, 200), 'binning': (2, 1)}, 'smaller than its binning')])
def test_an_impossible_roi_or_binning_is_ignored_with_a_note(change, message):
    """The message's camera matrix and size stay usable: the window is dropped, and why."""
    model = camera_model_from_camera_info(_window_info(**change))
    assert model.window is None and message in model.note
    plain = intrinsics_from_camera_info(_info([380, 0, 320, 0, 381, 240, 0, 0, 1]))
    assert model.calibrated == plain == intrinsics_from_camera_info(_window_info(**change))
    assert model.for_image(640, 480) == plain


def test_frames_are_matched_to_the_window_else_to_the_calibrated_size():
    # The spec's case: a 320x200 window at (100, 40), binned 2x2, gives 160x100 images.
    model = camera_model_from_camera_info(_window_info((100, 40, 320, 200), (2, 2)))
    assert model.note == '' and model.describe() == '640x480 (roi window 160x100)'
    window = model.for_image(160, 100)
    assert (window.cx, window.cy, window.fx) == pytest.approx((109.75, 99.75, 190.0))
    # Images of the calibrated size, or a common factor of it, get the calibrated camera: a
    # driver that sets roi but publishes the full image (or decimates it) is not misread.
    assert model.for_image(640, 480) == model.calibrated
    half = model.for_image(320, 240)
    assert (half.fx, half.cx, half.width) == pytest.approx((190.0, 159.75, 320))
    assert model.for_image(300, 240) is None and model.for_image(161, 100) is None
    # roi filled with the image's own size, or without an offset in binned pixels: the same
    # camera as without it.
    for loose in (_window_info((0, 0, 640, 480), (1, 1)), _window_info((0, 0, 640, 480))):
        assert camera_model_from_camera_info(loose).window is None
    # No roi, no binning: one camera, whatever the drivers leave in the fields.
    plain = camera_model_from_camera_info(_info([380, 0, 320, 0, 381, 240, 0, 0, 1]))
    assert plain.window is None and plain.note == '' and plain.describe() == '640x480'


def test_a_stream_scaled_by_up_to_16_either_way_gets_the_calibrated_camera():
    # MAX_SCALE is inclusive on both sides: 1/16 and 16 times the calibrated size still match.
    model = camera_model_from_camera_info(_window_info())                 # 640x480
    assert model.for_image(40, 30) == model.calibrated.scaled(1 / 16)
    assert model.for_image(32, 24) is None                                # 1/20
    info = _window_info(width=40, height=30)
    info.k = np.array([23.75, 0, 19.5, 0, 23.8, 14.5, 0, 0, 1])      # the 640x480 camera / 16
    small = camera_model_from_camera_info(info)
    assert small.for_image(640, 480) == small.calibrated.scaled(16)
    assert small.for_image(680, 510) is None                              # 17 times


# -- property-based (issue 8): any field combination decodes or raises ImageDecodeError ------
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from ihpe_ros.ros.image_codec import DECODE_REASONS, ENCODINGS  # noqa: E402

ENCODING_NAMES = sorted(ENCODINGS) + ['', '16uc1', 'depth', '32FC9', 'z' * 300]


@settings(max_examples=300, deadline=None)
@given(height=st.integers(0, 12), width=st.integers(0, 12),
       encoding=st.sampled_from(ENCODING_NAMES), big=st.booleans(), pad=st.integers(-3, 5),
       extra=st.integers(-4, 4), seed=st.integers(0, 2**16))
def test_property_decode_never_misbehaves(height, width, encoding, big, pad, extra, seed):
    rng = np.random.default_rng(seed)
    step = max(0, width * 4 + pad) if encoding == '32FC1' else max(0, width * 2 + pad)
    size = max(0, step * height + extra)
    data = rng.integers(0, 256, size, dtype=np.uint8)
    if encoding == '32FC1' and size:  # sprinkle NaN/inf/negative floats
        special = np.array([np.nan, np.inf, -np.inf, -1.0], '>f4' if big else '<f4')
        data[:min(size, 16) // 4 * 4] = np.resize(special.view(np.uint8), min(size, 16) // 4 * 4)
    msg = _msg(height=height, width=width, encoding=encoding, is_bigendian=int(big), step=step,
               data=data)
    try:
        depth = decode_depth(msg)
    except ImageDecodeError as err:
        assert err.reason in DECODE_REASONS
        return
    assert encoding in DEPTH_ENCODINGS
    assert depth.shape == (height, width) and depth.dtype == np.float32
    assert np.isfinite(depth).all() and (depth >= 0).all()


def test_integer_depth_in_another_unit_is_scaled_to_mm_and_metres_are_not():
    # An SR305's driver sends 16UC1 in 1/8 mm: 3600 units are 450 mm.
    from ihpe_ros.ros.image_codec import decode_depth, encode_depth

    mm = np.full((4, 5), 450.0, np.float32)
    sr305 = SimpleNamespace(**encode_depth(mm * 8, '16UC1'))
    np.testing.assert_allclose(decode_depth(sr305, integer_unit_mm=0.125), mm)
    np.testing.assert_allclose(decode_depth(sr305), mm * 8)
    metres = SimpleNamespace(**encode_depth(mm, '32FC1'))
    np.testing.assert_allclose(decode_depth(metres, integer_unit_mm=0.125), mm, rtol=1e-6)
