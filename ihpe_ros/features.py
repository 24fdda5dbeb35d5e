# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Depth-difference features (Eq. 2 of the paper), per pixel and pose-indexed.

The feature of a reference point ``u`` with depth ``d`` and an offset pair ``(δ1, δ2)`` is::

    I(u + δ1 / d) - I(u + δ2 / d)

where ``I`` is the *feature image* (depth in mm on the hand mask, :data:`BACKGROUND_MM`
everywhere else, including reads outside the image). Offsets are in pixel·mm, so that a feature
probes the same place on the hand whatever its distance to the camera. Multiplying offsets given in
mm by the focal length (``focal_px``) makes them *metric*: the probe lands the same number of
millimetres away from the reference point on any camera (any resolution or focal length).

Two forms are provided:

* :func:`pixel_features` -- the reference is each given pixel (neighbour-pixel voting);
* :func:`pose_indexed_features` -- the reference is the current estimate of a joint (cascaded
  regression); offsets are given in mm in the hand's in-plane frame and rotated by the hand's
  in-plane angle, so that features are rotation-normalised; the second probe of a feature can be
  replaced by the reference depth itself, which lets the trees see how far the estimate lies in
  front of or behind the surface.
"""

from __future__ import annotations

import numpy as np

from ihpe_ros.camera import Intrinsics

__all__ = [
    'BACKGROUND_MM',
    'pixel_features',
    'pose_indexed_features',
    'prepare_feature_image',
    'random_offset_pairs',
    'random_pose_features',
    'read_feature_image',
]

#: Depth given to pixels off the hand mask and to reads outside the image, mm.
BACKGROUND_MM = 10000.0


def prepare_feature_image(depth_mm: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    """Build the image features read from: depth on the hand, background elsewhere.

    Parameters
    ----------
    depth_mm : ndarray of shape (H, W), uint16 or float
        Depth, mm; 0 (or non-finite) marks an invalid pixel.
    mask : ndarray of shape (H, W), bool, optional
        Hand pixels. Without a mask every valid pixel counts as hand.

    Returns
    -------
    ndarray of shape (H, W), float32
        Depth in mm where ``mask`` and the depth is valid, :data:`BACKGROUND_MM` elsewhere.
    """
    depth = np.asarray(depth_mm)
    if depth.ndim != 2:
        raise ValueError(f'expected a (H, W) depth image, got shape {depth.shape}')
    image = depth.astype(np.float32, copy=True)
    valid = np.isfinite(image) & (image > 0)
    if mask is not None:
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != depth.shape:
            raise ValueError(f'mask shape {mask.shape} differs from depth shape {depth.shape}')
        valid &= mask
    image[~valid] = BACKGROUND_MM
    return image


def random_offset_pairs(n: int, max_offset: float, rng: np.random.Generator,
                        p_zero: float = 0.0) -> np.ndarray:
    """Draw ``n`` random offset pairs, uniformly in a disc of radius ``max_offset``.

    Parameters
    ----------
    n : int
        Number of pairs.
    max_offset : float
        Largest offset length (pixel·mm, or mm for metric offsets).
    rng : numpy.random.Generator
    p_zero : float
        Probability that the second offset of a pair is zero (probe the reference point itself).

    Returns
    -------
    ndarray of shape (n, 2, 2), float32
        ``offsets[i, k] = (du, dv)`` of probe ``k`` of feature ``i``.
    """
    radius = max_offset * np.sqrt(rng.random((n, 2)))
    angle = rng.random((n, 2)) * (2.0 * np.pi)
    offsets = np.stack([radius * np.cos(angle), radius * np.sin(angle)], axis=-1)
    zero = rng.random(n) < p_zero
    offsets[zero, 1] = 0.0
    return offsets.astype(np.float32)


def read_feature_image(feature_image: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Read the feature image at (rounded) pixel positions, background outside the image.

    Parameters
    ----------
    feature_image : ndarray of shape (H, W), float32
    u, v : ndarray, float or int, same shape
        Pixel column and row.

    Returns
    -------
    ndarray, float32, same shape as ``u``
    """
    h, w = feature_image.shape
    ui = np.floor(np.asarray(u, dtype=np.float32) + 0.5)
    vi = np.floor(np.asarray(v, dtype=np.float32) + 0.5)
    inside = (ui >= 0) & (ui < w) & (vi >= 0) & (vi < h)
    flat = np.where(inside, vi * w + ui, 0).astype(np.intp)
    values = feature_image.reshape(-1)[flat]
    return np.where(inside, values, np.float32(BACKGROUND_MM)).astype(np.float32, copy=False)


