# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Run the tracker on every real frame in ../shared/real and write the overlays under docs/.

Usage (from the repository root): ``python tools/real_overlays.py [--models DIR]``.
Writes ``docs/real_sr305.png`` (the 11 SR305 frames), ``docs/real_bighand.png`` and
``docs/real_frames.json`` (per frame: hand found, stretched fingers, timings).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import cv2
import numpy as np

from ihpe_ros.camera import Intrinsics
from ihpe_ros.joints import FINGER_NAMES
from ihpe_ros.overlay import draw_text_lines, render_overlay
from ihpe_ros.tracker import HandTracker

ROOT = Path(__file__).resolve().parents[1]
LABEL_BGR = (80, 230, 255)
REAL = ROOT.parent / 'shared' / 'real'
#: (folder glob, mm per stored unit, intrinsics, source text) of each real set.
SETS = {
    'sr305': ('sr305_realsense/20210326-231615/*.png', 0.125,
              Intrinsics(476.007, 476.007, 313.683, 242.755, 640, 480),
              'Intel RealSense SR305, LadaOndris/hand-recognition (datasets/custom)'),
    'bighand': ('bighand_sr300/image_D00000030.png', 1.0,
                Intrinsics(475.065948, 475.065857, 315.944855, 245.287079, 640, 480),
                'Intel SR300 (BigHand2.2M / HANDS2017 frame), xkunwu/depth-hand'),
}


def _crop_to_hand(image: np.ndarray, mask: np.ndarray | None, size: int = 300) -> np.ndarray:
    """A square crop around the hand mask (the whole image without one), resized to ``size``."""
    h, w = image.shape[:2]
    if mask is not None and mask.any():
        vv, uu = np.nonzero(mask)
        half = int(0.75 * max(uu.max() - uu.min(), vv.max() - vv.min())) + 20
        cu, cv = (uu.min() + uu.max()) // 2, (vv.min() + vv.max()) // 2
        u0, v0 = max(0, cu - half), max(0, cv - half)
        image = image[v0:min(h, cv + half), u0:min(w, cu + half)]
    scale = size / max(image.shape[:2])
    image = cv2.resize(image, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
    canvas = np.zeros((size, size, 3), np.uint8)
    canvas[:image.shape[0], :image.shape[1]] = image
    return canvas


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--models', default=None, help='model folder (default: shipped models)')
    args = parser.parse_args()
    if not REAL.is_dir():
        raise SystemExit(f'no real frames at {REAL}')
    tracker = HandTracker(args.models)
    report = {}
    for name, (pattern, scale, intrinsics, source) in SETS.items():
        tiles = []
        paths = sorted(REAL.glob(pattern), key=lambda p: int(''.join(filter(str.isdigit,
                                                                              p.stem)) or 0))
        for path in paths:
            raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
            depth_mm = raw.astype(np.float32) * np.float32(scale)
            result = tracker.track_mm(depth_mm, intrinsics)
            stretched = [f for f, s in zip(FINGER_NAMES, result.stretched) if s]
            report[f'{name}/{path.name}'] = {
                'hand': result.hand, 'reason': result.reason, 'stretched': stretched,
                'total_ms': round(result.timings_ms.get('total', 0.0), 2)}
            tile = _crop_to_hand(render_overlay(depth_mm, result, intrinsics), result.mask)
            draw_text_lines(tile, [f'{path.parent.name}/{path.name}',
                                   f'stretched: {", ".join(stretched) or "none"}' if result.hand
                                   else f'no hand: {result.reason}'], LABEL_BGR)
            tiles.append(tile)
        cols = 4 if len(tiles) > 1 else 1
        while len(tiles) % cols:
            tiles.append(np.zeros_like(tiles[0]))
        sheet = np.vstack([np.hstack(tiles[i:i + cols]) for i in range(0, len(tiles), cols)])
        footer = np.zeros((26, sheet.shape[1], 3), np.uint8)
        draw_text_lines(footer, [f'source: {source}'], LABEL_BGR)
        cv2.imwrite(str(ROOT / 'docs' / f'real_{name}.png'), np.vstack([sheet, footer]))
    (ROOT / 'docs' / 'real_frames.json').write_text(json.dumps(report, indent=1) + '\n')
    for key, value in report.items():
        print(key, value)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
