# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Hand segmentation: the nearest sizeable blob of a depth frame, cut at the wrist.

The pipeline (all OpenCV / numpy, no per-pixel Python loop):

1. Keep the pixels in ``[min_depth_mm, max_depth_mm]`` (0, NaN and inf are invalid); fill
   one-pixel dropouts with the nearest neighbouring depth, so that sensor holes do not break a
   hand into pieces.
2. Break the image at depth steps: a pixel with a neighbour nearer by more than
   ``depth_edge_mm`` is dropped, so a hand in front of the body is a blob of its own even where
   the two touch in the image (only the far side of a step is dropped; the hand keeps its outline).
3. Remove the structures wider than a palm (torso, head, table, wall): a morphological opening
   with a disk of metric radius ``structure_radius_mm`` within each blob. A hand whose forearm
   rests on or runs into a table is thereby cut free of it (the contact counts as a forearm exit).
4. Connected components; the area of each in mm^2 (pixel area ``z^2 / (fx fy)``) so that the size
   test does not depend on resolution or distance. Nearest blob first (near end = a low
   percentile of its depth), keep its pixels within ``hand_depth_band_mm`` behind that near end
   (tightened when that region is body-sized) and take the nearest hand-sized piece of that band
   away from the image border and not a rim left over from step 3. A blob a little behind
   (``prefer_fingers_mm``) with far more finger-like area (thin parts found by a morphological
   opening, not cut by the image border) wins over a fingerless nearer one (an arm hanging beside
   the body, a ball). When the band holds only a bare forearm pointing at the camera and the
   blob's fingers lie farther along it, the band moves to them.
5. Where the blob leaves the image border, continues beyond the depth band, or met a removed
   structure is a forearm exit; with fingers in view the exit farthest from them is the forearm.
   The palm centre is the maximum of the distance transform of the distal part of the blob (its
   radius ``r`` is the palm radius); the blob is cut perpendicular to the forearm direction at the
   narrowest slice between ``~1.0 r`` and ``~1.7 r`` (with floors in mm for hands seen edge-on).

