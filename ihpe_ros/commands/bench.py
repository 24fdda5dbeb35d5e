# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""``ihpe-ros bench``: time every stage of the tracker and compare it with its peers."""

from __future__ import annotations

import argparse
import sys

from ihpe_ros.commands import nonnegative_int, positive_int, seconds

HELP = ('benchmark the tracker per stage at 320x240 and 640x480 (single-threaded by default), '
        'against scikit-learn predict, the convex-hull peer and bag replay')


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--frames', type=positive_int, default=150, metavar='N',
                        help='synthetic frames per resolution (default: 150, as in the README)')
    parser.add_argument('--json', default=None, metavar='OUT',
                        help='also write the report as JSON')
    parser.add_argument('--models', default=None, metavar='DIR',
                        help='model folder (default: the shipped models)')
    parser.add_argument('--threads', type=positive_int, default=1, metavar='N',
                        help='BLAS/OpenMP/OpenCV threads (default: 1, one core)')
    parser.add_argument('--seed', type=nonnegative_int, default=0,
                        help='seed of the synthetic frames')
    parser.add_argument('--replay-seconds', type=seconds, default=3.5, metavar='S',
                        help='length of the sample bag replayed at 30 frames/s (0: skip)')
    parser.add_argument('--no-sklearn', action='store_true',
                        help='skip the scikit-learn comparison')
    parser.add_argument('--cascade-starts', type=int, default=1, metavar='K',
                        help='initial palms of the cascade (TrackerConfig.cascade_starts, '
                             '1 to 9; default: 1, the shipped setting)')
    parser.add_argument('--repeats', type=positive_int, default=3, metavar='R',
                        help='passes over the frames: the headline figures pool them, each '
                             "frame's best is reported beside (default: 3; 1: one pass)")


def run(args: argparse.Namespace) -> int:
    import os

    from ihpe_ros.errors import IhpeError

    # Before numpy is imported (when it is not yet): BLAS/OpenMP read these once, at load time.
    for name in ('OMP_NUM_THREADS', 'OPENBLAS_NUM_THREADS', 'MKL_NUM_THREADS'):
        os.environ[name] = str(args.threads)
    from ihpe_ros.cascade import MAX_STARTS  # (imports numpy: after the thread settings)

    if not 1 <= args.cascade_starts <= MAX_STARTS:
        raise IhpeError(f'--cascade-starts must be 1 to {MAX_STARTS}, got {args.cascade_starts}')
    from ihpe_ros.bench import format_report, run_bench, to_json

    report = run_bench(args.models, frames=args.frames, seed=args.seed, threads=args.threads,
                       replay_seconds=args.replay_seconds, sklearn=not args.no_sklearn,
                       repeats=args.repeats, cascade_starts=args.cascade_starts,
                       progress=lambda text: print(f'... {text}', file=sys.stderr, flush=True))
    print(format_report(report))
    if args.json:
        with open(args.json, 'w', encoding='utf-8') as stream:
            stream.write(to_json(report) + '\n')
    return 0
