# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Picture of a sample bag replayed through the tracker: a strip of frames with their events.

Usage (from the repository root)::

    python tools/sample_strip.py msg_samples/zoom docs/replay_zoom.png --frames 20,29,45,79,96

Replays the bag with the gesture node (:func:`ihpe_ros.replay.replay_bag`) into a temporary
folder, then crops each chosen frame's overlay around the hand, enlarges it 3x and labels it
with the frame number, the true thumb-index spread of the sample's ground truth and the zoom
scale or click published for that frame.
"""

from __future__ import annotations

import argparse
import csv
import tempfile
from pathlib import Path

import cv2
import numpy as np

from ihpe_ros.bagio import BagSource
from ihpe_ros.overlay import draw_text_lines
from ihpe_ros.replay import replay_bag

ENLARGE = 3
CROP_PX = 110            # side of the crop around the hand, pixels of the 320x240 frame


def _events(output_bag: Path) -> dict[int, str]:
    """Stamp (ns) -> text of the gesture events in a replayed bag."""
    events: dict[int, str] = {}
    with BagSource(output_bag) as source:
        for message in source.messages():
            if message.topic == '/gestures/zoom':
                events[message.timestamp] = f'zoom x{source.deserialize(message).vector.x:.2f}'
            elif message.topic == '/gestures/click':
                events[message.timestamp] = 'click'
    return events


def _spreads(truth_csv: Path) -> tuple[list[int], list[float]]:
    """Stamps and true thumb-tip to index-tip distances (mm) of a sample's ground truth."""
    with open(truth_csv, newline='') as stream:
        rows = list(csv.DictReader(stream))
    stamps = [int(r['stamp_ns']) for r in rows]
    tips = [np.array([[float(r[f'j{j}_{a}']) for a in 'xyz'] for j in (4, 20)]) for r in rows]
    return stamps, [float(np.linalg.norm(t[0] - t[1])) for t in tips]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('bag', type=Path)
    parser.add_argument('out', type=Path)
    parser.add_argument('--frames', default='20,29,45,79,96')
    args = parser.parse_args(argv)
    wanted = [int(k) for k in args.frames.split(',')]
    stamps, spreads = _spreads(args.bag.parent / f'{args.bag.name}.groundtruth.csv')
    with tempfile.TemporaryDirectory() as tmp:
        out_bag, overlays = Path(tmp) / 'out', Path(tmp) / 'overlays'
        replay_bag(args.bag, out_bag, gestures=True, overlay_dir=overlays, progress=False)
        events = _events(out_bag)
        tiles = []
        for k in wanted:
            image = cv2.imread(str(overlays / f'frame_{k:06d}.png'))
            hand = np.argwhere(np.any(image != image[0, 0], axis=2))
            cv, cu = np.median(hand, axis=0).astype(int)
            h, w = image.shape[:2]
            v0 = int(np.clip(cv - CROP_PX // 2, 0, h - CROP_PX))
            u0 = int(np.clip(cu - CROP_PX // 2, 0, w - CROP_PX))
            tile = cv2.resize(image[v0:v0 + CROP_PX, u0:u0 + CROP_PX], None, fx=ENLARGE,
                              fy=ENLARGE, interpolation=cv2.INTER_NEAREST)
            draw_text_lines(tile, [f'frame {k}', f'true spread {spreads[k]:.0f} mm',
                                   events.get(stamps[k], 'no event')], (255, 255, 255),
                            font_scale=0.55, line_px=20)
            tiles.append(tile)
    cv2.imwrite(str(args.out), np.hstack(tiles))
    print(f'wrote {args.out}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