The blob search runs on the image subsampled to about 160 columns; the mask is then refined at
full resolution. The result is a :class:`HandSegment`; "no hand" is ``found=False`` with a
reason, never an exception (only an array of the wrong ndim or dtype raises
:class:`~ihpe_ros.errors.ImageDecodeError`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import cv2
import numpy as np

from ihpe_ros.camera import Intrinsics
from ihpe_ros.errors import ImageDecodeError

__all__ = ['HandSegment', 'SegmentationParams', 'palm_from_mask', 'segment_hand']

_BIG_DEPTH = np.float32(1.0e6)


@dataclass(frozen=True)
class SegmentationParams:
    """Parameters of :func:`segment_hand`; lengths in mm, so they hold at any resolution.

    Attributes
    ----------
    min_depth_mm, max_depth_mm : float
        Depth range searched for the hand, mm.
    hand_depth_band_mm : float
        How far behind the hand's near end the hand (and kept forearm) may extend, mm.
    min_hand_area_mm2 : float
        Smallest accepted hand area, mm^2 (metric area of the blob's pixels, from depth and
        focal length). A hand seen flat is about 10 000 mm^2, edge-on about 4 000.
    max_hand_area_mm2 : float
        Largest accepted area of the hand (with the forearm kept in the depth band), mm^2; a
        larger region (a body, a table) is looked at again with the band tightened by
        ``band_tightening`` up to ``band_tightening_steps`` times, and dropped if still larger.
    band_tightening : float
    band_tightening_steps : int
    max_border_contact_mm : float
        A region touching the image border over more than this length (mm) is a body or a table
        edge, not a hand and forearm.
    depth_edge_mm : float
        A pixel with a 3x3 neighbour nearer by more than this is on the far side of a depth step
        and is dropped before the connected components.
    arm_depth_band_mm : float
        When the depth band holds no fingers but the blob continues (up to this far behind its
        near end) into a part that has some, the hand is that part (a forearm pointing at the
        camera): the band is moved to the fingers' depth.
    finger_max_width_mm : float
        Parts of the blob thinner than this are taken as fingers for that test.
    min_finger_area_mm2 : float
        Least finger area that moves the band.
    min_finger_piece_mm2 : float
        Thin pieces smaller than this (mm^2) are speckle, not fingers.
    work_width : int
        The blob search runs on the image subsampled by an integer step to about this width.
    elongated_min_mm : float
        A blob without a visible exit but longer than this (mm, along its major axis) holds a
        forearm at one end: the farther end in depth, else the lower end in the image.
    forearm_depth_step_mm : float
        Depth difference between the two ends of a long blob that decides which is the forearm.
    near_percentile : float
        Percentile of a blob's depths taken as its near end (robust to single spikes).
    max_candidates : int
        At most this many sizeable blobs (largest first) are compared by depth.
    forearm_min_width_mm : float
        An exit of the blob (image border, or continuation beyond the depth band) narrower than
        this is not taken as the forearm (it may be a finger crossing the border).
    palm_search_mm : float
        The palm centre is looked for within this distance of the hand's distal end (measured along
        the forearm direction), so that a forearm thicker than an edge-on palm cannot win.
    cut_min_r, cut_max_r : float
        The wrist cut is looked for between these multiples of the palm radius from the palm
        centre, along the forearm direction ...
    cut_min_mm, cut_max_mm : float
        ... but never nearer than these floors, mm (an edge-on palm has a small radius).
    reanchor_ratio : float
        The band moves to the fingers beyond it when their area there is at least this many
        times the finger area inside it.
    max_band_pieces : int
        At most this many pieces of a blob's depth band (nearest first) are tried.
    regrow_reach_mm, regrow_near_mm, regrow_far_mm : float
        Finger regrowth (:func:`regrow_fingers`): hand-side pixels within ``regrow_reach_mm`` of
        the palm centre and from ``regrow_near_mm`` in front of to ``regrow_far_mm`` behind the
        hand's median depth, connected to the mask across seams of up to ``regrow_bridge_mm``,
        are added to it. 0 reach disables it.
    regrow_bridge_mm : float
    fill_holes_px : int
        Invalid pixels up to this many (working-resolution) pixels from a valid one take the
        nearest neighbouring depth before the blob search.
    structure_radius_mm : float
        Parts of a blob holding a disk of this radius (mm) are a torso, head, table or wall, and
        are removed (0 turns the step off).
    min_cut_hand_area_mm2 : float
        Smallest hand area left after the wrist cut, mm^2.
    fringe_px, max_fringe_fraction : int, float
        A piece with more than this fraction of its pixels within ``fringe_px`` pixels of a
        removed structure is that structure's rim, not a hand.
    prefer_fingers_mm, prefer_fingers_ratio, prefer_min_finger_mm2 : float
        A hand-sized blob at most ``prefer_fingers_mm`` behind the nearest one, with at least
        ``prefer_min_finger_mm2`` of finger-like area and ``prefer_fingers_ratio`` times the
        nearest one's, is taken instead.
    """

    min_depth_mm: float = 150.0
    max_depth_mm: float = 1200.0
    hand_depth_band_mm: float = 150.0
    min_hand_area_mm2: float = 2500.0
    depth_edge_mm: float = 30.0
    max_hand_area_mm2: float = 40000.0
    band_tightening: float = 0.8
    band_tightening_steps: int = 4
    max_border_contact_mm: float = 120.0
    near_percentile: float = 1.0
    work_width: int = 160
    arm_depth_band_mm: float = 450.0
    finger_max_width_mm: float = 26.0
    min_finger_area_mm2: float = 400.0
    min_finger_piece_mm2: float = 120.0
    reanchor_ratio: float = 1.2
    elongated_min_mm: float = 230.0
    forearm_depth_step_mm: float = 25.0
    max_candidates: int = 8
    forearm_min_width_mm: float = 30.0
    palm_search_mm: float = 150.0
    cut_min_r: float = 1.0
    cut_max_r: float = 1.7
    cut_min_mm: float = 35.0
    cut_max_mm: float = 70.0
    max_band_pieces: int = 6
    fill_holes_px: int = 1
    regrow_reach_mm: float = 120.0
    regrow_near_mm: float = 120.0
    regrow_far_mm: float = 100.0
    regrow_bridge_mm: float = 5.0
    structure_radius_mm: float = 50.0
    min_cut_hand_area_mm2: float = 800.0
    fringe_px: int = 3
    prefer_fingers_mm: float = 100.0
    prefer_fingers_ratio: float = 2.0
    prefer_min_finger_mm2: float = 100.0
    max_fringe_fraction: float = 0.5


@dataclass
class HandSegment:
    """The segmented hand of one depth frame.

    Attributes
    ----------
    found : bool
        Whether a hand was found; when False the array fields are None and ``reason`` says why.
    reason : str
        Empty when found, else a short explanation (``'no valid depth in range'`` ...).
    mask : ndarray of shape (H, W), bool, or None
        Hand pixels (forearm cut at the wrist).
    center_mm : ndarray of shape (3,), float32, or None
        3D centroid of the hand pixels, mm, camera optical frame.
    center_uv : ndarray of shape (2,), float32, or None
        Pixel centroid ``(u, v)`` of the hand pixels.
    depth_ref_mm : float
        Median depth of the hand pixels, mm (NaN when not found).
    bbox : tuple of int, or None
        ``(x0, y0, x1, y1)`` of the mask, x1 and y1 exclusive.
    wrist_uv : ndarray of shape (2,), float32, or None
        Centre of the wrist cut, pixels; None when no forearm was visible.
    forearm_dir_uv : ndarray of shape (2,), float32, or None
        Unit image vector from the palm centre towards the forearm; None without a forearm.
    palm_center_uv : ndarray of shape (2,), float32, or None
        Maximum of the distance transform of the hand mask, pixels.
    palm_radius_px : float
        Distance-transform value at the palm centre, pixels (NaN when not found).
    palm_radius_mm : float
        The same in mm at ``depth_ref_mm``.
    """

    found: bool
    reason: str = ''
    mask: np.ndarray | None = None
    center_mm: np.ndarray | None = None
    center_uv: np.ndarray | None = None
    depth_ref_mm: float = math.nan
    bbox: tuple[int, int, int, int] | None = None
    wrist_uv: np.ndarray | None = None
    forearm_dir_uv: np.ndarray | None = None
    palm_center_uv: np.ndarray | None = None
    palm_radius_px: float = math.nan
    palm_radius_mm: float = math.nan

    @classmethod
    def not_found(cls, reason: str) -> HandSegment:
        """A segment with ``found=False`` and the given reason."""
        return cls(found=False, reason=reason)


def _as_depth(depth_mm: np.ndarray) -> np.ndarray:
    if not isinstance(depth_mm, np.ndarray):
        raise ImageDecodeError(f'depth image must be a numpy array, got {type(depth_mm).__name__}')
    if depth_mm.ndim != 2:
        raise ImageDecodeError(f'depth image must be 2-D (H, W), got shape {depth_mm.shape!r}')
    if depth_mm.dtype.kind not in 'fui' or depth_mm.dtype.itemsize > 8:
        raise ImageDecodeError(f'depth image must be float32 mm (or an integer mm type), got '
                               f'dtype {depth_mm.dtype}')
    if depth_mm.dtype == np.float32:
        return depth_mm
    return depth_mm.astype(np.float32)


def palm_from_mask(mask: np.ndarray) -> tuple[np.ndarray, float]:
    """Palm centre and radius of a hand mask: the maximum of its distance transform.

    Parameters
    ----------
    mask : ndarray of shape (H, W), bool or uint8

    Returns
    -------
    center_uv : ndarray of shape (2,), float32
        ``(u, v)`` pixel of the maximum (NaN when the mask is empty).
    radius_px : float
        Distance to the nearest background pixel there, pixels (0 for an empty mask).
    """
    m = np.ascontiguousarray(mask, dtype=np.uint8)
    if not m.any():
        return np.full(2, np.nan, np.float32), 0.0
    # Pad so that the image border counts as background.
    dt = cv2.distanceTransform(cv2.copyMakeBorder(m, 1, 1, 1, 1, cv2.BORDER_CONSTANT, value=0),
                               cv2.DIST_L2, 5)
    _, vmax, _, loc = cv2.minMaxLoc(dt)
    return np.array([loc[0] - 1, loc[1] - 1], np.float32), float(vmax)


def _largest_component(mask_u8: np.ndarray) -> np.ndarray:
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask_u8, connectivity=8)
    if n <= 2:
        return mask_u8.astype(bool)
    best = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    return labels == best


