# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Stretched-out finger detection from the hand mask (paper section 3.1) and naming by Eq. 3.

1. Palm centre: the maximum of the mask's distance transform; its value is the palm radius.
2. The outer contour is scanned for local maxima of the distance to the palm centre that are far
   enough (relative to the palm radius, with a floor in mm) and sharp enough (k-curvature angle,
   with k an arc length in mm): the stretched-out fingertips.
3. Each finger's base is where the contour reaches the nearer of the two valleys beside the tip
   (the web between fingers); the root (MCP) lies a fraction of the visible length further into
   the palm. PIP and DIP are interpolated at anatomical fractions of root -> tip, kept inside the
   mask, and lifted to 3D with a robust local median depth plus the finger's radius.
4. :func:`assign_fingers` names the detections by Eq. 3 against the baseline's five fingers,
   minimising the total cost with no finger claimed twice.

Lengths are in mm (through the depth and the focal length) or relative to the palm radius, so the
detector works at any resolution and distance.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import cv2
import numpy as np

from ihpe_ros.camera import Intrinsics
from ihpe_ros.joints import FINGER_JOINTS
from ihpe_ros.segmentation import palm_from_mask

__all__ = ['CANDIDATE_FEATURES', 'DetectedFinger', 'FingerParams', 'assign_fingers',
           'detect_stretched_fingers', 'meets_thresholds']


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
        At most this many fingers are returned (the farthest tips first).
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


def _sliding_max(x: np.ndarray, half: int) -> np.ndarray:
    """Circular sliding maximum of a 1-D float array over ``2 * half + 1`` samples."""
    if half <= 0:
        return x.copy()
    half = min(half, x.size - 1)
    padded = np.concatenate([x[-half:], x, x[:half]]).astype(np.float32)[None, :]
    out = cv2.dilate(padded, np.ones((1, 2 * half + 1), np.uint8),
                     borderType=cv2.BORDER_REPLICATE)
    return out[0, half:half + x.size].astype(np.float64)


def meets_thresholds(finger: DetectedFinger, params: FingerParams) -> bool:
    """Whether a candidate found with looser settings passes the thresholds of ``params``.

    Checks the length, width, distance to the palm (in mm and palm radii) and tip sharpness
    recorded in ``finger.features``: the decisions of :func:`detect_stretched_fingers` with
    ``params``, for a candidate of a looser run.
    """
    x = finger.features
    if x is None:
        return False
    f = dict(zip(CANDIDATE_FEATURES, (float(v) for v in x)))
    return (f['visible_length_mm'] >= params.min_finger_length_mm
            and params.min_finger_width_mm <= f['width_mm'] <= params.max_finger_width_mm
            and f['tip_distance_mm'] >= params.tip_min_dist_mm
            and f['tip_distance_r'] >= params.tip_min_dist_r
            and f['tip_cos'] >= float(np.cos(np.deg2rad(params.max_tip_angle_deg))))


def _width_across(contour: np.ndarray, tip: int, arc: int, axis: np.ndarray) -> float:
    """Distance across the finger axis between the contour points ``arc`` beside ``tip``."""
    n = contour.shape[0]
    across = contour[(tip - arc) % n] - contour[(tip + arc) % n]
    return abs(float(across[0] * -axis[1] + across[1] * axis[0]))


def _median(values: np.ndarray) -> float:
    """Median of a non-empty 1-D array (``np.median``'s value, without its overhead)."""
    n = values.size
    lo, hi = (n - 1) // 2, n // 2
    part = np.partition(values, (lo, hi)) if n > 2 else values
    return 0.5 * (float(part[lo]) + float(part[hi]))


def _local_depth(depth: np.ndarray, valid: np.ndarray, uv: np.ndarray, half: int) -> float:
    h, w = depth.shape
    u, v = int(round(float(uv[0]))), int(round(float(uv[1])))
    for k in (half, 2 * half, 4 * half):
        y0, y1 = max(0, v - k), min(h, v + k + 1)
        x0, x1 = max(0, u - k), min(w, u + k + 1)
        if y0 >= y1 or x0 >= x1:
            continue
        win = depth[y0:y1, x0:x1][valid[y0:y1, x0:x1]]
        if win.size:
            return _median(win)
    return float('nan')


def _inside(mask: np.ndarray, uv: np.ndarray, search: int) -> np.ndarray:
    """``uv`` if it is on the mask, else the nearest mask pixel within ``search`` pixels."""
    h, w = mask.shape
    u, v = int(round(float(uv[0]))), int(round(float(uv[1])))
    if 0 <= u < w and 0 <= v < h and mask[v, u]:
        return uv
    y0, y1 = max(0, v - search), min(h, v + search + 1)
    x0, x1 = max(0, u - search), min(w, u + search + 1)
    if y0 >= y1 or x0 >= x1:
        return uv
    yy, xx = np.nonzero(mask[y0:y1, x0:x1])
    if yy.size == 0:
        return uv
    d2 = (xx + x0 - uv[0]) ** 2 + (yy + y0 - uv[1]) ** 2
    k = int(np.argmin(d2))
    return np.array([xx[k] + x0, yy[k] + y0], np.float64)


