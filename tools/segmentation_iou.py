# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Segmentation against the synthetic ground-truth masks: IoU per frame, as the tracker runs it.

    python tools/segmentation_iou.py --subjects 8 --frames-per-gesture 8 --seed 8008

Frames are rendered with scenes (body, table, objects), half from the MSRA camera and half from
random RealSense-like 640x480 cameras, decimated as the tracker does, and segmented with the
default parameters. Prints frames, hands found, mean IoU, the fraction with IoU >= 0.5, and the
median and p99 time per call.
"""

from __future__ import annotations

import argparse
import json
import time

import cv2
import numpy as np

from ihpe_ros.commands.train import parse_subjects
from ihpe_ros.segmentation import segment_hand
from ihpe_ros.synth import generate_camera_mix
from ihpe_ros.tracker import TrackerConfig, decimate


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--subjects', default='8')
    parser.add_argument('--frames-per-gesture', type=int, default=8)
    parser.add_argument('--seed', type=int, default=8008)
    args = parser.parse_args()
    cv2.setNumThreads(1)
    frames, _ = generate_camera_mix(parse_subjects(args.subjects), args.frames_per_gesture,
                                    args.seed, cameras='both', scene=True)
    config = TrackerConfig()
    ious, times, found = [], [], 0
    for frame in frames:
        depth, intr, mask = frame.depth_mm.astype(np.float32), frame.intrinsics, frame.mask
        factor = config.decimation_for(intr)
        if factor > 1:                      # as HandTracker does: every factor-th pixel
            depth, intr = decimate(depth, intr, factor)
            mask = mask[::factor, ::factor]
        depth[~np.isfinite(depth) | (depth < 0)] = 0.0
        t0 = time.perf_counter()
        segment = segment_hand(depth, intr)
        times.append((time.perf_counter() - t0) * 1e3)
        found += int(segment.found)
        union = (segment.mask | mask).sum() if segment.found else mask.sum()
        ious.append(float((segment.mask & mask).sum() / max(union, 1)) if segment.found else 0.0)
    iou = np.asarray(ious)
    print(json.dumps({'frames': len(iou), 'found': found, 'mean_iou': round(float(iou.mean()), 4),
                      'iou_at_least_0.5': round(float((iou >= 0.5).mean()), 4),
                      'median_ms': round(float(np.median(times)), 3),
                      'p99_ms': round(float(np.percentile(times, 99)), 3)}, indent=1))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
