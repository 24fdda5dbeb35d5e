# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Depth rendering of tapered capsules ("round cones") and planes by analytic ray casting.

Every primitive is intersected only with the rays of the pixels inside its projected bounding
box; all (pixel, primitive) pairs are solved in one vectorised pass (the analytic ray/round-cone
intersection of I. Quilez), then z-buffered with ``np.minimum.at``. Depth is the optical-axis
distance ``z`` (what depth cameras report), in mm.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ihpe_ros.camera import Intrinsics

__all__ = ['RenderBuffers', 'pixel_rays', 'render_primitives', 'render_plane']


@dataclass
class RenderBuffers:
    """Output of the renderer.

    Attributes
    ----------
    depth : ndarray of shape (H, W), float64, mm
        Optical-axis depth; ``inf`` where nothing was hit.
    part : ndarray of shape (H, W), int8
        Part id of the visible surface (0 = nothing).
    cos_incidence : ndarray of shape (H, W), float32
        |cos| of the angle between the viewing ray and the surface normal (1 = facing).
    """

    depth: np.ndarray
    part: np.ndarray
    cos_incidence: np.ndarray


@lru_cache(maxsize=8)
def pixel_rays(intr: Intrinsics) -> np.ndarray:
    """Unit viewing rays of every pixel, shape (H*W, 3), float64 (read-only)."""
    u = (np.arange(intr.width) - intr.cx) / intr.fx
    v = (np.arange(intr.height) - intr.cy) / intr.fy
    uu, vv = np.meshgrid(u, v)
    rays = np.stack([uu.ravel(), vv.ravel(), np.ones(uu.size)], axis=1)
    rays /= np.linalg.norm(rays, axis=1, keepdims=True)
    rays.setflags(write=False)
    return rays


@lru_cache(maxsize=8)
def pixel_rays32(intr: Intrinsics) -> np.ndarray:
    """Unit viewing rays as three contiguous float32 planes, shape (3, H, W) (read-only)."""
    rays = np.ascontiguousarray(
        pixel_rays(intr).reshape(intr.height, intr.width, 3).transpose(2, 0, 1),
        dtype=np.float32)
    rays.setflags(write=False)
    return rays


def _bboxes(intr: Intrinsics, pa: np.ndarray, pb: np.ndarray, ra: np.ndarray,
            rb: np.ndarray) -> np.ndarray:
    """Pixel bounding boxes (N, 4) int ``u0, v0, u1, v1`` (exclusive ends) of the primitives."""
    r = np.maximum(ra, rb)[:, None]
    lo = np.minimum(pa, pb) - r
    hi = np.maximum(pa, pb) + r
    corners = np.stack([np.where(np.array([i & 1, i & 2, i & 4], bool), hi, lo)
                        for i in range(8)], axis=1)                       # (N, 8, 3)
    z = corners[..., 2]
    near = (z < 1.0).any(axis=1)
    zc = np.maximum(z, 1.0)
    u = intr.fx * corners[..., 0] / zc + intr.cx
    v = intr.fy * corners[..., 1] / zc + intr.cy
    box = np.stack([np.floor(u.min(1)), np.floor(v.min(1)), np.ceil(u.max(1)) + 1,
                    np.ceil(v.max(1)) + 1], axis=1)
    box[near] = [0, 0, intr.width, intr.height]
    box[:, [0, 2]] = np.clip(box[:, [0, 2]], 0, intr.width)
    box[:, [1, 3]] = np.clip(box[:, [1, 3]], 0, intr.height)
    box[(z < 1.0).all(axis=1)] = 0
    return box.astype(np.intp)


def _round_cone_slab(rx: np.ndarray, ry: np.ndarray, rz: np.ndarray, pa: np.ndarray,
                     pb: np.ndarray, ra: float, rb: float) -> tuple[np.ndarray, np.ndarray]:
    """Ray (from the origin) / round-cone intersection for a slab of rays and one primitive.

    Parameters
    ----------
    rx, ry, rz : ndarray of shape (h, w)
        Unit ray components.
    pa, pb : ndarray of shape (3,)
    ra, rb : float

    Returns
    -------
    t : ndarray of shape (h, w), distance along the ray (inf = miss)
    body : ndarray of shape (h, w), bool, hit on the conical part (else a cap)
    """
    ba = pb - pa
    rr = ra - rb
    m0 = float(ba @ ba)
    m1 = -float(ba @ pa)
    m5 = float(pa @ pa)
    m7 = float(pb @ pb)
    ba = ba.astype(rx.dtype)
    pa = pa.astype(rx.dtype)
    pb = pb.astype(rx.dtype)
    d2 = m0 - rr * rr
    k0 = d2 * m5 - m1 * m1 + m1 * rr * ra * 2.0 - m0 * ra * ra
    m2 = rx * ba[0] + ry * ba[1] + rz * ba[2]
    m3 = -(rx * pa[0] + ry * pa[1] + rz * pa[2])
    m6 = -(rx * pb[0] + ry * pb[1] + rz * pb[2])
    k2 = d2 - m2 * m2
    k1 = d2 * m3 + m2 * (rr * ra - m1)
    h = k1 * k1 - k0 * k2
    hit = h >= 0.0
    t = np.full(h.shape, np.inf, dtype=h.dtype)
    body = np.zeros(h.shape, dtype=bool)
    if not hit.any():
        return t, body
    with np.errstate(invalid='ignore', divide='ignore'):
        t_body = (-np.sqrt(np.where(hit, h, 0.0)) - k1) / k2
        y = (m1 - ra * rr) + t_body * m2
        body = hit & (y > 0.0) & (y < d2) & (k2 != 0)
        h1 = m3 * m3 - (m5 - ra * ra)
        h2 = m6 * m6 - (m7 - rb * rb)
        t1 = np.where(h1 > 0.0, -m3 - np.sqrt(np.maximum(h1, 0.0)), np.inf)
        t2 = np.where(h2 > 0.0, -m6 - np.sqrt(np.maximum(h2, 0.0)), np.inf)
        t = np.where(body, t_body, np.where(hit, np.minimum(t1, t2), np.inf))
    t[~(t > 0.0)] = np.inf
    return t, body


