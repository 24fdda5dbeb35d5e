# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""The classical peer: fingertips from the hand contour's convex hull and convexity defects.

This is what many ROS hobby packages do with OpenCV: take the hand contour, its convex hull and
the convexity defects (the valleys between fingers); hull points that sit between deep defects,
or far enough from the palm, are reported as fingertips. It names no fingers and estimates no
other joint. It is here only so that ``ihpe-ros bench`` can put the tracker next to it on the
same frames.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ihpe_ros.camera import Intrinsics
from ihpe_ros.segmentation import palm_from_mask

__all__ = ['ConvexHullParams', 'TipMatch', 'convex_hull_fingertips', 'match_tips_one_to_one',
           'match_tips_to_truth']


@dataclass(frozen=True)
class ConvexHullParams:
    """Settings of the convex-hull peer.

    Attributes
    ----------
    min_defect_depth_frac : float
        A defect counts as a valley between fingers when it is deeper than this fraction of the
        palm radius (the maximum of the distance transform).
    min_tip_distance_frac : float
        A hull point counts as a fingertip only when it lies further than this many palm radii from
        the palm centre.
    merge_radius_frac : float
        Hull points closer than this many palm radii are merged into one tip.
    """

    min_defect_depth_frac: float = 0.6
    min_tip_distance_frac: float = 1.6
    merge_radius_frac: float = 0.5


def _tip_depth_mm(depth_mm: np.ndarray, mask: np.ndarray, uv: np.ndarray, half: int) -> float:
    """Median valid hand depth in a small window around a pixel, mm (0 if none)."""
    h, w = depth_mm.shape
    u, v = int(round(uv[0])), int(round(uv[1]))
    window = (slice(max(0, v - half), min(h, v + half + 1)),
              slice(max(0, u - half), min(w, u + half + 1)))
    values = depth_mm[window][mask[window] & (depth_mm[window] > 0)]
    return float(np.median(values)) if values.size else 0.0


