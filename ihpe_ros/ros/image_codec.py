# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""``sensor_msgs/Image`` and ``sensor_msgs/CameraInfo`` <-> numpy, without rclpy or cv_bridge.

The functions read only field names (``height``, ``width``, ``encoding``, ``is_bigendian``,
``step``, ``data``; ``width``, ``height``, ``k``, ``p``, ``binning_x``, ``binning_y``, ``roi``),
so they work on rclpy's messages (``data`` is an
``array.array('B')``), on rosbags' message classes (``data`` is a numpy uint8 array) and on any
object with those attributes (``data`` may also be ``bytes``, ``bytearray`` or ``memoryview``).

Depth output contract
---------------------
:func:`decode_depth` always returns ``(H, W) float32`` **millimetres** with **0 for invalid**, so
the tracker has one input type whatever the camera publishes:

==========  ==================  ===========================================================
encoding    pixel type          conversion
==========  ==================  ===========================================================
``16UC1``   uint16, mm (REP 118)  as is; 0 stays invalid
``mono16``  uint16, mm          treated as ``16UC1`` (some drivers label depth so)
``32FC1``   float32, m (REP 118)  x 1000; NaN, +-inf, zero and negative -> 0
==========  ==================  ===========================================================

Both byte orders (``is_bigendian``) are honoured, rows may be padded (``step`` larger than
``width * bytes_per_pixel``; the padding is cropped). Every failure raises
:class:`~ihpe_ros.errors.ImageDecodeError` with a ``reason`` attribute, one of
:data:`DECODE_REASONS`, that the node counts in its diagnostics:

============  ==========================================================================
reason        meaning
============  ==========================================================================
``empty``     height or width is 0
``encoding``  an encoding that is not a depth encoding (e.g. ``rgb8``) or not known at all
``step``      ``step`` smaller than ``width * bytes_per_pixel``
``size``      ``len(data) != step * height``, or the image exceeds :data:`MAX_PIXELS`
``data``      ``data`` is not a byte buffer, or a field is missing / of the wrong type
============  ==========================================================================

