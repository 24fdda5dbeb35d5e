# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Fit ``VotingParams.axial_shift_mm`` / ``axial_shift_per_px`` on training subjects only.

Runs the tracker without the shift on synthetic frames of the given subjects, keeps the refined
PIP, DIP and TIP of every finger detected stretched that truly is, and for each joint fits the
shift along the finger (PIP -> TIP of the estimate) as ``a + b * pixel_mm`` (pixel size at the
joint's depth) by least squares on the along-finger residuals (those within 15 mm: the gross
misses would only pull it). Prints the errors before and after and the tuples for
``VotingParams``.

    python tools/calibrate_voting.py --subjects 0-7 --frames-per-gesture 4 --seed 4242
"""

from __future__ import annotations

import argparse
import dataclasses
import json

import numpy as np

from ihpe_ros.commands.train import parse_subjects
from ihpe_ros.joints import FINGER_JOINTS
from ihpe_ros.synth import generate_camera_mix
from ihpe_ros.tracker import HandTracker, TrackerConfig
from ihpe_ros.voting import VotingParams

JOINT_NAMES = ('PIP', 'DIP', 'TIP')


def collect(tracker: HandTracker, frames) -> dict[str, tuple[np.ndarray, ...]]:
    """Per joint kind: estimates, truths, unit finger axes (N, 3) mm, and pixel sizes (N,) mm."""
    out = {name: ([], [], [], []) for name in JOINT_NAMES}
    for frame in frames:
        result = tracker.track_mm(frame.depth_mm.astype(np.float32), frame.intrinsics)
        if not result.hand:
            continue
        factor = tracker.config.decimation_for(frame.intrinsics)
        focal = 0.5 * (frame.intrinsics.fx + frame.intrinsics.fy) / factor
        for finger in np.flatnonzero(result.stretched & np.asarray(frame.stretched, bool)):
            chain = FINGER_JOINTS[finger, 1:]
            est = result.joints_mm[chain].astype(np.float64)
            axis = est[2] - est[0]
            length = np.linalg.norm(axis)
            if length < 1e-6:
                continue
            for k, name in enumerate(JOINT_NAMES):
                if result.refined[chain[k]]:
                    for column, value in zip(out[name], (est[k], frame.joints_mm[chain[k]],
                                                         axis / length, est[k, 2] / focal)):
                        column.append(value)
    return {name: tuple(np.asarray(v, np.float64) for v in lists)
            for name, lists in out.items()}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--subjects', default='0-7')
    parser.add_argument('--frames-per-gesture', type=int, default=4)
    parser.add_argument('--seed', type=int, default=4242)
    parser.add_argument('--models', default=None)
    args = parser.parse_args()
    subjects = parse_subjects(args.subjects)
    if '8' in subjects:
        parser.error('subject 8 is the held-out test subject: calibrate on training subjects')
    config = TrackerConfig(voting=dataclasses.replace(
        VotingParams(), axial_shift_mm=(0.0, 0.0, 0.0), axial_shift_per_px=(0.0, 0.0, 0.0)))
    tracker = HandTracker(args.models, config=config)
    frames, _ = generate_camera_mix(subjects, args.frames_per_gesture, args.seed,
                                    cameras='both', scene=True)
    data = collect(tracker, frames)
    best = {}
    for name, (est, truth, axis, pixel_mm) in data.items():
        residual = np.sum((truth - est) * axis, axis=1)
        use = np.abs(residual) < 15.0
        design = np.column_stack([np.ones(use.sum()), pixel_mm[use]])
        (a, b), *_ = np.linalg.lstsq(design, residual[use], rcond=None)
        moved = est + (a + b * pixel_mm)[:, None] * axis
        before = np.linalg.norm(est - truth, axis=1)
        after = np.linalg.norm(moved - truth, axis=1)
        best[name] = {'n': int(len(est)), 'shift_mm': round(float(a), 2),
                      'shift_per_px': round(float(b), 2),
                      'mean_mm_before': float(before.mean()), 'mean_mm_after': float(after.mean()),
                      'median_mm_before': float(np.median(before)),
                      'median_mm_after': float(np.median(after))}
    print(json.dumps(best, indent=1))
    print('axial_shift_mm =', tuple(best[name]['shift_mm'] for name in JOINT_NAMES))
    print('axial_shift_per_px =', tuple(best[name]['shift_per_px'] for name in JOINT_NAMES))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
