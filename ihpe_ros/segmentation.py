# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Hand segmentation: the nearest sizeable blob of a depth frame, cut at the wrist.

The pipeline (all OpenCV / numpy, no per-pixel Python loop):

1. Keep the pixels in ``[min_depth_mm, max_depth_mm]`` (0, NaN and inf are invalid); every
   pixel then takes the least depth of its 3x3 neighbourhood (``fill_holes_px`` times), which
   fills one-pixel dropouts, so that sensor holes do not break a hand into pieces (nearer
   surfaces and the outline grow by a working pixel, trimmed at full resolution).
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

The blob search runs on the image subsampled by an integer step, to at least 160 columns and a
focal length of at least 90 pixels (:func:`working_step`); the mask is then refined at full
resolution. The result is a :class:`HandSegment`; "no hand" is ``found=False`` with a
reason, never an exception (only an array of the wrong ndim or dtype raises
:class:`~ihpe_ros.errors.ImageDecodeError`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import NamedTuple

import cv2
import numpy as np

from ihpe_ros.array_stats import mean, median, median_float
from ihpe_ros.camera import Intrinsics
from ihpe_ros.errors import ImageDecodeError

__all__ = ['HandSegment', 'SegmentationParams', 'palm_from_mask', 'segment_hand',
           'working_step']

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
        The blob search runs on the image subsampled by the largest integer step that leaves at
        least this many columns and a focal length of at least ``min_work_focal_px``
        (:func:`working_step`).
    min_work_focal_px : float
        Least focal length of the blob search's image, pixels (at 1.2 m, a 16 mm finger is then
        at least 1.2 pixels wide).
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
        How many times every working-image pixel takes the least depth of its 3x3
        neighbourhood before the blob search: invalid pixels up to this far from a valid one
        are filled (and nearer surfaces grow as far).
    structure_radius_mm : float
        Parts of a blob holding a disk of this radius (mm) are a torso, head, table or wall, and
        are removed (0 turns the step off).
    min_cut_hand_area_mm2 : float
        Smallest hand area left after the wrist cut, mm^2.
    min_hand_pixels : int
        A blob of fewer pixels (at the working resolution), or a hand of fewer pixels after the
        cut, is no hand whatever its metric area: it has no shape to track (only images of a few
        pixels or absurd focal lengths make such blobs hand-sized).
    fringe_px, max_fringe_fraction : int, float
        A piece with more than this fraction of its pixels within ``fringe_px`` pixels of a
        removed structure is that structure's rim, not a hand.
    max_flat_rms_mm : float
        A piece whose surface points lie within this RMS distance (mm) of one plane is a flat
        surface, not a hand: a patch of a table top or a box that dropouts have cut off from the
        rest (a hand with its forearm is at least ~4 mm from its best plane: fingers, palm
        curvature, wrist). 0 turns the test off.
    flat_inlier_mm : float
        The pixels of a blob within this distance (mm) of such a flat surface's plane are that
        surface, and are cut off the blob before the hand is searched in the rest.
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
    min_work_focal_px: float = 90.0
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
    regrow_reach_mm: float = 160.0
    regrow_near_mm: float = 120.0
    regrow_far_mm: float = 100.0
    regrow_bridge_mm: float = 5.0
    structure_radius_mm: float = 50.0
    min_cut_hand_area_mm2: float = 800.0
    min_hand_pixels: int = 9
    fringe_px: int = 3
    prefer_fingers_mm: float = 100.0
    prefer_fingers_ratio: float = 2.0
    prefer_min_finger_mm2: float = 100.0
    max_fringe_fraction: float = 0.5
    max_flat_rms_mm: float = 1.5
    flat_inlier_mm: float = 5.0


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
        3D centroid of the hand pixels as cut at the wrist (before the fingers are regrown
        into ``mask``), mm, camera optical frame.
    center_uv : ndarray of shape (2,), float32, or None
        Pixel centroid ``(u, v)`` of the same pixels.
    depth_ref_mm : float
        Median depth of the same pixels, mm (NaN when not found).
    bbox : tuple of int, or None
        ``(x0, y0, x1, y1)`` of the same pixels, x1 and y1 exclusive: the regrown ``mask`` may
        reach beyond it (the cascade reads its features within it).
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


def _read_only(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


# Shared structuring elements (read-only: OpenCV only reads them).
_KERNEL3 = _read_only(np.ones((3, 3), np.uint8))
_SQUARES = tuple(_read_only(np.ones((2 * r + 1, 2 * r + 1), np.uint8)) for r in range(8))


def _square(radius: int) -> np.ndarray:
    """The square structuring element of side ``2 radius + 1`` (shared for small radii)."""
    if radius < len(_SQUARES):
        return _SQUARES[radius]
    return np.ones((2 * radius + 1, 2 * radius + 1), np.uint8)


def _disk(k: int) -> np.ndarray:
    """OpenCV's elliptic structuring element of radius ``k`` (side ``2 k + 1``)."""
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * k + 1, 2 * k + 1))


_DISKS = tuple(_read_only(_disk(k)) for k in range(32))
_SMOOTH3 = np.ones(3) / 3.0


def _bool_u8(mask: np.ndarray) -> np.ndarray:
    """A C-contiguous uint8 0/1 (or 0/nonzero) image of a mask, without a copy when possible."""
    if mask.dtype == np.bool_:
        return np.ascontiguousarray(mask).view(np.uint8)
    return np.ascontiguousarray(mask, dtype=np.uint8)


