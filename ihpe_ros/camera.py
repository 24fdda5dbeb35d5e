# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Pinhole camera intrinsics and projection, in the camera optical frame of REP 103.

The optical frame has x right, y down and z forward. Inside the package, 3D points are in
millimetres; ROS topics carry metres (the node converts at its boundary). Dataset conventions that
differ (MSRA's y-up, z-negative joint files; NYU's y-up evaluation) are converted by their readers.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np

from ihpe_ros.errors import IntrinsicsError

__all__ = ['Intrinsics', 'MAX_PRINCIPAL_POINT_PX', 'MSRA_INTRINSICS', 'ICVL_INTRINSICS',
           'NYU_INTRINSICS']


#: Largest principal point coordinate taken, pixels (float32 keeps 1/16 pixel below 2**20).
MAX_PRINCIPAL_POINT_PX = 2**20


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics of a depth camera.

    Attributes
    ----------
    fx, fy : float
        Focal lengths, pixels.
    cx, cy : float
        Principal point, pixels (pixel centres at integer coordinates).
    width, height : int
        Image size, pixels.
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    def __post_init__(self) -> None:
        for name in ('fx', 'fy', 'cx', 'cy', 'width', 'height'):
            value = getattr(self, name)
            # (Plain floats and ints first: this runs a few times per frame.)
            if type(value) is not float and type(value) is not int and (
                    isinstance(value, bool) or not isinstance(value, numbers.Real)):
                raise IntrinsicsError(f'intrinsics {name} must be a number, got {value!r}')
        for name in ('width', 'height'):
            value = getattr(self, name)
            if type(value) is int:
                continue
            if not math.isfinite(value) or value != int(value):
                raise IntrinsicsError(f'image {name} must be a whole number of pixels, got '
                                      f'{value!r}')
            object.__setattr__(self, name, int(value))
        values = (self.fx, self.fy, self.cx, self.cy)
        if not all(math.isfinite(v) for v in values):
            raise IntrinsicsError(f'intrinsics must be finite, got fx, fy, cx, cy = {values!r}')
        if self.fx <= 0 or self.fy <= 0:
            raise IntrinsicsError(f'focal lengths must be positive, got fx={self.fx!r}, '
                                  f'fy={self.fy!r}')
        if self.width <= 0 or self.height <= 0:
            raise IntrinsicsError(f'image size must be positive, got {self.width!r}x'
                                  f'{self.height!r}')

    @classmethod
    def from_k(cls, k, width: int, height: int) -> Intrinsics:
        """Build from a row-major 3x3 camera matrix, e.g. ``sensor_msgs/CameraInfo.k``.

        Parameters
        ----------
        k : sequence of 9 float
            ``[fx, 0, cx, 0, fy, cy, 0, 0, 1]``.
        width, height : int
            Image size, pixels.
        """
        k = np.asarray(k, dtype=np.float64).reshape(-1)
        if k.size != 9:
            raise IntrinsicsError(f'camera matrix K must have 9 entries, got {k.size}')
        return cls(fx=float(k[0]), fy=float(k[4]), cx=float(k[2]), cy=float(k[5]),
                   width=int(width), height=int(height))

    def principal_point_problem(self) -> str:
        """Why the principal point is unusable, or '' when it is not.

        Beyond :data:`MAX_PRINCIPAL_POINT_PX` from the image's corner, float32 pixel coordinates
        lose their sub-pixel precision (and past 3.4e38 are not numbers at all): such a value is
        a wrong calibration or garbage. Any nearer value is kept: the principal point of an roi
        window's or a crop's camera may lie well off its image.
        """
        if abs(self.cx) <= MAX_PRINCIPAL_POINT_PX and abs(self.cy) <= MAX_PRINCIPAL_POINT_PX:
            return ''
        return (f'principal point ({self.cx:g}, {self.cy:g}) lies more than '
                f'{MAX_PRINCIPAL_POINT_PX} pixels from the image')

    def same_camera(self, other: Intrinsics) -> bool:
        """Whether ``other`` has this image size and these focal lengths and principal point
        (to a millionth of a pixel)."""
        mine = (self.fx, self.fy, self.cx, self.cy)
        theirs = (other.fx, other.fy, other.cx, other.cy)
        return ((self.width, self.height) == (other.width, other.height)
                and all(abs(a - b) <= 1e-6 for a, b in zip(mine, theirs)))

    def k_matrix(self) -> np.ndarray:
        """Return the (3, 3) float64 camera matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def scaled(self, factor: float) -> Intrinsics:
        """Intrinsics of the same camera with the image resized by ``factor``."""
        return Intrinsics(self.fx * factor, self.fy * factor, (self.cx + 0.5) * factor - 0.5,
                          (self.cy + 0.5) * factor - 0.5, max(1, round(self.width * factor)),
                          max(1, round(self.height * factor)))

    def project(self, points_mm: np.ndarray) -> np.ndarray:
        """Project 3D points to pixels.

        Parameters
        ----------
        points_mm : ndarray of shape (..., 3)
            Points in the camera optical frame, mm; z must be positive.

        Returns
        -------
        ndarray of shape (..., 3), float64
            ``(u, v, z)``: pixel column, pixel row, depth in mm.
        """
        p = np.asarray(points_mm, dtype=np.float64)
        z = p[..., 2]
        if np.all(z > 0):
            # The usual case, with nothing to silence (np.errstate costs more than the
            # arithmetic on a hand's few joints).
            u = self.fx * p[..., 0] / z + self.cx
            v = self.fy * p[..., 1] / z + self.cy
        else:
            with np.errstate(divide='ignore', invalid='ignore'):
                u = self.fx * p[..., 0] / z + self.cx
                v = self.fy * p[..., 1] / z + self.cy
        return np.stack([u, v, z], axis=-1)

    def unproject(self, uvz: np.ndarray) -> np.ndarray:
        """Back-project pixels with depth to 3D.

        Parameters
        ----------
        uvz : ndarray of shape (..., 3)
            Pixel column, pixel row, depth in mm.

        Returns
        -------
        ndarray of shape (..., 3), float64
            Points in the camera optical frame, mm.
        """
        q = np.asarray(uvz, dtype=np.float64)
        z = q[..., 2]
        x = (q[..., 0] - self.cx) * z / self.fx
        y = (q[..., 1] - self.cy) * z / self.fy
        return np.stack([x, y, z], axis=-1)

    def unproject_image(self, depth_mm: np.ndarray) -> np.ndarray:
        """Back-project every pixel of a depth image.

        Parameters
        ----------
        depth_mm : ndarray of shape (H, W)
            Depth, mm (0 = invalid).

        Returns
        -------
        ndarray of shape (H, W, 3), float32
            Points in the camera optical frame, mm; invalid pixels have z = 0.
        """
        h, w = depth_mm.shape
        z = depth_mm.astype(np.float32)
        u = np.arange(w, dtype=np.float32)[None, :]
        v = np.arange(h, dtype=np.float32)[:, None]
        x = (u - np.float32(self.cx)) * z / np.float32(self.fx)
        y = (v - np.float32(self.cy)) * z / np.float32(self.fy)
        return np.stack([x, y, z], axis=-1)


#: MSRA15 and ICVL tracking camera: 320x240, f = 241.42, centre (160, 120).
MSRA_INTRINSICS = Intrinsics(241.42, 241.42, 160.0, 120.0, 320, 240)
#: ICVL test-set evaluation intrinsics (published results): f = 240.99 / 240.96, centre (160, 120).
ICVL_INTRINSICS = Intrinsics(240.99, 240.96, 160.0, 120.0, 320, 240)
#: NYU Kinect: 640x480, fx 588.03, fy 587.07, centre (320, 240).
NYU_INTRINSICS = Intrinsics(588.03, 587.07, 320.0, 240.0, 640, 480)