def _component_at(mask_u8: np.ndarray, uv: np.ndarray) -> np.ndarray:
    n, labels = cv2.connectedComponents(mask_u8, connectivity=8)
    if n <= 2:
        return mask_u8.astype(bool)
    lab = labels[int(round(uv[1])), int(round(uv[0]))]
    if lab == 0:
        return _largest_component(mask_u8)
    return labels == lab


def _border_contact(region: np.ndarray, sl: tuple[slice, slice], shape: tuple[int, int]) -> int:
    h, w = shape
    n = 0
    if sl[0].start == 0:
        n += int(region[0, :].sum())
    if sl[0].stop == h:
        n += int(region[-1, :].sum())
    if sl[1].start == 0:
        n += int(region[:, 0].sum())
    if sl[1].stop == w:
        n += int(region[:, -1].sum())
    return n


def _drop_big_structures(fg: np.ndarray, d0: np.ndarray, f: float,
                         params: SegmentationParams) -> tuple[np.ndarray, np.ndarray]:
    """Remove the parts of ``fg`` wider than a palm (torso, head, table, wall).

    A morphological opening whose disk has a metric radius (``structure_radius_mm`` at each
    pixel's depth), done with two distance transforms: the disk centres are the pixels at least
    that far inside ``fg``; the structure is every pixel within its nearest centre's radius.

    Returns ``(fg_without_structures, touch, structures)``, ``touch`` marking the kept pixels
    next to a removed structure.
    """
    if params.structure_radius_mm <= 0:
        return fg, np.zeros_like(fg), np.zeros_like(fg)
    fg8 = fg.view(np.uint8)
    dt = cv2.distanceTransform(fg8, cv2.DIST_L2, 3)
    with np.errstate(divide='ignore'):
        r_px = np.where(fg, (params.structure_radius_mm * f) / np.maximum(d0, 1.0), np.inf)
    r_px = r_px.astype(np.float32)
    centres = dt >= r_px
    if not centres.any():
        return fg, np.zeros_like(fg), np.zeros_like(fg)
    # Only within the centre's own blob (a hand in front of a torso is a blob of its own).
    _, blob = cv2.connectedComponents(fg8, connectivity=8, ltype=cv2.CV_32S)
    dc, near_lab = cv2.distanceTransformWithLabels((~centres).view(np.uint8), cv2.DIST_L2, 3,
                                                   labelType=cv2.DIST_LABEL_PIXEL)
    cy, cx = np.nonzero(centres)
    lab_blob = np.zeros(cy.size + 1, np.int32)
    lab_r = np.zeros(cy.size + 1, np.float32)
    lab_blob[near_lab[cy, cx]] = blob[cy, cx]
    lab_r[near_lab[cy, cx]] = r_px[cy, cx]
    # Each pixel within its nearest centre's radius (+1 px: chamfer distances leave a rim).
    big = fg & (dc <= lab_r[near_lab] + 1.0) & (lab_blob[near_lab] == blob)
    kept = fg & ~big
    touch = cv2.dilate(big.view(np.uint8), np.ones((3, 3), np.uint8)).astype(bool) & kept
    return kept, touch, big


