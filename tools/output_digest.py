# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""One digest of everything the tracker outputs on the check frames, to compare code or libraries.

    python tools/output_digest.py [--json OUT]

Renders the check frames (the 150 frames ``ihpe-ros bench`` tracks at 320x240, then every third
frame of the live-like set of seed 8008, 218 in all), tracks them with the shipped models and
prints a sha256 over each frame's outputs (hand found, joints, baseline joints, stretched and
refined flags, confidences, mask), then one over all frames. A speed change that claims to
change nothing must leave the last line as it was; ``--json`` keeps the per-frame digests, and
``--compare OLD.json`` names the frames that differ.

The digest covers the rendered frames too, so a change in the synthetic engine (or in the
libraries it renders with) shows up as well: compare the ``frames`` line first.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys

import live_set
import numpy as np

from ihpe_ros.bench import _frames, limit_threads
from ihpe_ros.tracker import HandTracker


def _digest(*arrays: np.ndarray) -> str:
    h = hashlib.sha256()
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(str(a.dtype).encode() + str(a.shape).encode() + a.tobytes())
    return h.hexdigest()[:16]


def check_frames() -> list:
    """The bench's 150 frames at 320x240 (seed 0), then every third live-like frame of 8008."""
    args = argparse.Namespace(subjects='8', frames_per_gesture=12, seed=8008, models=None)
    return _frames('320x240', 150, 0) + list(live_set.frames(args))[::3]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--json', help='write the per-frame digests here')
    parser.add_argument('--compare', help='an earlier --json file: list the frames that differ')
    args = parser.parse_args(argv)
    frames = check_frames()
    with limit_threads(1):
        tracker = HandTracker()
        inputs, outputs = [], []
        for frame in frames:
            depth = np.asarray(frame.depth_mm, np.float32)
            inputs.append(_digest(depth))
            r = tracker.track_mm(depth, frame.intrinsics)
            parts = [np.array(r.hand)]
            if r.hand:
                parts += [r.joints_mm, r.baseline_joints_mm, r.stretched, r.refined,
                          r.confidence, r.mask]
            outputs.append(_digest(*parts))
    frames_all = hashlib.sha256(''.join(inputs).encode()).hexdigest()[:16]
    outputs_all = hashlib.sha256(''.join(outputs).encode()).hexdigest()[:16]
    print(f'frames  {len(frames)} {frames_all}')
    print(f'outputs {len(frames)} {outputs_all}')
    if args.json:
        with open(args.json, 'w') as fh:
            json.dump({'frames': inputs, 'outputs': outputs}, fh)
    if args.compare:
        with open(args.compare) as fh:
            old = json.load(fh)
        changed = [i for i, (a, b) in enumerate(zip(old['outputs'], outputs)) if a != b]
        moved = [i for i, (a, b) in enumerate(zip(old['frames'], inputs)) if a != b]
        print(f'differing frames: {len(moved)} inputs {moved[:20]}, '
              f'{len(changed)} outputs {changed[:20]}')
        return 1 if changed or moved or len(old['outputs']) != len(outputs) else 0
    return 0


if __name__ == '__main__':
    sys.exit(main())
