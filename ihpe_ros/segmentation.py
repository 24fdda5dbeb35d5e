# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Hand segmentation: the nearest sizeable blob of a depth frame, cut at the wrist.

The pipeline (all OpenCV / numpy, no per-pixel Python loop):

1. Keep the pixels in ``[min_depth_mm, max_depth_mm]`` (0, NaN and inf are invalid).
2. Break the image at depth steps: a pixel with a neighbour nearer by more than
   ``depth_edge_mm`` is dropped, so a hand in front of the body is a blob of its own even where
   the two touch in the image (only the far side of a step is dropped; the hand keeps its outline).
3. Connected components; the area of each in mm^2 (pixel area ``z^2 / (fx fy)``) so that the size
   test does not depend on resolution or distance. Of the sizeable components, take the one whose
   near end (a low percentile of its depth) is nearest, and keep its pixels within
   ``hand_depth_band_mm`` behind that near end (tightened when that region is body-sized). When
   the band holds only a bare forearm pointing at the camera and the blob's fingers (its thin
   parts, found by a morphological opening) lie farther along it, the band moves to them.
4. Where the blob leaves the image border, or continues beyond the depth band, is the forearm.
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
from dataclasses import dataclass, field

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
    """

    min_depth_mm: float = 150.0
    max_depth_mm: float = 1200.0
    hand_depth_band_mm: float = 150.0
    min_hand_area_mm2: float = 3500.0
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
    elongated_min_mm: float = 230.0
    forearm_depth_step_mm: float = 25.0
    max_candidates: int = 8
    forearm_min_width_mm: float = 30.0
    palm_search_mm: float = 150.0
    cut_min_r: float = 1.0
    cut_max_r: float = 1.7
    cut_min_mm: float = 35.0
    cut_max_mm: float = 70.0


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
    timings_ms: dict = field(default_factory=dict)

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
    if depth_mm.shape[0] < 2 or depth_mm.shape[1] < 2:
        raise ImageDecodeError(f'depth image is too small: shape {depth_mm.shape!r}')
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


def _hand_region(comp: np.ndarray, dc: np.ndarray, near: float, sl: tuple[slice, slice],
                 shape: tuple[int, int], fx: float, fy: float, params: SegmentationParams):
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
        # The piece that holds the nearest pixels of the band.
        near_px = band & (dc <= near + 0.1 * band_mm)
        counts = np.bincount(lab[near_px], minlength=n)
        counts[0] = 0
        piece = lab == int(np.argmax(counts))
        z = dc[piece].astype(np.float64)
        area = float(np.sum(z * z)) / (fx * fy)
        if area < params.min_hand_area_mm2:
            return None
        if area <= params.max_hand_area_mm2:
            z_ref = float(np.median(z))
            contact_mm = _border_contact(piece, sl, shape) * z_ref / (0.5 * (fx + fy))
            if contact_mm > params.max_border_contact_mm:
                return None
            return near, sl, comp, band, piece, band_mm
        band_mm *= params.band_tightening
    return None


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
    if thin_out < params.min_finger_area_mm2 or thin_out < 2.0 * thin_in:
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
                shape: tuple[int, int], px_per_mm: float, params: SegmentationParams):
    """Where the forearm leaves the hand region (crop coordinates), or None."""
    h, w = shape
    kernel = np.ones((3, 3), np.uint8)
    beyond = (comp & ~band).view(np.uint8)
    exits = cv2.dilate(beyond, kernel).astype(bool) & hand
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
    g = int(np.argmax(counts))
    if counts[g] / px_per_mm < params.forearm_min_width_mm:
        return None
    ev, eu = np.nonzero(exits & (elab == g))
    return np.array([eu.mean(), ev.mean()], np.float64)


def _elongated_end(uu: np.ndarray, vv: np.ndarray, zz: np.ndarray, px_per_mm: float,
                   params: SegmentationParams):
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
    if abs(z_hi - z_lo) > params.forearm_depth_step_mm:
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
    step = max(1, int(round(wf / float(params.work_width))))
    d = d_full[::step, ::step]
    h, w = d.shape
    fx, fy = float(intrinsics.fx) / step, float(intrinsics.fy) / step
    with np.errstate(invalid='ignore'):
        valid = (d >= params.min_depth_mm) & (d <= params.max_depth_mm)
    if not valid.any():
        return HandSegment.not_found('no valid depth in range')
    d0 = np.where(valid, d, np.float32(0.0))
    dbig = np.where(valid, d, _BIG_DEPTH)
    kernel = np.ones((3, 3), np.uint8)
    dmin = cv2.erode(dbig, kernel)
    fg = valid & ((d0 - dmin) <= params.depth_edge_mm)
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
        near = float(np.percentile(d0[sl][comp], params.near_percentile))
        crops.append((near, sl, comp))
    best = None
    # Nearest first; the first hand-like region wins.
    for near, sl, comp in sorted(crops, key=lambda c: c[0]):
        best = _hand_region(comp, d0[sl], near, sl, (h, w), fx, fy, params)
        if best is not None:
            break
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
    exit_uv = _exit_point(hand, comp, band, sl, (h, w), px_per_mm, params)
    if exit_uv is None:
        exit_uv = _elongated_end(uu, vv, zz, px_per_mm, params)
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
    if hand_area < 0.5 * params.min_hand_area_mm2:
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
    return HandSegment(
        found=True, reason='', mask=mask, center_mm=center_mm,
        center_uv=np.array([gu.mean(), gv.mean()], np.float32), depth_ref_mm=z_ref,
        bbox=(int(gu.min()), int(gv.min()), int(gu.max()) + 1, int(gv.max()) + 1),
        wrist_uv=None if wrist_g is None else (wrist_g + goff).astype(np.float32),
        forearm_dir_uv=None if fdir is None else fdir.astype(np.float32),
        palm_center_uv=(palm_uv_f + goff).astype(np.float32), palm_radius_px=float(r_f),
        palm_radius_mm=float(r_f) * z_ref / (0.5 * (fxf + fyf)))