def _hand_region(comp: np.ndarray, dc: np.ndarray, near: float, sl: tuple[slice, slice],
                 shape: tuple[int, int], fx: float, fy: float, params: SegmentationParams,
                 fringe: np.ndarray | None = None):
    """The hand part of one blob (cropped to its box), or None when it is not hand-like.

    Returns ``(near_mm, sl, comp, band, hand, band_mm)``: the band is tightened until the piece
    holding the blob's nearest pixels is at most ``max_hand_area_mm2``.
    """
    band_mm = params.hand_depth_band_mm
    for _ in range(params.band_tightening_steps + 1):
        band = comp & (dc <= near + band_mm)
        n, lab, st, _ = cv2.connectedComponentsWithStats(band.view(np.uint8), connectivity=8)
        if n <= 1:
            return None
        # The pieces of the band, nearest first: the first hand-sized one away from the border.
        near_px = band & (dc <= near + 0.1 * band_mm)
        counts = np.bincount(lab[near_px], minlength=n)
        counts[0] = 0
        lb, zb = lab[band], dc[band]
        by_depth = np.argsort(zb, kind='stable')
        labs, first = np.unique(lb[by_depth], return_index=True)
        order = labs[np.argsort(first)]
        z_min = np.zeros(n)
        z_min[labs] = zb[by_depth[first]]
        order = [int(i) for i in order if i > 0][:params.max_band_pieces]
        too_big = False
        for k in order:
            piece = lab == k
            z = dc[piece].astype(np.float64)
            area = float(np.sum(z * z)) / (fx * fy)
            if area < params.min_hand_area_mm2:
                continue
            if area > params.max_hand_area_mm2:
                too_big = too_big or counts[k] > 0
                continue
            z_ref = float(np.median(z))
            contact_mm = _border_contact(piece, sl, shape) * z_ref / (0.5 * (fx + fy))
            if contact_mm > params.max_border_contact_mm:
                continue
            if fringe is not None and np.count_nonzero(piece & fringe) > \
                    params.max_fringe_fraction * piece.sum():
                # The rim left over from a removed large structure (a torso's edge).
                continue
            return float(z_min[k]), sl, comp, band, piece, band_mm + near - float(z_min[k])
        if not too_big:
            return None
        band_mm *= params.band_tightening
    return None


def _finger_area(region: np.ndarray, dc: np.ndarray, edge: np.ndarray, fx: float, fy: float,
                 params: SegmentationParams) -> float:
    """Area (mm^2) of the finger-like parts of a region (cropped, with its depths ``dc``).

    Thin pieces touching the image border (``edge``) do not count: an arm cut by the border
    looks thin there.
    """
    z_ref = float(np.median(dc[region]))
    fing = _finger_pieces(region, z_ref, fx, fy, params)
    if (fing & edge).any():
        n, lab = cv2.connectedComponents(fing.view(np.uint8), connectivity=8)
        at_edge = np.zeros(n, bool)
        at_edge[lab[fing & edge]] = True
        at_edge[0] = True
        fing = ~at_edge[lab]
    return np.count_nonzero(fing) * (z_ref * z_ref) / (fx * fy)


def _thin_parts(region: np.ndarray, radius_px: float) -> np.ndarray:
    """Pixels of ``region`` removed by an opening with a disk of the given radius (fingers)."""
    k = max(1, int(round(radius_px)))
    disk = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * k + 1, 2 * k + 1))
    opened = cv2.morphologyEx(region.view(np.uint8), cv2.MORPH_OPEN, disk)
    return region & ~opened.astype(bool)


def _finger_pieces(region: np.ndarray, z_ref: float, fx: float, fy: float,
                   params: SegmentationParams) -> np.ndarray:
    """Finger-like parts of a region: thin (opening) and each sizeable (not speckle)."""
    px_per_mm = 0.5 * (fx + fy) / z_ref
    thin = _thin_parts(region, params.finger_max_width_mm * 0.5 * px_per_mm)
    mm2 = (z_ref * z_ref) / (fx * fy)
    nt, tlab, tst, _ = cv2.connectedComponentsWithStats(thin.view(np.uint8), connectivity=8)
    if nt <= 1:
        return np.zeros_like(region)
    keep = tst[:, cv2.CC_STAT_AREA] * mm2 >= params.min_finger_piece_mm2
    keep[0] = False
    return keep[tlab]


def _reanchor_on_fingers(comp, dc, band, hand, near, fx, fy, params):
    """When the band holds a bare forearm and the fingers lie farther along the same blob.

    Returns ``(band, hand, near, far)`` around the fingers' depth, or None to keep the band.
    """
    ext = comp & (dc <= near + params.arm_depth_band_mm)
    if not (ext & ~band).any():
        return None
    z_ref = float(np.median(dc[hand]))
    mm2 = (z_ref * z_ref) / (fx * fy)
    thin = _finger_pieces(ext, z_ref, fx, fy, params)
    thin_in = float(np.count_nonzero(thin & hand)) * mm2
    thin_out = float(np.count_nonzero(thin & ~band)) * mm2
    outside = thin & ~band
    if thin_out < params.min_finger_area_mm2 or thin_out < params.reanchor_ratio * thin_in:
        return None
    z_f = float(np.median(dc[outside]))
    lo = z_f - 0.5 * params.hand_depth_band_mm
    hi = z_f + 0.5 * params.hand_depth_band_mm
    band2 = comp & (dc >= lo) & (dc <= hi)
    n, lab = cv2.connectedComponents(band2.view(np.uint8), connectivity=8)
    if n <= 1:
        return None
    counts = np.bincount(lab[thin & band2], minlength=n)
    counts[0] = 0
    piece = lab == int(np.argmax(counts))
    z = dc[piece].astype(np.float64)
    if float(np.sum(z * z)) / (fx * fy) < params.min_hand_area_mm2 * 0.5:
        return None
    return band2, piece, lo, hi


