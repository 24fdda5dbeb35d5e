# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Where the tracker's stretched-fingertip error is, on the bench's frames.

    python tools/stretched_tip_tail.py [--seed 0] [--frames 150]

Tracks the 320x240 frames of ``ihpe-ros bench`` (same seed, same frames), pairs the tips reported
as stretched with the true stretched tips as the bench does (one to one, nearest first, within
40 mm), and splits each pair's error along the true finger (TIP - DIP; negative = short of the
tip) and across it. Prints the mean of each, per error bucket, and every pair off by more than
10 mm (frame, true finger, finger named, error, along, across, true tip depth, the finger
direction's z component: -1 = pointing at the camera).
"""

from __future__ import annotations

import argparse

import numpy as np

from ihpe_ros.bench import _frames
from ihpe_ros.convex_hull_peer import match_tips_one_to_one
from ihpe_ros.joints import FINGER_JOINTS, FINGERTIPS
from ihpe_ros.tracker import HandTracker


def tip_pairs(tracker: HandTracker, frames: list) -> np.ndarray:
    """(P, 8) float64 rows: frame, true finger, named finger, error, along, across (mm), true
    tip depth (mm), finger direction z."""
    rows = []
    for i, frame in enumerate(frames):
        result = tracker.track_mm(frame.depth_mm, frame.intrinsics)
        if not result.hand:
            continue
        reported = np.asarray(result.stretched, bool)
        wanted = np.asarray(frame.stretched, bool)
        estimates = result.joints_mm[FINGERTIPS][reported].astype(np.float64)
        truth = frame.joints_mm[FINGERTIPS][wanted].astype(np.float64)
        match = match_tips_one_to_one(estimates, truth, 40.0)
        for j, (error, k) in enumerate(zip(match.errors_mm, match.partners)):
            if k < 0:
                continue
            finger = int(np.flatnonzero(wanted)[j])
            direction = truth[j] - frame.joints_mm[FINGER_JOINTS[finger, 2]]
            direction = direction / np.linalg.norm(direction)
            offset = estimates[k] - truth[j]
            along = float(offset @ direction)
            across = float(np.linalg.norm(offset - along * direction))
            rows.append((i, finger, int(np.flatnonzero(reported)[k]), error, along, across,
                         truth[j][2], direction[2]))
    return np.array(rows, np.float64).reshape(-1, 8)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--frames', type=int, default=150)
    args = parser.parse_args()
    pairs = tip_pairs(HandTracker(), _frames('320x240', args.frames, args.seed))
    print(f'{len(pairs)} pairs: mean error {pairs[:, 3].mean():.2f} mm, along the finger '
          f'{pairs[:, 4].mean():.2f} mm, across {pairs[:, 5].mean():.2f} mm')
    for lo, hi in ((0, 5), (5, 10), (10, 20), (20, 40.01)):
        s = (pairs[:, 3] >= lo) & (pairs[:, 3] < hi)
        if s.any():
            print(f'  {lo:>2}-{hi:.0f} mm: {int(s.sum()):3d} pairs, '
                  f'along {pairs[s, 4].mean():6.1f}, across {pairs[s, 5].mean():4.1f}, '
                  f'tip depth {pairs[s, 6].mean():4.0f} mm, '
                  f'share of the mean {pairs[s, 3].sum() / len(pairs):.2f} mm')
    print('frame finger named  error  along across  depth  dir_z')
    for row in pairs[pairs[:, 3] > 10]:
        print(f'{row[0]:5.0f} {row[1]:6.0f} {row[2]:5.0f} {row[3]:6.1f} {row[4]:6.1f} '
              f'{row[5]:6.1f} {row[6]:6.0f} {row[7]:6.2f}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