def _nonzero(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``np.nonzero`` of a 2-D mask (rows, columns; row-major order), int32, a few times faster."""
    pts = cv2.findNonZero(_bool_u8(mask))
    if pts is None or pts.size == 0:
        e = np.zeros(0, np.int32)
        return e, e
    pts = pts.reshape(-1, 2)
    return pts[:, 1], pts[:, 0]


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
    m = _bool_u8(mask)
    if m.size == 0:
        return np.full(2, np.nan, np.float32), 0.0
    x0, y0, bw, bh = cv2.boundingRect(m)
    if bw == 0:
        return np.full(2, np.nan, np.float32), 0.0
    # On the mask's box padded by one background pixel (also where the image border is): the
    # nearest background pixel of the whole image is always one of that frame, and chamfer paths
    # stay in their ends' box, so the distances are those of the whole image.
    dt = cv2.distanceTransform(cv2.copyMakeBorder(m[y0:y0 + bh, x0:x0 + bw], 1, 1, 1, 1,
                                                  cv2.BORDER_CONSTANT, value=0), cv2.DIST_L2, 5)
    _, vmax, _, loc = cv2.minMaxLoc(dt)
    return np.array([loc[0] - 1 + x0, loc[1] - 1 + y0], np.float32), float(vmax)


def surface_points_mm(u: np.ndarray, v: np.ndarray, z: np.ndarray, fx: float, fy: float,
                      cx: float, cy: float) -> np.ndarray:
    """Camera-frame points of pixels ``(u, v)`` (N,) at depths ``z`` (N,) mm, through the
    intrinsics ``fx, fy, cx, cy`` of their image: (3, N) float64 mm, rows x, y, z (so that the
    sums over the points run on contiguous memory)."""
    points = np.empty((3, np.size(z)))
    np.copyto(points[2], z)
    np.subtract(u, cx, out=points[0])
    np.subtract(v, cy, out=points[1])
    points[0] *= points[2] / fx
    points[1] *= points[2] / fy
    return points


def _centroid_and_covariance(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean (3,) and covariance (3, 3) of (3, N) points."""
    centroid = points.sum(axis=1) / points.shape[1]
    centred = points - centroid[:, None]
    return centroid, (centred @ centred.T) / points.shape[1]


def fit_plane(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares plane of (3, N) points, mm: ``(centroid (3,), unit normal (3,))``."""
    centroid, cov = _centroid_and_covariance(points)
    return centroid, np.linalg.eigh(cov)[1][:, 0]


def plane_rms_mm(points: np.ndarray) -> float:
    """RMS distance (mm) of (3, N) points to their least-squares plane: the square root of the
    smallest eigenvalue of their covariance (closed form for a symmetric 3x3 matrix); inf for
    fewer than three points."""
    if points.shape[1] < 3:
        return math.inf
    cov = _centroid_and_covariance(points)[1]
    a, b, c = float(cov[0, 0]), float(cov[1, 1]), float(cov[2, 2])
    d, e, f = float(cov[0, 1]), float(cov[0, 2]), float(cov[1, 2])
    off = d * d + e * e + f * f
    q = (a + b + c) / 3.0
    p = math.sqrt(((a - q) ** 2 + (b - q) ** 2 + (c - q) ** 2 + 2.0 * off) / 6.0)
    if p < 1e-12:
        return math.sqrt(max(q, 0.0))
    a, b, c = (a - q) / p, (b - q) / p, (c - q) / p
    d, e, f = d / p, e / p, f / p
    half_det = 0.5 * (a * (b * c - f * f) - d * (d * c - f * e) + e * (d * f - b * e))
    phi = math.acos(min(1.0, max(-1.0, half_det))) / 3.0
    smallest = q + 2.0 * p * math.cos(phi + 2.0 * math.pi / 3.0)
    return math.sqrt(max(smallest, 0.0))


def _border_contact(region: np.ndarray, sl: tuple[slice, slice], shape: tuple[int, int]) -> int:
    h, w = shape
    if sl[0].start > 0 and sl[1].start > 0 and sl[0].stop < h and sl[1].stop < w:
        return 0
    n = 0
    if sl[0].start == 0:
        n += int(np.count_nonzero(region[0, :]))
    if sl[0].stop == h:
        n += int(np.count_nonzero(region[-1, :]))
    if sl[1].start == 0:
        n += int(np.count_nonzero(region[:, 0]))
    if sl[1].stop == w:
        n += int(np.count_nonzero(region[:, -1]))
    return n


def _grown_crop(mask: np.ndarray, sl: tuple[slice, slice], radius: int) -> np.ndarray:
    """``cv2.dilate(mask, square of side 2 radius + 1)[sl]``, computed on the crop only."""
    h, w = mask.shape
    y0, y1 = max(0, sl[0].start - radius), min(h, sl[0].stop + radius)
    x0, x1 = max(0, sl[1].start - radius), min(w, sl[1].stop + radius)
    sub = np.ascontiguousarray(mask[y0:y1, x0:x1]).view(np.uint8)
    grown = cv2.dilate(sub, _square(radius)).view(bool)
    return grown[sl[0].start - y0:sl[0].stop - y0, sl[1].start - x0:sl[1].stop - x0]


def _grown_crops(mask: np.ndarray, sl: tuple[slice, slice],
                 radius: int) -> tuple[np.ndarray, np.ndarray]:
    """``(_grown_crop(mask, sl, 1), _grown_crop(mask, sl, radius))`` with one crop.

    For ``radius >= 1`` the second is the first grown by ``radius - 1`` more: square dilations
    compose, and within a box the intermediate pixel of any two lies in the box.
    """
    if radius < 1:
        return _grown_crop(mask, sl, 1), _grown_crop(mask, sl, radius)
    h, w = mask.shape
    y0, y1 = max(0, sl[0].start - radius), min(h, sl[0].stop + radius)
    x0, x1 = max(0, sl[1].start - radius), min(w, sl[1].stop + radius)
    sub = np.ascontiguousarray(mask[y0:y1, x0:x1]).view(np.uint8)
    g1 = cv2.dilate(sub, _KERNEL3)
    gr = g1 if radius == 1 else cv2.dilate(g1, _square(radius - 1))
    ys, xs = slice(sl[0].start - y0, sl[0].stop - y0), slice(sl[1].start - x0, sl[1].stop - x0)
    return g1[ys, xs].view(bool), gr[ys, xs].view(bool)


def _disk_centres(fg8: np.ndarray, dz: np.ndarray, rf: np.float32,
                  z_max: float | None) -> tuple[np.ndarray, np.ndarray] | None:
    """The centres of the structures' disks: the pixels at least their own radius inside ``fg``.

    Parameters
    ----------
    fg8 : ndarray of shape (h, w), uint8, 0 or 1
        The foreground, whole working image.
    dz : ndarray of shape (h, w), float32
        Depth, mm (any value outside ``fg8``).
    rf : float32
        ``structure_radius_mm`` times the focal length: the radius at depth ``z`` is
        ``rf / max(z, 1)`` pixels.
    z_max : float or None
        An upper bound on the depths of ``fg8``, mm (their maximum when None).

    Returns
    -------
    (centres, r_c), or None when there is no centre
        ``centres`` (n,) intp: the centres' flat (row-major) indices in the whole working image,
        ascending. ``r_c`` (n,) float32: their radii, pixels.
    """
    dt = cv2.distanceTransform(fg8, cv2.DIST_L2, 3)
    if z_max is None:
        _, z_max, _, _ = cv2.minMaxLoc(dz, mask=fg8)
    # The radius at each pixel, float32 as numpy computes it; the farthest pixel has the least.
    # (At least 1: every foreground pixel is that far from the background, and no background
    # pixel is, whatever the bound, also an infinite one.)
    one = np.float32(1.0)
    cand = np.flatnonzero(dt >= max(rf / max(np.float32(z_max), one), one))
    if cand.size == 0:
        return None
    r_c = rf / np.maximum(dz.ravel()[cand], one)
    is_c = dt.ravel()[cand] >= r_c
    centres = cand[is_c]
    if centres.size == 0:
        return None
    return centres, r_c[is_c]


def _centres_box(centres: np.ndarray, r_c: np.ndarray,
                 shape: tuple[int, int]) -> tuple[tuple[slice, slice], np.ndarray]:
    """The box of the centres grown by the most any pixel can be from the centre removing it.

    Only pixels within ``max r + 1`` of a centre can be removed, and a chamfer distance is at
    least 0.955 times the chessboard one: the box is that of the centres grown by that much (a
    shortest chamfer path stays in its ends' box, so the distances in it are those of the whole
    image).

    Parameters
    ----------
    centres : ndarray of shape (n,), intp
        Flat (row-major) indices of the centres in the whole working image, ascending.
    r_c : ndarray of shape (n,), float32
        Their radii, pixels.
    shape : tuple of int
        ``(h, w)`` of the working image.

    Returns
    -------
    sl : tuple of slice
        The box (rows, columns), working-image pixels.
    c_box : ndarray of shape (n,), intp
        The centres' flat (row-major) indices in the box, ascending (box coordinates).
    """
    h, w = shape
    cx = centres % w
    m = int((float(r_c.max()) + 1.0) / 0.955) + 2
    # (The centres are in row-major order: the first and the last give the rows.)
    y0, y1 = max(0, int(centres[0]) // w - m), min(h, int(centres[-1]) // w + m + 1)
    x0, x1 = max(0, int(cx.min()) - m), min(w, int(cx.max()) + m + 1)
    return (slice(y0, y1), slice(x0, x1)), (centres // w - y0) * (x1 - x0) + (cx - x0)


def _nearest_centre(c_box: np.ndarray,
                    box_shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each pixel's distance to its nearest centre, and that centre's label, on the box.

    Parameters
    ----------
    c_box : ndarray of shape (n,), intp
        Flat (row-major) indices of the centres in the box, ascending (box coordinates).
    box_shape : tuple of int
        ``(bh, bw)`` of the box.

    Returns
    -------
    dc : ndarray of shape (bh, bw), float32
        Chamfer (3x3 L2) distance to the nearest centre, pixels.
    near_lab : ndarray of shape (bh, bw), int32
        The label of that centre (a label per centre).
    lab_c : ndarray of shape (n,), intp
        Each centre's label, in the order of ``c_box``.
    """
    # The distance transform's source: 0 at the centres.
    src = np.ones(box_shape, np.uint8)
    src.reshape(-1)[c_box] = 0
    dc, near_lab = cv2.distanceTransformWithLabels(src, cv2.DIST_L2, 3,
                                                   labelType=cv2.DIST_LABEL_PIXEL)
    return dc, near_lab, near_lab.ravel()[c_box].astype(np.intp)


def _per_label(lab_c: np.ndarray, values: np.ndarray, dtype: type) -> np.ndarray:
    """A table from a centre's label to its value (0 for labels of no centre).

    Parameters
    ----------
    lab_c : ndarray of shape (n,), intp
        The centres' labels (of :func:`_nearest_centre`).
    values : ndarray of shape (n,)
        A value per centre, in the same order.
    dtype : numpy dtype
        The table's dtype (``values`` are cast to it).

    Returns
    -------
    ndarray of shape (max(lab_c) + 1,), ``dtype``
    """
    table = np.zeros(int(lab_c.max()) + 1, dtype)
    table[lab_c] = values
    return table


def _near_centres_in_one_blob(dc: np.ndarray, near_lab: np.ndarray, lab_c: np.ndarray,
                              thr_c: np.ndarray, in_blob: np.ndarray) -> np.ndarray:
    """The pixels of the centres' one blob within their nearest centre's threshold, on the box.

    The fast path of :func:`_near_centres_in_own_blobs` when one blob holds all the centres:
    within the least threshold of the nearest centre the test holds whatever centre it is.

    Parameters
    ----------
    dc, near_lab : ndarray of shape (bh, bw), float32 pixels and int32
        Distance to the nearest centre and its label (:func:`_nearest_centre`), box coordinates.
    lab_c : ndarray of shape (n,), intp
        The centres' labels.
    thr_c : ndarray of shape (n,), float32
        The centres' thresholds (radius + 1), pixels, in the order of ``lab_c``.
    in_blob : ndarray of shape (bh, bw), uint8, 0 or 1
        The pixels of the blob holding all the centres, box coordinates.

    Returns
    -------
    ndarray of shape (bh, bw), uint8, 0 or 1
        The removed pixels, box coordinates.
    """
    big_r = cv2.bitwise_and(cv2.compare(dc, float(thr_c.min()), cv2.CMP_LE), in_blob)
    rest = cv2.bitwise_and(cv2.compare(dc, float(thr_c.max()), cv2.CMP_LE), in_blob)
    rest = np.flatnonzero(cv2.subtract(rest, big_r).view(bool))
    if rest.size:
        nl = near_lab.ravel()[rest].astype(np.intp)
        big_r.ravel()[rest[dc.ravel()[rest] <= _per_label(lab_c, thr_c, np.float32)[nl]]] = 1
    return big_r


def _near_centres_in_own_blobs(dc: np.ndarray, near_lab: np.ndarray, lab_c: np.ndarray,
                               thr_c: np.ndarray, blob_c: np.ndarray, blob_r: np.ndarray,
                               fg_r: np.ndarray) -> np.ndarray:
    """The pixels of ``fg`` within their nearest centre's threshold and in its blob, on the box.

    Parameters
    ----------
    dc, near_lab : ndarray of shape (bh, bw), float32 pixels and int32
        Distance to the nearest centre and its label (:func:`_nearest_centre`), box coordinates.
    lab_c : ndarray of shape (n,), intp
        The centres' labels.
    thr_c : ndarray of shape (n,), float32
        The centres' thresholds (radius + 1), pixels, in the order of ``lab_c``.
    blob_c : ndarray of shape (n,), int32
        The centres' blob labels, in the same order.
    blob_r : ndarray of shape (bh, bw), int32
        The blob labels (8-connected components of ``fg``), box coordinates.
    fg_r : ndarray of shape (bh, bw), uint8, 0 or 1
        The foreground, box coordinates.

    Returns
    -------
    ndarray of shape (bh, bw), uint8, 0 or 1
        The removed pixels, box coordinates.
    """
    near8 = cv2.bitwise_and(cv2.compare(dc, float(thr_c.max()), cv2.CMP_LE), fg_r)
    near = np.flatnonzero(near8.view(bool))
    nl = near_lab.ravel()[near].astype(np.intp)
    near = near[(dc.ravel()[near] <= _per_label(lab_c, thr_c, np.float32)[nl])
                & (_per_label(lab_c, blob_c, np.int32)[nl] == blob_r.ravel()[near])]
    big_r = np.zeros(dc.shape, np.uint8)
    big_r.ravel()[near] = 1
    return big_r


def _drop_big_structures(fg: np.ndarray, dz: np.ndarray, f: float, params: SegmentationParams,
                         z_max: float | None = None) -> tuple[np.ndarray, np.ndarray | None]:
    """Remove the parts of ``fg`` wider than a palm (torso, head, table, wall).

    A morphological opening whose disk has a metric radius (``structure_radius_mm`` at each
    pixel's depth), done with two distance transforms: the disk centres are the pixels at least
    that far inside ``fg``; the structure is every pixel within its nearest centre's radius.

    Parameters
    ----------
    fg : ndarray of shape (h, w), bool
    dz : ndarray of shape (h, w), float32
        Depth, mm (any value outside ``fg``).
    f : float
        Focal length, pixels.
    params : SegmentationParams
    z_max : float, optional
        An upper bound on the depths of ``fg``, mm (their maximum when None). It only sets the
        least radius of the candidate centres, so any upper bound gives the same result.

    Returns
    -------
    (fg_without_structures, structures)
        ``structures`` is None when nothing was removed.
    """
    if params.structure_radius_mm <= 0:
        return fg, None
    fg8 = fg.view(np.uint8)
    disks = _disk_centres(fg8, dz, np.float32(params.structure_radius_mm * f), z_max)
    if disks is None:
        return fg, None
    centres, r_c = disks
    # Only within the centre's own blob (a hand in front of a torso is a blob of its own).
    _, blob = cv2.connectedComponents(fg8, connectivity=8, ltype=cv2.CV_32S)
    blob_c = blob.ravel()[centres]
    # The nearest centre of each pixel, on the box of the centres (box coordinates from here).
    sl, c_box = _centres_box(centres, r_c, fg.shape)
    fg_r = fg8[sl]
    dc, near_lab, lab_c = _nearest_centre(c_box, fg_r.shape)
    # Each pixel within its nearest centre's radius (+1 px: chamfer distances leave a rim).
    thr_c = r_c + np.float32(1.0)
    b_lo, b_hi = int(blob_c.min()), int(blob_c.max())
    if b_lo == b_hi:
        # One blob holds all the centres: the blob test is an image comparison.
        in_blob = cv2.bitwise_and(cv2.compare(blob[sl], b_lo, cv2.CMP_EQ), fg_r)
        big_r = _near_centres_in_one_blob(dc, near_lab, lab_c, thr_c, in_blob)
    else:
        big_r = _near_centres_in_own_blobs(dc, near_lab, lab_c, thr_c, blob_c, blob[sl], fg_r)
    big = np.zeros(fg.shape, bool)
    big[sl] = big_r.view(bool)
    return fg & ~big, big


def _near_end(z: np.ndarray, params: SegmentationParams) -> float:
    """A blob's near end: the ``near_percentile`` percentile of its depths ``z`` (N,) mm,
    robust to single spikes."""
    kth = min(z.size - 1, int(z.size * params.near_percentile / 100.0))
    return float(np.partition(z, kth)[kth])


def _is_flat(piece: np.ndarray, z: np.ndarray, sl: tuple[slice, slice], fx: float, fy: float,
             cx: float, cy: float, params: SegmentationParams) -> bool:
    """Whether a piece (bool mask on the box ``sl``, depths ``z`` = ``dc[piece]``) is a flat
    surface: its points within ``max_flat_rms_mm`` RMS of one plane (never, when that is 0)."""
    if params.max_flat_rms_mm <= 0:
        return False
    # Every k-th pixel, at most 512: the same surface sampled evenly, a few times cheaper on a
    # large piece.
    pv, pu = _nonzero(piece)
    step = max(1, -(-z.size // 512))
    points = surface_points_mm(pu[::step] + sl[1].start, pv[::step] + sl[0].start, z[::step],
                               fx, fy, cx, cy)
    return plane_rms_mm(points) < params.max_flat_rms_mm


def _band_pieces(comp: np.ndarray, dc: np.ndarray, limit_mm: float, n_comp: int,
                 max_pieces: int):
    """A blob's depth band and its pieces, nearest first; None when the band is empty.

    Parameters
    ----------
    comp : ndarray of shape (bh, bw), bool
        The blob, on its box.
    dc : ndarray of shape (bh, bw), float32, mm
        Depth on the box.
    limit_mm : float
        The band's far end, mm.
    n_comp : int
        Pixels of ``comp``.
    max_pieces : int
        At most this many pieces are returned.

    Returns
    -------
    (band, lab, z_min, order) or None
        ``band`` (bh, bw) bool, ``comp`` itself (the same object) when it is the whole blob;
        ``lab`` its 8-connected pieces (None for the whole blob, then piece 1 is ``comp``);
        ``z_min`` each piece's nearest depth, mm, by label; ``order`` the labels nearest first
        (ties: first in row-major order).
    """
    band = comp & (dc <= limit_mm)
    band8 = band.view(np.uint8)
    if cv2.countNonZero(band8) == n_comp:
        return comp, None, [0.0, cv2.minMaxLoc(dc, mask=band8)[0]], [1][:max_pieces]
    n, lab = cv2.connectedComponents(band8, connectivity=8)
    if n <= 1:
        return None
    z_min, order = _pieces_by_depth(lab, n, dc)
    return band, lab, z_min, order[:max_pieces]


def _touches_border(piece: np.ndarray, z32: np.ndarray, sl: tuple[slice, slice],
                    shape: tuple[int, int], f_mean: float, params: SegmentationParams) -> bool:
    """Whether a piece (on the box ``sl``, depths ``z32`` mm) runs along the image border
    for more than ``max_border_contact_mm``: a body or a table edge, not a hand."""
    contact = _border_contact(piece, sl, shape)
    contact_mm = contact * median_float(z32) / f_mean if contact else 0.0
    return contact_mm > params.max_border_contact_mm


def _hand_region_in_band(comp: np.ndarray, dc: np.ndarray, near: float,
                         sl: tuple[slice, slice], shape: tuple[int, int], fx: float, fy: float,
                         params: SegmentationParams, big: np.ndarray | None, cx: float,
                         cy: float):
    """The hand part of one blob (cropped to its box), or None when it is not hand-like.

    ``big`` (full working image, or None) marks the removed large structures; a piece mostly
    within ``fringe_px`` of them is their rim. A piece flatter than ``max_flat_rms_mm`` (the
    working image's principal point ``cx, cy``) is a flat surface. Returns ``(near_mm, sl, comp,
    band, hand, band_mm, touch)``: the band is tightened until the piece holding the blob's
    nearest pixels is at most ``max_hand_area_mm2``; ``touch`` is ``big`` grown by one pixel on
    the box ``sl`` (None without ``big``). The band is ``comp`` itself (the same object) when it
    is the whole blob. When no piece is hand-like but some were flat, returns the flat pieces
    (a bool mask on the box) instead of None.
    """
    band_mm = params.hand_depth_band_mm
    fringe = touch = flat = None
    f_mean = 0.5 * (fx + fy)
    n_comp = cv2.countNonZero(comp.view(np.uint8))
    for _ in range(params.band_tightening_steps + 1):
        pieces = _band_pieces(comp, dc, near + band_mm, n_comp, params.max_band_pieces)
        if pieces is None:
            return None
        band, lab, z_min, order = pieces
        too_big = False
        near_cut = near + 0.1 * band_mm
        for k in order:
            piece = comp if lab is None else lab == k
            z32 = dc[piece]
            z = z32.astype(np.float64)
            area = float(np.add.reduce(z * z)) / (fx * fy)
            if area < params.min_hand_area_mm2:
                continue
            if area > params.max_hand_area_mm2:
                too_big = too_big or bool(np.any(z <= near_cut))
                continue
            if _touches_border(piece, z32, sl, shape, f_mean, params):
                continue
            if big is not None:
                if fringe is None:
                    touch, fringe = _grown_crops(big, sl, params.fringe_px)
                if np.count_nonzero(piece & fringe) > params.max_fringe_fraction * z.size:
                    continue        # the rim left over from a removed structure (a torso's edge)
            if _is_flat(piece, z32, sl, fx, fy, cx, cy, params):
                flat = piece if flat is None else flat | piece
                continue
            return (float(z_min[k]), sl, comp, band, piece, band_mm + near - float(z_min[k]),
                    touch)
        if not too_big:
            break
        band_mm *= params.band_tightening
    return flat


def _hand_region(comp: np.ndarray, dc: np.ndarray, near: float, sl: tuple[slice, slice],
                 shape: tuple[int, int], fx: float, fy: float, params: SegmentationParams,
                 big: np.ndarray | None = None, cx: float = 0.0, cy: float = 0.0):
    """The hand part of one blob, as :func:`_hand_region_in_band` finds it; or None.

    A flat surface nearer than the hand (a table top that dropouts cut off from the rest of the
    table, joined to the hand's blob) holds the depth band: its plane is fitted to the flat
    pieces, every pixel of the blob within ``flat_inlier_mm`` of that plane is cut off, and the
    rest's nearest sizeable piece is searched again (twice at most).
    """
    for _ in range(3):
        region = _hand_region_in_band(comp, dc, near, sl, shape, fx, fy, params, big, cx, cy)
        if not isinstance(region, np.ndarray):
            return region
        # The blob's pixels (box coordinates, row-major as ``dc[comp]``), the flat ones among them.
        bv, bu = _nonzero(comp)
        points = surface_points_mm(bu + sl[1].start, bv + sl[0].start, dc[comp], fx, fy, cx, cy)
        centroid, normal = fit_plane(points[:, region[bv, bu]])
        on_plane = np.abs(normal @ (points - centroid[:, None])) <= params.flat_inlier_mm
        comp = comp.copy()
        comp[bv[on_plane], bu[on_plane]] = False
        n, lab = cv2.connectedComponents(comp.view(np.uint8), connectivity=8)
        if n <= 1:
            return None
        _, order = _pieces_by_depth(lab, n, dc)
        for k in order:
            piece = lab == k
            z = dc[piece]
            area = float(np.add.reduce(z.astype(np.float64) ** 2)) / (fx * fy)
            if area >= params.min_hand_area_mm2:
                comp, near = piece, _near_end(z, params)
                break
        else:
            return None
    return None


def _pieces_by_depth(lab: np.ndarray, n: int, dc: np.ndarray) -> tuple[np.ndarray, list[int]]:
    """Nearest depth of each labelled piece and the pieces (labels >= 1) nearest first.

    Ties are broken by the row-major position of the nearest pixel, as a stable sort of the
    pixels by depth would.
    """
    z_min = np.zeros(n)
    if n <= 16:
        first = np.zeros(n, np.int64)
        w = lab.shape[1]
        for k in range(1, n):
            zk, _, loc, _ = cv2.minMaxLoc(dc, mask=(lab == k).view(np.uint8))
            z_min[k] = zk
            first[k] = loc[1] * w + loc[0]
        order = np.lexsort((first[1:], z_min[1:])) + 1
        return z_min, [int(i) for i in order]
    band = lab > 0
    lb, zb = lab[band], dc[band]
    by_depth = np.argsort(zb, kind='stable')
    labs, first = np.unique(lb[by_depth], return_index=True)
    z_min[labs] = zb[by_depth[first]]
    return z_min, [int(i) for i in labs[np.argsort(first)] if i > 0]


def _finger_area(region: np.ndarray, dc: np.ndarray, edge: np.ndarray, fx: float, fy: float,
                 params: SegmentationParams) -> float:
    """Area (mm^2) of the finger-like parts of a region (cropped, with its depths ``dc``).

    Thin pieces touching the image border (``edge``) do not count: an arm cut by the border
    looks thin there.
    """
    z_ref = float(median(dc[region]))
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
    disk = _DISKS[k] if k < len(_DISKS) else _disk(k)
    r8 = region.view(np.uint8)
    opened = cv2.morphologyEx(r8, cv2.MORPH_OPEN, disk)
    return cv2.subtract(r8, opened).view(bool)


def _finger_pieces(region: np.ndarray, z_ref: float, fx: float, fy: float,
                   params: SegmentationParams) -> np.ndarray:
    """Finger-like parts of a region: thin (opening) and each sizeable (not speckle)."""
    radius = params.finger_max_width_mm * 0.5 * (0.5 * (fx + fy) / z_ref)
    # On the region's box grown by more than the disk (clipped to the array, whose border keeps
    # its meaning): the opening and the pieces are the same there, and nothing outside.
    h, w = region.shape
    x0, y0, bw, bh = cv2.boundingRect(region.view(np.uint8))
    if bw == 0:
        return np.zeros_like(region)
    g = max(1, int(round(radius))) + 1
    ya, yb, xa, xb = max(0, y0 - g), min(h, y0 + bh + g), max(0, x0 - g), min(w, x0 + bw + g)
    cropped = (yb - ya) * (xb - xa) < 0.8 * h * w
    sub = np.ascontiguousarray(region[ya:yb, xa:xb]) if cropped else region
    thin = _thin_parts(sub, radius)
    mm2 = (z_ref * z_ref) / (fx * fy)
    nt, tlab = cv2.connectedComponents(thin.view(np.uint8), connectivity=8)
    if nt <= 1:
        return np.zeros_like(region)
    keep = np.bincount(tlab.ravel(), minlength=nt) * mm2 >= params.min_finger_piece_mm2
    keep[0] = False
    n_keep = int(np.count_nonzero(keep))
    if n_keep == 0:
        return np.zeros_like(region)
    if n_keep == nt - 1:
        out = thin
    elif n_keep == 1:
        out = tlab == int(np.flatnonzero(keep)[0])
    else:
        out = keep[tlab]
    if not cropped:
        return out
    full = np.zeros_like(region)
    full[ya:yb, xa:xb] = out
    return full


def _reanchor_on_fingers(comp, dc, band, hand, near, fx, fy, params, z_ref=None):
    """When the band holds a bare forearm and the fingers lie farther along the same blob.

    ``z_ref`` is the median depth of ``hand`` (computed when None). Returns ``(band, hand, near,
    far)`` around the fingers' depth, or None to keep the band.
    """
    if band is comp:
        # The band is the whole blob: nothing lies beyond it.
        return None
    ext = comp & (dc <= near + params.arm_depth_band_mm)
    n_beyond = np.count_nonzero(ext & ~band)
    if n_beyond == 0:
        return None
    if z_ref is None:
        z_ref = float(median(dc[hand]))
    mm2 = (z_ref * z_ref) / (fx * fy)
    if float(n_beyond) * mm2 < params.min_finger_area_mm2:
        # Too little beyond the band for the fingers there to move it (they are a part of it).
        return None
    thin = _finger_pieces(ext, z_ref, fx, fy, params)
    thin_in = float(np.count_nonzero(thin & hand)) * mm2
    outside = thin & ~band
    thin_out = float(np.count_nonzero(outside)) * mm2
    if thin_out < params.min_finger_area_mm2 or thin_out < params.reanchor_ratio * thin_in:
        return None
    z_f = float(median(dc[outside]))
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


def _exit_candidates(hand: np.ndarray, comp: np.ndarray, band: np.ndarray,
                     sl: tuple[slice, slice], shape: tuple[int, int], px_per_mm: float,
                     params: SegmentationParams, touch: np.ndarray | None = None):
    """Where the forearm can leave the hand region: the exits wide enough for it, or None.

    An exit is a hand pixel next to the blob's part beyond the depth band, at the image border,
    or (``touch``) next to a removed large structure, such as a table the arm lies on.
    :func:`_pick_exit` chooses the forearm's among them.

    Returns ``(cu, cv, width_px)``, float64 centroids (crop coordinates) and int pixel counts.
    """
    h, w = shape
    if band is comp:
        exits = np.zeros_like(hand)
    else:
        exits = cv2.dilate((comp & ~band).view(np.uint8), _KERNEL3).view(bool) & hand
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
    grown = cv2.dilate(exits.view(np.uint8), _SQUARES[2])
    ne, elab = cv2.connectedComponents(grown, connectivity=8)
    ev, eu = _nonzero(exits)
    el = elab[ev, eu]
    counts = np.bincount(el, minlength=ne)
    counts[0] = 0
    ok = np.flatnonzero(counts / px_per_mm >= params.forearm_min_width_mm)
    if ok.size == 0:
        return None
    cu = np.bincount(el, weights=eu, minlength=ne)[ok] / counts[ok]
    cv_ = np.bincount(el, weights=ev, minlength=ne)[ok] / counts[ok]
    return cu, cv_, counts[ok]


def _pick_exit(exits, fingers_uv: np.ndarray | None) -> np.ndarray:
    """The forearm's exit among :func:`_exit_candidates`: away from the fingers, else widest."""
    cu, cv_, width = exits
    if fingers_uv is None:
        g = int(np.argmax(width))
    else:
        # The forearm leaves on the side away from the fingers.
        g = int(np.argmax(np.hypot(cu - fingers_uv[0], cv_ - fingers_uv[1])))
    return np.array([cu[g], cv_[g]], np.float64)


def _elongated_end(uu: np.ndarray, vv: np.ndarray, zz: np.ndarray, px_per_mm: float,
                   params: SegmentationParams, fingers_uv: np.ndarray | None = None):
    """For a long blob without a visible exit, the end of its major axis holding the forearm."""
    cu, cv_ = mean(uu), mean(vv)
    du, dv = uu - cu, vv - cv_
    cov = np.array([[np.sum(du * du), np.sum(du * dv)], [np.sum(du * dv), np.sum(dv * dv)]])
    evals, evecs = np.linalg.eigh(cov)
    axis = evecs[:, 1]
    t = du * axis[0] + dv * axis[1]
    lo, hi = float(t.min()), float(t.max())
    if (hi - lo) / px_per_mm < params.elongated_min_mm:
        return None
    end_len = 0.2 * (hi - lo)
    z_lo = float(median(zz[t <= lo + end_len]))
    z_hi = float(median(zz[t >= hi - end_len]))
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


def _wrist_cut(hand: np.ndarray, exit_uv, px_per_mm: float, params: SegmentationParams,
               pixels: tuple[np.ndarray, np.ndarray] | None = None):
    """Palm centre, palm radius, forearm direction and the cut ``(palm_uv, r, fdir, t_cut)``.

    All in the (crop) pixel coordinates of ``hand``; ``fdir`` and ``t_cut`` are None without an
    exit. The hand is the part with ``(p - palm_uv) . fdir <= t_cut``. ``pixels`` is
    ``_nonzero(hand)`` when already known.
    """
    hand_u8 = hand.view(np.uint8)
    if exit_uv is None:
        palm_uv, r_px = palm_from_mask(hand_u8)
        return palm_uv, r_px, None, None
    vv, uu = _nonzero(hand) if pixels is None else pixels
    cen = np.array([mean(uu), mean(vv)])
    axis = exit_uv - cen
    norm = math.hypot(axis[0], axis[1])
    if norm < 1e-6:
        palm_uv, r_px = palm_from_mask(hand_u8)
        return palm_uv, r_px, None, None
    axis /= norm
    t = (exit_uv[0] - uu) * axis[0] + (exit_uv[1] - vv) * axis[1]
    keep = t >= float(t.max()) - params.palm_search_mm * px_per_mm
    if keep.all():
        distal = hand_u8
    else:
        distal = np.zeros_like(hand_u8)
        distal[vv[keep], uu[keep]] = 1
    palm_uv, r_px = palm_from_mask(distal)
    fdir = exit_uv - palm_uv
    fnorm = math.hypot(fdir[0], fdir[1])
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
        prof = np.convolve(np.concatenate((prof[:1], prof, prof[-1:])), _SMOOTH3, mode='valid')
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
    depth_mm : ndarray of shape (H, W), float32 (or integer) mm
    intrinsics : Intrinsics
    params : SegmentationParams

    Returns
    -------
    HandSegment
        The same segment with the grown mask (centre, box and palm fields unchanged).

    Raises
    ------
    ImageDecodeError
        When ``depth_mm`` is not a 2-D numeric array.
    """
    if not segment.found or params.regrow_reach_mm <= 0 or segment.palm_center_uv is None:
        return segment
    grown = segment.mask.copy()
    if not _regrow_into(grown, float(segment.depth_ref_mm), segment.palm_center_uv,
                        segment.wrist_uv, segment.forearm_dir_uv, _as_depth(depth_mm), intrinsics,
                        params):
        return segment
    return replace(segment, mask=grown)


def _regrow_into(grown: np.ndarray, z_ref: float, palm_uv: np.ndarray, wrist_uv, forearm_dir_uv,
                 depth_mm: np.ndarray, intrinsics: Intrinsics, params: SegmentationParams,
                 piece_box: tuple[int, int, int, int] | None = None) -> bool:
    """:func:`regrow_fingers` on the mask ``grown`` (float32 ``depth_mm``), in place.

    The disc and the wrist's half-plane are drawn (1/16 pixel precision), so pixels within
    about a pixel of their edges may differ from the exact geometric tests. Returns False
    where :func:`regrow_fingers` returns the segment unchanged. ``piece_box`` ``(x0, y0, x1,
    y1)``, when given, is the box of ``grown``'s pixels, which then form one 8-connected piece
    holding the pixel at ``palm_uv``.
    """
    reach_px = params.regrow_reach_mm * 0.5 * (intrinsics.fx + intrinsics.fy) / max(z_ref, 1.0)
    region = _regrow_region(grown, depth_mm, z_ref, palm_uv, reach_px, params)
    if region is None:
        return False
    band8, disc_box, (u0, v0, u1, v1) = region
    # The whole (connected) mask within the disc's box: it stays one piece there.
    whole = piece_box is not None and (disc_box[0] <= piece_box[0] and disc_box[1] <= piece_box[1]
                                       and piece_box[2] <= disc_box[2]
                                       and piece_box[3] <= disc_box[3])
    mask = grown[v0:v1, u0:u1]
    cu, cv = float(palm_uv[0]), float(palm_uv[1])
    keep = _hand_side_of_wrist(band8.shape, (cu - u0, cv - v0), reach_px, wrist_uv,
                               forearm_dir_uv, (u0, v0))
    mask8 = np.ascontiguousarray(mask).view(np.uint8)
    band8 = cv2.bitwise_or(cv2.bitwise_and(band8, keep), mask8)
    n_mask = None if whole else cv2.countNonZero(mask8)
    if n_mask is not None and (n_mask == 0 or cv2.countNonZero(band8) == n_mask):
        return True
    bridge = max(1, int(round(params.regrow_bridge_mm * intrinsics.fx / max(z_ref, 1.0))))
    seed = (int(round(cu)) - u0, int(round(cv)) - v0) if whole else cv2.minMaxLoc(mask8)[3]
    add8 = _joined_to_mask(band8, mask, mask8, bridge, seed, n_mask)
    mask |= cv2.bitwise_and(add8, band8).view(bool)
    return True


def _regrow_region(grown: np.ndarray, depth_mm: np.ndarray, z_ref: float, palm_uv: np.ndarray,
                   reach_px: float, params: SegmentationParams
                   ) -> tuple[np.ndarray, tuple[int, ...], tuple[int, ...]] | None:
    """The depth band of the regrowth and the box it is worked on.

    Parameters
    ----------
    grown : ndarray of shape (H, W), bool
        The hand mask.
    depth_mm : ndarray of shape (H, W), float32 mm
    z_ref : float
        The hand's reference depth, mm.
    palm_uv : ndarray of shape (2,)
        Palm centre, pixels.
    reach_px : float
        Radius of the regrowth disc, pixels.
    params : SegmentationParams

    Returns
    -------
    (band8, disc_box, box) or None
        ``disc_box`` ``(u0, v0, u1, v1)``: the disc's box, clipped to the image. ``box``, the
        same form: that box shrunk to the band's and the mask's pixels (nothing outside it can
        join). ``band8`` (v1 - v0, u1 - u0) of ``box``, uint8 0/255: the pixels within
        ``regrow_near_mm`` / ``regrow_far_mm`` of ``z_ref`` (NaN out; bounds rounded to float32
        as numpy compares them). None when either box is empty.
    """
    h, w = depth_mm.shape
    cu, cv = float(palm_uv[0]), float(palm_uv[1])
    u0, u1 = max(0, int(cu - reach_px)), min(w, int(cu + reach_px) + 1)
    v0, v1 = max(0, int(cv - reach_px)), min(h, int(cv + reach_px) + 1)
    if u1 <= u0 or v1 <= v0:
        return None
    band8 = cv2.inRange(depth_mm[v0:v1, u0:u1], float(np.float32(z_ref - params.regrow_near_mm)),
                        float(np.float32(z_ref + params.regrow_far_mm)))
    bx, by, bw, bh = cv2.boundingRect(
        cv2.bitwise_or(band8, grown[v0:v1, u0:u1].view(np.uint8)))
    if bw == 0 or bh == 0:
        return None
    return (band8[by:by + bh, bx:bx + bw], (u0, v0, u1, v1),
            (u0 + bx, v0 + by, u0 + bx + bw, v0 + by + bh))


def _hand_side_of_wrist(shape: tuple[int, int], palm_uv: tuple[float, float], reach_px: float,
                        wrist_uv, forearm_dir_uv, origin: tuple[int, int]) -> np.ndarray:
    """The regrowth's allowed pixels: the disc around the palm, minus the forearm's side.

    Drawn at 1/16 pixel precision.

    Parameters
    ----------
    shape : (h, w)
        The box, pixels.
    palm_uv : (u, v)
        Palm centre in box coordinates, pixels.
    reach_px : float
        The disc's radius, pixels.
    wrist_uv, forearm_dir_uv : ndarray of shape (2,) or None
        Wrist point (image coordinates) and unit forearm direction; no half-plane when None.
    origin : (u0, v0)
        The box's corner in the image, pixels.

    Returns
    -------
    ndarray of shape ``shape``, uint8, 0 or 1
    """
    bh, bw = shape
    keep = np.zeros((bh, bw), np.uint8)
    cv2.circle(keep, (int(round(palm_uv[0] * 16)), int(round(palm_uv[1] * 16))),
               int(reach_px * 16), 1, -1, cv2.LINE_8, 4)
    if forearm_dir_uv is not None and wrist_uv is not None:
        fu_, fv_ = float(forearm_dir_uv[0]), float(forearm_dir_uv[1])
        wu, wv = float(wrist_uv[0]) - origin[0], float(wrist_uv[1]) - origin[1]
        big_l = 2.0 * (bw + bh + abs(wu) + abs(wv))
        # The forearm side: the wrist line's two far ends, pushed along the forearm.
        q = np.array([[wu - fv_ * big_l, wv + fu_ * big_l], [wu + fv_ * big_l, wv - fu_ * big_l],
                      [wu + fv_ * big_l + fu_ * big_l, wv - fu_ * big_l + fv_ * big_l],
                      [wu - fv_ * big_l + fu_ * big_l, wv + fu_ * big_l + fv_ * big_l]])
        cv2.fillConvexPoly(keep, np.round(q * 16).astype(np.int32), 0, cv2.LINE_8, 4)
    return keep


def _joined_to_mask(band8: np.ndarray, mask: np.ndarray, mask8: np.ndarray, bridge: int,
                    seed: tuple[int, int], n_mask: int | None) -> np.ndarray:
    """The pixels of ``band8`` joined to the mask across dropout seams up to ``bridge`` wide.

    The dilated squares of two pixels meet inside the two pixels' bounding box, so working on
    the box of ``band8`` does not change which pixels join.

    Parameters
    ----------
    band8 : ndarray of shape (h, w), uint8, 0 or nonzero
        The candidate pixels (mask included).
    mask, mask8 : ndarray of shape (h, w), bool and its uint8 view
        The hand mask in the box.
    bridge : int
        Half-width of the dilation's square, pixels.
    seed : (u, v)
        A pixel of the mask, box coordinates.
    n_mask : int or None
        The mask's pixel count when it may lie in several parts of the dilated band (then every
        part holding a mask pixel joins, not only the seed's); None when it is one piece.

    Returns
    -------
    ndarray of shape (h, w), uint8, 0 or nonzero
        The joined parts of the dilated band (to be intersected with ``band8``).
    """
    joined = cv2.dilate(band8, _square(bridge))
    # The part of ``joined`` at the seed; when it holds the whole mask (the mask is one blob,
    # so nearly always), it is the only part that joins.
    cv2.floodFill(joined, None, seed, 2, 0, 0, 8)
    add8 = cv2.compare(joined, 2, cv2.CMP_EQ)
    if n_mask is not None and cv2.countNonZero(cv2.bitwise_and(add8, mask8)) < n_mask:
        n, labels = cv2.connectedComponents(cv2.compare(joined, 0, cv2.CMP_GT), connectivity=8)
        keep = np.zeros(n, bool)
        keep[labels[mask]] = True
        keep[0] = False
        add8 = keep[labels].view(np.uint8)
    return add8


def working_step(width: int, focal_px: float, work_width: int, min_work_focal_px: float) -> int:
    """The subsampling step of the blob search: as coarse as the two floors allow.

    The largest integer step (at least 1) with ``width // step >= work_width`` and
    ``focal_px / step >= min_work_focal_px`` (``work_width`` below 1 counts as 1). Examples (the
    tracker first decimates wider images to at most 400 columns): 320 columns at f = 192.6 or
    241.4 px (640x480 RealSense, MSRA15): step 2; 283 columns at f = 140 (848x480): step 1,
    where rounding ``W / work_width`` gave 2; 320 columns at f = 160 (1280x720, 960x540): step 1.
    At the coarser steps the blob search lost the hand in some frames: it found no hand-sized
    blob, or it took the forearm's far end or a part of the scene for the hand (README, "Camera
    resolution").

    Parameters
    ----------
    width : int
        Image columns.
    focal_px : float
        Focal length of the image, pixels (the mean of fx and fy).
    work_width : int
    min_work_focal_px : float

    Returns
    -------
    int
    """
    by_width = int(width) // max(int(work_width), 1)
    by_focal = int(float(focal_px) // max(float(min_work_focal_px), 1e-9))
    return max(1, min(by_width, by_focal))


class _WorkingImage(NamedTuple):
    """The image of the blob search and its camera (:func:`_working_image`).

    Attributes
    ----------
    depth : ndarray of shape (h, w), float32, mm
        Every ``step``-th pixel of every ``step``-th row of the full-resolution depth,
        C-contiguous: working-image pixel ``(u, v)`` is full-resolution pixel
        ``(step u, step v)``.
    step : int
        The subsampling step (:func:`working_step`).
    fx, fy, cx, cy : float
        The full-resolution intrinsics divided by ``step``: working-image pixels.
    """

    depth: np.ndarray
    step: int
    fx: float
    fy: float
    cx: float
    cy: float


def _working_image(d_full: np.ndarray, intrinsics: Intrinsics,
                   params: SegmentationParams) -> _WorkingImage:
    """The image of the blob search: the depth subsampled by :func:`working_step`.

    Parameters
    ----------
    d_full : ndarray of shape (H, W), float32, mm
        Depth at full resolution.
    intrinsics : Intrinsics
        Camera of ``d_full`` (full-resolution pixels).
    params : SegmentationParams
        Its ``work_width`` and ``min_work_focal_px``.

    Returns
    -------
    _WorkingImage
        ``(depth, step, fx, fy, cx, cy)``; ``depth`` is ``d_full[::step, ::step]``, a copy
        (``d_full`` itself when ``step`` is 1; it is only read).
    """
    focal = 0.5 * (float(intrinsics.fx) + float(intrinsics.fy))
    step = working_step(d_full.shape[1], focal, params.work_width, params.min_work_focal_px)
    d = np.ascontiguousarray(d_full[::step, ::step])
    return _WorkingImage(d, step, float(intrinsics.fx) / step, float(intrinsics.fy) / step,
                         float(intrinsics.cx) / step, float(intrinsics.cy) / step)


def _foreground(d: np.ndarray, params: SegmentationParams
                ) -> tuple[np.ndarray, np.ndarray] | None:
    """Steps 1 and 2 of the module doc on the working image ``d`` (h, w) float32 mm.

    Returns ``(dbig, fg)``: the depth with one-pixel dropouts filled and ``_BIG_DEPTH`` where
    invalid (h, w) float32 mm, and the foreground (h, w) bool (valid, not on the far side of a
    depth step); None when no pixel is in the depth range.
    """
    # cv2.inRange is False for NaN; the bounds rounded to float32 as numpy would compare them.
    lo32, hi32 = float(np.float32(params.min_depth_mm)), float(np.float32(params.max_depth_mm))
    valid8 = cv2.inRange(d, lo32, hi32)
    if cv2.countNonZero(valid8) == 0:
        return None
    dbig = np.full(d.shape, _BIG_DEPTH, np.float32)
    cv2.copyTo(d, valid8, dbig)
    for _ in range(params.fill_holes_px):
        # Sensor dropouts inside the hand would break it into pieces: fill them with the nearest
        # valid neighbour (the outline grows by as many pixels, trimmed at full resolution). The
        # 3x3 minimum includes the pixel itself.
        dbig = cv2.erode(dbig, _KERNEL3)
    valid = dbig < _BIG_DEPTH
    dmin = cv2.erode(dbig, _KERNEL3)
    return dbig, valid & ((dbig - dmin) <= params.depth_edge_mm)


def _candidate_blobs(fg: np.ndarray, dbig: np.ndarray, fx: float, fy: float, z_max: float,
                     params: SegmentationParams):
    """Step 4's blobs: the connected pieces of the foreground, their metric areas, the candidates.

    Parameters
    ----------
    fg : ndarray of shape (h, w), bool
        Foreground of the working image, the large structures removed.
    dbig : ndarray of shape (h, w), float32, mm
        Depth of the working image (any value outside ``fg``).
    fx, fy : float
        Focal lengths, working-image pixels.
    z_max : float
        An upper bound on the depths of ``fg``, mm.
    params : SegmentationParams

    Returns
    -------
    (labels, on, area_mm2, crops), or None when ``fg`` is empty
        ``labels`` (h, w) int32: the 8-connected blobs, 0 the background. ``on`` (N,) intp: the
        flat (row-major) indices of the pixels of ``fg``, in that order. ``area_mm2`` (n,)
        float64: each label's area, mm^2 (0 for the background). ``crops``: the candidates, the
        input of :func:`_best_hand_region`, a ``(near_mm, sel, label)`` per blob of at least
        ``min_hand_area_mm2`` and ``min_hand_pixels``, largest first, at most
        ``max_candidates`` (``sel`` (N,) bool picks the blob's pixels from ``on``); empty when
        there is none.
    """
    n, labels = cv2.connectedComponents(fg.view(np.uint8), connectivity=8, ltype=cv2.CV_32S)
    if n <= 1:
        return None
    # Metric area of each blob: sum of z^2 / (fx fy) (label 0, the background, is ignored).
    # (Summed over the blob pixels only, in the same order: the same sums.)
    on = np.flatnonzero(fg)
    z_on = dbig.ravel()[on]
    lab_on = labels.ravel()[on]
    area_mm2 = np.bincount(lab_on, weights=z_on * z_on, minlength=n) / (fx * fy)
    area_mm2[0] = 0.0
    cands = np.flatnonzero(area_mm2 >= params.min_hand_area_mm2)
    if params.min_hand_area_mm2 * fx * fy < params.min_hand_pixels * z_max * z_max:
        # Only then can a blob of the least area have too few pixels (a pixel covers at most
        # z_max^2 / (fx fy) mm^2): tiny images or focal lengths.
        cands = cands[np.bincount(lab_on, minlength=n)[cands] >= params.min_hand_pixels]
    cands = cands[np.argsort(-area_mm2[cands])][:params.max_candidates]
    crops = []
    for lab in cands:
        sel = lab_on == lab
        crops.append((_near_end(z_on[sel], params), sel, lab))
    return labels, on, area_mm2, crops


def _best_hand_region(crops: list, on: np.ndarray, labels: np.ndarray, dbig: np.ndarray,
                      big: np.ndarray | None, fx: float, fy: float, cx: float, cy: float,
                      params: SegmentationParams):
    """Step 4's choice among the candidate blobs: :func:`_hand_region`'s result, or None.

    ``crops`` holds ``(near_mm, sel, label)`` per candidate blob (``sel`` picks its pixels from
    ``on``, the flat indices of the foreground of ``labels``, (h, w) int32). Nearest first; the
    first hand-like region wins unless one a little behind it has far more fingers (the nearest
    is a bare arm hanging beside the body, a ball).
    """
    h, w = labels.shape
    crops = sorted(crops, key=lambda c: c[0])
    found = []
    for near, sel, lab in crops:
        if found and near > found[0][0] + params.prefer_fingers_mm:
            break
        # The blob's box from its pixels (row-major: the first and the last give its rows).
        at = on[sel]
        xs = at % w
        sl = (slice(int(at[0]) // w, int(at[-1]) // w + 1),
              slice(int(xs.min()), int(xs.max()) + 1))
        comp = labels[sl] == lab
        r = _hand_region(comp, dbig[sl], near, sl, (h, w), fx, fy, params, big, cx, cy)
        if r is not None:
            found.append(r)
    best = found[0] if found else None
    if len(found) > 1:
        edge = np.ones((h, w), bool)
        edge[2:-2, 2:-2] = False
        fa = [_finger_area(r[4], dbig[r[1]], edge[r[1]], fx, fy, params) for r in found]
        k = int(np.argmax(fa))
        if fa[k] >= params.prefer_min_finger_mm2 and fa[k] >= params.prefer_fingers_ratio * fa[0]:
            best = found[k]
    return best


def _reanchored_hand(comp: np.ndarray, dc: np.ndarray, band: np.ndarray, hand: np.ndarray,
                     near: float, far_mm: float, sl: tuple[slice, slice], fx: float, fy: float,
                     cx: float, cy: float, params: SegmentationParams):
    """The hand region after :func:`_reanchor_on_fingers`, unless its fingers are a flat surface.

    Parameters
    ----------
    comp, band, hand : ndarray of shape (bh, bw), bool
        The blob, its depth band and the hand region chosen in the band (``band`` may be
        ``comp`` itself), on the blob's box ``sl`` (crop coordinates).
    dc : ndarray of shape (bh, bw), float32, mm
        Depth of the working image on that box.
    near, far_mm : float
        The band's near and far limits, mm.
    sl : tuple of slice
        The blob's box (rows, columns), working-image pixels.
    fx, fy, cx, cy : float
        Intrinsics of the working image, pixels.
    params : SegmentationParams

    Returns
    -------
    (band, hand, near, far_mm, zz, z_ref)
        The moved band and hand region (crop coordinates) and the band's limits (mm), or the
        given ones (the same objects) when the band stays; ``zz`` (n,) float32: the depths of
        the hand region's pixels in row-major order, mm; ``z_ref``: their median, mm.
    """
    zz = dc[hand]
    z_ref = float(median(zz))
    moved = _reanchor_on_fingers(comp, dc, band, hand, near, fx, fy, params, z_ref)
    if moved is None or _is_flat(moved[1], dc[moved[1]], sl, fx, fy, cx, cy, params):
        # (When flat: the "fingers" beyond the band were the speckle of a flat surface, such
        # as a table's edge.)
        return band, hand, near, far_mm, zz, z_ref
    band, hand, near, far_mm = moved
    zz = dc[hand]
    return band, hand, near, far_mm, zz, float(median(zz))


def _fingers_uv(hand: np.ndarray, z_ref: float, fx: float, fy: float,
                params: SegmentationParams) -> np.ndarray | None:
    """Centroid of the hand region's fingers, when it has at least ``min_finger_area_mm2``.

    Parameters
    ----------
    hand : ndarray of shape (bh, bw), bool
        The hand region, on the blob's box (crop coordinates).
    z_ref : float
        Median depth of the hand region, mm.
    fx, fy : float
        Focal lengths, working-image pixels.
    params : SegmentationParams

    Returns
    -------
    ndarray of shape (2,), float64, or None
        ``(u, v)`` of the finger pixels (:func:`_finger_pieces`), crop coordinates; None when
        their area is too small.
    """
    fing = _finger_pieces(hand, z_ref, fx, fy, params)
    fv, fu = _nonzero(fing)
    if fu.size * (z_ref * z_ref) / (fx * fy) >= params.min_finger_area_mm2:
        return np.array([mean(fu), mean(fv)])
    return None


def _forearm_exit(hand: np.ndarray, comp: np.ndarray, band: np.ndarray, touch: np.ndarray | None,
                  sl: tuple[slice, slice], shape: tuple[int, int],
                  pixels: tuple[np.ndarray, np.ndarray], zz: np.ndarray, z_ref: float,
                  px_per_mm: float, fx: float, fy: float,
                  params: SegmentationParams) -> np.ndarray | None:
    """Step 5's forearm exit: where the forearm leaves the hand region, or None.

    Parameters
    ----------
    hand, comp, band : ndarray of shape (bh, bw), bool
        The hand region, its blob and depth band (``band`` may be ``comp`` itself), on the
        blob's box ``sl`` (crop coordinates).
    touch : ndarray of shape (bh, bw), bool, or None
        The removed large structures grown by a pixel, on the same box.
    sl : tuple of slice
        The blob's box (rows, columns), working-image pixels.
    shape : tuple of int
        ``(h, w)`` of the working image.
    pixels : tuple of ndarray
        ``(vv, uu)``, :func:`_nonzero` of ``hand`` (crop coordinates).
    zz : ndarray of shape (n,), float32
        Depths of those pixels, mm.
    z_ref : float
        Their median, mm.
    px_per_mm : float
        Working-image pixels per mm at ``z_ref``.
    fx, fy : float
        Focal lengths, working-image pixels.
    params : SegmentationParams

    Returns
    -------
    ndarray of shape (2,), float64, or None
        ``(u, v)`` of the exit, crop coordinates: the only wide exit; else the one farthest from
        the fingers (the widest without fingers); else, without a visible exit, the forearm's
        end of a long region (:func:`_elongated_end`, None when it is not long).
    """
    exits = _exit_candidates(hand, comp, band, sl, shape, px_per_mm, params, touch)
    if exits is not None and exits[0].size == 1:
        # One exit: the fingers do not change the choice (they are not looked for).
        return np.array([exits[0][0], exits[1][0]], np.float64)
    fingers_uv = _fingers_uv(hand, z_ref, fx, fy, params)
    if exits is not None:
        return _pick_exit(exits, fingers_uv)
    vv, uu = pixels
    return _elongated_end(uu, vv, zz, px_per_mm, params, fingers_uv)


def _upsample(img: np.ndarray, step: int) -> np.ndarray:
    """Each pixel repeated ``step`` times along both axes (nearest-neighbour upsampling)."""
    h, w = img.shape
    if step in (2, 4, 8):
        # Exact for power-of-two factors (the source index is dst * 2^-k, no rounding).
        return cv2.resize(img, (w * step, h * step), interpolation=cv2.INTER_NEAREST)
    return np.broadcast_to(img[:, None, :, None], (h, step, w, step)).reshape(h * step, w * step)


def _full_res_region(hand: np.ndarray, sl: tuple[slice, slice], step: int,
                     full_shape: tuple[int, int]) -> tuple[tuple[int, int, int, int], np.ndarray]:
    """The box refined at full resolution, and the grown hand region upsampled onto it.

    The box is that of the blob grown by a working pixel, cut down to that of the grown hand
    region and its 3x3 neighbours (which the depth-step test sees; the same result as on the
    blob's box).

    Parameters
    ----------
    hand : ndarray of shape (bh, bw), bool
        The hand region, on the blob's box ``sl`` (crop coordinates).
    sl : tuple of slice
        The blob's box (rows, columns), working-image pixels.
    step : int
        Subsampling step of the working image.
    full_shape : tuple of int
        ``(H, W)`` of the full-resolution image.

    Returns
    -------
    box : tuple of int
        ``(gx0, gy0, gx1, gy1)``, full-resolution pixels, x1 and y1 exclusive.
    pad : ndarray of shape (gy1 - gy0, gx1 - gx0), uint8, 0 or 1
        The hand region (grown by a working pixel when ``step > 1``), each working pixel
        covering its ``step x step`` full-resolution pixels, in box coordinates.
    """
    hf, wf = full_shape
    y0, x0 = sl[0].start, sl[1].start
    hx, hy, hbw, hbh = cv2.boundingRect(hand.view(np.uint8))
    X0, Y0 = x0 + hx, y0 + hy
    gx0 = max(0, (x0 - 1) * step, (X0 - 1) * step - 1)
    gy0 = max(0, (y0 - 1) * step, (Y0 - 1) * step - 1)
    gx1 = min(wf, (sl[1].stop + 1) * step, (X0 + hbw + 1) * step + 1)
    gy1 = min(hf, (sl[0].stop + 1) * step, (Y0 + hbh + 1) * step + 1)
    pad_lr = np.zeros(((gy1 - gy0 + step - 1) // step + 2, (gx1 - gx0 + step - 1) // step + 2),
                      np.uint8)
    py0, px0 = Y0 - gy0 // step, X0 - gx0 // step
    pad_lr[py0:py0 + hbh, px0:px0 + hbw] = hand[hy:hy + hbh, hx:hx + hbw].view(np.uint8)
    if step > 1:
        pad_lr = cv2.dilate(pad_lr, _KERNEL3)
        oy, ox = gy0 - (gy0 // step) * step, gx0 - (gx0 // step) * step
        pad = _upsample(pad_lr, step)[oy:oy + gy1 - gy0, ox:ox + gx1 - gx0]
    else:
        pad = pad_lr[:gy1 - gy0, :gx1 - gx0]
    return (gx0, gy0, gx1, gy1), pad


def _full_res_band(dcf: np.ndarray, pad: np.ndarray, near: float, far_mm: float, step: int,
                   params: SegmentationParams) -> np.ndarray:
    """The mask at full resolution: in the depth band, in ``pad``, not beyond a depth step.

    Parameters
    ----------
    dcf : ndarray of shape (bh, bw), float32, mm
        Full-resolution depth on the box of :func:`_full_res_region`.
    pad : ndarray of shape (bh, bw), uint8, 0 or 1
        The grown hand region on that box.
    near, far_mm : float
        The hand's depth band, mm (the near end is lowered by ``depth_edge_mm``).
    step : int
        Subsampling step of the working image (1: the working image's depth-step test holds).
    params : SegmentationParams

    Returns
    -------
    ndarray of shape (bh, bw), uint8, 0 or 1
        The mask, box coordinates.
    """
    # The band (0/255; NaN is out; bounds rounded to float32 as numpy compares them).
    lo_f = float(np.float32(max(params.min_depth_mm, near - params.depth_edge_mm)))
    inb8 = cv2.inRange(dcf, lo_f, float(np.float32(far_mm)))
    full8 = cv2.bitwise_and(inb8, pad)
    if step > 1:
        # Depth steps at full resolution (only where the grown hand region is: the 3x3 minimum
        # of a pixel in it sees its in-band neighbours, all of them within the padded box).
        dbf = np.full(dcf.shape, _BIG_DEPTH, np.float32)
        cv2.copyTo(dcf, inb8, dbf)
        step_ok = cv2.compare(cv2.subtract(dbf, cv2.erode(dbf, _KERNEL3)),
                              float(np.float32(params.depth_edge_mm)), cv2.CMP_LE)
        full8 = cv2.bitwise_and(full8, step_ok)
    return full8


def _cut_at_wrist(full8: np.ndarray, palm_uv: np.ndarray, fdir: np.ndarray | None,
                  t_cut: float | None, sl: tuple[slice, slice], step: int,
                  box: tuple[int, int, int, int]):
    """The wrist cut of :func:`_wrist_cut` applied to the full-resolution mask, in place.

    Parameters
    ----------
    full8 : ndarray of shape (bh, bw), uint8, 0 or 1
        The mask on the box ``box`` (box coordinates); the forearm side is set to 0.
    palm_uv : ndarray of shape (2,), float32
        Palm centre ``(u, v)``, crop coordinates of the blob's box ``sl`` (working-image pixels).
    fdir : ndarray of shape (2,), float64, or None
        Unit forearm direction (the same in working and full-resolution pixels); None without
        a forearm (no cut).
    t_cut : float or None
        The cut's distance from the palm centre along ``fdir``, working-image pixels.
    sl : tuple of slice
        The blob's box (rows, columns), working-image pixels.
    step : int
        Subsampling step of the working image.
    box : tuple of int
        ``(gx0, gy0, gx1, gy1)`` of ``full8``, full-resolution pixels.

    Returns
    -------
    (yy, xx, palm_g, wrist_g)
        ``yy, xx`` (m,) int32: the mask's pixels left by the cut, row-major, box coordinates;
        ``palm_g`` (2,) float64: the palm centre in box coordinates; ``wrist_g`` (2,) float64:
        the centre of the cut in box coordinates (None without a forearm).
    """
    full = full8.view(bool)
    # Geometry back to full-resolution pixel coordinates of the box.
    scale = float(step)
    palm_g = ((palm_uv + np.array([sl[1].start, sl[0].start], np.float64)) * scale
              - np.array([box[0], box[1]]))
    yy, xx = _nonzero(full)
    if fdir is None:
        return yy, xx, palm_g, None
    s_full = (xx - palm_g[0]) * fdir[0] + (yy - palm_g[1]) * fdir[1]
    t_cut_g = t_cut * scale
    cut = s_full > t_cut_g
    full[yy[cut], xx[cut]] = False
    slab = np.abs(s_full - t_cut_g) <= max(1.0, 0.5 * scale)
    if slab.any():
        wrist_g = np.array([mean(xx[slab]), mean(yy[slab])])
    else:
        wrist_g = palm_g + fdir * t_cut_g
    keep = ~cut
    return yy[keep], xx[keep], palm_g, wrist_g


def _one_piece(full8: np.ndarray, yy: np.ndarray, xx: np.ndarray, palm_g: np.ndarray,
               at_palm: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One connected piece of the mask: the one at the palm centre, else the largest.

    Parameters
    ----------
    full8 : ndarray of shape (bh, bw), uint8, 0 or 1
        The (cut) mask, box coordinates; not empty.
    yy, xx : ndarray of shape (m,), int32
        Its pixels, row-major, box coordinates.
    palm_g : ndarray of shape (2,), float64
        Palm centre ``(u, v)``, box coordinates.
    at_palm : bool
        Whether to take the piece at the palm centre (there is a forearm, so the cut may have
        split off pieces beside it).

    Returns
    -------
    (full, yy, xx)
        ``full`` (bh, bw) bool: the piece (a view of ``full8`` when that is one piece); ``yy,
        xx``: its pixels, row-major, box coordinates.
    """
    n, labels = cv2.connectedComponents(full8, connectivity=8)
    if n <= 2:
        return full8.view(bool), yy, xx
    lab = 0
    if at_palm:
        lab = int(labels[int(round(palm_g[1])), int(round(palm_g[0]))])
    if lab == 0:
        lab = 1 + int(np.argmax(np.bincount(labels.ravel(), minlength=n)[1:]))
    full = labels == lab
    yy, xx = _nonzero(full)
    return full, yy, xx


class _Candidates(NamedTuple):
    """The candidate blobs of the working image (:func:`_hand_candidates`).

    Attributes
    ----------
    dbig : ndarray of shape (h, w), float32, mm
        Depth of the working image, one-pixel dropouts filled, ``_BIG_DEPTH`` where invalid.
    big : ndarray of shape (h, w), bool, or None
        The removed structures wider than a palm (:func:`_drop_big_structures`); None when
        there were none.
    labels : ndarray of shape (h, w), int32
        The 8-connected blobs of the foreground, 0 the background.
    on : ndarray of shape (N,), intp
        Flat (row-major) indices of the foreground pixels.
    crops : list
        ``(near_mm, sel, label)`` per candidate blob (:func:`_candidate_blobs`); not empty.
    """

    dbig: np.ndarray
    big: np.ndarray | None
    labels: np.ndarray
    on: np.ndarray
    crops: list


def _hand_candidates(work: _WorkingImage, params: SegmentationParams
                     ) -> tuple[_Candidates | None, str]:
    """Steps 1-3 of the module doc and step 4's candidate blobs, on the working image.

    Parameters
    ----------
    work : _WorkingImage
    params : SegmentationParams

    Returns
    -------
    (_Candidates, '') or (None, reason)
        The reason says why no blob can be the hand (no depth in range, only wide structures,
        none large enough).
    """
    foreground = _foreground(work.depth, params)
    if foreground is None:
        return None, 'no valid depth in range'
    dbig, fg = foreground
    hi32 = float(np.float32(params.max_depth_mm))
    # (The depths of ``fg`` are at most ``hi32``.)
    fg, big = _drop_big_structures(fg, dbig, 0.5 * (work.fx + work.fy), params, hi32)
    blobs = _candidate_blobs(fg, dbig, work.fx, work.fy, hi32, params)
    if blobs is None:
        return None, ('only structures wider than a palm in range (a wall, a torso, a table)'
                      if big is not None else 'no valid depth in range')
    labels, on, area_mm2, crops = blobs
    if not crops:
        return None, (f'no blob of at least {params.min_hand_area_mm2:.0f} mm^2 and '
                      f'{params.min_hand_pixels} pixels (largest {area_mm2.max():.0f} mm^2)')
    return _Candidates(dbig, big, labels, on, crops), ''


class _HandRegion(NamedTuple):
    """Step 4's hand region, in crop coordinates of its blob's box (:func:`_chosen_hand_region`).

    Attributes
    ----------
    sl : tuple of slice
        The blob's box (rows, columns), working-image pixels.
    comp, band, hand : ndarray of shape (bh, bw), bool
        The blob, its depth band (may be ``comp`` itself) and the hand region in the band.
    touch : ndarray of shape (bh, bw), bool, or None
        The removed large structures grown by a pixel, on the same box.
    near, far_mm : float
        The band's near and far limits, mm.
    zz : ndarray of shape (n,), float32, mm
        Depths of the hand region's pixels, row-major.
    z_ref : float
        Their median, mm.
    """

    sl: tuple[slice, slice]
    comp: np.ndarray
    band: np.ndarray
    hand: np.ndarray
    touch: np.ndarray | None
    near: float
    far_mm: float
    zz: np.ndarray
    z_ref: float


def _chosen_hand_region(candidates: _Candidates, work: _WorkingImage,
                        params: SegmentationParams) -> tuple[_HandRegion | None, str]:
    """Step 4's hand region among the candidate blobs, moved onto fingers farther along its blob.

    Parameters
    ----------
    candidates : _Candidates
    work : _WorkingImage
    params : SegmentationParams

    Returns
    -------
    (_HandRegion, '') or (None, reason)
        None when no candidate holds a hand-sized region.
    """
    dbig = candidates.dbig
    best = _best_hand_region(candidates.crops, candidates.on, candidates.labels, dbig,
                             candidates.big, work.fx, work.fy, work.cx, work.cy, params)
    if best is None:
        return None, (f'no hand-sized blob ({params.min_hand_area_mm2:.0f} to '
                      f'{params.max_hand_area_mm2:.0f} mm^2 within '
                      f'{params.hand_depth_band_mm:.0f} mm of its near end)')
    near, sl, comp, band, hand, band_mm, touch = best
    band, hand, near, far_mm, zz, z_ref = _reanchored_hand(
        comp, dbig[sl], band, hand, near, near + band_mm, sl, work.fx, work.fy, work.cx,
        work.cy, params)
    return _HandRegion(sl, comp, band, hand, touch, near, far_mm, zz, z_ref), ''


class _WristCut(NamedTuple):
    """Step 5's wrist cut on the working image (:func:`_working_wrist_cut`).

    Attributes
    ----------
    palm_uv : ndarray of shape (2,), float32
        Palm centre ``(u, v)``, crop coordinates of the blob's box (working-image pixels).
    fdir : ndarray of shape (2,), float64, or None
        Unit forearm direction; None without a forearm (no cut).
    t_cut : float or None
        The cut's distance from the palm centre along ``fdir``, working-image pixels.
    """

    palm_uv: np.ndarray
    fdir: np.ndarray | None
    t_cut: float | None


def _working_wrist_cut(region: _HandRegion, work: _WorkingImage,
                       params: SegmentationParams) -> _WristCut:
    """Step 5 on the working image: the forearm exit of the hand region and the wrist cut.

    Parameters
    ----------
    region : _HandRegion
    work : _WorkingImage
    params : SegmentationParams

    Returns
    -------
    _WristCut
    """
    px_per_mm = 0.5 * (work.fx + work.fy) / region.z_ref
    pixels = _nonzero(region.hand)
    exit_uv = _forearm_exit(region.hand, region.comp, region.band, region.touch, region.sl,
                            work.depth.shape, pixels, region.zz, region.z_ref, px_per_mm,
                            work.fx, work.fy, params)
    palm_uv, _, fdir, t_cut = _wrist_cut(region.hand, exit_uv, px_per_mm, params, pixels)
    return _WristCut(palm_uv, fdir, t_cut)


class _FullResHand(NamedTuple):
    """The hand mask refined at full resolution (:func:`_full_res_hand`).

    Attributes
    ----------
    full : ndarray of shape (bh, bw), bool
        The hand mask on the box ``box`` (box coordinates): one connected piece, cut at the
        wrist.
    yy, xx : ndarray of shape (m,), int32
        Its pixels, row-major, box coordinates.
    zf32, zf : ndarray of shape (m,), float32 and float64
        Their depths, mm.
    box : tuple of int
        ``(gx0, gy0, gx1, gy1)`` of ``full``, full-resolution pixels, x1 and y1 exclusive.
    wrist_g : ndarray of shape (2,), float64, or None
        Centre of the wrist cut, box coordinates; None without a forearm.
    """

    full: np.ndarray
    yy: np.ndarray
    xx: np.ndarray
    zf32: np.ndarray
    zf: np.ndarray
    box: tuple[int, int, int, int]
    wrist_g: np.ndarray | None


def _full_res_hand(region: _HandRegion, wrist: _WristCut, step: int, d_full: np.ndarray,
                   intrinsics: Intrinsics, params: SegmentationParams
                   ) -> tuple[_FullResHand | None, str]:
    """The hand region at full resolution: the band test, the depth steps, the cut, one piece.

    Parameters
    ----------
    region : _HandRegion
    wrist : _WristCut
    step : int
        Subsampling step of the working image.
    d_full : ndarray of shape (H, W), float32, mm
        The full-resolution depth.
    intrinsics : Intrinsics
        Its camera (full-resolution pixels).
    params : SegmentationParams

    Returns
    -------
    (_FullResHand, '') or (None, reason)
        None when the mask is empty, or smaller than ``min_cut_hand_area_mm2`` or
        ``min_hand_pixels`` after the cut.
    """
    box, pad = _full_res_region(region.hand, region.sl, step, d_full.shape)
    gx0, gy0, gx1, gy1 = box
    dcf = d_full[gy0:gy1, gx0:gx1]
    full8 = _full_res_band(dcf, pad, region.near, region.far_mm, step, params)
    yy, xx, palm_g, wrist_g = _cut_at_wrist(full8, wrist.palm_uv, wrist.fdir, wrist.t_cut,
                                            region.sl, step, box)
    if yy.size == 0:
        return None, 'the hand region is empty at full resolution'
    full, yy, xx = _one_piece(full8, yy, xx, palm_g, wrist.fdir is not None)
    # (``full`` holds exactly the pixels ``yy, xx``, in the same row-major order.)
    zf32 = dcf[full]
    zf = zf32.astype(np.float64)
    hand_area = float(np.add.reduce(zf * zf)) / (float(intrinsics.fx) * float(intrinsics.fy))
    if hand_area < params.min_cut_hand_area_mm2 or zf.size < params.min_hand_pixels:
        return None, (f'hand after the wrist cut is too small ({hand_area:.0f} mm^2, '
                      f'{zf.size} pixels)')
    return _FullResHand(full, yy, xx, zf32, zf, box, wrist_g), ''


def _found_segment(hand: _FullResHand, fdir: np.ndarray | None, d_full: np.ndarray,
                   intrinsics: Intrinsics, params: SegmentationParams) -> HandSegment:
    """The found segment of a full-resolution hand mask, its fingers regrown.

    Parameters
    ----------
    hand : _FullResHand
        The hand mask on its box, its pixels and their depths, and the centre of the wrist cut
        (:func:`_full_res_hand`).
    fdir : ndarray of shape (2,), float64, or None
        Unit forearm direction; None without a forearm.
    d_full : ndarray of shape (H, W), float32, mm
        The full-resolution depth.
    intrinsics : Intrinsics
        Its camera (full-resolution pixels).
    params : SegmentationParams

    Returns
    -------
    HandSegment
        Found, every field in full-resolution pixels (the mask (H, W)).
    """
    full, yy, xx, zf32, zf, box, wrist_g = hand
    gx0, gy0, gx1, gy1 = box
    fxf, fyf = float(intrinsics.fx), float(intrinsics.fy)
    gu, gv = xx + gx0, yy + gy0
    center_mm = np.array([mean((gu - intrinsics.cx) * zf) / fxf,
                          mean((gv - intrinsics.cy) * zf) / fyf, mean(zf)], np.float32)
    palm_uv_f, r_f = palm_from_mask(full)
    bx0, by0, bbw, bbh = cv2.boundingRect(full.view(np.uint8))
    bbox = (bx0 + gx0, by0 + gy0, bx0 + gx0 + bbw, by0 + gy0 + bbh)
    mask = np.zeros(d_full.shape, bool)
    mask[gy0:gy1, gx0:gx1] = full
    z_ref = median_float(zf32)
    goff = np.array([gx0, gy0], np.float32)
    palm_c = (palm_uv_f + goff).astype(np.float32)
    wrist_uv = None if wrist_g is None else (wrist_g + goff).astype(np.float32)
    fdir32 = None if fdir is None else fdir.astype(np.float32)
    if params.regrow_reach_mm > 0:
        # regrow_fingers, on the new mask in place.
        _regrow_into(mask, z_ref, palm_c, wrist_uv, fdir32, d_full, intrinsics, params, bbox)
    return HandSegment(
        found=True, reason='', mask=mask, center_mm=center_mm,
        center_uv=np.array([mean(gu), mean(gv)], np.float32), depth_ref_mm=z_ref,
        bbox=bbox, wrist_uv=wrist_uv, forearm_dir_uv=fdir32, palm_center_uv=palm_c,
        palm_radius_px=float(r_f), palm_radius_mm=float(r_f) * z_ref / (0.5 * (fxf + fyf)))


def segment_hand(depth_mm: np.ndarray, intrinsics: Intrinsics,
                 params: SegmentationParams = SegmentationParams()) -> HandSegment:
    """Find the hand in a depth frame and cut it at the wrist.

    The blob search runs on a copy subsampled by :func:`working_step`; the mask is then refined
    at full resolution.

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
    work = _working_image(d_full, intrinsics, params)
    candidates, reason = _hand_candidates(work, params)
    if candidates is None:
        return HandSegment.not_found(reason)
    region, reason = _chosen_hand_region(candidates, work, params)
    if region is None:
        return HandSegment.not_found(reason)
    wrist = _working_wrist_cut(region, work, params)
    hand, reason = _full_res_hand(region, wrist, work.step, d_full, intrinsics, params)
    if hand is None:
        return HandSegment.not_found(reason)
    return _found_segment(hand, wrist.fdir, d_full, intrinsics, params)
