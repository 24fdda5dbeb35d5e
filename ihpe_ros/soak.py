# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Soak benchmark: many frames through the tracker node's logic; memory and per-frame time trend.

Run as ``python -m ihpe_ros.soak --frames 20000 [--models DIR] [--json]``.

A pool of synthetic depth frames (a scripted hand motion in front of a scene, with sensor noise,
some frames with the hand removed and some undecodable messages mixed in) is encoded as
``sensor_msgs/Image`` messages (rosbags' Jazzy classes) and fed, cycling, through
:meth:`ihpe_ros.ros.node_core.TrackerCore.process` — the path ``ihpe-ros replay`` runs for every
frame, including building the output messages and the periodic diagnostics. Reported:

* resident set size (RSS) after warm-up and at the end, and its growth, MB;
* median per-frame time of the first and the last 10 % of frames (after warm-up), ms, and their
  ratio;
* frames, hands found and rejections per reason.

Only numpy, OpenCV and the package are needed (no ROS); ``rosbags`` for the message classes.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ['SoakResult', 'main', 'rss_mb', 'soak']


def rss_mb() -> float:
    """Current resident set size of this process, MB (peak RSS where /proc is missing)."""
    try:
        with open('/proc/self/status', encoding='ascii') as stream:
            for line in stream:
                if line.startswith('VmRSS:'):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    import resource
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / (1024.0 * 1024.0) if sys.platform == 'darwin' else peak / 1024.0


class SoakResult(dict):
    """The figures of one soak run (a dict, JSON-serialisable)."""

    def text(self) -> str:
        rej = ', '.join(f'{k}: {v}' for k, v in sorted(self['rejected'].items())) or 'none'
        return '\n'.join([
            f'soak: {self["frames"]} frames ({self["warmup_frames"]} warm-up) in '
            f'{self["wall_s"]:.1f} s, {self["hands"]} hands, rejected {rej}',
            f'  RSS after warm-up {self["rss_after_warmup_mb"]:.1f} MB, at the end '
            f'{self["rss_end_mb"]:.1f} MB, growth {self["rss_growth_mb"]:+.1f} MB '
            f'(max {self["rss_max_mb"]:.1f} MB)',
            f'  per-frame time median: first 10 % {self["first_decile_median_ms"]:.2f} ms, '
            f'last 10 % {self["last_decile_median_ms"]:.2f} ms, ratio '
            f'{self["time_ratio_last_first"]:.3f}',
        ])


def _frame_pool(pool: int, seed: int) -> tuple[list[Any], Any]:
    """``pool`` Image messages and one CameraInfo of a synthetic hand sequence."""
    from ihpe_ros.ros.image_codec import encode_depth
    from ihpe_ros.ros.messages import RosbagsFactory
    from ihpe_ros.synth.bag_export import BAG_INTRINSICS
    from ihpe_ros.synth.engine import render_frame
    from ihpe_ros.synth.hand import subject_shape
    from ihpe_ros.synth.sensor import SensorModel
    from ihpe_ros.synth.sequences import script_sequence

    f = RosbagsFactory()
    intr = BAG_INTRINSICS
    shape = subject_shape(seed % 9)
    rng = np.random.default_rng(seed)
    frames, _ = script_sequence('wave', shape, pool / 30.0, 30.0, rng)
    first = frames[0].pose
    anchor = first.rotation @ np.array([0.0, 0.5 * shape.mcp_mm[1, 1], 0.0]) \
        + first.translation_mm
    msgs = []
    for i, sf in enumerate(frames[:pool]):
        frame = render_frame(shape, sf.pose, intr, np.random.default_rng([seed, i]),
                             scene=seed, sensor=SensorModel(), gesture='wave', name=str(i),
                             scene_anchor_mm=anchor)
        depth = frame.depth_mm.astype(np.float64)
        if i % 10 == 9:  # no hand: only far background
            depth[depth < 900] = 0
        encoding = '32FC1' if i % 3 == 1 else '16UC1'
        fields = encode_depth(depth, encoding,
                              bigendian=i % 4 == 3)
        if i % 25 == 24:  # an undecodable frame (wrong data length)
            fields['data'] = fields['data'][:-7]
        fields['data'] = f.uint8_array(fields['data'])
        msgs.append(fields)
    info = f.new('sensor_msgs/msg/CameraInfo', width=intr.width, height=intr.height,
                 k=intr.k_matrix().reshape(-1).astype(float))
    return msgs, info


def _image(factory: Any, fields: dict, stamp_ns: int) -> Any:
    stamp = factory.new('builtin_interfaces/msg/Time', sec=stamp_ns // 10**9,
                        nanosec=stamp_ns % 10**9)
    header = factory.new('std_msgs/msg/Header', stamp=stamp, frame_id='camera_depth_optical_frame')
    return factory.new('sensor_msgs/msg/Image', header=header, **fields)


def soak(frames: int = 20000, models: str | Path | None = None, pool: int = 120,
         warmup: int | None = None, seed: int = 5, tracker: Any = None,
         progress: bool = False) -> SoakResult:
    """Run ``frames`` frames through :class:`~ihpe_ros.ros.node_core.TrackerCore`.

    Parameters
    ----------
    frames : int
        Frames to process after warm-up.
    models : path, optional
        Tracker model folder (default: the shipped models); ignored when ``tracker`` is given.
    pool : int
        Distinct synthetic frames, cycled.
    warmup : int, optional
        Frames processed before the first RSS reading (default ``min(500, frames // 10)``,
        at least one pass over the pool).
    seed : int
    tracker : object with ``track_mm(depth_mm, intrinsics)``, optional
        Instead of ``HandTracker(models)``.
    progress : bool
        A line on stderr every 10 %.

    Returns
    -------
    SoakResult
    """
    from ihpe_ros.ros.messages import RosbagsFactory

    if frames < 10:
        raise ValueError(f'a soak needs at least 10 frames, got {frames}')
    if warmup is not None and warmup < 0:
        raise ValueError(f'warmup must be at least 0 frames, got {warmup}')
    factory = RosbagsFactory()
    core = _soak_core(factory, tracker, models)
    pool_msgs, info = _frame_pool(pool, seed)
    warmup = _warmup_frames(warmup, len(pool_msgs), frames)
    stream = _FrameStream(core, factory, pool_msgs, info)
    measured = _Measurements(frames, progress)
    start = time.perf_counter()
    for n in range(warmup + frames):
        if n == warmup:
            rss_warm, hands0 = _end_warmup(core)
        elapsed_ms = stream.feed(n)
        if n >= warmup:
            measured.add(n - warmup, elapsed_ms)
    return _soak_result(core, measured, rss_warm, hands0, warmup, len(pool_msgs), start)


def _soak_core(factory: Any, tracker: Any, models: str | Path | None) -> Any:
    """A default-settings TrackerCore around ``tracker`` (default: ``HandTracker(models)``)."""
    from ihpe_ros.ros.node_core import NodeConfig, TrackerCore

    if tracker is None:
        from ihpe_ros.tracker import HandTracker
        tracker = HandTracker(models)
    return TrackerCore(factory, tracker=tracker, config=NodeConfig())


def _warmup_frames(warmup: int | None, pool: int, frames: int) -> int:
    """The warm-up frame count: as given, else ``min(500, frames // 10)`` but at least ``pool``."""
    return max(pool, min(500, frames // 10)) if warmup is None else int(warmup)


def _end_warmup(core: Any) -> tuple[float, int]:
    """End the warm-up: the RSS now (MB) and the hands found so far; rejections restart at 0."""
    rss_warm = rss_mb()
    core.stats.rejected.clear()
    return rss_warm, core.stats.hands


class _FrameStream:
    """The pool's messages fed, cycling, to a core as a 30 Hz stream.

    A CameraInfo comes before frames 0, 30, 60 ... and diagnostics follow a frame when a stream
    second has passed since the last. Stream time (``t_ns``) starts at 2026-01-01 00:00 UTC, ns.
    """

    period_ns = 33_333_333
    start_ns = 1_767_225_600_000_000_000

    def __init__(self, core: Any, factory: Any, pool_msgs: list[dict], info: Any) -> None:
        self.core, self.factory, self.pool_msgs, self.info = core, factory, pool_msgs, info
        self.t_ns = self.start_ns
        self.last_diag_ns = self.start_ns
        core.start_window(self.t_ns)

    def feed(self, n: int) -> float:
        """Feed frame ``n`` (with its CameraInfo and diagnostics, if due); its wall time, ms."""
        self.t_ns += self.period_ns
        t0 = time.perf_counter()
        if n % 30 == 0:
            self.core.on_camera_info(self.info)
        self.core.process(_image(self.factory, self.pool_msgs[n % len(self.pool_msgs)], self.t_ns))
        if self.t_ns - self.last_diag_ns >= 10**9:
            self.core.diagnostics(self.t_ns, 'soak')
            self.last_diag_ns = self.t_ns
        return (time.perf_counter() - t0) * 1e3


class _Measurements:
    """Per-frame times after warm-up, RSS samples (50 over the run) and the progress lines."""

    def __init__(self, frames: int, progress: bool) -> None:
        self.frames, self.progress = frames, progress
        self.times_ms = np.zeros(frames, np.float64)
        self.rss_samples_mb: list[float] = []

    def add(self, i: int, elapsed_ms: float) -> None:
        """Record measured frame ``i``'s time; sample the RSS and print progress when due."""
        self.times_ms[i] = elapsed_ms
        if i % max(1, self.frames // 50) == 0:
            self.rss_samples_mb.append(rss_mb())
        if self.progress and i % max(1, self.frames // 10) == 0:
            print(f'soak: {i}/{self.frames} frames, RSS {rss_mb():.1f} MB', file=sys.stderr)


def _soak_result(core: Any, measured: _Measurements, rss_warm: float, hands0: int,
                 warmup: int, pool: int, start: float) -> SoakResult:
    """The run's figures: RSS now and its growth, first and last 10 % median times, counts.

    ``start`` is the run's ``time.perf_counter()`` start, s.
    """
    times = measured.times_ms
    rss_end = rss_mb()
    measured.rss_samples_mb.append(rss_end)
    decile = max(1, measured.frames // 10)
    first = float(np.median(times[:decile]))
    last = float(np.median(times[-decile:]))
    return SoakResult(
        frames=measured.frames, warmup_frames=warmup, pool=pool,
        wall_s=time.perf_counter() - start,
        hands=core.stats.hands - hands0, rejected=dict(core.stats.rejected),
        rss_after_warmup_mb=rss_warm, rss_end_mb=rss_end, rss_growth_mb=rss_end - rss_warm,
        rss_max_mb=max(measured.rss_samples_mb),
        first_decile_median_ms=first, last_decile_median_ms=last,
        time_ratio_last_first=last / first if first > 0 else float('nan'),
        mean_ms=float(times.mean()), p99_ms=float(np.percentile(times, 99)))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='python -m ihpe_ros.soak', description=__doc__.split(
        '\n')[0])
    parser.add_argument('--frames', type=int, default=20000, help='frames after warm-up')
    parser.add_argument('--models', metavar='DIR', default=None,
                        help='tracker model folder (default: the shipped models)')
    parser.add_argument('--pool', type=int, default=120, help='distinct synthetic frames')
    parser.add_argument('--warmup', type=int, default=None, help='warm-up frames')
    parser.add_argument('--seed', type=int, default=5)
    parser.add_argument('--json', action='store_true', help='print the figures as JSON')
    parser.add_argument('--quiet', action='store_true', help='no progress lines')
    args = parser.parse_args(argv)
    from ihpe_ros.bench import limit_threads
    from ihpe_ros.errors import IhpeError
    try:
        with limit_threads(1):      # one core, as the bench and the node's figures
            result = soak(args.frames, args.models, pool=args.pool, warmup=args.warmup,
                          seed=args.seed, progress=not args.quiet)
    except (IhpeError, ValueError) as err:
        print(f'ihpe_ros.soak: {err}', file=sys.stderr)
        return 2
    print(json.dumps(result, indent=1, sort_keys=True) if args.json else result.text())
    return 0


if __name__ == '__main__':  # pragma: no cover
    sys.exit(main())
