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
    'pad_feature_image',
    'pixel_features',
    'pose_indexed_features',
    'prepare_feature_image',
    'random_offset_pairs',
    'random_pose_features',
    'read_feature_image',
]

#: Depth given to pixels off the hand mask and to reads outside the image, mm.
BACKGROUND_MM = 10000.0


def prepare_feature_image(depth_mm: np.ndarray, mask: np.ndarray | None = None,
                          out: np.ndarray | None = None) -> np.ndarray:
    """Build the image features read from: depth on the hand, background elsewhere.

    Parameters
    ----------
    depth_mm : ndarray of shape (H, W), uint16 or float
        Depth, mm; 0 (or non-finite) marks an invalid pixel.
    mask : ndarray of shape (H, W), bool, optional
        Hand pixels. Without a mask every valid pixel counts as hand.
    out : ndarray of shape (H, W), float32, optional
        Written in place and returned instead of a new image: it gains the depth of the valid
        hand pixels and keeps its values elsewhere (:data:`BACKGROUND_MM` when it holds that).

    Returns
    -------
    ndarray of shape (H, W), float32
        Depth in mm where ``mask`` and the depth is valid, :data:`BACKGROUND_MM` elsewhere.
    """
    depth = np.asarray(depth_mm)
    if depth.ndim != 2:
        raise ValueError(f'expected a (H, W) depth image, got shape {depth.shape}')
    image = depth.astype(np.float32, copy=False)
    # Finite and positive: NaN and -inf fail the first test, +inf the second.
    valid = image > 0
    valid &= image < np.float32(np.inf)
    if mask is not None:
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != depth.shape:
            raise ValueError(f'mask shape {mask.shape} differs from depth shape {depth.shape}')
        valid &= mask
    if out is None:
        out = np.full(image.shape, np.float32(BACKGROUND_MM), dtype=np.float32)
    elif out.shape != depth.shape or out.dtype != np.float32:
        raise ValueError(f'out must be a float32 image of shape {depth.shape}, got '
                         f'{out.dtype} {out.shape}')
    np.copyto(out, image, where=valid)
    return out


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


def pad_feature_image(feature_image: np.ndarray) -> np.ndarray:
    """Surround a feature image with a one-pixel background border.

    Reads from a padded image (``padded=True`` in the feature functions) need no bounds test:
    coordinates are clipped into the border, which holds :data:`BACKGROUND_MM`.

    Parameters
    ----------
    feature_image : ndarray of shape (H, W), float32

    Returns
    -------
    ndarray of shape (H + 2, W + 2), float32
    """
    h, w = feature_image.shape
    padded = np.full((h + 2, w + 2), BACKGROUND_MM, dtype=np.float32)
    padded[1:-1, 1:-1] = feature_image
    return padded


def read_feature_image(feature_image: np.ndarray, u: np.ndarray, v: np.ndarray,
                       padded: bool = False) -> np.ndarray:
    """Read the feature image at the nearest pixel, background outside the image.

    Parameters
    ----------
    feature_image : ndarray of shape (H, W), float32
        Or, with ``padded``, the (H + 2, W + 2) output of :func:`pad_feature_image`.
    u, v : ndarray, float or int, same shape
        Pixel column and row of the unpadded image (pixel centres at integers; ``x.5`` rounds
        up).
    padded : bool

    Returns
    -------
    ndarray, float32, same shape as ``u``
    """
    if not padded:
        # Bounds-checked reads (no copy of the image): same values as the padded path.
        h, w = feature_image.shape
        ui = np.floor(np.asarray(u, dtype=np.float32) + np.float32(0.5))
        vi = np.floor(np.asarray(v, dtype=np.float32) + np.float32(0.5))
        inside = (ui >= 0) & (ui < w) & (vi >= 0) & (vi < h)
        flat = np.where(inside, vi * w + ui, 0).astype(np.intp)
        values = feature_image.reshape(-1).take(flat)
        return np.where(inside, values, np.float32(BACKGROUND_MM)).astype(np.float32, copy=False)
    return _read_padded_consuming(feature_image, np.array(u, dtype=np.float32),
                                  np.array(v, dtype=np.float32))