def _exit_point(hand: np.ndarray, comp: np.ndarray, band: np.ndarray, sl: tuple[slice, slice],
                shape: tuple[int, int], px_per_mm: float, params: SegmentationParams,
                touch: np.ndarray | None = None, fingers_uv: np.ndarray | None = None):
    """Where the forearm leaves the hand region (crop coordinates), or None.

    ``touch`` marks pixels next to a removed large structure (a table the arm lies on), also
    taken as exits. With ``fingers_uv`` (centroid of the finger-like parts) the exit farthest
    from it is the forearm, else the widest.
    """
    h, w = shape
    kernel = np.ones((3, 3), np.uint8)
    beyond = (comp & ~band).view(np.uint8)
    exits = cv2.dilate(beyond, kernel).astype(bool) & hand
    if touch is not None:
        exits |= touch & hand
    if sl[0].start == 0:
        exits[0, :] |= hand[0, :]
    if sl[1].start == 0:
        exits[:, 0] |= hand[:, 0]
    if sl[0].stop == h:
        exits[-1, :] |= hand[-1, :]
    if sl[1].stop == w:
        exits[:, -1] |= hand[:, -1]
    if not exits.any():
        return None
    grown = cv2.dilate(exits.view(np.uint8), np.ones((5, 5), np.uint8))
    ne, elab = cv2.connectedComponents(grown, connectivity=8)
    counts = np.bincount(elab[exits], minlength=ne)
    counts[0] = 0
    ok = np.flatnonzero(counts / px_per_mm >= params.forearm_min_width_mm)
    if ok.size == 0:
        return None
    ev, eu = np.nonzero(exits)
    el = elab[ev, eu]
    cu = np.bincount(el, weights=eu, minlength=ne)[ok] / counts[ok]
    cv_ = np.bincount(el, weights=ev, minlength=ne)[ok] / counts[ok]
    if fingers_uv is None:
        g = int(np.argmax(counts[ok]))
    else:
        # The forearm leaves on the side away from the fingers.
        g = int(np.argmax(np.hypot(cu - fingers_uv[0], cv_ - fingers_uv[1])))
    return np.array([cu[g], cv_[g]], np.float64)


def _elongated_end(uu: np.ndarray, vv: np.ndarray, zz: np.ndarray, px_per_mm: float,
                   params: SegmentationParams, fingers_uv: np.ndarray | None = None):
    """For a long blob without a visible exit, the end of its major axis holding the forearm."""
    cu, cv_ = uu.mean(), vv.mean()
    du, dv = uu - cu, vv - cv_
    cov = np.array([[np.sum(du * du), np.sum(du * dv)], [np.sum(du * dv), np.sum(dv * dv)]])
    evals, evecs = np.linalg.eigh(cov)
    axis = evecs[:, 1]
    t = du * axis[0] + dv * axis[1]
    lo, hi = float(t.min()), float(t.max())
    if (hi - lo) / px_per_mm < params.elongated_min_mm:
        return None
    end_len = 0.2 * (hi - lo)
    z_lo = float(np.median(zz[t <= lo + end_len]))
    z_hi = float(np.median(zz[t >= hi - end_len]))
    if fingers_uv is not None:
        tf = (fingers_uv[0] - cu) * axis[0] + (fingers_uv[1] - cv_) * axis[1]
        sign = -1.0 if tf > 0 else 1.0
    elif abs(z_hi - z_lo) > params.forearm_depth_step_mm:
        sign = 1.0 if z_hi > z_lo else -1.0
    else:
        # Arms enter from below (then from the sides) in a camera facing the user.
        sign = 1.0 if axis[1] > 0 else -1.0
        if abs(axis[1]) < 0.2:
            sign = 1.0 if (axis[0] > 0) == (cu > 0.5 * (uu.max() + uu.min())) else -1.0
    end_t = hi if sign > 0 else lo
    return np.array([cu + axis[0] * end_t, cv_ + axis[1] * end_t])


