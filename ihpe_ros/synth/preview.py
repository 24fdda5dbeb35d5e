# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Contact sheets: depth frames with the ground-truth skeleton drawn over them (OpenCV only)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from ihpe_ros.errors import IhpeError
from ihpe_ros.frames import LabelledFrame

__all__ = ['colourise_depth', 'contact_sheet', 'draw_skeleton', 'write_contact_sheet']

#: BGR colour per finger (index, middle, ring, little, thumb).
FINGER_COLOURS = ((0, 0, 255), (0, 200, 0), (255, 0, 0), (0, 220, 220), (255, 0, 255))


def colourise_depth(depth_mm: np.ndarray, near_far: tuple[float, float] | None = None) -> np.ndarray:
    """Depth (H, W) mm (0 invalid) to a BGR uint8 image: near bright, far dark, invalid black.

    Parameters
    ----------
    depth_mm : ndarray of shape (H, W)
    near_far : (float, float), optional
        Depth range mapped to the grey ramp, mm; default: the nearest valid depth + 400 mm.
    """
    d = np.asarray(depth_mm, dtype=np.float32)
    valid = d > 0
    if near_far is None:
        near = float(d[valid].min()) if valid.any() else 0.0
        near_far = (near - 20.0, near + 400.0)
    lo, hi = near_far
    g = np.clip((hi - d) / max(hi - lo, 1e-6), 0.0, 1.0)
    g = (40 + 215 * g).astype(np.uint8)
    g[~valid] = 0
    img = cv2.applyColorMap(g, cv2.COLORMAP_BONE)
    img[~valid] = 0
    return img


def draw_skeleton(img: np.ndarray, frame: LabelledFrame, scale: float = 1.0) -> np.ndarray:
    """Draw the frame's 21 MSRA joints (projected) as bones coloured per finger (in place)."""
    if frame.joints_mm is None:
        return img
    uv = frame.intrinsics.project(frame.joints_mm)[:, :2] * scale
    pts = [tuple(int(round(c)) for c in p) for p in uv]
    for f in range(5):
        chain = [0] + [1 + 4 * f + k for k in range(4)]
        colour = FINGER_COLOURS[f]
        for a, b in zip(chain[:-1], chain[1:]):
            cv2.line(img, pts[a], pts[b], colour, 1, cv2.LINE_AA)
        cv2.circle(img, pts[chain[-1]], 2, colour, -1, cv2.LINE_AA)
    cv2.circle(img, pts[0], 3, (255, 255, 255), -1, cv2.LINE_AA)
    return img


def _tile(frame: LabelledFrame, tile_h: int, skeleton: bool) -> np.ndarray:
    img = colourise_depth(frame.depth_mm)
    scale = tile_h / img.shape[0]
    img = cv2.resize(img, (int(round(img.shape[1] * scale)), tile_h),
                     interpolation=cv2.INTER_NEAREST)
    if skeleton:
        draw_skeleton(img, frame, scale)
    flags = ''
    if frame.stretched is not None:
        flags = ''.join('IMRLT'[i] if s else '.' for i, s in enumerate(frame.stretched))
    label = f'P{frame.subject} {frame.gesture} {flags}'.strip()
    cv2.putText(img, label, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1,
                cv2.LINE_AA)
    return img


def contact_sheet(frames: Sequence[LabelledFrame], columns: int = 6, tile_h: int = 180,
                  skeleton: bool = True) -> np.ndarray:
    """Grid of frames (BGR uint8), each tile ``tile_h`` pixels high with its skeleton and label."""
    if not frames:
        raise IhpeError('contact sheet needs at least one frame, got none')
    tiles = [_tile(f, tile_h, skeleton) for f in frames]
    tile_w = max(t.shape[1] for t in tiles)
    rows = []
    for r in range(0, len(tiles), columns):
        row = [cv2.copyMakeBorder(t, 1, 1, 1, 1 + tile_w - t.shape[1], cv2.BORDER_CONSTANT,
                                  value=(60, 60, 60)) for t in tiles[r:r + columns]]
        while len(row) < columns:
            row.append(np.full_like(row[0], 60))
        rows.append(np.hstack(row))
    return np.vstack(rows)


def write_contact_sheet(path: Path, frames: Sequence[LabelledFrame], columns: int = 6,
                        tile_h: int = 180) -> Path:
    """Write :func:`contact_sheet` of ``frames`` to a PNG at ``path``; return the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), contact_sheet(frames, columns, tile_h)):
        raise IhpeError(f'could not write contact sheet PNG {str(path)!r}')
    return path
