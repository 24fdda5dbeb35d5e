# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Depth-sensor effects applied to a clean rendered depth image, each switchable.

* distance-dependent noise: Gaussian, ``sigma = a + b * (z / 1 m)^2`` mm, plus a low-frequency
  component (slightly wavy surfaces);
* missing pixels at silhouette edges (depth discontinuities), in clumps of 1-3 pixels;
* no depth beyond the camera's range (``max_range_mm``);
* missing pixels at grazing incidence (surface nearly parallel to the ray);
* flying pixels: just outside a silhouette, depths between the foreground and what is behind;
* random holes: small elliptic blobs of invalid pixels;
* 1 mm quantisation to uint16 (0 = invalid).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

__all__ = ['SensorModel', 'apply_sensor']

_FAR = 1.0e5


@dataclass(frozen=True)
class SensorModel:
    """Switches and strengths of the sensor effects (defaults: a structured-light/ToF camera).

    Attributes
    ----------
    noise : bool
    noise_a_mm, noise_b_mm : float
        ``sigma = a + b * (z / 1000)^2`` mm.
    lowfreq_mm : float
        Std of the low-frequency component, mm.
    edge_dropout : float
        Probability that a pixel on a depth discontinuity is invalid.
    grazing_dropout : bool
        Drop pixels whose |cos incidence| is below ``grazing_cos`` (more likely the smaller).
    grazing_cos : float
    flying_pixels : float
        Probability that a pixel just outside a silhouette gets an in-between depth.
    holes_per_frame : float
        Mean number of random holes.
    quantise : bool
        Round to 1 mm (always done when converting to uint16; False keeps sub-mm as float).
    max_range_mm : float
        Depth beyond this is invalid (0), mm.
    """

    noise: bool = True
    noise_a_mm: float = 0.6
    noise_b_mm: float = 2.2
    lowfreq_mm: float = 0.8
    edge_dropout: float = 0.45
    grazing_dropout: bool = True
    grazing_cos: float = 0.28
    flying_pixels: float = 0.25
    holes_per_frame: float = 1.5
    quantise: bool = True
    max_range_mm: float = 2500.0

    @classmethod
    def off(cls) -> SensorModel:
        """A perfect sensor (only the conversion to uint16 mm)."""
        return cls(noise=False, lowfreq_mm=0.0, edge_dropout=0.0, grazing_dropout=False,
                   flying_pixels=0.0, holes_per_frame=0.0, max_range_mm=float('inf'))


def _discontinuity(z: np.ndarray, jump_mm: float) -> np.ndarray:
    """Pixels with a 4-neighbour whose depth differs by more than ``jump_mm`` (inf = far)."""
    zf = np.where(np.isfinite(z), z, _FAR).astype(np.float32)
    hi = cv2.dilate(zf, np.ones((3, 3), np.uint8))
    lo = cv2.erode(zf, np.ones((3, 3), np.uint8))
    return ((hi - zf) > jump_mm) | ((zf - lo) > jump_mm)


def _add_flying_pixels(z: np.ndarray, valid: np.ndarray, edge: np.ndarray, rate: float,
                       rng: np.random.Generator) -> None:
    """Mixed pixels on depth steps, in place: a fraction ``rate`` of the edge pixels in front of
    a farther neighbour take a depth between the near surface and their own (or, where nothing
    was hit, 20-200 mm behind it) and become valid.

    ``z`` (H, W) float64 mm (``inf`` invalid), ``valid`` (H, W) bool, ``edge`` (H, W) bool.
    """
    zf = np.where(valid, z, _FAR).astype(np.float32)
    near = cv2.erode(zf, np.ones((3, 3), np.uint8))     # nearest neighbour surface
    cand = np.flatnonzero(edge & (near < zf - 12.0))
    cand = cand[rng.random(cand.size) < rate]
    zc = z.reshape(-1)[cand]
    nc = near.reshape(-1)[cand].astype(np.float64)
    behind = np.where(np.isfinite(zc), zc, nc + rng.uniform(20.0, 200.0, cand.size))
    z.reshape(-1)[cand] = nc + rng.uniform(0.1, 0.9, cand.size) * (behind - nc)
    valid.reshape(-1)[cand] = True


