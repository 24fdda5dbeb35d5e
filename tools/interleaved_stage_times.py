# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Per-stage time of two tracker configurations, alternated frame by frame in one process.

On a shared machine whose speed drifts from minute to minute, two separate ``ihpe-ros bench``
runs differ by more than a small change costs. Here both configurations track the same
``ihpe-ros bench`` frames, one frame each in turn (the order swapped every pass), so drift hits
both alike; the medians of their per-stage timings are printed side by side.

    python tools/interleaved_stage_times.py --b-models /tmp/old_models \\
        --b-set segmentation.regrow_reach_mm=120 --b-set fingers.bridge_gap_px=0

``--X-set SECTION.FIELD=VALUE`` overrides one field of the ``TrackerConfig`` section
(``segmentation``, ``fingers``, ``voting``) for configuration X; a ``fingers`` override also
applies to the verifier's loose candidate detector. Single-threaded like the bench.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses

import numpy as np

from ihpe_ros.bench import _frames, limit_threads
from ihpe_ros.tracker import HandTracker


def configured_tracker(model_dir: str | None, overrides: list[str]) -> HandTracker:
    """A tracker from ``model_dir`` (None: the shipped models) with ``SECTION.FIELD=VALUE``s."""
    tracker = HandTracker(model_dir=model_dir)
    sections: dict[str, dict] = {}
    for item in overrides:
        key, _, value = item.partition('=')
        section, _, name = key.partition('.')
        sections.setdefault(section, {})[name] = ast.literal_eval(value)
    config = tracker.config
    for section, changes in sections.items():
        config = dataclasses.replace(
            config, **{section: dataclasses.replace(getattr(config, section), **changes)})
    tracker.config = config
    if 'fingers' in sections and tracker.verifier is not None:
        tracker.verifier.candidate_params = dataclasses.replace(
            tracker.verifier.candidate_params, **sections['fingers'])
    return tracker


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    for x in 'ab':
        parser.add_argument(f'--{x}-models', default=None, help='model folder (default shipped)')
        parser.add_argument(f'--{x}-set', action='append', default=[],
                            metavar='SECTION.FIELD=VALUE')
    parser.add_argument('--frames', type=int, default=150)
    parser.add_argument('--passes', type=int, default=4)
    parser.add_argument('--resolution', default='320x240', choices=('320x240', '640x480'))
    args = parser.parse_args(argv)
    with limit_threads(1):
        trackers = {'a': configured_tracker(args.a_models, args.a_set),
                    'b': configured_tracker(args.b_models, args.b_set)}
        frames = _frames(args.resolution, args.frames, 0)
        times: dict[str, dict[str, list[float]]] = {'a': {}, 'b': {}}
        for k in range(args.passes):
            order = 'ab' if k % 2 == 0 else 'ba'
            for frame in frames:
                for x in order:
                    result = trackers[x].track_mm(frame.depth_mm, frame.intrinsics)
                    for stage, ms in result.timings_ms.items():
                        times[x].setdefault(stage, []).append(ms)
    print(f'{args.frames} frames at {args.resolution}, {args.passes} passes, medians in ms')
    for stage in times['a']:
        a = float(np.median(times['a'][stage]))
        b = float(np.median(times['b'].get(stage, [np.nan])))
        print(f'{stage:<20s} a {a:7.3f}  b {b:7.3f}  a - b {a - b:+.3f}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