def pixel_features(feature_image: np.ndarray, pixels_uv: np.ndarray, depth_at_pixels: np.ndarray,
                   offsets: np.ndarray, focal_px: float = 1.0) -> np.ndarray:
    """Depth-difference features with each given pixel as the reference (Eq. 2).

    Parameters
    ----------
    feature_image : ndarray of shape (H, W), float32
        From :func:`prepare_feature_image`.
    pixels_uv : ndarray of shape (N, 2), int
        Reference pixels (column, row).
    depth_at_pixels : ndarray of shape (N,), float
        Depth of each reference pixel, mm (positive).
    offsets : ndarray of shape (F, 2, 2), float
        Offset pairs, pixel·mm (or mm when ``focal_px`` is the focal length).
    focal_px : float
        Multiplier of the offsets: 1 for pixel·mm offsets (the paper's convention); the focal
        length in pixels for metric offsets in mm, which transfer between cameras.

    Returns
    -------
    ndarray of shape (N, F), float32
        ``I(u + δ1·f/d) - I(u + δ2·f/d)``, mm.
    """
    pixels = np.asarray(pixels_uv)
    depth = np.asarray(depth_at_pixels, dtype=np.float32)
    offsets = np.asarray(offsets, dtype=np.float32)
    if pixels.ndim != 2 or pixels.shape[1] != 2:
        raise ValueError(f'pixels_uv must have shape (N, 2), got {pixels.shape}')
    if depth.shape != (pixels.shape[0],):
        raise ValueError(f'depth_at_pixels must have shape ({pixels.shape[0]},), '
                         f'got {depth.shape}')
    if offsets.ndim != 3 or offsets.shape[1:] != (2, 2):
        raise ValueError(f'offsets must have shape (F, 2, 2), got {offsets.shape}')
    scale = (np.float32(focal_px) / np.maximum(depth, np.float32(1.0)))[:, None]  # (N, 1)
    u = pixels[:, 0].astype(np.float32)[:, None]
    v = pixels[:, 1].astype(np.float32)[:, None]
    first = read_feature_image(feature_image, u + offsets[None, :, 0, 0] * scale,
                               v + offsets[None, :, 0, 1] * scale)
    second = read_feature_image(feature_image, u + offsets[None, :, 1, 0] * scale,
                                v + offsets[None, :, 1, 1] * scale)
    return first - second


def random_pose_features(n: int, n_joints: int, max_offset_mm: float, rng: np.random.Generator,
                         p_reference_depth: float = 0.25) -> dict[str, np.ndarray]:
    """Draw a bank of pose-indexed features.

    Parameters
    ----------
    n : int
        Number of candidate features.
    n_joints : int
        Joints of the stage a feature can take as its reference.
    max_offset_mm : float
        Largest probe distance from the reference joint, mm (in the hand's in-plane frame).
    rng : numpy.random.Generator
    p_reference_depth : float
        Fraction of features whose second term is the reference joint's estimated depth instead
        of a second image read.

    Returns
    -------
    dict
        ``joint`` (n,) int16 reference joint index; ``offsets`` (n, 2, 2) float32 mm;
        ``use_ref_depth`` (n,) bool.
    """
    return {
        'joint': rng.integers(0, n_joints, n).astype(np.int16),
        'offsets': random_offset_pairs(n, max_offset_mm, rng, p_zero=0.15),
        'use_ref_depth': rng.random(n) < p_reference_depth,
    }


def pose_indexed_features(feature_image: np.ndarray, intrinsics: Intrinsics,
                          joints_mm: np.ndarray, angles: np.ndarray, joint: np.ndarray,
                          offsets: np.ndarray, use_ref_depth: np.ndarray,
                          sample_idx: np.ndarray | None = None) -> np.ndarray:
    """Pose-indexed, rotation-normalised depth-difference features of one image.

    Feature ``k`` of sample ``s`` probes at the current estimate of joint ``joint[k]`` plus its
    offsets (mm, rotated by the in-plane angle of sample ``s``) at that joint's depth, projected::

        I(p(s, k, 0)) - (z_ref if use_ref_depth[k] else I(p(s, k, 1)))

    Parameters
    ----------
    feature_image : ndarray of shape (H, W), float32
    intrinsics : Intrinsics
    joints_mm : ndarray of shape (S, J, 3), float
        Current joint estimates of each sample (perturbed initialisations of the same image), mm.
    angles : ndarray of shape (S,), float
        In-plane angle of each sample's hand frame, radians.
    joint : ndarray of shape (F,), int
        Reference joint of each feature, in ``range(J)``.
    offsets : ndarray of shape (F, 2, 2), float32
        Probe offsets, mm, hand in-plane frame.
    use_ref_depth : ndarray of shape (F,), bool
    sample_idx : ndarray of shape (F,), int, optional
        When given, compute one value per feature for sample ``sample_idx[k]`` (lazy evaluation:
        ``(sample, feature)`` pairs) instead of the full (S, F) matrix.

    Returns
    -------
    ndarray of shape (S, F) (or (F,) with ``sample_idx``), float32, mm
    """
    joints = np.asarray(joints_mm, dtype=np.float32)
    cos = np.cos(angles).astype(np.float32)
    sin = np.sin(angles).astype(np.float32)
    if sample_idx is None:
        ref = joints[:, joint, :]                        # (S, F, 3)
        c = cos[:, None, None]
        s = sin[:, None, None]
        off = offsets[None]                              # (1, F, 2, 2)
    else:
        ref = joints[sample_idx, joint, :]               # (F, 3)
        c = cos[sample_idx, None]
        s = sin[sample_idx, None]
        off = offsets
    z = np.maximum(ref[..., 2], np.float32(1.0))
    u0 = np.float32(intrinsics.fx) * ref[..., 0] / z + np.float32(intrinsics.cx)
    v0 = np.float32(intrinsics.fy) * ref[..., 1] / z + np.float32(intrinsics.cy)
    du = off[..., 0] * c - off[..., 1] * s               # rotated offsets, mm
    dv = off[..., 0] * s + off[..., 1] * c
    kx = (np.float32(intrinsics.fx) / z)[..., None]
    ky = (np.float32(intrinsics.fy) / z)[..., None]
    u = u0[..., None] + du * kx
    v = v0[..., None] + dv * ky
    reads = read_feature_image(feature_image, u, v)       # (..., F, 2)
    second = np.where(use_ref_depth, z, reads[..., 1])
    return (reads[..., 0] - second).astype(np.float32, copy=False)