def _read_padded_consuming(feature_image: np.ndarray, u: np.ndarray, v: np.ndarray
                           ) -> np.ndarray:
    """:func:`read_feature_image` of a padded image, overwriting ``u`` and ``v``.

    Parameters
    ----------
    feature_image : ndarray of shape (H + 2, W + 2), float32
        From :func:`pad_feature_image`.
    u, v : ndarray, same shape
        Pixel column and row of the unpadded image. float32 arrays are used as scratch space
        (their values are lost); others are first rounded to float32, as the reads round them.

    Returns
    -------
    ndarray, float32, same shape as ``u``
    """
    if u.dtype != np.float32:
        u = u.astype(np.float32)
    if v.dtype != np.float32:
        v = v.astype(np.float32)
    hp, wp = feature_image.shape
    # floor(x + 0.5) + 1 for the border, clipped into the border: truncation is floor there.
    u += np.float32(1.5)
    np.clip(u, 0, wp - 1, out=u)
    v += np.float32(1.5)
    np.clip(v, 0, hp - 1, out=v)
    vi = v.astype(np.intp)
    vi *= wp
    vi += u.astype(np.intp)
    return feature_image.reshape(-1).take(vi)


def pixel_features(feature_image: np.ndarray, pixels_uv: np.ndarray, depth_at_pixels: np.ndarray,
                   offsets: np.ndarray, focal_px: float = 1.0, padded: bool = False
                   ) -> np.ndarray:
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
    padded : bool
        ``feature_image`` comes from :func:`pad_feature_image` (saves a copy per call).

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
    if not padded:
        feature_image = pad_feature_image(feature_image)
    scale = (np.float32(focal_px) / np.maximum(depth, np.float32(1.0)))[:, None]  # (N, 1)
    u = pixels[:, 0].astype(np.float32)[:, None]
    v = pixels[:, 1].astype(np.float32)[:, None]
    first = read_feature_image(feature_image, u + offsets[None, :, 0, 0] * scale,
                               v + offsets[None, :, 0, 1] * scale, padded=True)
    second = read_feature_image(feature_image, u + offsets[None, :, 1, 0] * scale,
                                v + offsets[None, :, 1, 1] * scale, padded=True)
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
                          sample_idx: np.ndarray | None = None, padded: bool = False
                          ) -> np.ndarray:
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
    padded : bool
        ``feature_image`` comes from :func:`pad_feature_image`.

    Returns
    -------
    ndarray of shape (S, F) (or (F,) with ``sample_idx``), float32, mm
    """
    if not padded:
        feature_image = pad_feature_image(feature_image)
    joints = np.asarray(joints_mm, dtype=np.float32)
    per_joint = _joint_projections(joints, intrinsics)
    angles = np.asarray(angles, dtype=np.float64).reshape(-1)
    if sample_idx is None and joints.shape[0] == 1:
        # One sample (inference): scalar rotation, per-feature gathers of per-joint values.
        u, v, z_ref = _one_sample_probes(per_joint, angles[0], joint, offsets)
        return _depth_differences(feature_image, u, v, z_ref, use_ref_depth)[None]
    u, v, z_ref = _batched_probes(per_joint, angles, joint, offsets, sample_idx)
    return _depth_differences(feature_image, u, v, z_ref, use_ref_depth)


def _joint_projections(joints: np.ndarray, intrinsics: Intrinsics) -> tuple[np.ndarray, ...]:
    """Per joint, what placing a probe at it needs: pixels per mm, the joint's pixel, its depth.

    Computed per joint first (J is small), then gathered per feature by the callers.

    Parameters
    ----------
    joints : ndarray of shape (S, J, 3), float32
        Joint estimates, mm.
    intrinsics : Intrinsics

    Returns
    -------
    tuple of five ndarrays of shape (S, J), float32
        ``kx, u0, ky, v0, z``: ``fx / z`` and ``fy / z`` (pixels per mm at the joint's depth),
        the joint's pixel column and row, and its depth clamped to at least 1 mm.
    """
    fx, fy = np.float32(intrinsics.fx), np.float32(intrinsics.fy)
    z = np.maximum(joints[..., 2], np.float32(1.0))
    kx = fx / z
    ky = fy / z
    u0 = kx * joints[..., 0] + np.float32(intrinsics.cx)
    v0 = ky * joints[..., 1] + np.float32(intrinsics.cy)
    return kx, u0, ky, v0, z


def _one_sample_probes(per_joint: tuple[np.ndarray, ...], angle: np.float64, joint: np.ndarray,
                       offsets: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Probe pixels of every feature for one sample (the hot inference case).

    Parameters
    ----------
    per_joint : tuple of five ndarrays of shape (1, J), float32
        From :func:`_joint_projections`.
    angle : float64
        The sample's in-plane angle, radians.
    joint : ndarray of shape (F,), int
    offsets : ndarray of shape (F, 2, 2), float
        Probe offsets, mm, hand in-plane frame.

    Returns
    -------
    u, v : ndarray of shape (F, 2), float32
        Pixel column and row of both probes of each feature (float64 with float64 offsets).
    z_ref : ndarray of shape (F,), float32
        Depth of each feature's reference joint, mm.
    """
    kx, u0, ky, v0, z = per_joint
    c, s = np.float32(np.cos(angle)), np.float32(np.sin(angle))
    ox = offsets[..., 0]
    oy = offsets[..., 1]
    u = (ox * c - oy * s) * kx[0].take(joint)[:, None] + u0[0].take(joint)[:, None]
    v = (ox * s + oy * c) * ky[0].take(joint)[:, None] + v0[0].take(joint)[:, None]
    return u, v, z[0].take(joint)


def _batched_probes(per_joint: tuple[np.ndarray, ...], angles: np.ndarray, joint: np.ndarray,
                    offsets: np.ndarray, sample_idx: np.ndarray | None
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Probe pixels of every feature for several samples, or of ``(sample, feature)`` pairs.

    Parameters
    ----------
    per_joint : tuple of five ndarrays of shape (S, J), float32
        From :func:`_joint_projections`.
    angles : ndarray of shape (S,) or (1,), float64
        In-plane angle of each sample (or one for all), radians.
    joint : ndarray of shape (F,), int
    offsets : ndarray of shape (F, 2, 2), float
        Probe offsets, mm, hand in-plane frame.
    sample_idx : ndarray of shape (F,), int, or None
        The sample of each feature (pairs), or None for every sample with every feature.

    Returns
    -------
    u, v : ndarray of shape (S, F, 2) (or (F, 2) with ``sample_idx``), float32
        Pixel column and row of both probes of each feature (float64 with float64 offsets).
    z_ref : ndarray of shape (S, F) (or (F,)), float32
        Depth of each feature's reference joint, mm.
    """
    c, s = _rotations(angles, per_joint[0].shape[0], sample_idx)
    ox, oy = offsets[..., 0], offsets[..., 1]
    # Rotated offsets (mm), then scaled to pixels and moved to the joint, in place:
    # u = u0 + kx * (ox c - oy s), v = v0 + ky * (ox s + oy c), (..., F, 2).
    u = ox * c
    u -= oy * s
    v = ox * s
    v += oy * c
    # The per-joint values of every feature's joint, one gather: (S, F, 5) or (F, 5).
    if sample_idx is None:
        per_feature = np.stack(per_joint, axis=-1).take(joint, axis=1)
    else:
        per_feature = np.stack(per_joint, axis=-1)[sample_idx, joint]
    u *= per_feature[..., 0:1]
    u += per_feature[..., 1:2]
    v *= per_feature[..., 2:3]
    v += per_feature[..., 3:4]
    return u, v, per_feature[..., 4]


def _rotations(angles: np.ndarray, n_samples: int, sample_idx: np.ndarray | None
               ) -> tuple[np.ndarray, np.ndarray]:
    """Cosine and sine of the in-plane angles, shaped to broadcast against the offsets.

    Parameters
    ----------
    angles : ndarray of shape (S,) or (1,), float64
        Radians; one angle for all samples broadcasts (without ``sample_idx``).
    n_samples : int
        S.
    sample_idx : ndarray of shape (F,), int, or None

    Returns
    -------
    c, s : ndarray of shape (S, 1, 1) (or (F, 1) with ``sample_idx``), float32
    """
    if sample_idx is None:
        angles = np.broadcast_to(angles, (n_samples,))
        return (np.cos(angles).astype(np.float32)[:, None, None],
                np.sin(angles).astype(np.float32)[:, None, None])
    return (np.cos(angles).astype(np.float32)[sample_idx, None],
            np.sin(angles).astype(np.float32)[sample_idx, None])


def _depth_differences(feature_image: np.ndarray, u: np.ndarray, v: np.ndarray,
                       z_ref: np.ndarray, use_ref_depth: np.ndarray) -> np.ndarray:
    """Read both probes and take their difference (or the first minus the reference depth).

    Parameters
    ----------
    feature_image : ndarray of shape (H + 2, W + 2), float32
        From :func:`pad_feature_image`.
    u, v : ndarray of shape (..., F, 2), float
        Probe pixels; used as scratch space (their values are lost).
    z_ref : ndarray of shape (..., F), float32
        Reference joint depth of each feature, mm.
    use_ref_depth : ndarray of shape (F,), bool

    Returns
    -------
    ndarray of shape (..., F), float32, mm
        ``I(p0) - (z_ref if use_ref_depth else I(p1))``.
    """
    reads = _read_padded_consuming(feature_image, u, v)
    second = np.where(use_ref_depth, z_ref, reads[..., 1])
    return (reads[..., 0] - second).astype(np.float32, copy=False)