def _wrist_cut(hand: np.ndarray, exit_uv, px_per_mm: float, params: SegmentationParams):
    """Palm centre, palm radius, forearm direction and the cut ``(palm_uv, r, fdir, t_cut)``.

    All in the (crop) pixel coordinates of ``hand``; ``fdir`` and ``t_cut`` are None without an
    exit. The hand is the part with ``(p - palm_uv) . fdir <= t_cut``.
    """
    hand_u8 = hand.view(np.uint8)
    if exit_uv is None:
        palm_uv, r_px = palm_from_mask(hand_u8)
        return palm_uv, r_px, None, None
    vv, uu = np.nonzero(hand)
    cen = np.array([uu.mean(), vv.mean()])
    axis = exit_uv - cen
    norm = float(np.hypot(*axis))
    if norm < 1e-6:
        palm_uv, r_px = palm_from_mask(hand_u8)
        return palm_uv, r_px, None, None
    axis /= norm
    t = (exit_uv[0] - uu) * axis[0] + (exit_uv[1] - vv) * axis[1]
    keep = t >= float(t.max()) - params.palm_search_mm * px_per_mm
    distal = np.zeros_like(hand_u8)
    distal[vv[keep], uu[keep]] = 1
    palm_uv, r_px = palm_from_mask(distal)
    fdir = exit_uv - palm_uv
    fnorm = float(np.hypot(*fdir))
    if fnorm < 1e-6:
        return palm_uv, r_px, None, None
    fdir = fdir / fnorm
    r_mm = r_px / px_per_mm
    s = (uu - palm_uv[0]) * fdir[0] + (vv - palm_uv[1]) * fdir[1]
    t_lo = max(params.cut_min_r * r_mm, params.cut_min_mm) * px_per_mm
    t_hi = max(params.cut_max_r * r_mm, params.cut_max_mm) * px_per_mm
    t_hi = max(t_hi, t_lo + 1.0)
    s_max = float(s.max())
    if s_max <= t_lo:
        return palm_uv, r_px, None, None
    sel = (s >= t_lo) & (s <= t_hi)
    nb = int(np.floor(min(s_max, t_hi) - t_lo)) + 1
    prof = np.bincount(np.floor(s[sel] - t_lo).astype(np.intp), minlength=nb)[:nb]
    prof = prof.astype(np.float64)
    if prof.size >= 3:
        prof = np.convolve(np.pad(prof, 1, mode='edge'), np.ones(3) / 3.0, mode='valid')
    t_cut = t_lo + float(np.argmin(prof)) + 0.5
    return palm_uv, r_px, fdir, t_cut


def regrow_fingers(segment: HandSegment, depth_mm: np.ndarray, intrinsics: Intrinsics,
                   params: SegmentationParams) -> HandSegment:
    """Add back fingers that depth steps or sensor dropout cut from the hand blob.

    A finger pointing at the camera, or curled in front of the palm, stands more than
    ``depth_edge_mm`` in front of the palm all along its outline, so step 2 of the pipeline
    separates it; sensor dropout at its base can do the same. Here the mask grows into the
    connected pixels of a depth band around the hand (no depth-step split), limited to a disc of
    ``regrow_reach_mm`` around the palm centre and to the hand side of the wrist cut.

    Parameters
    ----------
    segment : HandSegment
        A found segment.
    depth_mm : ndarray of shape (H, W), float32, mm
    intrinsics : Intrinsics
    params : SegmentationParams

    Returns
    -------
    HandSegment
        The same segment with the grown mask (centre, box and palm fields unchanged).
    """
    if not segment.found or params.regrow_reach_mm <= 0 or segment.palm_center_uv is None:
        return segment
    h, w = depth_mm.shape
    z_ref = float(segment.depth_ref_mm)
    reach_px = params.regrow_reach_mm * 0.5 * (intrinsics.fx + intrinsics.fy) / max(z_ref, 1.0)
    cu, cv = (float(c) for c in segment.palm_center_uv)
    u0, u1 = max(0, int(cu - reach_px)), min(w, int(cu + reach_px) + 1)
    v0, v1 = max(0, int(cv - reach_px)), min(h, int(cv + reach_px) + 1)
    if u1 <= u0 or v1 <= v0:
        return segment
    d = depth_mm[v0:v1, u0:u1]
    vv, uu = np.ogrid[v0:v1, u0:u1]
    with np.errstate(invalid='ignore'):
        band = (d >= z_ref - params.regrow_near_mm) & (d <= z_ref + params.regrow_far_mm)
    band &= (uu - cu) ** 2 + (vv - cv) ** 2 <= reach_px ** 2
    if segment.forearm_dir_uv is not None and segment.wrist_uv is not None:
        fdir = np.asarray(segment.forearm_dir_uv, np.float64)
        wu, wv = (float(c) for c in segment.wrist_uv)
        band &= (uu - wu) * fdir[0] + (vv - wv) * fdir[1] <= 0.0
    mask = segment.mask[v0:v1, u0:u1]
    band |= mask
    # Connectivity across the few-pixel dropout seams that sensors leave at depth steps.
    bridge = max(1, int(round(params.regrow_bridge_mm * intrinsics.fx / max(z_ref, 1.0))))
    joined = cv2.dilate(band.view(np.uint8), np.ones((2 * bridge + 1, 2 * bridge + 1), np.uint8))
    n, labels = cv2.connectedComponents(joined, connectivity=8)
    if n <= 1:
        return segment
    keep = np.zeros(n, bool)
    keep[np.unique(labels[mask])] = True
    keep[0] = False
    grown = segment.mask.copy()
    grown[v0:v1, u0:u1] |= keep[labels] & band
    return replace(segment, mask=grown)