def convex_hull_fingertips(mask: np.ndarray, depth_mm: np.ndarray, intrinsics: Intrinsics,
                           params: ConvexHullParams = ConvexHullParams()) -> np.ndarray:
    """Fingertips of a hand mask by convex hull and convexity defects.

    Parameters
    ----------
    mask : ndarray of shape (H, W), bool
        Hand mask.
    depth_mm : ndarray of shape (H, W), float32
        Depth, mm (0 invalid).
    intrinsics : Intrinsics

    Returns
    -------
    ndarray of shape (K, 3), float64
        Fingertips in the camera optical frame, mm; K may be 0.
    """
    mask_u8 = mask.astype(np.uint8)
    contours, _ = cv2.findContours(mask_u8, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        return np.zeros((0, 3))
    contour = max(contours, key=cv2.contourArea)
    if len(contour) < 5:
        return np.zeros((0, 3))
    palm_uv, palm_radius = palm_from_mask(mask_u8)
    palm = palm_uv.astype(np.float64)

    hull_idx = cv2.convexHull(contour, returnPoints=False)
    points = contour[:, 0, :].astype(np.float64)
    candidates = []
    try:
        defects = cv2.convexityDefects(contour, hull_idx)
    except cv2.error:
        defects = None
    if defects is not None:
        defects = defects.reshape(-1, 4)    # (N, 1, 4) in OpenCV 4, (N, 4) in OpenCV 5
        deep = defects[:, 3] / 256.0 > params.min_defect_depth_frac * palm_radius
        for start, end, _, _ in defects[deep]:
            candidates.extend([points[start], points[end]])
    hull_points = points[hull_idx.reshape(-1)]
    far = np.linalg.norm(hull_points - palm, axis=1) > params.min_tip_distance_frac * palm_radius
    candidates.extend(hull_points[far])
    if not candidates:
        return np.zeros((0, 3))
    candidates = np.array(candidates)
    candidates = candidates[
        np.linalg.norm(candidates - palm, axis=1) > params.min_tip_distance_frac * palm_radius]

    tips_uv: list[np.ndarray] = []
    merge_px = params.merge_radius_frac * palm_radius
    for point in candidates[np.argsort(-np.linalg.norm(candidates - palm, axis=1))]:
        if all(np.linalg.norm(point - t) > merge_px for t in tips_uv):
            tips_uv.append(point)
    half = max(1, int(round(0.15 * palm_radius)))
    tips = []
    for uv in tips_uv:
        z = _tip_depth_mm(depth_mm, mask, uv, half)
        if z > 0:
            tips.append(intrinsics.unproject(np.array([uv[0], uv[1], z])))
    return np.array(tips).reshape(-1, 3)


def match_tips_to_truth(tips_mm: np.ndarray, truth_mm: np.ndarray) -> np.ndarray:
    """Distance from each true fingertip to the nearest reported tip (the peer names no fingers).

    Parameters
    ----------
    tips_mm : ndarray of shape (K, 3)
        Reported tips, mm.
    truth_mm : ndarray of shape (M, 3)
        True tips of the stretched fingers, mm.

    Returns
    -------
    ndarray of shape (M,), float64
        Error per true tip, mm; NaN where the peer reported no tip at all.
    """
    if len(truth_mm) == 0:
        return np.zeros(0)
    if len(tips_mm) == 0:
        return np.full(len(truth_mm), np.nan)
    distances = np.linalg.norm(truth_mm[:, None, :] - tips_mm[None, :, :], axis=2)
    return distances.min(axis=1)


@dataclass(frozen=True)
class TipMatch:
    """Reported fingertips matched one to one with the true stretched ones in a frame.

    Attributes
    ----------
    errors_mm : ndarray of shape (M,), float64
        Per true tip, the distance to its reported partner, mm; NaN where it has none.
    false_tips : int
        Reported tips left without a true partner.
    partners : ndarray of shape (M,), int
        Per true tip, the index of its reported partner; -1 where it has none.
    """

    errors_mm: np.ndarray
    false_tips: int
    partners: np.ndarray


def match_tips_one_to_one(tips_mm: np.ndarray, truth_mm: np.ndarray,
                          gate_mm: float = 40.0) -> TipMatch:
    """Pair reported and true fingertips one to one, nearest pairs first.

    The same rule for any method, whether it names fingers or not: every true tip takes at
    most one reported tip and every reported tip serves at most one true tip; a pair further
    apart than ``gate_mm`` is no pair (the true tip is missed and the reported one is false).

    Parameters
    ----------
    tips_mm : ndarray of shape (K, 3)
        Reported fingertips, mm.
    truth_mm : ndarray of shape (M, 3)
        True tips of the stretched fingers, mm.
    gate_mm : float
        Largest distance of a pair, mm.

    Returns
    -------
    TipMatch
    """
    tips = np.asarray(tips_mm, np.float64).reshape(-1, 3)
    truth = np.asarray(truth_mm, np.float64).reshape(-1, 3)
    errors = np.full(len(truth), np.nan)
    partners = np.full(len(truth), -1, dtype=np.intp)
    if len(tips) == 0 or len(truth) == 0:
        return TipMatch(errors, len(tips), partners)
    dist = np.linalg.norm(truth[:, None, :] - tips[None, :, :], axis=2)     # (M, K)
    dist[~np.isfinite(dist)] = np.inf       # a NaN tip pairs with nothing (and counts false)
    truth_free, tip_free = np.ones(len(truth), bool), np.ones(len(tips), bool)
    for flat in np.argsort(dist, axis=None, kind='stable'):
        row, col = divmod(int(flat), len(tips))
        if dist[row, col] > gate_mm:
            break
        if truth_free[row] and tip_free[col]:
            errors[row] = dist[row, col]
            partners[row] = col
            truth_free[row] = tip_free[col] = False
    return TipMatch(errors, int(tip_free.sum()), partners)