def _incidence(rd: np.ndarray, t: np.ndarray, body: np.ndarray, pa: np.ndarray,
               pb: np.ndarray, ra: np.ndarray, rb: np.ndarray) -> np.ndarray:
    """|cos| between rays and the surface normal at the hit points (per pair, per-pair prims)."""
    p = rd * t[:, None]
    ba = pb - pa
    rr = ra - rb
    d2 = np.einsum('ij,ij->i', ba, ba) - rr * rr
    y = np.einsum('ij,ij->i', ba, p - pa) - ra * rr
    n_body = d2[:, None] * (p - pa) - ba * y[:, None]
    ca = np.linalg.norm(p - pa, axis=1) - ra
    cb = np.linalg.norm(p - pb, axis=1) - rb
    centre = np.where((cb < ca)[:, None], pb, pa)
    n = np.where(body[:, None], n_body, p - centre)
    nn = np.maximum(np.linalg.norm(n, axis=1), 1e-12)
    return (np.abs(np.einsum('ij,ij->i', n, rd)) / nn).astype(np.float32)


def render_primitives(intr: Intrinsics, pa: np.ndarray, pb: np.ndarray, ra: np.ndarray,
                      rb: np.ndarray, part: np.ndarray,
                      buffers: RenderBuffers | None = None) -> RenderBuffers:
    """Render round cones into (new or given) depth/part/incidence buffers.

    Each primitive is intersected with the rays of its projected bounding box only and
    z-buffered into the buffers.

    Parameters
    ----------
    intr : Intrinsics
    pa, pb : ndarray of shape (N, 3), float64, mm, camera frame
        Cone end centres (a sphere when ``pa == pb`` and ``ra == rb``).
    ra, rb : ndarray of shape (N,), float64, mm
        Radii at ``pa`` and ``pb`` (``|ra - rb|`` must be smaller than the length).
    part : ndarray of shape (N,), int
        Part id written into ``buffers.part`` where the primitive is the nearest surface.
    buffers : RenderBuffers, optional
        Buffers to z-test against and update in place.

    Returns
    -------
    RenderBuffers
    """
    h, w = intr.height, intr.width
    if buffers is None:
        buffers = RenderBuffers(np.full((h, w), np.inf), np.zeros((h, w), np.int8),
                                np.zeros((h, w), np.float32))
    boxes = _bboxes(intr, pa, pb, ra, rb)
    rays = pixel_rays(intr).reshape(h, w, 3)
    # float32 rays: the ray/cone terms lose < 0.01 mm at hand distances, and halve the cost.
    rays32 = pixel_rays32(intr)
    rx, ry, rz = rays32[0], rays32[1], rays32[2]
    prim_buf = np.full((h, w), -1, dtype=np.intp)
    body_buf = np.zeros((h, w), dtype=bool)
    for i in range(len(pa)):
        u0, v0, u1, v1 = boxes[i]
        if u1 <= u0 or v1 <= v0:
            continue
        sl = (slice(v0, v1), slice(u0, u1))
        t, body = _round_cone_slab(rx[sl], ry[sl], rz[sl], pa[i], pb[i], float(ra[i]),
                                   float(rb[i]))
        z = (t * rz[sl]).astype(np.float64)
        sub = buffers.depth[sl]
        closer = z < sub
        sub[closer] = z[closer]
        prim_buf[sl][closer] = i
        body_buf[sl][closer] = body[closer]
    won = prim_buf >= 0
    if won.any():
        q = prim_buf[won]
        rd = rays[won]
        tw = buffers.depth[won] / rd[:, 2]
        buffers.part[won] = part[q]
        buffers.cos_incidence[won] = _incidence(rd, tw, body_buf[won], pa[q], pb[q], ra[q],
                                                rb[q])
    return buffers


def render_plane(intr: Intrinsics, buffers: RenderBuffers, normal: np.ndarray, offset_mm: float,
                 part: int, z_range: tuple[float, float] = (0.0, np.inf),
                 region: np.ndarray | None = None) -> RenderBuffers:
    """Z-buffer the plane ``normal . p = offset_mm`` into ``buffers`` (in place).

    Parameters
    ----------
    normal : ndarray of shape (3,), unit normal, camera frame
    offset_mm : float
    part : int
    z_range : (float, float)
        Only depths in this range are drawn (e.g. a table ending at its far edge), mm.
    region : ndarray of shape (H, W), bool, optional
        Only pixels where True are drawn.
    """
    rays = pixel_rays(intr)
    denom = rays @ normal
    with np.errstate(divide='ignore', invalid='ignore'):
        t = offset_mm / denom
    z = (t * rays[:, 2]).reshape(intr.height, intr.width)
    ok = np.isfinite(z) & (t.reshape(z.shape) > 0) & (z >= z_range[0]) & (z <= z_range[1])
    if region is not None:
        ok &= region
    ok &= z < buffers.depth
    buffers.depth[ok] = z[ok]
    buffers.part[ok] = part
    buffers.cos_incidence[ok] = np.abs(denom.reshape(z.shape)[ok]).astype(np.float32)
    return buffers
