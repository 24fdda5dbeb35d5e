# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Stretched-out finger detection from the hand mask (paper section 3.1) and naming by Eq. 3.

0. Mask pieces that sensor dropout split from the hand (a seam of a few invalid pixels across a
   thin finger) are joined to it across those invalid pixels (:func:`bridge_dropout_gaps`).
1. Palm centre: the maximum of the mask's distance transform; its value is the palm radius.
2. The outer contour is scanned for local maxima of the distance to the palm centre that are far
   enough (relative to the palm radius, with a floor in mm) and sharp enough (k-curvature angle,
   with k an arc length in mm): the stretched-out fingertips.
3. Each finger's base is where the contour reaches the nearer of the two valleys beside the tip
   (the web between fingers); the root (MCP) is where the finger's axis enters the circle of
   ``root_radius_r`` palm radii, else ``root_extension`` of the visible length beyond the base.
   PIP and DIP are interpolated at anatomical fractions of root -> tip, kept inside the mask, and
   lifted to 3D with a robust local median depth plus the finger's radius.
4. :func:`assign_fingers` names the detections by Eq. 3 against the baseline's five fingers,
   minimising the total cost with no finger claimed twice.

Lengths are in mm (through the depth and the focal length) or relative to the palm radius, so the
detector works at any resolution and distance.
"""

from __future__ import annotations

import itertools
import math
import numbers
from dataclasses import dataclass

import cv2
import numpy as np

from ihpe_ros.array_stats import median_float
from ihpe_ros.camera import Intrinsics
from ihpe_ros.joints import FINGER_JOINTS
from ihpe_ros.segmentation import palm_from_mask

__all__ = ['CANDIDATE_FEATURES', 'DetectedFinger', 'FingerParams', 'assign_fingers',
           'best_assignment', 'bridge_dropout_gaps', 'detect_stretched_fingers',
           'meets_thresholds', 'thresholds_met']


@dataclass(frozen=True)
class FingerParams:
    """Parameters of :func:`detect_stretched_fingers`.

    Attributes
    ----------
    tip_min_dist_r : float
        A fingertip is at least this many palm radii from the palm centre ...
    tip_min_dist_mm : float
        ... and at least this far, mm (an edge-on palm has a small radius).
    curvature_step_mm : float
        Arc length (mm) of the k-curvature test on either side of a candidate tip (also tried
        at 1.5 times this length, for thick fingertips).
    max_tip_angle_deg : float
        Largest angle at a tip between the two k-curvature vectors.
    nms_arc_mm : float
        Candidate tips closer than this along the contour are one tip (the farthest kept).
    max_finger_arc_mm : float
        How far (arc length, mm) from the tip the valleys beside a finger are looked for.
    min_finger_length_mm : float
        Shortest visible finger (base midpoint to contour tip), mm.
    min_finger_width_mm, max_finger_width_mm : float
        Accepted finger widths, mm (measured half-way between base and tip); wider is two
        fingers together or a knuckle. The lower bound only drops degenerate slivers: sensor
        noise thins the fingers of a far hand to 1-3 px, and these are still fingers.
    root_radius_r : float
        The root (MCP) is where the finger axis enters the circle of this many palm radii
        around the palm centre ...
    root_extension : float
        ... or, when the axis misses that circle (or meets it before the finger's base), this
        fraction of the visible length beyond the base, into the palm.
    segment_fractions : tuple of 3 float
        MCP-PIP, PIP-DIP, DIP-TIP lengths as fractions of root -> tip.
    depth_window_px : int
        Half-size of the window of the local median depth, pixels (at least; it also grows with
        the finger width).
    forearm_max_cos : float
        With a forearm direction given, tips whose direction from the palm centre has a cosine
        above this with it are dropped (the corners of the wrist cut).
    max_fingers : int
        At most ``max(max_fingers, 1)`` fingers are returned (the farthest tips first).
    bridge_gap_px : int
        Mask pieces split from the hand's outline by seams of invalid pixels up to
        ``2 * bridge_gap_px`` wide are joined to it before the contour is scanned (0: off;
        :func:`bridge_dropout_gaps`). Pixels, as the sensor's dropout is.
    bridge_min_piece_mm2 : float
        Pieces whose outline encloses less than this (mm², at the hand's depth) stay apart: the
        polygon through the outline's pixel centres, so a piece 1 pixel wide encloses nothing.
    """

    tip_min_dist_r: float = 1.7
    tip_min_dist_mm: float = 55.0
    curvature_step_mm: float = 20.0
    max_tip_angle_deg: float = 70.0
    nms_arc_mm: float = 20.0
    max_finger_arc_mm: float = 110.0
    min_finger_length_mm: float = 40.0
    min_finger_width_mm: float = 1.0
    max_finger_width_mm: float = 26.0
    root_extension: float = 0.3
    root_radius_r: float = 1.1
    segment_fractions: tuple[float, float, float] = (0.45, 0.30, 0.25)
    depth_window_px: int = 2
    forearm_max_cos: float = 0.5
    max_fingers: int = 5
    bridge_gap_px: int = 2
    bridge_min_piece_mm2: float = 50.0

    def __post_init__(self) -> None:
        for name in ('tip_min_dist_r', 'tip_min_dist_mm', 'curvature_step_mm', 'nms_arc_mm',
                     'max_finger_arc_mm', 'min_finger_length_mm', 'min_finger_width_mm',
                     'max_finger_width_mm', 'root_extension', 'root_radius_r',
                     'bridge_min_piece_mm2'):
            value = getattr(self, name)
            if not _is_real(value) or not 0 <= value < _MAX_PARAM:
                raise ValueError(f'FingerParams.{name} must be a finite number >= 0, got '
                                 f'{value!r}')
        if not self.curvature_step_mm > 0 or not self.max_finger_width_mm > 0:
            raise ValueError('FingerParams.curvature_step_mm and max_finger_width_mm must be '
                             'positive')
        if not _is_real(self.max_tip_angle_deg) or not 0 < self.max_tip_angle_deg <= 180:
            raise ValueError(f'FingerParams.max_tip_angle_deg must be in (0, 180], got '
                             f'{self.max_tip_angle_deg!r}')
        if not _is_real(self.forearm_max_cos) or not -1 <= self.forearm_max_cos <= 1:
            raise ValueError(f'FingerParams.forearm_max_cos must be in [-1, 1], got '
                             f'{self.forearm_max_cos!r}')
        for name, top in (('depth_window_px', 64), ('max_fingers', 32), ('bridge_gap_px', 16)):
            value = getattr(self, name)
            if not isinstance(value, numbers.Integral) or isinstance(value, bool) or not (
                    0 <= value <= top):
                raise ValueError(f'FingerParams.{name} must be an integer from 0 to {top}, got '
                                 f'{value!r}')
        fractions = tuple(self.segment_fractions)
        if (len(fractions) != 3 or not all(_is_real(f) and f > 0 for f in fractions)
                or abs(sum(fractions) - 1.0) > 1e-3):
            raise ValueError(f'FingerParams.segment_fractions must be 3 positive fractions '
                             f'summing to 1, got {self.segment_fractions!r}')


#: Upper bound of FingerParams' lengths and ratios (far above any sensible value).
_MAX_PARAM = 1e4


def _is_real(value: object) -> bool:
    """Whether ``value`` is a finite real number (not a bool)."""
    return (isinstance(value, numbers.Real) and not isinstance(value, bool)
            and math.isfinite(value))


def bridge_dropout_gaps(mask: np.ndarray, depth_mm: np.ndarray, gap_px: int,
                        min_piece_px2: float = 0.0, contours: list | None = None) -> np.ndarray:
    """Join mask pieces that sensor dropout split from the hand's outline, across invalid pixels.

    Parameters
    ----------
    mask : ndarray of shape (H, W), bool (or 0/nonzero)
    depth_mm : ndarray of shape (H, W), float32 mm
        0, NaN or infinite where the sensor gave no reading; only such pixels are added.
    gap_px : int
        Widest gap bridged is ``2 * gap_px`` pixels (a closing by a ``2 gap_px + 1`` square).
    min_piece_px2 : float
        Pieces whose outline encloses less than this area stay apart (speckle): pixels², of the
        polygon through the outline's pixel centres (``cv2.contourArea``).
    contours : list of ndarray, optional
        ``cv2.findContours(mask, RETR_EXTERNAL, ...)`` when already at hand.

    Returns
    -------
    ndarray of shape (H, W), bool
        The mask plus the invalid pixels of its closing near the other pieces. Without anything
        to add (``gap_px`` 0, one piece, only speckle, no invalid pixel in the gaps) it is the
        mask itself when that was a C-contiguous bool array. The outline with the most points
        (the one :func:`detect_stretched_fingers` scans) is the hand's.
    """
    mask = np.ascontiguousarray(mask, dtype=bool)
    if gap_px <= 0:
        return mask
    m8 = mask.view(np.uint8)
    if contours is None:
        contours = _outer_contours(m8)
    if len(contours) <= 1:
        return mask
    main = max(range(len(contours)), key=lambda k: len(contours[k]))
    pieces = [c for k, c in enumerate(contours)
              if k != main and cv2.contourArea(c) >= min_piece_px2]
    if not pieces:
        return mask
    near_pieces = np.zeros_like(m8)
    cv2.drawContours(near_pieces, pieces, -1, 1, -1)
    # A pixel of a bridged gap lies at most the gap's width, 2 gap_px, from the piece.
    near_pieces = cv2.dilate(near_pieces, np.ones((4 * gap_px + 1,) * 2, np.uint8)).view(bool)
    closed = cv2.morphologyEx(m8, cv2.MORPH_CLOSE, np.ones((2 * gap_px + 1,) * 2, np.uint8))
    add = closed.view(bool) & near_pieces
    add &= ~mask
    add[add] = ~_has_reading(depth_mm[add])              # no reading there
    if not add.any():
        return mask
    return mask | add


@dataclass
class DetectedFinger:
    """One stretched-out finger found in the mask.

    Attributes
    ----------
    tip_uv : ndarray of shape (2,), float32
        Fingertip joint, pixels (half a finger width inside the contour tip).
    root_uv : ndarray of shape (2,), float32
        Finger root (MCP), pixels.
    joints_uv : ndarray of shape (4, 2), float32
        Root (MCP), PIP, DIP, TIP, pixels.
    joints_mm : ndarray of shape (4, 3), float32
        The same in the camera optical frame, mm.
    width_mm : float
        Finger width half-way between base and tip, mm.
    length_mm : float
        Root -> tip length in the image plane at the finger's depth, mm.
    contour_tip_uv : ndarray of shape (2,), float32
        The contour point the tip was found at.
    base_uv : ndarray of shape (2,), float32
        Midpoint of the finger's base on the contour.
    features : ndarray of shape (len(CANDIDATE_FEATURES),), float32
        Shape measurements of the candidate (:data:`CANDIDATE_FEATURES`), read by
        :class:`ihpe_ros.finger_verifier.FingerVerifier`.
    """

    tip_uv: np.ndarray
    root_uv: np.ndarray
    joints_uv: np.ndarray
    joints_mm: np.ndarray
    width_mm: float
    length_mm: float
    contour_tip_uv: np.ndarray | None = None
    base_uv: np.ndarray | None = None
    features: np.ndarray | None = None


#: Names of :attr:`DetectedFinger.features`: lengths in mm, distances to the palm also in palm
#: radii, ``tip_cos`` the k-curvature cosine at the tip (1 = sharp), ``valley_ratio`` the valley's
#: distance to the palm centre over the tip's, depths as differences in mm (positive = the first
#: is farther from the camera), ``rank`` 0 for the farthest tip of the ``candidates`` in the mask.
CANDIDATE_FEATURES = ('visible_length_mm', 'width_mm', 'width_near_tip_mm', 'width_near_base_mm',
                      'tip_distance_mm', 'tip_distance_r', 'tip_cos', 'valley_ratio',
                      'palm_radius_mm', 'length_3d_mm', 'tip_minus_root_depth_mm',
                      'tip_minus_palm_depth_mm', 'candidates', 'rank', 'px_per_mm')


#: ``_PERMUTATIONS[d]``: every ordered choice of ``d`` of the five fingers, ``(P, d)`` intp, in
#: ``itertools.permutations`` order (a constant table of :func:`assign_fingers`).
def _permutations(d: int) -> np.ndarray:
    table = np.array(list(itertools.permutations(range(5), d)), np.intp)
    table.flags.writeable = False
    return table


_PERMUTATIONS = tuple(_permutations(d) for d in range(6))


@dataclass(frozen=True)
class _BoxView:
    """The hand's bounding box as the per-finger geometry sees it (box pixel coordinates)."""

    mask: np.ndarray          # (h, w) bool
    depth: np.ndarray         # (h, w) float32 mm
    valid: np.ndarray         # (h, w) bool, mask & valid depth
    offset: np.ndarray        # (2,) box origin in the image, pixels
    z_ref: float              # median hand depth, mm
    f_mean: float             # mean focal length, pixels
    palm_uv: np.ndarray       # (2,) palm centre, box pixels
    palm_r_px: float          # palm radius, pixels
    fractions: np.ndarray     # (4,) root -> tip fractions of MCP, PIP, DIP, TIP
    intrinsics: Intrinsics


@dataclass(frozen=True)
class _FingerCandidates:
    """Candidate tips and what the contour shows of each finger (``K`` rows, box pixels).

    Attributes
    ----------
    index : ndarray of shape (K,), intp
        Contour index of the tip.
    arc : ndarray of shape (K,), intp
        Contour points from the tip to the nearer valley beside it.
    valley : ndarray of shape (K,), float64
        Distance of the deeper valley to the palm centre, pixels.
    tip_dist : ndarray of shape (K,), float64
        Distance of the tip to the palm centre, pixels.
    tip_cos : ndarray of shape (K,), float64
        k-curvature cosine at the tip (1 = sharp).
    tip_c, base : ndarray of shape (K, 2), float64
        Contour tip and base midpoint, pixels.
    axis : ndarray of shape (K, 2), float64
        Unit axis tip -> base (not normalised where degenerate).
    vis_len, width_px : ndarray of shape (K,), float64
        Visible length (tip to base midpoint) and width half-way along it, pixels.
    """

    index: np.ndarray
    arc: np.ndarray
    valley: np.ndarray
    tip_dist: np.ndarray
    tip_cos: np.ndarray
    tip_c: np.ndarray
    base: np.ndarray
    axis: np.ndarray
    vis_len: np.ndarray
    width_px: np.ndarray

    def rows(self, keep: np.ndarray) -> _FingerCandidates:
        """The rows ``keep`` (indices, ``(F,)`` intp), in that order."""
        return _FingerCandidates(
            index=self.index[keep], arc=self.arc[keep], valley=self.valley[keep],
            tip_dist=self.tip_dist[keep], tip_cos=self.tip_cos[keep], tip_c=self.tip_c[keep],
            base=self.base[keep], axis=self.axis[keep], vis_len=self.vis_len[keep],
            width_px=self.width_px[keep])


def _sliding_max(x: np.ndarray, half: int) -> np.ndarray:
    """Circular sliding maximum of a 1-D float array over ``2 * half + 1`` samples."""
    if half <= 0:
        return x.copy()
    half = min(half, x.size - 1)
    padded = np.concatenate([x[-half:], x, x[:half]]).astype(np.float32)[None, :]
    out = cv2.dilate(padded, np.ones((1, 2 * half + 1), np.uint8),
                     borderType=cv2.BORDER_REPLICATE)
    return out[0, half:half + x.size].astype(np.float64)


def thresholds_met(features: np.ndarray, params: FingerParams) -> np.ndarray:
    """:func:`meets_thresholds` of many candidates at once.

    Parameters
    ----------
    features : ndarray of shape (N, len(CANDIDATE_FEATURES)), float
        Their :attr:`DetectedFinger.features` rows (NaN fails every test).
    params : FingerParams

    Returns
    -------
    ndarray of shape (N,), bool
    """
    x = np.asarray(features, dtype=np.float64).reshape(-1, len(CANDIDATE_FEATURES))

    def col(name: str) -> np.ndarray:
        return x[:, CANDIDATE_FEATURES.index(name)]

    return ((col('visible_length_mm') >= params.min_finger_length_mm)
            & (params.min_finger_width_mm <= col('width_mm'))
            & (col('width_mm') <= params.max_finger_width_mm)
            & (col('tip_distance_mm') >= params.tip_min_dist_mm)
            & (col('tip_distance_r') >= params.tip_min_dist_r)
            & (col('tip_cos') >= float(np.cos(np.deg2rad(params.max_tip_angle_deg)))))


def meets_thresholds(finger: DetectedFinger, params: FingerParams) -> bool:
    """Whether a candidate found with looser settings passes the thresholds of ``params``.

    Checks the length, width, distance to the palm (in mm and palm radii) and tip sharpness
    recorded in ``finger.features``: the decisions of :func:`detect_stretched_fingers` with
    ``params``, for a candidate of a looser run. False without (enough) features.
    """
    x = finger.features
    if x is None or len(x) < len(CANDIDATE_FEATURES):
        return False
    return bool(thresholds_met(np.asarray(x)[:len(CANDIDATE_FEATURES)], params)[0])


def _local_depth(depth: np.ndarray, valid: np.ndarray, uv: np.ndarray, half: int) -> float:
    """Median valid depth in the window of half-size ``half`` (then 2, 4 times it) at ``uv``."""
    h, w = depth.shape
    u, v = int(round(float(uv[0]))), int(round(float(uv[1])))
    for k in (half, 2 * half, 4 * half):
        y0, y1 = max(0, v - k), min(h, v + k + 1)
        x0, x1 = max(0, u - k), min(w, u + k + 1)
        if y0 >= y1 or x0 >= x1:
            continue
        win = depth[y0:y1, x0:x1][valid[y0:y1, x0:x1]]
        if win.size:
            return median_float(win)
    return float('nan')


def detect_stretched_fingers(mask: np.ndarray, depth_mm: np.ndarray, intrinsics: Intrinsics,
                             params: FingerParams = FingerParams(),
                             palm_center_uv: np.ndarray | None = None,
                             forearm_dir_uv: np.ndarray | None = None) -> list[DetectedFinger]:
    """Find the stretched-out fingers of a hand mask.

    Parameters
    ----------
    mask : ndarray of shape (H, W), bool
        Hand pixels (forearm cut), e.g. :attr:`ihpe_ros.segmentation.HandSegment.mask`.
    depth_mm : ndarray of shape (H, W), float32 mm
        The depth image (0 / NaN invalid).
    intrinsics : Intrinsics
    params : FingerParams
    palm_center_uv : ndarray of shape (2,), optional
        Palm centre, pixels; default the maximum of the mask's distance transform.
    forearm_dir_uv : ndarray of shape (2,), optional
        Unit image vector from the palm towards the forearm; tips in that direction are dropped.

    Returns
    -------
    list of DetectedFinger
        Farthest tips first, at most ``max(params.max_fingers, 1)``; empty for an empty mask, a
        depth image of another shape than the mask, or no valid depth on the hand.
    """
    # Work on the mask's bounding box (plus a margin): local pixel coordinates until the end.
    crop = _hand_crop(mask, depth_mm)
    if crop is None:
        return []
    m, d, offset = crop
    valid = _has_reading(d)
    valid &= m
    on_hand = d[valid]
    if on_hand.size == 0:
        return []
    z_ref = median_float(on_hand)
    f_mean = 0.5 * (float(intrinsics.fx) + float(intrinsics.fy))
    px_per_mm = f_mean / z_ref
    # 0. Pieces that sensor dropout split off joined to the hand; its outer contour.
    m, cont = _bridged_outline(m, d, params, px_per_mm)
    # 1. Palm centre (the maximum of the distance transform, unless given) and radius.
    palm = _palm_centre(m, palm_center_uv, offset)
    if palm is None or cont is None or cont.shape[0] < 12:
        return []
    c, r_px = palm
    # 2. Tips: local maxima of the distance to the palm centre, far enough and sharp enough.
    dist, step_px, ks = _scan_contour(cont, c, px_per_mm, params.curvature_step_mm)
    nms = _arc_points(params.nms_arc_mm, px_per_mm, step_px)
    thresh = max(params.tip_min_dist_r * r_px, params.tip_min_dist_mm * px_per_mm)
    cand, cand_cos = _tip_candidates(cont, dist, ks, nms, thresh, params.max_tip_angle_deg)
    if forearm_dir_uv is not None and cand.size:
        away = _away_from_forearm(cont[cand] - c, forearm_dir_uv, params.forearm_max_cos)
        cand, cand_cos = cand[away], cand_cos[away]
    if cand.size == 0:
        return []
    tips = _farthest_apart(cand, dist, nms)
    # 3. Each tip's base (at the nearer valley beside it), axis and width: finger-sized ones ...
    found, ok = _measure_candidates(cont, dist, cand_cos[np.searchsorted(cand, tips)], tips,
                                    _arc_points(params.max_finger_arc_mm, px_per_mm, step_px))
    ok &= _finger_sized(found.vis_len, found.width_px, px_per_mm, params)
    # (The first finger is kept even with max_fingers < 1, as the detector always did.)
    chosen = np.flatnonzero(ok)[:max(int(params.max_fingers), 1)]
    if chosen.size == 0:
        return []
    found = found.rows(chosen)
    # ... and their root (MCP), PIP, DIP and tip along the axis, inside the mask, in 3D.
    view = _BoxView(mask=m, depth=d, valid=valid, offset=offset, z_ref=z_ref, f_mean=f_mean,
                    palm_uv=c, palm_r_px=float(r_px),
                    fractions=_joint_fractions(params.segment_fractions), intrinsics=intrinsics)
    fingers = _fingers_along_axes(found.tip_c, found.base, found.axis, found.vis_len,
                                  found.width_px, view, params)
    # The shape measurements the verifier reads (CANDIDATE_FEATURES).
    features = _candidate_features(fingers, found, chosen, tips.size, cont, view, px_per_mm)
    for finger, row in zip(fingers, features):
        finger.features = row
    return fingers


def _hand_crop(mask: np.ndarray, depth_mm: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """The mask and depth on the mask's bounding box grown by one pixel (within the image).

    Parameters
    ----------
    mask : ndarray of shape (H, W), bool (or 0/nonzero)
    depth_mm : ndarray of shape (H, W), mm

    Returns
    -------
    (mask, depth, offset) or None
        ``(h, w)`` C-contiguous bool, ``(h, w)`` float32 mm, and the box origin in the image,
        ``(2,)`` float64 pixels ``(u, v)``; None when the mask is not 2-D, has no pixel, or the
        depth image has another size.
    """
    m = np.ascontiguousarray(mask, dtype=bool)
    if m.ndim != 2 or m.size == 0:
        return None
    x0, y0, bw, bh = cv2.boundingRect(m.view(np.uint8))
    if bw == 0 or bh == 0:
        return None
    bx0, by0 = max(0, x0 - 1), max(0, y0 - 1)
    box = (slice(by0, y0 + bh + 1), slice(bx0, x0 + bw + 1))
    depth = np.asarray(depth_mm)
    if depth.shape != m.shape:
        return None
    return (np.ascontiguousarray(m[box]), np.asarray(depth[box], dtype=np.float32),
            np.array([bx0, by0], np.float64))


def _has_reading(depth_mm: np.ndarray) -> np.ndarray:
    """Where the sensor gave a reading: the depth is finite and positive.

    Parameters
    ----------
    depth_mm : ndarray of any shape, mm

    Returns
    -------
    ndarray of the same shape, bool
        NaN fails the first test (``> 0``), +inf the second.
    """
    ok = depth_mm > 0
    ok &= depth_mm < np.inf
    return ok


def _outer_contours(mask_u8: np.ndarray) -> tuple[np.ndarray, ...]:
    """Outer outlines of a mask, every pixel of them.

    Parameters
    ----------
    mask_u8 : ndarray of shape (H, W), uint8 0/1 (left as it is)

    Returns
    -------
    tuple of ndarray of shape (N_k, 1, 2), int32
        ``cv2.findContours`` with ``RETR_EXTERNAL`` and ``CHAIN_APPROX_NONE``: ``(u, v)`` pixels.
    """
    contours, _ = cv2.findContours(mask_u8.copy(), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    return contours


def _bridged_outline(mask: np.ndarray, depth_mm: np.ndarray, params: FingerParams,
                     px_per_mm: float) -> tuple[np.ndarray, np.ndarray | None]:
    """The mask with dropout gaps bridged (:func:`bridge_dropout_gaps`), and its longest outline.

    Parameters
    ----------
    mask : ndarray of shape (h, w), C-contiguous bool
    depth_mm : ndarray of shape (h, w), float32 mm
    params : FingerParams
        ``bridge_gap_px`` and ``bridge_min_piece_mm2`` are read.
    px_per_mm : float
        Pixels per mm at the hand's depth (for the least piece area).

    Returns
    -------
    mask : ndarray of shape (h, w), bool
        ``mask`` itself when nothing was joined.
    contour : ndarray of shape (N, 2), float64, pixels, or None
        The outer outline with the most points, ``(u, v)``; None without any.
    """
    contours = _outer_contours(mask.view(np.uint8))
    # (``mask`` itself when there is nothing to join: gap 0, one outline, only speckle.)
    bridged = bridge_dropout_gaps(mask, depth_mm, params.bridge_gap_px,
                                  params.bridge_min_piece_mm2 * px_per_mm * px_per_mm, contours)
    if bridged is not mask:
        mask = bridged
        contours = _outer_contours(mask.view(np.uint8))
    if not contours:
        return mask, None
    return mask, max(contours, key=len).reshape(-1, 2).astype(np.float64)


def _palm_centre(mask: np.ndarray, palm_center_uv: np.ndarray | None,
                 offset: np.ndarray) -> tuple[np.ndarray, float] | None:
    """Palm centre and radius: the maximum of the mask's distance transform and its value.

    Parameters
    ----------
    mask : ndarray of shape (h, w), C-contiguous bool
    palm_center_uv : ndarray of shape (2,), optional
        Palm centre in the image, pixels, used instead of the maximum (the radius is still the
        maximum's).
    offset : ndarray of shape (2,), float64
        Origin of the mask's box in the image, pixels.

    Returns
    -------
    (ndarray of shape (2,), float64, box pixels; float, pixels) or None
        None when the centre is not finite or the radius not positive.
    """
    c_dt, r_px = palm_from_mask(mask.view(np.uint8))
    if palm_center_uv is None:
        c = c_dt.astype(np.float64)
    else:
        c = np.asarray(palm_center_uv, np.float64).reshape(2) - offset
    if not (math.isfinite(c[0]) and math.isfinite(c[1])) or r_px <= 0:
        return None
    return c, r_px


def _arc_points(mm: float, px_per_mm: float, step_px: float) -> int:
    """Contour points along an arc of ``mm`` (at least 1).

    Parameters
    ----------
    mm : float
        Arc length, mm.
    px_per_mm : float
        Pixels per mm at the hand's depth.
    step_px : float
        Mean distance between neighbouring contour points, pixels.

    Returns
    -------
    int
    """
    return max(1, int(round(mm * px_per_mm / step_px)))


def _scan_contour(contour: np.ndarray, palm_uv: np.ndarray, px_per_mm: float,
                  curvature_step_mm: float) -> tuple[np.ndarray, float, list[int]]:
    """Distance to the palm centre at every point of a closed contour, and the k-curvature arcs.

    Parameters
    ----------
    contour : ndarray of shape (N, 2), float64
        The outline, ``N >= 12`` points, box pixels.
    palm_uv : ndarray of shape (2,), float64
        Palm centre, box pixels.
    px_per_mm : float
        Pixels per mm at the hand's depth.
    curvature_step_mm : float
        Arc length of the k-curvature test, mm; also tried at 1.5 times it. Either is at most
        ``N // 4`` points.

    Returns
    -------
    dist : ndarray of shape (N,), float64, pixels
        Distance of each point to the palm centre.
    step_px : float
        Mean distance between neighbouring points, pixels (at least 1e-6).
    ks : list of 2 int
        The two arcs of the k-curvature test (:func:`_k_curvature`), contour points.
    """
    n = contour.shape[0]
    u, v = contour[:, 0], contour[:, 1]
    # The step from each point to the next, the last one's to the first (np.roll's order).
    du = np.empty(n)
    dv = np.empty(n)
    np.subtract(u[1:], u[:-1], out=du[:-1])
    np.subtract(v[1:], v[:-1], out=dv[:-1])
    du[-1], dv[-1] = u[0] - u[-1], v[0] - v[-1]
    step_px = max(float(np.hypot(du, dv).mean()), 1e-6)
    ks = [min(_arc_points(curvature_step_mm * f, px_per_mm, step_px), n // 4) for f in (1.0, 1.5)]
    dist = np.hypot(u - palm_uv[0], v - palm_uv[1])
    return dist, step_px, ks


def _k_curvature(contour: np.ndarray, at: np.ndarray, ks: list[int]) -> np.ndarray:
    """Largest cosine, over the arcs ``ks``, of the angle at points between their neighbours.

    Parameters
    ----------
    contour : ndarray of shape (N, 2), float64
        A closed outline, pixels.
    at : ndarray of shape (C,), intp
        The points to test (contour indices).
    ks : list of int
        Arcs, contour points, each at most ``N // 4``: the angle at point ``i`` is between the
        vectors to points ``i - k`` and ``i + k`` (mod N).

    Returns
    -------
    ndarray of shape (C,), float64
        In [-1, 1]; thick fingertips need the longer arc, so the sharper one counts.
    """
    n = contour.shape[0]
    k = np.asarray(ks, np.intp)[:, None]                                   # (A, 1)
    point = contour[at]                                                    # (C, 2)
    a = contour[(at - k) % n] - point                                      # (A, C, 2)
    b = contour[(at + k) % n] - point
    au, av, bu, bv = a[..., 0], a[..., 1], b[..., 0], b[..., 1]
    cos = (au * bu + av * bv) / np.maximum(np.hypot(au, av) * np.hypot(bu, bv), 1e-9)
    # The running maximum from -1 over the arcs, in their order.
    return np.maximum(cos.max(axis=0), -1.0)


def _tip_candidates(contour: np.ndarray, dist: np.ndarray, ks: list[int], nms: int,
                    min_dist_px: float, max_angle_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """Contour points far from the palm centre, farthest around and sharp: candidate tips.

    The k-curvature is computed at the far local maxima only (the points the other two tests
    keep), not along the whole contour.

    Parameters
    ----------
    contour : ndarray of shape (N, 2), float64
        The outline, box pixels.
    dist : ndarray of shape (N,), float64
        Distance of each contour point to the palm centre, pixels.
    ks : list of int
        The k-curvature arcs (:func:`_scan_contour`).
    nms : int
        A candidate is within 1e-3 pixels of the farthest of the ``nms`` points on either side.
    min_dist_px : float
        Least distance to the palm centre, pixels.
    max_angle_deg : float
        Largest k-curvature angle, degrees.

    Returns
    -------
    cand : ndarray of shape (C,), intp
        Their contour indices, ascending.
    cos : ndarray of shape (C,), float64
        Their k-curvature cosines (:func:`_k_curvature`).
    """
    is_max = dist >= _sliding_max(dist, nms) - 1e-3
    far = np.flatnonzero(is_max & (dist >= min_dist_px))
    cos = _k_curvature(contour, far, ks)
    sharp = cos >= np.cos(np.deg2rad(max_angle_deg))
    return far[sharp], cos[sharp]


def _away_from_forearm(rel_uv: np.ndarray, forearm_dir_uv: np.ndarray,
                       max_cos: float) -> np.ndarray:
    """Which points do not lie towards the forearm, seen from the palm centre.

    Parameters
    ----------
    rel_uv : ndarray of shape (C, 2), float64
        Points minus the palm centre, pixels.
    forearm_dir_uv : ndarray of shape (2,)
        Unit image vector from the palm towards the forearm.
    max_cos : float
        Largest cosine of a kept point's direction with the forearm's.

    Returns
    -------
    ndarray of shape (C,), bool
    """
    fd = np.asarray(forearm_dir_uv, np.float64).reshape(2)
    cosf = ((rel_uv[:, 0] * fd[0] + rel_uv[:, 1] * fd[1])
            / np.maximum(np.hypot(*rel_uv.T), 1e-9))
    return cosf <= max_cos


def _farthest_apart(cand: np.ndarray, dist: np.ndarray, nms: int) -> np.ndarray:
    """Non-maximum suppression along the contour: the farthest candidate of each arc.

    Plateaus give neighbouring maxima; farthest first (ties in contour order), a candidate is
    kept when it is more than ``nms`` points (either way round) from every one kept before.

    Parameters
    ----------
    cand : ndarray of shape (C,), intp
        Candidate contour indices, ``C >= 1``.
    dist : ndarray of shape (N,), float64
        Distance of each contour point to the palm centre, pixels.
    nms : int
        Suppression arc, contour points.

    Returns
    -------
    ndarray of shape (K,), intp
        The kept contour indices, farthest first.
    """
    n = dist.size
    order = cand[np.argsort(-dist[cand], kind='stable')].tolist()
    kept: list[int] = []
    for i in order:
        if all(min(abs(i - j), n - abs(i - j)) > nms for j in kept):
            kept.append(i)
    return np.array(kept, np.intp)


def _valleys(dist: np.ndarray, tips: np.ndarray, max_arc: int) -> tuple[np.ndarray, np.ndarray]:
    """The valleys beside each tip: the nearest points to the palm centre within an arc.

    Parameters
    ----------
    dist : ndarray of shape (N,), float64
        Distance of each contour point to the palm centre, pixels.
    tips : ndarray of shape (K,), intp
        Contour indices of the tips.
    max_arc : int
        Points searched on either side, ``1 <= max_arc < N / 2``.

    Returns
    -------
    arc : ndarray of shape (K,), intp
        Contour points from the tip to the nearer (along the contour) of its two valleys.
    valley : ndarray of shape (K,), float64
        Distance to the palm centre of the deeper valley, pixels.
    """
    n = dist.size
    offs = np.arange(1, max_arc + 1)
    left = dist[(tips[:, None] - offs[None, :]) % n]                          # (K, A)
    right = dist[(tips[:, None] + offs[None, :]) % n]
    jl = np.argmin(left, axis=1)
    jr = np.argmin(right, axis=1)
    rows = np.arange(tips.size)
    valley = np.minimum(left[rows, jl], right[rows, jr])
    return np.minimum(jl, jr) + 1, valley


def _measure_candidates(contour: np.ndarray, dist: np.ndarray, tip_cos: np.ndarray,
                        tips: np.ndarray, max_arc: int) -> tuple[_FingerCandidates, np.ndarray]:
    """Each tip's valleys, base, axis, visible length and width, all tips at once.

    The base is the midpoint of the contour points as far from the tip as the nearer valley,
    one on either side; the width is measured half-way, across the axis.

    Parameters
    ----------
    contour : ndarray of shape (N, 2), float64
        The outline, box pixels.
    dist : ndarray of shape (N,), float64
        Distance of each point to the palm centre, pixels.
    tip_cos : ndarray of shape (K,), float64
        The k-curvature cosine at each tip.
    tips : ndarray of shape (K,), intp
        Contour indices of the tips.
    max_arc : int
        Valleys are looked for this many points on either side (at most ``N // 2 - 1``).

    Returns
    -------
    candidates : _FingerCandidates
        ``K`` rows.
    ok : ndarray of shape (K,), bool
        Not degenerate: the valley at least 2 points away and the base off the tip.
    """
    n = contour.shape[0]
    arc, valley = _valleys(dist, tips, min(max_arc, n // 2 - 1))
    tip_c = contour[tips]
    base = 0.5 * (contour[(tips - arc) % n] + contour[(tips + arc) % n])
    axis = base - tip_c
    vis_len = np.hypot(axis[:, 0], axis[:, 1])
    ok = (arc >= 2) & (vis_len >= 1e-6)
    axis[ok] /= vis_len[ok, None]
    width_px = _widths_across(contour, tips, np.maximum(1, arc // 2), axis)
    found = _FingerCandidates(index=tips, arc=arc, valley=valley, tip_dist=dist[tips],
                              tip_cos=tip_cos, tip_c=tip_c, base=base, axis=axis,
                              vis_len=vis_len, width_px=width_px)
    return found, ok


def _finger_sized(vis_len: np.ndarray, width_px: np.ndarray, px_per_mm: float,
                  params: FingerParams) -> np.ndarray:
    """Which candidates are long enough and of a finger's width.

    Parameters
    ----------
    vis_len, width_px : ndarray of shape (K,), float64
        Visible lengths and widths, pixels.
    px_per_mm : float
        Pixels per mm at the hand's depth.
    params : FingerParams
        ``min_finger_length_mm``, ``min_finger_width_mm`` and ``max_finger_width_mm`` are read.

    Returns
    -------
    ndarray of shape (K,), bool
    """
    width_mm = width_px / px_per_mm
    sized = ~(vis_len / px_per_mm < params.min_finger_length_mm)
    sized &= (params.min_finger_width_mm <= width_mm) & (width_mm <= params.max_finger_width_mm)
    return sized


def _joint_fractions(segment_fractions: tuple[float, float, float]) -> np.ndarray:
    """Where MCP, PIP, DIP and TIP lie on root -> tip.

    Parameters
    ----------
    segment_fractions : tuple of 3 float
        MCP-PIP, PIP-DIP, DIP-TIP lengths (any scale).

    Returns
    -------
    ndarray of shape (4,), float64
        0, then the cumulative lengths over their total (the last 1).
    """
    # Cumulative fractions 0, a, a + b, a + b + c (the sums np.cumsum makes), over the total.
    fr = [0.0]
    for part in segment_fractions:
        fr.append(fr[-1] + float(part))
    return np.array(fr) / fr[-1]


def _candidate_features(fingers: list[DetectedFinger], found: _FingerCandidates,
                        rank: np.ndarray, candidates: int, contour: np.ndarray,
                        box: _BoxView, px_per_mm: float) -> np.ndarray:
    """The :data:`CANDIDATE_FEATURES` of ``F`` fingers, in that order.

    Parameters
    ----------
    fingers : list of F DetectedFinger
        From :func:`_fingers_along_axes` (``joints_mm`` read).
    found : _FingerCandidates
        Their ``F`` rows.
    rank : ndarray of shape (F,), intp
        Their places among all ``candidates`` tips (0 the farthest).
    candidates : int
        Number of tips kept in the mask.
    contour : ndarray of shape (N, 2), float64
        The outline, box pixels.
    box : _BoxView
    px_per_mm : float
        Pixels per mm at the hand's depth.

    Returns
    -------
    ndarray of shape (F, len(CANDIDATE_FEATURES)), float32
        Lengths in mm, distances also in palm radii, depth differences in mm.
    """
    palm_z = _local_depth(box.depth, box.valid, box.palm_uv,
                          max(2, int(round(0.5 * box.palm_r_px))))
    palm_z = box.z_ref if not np.isfinite(palm_z) else palm_z
    narrow = _widths_across(contour, found.index, np.maximum(1, found.arc // 4), found.axis)
    broad = _widths_across(contour, found.index, np.maximum(1, (3 * found.arc) // 4),
                           found.axis)
    tip_z = np.array([f.joints_mm[3, 2] for f in fingers], np.float64)
    root_z = np.array([f.joints_mm[0, 2] for f in fingers], np.float64)
    columns = {
        'visible_length_mm': found.vis_len / px_per_mm,
        'width_mm': found.width_px / px_per_mm,
        'width_near_tip_mm': narrow / px_per_mm,
        'width_near_base_mm': broad / px_per_mm,
        'tip_distance_mm': found.tip_dist / px_per_mm,
        'tip_distance_r': found.tip_dist / box.palm_r_px,
        'tip_cos': found.tip_cos,
        'valley_ratio': found.valley / np.maximum(found.tip_dist, 1e-6),
        'palm_radius_mm': box.palm_r_px / px_per_mm,
        'length_3d_mm': [_norm(f.joints_mm[3] - f.joints_mm[0]) for f in fingers],
        'tip_minus_root_depth_mm': tip_z - root_z,
        'tip_minus_palm_depth_mm': tip_z - palm_z,
        'candidates': candidates,
        'rank': rank,
        'px_per_mm': px_per_mm,
    }
    # In CANDIDATE_FEATURES' order, whatever the order above (a missing name fails here).
    features = np.empty((len(fingers), len(CANDIDATE_FEATURES)), np.float64)
    for k, name in enumerate(CANDIDATE_FEATURES):
        features[:, k] = columns[name]
    return features.astype(np.float32)


def _norm(x: np.ndarray) -> float:
    """``float(np.linalg.norm(x))`` of a 1-D array: the square root of ``x.dot(x)``."""
    return float(np.sqrt(x.dot(x)))


def _widths_across(contour: np.ndarray, tips: np.ndarray, arcs: np.ndarray,
                   axes: np.ndarray) -> np.ndarray:
    """Distance across each finger axis between the contour points ``arc`` beside its tip.

    Parameters
    ----------
    contour : ndarray of shape (N, 2), float64
    tips, arcs : ndarray of shape (K,), int
        Contour indices of the tips and arc lengths (contour points) on either side.
    axes : ndarray of shape (K, 2), float64
        Unit finger axes.

    Returns
    -------
    ndarray of shape (K,), float64, pixels
    """
    n = contour.shape[0]
    across = contour[(tips - arcs) % n] - contour[(tips + arcs) % n]
    return np.abs(across[:, 0] * -axes[:, 1] + across[:, 1] * axes[:, 0])


def _local_depths(box: _BoxView, uv: np.ndarray, half: np.ndarray) -> np.ndarray:
    """:func:`_local_depth` of ``(P, 2)`` points with ``(P,)`` half-sizes, one pass for all.

    Every window is read at the largest half-size, the pixels outside a point's own window,
    outside the box or without valid depth left out; a point whose window holds no valid pixel
    goes through :func:`_local_depth` (which then widens it).
    """
    h, w = box.depth.shape
    top = int(half.max())
    r = np.arange(-top, top + 1)
    rows = np.rint(uv[:, 1]).astype(np.intp)[:, None] + r                   # (P, S)
    cols = np.rint(uv[:, 0]).astype(np.intp)[:, None] + r
    near = np.abs(r) <= half[:, None]
    row_ok = near & (rows >= 0) & (rows < h)
    col_ok = near & (cols >= 0) & (cols < w)
    rows = np.minimum(np.maximum(rows, 0), h - 1)[:, :, None]
    cols = np.minimum(np.maximum(cols, 0), w - 1)[:, None, :]
    take = row_ok[:, :, None] & col_ok[:, None, :]
    take &= box.valid[rows, cols]
    window = np.where(take, box.depth[rows, cols], np.float32(np.inf)).reshape(len(uv), -1)
    window.sort(axis=1)
    count = take.reshape(len(uv), -1).sum(axis=1)
    at = np.arange(len(uv))
    lo = window[at, np.maximum(count - 1, 0) // 2].astype(np.float64)
    hi = window[at, count // 2].astype(np.float64)
    out = 0.5 * (lo + hi)
    for p in np.flatnonzero(count == 0).tolist():
        out[p] = _local_depth(box.depth, box.valid, uv[p], int(half[p]))
    return out


def _inside_many(mask: np.ndarray, uv: np.ndarray, search: np.ndarray) -> np.ndarray:
    """Move points off the mask to the nearest mask pixel, all points in one pass.

    Parameters
    ----------
    mask : ndarray of shape (H, W), bool
    uv : ndarray of shape (P, 2), float64
        Points, pixels; a point is on the mask when its rounded pixel is.
    search : ndarray of shape (P,), int
        Half-size of the square window searched around each point off the mask, pixels.

    Returns
    -------
    ndarray of shape (P, 2), float64
        Each point on the mask as it is; one off it moves to the nearest mask pixel of its
        window (the first in row-major order among equally near ones), or stays where it is
        when the window holds none.
    """
    h, w = mask.shape
    iu = np.rint(uv[:, 0]).astype(np.intp)
    iv = np.rint(uv[:, 1]).astype(np.intp)
    on = (iu >= 0) & (iu < w) & (iv >= 0) & (iv < h)
    on[on] = mask[iv[on], iu[on]]
    out = uv.copy()
    off = np.flatnonzero(~on)
    if off.size == 0:
        return out
    iu, iv, s = iu[off], iv[off], search[off]
    top = int(s.max())
    r = np.arange(-top, top + 1)
    rows = iv[:, None] + r[None, :]                                          # (Q, S)
    cols = iu[:, None] + r[None, :]
    near = np.abs(r)[None, :] <= s[:, None]
    row_ok = near & (rows >= 0) & (rows < h)
    col_ok = near & (cols >= 0) & (cols < w)
    rows_c = np.minimum(np.maximum(rows, 0), h - 1)
    cols_c = np.minimum(np.maximum(cols, 0), w - 1)
    hit = row_ok[:, :, None] & col_ok[:, None, :]
    hit &= mask[rows_c[:, :, None], cols_c[:, None, :]]
    # Squared distances, float64, from the (unrounded) point to each window pixel.
    du = (cols - uv[off, 0:1]) ** 2
    dv = (rows - uv[off, 1:2]) ** 2
    d2 = np.where(hit, du[:, None, :] + dv[:, :, None], np.inf).reshape(off.size, -1)
    best = np.argmin(d2, axis=1)
    found = hit.reshape(off.size, -1)[np.arange(off.size), best]
    size = 2 * top + 1
    at = np.arange(off.size)
    moved = off[found]
    out[moved, 0] = cols[at, best % size][found]
    out[moved, 1] = rows[at, best // size][found]
    return out


def _fingers_along_axes(tip_c: np.ndarray, base: np.ndarray, axis: np.ndarray,
                        vis_len: np.ndarray, width_px: np.ndarray, box: _BoxView,
                        params: FingerParams) -> list[DetectedFinger]:
    """``F`` fingers from their contour tips and bases (box pixels): joints in 2D and 3D.

    The tip joint sits half a finger width inside the contour tip; the root on the palm circle
    (or ``root_extension`` beyond the base); PIP and DIP at ``segment_fractions`` between, each
    pulled inside the mask and lifted to 3D with a local median depth plus half the width.

    Parameters
    ----------
    tip_c, base, axis : ndarray of shape (F, 2), float64
        Contour tips, base midpoints and unit axes (tip -> base), box pixels.
    vis_len, width_px : ndarray of shape (F,), float64
        Visible lengths and widths, pixels.
    box : _BoxView
    params : FingerParams

    Returns
    -------
    list of F DetectedFinger (``features`` not filled in)
    """
    f_count = tip_c.shape[0]
    tip = tip_c + axis * np.minimum(0.5 * width_px, 0.5 * vis_len)[:, None]
    # Where the axis from the tip enters the palm circle (of root_radius_r palm radii) ...
    radius = params.root_radius_r * box.palm_r_px
    wv = tip - box.palm_uv
    b = wv[:, 0] * axis[:, 0] + wv[:, 1] * axis[:, 1]
    disc = b * b - ((wv[:, 0] * wv[:, 0] + wv[:, 1] * wv[:, 1]) - radius * radius)
    hit = disc >= 0
    t = np.where(hit, -b - np.sqrt(np.where(hit, disc, 0.0)), 0.0)
    hit &= t > 0
    root = tip + axis * t[:, None]
    # ... unless it misses it or meets it before the finger's base.
    along_root = (root - tip) * axis
    along_base = (base - tip) * axis
    short = ~hit | (along_root[:, 0] + along_root[:, 1] < along_base[:, 0] + along_base[:, 1])
    root[short] = (base + axis * params.root_extension * vis_len[:, None])[short]
    fr = box.fractions[None, :, None]
    uv = tip[:, None, :] * fr + root[:, None, :] * (1.0 - fr)                 # (F, 4, 2)
    # Pull the joints inside the mask.
    search = np.maximum(2, np.rint(width_px).astype(np.intp))
    uv = _inside_many(box.mask, uv.reshape(-1, 2), np.repeat(search, 4)).reshape(f_count, 4, 2)
    half = np.maximum(params.depth_window_px, np.rint(0.25 * width_px).astype(np.intp))
    zs = _local_depths(box, uv.reshape(-1, 2), np.repeat(half, 4)).reshape(f_count, 4)
    zs = np.where(np.isfinite(zs), zs, box.z_ref)
    width_mm = width_px * _median4(zs) / box.f_mean
    zs = zs + 0.5 * width_mm[:, None]
    d30 = uv[:, 3] - uv[:, 0]
    length_mm = np.hypot(d30[:, 0], d30[:, 1]) * _median4(zs) / box.f_mean
    uv = uv + box.offset
    intr = box.intrinsics
    xyz = np.empty((f_count, 4, 3))
    xyz[:, :, 0] = (uv[:, :, 0] - intr.cx) * zs / intr.fx
    xyz[:, :, 1] = (uv[:, :, 1] - intr.cy) * zs / intr.fy
    xyz[:, :, 2] = zs
    uv32, xyz32 = uv.astype(np.float32), xyz.astype(np.float32)
    tips32 = (tip_c + box.offset).astype(np.float32)
    bases32 = (base + box.offset).astype(np.float32)
    return [DetectedFinger(
        tip_uv=uv32[k, 3].copy(), root_uv=uv32[k, 0].copy(), joints_uv=uv32[k],
        joints_mm=xyz32[k], width_mm=float(width_mm[k]), length_mm=float(length_mm[k]),
        contour_tip_uv=tips32[k], base_uv=bases32[k]) for k in range(f_count)]


def _median4(values: np.ndarray) -> np.ndarray:
    """Row medians of an ``(F, 4)`` float64 array, as
    :func:`~ihpe_ros.array_stats.median_float` computes each."""
    part = np.sort(values, axis=1)
    return 0.5 * (part[:, 1] + part[:, 2])


def assign_fingers(detected: list[DetectedFinger],
                   baseline_joints_mm: np.ndarray) -> dict[int, DetectedFinger]:
    """Name detected fingers by Eq. 3: minimal total squared joint distance, no finger claimed
    twice.

    Parameters
    ----------
    detected : list of DetectedFinger
        At most five are used (the first five).
    baseline_joints_mm : ndarray of shape (21, 3)
        The baseline's joints, canonical MSRA order, mm.

    Returns
    -------
    dict of int to DetectedFinger
        Finger index (0 index, 1 middle, 2 ring, 3 little, 4 thumb) to its detection.
    """
    det = list(detected)[:5]
    if not det:
        return {}
    base = np.asarray(baseline_joints_mm, np.float64).reshape(-1, 3)[FINGER_JOINTS]  # (5, 4, 3)
    dj = np.stack([np.asarray(f.joints_mm, np.float64) for f in det])  # (D, 4, 3)
    cost = np.sum((dj[:, None] - base[None]) ** 2, axis=(2, 3))  # (D, 5)
    best = best_assignment(cost)
    return {int(f): det[i] for i, f in enumerate(best)}


def best_assignment(cost: np.ndarray) -> np.ndarray:
    """The fingers of the least total cost, no finger claimed twice.

    Parameters
    ----------
    cost : ndarray of shape (D, 5), D <= 5
        Cost of naming detection ``i`` finger ``f``; non-finite counts as 1e18.

    Returns
    -------
    ndarray of shape (D,), intp
        The finger of each detection (ties: the first in ``itertools.permutations`` order).
    """
    if not np.isfinite(cost).all():
        cost = np.where(np.isfinite(cost), cost, 1e18)
    perms = _PERMUTATIONS[cost.shape[0]]
    totals = cost[np.arange(cost.shape[0])[None, :], perms].sum(axis=1)
    return perms[int(np.argmin(totals))]
