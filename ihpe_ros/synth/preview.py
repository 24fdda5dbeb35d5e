# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Contact sheets: depth frames with the ground-truth skeleton drawn over them (OpenCV only)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from ihpe_ros.errors import IhpeError
from ihpe_ros.frames import LabelledFrame

__all__ = ['colourise_depth', 'contact_sheet', 'draw_skeleton', 'write_contact_sheet',
           'write_docs_images']

#: BGR colour per finger (index, middle, ring, little, thumb).
FINGER_COLOURS = ((0, 0, 255), (0, 200, 0), (255, 0, 0), (0, 220, 220), (255, 0, 255))


def colourise_depth(depth_mm: np.ndarray,
                    near_far: tuple[float, float] | None = None) -> np.ndarray:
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
    if path.is_dir() or not cv2.haveImageWriter(str(path)):
        raise IhpeError(f'contact sheet {str(path)!r}: give a .png file')
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), contact_sheet(frames, columns, tile_h)):
        raise IhpeError(f'could not write contact sheet PNG {str(path)!r}')
    return path


def _labelled_tile(depth_mm: np.ndarray, label: str, tile_h: int) -> np.ndarray:
    d = np.asarray(depth_mm, dtype=np.float32)
    valid = d > 0
    near = float(np.percentile(d[valid], 1)) if valid.any() else 0.0
    img = colourise_depth(d, (near - 20.0, near + 600.0))
    scale = tile_h / img.shape[0]
    img = cv2.resize(img, (int(round(img.shape[1] * scale)), tile_h),
                     interpolation=cv2.INTER_AREA)
    lines = label.split('\n')
    for k, text in enumerate(lines):
        y = tile_h - 8 - 16 * (len(lines) - 1 - k)
        cv2.putText(img, text, (6, y), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (80, 220, 255), 1,
                    cv2.LINE_AA)
    return img


def write_docs_images(docs_dir: Path, real_dir: Path, seed: int = 2026) -> list[Path]:
    """Write ``synth_contact_sheet.png`` and ``synth_vs_real.png`` into ``docs_dir``.

    The comparison puts two real frames from ``real_dir`` (``../shared/real``: an SR305 frame,
    unit 0.125 mm, and a BigHand SR300 frame, mm) beside synthetic RealSense-like frames with the
    scene on, each tile labelled with its source.
    """
    from ihpe_ros.synth.engine import generate_frames
    docs_dir = Path(docs_dir)
    docs_dir.mkdir(parents=True, exist_ok=True)
    frames = list(generate_frames(range(9), 1, seed=seed))
    rng = np.random.default_rng(seed)
    pick = [frames[i] for i in sorted(rng.choice(len(frames), 24, replace=False))]
    sheet = write_contact_sheet(docs_dir / 'synth_contact_sheet.png', pick, columns=6,
                                tile_h=180)
    real = [
        (real_dir / 'sr305_realsense' / '20210326-231615' / '100.png', 0.125,
         'REAL: Intel RealSense SR305\nsr305_realsense/20210326-231615/100.png'),
        (real_dir / 'bighand_sr300' / 'image_D00000030.png', 1.0,
         'REAL: Intel SR300 (BigHand)\nbighand_sr300/image_D00000030.png'),
    ]
    tiles = []
    for path, unit, label in real:
        raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if raw is None:
            raise IhpeError(f'could not read real depth frame {str(path)!r}')
        tiles.append(_labelled_tile(raw.astype(np.float32) * unit, label, 300))
    synth = list(generate_frames([1, 5, 7], 1, seed=seed + 1, intrinsics='realsense',
                                 scene=True, gestures=['2', '5']))
    for f in synth[:4]:
        tiles.append(_labelled_tile(f.depth_mm, f'SYNTHETIC (ihpe_ros.synth)\nsubject '
                                    f'{f.subject}, gesture {f.gesture}, fx '
                                    f'{f.intrinsics.fx:.0f}, scene on', 300))
    rows = [np.hstack(tiles[k:k + 3]) for k in range(0, 6, 3)]
    fig = cv2.copyMakeBorder(np.vstack(rows), 0, 0, 0, 0, cv2.BORDER_CONSTANT)
    out = docs_dir / 'synth_vs_real.png'
    if not cv2.imwrite(str(out), fig):
        raise IhpeError(f'could not write {str(out)!r}')
    return [sheet, out]
