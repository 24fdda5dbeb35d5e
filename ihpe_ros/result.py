# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""What the tracker returns for one depth frame."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ihpe_ros.joints import NUM_FINGERS, NUM_JOINTS

__all__ = ['TrackResult']


@dataclass
class TrackResult:
    """The tracker's answer for one depth frame; "no hand" is a normal result, not an error.

    Attributes
    ----------
    hand : bool
        Whether a hand was found. When False, ``joints_mm`` is all zeros and ``reason`` says why.
    joints_mm : ndarray of shape (21, 3), float32
        Joints in the canonical MSRA order, mm, camera optical frame. Never NaN.
    stretched : ndarray of shape (5,), bool
        Stretched-out flags, index, middle, ring, little, thumb.
    confidence : ndarray of shape (21,), float32
        Per-joint confidence in [0, 1].
    refined : ndarray of shape (21,), bool
        Joints re-estimated by neighbour-pixel voting.
    mask : ndarray of shape (H, W), bool, or None
        The hand mask the estimate came from.
    timings_ms : dict of str to float
        Wall time of each stage, milliseconds.
    reason : str
        Empty when a hand was found, else a short reason such as ``'no hand in depth range'``.
    baseline_joints_mm : ndarray of shape (21, 3), float32, or None
        The cascade's estimate before refinement (for evaluation and debugging).
    """

    hand: bool
    joints_mm: np.ndarray = field(
        default_factory=lambda: np.zeros((NUM_JOINTS, 3), np.float32))
    stretched: np.ndarray = field(default_factory=lambda: np.zeros(NUM_FINGERS, bool))
    confidence: np.ndarray = field(default_factory=lambda: np.zeros(NUM_JOINTS, np.float32))
    refined: np.ndarray = field(default_factory=lambda: np.zeros(NUM_JOINTS, bool))
    mask: np.ndarray | None = None
    timings_ms: dict = field(default_factory=dict)
    reason: str = ''
    baseline_joints_mm: np.ndarray | None = None

    @classmethod
    def no_hand(cls, reason: str, timings_ms: dict | None = None) -> TrackResult:
        """A result for a frame without a usable hand."""
        return cls(hand=False, reason=reason, timings_ms=dict(timings_ms or {}))