def _root_on_palm_circle(tip: np.ndarray, axis: np.ndarray, c: np.ndarray,
                         radius: float) -> np.ndarray | None:
    """Where the finger axis from ``tip`` (unit ``axis``) enters the circle ``(c, radius)``."""
    w = tip - c
    b = float(w[0] * axis[0] + w[1] * axis[1])
    disc = b * b - (float(w[0] * w[0] + w[1] * w[1]) - radius * radius)
    if disc < 0:
        return None
    t = -b - np.sqrt(disc)
    if t <= 0:
        return None
    return tip + axis * t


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
        Farthest tips first, at most ``params.max_fingers``; empty for an empty mask.
    """
    m = np.ascontiguousarray(mask, dtype=bool)
    if m.ndim != 2 or not m.any():
        return []
    # Work on the mask's bounding box (plus a margin): local pixel coordinates until the end.
    ys, xs = np.nonzero(m.any(axis=1))[0], np.nonzero(m.any(axis=0))[0]
    bx0, by0 = max(0, int(xs[0]) - 1), max(0, int(ys[0]) - 1)
    box = (slice(by0, int(ys[-1]) + 2), slice(bx0, int(xs[-1]) + 2))
    boff = np.array([bx0, by0], np.float64)
    m = np.ascontiguousarray(m[box])
    m8 = m.view(np.uint8)
    depth = np.asarray(depth_mm)
    if depth.shape[:2] != mask.shape[:2]:
        return []
    d = np.asarray(depth[box], dtype=np.float32)
    with np.errstate(invalid='ignore'):
        valid = m & (d > 0) & np.isfinite(d)
    if not valid.any():
        return []
    z_ref = _median(d[valid])
    f_mean = 0.5 * (float(intrinsics.fx) + float(intrinsics.fy))
    px_per_mm = f_mean / z_ref
    c_dt, r_px = palm_from_mask(m8)
    if palm_center_uv is None:
        c = c_dt.astype(np.float64)
    else:
        c = np.asarray(palm_center_uv, np.float64).reshape(2) - boff
    if not np.all(np.isfinite(c)) or r_px <= 0:
        return []

    contours, _ = cv2.findContours(m8.copy(), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        return []
    cont = max(contours, key=len).reshape(-1, 2).astype(np.float64)
    n = cont.shape[0]
    if n < 12:
        return []
    seg = np.hypot(*(np.roll(cont, -1, axis=0) - cont).T)
    step_px = max(float(seg.mean()), 1e-6)

    def arc_idx(mm: float) -> int:
        return max(1, int(round(mm * px_per_mm / step_px)))

    ks = [min(arc_idx(params.curvature_step_mm * f), n // 4) for f in (1.0, 1.5)]
    dist = np.hypot(cont[:, 0] - c[0], cont[:, 1] - c[1])
    thresh = max(params.tip_min_dist_r * r_px, params.tip_min_dist_mm * px_per_mm)
    nms = arc_idx(params.nms_arc_mm)
    is_max = dist >= _sliding_max(dist, nms) - 1e-3
    # k-curvature at two scales (thick fingertips need the longer arc): the sharper counts.
    cosang = np.full(n, -1.0)
    for k in ks:
        a = np.roll(cont, k, axis=0) - cont
        b = np.roll(cont, -k, axis=0) - cont
        cosk = np.sum(a * b, axis=1) / np.maximum(np.hypot(*a.T) * np.hypot(*b.T), 1e-9)
        cosang = np.maximum(cosang, cosk)
    sharp = cosang >= np.cos(np.deg2rad(params.max_tip_angle_deg))
    cand = np.flatnonzero(is_max & sharp & (dist >= thresh))
    if forearm_dir_uv is not None and cand.size:
        fd = np.asarray(forearm_dir_uv, np.float64).reshape(2)
        rel = cont[cand] - c
        cosf = (rel[:, 0] * fd[0] + rel[:, 1] * fd[1]) / np.maximum(np.hypot(*rel.T), 1e-9)
        cand = cand[cosf <= params.forearm_max_cos]
    if cand.size == 0:
        return []
    # Plateaus give neighbouring maxima: keep the farthest within the NMS arc.
    order = cand[np.argsort(-dist[cand], kind='stable')]
    kept: list[int] = []
    for i in order:
        if all(min(abs(i - j), n - abs(i - j)) > nms for j in kept):
            kept.append(int(i))

    max_arc = min(arc_idx(params.max_finger_arc_mm), n // 2 - 1)
    fr = np.cumsum((0.0,) + tuple(params.segment_fractions))
    view = _BoxView(mask=m, depth=d, valid=valid, offset=boff, z_ref=z_ref, f_mean=f_mean,
                    palm_uv=c, palm_r_px=float(r_px), fractions=fr / fr[-1],
                    intrinsics=intrinsics)
    palm_z = _local_depth(d, valid, c, max(2, int(round(0.5 * r_px))))
    palm_z = z_ref if not np.isfinite(palm_z) else palm_z
    fingers: list[DetectedFinger] = []
    for rank, i in enumerate(kept):
        offs = np.arange(1, max_arc + 1)
        left = dist[(i - offs) % n]
        right = dist[(i + offs) % n]
        jl = int(np.argmin(left)) + 1
        jr = int(np.argmin(right)) + 1
        j = min(jl, jr)
        if j < 2:
            continue
        tip_c = cont[i]
        pl, pr = cont[(i - j) % n], cont[(i + j) % n]
        base = 0.5 * (pl + pr)
        axis = base - tip_c
        vis_len = float(np.hypot(*axis))
        if vis_len < 1e-6:
            continue
        axis /= vis_len
        # Width: the contour pair half-way down, measured across the finger axis.
        width_px = _width_across(cont, i, max(1, j // 2), axis)
        if vis_len / px_per_mm < params.min_finger_length_mm:
            continue
        if not (params.min_finger_width_mm <= width_px / px_per_mm <= params.max_finger_width_mm):
            continue
        finger = _finger_along_axis(tip_c, base, axis, vis_len, width_px, view, params)
        widths = [_width_across(cont, i, max(1, jj), axis) for jj in (j // 4, (3 * j) // 4)]
        tip_z, root_z = float(finger.joints_mm[3, 2]), float(finger.joints_mm[0, 2])
        finger.features = np.array([
            vis_len / px_per_mm, width_px / px_per_mm, widths[0] / px_per_mm,
            widths[1] / px_per_mm, dist[i] / px_per_mm, dist[i] / r_px, cosang[i],
            min(float(left[jl - 1]), float(right[jr - 1])) / max(float(dist[i]), 1e-6),
            r_px / px_per_mm, float(np.linalg.norm(finger.joints_mm[3] - finger.joints_mm[0])),
            tip_z - root_z, tip_z - palm_z, len(kept), rank, px_per_mm], np.float32)
        fingers.append(finger)
        if len(fingers) >= params.max_fingers:
            break
    return fingers


def _finger_along_axis(tip_c: np.ndarray, base: np.ndarray, axis: np.ndarray, vis_len: float,
                       width_px: float, box: _BoxView, params: FingerParams) -> DetectedFinger:
    """One finger from its contour tip and base (box pixels): joints in the image and in 3D.

    The tip joint sits half a finger width inside the contour tip; the root on the palm circle
    (or ``root_extension`` beyond the base); PIP and DIP at ``segment_fractions`` between, each
    pulled inside the mask and lifted to 3D with a local median depth plus half the width.
    """
    tip = tip_c + axis * min(0.5 * width_px, 0.5 * vis_len)
    root = _root_on_palm_circle(tip, axis, box.palm_uv, params.root_radius_r * box.palm_r_px)
    if root is None or float(np.sum((root - tip) * axis)) < float(np.sum((base - tip) * axis)):
        root = base + axis * params.root_extension * vis_len
    uv = tip[None, :] * box.fractions[:, None] + root[None, :] * (1.0 - box.fractions[:, None])
    search = max(2, int(round(width_px)))
    uv = np.stack([_inside(box.mask, p, search) for p in uv])
    half = max(params.depth_window_px, int(round(0.25 * width_px)))
    zs = np.array([_local_depth(box.depth, box.valid, p, half) for p in uv])
    if not np.all(np.isfinite(zs)):
        zs = np.where(np.isfinite(zs), zs, box.z_ref)
    width_mm = width_px * _median(zs) / box.f_mean
    zs = zs + 0.5 * width_mm
    length_mm = float(np.hypot(*(uv[3] - uv[0]))) * _median(zs) / box.f_mean
    uv = uv + box.offset
    intr = box.intrinsics
    xyz = np.stack([(uv[:, 0] - intr.cx) * zs / intr.fx, (uv[:, 1] - intr.cy) * zs / intr.fy, zs],
                   axis=1)
    return DetectedFinger(
        tip_uv=uv[3].astype(np.float32), root_uv=uv[0].astype(np.float32),
        joints_uv=uv.astype(np.float32), joints_mm=xyz.astype(np.float32),
        width_mm=float(width_mm), length_mm=length_mm,
        contour_tip_uv=(tip_c + box.offset).astype(np.float32),
        base_uv=(base + box.offset).astype(np.float32))


def assign_fingers(detected: list[DetectedFinger],
                   baseline_joints_mm: np.ndarray) -> dict[int, DetectedFinger]:
    """Name detected fingers by Eq. 3: minimal total joint distance, no finger claimed twice.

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
    cost = np.where(np.isfinite(cost), cost, 1e18)
    perms = np.array(list(itertools.permutations(range(5), len(det))), np.intp)
    totals = cost[np.arange(len(det))[None, :], perms].sum(axis=1)
    best = perms[int(np.argmin(totals))]
    return {int(f): det[i] for i, f in enumerate(best)}
