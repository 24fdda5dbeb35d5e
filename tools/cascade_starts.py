# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""The tracker's accuracy with more cascade starts (``TrackerConfig.cascade_starts``).

    python tools/cascade_starts.py --seed 8008 --starts 1,3,5,9
    python tools/cascade_starts.py --msra /tmp/heldout_msra --starts 1,5
    python tools/cascade_starts.py --time --starts 1,3,5,9

Runs the experiment of ``ihpe-ros evaluate`` (baseline and refined tracker) once per number of
starts, on the live-like held-out set (``evaluate --synthetic --subjects 8 --scene --cameras
both --frames-per-gesture 12 --seed SEED``) or, with ``--msra DIR``, on an MSRA15-layout folder
(subject 8). Prints, per number of starts, the mean joint error of the baseline and the refined
tracker, the refined stretching-out fingertips and the detection precision and recall.

With ``--time``: instead, the refined tracker's end-to-end median per frame on the 150 frames
of ``ihpe-ros bench`` at 320x240 (seed 0), one thread, best of three passes per frame, the
numbers of starts interleaved pass by pass.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from ihpe_ros.experiment import run_experiment
from ihpe_ros.tracker import HandTracker, TrackerConfig


def time_starts(counts: list[int], passes: int = 3) -> None:
    """Print the end-to-end median (ms) of the refined tracker per number of starts."""
    from ihpe_ros.bench import _frames, limit_threads

    with limit_threads(1):
        frames = _frames('320x240', 150, 0)
        trackers = {n: HandTracker(config=TrackerConfig(cascade_starts=n)) for n in counts}
        times = {n: np.full((passes, len(frames)), np.inf) for n in counts}
        for n, tracker in trackers.items():       # warm-up
            for frame in frames[:5]:
                tracker.track_mm(frame.depth_mm, frame.intrinsics)
        for k in range(passes):
            for n, tracker in trackers.items():
                for i, frame in enumerate(frames):
                    t0 = time.perf_counter()
                    tracker.track_mm(frame.depth_mm, frame.intrinsics)
                    times[n][k, i] = time.perf_counter() - t0
    print('starts  end-to-end median, ms (best of passes)')
    for n in counts:
        print(f'{n:6d}  {1e3 * float(np.median(times[n].min(axis=0))):.2f}')


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seed', type=int, default=8008)
    parser.add_argument('--starts', default='1,5', help='comma-separated, each 1 to 9')
    parser.add_argument('--msra', metavar='DIR', help='an MSRA15-layout folder (subject 8)')
    parser.add_argument('--time', action='store_true', help='time the tracker instead')
    args = parser.parse_args()
    counts = [int(s) for s in args.starts.split(',')]
    if args.time:
        time_starts(counts)
        return 0
    if args.msra:
        from ihpe_ros.datasets.msra import iter_msra
        frames = list(iter_msra(args.msra, ['8']))
    else:
        from ihpe_ros.synth import generate_camera_mix
        frames = list(generate_camera_mix(['8'], 12, args.seed, cameras='both', scene=True)[0])
    print('starts  baseline mean -> refined mean (mm)  stretched tips (mm)  precision  recall')
    for starts in counts:
        tracker = HandTracker(config=TrackerConfig(cascade_starts=starts))
        report = run_experiment(frames, tracker).report()
        base, refined, detection = report['baseline'], report['refined'], report['detection']
        print(f"{starts:6d}  {base['mean_mm']:13.2f} -> {refined['mean_mm']:12.2f}"
              f"  {refined['stretched_fingertips_mm']:19.2f}  {detection['precision']:9.3f}"
              f"  {detection['recall']:6.3f}", flush=True)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