CameraInfo
----------
:func:`intrinsics_from_camera_info` uses ``P``'s left 3x3 block: by ``CameraInfo``'s definition
the camera matrix of the rectified image, which depth topics such as ``image_rect_raw`` carry
(RealSense drivers fill ``P = [K|0]`` with zero distortion, so either gives the same). If ``P`` is
all zeros or not finite, it falls back to ``K`` (the raw image's camera matrix), and raises
:class:`~ihpe_ros.errors.IntrinsicsError` when neither is usable.

The operational fields are applied as ``CameraInfo.msg`` defines them
(:func:`camera_model_from_camera_info`): an image of the size of the ``roi`` window of the
calibrated ``width`` x ``height`` (full-resolution pixels; all zeros is the whole image), binned by
``binning_x`` x ``binning_y`` (0 and 1 are no binning), gets that window's camera: the principal
point moved by the window's offset, both scaled to the binned pixels, whose centres lie at
``binning * (u + 0.5) - 0.5`` of the full-resolution ones (:meth:`Intrinsics.scaled`'s convention,
that of block-averaging binning; image_geometry's ``cx / binning``, that of keeping every
``binning``-th pixel, differs by a quarter pixel at 2x2). The offsets are the raw ``roi``'s also
when ``do_rectify`` is set (image_geometry then derives a rectified window from the distortion;
``P`` describes a rectified image). Any other image is matched to the calibrated size alone, as
it is or scaled by one common factor (a binned or decimated stream whose CameraInfo keeps the full
size), so that a driver that fills ``roi`` loosely (with the image's own size, or in binned
pixels) still gets the camera it meant; an unusable ``roi`` or binning is ignored the same way,
with a note. RealSense and most depth drivers leave these fields 0.
"""

from __future__ import annotations

import array
import math
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from ihpe_ros.camera import Intrinsics
from ihpe_ros.errors import ImageDecodeError, IntrinsicsError

__all__ = [
    'DECODE_REASONS',
    'DEPTH_ENCODINGS',
    'ENCODINGS',
    'MAX_BINNING',
    'MAX_PIXELS',
    'MAX_SCALE',
    'CameraModel',
    'Encoding',
    'camera_model_from_camera_info',
    'decode_depth',
    'encode_depth',
    'image_fields',
    'intrinsics_from_camera_info',
    'reject',
]

#: Reasons carried by :class:`ImageDecodeError` from :func:`decode_depth`.
DECODE_REASONS = ('empty', 'encoding', 'step', 'size', 'data')
#: Larger images are rejected (reason ``size``) before any allocation: 16 Mpixel.
MAX_PIXELS = 4096 * 4096


@dataclass(frozen=True)
class Encoding:
    """One ``sensor_msgs/Image`` encoding: numpy base type, channels, and depth scale to mm."""

    dtype: str
    channels: int
    mm_per_unit: float | None = None

    @property
    def pixel_bytes(self) -> int:
        return np.dtype(self.dtype).itemsize * self.channels


def _table() -> dict[str, Encoding]:
    table = {
        'rgb8': Encoding('u1', 3), 'bgr8': Encoding('u1', 3), 'rgba8': Encoding('u1', 4),
        'bgra8': Encoding('u1', 4), 'mono8': Encoding('u1', 1), 'rgb16': Encoding('u2', 3),
        'bgr16': Encoding('u2', 3), 'rgba16': Encoding('u2', 4), 'bgra16': Encoding('u2', 4),
        'mono16': Encoding('u2', 1, 1.0), 'yuv422': Encoding('u1', 2),
        'yuv422_yuy2': Encoding('u1', 2), 'bayer_rggb8': Encoding('u1', 1),
        'bayer_bggr8': Encoding('u1', 1), 'bayer_gbrg8': Encoding('u1', 1),
        'bayer_grbg8': Encoding('u1', 1), 'bayer_rggb16': Encoding('u2', 1),
        'bayer_bggr16': Encoding('u2', 1), 'bayer_gbrg16': Encoding('u2', 1),
        'bayer_grbg16': Encoding('u2', 1),
    }
    for bits, kinds in ((8, 'US'), (16, 'US'), (32, 'SF'), (64, 'F')):
        for kind in kinds:
            base = {'U': 'u', 'S': 'i', 'F': 'f'}[kind] + str(bits // 8)
            for channels in (1, 2, 3, 4):
                table[f'{bits}{kind}C{channels}'] = Encoding(base, channels)
    table['16UC1'] = Encoding('u2', 1, 1.0)
    table['32FC1'] = Encoding('f4', 1, 1000.0)
    return table


#: Every ``sensor_msgs/image_encodings`` name this module knows, for checks and messages.
ENCODINGS: Mapping[str, Encoding] = MappingProxyType(_table())
#: Encodings :func:`decode_depth` accepts.
DEPTH_ENCODINGS = tuple(name for name, enc in ENCODINGS.items() if enc.mm_per_unit is not None)


def reject(reason: str, message: str) -> ImageDecodeError:
    """Build an :class:`ImageDecodeError` carrying ``reason`` (one of :data:`DECODE_REASONS`)."""
    err = ImageDecodeError(message)
    err.reason = reason
    return err


def _byte_buffer(data: object) -> np.ndarray:
    """View any byte container as a 1-D uint8 array (no copy where possible)."""
    if isinstance(data, np.ndarray):
        if data.dtype != np.uint8:
            raise reject('data', f'image data must be uint8, got numpy dtype {data.dtype}')
        return data.reshape(-1)
    if isinstance(data, array.array):
        if data.itemsize != 1:
            raise reject('data', f'image data must be a byte array, got array typecode '
                                 f'{data.typecode!r}')
        return np.frombuffer(data, dtype=np.uint8)
    if isinstance(data, (bytes, bytearray, memoryview)):
        return np.frombuffer(data, dtype=np.uint8)
    if isinstance(data, (list, tuple)):
        try:
            values = np.asarray(data).reshape(-1)
        except (ValueError, TypeError) as err:
            raise reject('data', f'image data list is not bytes: {err}') from None
        if values.size and (values.dtype.kind not in 'iu' or values.min() < 0
                            or values.max() > 255):
            raise reject('data', 'image data list must hold integers 0..255, got '
                                 f'{values.dtype} values')
        return values.astype(np.uint8)
    raise reject('data', f'image data must be bytes, array.array or numpy uint8, got '
                         f'{type(data).__name__}')


def _int_field(msg: object, name: str) -> int:
    try:
        value = getattr(msg, name)
    except AttributeError:
        raise reject('data', f'image message has no field {name!r}') from None
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
        raise reject('data', f'image field {name} must be a non-negative integer, got {value!r}')
    return int(value)


def decode_depth(msg: object, integer_unit_mm: float = 1.0) -> np.ndarray:
    """Decode a depth ``sensor_msgs/Image`` into millimetres.

    Parameters
    ----------
    msg : sensor_msgs/Image (rclpy or rosbags) or any object with its fields
        Encoding one of :data:`DEPTH_ENCODINGS`.
    integer_unit_mm : float
        Millimetres per unit of an integer encoding (``16UC1``, ``mono16``): 1 as REP 118 says
        and RealSense D400 cameras send; 0.125 for an SR300/SR305, 0.25 for an L515, whose
        drivers publish the sensor's own units. Float (metre) encodings are not affected.

    Returns
    -------
    ndarray of shape (height, width), float32, mm
        A new array (never a view of ``msg.data``); 0 marks invalid pixels; never NaN or inf.

    Raises
    ------
    ImageDecodeError
        With ``reason`` in :data:`DECODE_REASONS`.
    """
    height = _int_field(msg, 'height')
    width = _int_field(msg, 'width')
    step = _int_field(msg, 'step')
    encoding = getattr(msg, 'encoding', None)
    if not isinstance(encoding, str):
        raise reject('data', f'image encoding must be a string, got {encoding!r}')
    enc = ENCODINGS.get(encoding)
    if enc is None or enc.mm_per_unit is None:
        known = 'a known non-depth' if enc is not None else 'an unknown'
        raise reject('encoding', f'expected a depth encoding {list(DEPTH_ENCODINGS)}, got '
                                 f'{known} encoding {encoding!r}')
    if height == 0 or width == 0:
        raise reject('empty', f'image is empty: {width}x{height}')
    if height * width > MAX_PIXELS:
        raise reject('size', f'image {width}x{height} exceeds {MAX_PIXELS} pixels')
    pixel = enc.pixel_bytes
    if step < width * pixel:
        raise reject('step', f'step must be >= width * {pixel} = {width * pixel} bytes for '
                             f'{encoding}, got {step}')
    buf = _byte_buffer(getattr(msg, 'data', None))
    if buf.size != step * height:
        raise reject('size', f'data has {buf.size} bytes, expected step * height = '
                             f'{step} * {height} = {step * height}')
    big = bool(getattr(msg, 'is_bigendian', False))
    dtype = np.dtype(enc.dtype).newbyteorder('>' if big else '<')
    rows = buf.reshape(height, step)[:, :width * pixel]
    pixels = np.ascontiguousarray(rows).view(dtype).reshape(height, width)
    depth = pixels.astype(np.float32)
    unit = enc.mm_per_unit * (integer_unit_mm if enc.dtype[0] in 'ui' else 1.0)
    if unit != 1.0:
        with np.errstate(over='ignore', invalid='ignore'):
            depth *= np.float32(unit)
    if depth.dtype.kind == 'f' and enc.dtype.startswith('f'):
        depth[~np.isfinite(depth) | (depth < 0)] = 0.0
    return depth


def encode_depth(depth: np.ndarray, encoding: str = '16UC1', *, bigendian: bool = False,
                 row_padding: int = 0) -> dict:
    """Build the fields of a depth ``sensor_msgs/Image`` (for tests, bag writers and replays).

    Parameters
    ----------
    depth : ndarray of shape (H, W)
        Depth in mm (for ``16UC1``/``mono16``; rounded, clipped to 0..65535) or mm converted to m
        for ``32FC1``; 0 = invalid (stored as NaN in ``32FC1``, as REP 118 asks).
    encoding : str
        One of :data:`DEPTH_ENCODINGS`.
    bigendian : bool
        Byte order of ``data``.
    row_padding : int
        Extra bytes at the end of each row (``step = width * pixel + row_padding``).

    Returns
    -------
    dict
        ``height``, ``width``, ``encoding``, ``is_bigendian`` (int 0/1), ``step``, ``data``
        (bytes).
    """
    enc = ENCODINGS.get(encoding)
    if enc is None or enc.mm_per_unit is None:
        raise ValueError(f'expected a depth encoding {list(DEPTH_ENCODINGS)}, got {encoding!r}')
    depth = np.asarray(depth, dtype=np.float64)
    if depth.ndim != 2:
        raise ValueError(f'depth must be 2-D, got shape {depth.shape}')
    if enc.dtype == 'u2':
        values = np.clip(np.rint(np.nan_to_num(depth)), 0, 65535)
    else:
        values = np.where(depth > 0, depth / enc.mm_per_unit, np.nan)
    dtype = np.dtype(enc.dtype).newbyteorder('>' if bigendian else '<')
    pixels = values.astype(dtype)
    h, w = depth.shape
    rows = pixels.view(np.uint8).reshape(h, w * enc.pixel_bytes)
    if row_padding:
        rows = np.concatenate([rows, np.full((h, row_padding), 0xAB, np.uint8)], axis=1)
    return {'height': h, 'width': w, 'encoding': encoding, 'is_bigendian': int(bigendian),
            'step': w * enc.pixel_bytes + row_padding, 'data': rows.tobytes()}


def image_fields(image: np.ndarray, encoding: str = 'bgr8') -> dict:
    """Fields of a ``sensor_msgs/Image`` holding ``image`` (little-endian, unpadded).

    Parameters
    ----------
    image : ndarray of shape (H, W) or (H, W, C)
        Pixel array whose dtype and channels match ``encoding``, e.g. (H, W, 3) uint8 for bgr8.
    encoding : str
        A name from :data:`ENCODINGS`.
    """
    enc = ENCODINGS.get(encoding)
    if enc is None:
        raise ValueError(f'unknown image encoding {encoding!r}')
    image = np.ascontiguousarray(image, dtype=np.dtype(enc.dtype).newbyteorder('<'))
    channels = 1 if image.ndim == 2 else image.shape[2]
    if channels != enc.channels:
        raise ValueError(f'{encoding} needs {enc.channels} channels, got shape {image.shape}')
    h, w = image.shape[:2]
    return {'height': h, 'width': w, 'encoding': encoding, 'is_bigendian': 0,
            'step': w * enc.pixel_bytes, 'data': image.tobytes()}


def _camera_matrix(values: object, size: int) -> tuple[float, float, float, float] | None:
    try:
        m = np.asarray(values, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        return None
    if m.size != size:
        return None
    stride = 3 if size == 9 else 4
    fx, cx, fy, cy = m[0], m[2], m[stride + 1], m[stride + 2]
    if not all(math.isfinite(v) for v in (fx, fy, cx, cy)) or fx <= 0 or fy <= 0:
        return None
    return float(fx), float(fy), float(cx), float(cy)


@dataclass(frozen=True)
class CameraModel:
    """The cameras a ``sensor_msgs/CameraInfo`` describes.

    Attributes
    ----------
    calibrated : Intrinsics
        The camera of the calibrated ``width`` x ``height`` image (``P``'s left 3x3, else ``K``).
    window : Intrinsics or None
        The camera of the ``roi`` window, binned (``CameraInfo.msg``); None when ``roi`` and
        binning are unset, or when they are unusable (``note`` says why).
    note : str
        Why ``roi`` or binning were not applied ('' when they were, or were unset).
    """

    calibrated: Intrinsics
    window: Intrinsics | None = None
    note: str = ''

    def for_image(self, width: int, height: int) -> Intrinsics | None:
        """The camera of a ``width`` x ``height`` image, or None when no size fits.

        The window's when the image has its size; else the calibrated camera's, as it is or
        for the same camera at 1/16 to 16 times the size, both sides scaled alike to the pixel (a
        binned or decimated stream whose CameraInfo keeps the full size: drivers that do not
        fill ``binning_*``, or a downstream resize).
        """
        if self.window is not None and (self.window.width, self.window.height) == (width, height):
            return self.window
        cal = self.calibrated
        if (cal.width, cal.height) == (width, height):
            return cal
        factor = width / cal.width
        if 1.0 / MAX_SCALE <= factor <= MAX_SCALE and abs(cal.height * factor - height) < 0.5:
            return cal.scaled(factor)
        return None

    def describe(self) -> str:
        """The sizes this camera model fits, for messages: ``'640x480'`` or ``'640x480 (roi
        window 320x240)'``."""
        cal = self.calibrated
        if self.window is None:
            return f'{cal.width}x{cal.height}'
        return f'{cal.width}x{cal.height} (roi window {self.window.width}x{self.window.height})'


#: Largest factor between a CameraInfo's size and a binned or decimated image taken as the same
#: camera (both ways).
MAX_SCALE = 16.0

#: Largest ``binning_x`` / ``binning_y`` taken (cameras bin by 2, 4 or 8).
MAX_BINNING = 16


def camera_model_from_camera_info(info: object, image_size: tuple[int, int] | None = None
                                  ) -> CameraModel:
    """The calibrated camera and the ``roi``/binning window of a ``sensor_msgs/CameraInfo``.

    Parameters
    ----------
    info : sensor_msgs/CameraInfo (rclpy or rosbags)
    image_size : (width, height), optional
        The calibrated size when the message's ``width``/``height`` are 0.

    Returns
    -------
    CameraModel
        An unusable ``roi`` or binning (a window outside the calibrated image, a binning above
        :data:`MAX_BINNING`, fields that are no integers) is not applied: ``window`` is None and
        ``note`` says why; the frames are then matched to the calibrated size alone.

    Raises
    ------
    IntrinsicsError
        When neither ``P`` nor ``K`` holds positive finite focal lengths and a finite principal
        point, the principal point lies far outside the image
        (:meth:`~ihpe_ros.camera.Intrinsics.principal_point_problem`), or the image size is
        unknown.
    """
    params = _camera_matrix(getattr(info, 'p', None), 12)
    if params is None:
        params = _camera_matrix(getattr(info, 'k', None), 9)
    if params is None:
        raise IntrinsicsError(f'CameraInfo has no usable camera matrix: K = '
                              f'{list(np.asarray(getattr(info, "k", []), float).ravel())!r}, '
                              f'P = {list(np.asarray(getattr(info, "p", []), float).ravel())!r}')
    width, height = int(getattr(info, 'width', 0) or 0), int(getattr(info, 'height', 0) or 0)
    if (width == 0 or height == 0) and image_size is not None:
        width, height = int(image_size[0]), int(image_size[1])
    if width <= 0 or height <= 0:
        raise IntrinsicsError(f'CameraInfo has no image size: {width}x{height}')
    fx, fy, cx, cy = params
    calibrated = Intrinsics(fx, fy, cx, cy, width, height)
    problem = calibrated.principal_point_problem()
    if problem:
        raise IntrinsicsError(f'CameraInfo: {problem}')
    try:
        window = _window(info, calibrated)
    except IntrinsicsError as err:
        return CameraModel(calibrated, None, f'{err}; roi and binning not applied')
    return CameraModel(calibrated, window)


def intrinsics_from_camera_info(info: object, image_size: tuple[int, int] | None = None
                                ) -> Intrinsics:
    """The camera of the images a ``sensor_msgs/CameraInfo`` describes: its ``roi`` window's
    when one is set and usable, else the calibrated image's (:func:`camera_model_from_camera_info`,
    same parameters and errors)."""
    model = camera_model_from_camera_info(info, image_size)
    return model.window or model.calibrated


def _window(info: object, calibrated: Intrinsics) -> Intrinsics | None:
    """The camera of a CameraInfo's ``roi`` window, binned; None when neither is set.

    Raises IntrinsicsError when they are unusable.
    """
    x0, y0, width, height = _roi_window(getattr(info, 'roi', None), calibrated.width,
                                        calibrated.height)
    bx, by = _binning(info, 'binning_x'), _binning(info, 'binning_y')
    if (x0, y0, width, height, bx, by) == (0, 0, calibrated.width, calibrated.height, 1, 1):
        return None
    if width < bx or height < by:
        raise IntrinsicsError(f'CameraInfo window {width}x{height} is smaller than its binning '
                              f'{bx}x{by}')
    c = calibrated
    return Intrinsics(c.fx / bx, c.fy / by, (c.cx - x0 + 0.5) / bx - 0.5,
                      (c.cy - y0 + 0.5) / by - 0.5, width // bx, height // by)


def _binning(info: object, name: str) -> int:
    """A CameraInfo's ``binning_x`` or ``binning_y`` as a factor (0 and 1 are no binning)."""
    value = getattr(info, name, 0) or 0
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise IntrinsicsError(f'CameraInfo {name} must be an integer, got {value!r}')
    if not 0 <= value <= MAX_BINNING:
        raise IntrinsicsError(f'CameraInfo {name} = {value} is outside 0..{MAX_BINNING}')
    return max(1, int(value))


def _roi_window(roi: object, width: int, height: int) -> tuple[int, int, int, int]:
    """``(x_offset, y_offset, width, height)`` of a CameraInfo's ``roi`` in the calibrated
    ``width`` x ``height`` image (the whole image when ``roi`` is absent or its size is 0)."""
    if roi is None:
        return 0, 0, width, height
    fields = [getattr(roi, name, 0) or 0 for name in ('x_offset', 'y_offset', 'width', 'height')]
    if any(isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0 for v in fields):
        raise IntrinsicsError(f'CameraInfo roi fields must be non-negative integers, got {fields}')
    x0, y0, w, h = (int(v) for v in fields)
    if w == 0 or h == 0:
        # CameraInfo.msg: the default roi (all zeros) is the full resolution.
        return 0, 0, width, height
    if x0 + w > width or y0 + h > height:
        raise IntrinsicsError(f'CameraInfo roi {w}x{h} at ({x0}, {y0}) lies outside the '
                              f'calibrated {width}x{height} image')
    return x0, y0, w, h