def _edge_dropout(valid: np.ndarray, edge: np.ndarray, rate: float,
                  rng: np.random.Generator) -> np.ndarray:
    """(H, W) bool: clumps of dropout on the depth steps (seeds on the discontinuities, half of
    ``rate`` of them, grown by one pixel into the edge band)."""
    h, w = valid.shape
    idx = np.flatnonzero(edge & valid)
    seeds = np.zeros((h, w), np.uint8)
    seeds.reshape(-1)[idx[rng.random(idx.size) < 0.5 * rate]] = 1
    band = cv2.dilate(edge.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    grown = cv2.dilate(seeds, np.ones((3, 3), np.uint8)).astype(bool)
    return valid & band & grown


def _grazing_dropout(valid: np.ndarray, cos_incidence: np.ndarray, grazing_cos: float,
                     rng: np.random.Generator) -> np.ndarray:
    """(H, W) bool: pixels lost to a grazing view, the more likely the flatter the angle."""
    drop = np.zeros(valid.shape, dtype=bool)
    c = cos_incidence.reshape(-1)
    idx = np.flatnonzero(valid.reshape(-1) & (c > 0) & (c < grazing_cos))
    p = np.clip((grazing_cos - c[idx]) / grazing_cos, 0.0, 1.0) ** 0.7
    drop.reshape(-1)[idx[rng.random(idx.size) < p]] = True
    return drop


def _holes(valid: np.ndarray, per_frame: float, rng: np.random.Generator) -> np.ndarray | None:
    """(H, W) bool: a Poisson number (mean ``per_frame``) of small elliptic holes centred on
    valid pixels; None when there is none."""
    h, w = valid.shape
    n = rng.poisson(per_frame)
    vidx = np.flatnonzero(valid)
    if not (n and vidx.size):
        return None
    hole = np.zeros((h, w), np.uint8)
    for k in vidx[rng.integers(0, vidx.size, size=n)]:
        axes = (int(rng.integers(1, 5)), int(rng.integers(1, 4)))
        cv2.ellipse(hole, (int(k % w), int(k // w)), axes, float(rng.uniform(0, 180)),
                    0.0, 360.0, 1, -1)
    return hole.astype(bool)


def _noisy(zk: np.ndarray, idx: np.ndarray, shape: tuple[int, int], model: SensorModel,
           rng: np.random.Generator) -> np.ndarray:
    """The kept depths ``zk`` (N,) mm, at the flat (row-major) indices ``idx``, with the
    depth-dependent noise and the low-frequency wobble added."""
    h, w = shape
    zm = zk / 1000.0
    zk = zk + rng.standard_normal(idx.size) * (model.noise_a_mm + model.noise_b_mm * zm * zm)
    if model.lowfreq_mm > 0:
        coarse = rng.standard_normal((max(2, h // 16), max(2, w // 16))).astype(np.float32)
        low = cv2.resize(coarse, (w, h), interpolation=cv2.INTER_CUBIC)
        zk = zk + low.reshape(-1)[idx] * model.lowfreq_mm
    return zk


def apply_sensor(depth: np.ndarray, cos_incidence: np.ndarray, model: SensorModel,
                 rng: np.random.Generator) -> np.ndarray:
    """Turn a clean depth image into a sensor-like one.

    The effects, in this order (each draws its random numbers only for the pixels it can
    touch): flying pixels, edge dropout, grazing dropout, holes, noise.

    Parameters
    ----------
    depth : ndarray of shape (H, W), float64, mm
        Clean depth, ``inf`` where nothing was hit.
    cos_incidence : ndarray of shape (H, W), float32
    model : SensorModel
    rng : numpy Generator

    Returns
    -------
    ndarray of shape (H, W), float64, mm
        Noisy depth, 0 where invalid (not yet quantised).
    """
    z = depth.copy()
    valid = np.isfinite(z) & (z <= model.max_range_mm)
    z[~valid] = np.inf
    drop = np.zeros(z.shape, dtype=bool)
    if model.edge_dropout > 0 or model.flying_pixels > 0:
        edge = _discontinuity(z, 12.0)
    if model.flying_pixels > 0:
        _add_flying_pixels(z, valid, edge, model.flying_pixels, rng)
    if model.edge_dropout > 0:
        drop |= _edge_dropout(valid, edge, model.edge_dropout, rng)
    if model.grazing_dropout:
        drop |= _grazing_dropout(valid, cos_incidence, model.grazing_cos, rng)
    if model.holes_per_frame > 0:
        holes = _holes(valid, model.holes_per_frame, rng)
        if holes is not None:
            drop |= holes
    out = np.zeros(z.shape)
    idx = np.flatnonzero(valid & ~drop)
    zk = z.reshape(-1)[idx]
    if model.noise and idx.size:
        zk = _noisy(zk, idx, z.shape, model, rng)
    out.reshape(-1)[idx] = zk
    return out


def to_uint16_mm(depth: np.ndarray, quantise: bool = True) -> np.ndarray:
    """Round a float depth (mm, 0 or inf = invalid) to uint16 mm (0 = invalid)."""
    z = np.where(np.isfinite(depth), depth, 0.0)
    z = np.rint(z) if quantise else np.floor(z)
    return np.clip(z, 0, 65535).astype(np.uint16)
