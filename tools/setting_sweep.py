# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""The accuracy figures of one tracker setting after another, on one live-like set.

    python tools/setting_sweep.py --subjects 1,3,6 --seed 77 --frames-per-gesture 6 \\
        --set segmentation.regrow_reach_mm=160 --set segmentation.regrow_reach_mm=200

Renders the set once (:mod:`live_set`: a body, table and objects behind the hand, both cameras),
then for the shipped settings and for each ``--set SECTION.FIELD=VALUE`` (one override per run,
as ``tools/interleaved_stage_times.py`` takes them) prints the baseline and refined mean,
all-fingertip and stretched-fingertip errors, the stretched-finger detection precision and
recall, and the bench's paired stretched-tip error of the tracker and of the convex-hull peer on
the same masks (:func:`ihpe_ros.bench.compare_peer`). Choose settings on training subjects
(0-7) and confirm them on the held-out subject 8, not the other way round.
"""

from __future__ import annotations

import argparse

import live_set
from interleaved_stage_times import configured_tracker

from ihpe_ros.bench import compare_peer, limit_threads
from ihpe_ros.experiment import run_experiment

KEYS = ('mean_mm', 'all_fingertips_mm', 'stretched_fingertips_mm')


class _Recorded:
    """A tracker that keeps every result it returns (one pass serves both sets of figures)."""

    def __init__(self, tracker) -> None:
        self.tracker, self.results = tracker, []

    def track_mm(self, depth_mm, intrinsics):
        result = self.tracker.track_mm(depth_mm, intrinsics)
        self.results.append(result)
        return result


def measure(tracker, frames: list) -> str:
    """One line of figures for a tracker on the frames (each frame tracked once)."""
    recorded = _Recorded(tracker)
    report = run_experiment(frames, recorded).report()
    base, refined, det = report['baseline'], report['refined'], report['detection']
    peer = compare_peer(frames, recorded.results)
    errors = '  '.join(f'{k[:-3]} {base[k]:.2f} -> {refined[k]:.2f}' for k in KEYS)
    ours, theirs = peer['tracker_mean_mm'], peer['peer_mean_mm']
    return (f'hands {report["hand_found"]}/{report["frames"]}  {errors}  detection '
            f'{det["precision"]:.3f} / {det["recall"]:.3f}  paired tips {ours:.2f} vs peer '
            f'{theirs:.2f} mm (ratio {ours / theirs:.3f})')


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    live_set.add_arguments(parser)
    parser.add_argument('--set', action='append', default=[], metavar='SECTION.FIELD=VALUE')
    args = parser.parse_args(argv)
    frames = list(live_set.frames(args))
    with limit_threads(1):
        for override in [None, *args.set]:
            tracker = configured_tracker(args.models, [] if override is None else [override])
            print(f'{override or "shipped settings"}: {measure(tracker, frames)}', flush=True)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
