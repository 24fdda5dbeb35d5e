# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Pictures of a tracking result: mask, skeleton and stretched fingertips over the depth."""

from __future__ import annotations

import numpy as np

from ihpe_ros.camera import Intrinsics
from ihpe_ros.joints import FINGER_JOINTS, FINGERTIPS, NUM_FINGERS, WRIST
from ihpe_ros.result import TrackResult

__all__ = ['BONES', 'FINGER_BGR', 'FINGER_RGB', 'depth_to_gray', 'draw_text_lines',
           'render_overlay']

#: (20, 2) int: the skeleton's bones as joint index pairs, finger by finger (4 bones each).
BONES = np.array([(WRIST if k == 0 else FINGER_JOINTS[f, k - 1], FINGER_JOINTS[f, k])
                  for f in range(NUM_FINGERS) for k in range(4)], dtype=np.intp)
#: One colour per finger (index, middle, ring, little, thumb), RGB 0..1 (RViz markers).
FINGER_RGB = ((0.95, 0.3, 0.2), (0.95, 0.8, 0.2), (0.3, 0.85, 0.3), (0.2, 0.6, 0.95),
              (0.8, 0.35, 0.9))
#: The same colours as OpenCV BGR 0..255 (pictures).
FINGER_BGR = tuple(tuple(int(round(255 * c)) for c in rgb[::-1]) for rgb in FINGER_RGB)


def depth_to_gray(depth_mm: np.ndarray, near_mm: float | None = None,
                  far_mm: float | None = None) -> np.ndarray:
    """Depth as a BGR grey image: near is bright, far is dark, invalid is black.

    Parameters
    ----------
    depth_mm : ndarray of shape (H, W), mm (0 invalid)
    near_mm, far_mm : float, optional
        Depth range mapped to bright .. dark; by default the 1st-99th percentile of valid depth.

    Returns
    -------
    ndarray of shape (H, W, 3), uint8
    """
    depth = np.asarray(depth_mm, dtype=np.float32)
    valid = np.isfinite(depth) & (depth > 0)
    if near_mm is None or far_mm is None:
        if valid.any():
            near_mm, far_mm = (float(x) for x in np.percentile(depth[valid], [1, 99]))
        else:
            near_mm, far_mm = 0.0, 1.0
    span = max(far_mm - near_mm, 1.0)
    scaled = np.clip((far_mm - np.where(valid, depth, far_mm)) / span, 0.0, 1.0) * 205 + 50
    gray = np.where(valid, scaled, 0).astype(np.uint8)
    return np.repeat(gray[:, :, None], 3, axis=2)


def draw_text_lines(image: np.ndarray, lines: list[str], colour: tuple[int, int, int],
                    font_scale: float = 0.5, line_px: int = 18) -> None:
    """Write ``lines`` at the top left of a BGR ``image``, in place, outlined in black."""
    import cv2

    for k, text in enumerate(lines):
        origin = (6, line_px * (k + 1))
        for bgr, thickness in (((0, 0, 0), 3), (colour, 1)):
            cv2.putText(image, text, origin, cv2.FONT_HERSHEY_SIMPLEX, font_scale, bgr,
                        thickness, cv2.LINE_AA)


def render_overlay(depth_mm: np.ndarray, result: TrackResult | None,
                   intrinsics: Intrinsics | None, scale: int = 1) -> np.ndarray:
    """Draw the mask, the skeleton and the stretched fingertips over the depth.

    Bones are coloured per finger; a stretched fingertip gets a large ring in its finger's
    colour, a folded one a small dot; refined joints are outlined white.

    Parameters
    ----------
    depth_mm : ndarray of shape (H, W), mm (0 invalid)
    result : TrackResult or None
    intrinsics : Intrinsics or None
        To project the joints; without it only the mask is drawn.
    scale : int
        Upscaling of the picture (for small 320x240 frames).

    Returns
    -------
    ndarray of shape (H * scale, W * scale, 3), uint8, BGR
    """
    import cv2

    image = depth_to_gray(depth_mm)
    if result is not None and result.mask is not None and result.mask.shape == image.shape[:2]:
        tint = np.array([0, 140, 255], np.float32)
        image[result.mask] = (0.6 * image[result.mask] + 0.4 * tint).astype(np.uint8)
    if scale != 1:
        image = cv2.resize(image, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
    if result is None or not result.hand or intrinsics is None:
        return image
    uvz = intrinsics.project(np.asarray(result.joints_mm, np.float64))
    ok = np.isfinite(uvz).all(axis=1) & (uvz[:, 2] > 0)
    uv = np.round(np.where(ok[:, None], uvz[:, :2], 0) * scale + (scale - 1) / 2).astype(int)
    thickness = max(1, scale // 2)
    for k, (a, b) in enumerate(BONES):
        if ok[a] and ok[b]:
            cv2.line(image, tuple(int(c) for c in uv[a]), tuple(int(c) for c in uv[b]),
                     FINGER_BGR[k // 4], thickness, cv2.LINE_AA)
    for j in np.flatnonzero(ok):
        if result.refined[j]:
            cv2.circle(image, tuple(int(c) for c in uv[j]), 2 * thickness + 1, (255, 255, 255),
                       1, cv2.LINE_AA)
        cv2.circle(image, tuple(int(c) for c in uv[j]), thickness, (255, 255, 255), -1)
    for finger, tip in enumerate(FINGERTIPS):
        if ok[tip]:
            radius = 5 * thickness + 2 if result.stretched[finger] else 2 * thickness
            cv2.circle(image, tuple(int(c) for c in uv[tip]), radius, FINGER_BGR[finger],
                       2 if result.stretched[finger] else -1, cv2.LINE_AA)
    return image
