# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""NYU hand pose dataset: reader and writer.

Depth images are 640x480 8-bit colour PNG with depth (mm) = G * 256 + B (OpenCV gives BGR, so
channel 0 is B and channel 1 is G). Label lines hold the 14 evaluation joints as (u v d), NYU14
order, with or without a leading name; intrinsics fx 588.03, fy 587.07, centre (320, 240). NYU's
published evaluation back-projects with fy = -587.07 (y up); this reader uses +587.07, i.e. the
camera optical frame (y down). 3D errors are the same either way.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np

from ihpe_ros.camera import NYU_INTRINSICS, Intrinsics
from ihpe_ros.datasets.icvl import UvdImageWriter, iter_labelled_images
from ihpe_ros.errors import ImageDecodeError
from ihpe_ros.frames import LabelledFrame
from ihpe_ros.joints import NYU14

__all__ = ['NYU_INTRINSICS', 'NyuWriter', 'iter_nyu', 'read_nyu_depth', 'write_nyu_depth']


def read_nyu_depth(path: str | Path) -> np.ndarray:
    """Read an NYU depth PNG.

    Returns
    -------
    ndarray of shape (H, W), uint16
        Depth, mm (G * 256 + B), 0 = invalid.
    """
    import cv2

    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise ImageDecodeError(f'cannot read NYU depth image {path}')
    if image.ndim != 3 or image.shape[2] < 3 or image.dtype != np.uint8:
        raise ImageDecodeError(f'{path}: expected an 8-bit colour PNG (depth = G*256 + B), '
                               f'found dtype {image.dtype} shape {image.shape}')
    return (image[:, :, 1].astype(np.uint16) << 8) | image[:, :, 0].astype(np.uint16)


def write_nyu_depth(path: str | Path, depth_mm: np.ndarray) -> None:
    """Write ``(H, W)`` depth in mm as an NYU PNG (B = low byte, G = high byte, R = 0)."""
    import cv2

    depth = np.clip(np.rint(np.asarray(depth_mm, dtype=np.float64)), 0, 65535).astype(np.uint16)
    image = np.zeros(depth.shape + (3,), dtype=np.uint8)
    image[:, :, 0] = depth & 0xFF
    image[:, :, 1] = depth >> 8
    if not cv2.imwrite(str(path), image):
        raise ImageDecodeError(f'cannot write NYU depth image {path}')


def iter_nyu(root: str | Path, label_file: str | Path, list_file: str | Path | None = None,
             intrinsics: Intrinsics = NYU_INTRINSICS) -> Iterator[LabelledFrame]:
    """Stream NYU frames.

    Parameters
    ----------
    root : str or Path
        Folder the image names are relative to.
    label_file : str or Path
        Lines ``[name] u1 v1 d1 ... u14 v14 d14`` (NYU14 order).
    list_file : str or Path, optional
        Image names, one per line (e.g. ``nyu_test_list.txt``), for label files without names.
    intrinsics : Intrinsics
        fx 588.03, fy 587.07, centre (320, 240) by default.

    Yields
    ------
    LabelledFrame
        ``depth_mm`` (480, 640) uint16 mm; ``joints_mm`` (14, 3) float32 mm, optical frame.
    """
    return iter_labelled_images(root, label_file, NYU14, intrinsics, read_nyu_depth, list_file)


class NyuWriter(UvdImageWriter):
    """Write NYU14 frames as NYU depth PNGs plus ``labels.txt`` (a context manager)."""

    def __init__(self, root: str | Path, label_name: str = 'labels.txt'):
        super().__init__(root, NYU14, write_nyu_depth, label_name, NYU_INTRINSICS, 'NYU')