def segment_hand(depth_mm: np.ndarray, intrinsics: Intrinsics,
                 params: SegmentationParams = SegmentationParams()) -> HandSegment:
    """Find the hand in a depth frame and cut it at the wrist.

    The blob search runs on a copy subsampled to about ``params.work_width`` columns; the mask
    is then refined at full resolution.

    Parameters
    ----------
    depth_mm : ndarray of shape (H, W), float32 (or integer) mm
        Depth image; 0, NaN, inf and values outside the params' depth range are invalid.
    intrinsics : Intrinsics
        Camera of the frame (focal lengths are used to measure areas and lengths in mm).
    params : SegmentationParams

    Returns
    -------
    HandSegment
        ``found=False`` with a reason when there is no hand.

    Raises
    ------
    ImageDecodeError
        Only when ``depth_mm`` is not a 2-D numeric array.
    """
    d_full = _as_depth(depth_mm)
    hf, wf = d_full.shape
    if hf < 3 or wf < 3:
        return HandSegment.not_found(f'depth image too small ({hf}x{wf})')
    step = max(1, int(round(wf / float(params.work_width))))
    d = d_full[::step, ::step]
    h, w = d.shape
    fx, fy = float(intrinsics.fx) / step, float(intrinsics.fy) / step
    with np.errstate(invalid='ignore'):
        valid = (d >= params.min_depth_mm) & (d <= params.max_depth_mm)
    if not valid.any():
        return HandSegment.not_found('no valid depth in range')
    kernel = np.ones((3, 3), np.uint8)
    dbig = np.where(valid, d, _BIG_DEPTH)
    for _ in range(params.fill_holes_px):
        # Sensor dropouts inside the hand would break it into pieces: fill them with the nearest
        # valid neighbour (the outline grows by as many pixels, trimmed at full resolution).
        dbig = np.minimum(dbig, cv2.erode(dbig, kernel))
    valid = dbig < _BIG_DEPTH
    d0 = np.where(valid, dbig, np.float32(0.0))
    dmin = cv2.erode(dbig, kernel)
    fg = valid & ((d0 - dmin) <= params.depth_edge_mm)
    fg, touch_big, big = _drop_big_structures(fg, d0, 0.5 * (fx + fy), params)
    k_fr = 2 * params.fringe_px + 1
    fringe = cv2.dilate(big.view(np.uint8), np.ones((k_fr, k_fr), np.uint8)).view(bool)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(fg.view(np.uint8), connectivity=8,
                                                           ltype=cv2.CV_32S)
    if n <= 1:
        return HandSegment.not_found('no valid depth in range')
    # Metric area of each blob: sum of z^2 / (fx fy), via the bounding boxes' mean depth would be
    # too coarse; a bincount over the low-resolution image is cheap.
    area_mm2 = np.bincount(labels.ravel(), weights=(d0 * d0).ravel(), minlength=n) / (fx * fy)
    area_mm2[0] = 0.0
    big = np.flatnonzero(area_mm2 >= params.min_hand_area_mm2)
    if big.size == 0:
        return HandSegment.not_found(f'no blob of at least {params.min_hand_area_mm2:.0f} mm^2 '
                                     f'(largest {area_mm2.max():.0f} mm^2)')
    big = big[np.argsort(-area_mm2[big])][:params.max_candidates]
    crops = []
    for lab in big:
        x0, y0, bw, bh = (int(v) for v in stats[lab, :4])
        sl = (slice(y0, y0 + bh), slice(x0, x0 + bw))
        comp = labels[sl] == lab
        zc = d0[sl][comp]
        kth = min(zc.size - 1, int(zc.size * params.near_percentile / 100.0))
        near = float(np.partition(zc, kth)[kth])
        crops.append((near, sl, comp))
    best = None
    # Nearest first; the first hand-like region wins.
    crops.sort(key=lambda c: c[0])
    # Nearest first; the first hand-like region wins unless one a little behind it has far more
    # fingers (the nearest is a bare arm hanging beside the body, a ball).
    found = []
    for near, sl, comp in crops:
        if found and near > found[0][0] + params.prefer_fingers_mm:
            break
        r = _hand_region(comp, d0[sl], near, sl, (h, w), fx, fy, params, fringe[sl])
        if r is not None:
            found.append(r)
    best = found[0] if found else None
    if len(found) > 1:
        edge = np.ones((h, w), bool)
        edge[2:-2, 2:-2] = False
        fa = [_finger_area(r[4], d0[r[1]], edge[r[1]], fx, fy, params) for r in found]
        k = int(np.argmax(fa))
        if fa[k] >= params.prefer_min_finger_mm2 and fa[k] >= params.prefer_fingers_ratio * fa[0]:
            best = found[k]
    if best is None:
        return HandSegment.not_found(f'no hand-sized blob ({params.min_hand_area_mm2:.0f} to '
                                     f'{params.max_hand_area_mm2:.0f} mm^2 within '
                                     f'{params.hand_depth_band_mm:.0f} mm of its near end)')
    near, sl, comp, band, hand, band_mm = best
    y0, x0 = sl[0].start, sl[1].start
    dc = d0[sl]
    far_mm = near + band_mm
    moved = _reanchor_on_fingers(comp, dc, band, hand, near, fx, fy, params)
    if moved is not None:
        band, hand, near, far_mm = moved
    vv, uu = np.nonzero(hand)
    zz = dc[vv, uu]
    z_ref = float(np.median(zz))
    px_per_mm = 0.5 * (fx + fy) / z_ref
    fing = _finger_pieces(hand, z_ref, fx, fy, params)
    fv, fu = np.nonzero(fing)
    fingers_uv = None
    if fu.size * (z_ref * z_ref) / (fx * fy) >= params.min_finger_area_mm2:
        fingers_uv = np.array([fu.mean(), fv.mean()])
    exit_uv = _exit_point(hand, comp, band, sl, (h, w), px_per_mm, params, touch_big[sl],
                          fingers_uv)
    if exit_uv is None:
        exit_uv = _elongated_end(uu, vv, zz, px_per_mm, params, fingers_uv)
    palm_uv, r_px, fdir, t_cut = _wrist_cut(hand, exit_uv, px_per_mm, params)

    # Full resolution: the band test inside the (grown) low-resolution hand region.
    off = np.array([x0, y0], np.float64)
    gx0, gy0 = max(0, (x0 - 1) * step), max(0, (y0 - 1) * step)
    gx1 = min(wf, (sl[1].stop + 1) * step)
    gy1 = min(hf, (sl[0].stop + 1) * step)
    pad = np.zeros((gy1 - gy0, gx1 - gx0), np.uint8)
    hy, hx = vv + y0, uu + x0
    pad_lr = np.zeros(((gy1 - gy0 + step - 1) // step + 2, (gx1 - gx0 + step - 1) // step + 2),
                      np.uint8)
    pad_lr[hy - gy0 // step, hx - gx0 // step] = 1
    if step > 1:
        pad_lr = cv2.dilate(pad_lr, kernel)
        up = np.repeat(np.repeat(pad_lr, step, axis=0), step, axis=1)
        oy, ox = gy0 - (gy0 // step) * step, gx0 - (gx0 // step) * step
        pad[:] = up[oy:oy + pad.shape[0], ox:ox + pad.shape[1]]
    else:
        pad[:] = pad_lr[:pad.shape[0], :pad.shape[1]]
    dcf = d_full[gy0:gy1, gx0:gx1]
    with np.errstate(invalid='ignore'):
        inband = (dcf >= max(params.min_depth_mm, near - params.depth_edge_mm)) & \
            (dcf <= far_mm)
    if step > 1:
        dbf = np.where(inband, dcf, _BIG_DEPTH)
        inband &= (np.where(inband, dcf, 0) - cv2.erode(dbf, kernel)) <= params.depth_edge_mm
    full = inband & pad.astype(bool)
    # Geometry back to full-resolution pixel coordinates of the crop.
    scale = float(step)
    palm_g = (palm_uv + off) * scale - np.array([gx0, gy0])
    yy, xx = np.nonzero(full)
    if fdir is not None:
        s_full = (xx - palm_g[0]) * fdir[0] + (yy - palm_g[1]) * fdir[1]
        t_cut_g = t_cut * scale
        cut = s_full <= t_cut_g
        full[yy[~cut], xx[~cut]] = False
        slab = np.abs(s_full - t_cut_g) <= max(1.0, 0.5 * scale)
        if slab.any():
            wrist_g = np.array([xx[slab].mean(), yy[slab].mean()])
        else:
            wrist_g = palm_g + fdir * t_cut_g
    else:
        wrist_g = None
    if not full.any():
        return HandSegment.not_found('the hand region is empty at full resolution')
    full = _component_at(full.view(np.uint8), palm_g) if fdir is not None else \
        _largest_component(full.view(np.uint8))
    yy, xx = np.nonzero(full)
    zf = dcf[yy, xx].astype(np.float64)
    fxf, fyf = float(intrinsics.fx), float(intrinsics.fy)
    hand_area = float(np.sum(zf * zf)) / (fxf * fyf)
    if hand_area < params.min_cut_hand_area_mm2:
        return HandSegment.not_found(f'hand after the wrist cut is too small ({hand_area:.0f} '
                                     f'mm^2)')
    gu, gv = xx + gx0, yy + gy0
    center_mm = np.array([np.mean((gu - intrinsics.cx) * zf) / fxf,
                          np.mean((gv - intrinsics.cy) * zf) / fyf, zf.mean()], np.float32)
    palm_uv_f, r_f = palm_from_mask(full.view(np.uint8))
    mask = np.zeros((hf, wf), bool)
    mask[gy0:gy1, gx0:gx1] = full
    z_ref = float(np.median(zf))
    goff = np.array([gx0, gy0], np.float32)
    return regrow_fingers(HandSegment(
        found=True, reason='', mask=mask, center_mm=center_mm,
        center_uv=np.array([gu.mean(), gv.mean()], np.float32), depth_ref_mm=z_ref,
        bbox=(int(gu.min()), int(gv.min()), int(gu.max()) + 1, int(gv.max()) + 1),
        wrist_uv=None if wrist_g is None else (wrist_g + goff).astype(np.float32),
        forearm_dir_uv=None if fdir is None else fdir.astype(np.float32),
        palm_center_uv=(palm_uv_f + goff).astype(np.float32), palm_radius_px=float(r_f),
        palm_radius_mm=float(r_f) * z_ref / (0.5 * (fxf + fyf))), d_full, intrinsics, params)
