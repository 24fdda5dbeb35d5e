# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""The one frame type that dataset readers, the synthetic engine and training code exchange."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ihpe_ros.camera import Intrinsics
from ihpe_ros.errors import DatasetFormatError
from ihpe_ros.joints import MSRA21, JointLayout

__all__ = ['LabelledFrame', 'check_dataset_camera']


@dataclass
class LabelledFrame:
    """One depth frame with whatever labels its source has.

    Attributes
    ----------
    depth_mm : ndarray of shape (H, W), uint16 or float32
        Depth in millimetres; 0 marks an invalid pixel.
    intrinsics : Intrinsics
        The camera that took (or rendered) the frame.
    joints_mm : ndarray of shape (J, 3), float32, or None
        Ground-truth joints in ``layout`` order, mm, camera optical frame (x right, y down, z
        forward). None where the source has no labels.
    layout : JointLayout
        Joint order of ``joints_mm`` (MSRA's 21 joints unless the source says otherwise).
    stretched : ndarray of shape (5,), bool, or None
        Stretched-out flags per finger (index, middle, ring, little, thumb), where known.
    mask : ndarray of shape (H, W), bool, or None
        Ground-truth hand mask (synthetic frames; MSRA15 frames: their valid pixels, the
        dataset storing the segmented hand).
    subject : str
        Subject id (``'P0'`` … for MSRA15, ``'0'`` … for synthetic data).
    gesture : str
        Gesture name where known (``'1'`` … ``'Y'`` for MSRA15), else ``''``.
    name : str
        Where the frame came from, e.g. ``'P0/1/000000_depth.bin'``.
    """

    depth_mm: np.ndarray
    intrinsics: Intrinsics
    joints_mm: np.ndarray | None = None
    layout: JointLayout = MSRA21
    stretched: np.ndarray | None = None
    mask: np.ndarray | None = None
    subject: str = ''
    gesture: str = ''
    name: str = ''


def check_dataset_camera(frame: LabelledFrame, camera: Intrinsics, dataset: str) -> None:
    """Raise DatasetFormatError unless ``frame`` was taken through ``camera``.

    The MSRA15, ICVL and NYU layouts keep no camera of their own: their readers take the
    dataset's, so a frame of another camera would be read back with its joints misplaced.
    """
    if not camera.same_camera(frame.intrinsics):
        k = frame.intrinsics
        raise DatasetFormatError(
            f'frame {frame.name!r} was taken through fx={k.fx:g} fy={k.fy:g} cx={k.cx:g} '
            f'cy={k.cy:g} ({k.width}x{k.height}); the {dataset} layout keeps no camera and its '
            f'readers assume fx={camera.fx:g} fy={camera.fy:g} cx={camera.cx:g} cy={camera.cy:g} '
            f'({camera.width}x{camera.height}): render through that camera')
