# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""The tracker's accuracy on live-like frames rendered by cameras of other resolutions.

    python tools/resolution_check.py --camera 640x480:385.2 --camera 848x480:421 \\
        --seed 8008 --seed 9009 [--frames-per-gesture 8] [--max-width 320] [--no-noise]

Each ``--camera WxH:F`` renders the held-out subject 8 with a body, table and objects behind the
hand (``generate_frames(..., scene=True)``) through a camera of that size and focal length
(principal point at the centre), and prints the baseline and refined mean errors, the refined
all-fingertip and stretched-fingertip errors, the median of the per-frame mean joint errors
(robust to the few frames where the hand is lost) and the stretched-finger detection's precision
and recall. ``--max-width`` sets the tracker's ``TrackerConfig.max_width`` (the width it
decimates wider images to, by an integer factor, but not below a focal length of
``TrackerConfig.min_focal_px``).
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from ihpe_ros.bench import limit_threads
from ihpe_ros.camera import Intrinsics
from ihpe_ros.experiment import run_experiment
from ihpe_ros.synth import generate_frames
from ihpe_ros.tracker import HandTracker


def parse_camera(text: str) -> Intrinsics:
    """``'848x480:421'`` -> the camera of that size and focal length, centred."""
    size, _, focal = text.partition(':')
    width, _, height = size.partition('x')
    w, h, f = int(width), int(height), float(focal)
    return Intrinsics(f, f, (w - 1) / 2.0, (h - 1) / 2.0, w, h)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--camera', action='append', required=True, metavar='WxH:F')
    parser.add_argument('--seed', type=int, action='append', default=None)
    parser.add_argument('--frames-per-gesture', type=int, default=8)
    parser.add_argument('--max-width', type=int, default=None)
    parser.add_argument('--no-noise', action='store_true',
                        help='render without the sensor model (no noise, dropout or quantisation)')
    args = parser.parse_args(argv)
    with limit_threads(1):
        tracker = HandTracker()
        if args.max_width is not None:
            tracker.config = dataclasses.replace(tracker.config, max_width=args.max_width)
        for seed in args.seed or [8008]:
            for text in args.camera:
                frames = list(generate_frames(['8'], args.frames_per_gesture, seed, scene=True,
                                              intrinsics=parse_camera(text),
                                              noise=not args.no_noise))
                result = run_experiment(frames, tracker)
                report = result.report()
                truth = np.stack([f.joints_mm for f in frames])
                per_frame = np.linalg.norm(result.refined_mm - truth, axis=-1).mean(axis=1)
                base, ref, det = report['baseline'], report['refined'], report['detection']
                print(f'seed {seed} camera {text}: hands {report["hand_found"]}/'
                      f'{report["frames"]}, mean {base["mean_mm"]:.1f} -> {ref["mean_mm"]:.1f} '
                      f'mm, '
                      f'fingertips {ref["all_fingertips_mm"]:.1f}, stretched fingertips '
                      f'{ref["stretched_fingertips_mm"]:.1f}, median frame '
                      f'{np.nanmedian(per_frame):.1f} mm, detection {det["precision"]:.2f} / '
                      f'{det["recall"]:.2f}', flush=True)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
