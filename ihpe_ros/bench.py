# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""The speed benchmark behind ``ihpe-ros bench`` (issue 7).

On synthetic frames (fixed seed) at 320x240 and 640x480 it times every stage of the node's path
-- image decode, segmentation, cascade, finger detection, voting, message encode -- and end to
end, and in the same run, on the same frames:

* the same forests evaluated by scikit-learn's ``predict`` and by :class:`CompactForest`
  (the scikit-learn forests are rebuilt node for node from the model files, and their outputs
  are checked to agree);
* the classical OpenCV convex-hull peer (:mod:`ihpe_ros.convex_hull_peer`): its speed and its
  stretched-fingertip error next to the tracker's;
* ``ihpe-ros replay`` throughput on a sample bag, run in a child process whose peak RSS is the
  node-like memory figure.

It is a benchmark, not a test: nothing here asserts a time. Figures depend on the machine's load.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import resource
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ['RESOLUTIONS', 'STAGES', 'bench_replay', 'compare_peer', 'compare_sklearn',
           'format_report', 'limit_threads', 'run_bench', 'set_thread_env', 'sklearn_forests',
           'summarise', 'time_tracker', 'to_json']

#: Stages reported per resolution, in pipeline order ('end_to_end' = decode + track + encode).
STAGES = ('decode', 'segmentation', 'cascade', 'finger_detection', 'voting', 'encode',
          'track_total', 'end_to_end')

#: Resolution name -> camera passed to :func:`ihpe_ros.synth.generate_frames`.
RESOLUTIONS = ('320x240', '640x480')

_THREAD_VARS = ('OMP_NUM_THREADS', 'OPENBLAS_NUM_THREADS', 'MKL_NUM_THREADS')


# ---------------------------------------------------------------------------------- helpers
def set_thread_env(threads: int) -> None:
    """Set the BLAS/OpenMP thread variables (effective only before numpy is first imported)."""
    for name in _THREAD_VARS:
        os.environ[name] = str(int(threads))


@contextlib.contextmanager
def limit_threads(threads: int) -> Iterator[None]:
    """Limit BLAS/OpenMP (threadpoolctl, when installed) and OpenCV to ``threads`` threads."""
    import cv2

    previous = cv2.getNumThreads()
    cv2.setNumThreads(int(threads))
    limiter: Any = contextlib.nullcontext()
    try:
        from threadpoolctl import threadpool_limits
        limiter = threadpool_limits(limits=int(threads))
    except ImportError:   # optional: the environment variables then do the job
        pass
    try:
        with limiter:
            yield
    finally:
        cv2.setNumThreads(previous)


def summarise(values_ms: list[float] | np.ndarray) -> dict[str, float]:
    """Median, p90, p99, mean (ms) and count of a list of durations; NaN figures when empty."""
    v = np.asarray(values_ms, dtype=np.float64)
    if v.size == 0:
        return {'median_ms': math.nan, 'p90_ms': math.nan, 'p99_ms': math.nan,
                'mean_ms': math.nan, 'n': 0}
    p50, p90, p99 = np.percentile(v, [50, 90, 99])
    return {'median_ms': float(p50), 'p90_ms': float(p90), 'p99_ms': float(p99),
            'mean_ms': float(v.mean()), 'n': int(v.size)}


def _peak_rss_mb() -> float:
    """This process's peak resident set size, MiB: ``VmHWM`` where /proc has it
    (``ru_maxrss`` survives exec, so it may be a parent's), else ``ru_maxrss`` (kB on Linux,
    bytes on macOS)."""
    try:
        with open('/proc/self/status', encoding='ascii') as status:
            for line in status:
                if line.startswith('VmHWM:'):
                    return int(line.split()[1]) / 1024.0
    except (OSError, ValueError, IndexError):
        pass
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / (1024.0 * 1024.0) if sys.platform == 'darwin' else peak / 1024.0


def _model_bytes(model_dir: Path) -> int:
    return int(sum(p.stat().st_size for p in Path(model_dir).iterdir() if p.is_file()))


def _frames(resolution: str, n: int, seed: int) -> list:
    """``n`` synthetic frames of held-out subject 8 with a scene, cycling through the gestures."""
    from ihpe_ros.camera import MSRA_INTRINSICS
    from ihpe_ros.synth import GESTURES, REALSENSE, generate_frames

    intrinsics = MSRA_INTRINSICS if resolution == '320x240' else REALSENSE
    per_gesture = max(1, math.ceil(n / len(GESTURES)))
    frames = list(generate_frames(['8'], per_gesture, seed, scene=True, intrinsics=intrinsics))
    # generate_frames goes gesture by gesture: interleave so that a short run sees many gestures.
    order = sorted(range(len(frames)), key=lambda i: (i % per_gesture, i // per_gesture))
    return [frames[i] for i in order[:n]]


def _image_message(factory: Any, frame: Any, index: int) -> Any:
    """A 16UC1 ``sensor_msgs/Image`` (rosbags class) of a frame, as a camera driver sends it."""
    from ihpe_ros.ros.image_codec import encode_depth

    fields = encode_depth(frame.depth_mm, '16UC1')
    stamp = factory.new('builtin_interfaces/msg/Time', sec=1_700_000_000 + index, nanosec=0)
    header = factory.new('std_msgs/msg/Header', stamp=stamp, frame_id='camera_depth_optical_frame')
    data = factory.uint8_array(fields.pop('data'))
    return factory.new('sensor_msgs/msg/Image', header=header, data=data, **fields)


# ---------------------------------------------------------------------------------- tracker
def _output_messages(msgs: Any, factory: Any, image: Any, result: Any) -> tuple:
    """The node's three output messages of a result, stamped as the input image.

    ``msgs`` is :mod:`ihpe_ros.ros.messages`, imported by the caller once (not in the timed loop).
    """
    stamp = msgs.Stamp.of(image)
    return (msgs.joints_pose_array(factory, stamp, result),
            msgs.fingertip_markers(factory, stamp, result),
            msgs.skeleton_markers(factory, stamp, result))


def time_tracker(tracker: Any, frames: list, factory: Any, warmup: int = 3,
                 repeats: int = 1) -> dict:
    """Time the node's path on every frame: decode -> ``track_mm`` -> the three output messages.

    The stages are timed on the first pass over the frames. With ``repeats > 1`` the frames are
    run ``repeats - 1`` more times, end to end only, and ``best_of`` summarises each frame's
    fastest pass: what the frames cost without the host's interruptions (a busy machine adds
    them to single passes at random, most visibly to the p99).

    Returns
    -------
    dict
        ``stages`` (stage -> :func:`summarise` dict), ``fps`` (1000 / median end to end),
        ``throughput_fps`` (frames / summed end-to-end time), ``hands`` (frames with a hand),
        ``results`` (list of TrackResult, frame order), ``all_passes`` (:func:`summarise` of
        every pass's end-to-end frame times, plus ``repeats`` and ``fps``), and with
        ``repeats > 1`` ``best_of`` (:func:`summarise` of the per-frame best end-to-end time,
        plus ``repeats`` and ``fps``).
    """
    from ihpe_ros.ros import messages as msgs
    from ihpe_ros.ros.image_codec import decode_depth

    images = [_image_message(factory, f, i) for i, f in enumerate(frames)]
    for k in range(min(warmup, len(frames))):
        tracker.track_mm(decode_depth(images[k]), frames[k].intrinsics)
    times: dict[str, list[float]] = {name: [] for name in STAGES}
    results = []
    for frame, image in zip(frames, images):
        t0 = time.perf_counter()
        depth = decode_depth(image)
        t1 = time.perf_counter()
        result = tracker.track_mm(depth, frame.intrinsics)
        t2 = time.perf_counter()
        _output_messages(msgs, factory, image, result)
        t3 = time.perf_counter()
        times['decode'].append((t1 - t0) * 1e3)
        times['track_total'].append((t2 - t1) * 1e3)
        times['encode'].append((t3 - t2) * 1e3)
        times['end_to_end'].append((t3 - t0) * 1e3)
        for name in ('segmentation', 'cascade', 'finger_detection', 'voting'):
            if name in result.timings_ms:
                times[name].append(float(result.timings_ms[name]))
        results.append(result)
    stages = {name: summarise(values) for name, values in times.items()}
    median = stages['end_to_end']['median_ms']
    total_s = float(np.sum(times['end_to_end'])) / 1e3
    out = {
        'stages': stages,
        'fps': 1000.0 / median if median > 0 else math.nan,
        'throughput_fps': len(frames) / total_s if total_s > 0 else math.nan,
        'hands': int(sum(r.hand for r in results)),
        'results': results,
    }
    pooled = list(times['end_to_end'])
    if repeats > 1:
        best = np.asarray(times['end_to_end'], np.float64)
        for _ in range(repeats - 1):
            for k, (frame, image) in enumerate(zip(frames, images)):
                t0 = time.perf_counter()
                result = tracker.track_mm(decode_depth(image), frame.intrinsics)
                _output_messages(msgs, factory, image, result)
                took = (time.perf_counter() - t0) * 1e3
                pooled.append(took)
                best[k] = min(best[k], took)
        out['best_of'] = {**summarise(best), 'repeats': int(repeats)}
        out['best_of']['fps'] = (1000.0 / out['best_of']['median_ms']
                                 if out['best_of']['median_ms'] > 0 else math.nan)
    # Every pass's frame times as samples of one distribution: a p99 over repeats x frames.
    out['all_passes'] = {**summarise(pooled), 'repeats': int(max(repeats, 1))}
    out['all_passes']['fps'] = (1000.0 / out['all_passes']['median_ms']
                                if out['all_passes']['median_ms'] > 0 else math.nan)
    return out


# ---------------------------------------------------------------------------------- sklearn
def sklearn_forests(forest: Any) -> list[tuple[Any, np.ndarray]]:
    """Rebuild a :class:`~ihpe_ros.forest.CompactForest` as scikit-learn forests, node for node.

    Parameters
    ----------
    forest : CompactForest
        Trees stored contiguously (as ``from_sklearn`` and ``stack`` write them).

    Returns
    -------
    list of (ExtraTreesRegressor, ndarray of int)
        One scikit-learn forest per stacked group and the columns of ``X`` it reads: group ``g``
        predicts ``model.predict(X[:, columns])``, the ``g``-th block of ``forest.predict(X)``.
    """
    from sklearn.ensemble import ExtraTreesRegressor
    from sklearn.tree._tree import NODE_DTYPE, Tree

    n_out = forest.n_outputs
    starts = forest.roots.astype(np.int64)
    order = np.argsort(starts)
    bounds = np.r_[starts[order], forest.n_nodes]
    ends = np.empty_like(starts)
    ends[order] = bounds[1:]
    out = []
    for group in range(forest.n_groups):
        trees = np.flatnonzero(forest.tree_group == group)
        split_feats = [forest.feature[s:e][forest.children_left[s:e] >= 0]
                       for s, e in zip(starts[trees], ends[trees])]
        columns = np.unique(np.concatenate(split_feats)) if split_feats else np.zeros(0, int)
        columns = columns if columns.size else np.zeros(1, dtype=np.int64)
        remap = np.zeros(forest.n_features, dtype=np.int64)
        remap[columns] = np.arange(columns.size)
        rng = np.random.default_rng(0)
        model = ExtraTreesRegressor(n_estimators=len(trees), max_depth=1, random_state=0)
        model.fit(rng.random((8, columns.size)), rng.random((8, n_out)))
        for est, t in zip(model.estimators_, trees):
            s, e = int(starts[t]), int(ends[t])
            left = forest.children_left[s:e].astype(np.int64)
            leaf = left < 0
            nodes = np.zeros(e - s, dtype=NODE_DTYPE)
            nodes['left_child'] = np.where(leaf, -1, left - s)
            nodes['right_child'] = np.where(leaf, -1, forest.children_right[s:e] - s)
            nodes['feature'] = np.where(leaf, -2, remap[forest.feature[s:e]])
            nodes['threshold'] = np.where(leaf, -2.0, forest.threshold[s:e].astype(np.float64))
            nodes['n_node_samples'] = 1
            nodes['weighted_n_node_samples'] = 1.0
            values = np.zeros((e - s, n_out, 1), dtype=np.float64)
            rows = forest.leaf_index[s:e][leaf]
            values[leaf, :, 0] = forest.values[rows].astype(np.float64)
            tree = Tree(columns.size, np.ones(n_out, dtype=np.intp), n_out)
            depth = _tree_depth(nodes['left_child'], nodes['right_child'])
            tree.__setstate__({'max_depth': depth, 'node_count': e - s, 'nodes': nodes,
                               'values': values})
            est.tree_ = tree
        out.append((model, columns))
    return out


def _tree_depth(left: np.ndarray, right: np.ndarray) -> int:
    """Number of splits on the longest root-to-leaf path of one tree (root = node 0)."""
    level, depth = np.zeros(1, dtype=np.int64), -1
    while level.size:
        depth += 1
        children = np.concatenate([left[level], right[level]])
        level = children[children >= 0]
    return max(depth, 0)


class _Recorder:
    """Stands in for a CompactForest and keeps a copy of every feature matrix it is given."""

    def __init__(self, forest: Any, store: list) -> None:
        self._forest, self._store = forest, store

    def predict(self, X: np.ndarray) -> np.ndarray:
        self._store.append(np.array(X, dtype=np.float32))
        return self._forest.predict(X)

    def predict_lazy(self, feature_fn: Callable, n_samples: int = 1) -> np.ndarray:
        f = self._forest.n_features
        sample = np.repeat(np.arange(n_samples, dtype=np.intp), f)
        feature = np.tile(np.arange(f, dtype=np.intp), n_samples)
        self._store.append(np.asarray(feature_fn(sample, feature), np.float32).reshape(-1, f))
        return self._forest.predict_lazy(feature_fn, n_samples)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._forest, name)


def _record_features(tracker: Any, frames: list) -> tuple[list[list[np.ndarray]], list]:
    """The feature matrices the tracker's forests see on ``frames`` (cascade stages, voting)."""
    stages = tracker.cascade.palm_stages_ + tracker.cascade.finger_stages_
    stage_x: list[list[np.ndarray]] = [[] for _ in stages]
    voting_x: list[np.ndarray] = []
    originals = [s['forest'] for s in stages]
    voting = tracker.voting.forest_
    try:
        for stage, store in zip(stages, stage_x):
            stage['forest'] = _Recorder(stage['forest'], store)
        tracker.voting.forest_ = _Recorder(voting, voting_x)
        for frame in frames:
            tracker.track_mm(frame.depth_mm, frame.intrinsics)
    finally:
        for stage, forest in zip(stages, originals):
            stage['forest'] = forest
        tracker.voting.forest_ = voting
    return stage_x, voting_x


def _best_of(fn: Callable[[], Any], repeat: int = 3, number: int = 1) -> float:
    """Smallest mean time of ``number`` calls over ``repeat`` rounds, ms."""
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        best = min(best, (time.perf_counter() - t0) / number)
    return best * 1e3


def _sk_predict(models: list[tuple[Any, np.ndarray]], X: np.ndarray) -> np.ndarray:
    return np.concatenate([m.predict(X[:, cols]).reshape(len(X), -1) for m, cols in models],
                          axis=1)


def compare_sklearn(tracker: Any, frames: list, large_batch: int = 4096) -> dict:
    """scikit-learn ``predict`` vs :class:`CompactForest` on the features the tracker computed.

    Per-frame-like: each cascade stage on its one sample per frame, the voting forest on the
    frame's voters (a few hundred pixels), both summed over the frame; large batch: each forest
    on ``large_batch`` samples. ``speedup`` = scikit-learn time / project time (per frame).
    """
    stages = tracker.cascade.palm_stages_ + tracker.cascade.finger_stages_
    stage_x, voting_x = _record_features(tracker, frames)
    forests = [s['forest'] for s in stages] + [tracker.voting.forest_]
    sk_models = [sklearn_forests(f) for f in forests]
    # Agreement check (float32 leaf averages vs scikit-learn's float64): max abs difference.
    max_diff = 0.0
    per_frame_ours = per_frame_sk = 0.0
    n_frames = max(1, len(stage_x[0]))
    for xs, forest, sk in zip(stage_x + [voting_x], forests, sk_models):
        if not xs:
            continue
        pooled = np.concatenate(xs)
        max_diff = max(max_diff, float(np.max(np.abs(forest.predict(pooled)
                                                     - _sk_predict(sk, pooled)))))
        per_frame_ours += sum(_best_of(lambda X=X: forest.predict(X)) for X in xs) / n_frames
        per_frame_sk += sum(_best_of(lambda X=X: _sk_predict(sk, X)) for X in xs) / n_frames
    large_ours = large_sk = 0.0
    for xs, forest, sk in zip(stage_x + [voting_x], forests, sk_models):
        if not xs:
            continue
        pool = np.concatenate(xs)
        X = pool[np.arange(large_batch) % len(pool)]
        large_ours += _best_of(lambda: forest.predict(X), repeat=2)
        large_sk += _best_of(lambda: _sk_predict(sk, X), repeat=2)
    voters = [len(x) for x in voting_x]
    return {
        'per_frame_ms_project': per_frame_ours,
        'per_frame_ms_sklearn': per_frame_sk,
        'speedup': per_frame_sk / per_frame_ours if per_frame_ours > 0 else math.nan,
        'large_batch': large_batch,
        'large_batch_ms_project': large_ours,
        'large_batch_ms_sklearn': large_sk,
        'large_batch_speedup': large_sk / large_ours if large_ours > 0 else math.nan,
        'n_forests': len(forests),
        'voters_median': float(np.median(voters)) if voters else 0.0,
        'max_abs_diff': max_diff,
    }


# ---------------------------------------------------------------------------------- peer
def compare_peer(frames: list, results: list, gate_mm: float = 40.0) -> dict:
    """Stretched-fingertip error of the tracker and of the convex-hull peer on the same frames.

    Frames where the tracker found a hand count (the peer gets the tracker's mask); errors and
    recall are over the fingers the ground truth marks stretched, precision over every tip
    reported, in frames with and without stretched fingers. Both methods are scored by one rule
    (:func:`ihpe_ros.convex_hull_peer.match_tips_one_to_one`): the tips each reports as stretched
    (the tracker: the tip joints of the fingers it flags; the peer: all its tips) are paired one
    to one with the true stretched tips, nearest first, within ``gate_mm``. Per method: the mean
    and median error of the paired tips, the recall (true tips paired) and the precision
    (reported tips paired). Also given: the tracker's named error (its tip joint of every truly
    stretched finger, detected or not, against that finger's true tip), and the peer's
    nearest-tip error without the one-to-one rule.
    """
    from ihpe_ros.convex_hull_peer import (
        convex_hull_fingertips,
        match_tips_one_to_one,
        match_tips_to_truth,
    )
    from ihpe_ros.joints import FINGERTIPS
    from ihpe_ros.segmentation import segment_hand

    tips = np.asarray(FINGERTIPS, dtype=np.intp)
    named, nearest, peer_ms, hull_ms = [], [], [], []
    scored: dict[str, dict[str, list]] = {m: {'errors': [], 'reported': [], 'false': []}
                                          for m in ('tracker', 'peer')}
    for frame, result in zip(frames, results):
        if not result.hand or frame.stretched is None:
            continue
        truth = np.asarray(frame.joints_mm, dtype=np.float64)[tips]
        wanted = np.asarray(frame.stretched, dtype=bool)
        # Frames without a stretched finger count too: every tip reported there is false.
        # The peer's speed on its own: a mask (the same segmentation as the tracker's), then
        # the hull; it is scored on the tracker's own mask, the same pixels.
        t0 = time.perf_counter()
        segment_hand(np.asarray(frame.depth_mm, np.float32), frame.intrinsics)
        t1 = time.perf_counter()
        found = convex_hull_fingertips(result.mask, frame.depth_mm, frame.intrinsics)
        t2 = time.perf_counter()
        peer_ms.append((t2 - t0) * 1e3)
        hull_ms.append((t2 - t1) * 1e3)
        ours = np.asarray(result.joints_mm, np.float64)[tips]
        named.extend(np.linalg.norm(ours[wanted] - truth[wanted], axis=1))
        nearest.extend(match_tips_to_truth(found, truth[wanted]))
        reported = {'tracker': ours[np.asarray(result.stretched, bool)], 'peer': found}
        for method, tips_mm in reported.items():
            match = match_tips_one_to_one(tips_mm, truth[wanted], gate_mm)
            scored[method]['errors'].extend(match.errors_mm)
            scored[method]['reported'].append(len(tips_mm))
            scored[method]['false'].append(match.false_tips)
    out: dict = {'tips': len(named), 'gate_mm': gate_mm, 'peer_ms': summarise(peer_ms),
                 'peer_hull_ms': summarise(hull_ms)}
    for method, acc in scored.items():
        errors = np.asarray(acc['errors'], np.float64)
        paired = errors[np.isfinite(errors)]
        reported, false = int(np.sum(acc['reported'])), int(np.sum(acc['false']))
        out[f'{method}_mean_mm'] = float(paired.mean()) if paired.size else math.nan
        out[f'{method}_median_mm'] = float(np.median(paired)) if paired.size else math.nan
        out[f'{method}_recall'] = float(paired.size / errors.size) if errors.size else math.nan
        out[f'{method}_precision'] = (float((reported - false) / reported) if reported
                                      else math.nan)
    named_a = np.asarray(named, np.float64)
    nearest_a = np.asarray(nearest, np.float64)
    nearest_a = nearest_a[np.isfinite(nearest_a)]
    out['tracker_named_mean_mm'] = float(named_a.mean()) if named_a.size else math.nan
    out['tracker_named_median_mm'] = float(np.median(named_a)) if named_a.size else math.nan
    out['peer_nearest_mean_mm'] = float(nearest_a.mean()) if nearest_a.size else math.nan
    return out


# ---------------------------------------------------------------------------------- replay
_REPLAY_CHILD = '''
import json, sys
from ihpe_ros.replay import replay_bag
from ihpe_ros.tracker import HandTracker, TrackerConfig


class ErrorRecordingTracker:
    """The tracker, remembering the first exception it raised (for the summary)."""

    def __init__(self, tracker):
        self.tracker = tracker
        self.first_error = None

    def track_mm(self, depth_mm, intrinsics):
        try:
            return self.tracker.track_mm(depth_mm, intrinsics)
        except Exception as err:
            self.first_error = self.first_error or repr(err)
            raise


from ihpe_ros.bench import _peak_rss_mb, limit_threads

config = TrackerConfig(cascade_starts=int(sys.argv[4]))
with limit_threads(int(sys.argv[5])):    # OpenCV ignores the environment variables
    hand_tracker = HandTracker(sys.argv[3], config=config)
    tracker = ErrorRecordingTracker(hand_tracker)
    s = replay_bag(sys.argv[1], sys.argv[2], progress=False, tracker=tracker)
print(json.dumps({"frames": s.frames, "hands": s.hands, "wall_s": s.wall_s,
                  "setup_s": s.setup_s, "peak_rss_mb": _peak_rss_mb(),
                  "load_s": hand_tracker.model_load_s,
                  "rejected": dict(s.rejected), "first_error": tracker.first_error,
                  "cascade_starts": config.cascade_starts}))
'''


def bench_replay(model_dir: Path, seed: int, seconds: float, workdir: Path,
                 threads: int = 1, cascade_starts: int = 1) -> dict:
    """Write a sample 'click' bag and replay it in a child process (like ``ihpe-ros replay``).

    Returns frames, hands, wall time, the setup part of it (opening the bag, building the
    message types), ``fps`` (frames per second after the setup: reading, decoding, tracking,
    encoding and writing every frame and finalising the output bag), ``fps_wall`` (frames /
    the whole replay call, setup included; interpreter start, imports and model load not) and
    the child's peak RSS (MB).
    """
    from ihpe_ros.synth import write_sequence_bag

    bag = write_sequence_bag(workdir, 'bench_click', 'click', seed, seconds=seconds)
    env = dict(os.environ)
    for name in _THREAD_VARS:
        env[name] = str(int(threads))
    root = str(Path(__file__).resolve().parents[1])
    env['PYTHONPATH'] = root + (os.pathsep + env['PYTHONPATH'] if env.get('PYTHONPATH') else '')
    proc = subprocess.run([sys.executable, '-c', _REPLAY_CHILD, str(bag),
                           str(workdir / 'bench_click_out'), str(model_dir),
                           str(int(cascade_starts)), str(int(threads))],
                          capture_output=True, text=True, env=env, check=False)
    if proc.returncode != 0:
        return {'error': (proc.stderr.strip().splitlines() or ['replay failed'])[-1],
                'fps': math.nan, 'peak_rss_mb': math.nan}
    child = json.loads(proc.stdout.strip().splitlines()[-1])
    loop_s = child['wall_s'] - child['setup_s']
    return {'frames': child['frames'], 'hands': child['hands'], 'wall_s': child['wall_s'],
            'setup_s': child['setup_s'], 'model_load_s': child['load_s'],
            'fps': child['frames'] / loop_s if loop_s > 0 else math.nan,
            'fps_wall': child['frames'] / child['wall_s'] if child['wall_s'] > 0 else math.nan,
            'peak_rss_mb': child['peak_rss_mb'], 'rejected': child['rejected'],
            'first_tracker_error': child['first_error'],
            'cascade_starts': child['cascade_starts']}


# ---------------------------------------------------------------------------------- driver
def run_bench(model_dir: str | Path | None = None, frames: int = 150, seed: int = 0,
              threads: int = 1, replay_seconds: float = 3.5, sklearn: bool = True,
              progress: Callable[[str], None] | None = None, repeats: int = 3,
              cascade_starts: int = 1) -> dict:
    """Run the whole benchmark and return its report (see :func:`format_report`).

    Parameters
    ----------
    model_dir : path, optional
        Model folder (default: the shipped models).
    frames : int
        Synthetic frames per resolution.
    seed : int
    threads : int
        BLAS/OpenMP/OpenCV threads (1: one core, as the targets are stated).
    replay_seconds : float
        Length of the sample bag (30 frames/s); 0 skips the replay.
    sklearn : bool
        Run the scikit-learn comparison.
    progress : callable(str), optional
        Told what is being done.
    repeats : int
        Passes over the frames: the headline keys pool every pass's frame times, the
        ``*_first_pass`` keys are the first's, and with 2 or more each frame's best is given
        beside (``best_of``, ``fps_<res>_best_of``, ``p99_ms_<res>_best_of``).
    cascade_starts : int
        ``TrackerConfig.cascade_starts`` of the tracker timed (and replayed); 1 is the shipped
        setting.

    Returns
    -------
    dict
        JSON-ready: the headline keys (``fps_320x240``, ``p99_ms_640x480``, ``sklearn_speedup``,
        ``replay_fps``, ``peak_rss_mb``, ``model_load_s``, ``peer_stretched_tip_mm``,
        ``tracker_stretched_tip_mm`` ...) and the details per resolution.
    """
    from ihpe_ros.resources import models_dir
    from ihpe_ros.ros.messages import RosbagsFactory
    from ihpe_ros.tracker import TrackerConfig

    say = progress or (lambda text: None)
    config = TrackerConfig(cascade_starts=cascade_starts)
    model_dir = Path(model_dir) if model_dir is not None else Path(models_dir())
    report = _run_settings(model_dir, frames, seed, threads, cascade_starts)
    with limit_threads(threads):
        tracker, load = _load_tracker(model_dir, config)
        report.update(load)
        timed, frames_320, results_320 = _time_resolutions(tracker, RosbagsFactory(), frames,
                                                           seed, repeats, say)
        report.update(timed)
        report['bench_process_peak_rss_mb_after_tracking'] = _peak_rss_mb()
        report.update(_peer_figures(frames_320, results_320, say))
        if sklearn:
            report.update(_sklearn_figures(tracker, frames_320, say))
        else:
            report['sklearn_speedup'] = math.nan
        del frames_320, results_320
    if replay_seconds > 0:
        report.update(_replay_figures(model_dir, seed, replay_seconds, threads, cascade_starts,
                                      say))
    else:   # no replay process: the memory figure is this process's
        report.update(replay_fps=math.nan, replay_fps_wall=math.nan, peak_rss_mb=_peak_rss_mb())
    report['bench_process_peak_rss_mb'] = _peak_rss_mb()
    return report


def _run_settings(model_dir: Path, frames: int, seed: int, threads: int,
                  cascade_starts: int) -> dict[str, Any]:
    """The settings of the run and the machine it runs on (the first keys of the report).

    Parameters
    ----------
    model_dir : Path
    frames, seed, threads, cascade_starts : int
        As given to :func:`run_bench`.

    Returns
    -------
    dict
        ``frames``, ``seed``, ``threads``, ``model_dir``, ``python`` and ``numpy`` (versions),
        ``cpu_count``, ``cascade_starts`` and ``load_average`` (1, 5 and 15 min; None where
        the platform has none).
    """
    return {
        'frames': int(frames), 'seed': int(seed), 'threads': int(threads),
        'model_dir': str(model_dir), 'python': sys.version.split()[0],
        'numpy': np.__version__, 'cpu_count': os.cpu_count(),
        'cascade_starts': int(cascade_starts),
        'load_average': list(os.getloadavg()) if hasattr(os, 'getloadavg') else None,
    }


def _load_tracker(model_dir: Path, config: Any, loads: int = 3) -> tuple[Any, dict[str, Any]]:
    """Load the tracker ``loads`` times, timing each load; the last tracker is the one timed.

    Parameters
    ----------
    model_dir : Path
    config : TrackerConfig
    loads : int
        How many times to load: the first is ``model_load_first_s``, the median of the others
        ``model_load_warm_s``.

    Returns
    -------
    tracker : HandTracker
    figures : dict
        ``model_load_first_s`` (the first load in this process, s; also ``model_load_s``
        until the replay child's fresh-process load replaces it), ``model_load_warm_s`` (the
        median of the ``loads``, s) and ``model_bytes`` (size of the model folder's files,
        bytes).
    """
    from ihpe_ros.tracker import HandTracker

    load_s = []
    for _ in range(loads):
        t0 = time.perf_counter()
        tracker = HandTracker(model_dir, config=config)
        load_s.append(time.perf_counter() - t0)
    # (model_load_s: replaced by the replay child's load, in a fresh process, when it runs.)
    return tracker, {'model_load_s': float(load_s[0]),
                     'model_load_first_s': float(load_s[0]),
                     'model_load_warm_s': float(np.median(load_s[1:] or load_s)),
                     'model_bytes': _model_bytes(model_dir)}


def _time_resolutions(tracker: Any, factory: Any, frames: int, seed: int, repeats: int,
                      say: Callable[[str], None]) -> tuple[dict[str, Any], list, list]:
    """Render the frames and time the tracker on them, one resolution after the other.

    Only the 320x240 frames and results are kept (for the peer and scikit-learn comparisons);
    those of 640x480 are freed before returning.

    Parameters
    ----------
    tracker : HandTracker
    factory : RosbagsFactory
        Builds the input images and the output messages (see :func:`time_tracker`).
    frames, seed, repeats : int
        As given to :func:`run_bench`.
    say : callable(str)

    Returns
    -------
    figures : dict
        Per resolution ``fps_<res>``, ``p99_ms_<res>``, ``median_ms_<res>`` (end to end, ms)
        and, with ``repeats > 1``, ``fps_<res>_best_of`` and ``p99_ms_<res>_best_of``; then
        ``resolutions`` (resolution -> :func:`time_tracker` dict without its ``results``).
    frames_320 : list of LabelledFrame
        The 320x240 frames (:func:`_frames`).
    results_320 : list of TrackResult
        The tracker's results on ``frames_320``, frame order.
    """
    figures: dict[str, Any] = {}
    per_res: dict[str, Any] = {}
    frames_320 = results_320 = None
    for res in RESOLUTIONS:
        say(f'rendering {frames} synthetic frames at {res}')
        data = _frames(res, frames, seed)
        say(f'timing the tracker at {res}')
        timed = time_tracker(tracker, data, factory, repeats=repeats)
        per_res[res] = {k: v for k, v in timed.items() if k != 'results'}
        figures.update(_headline_times(res, timed))
        if res == '320x240':
            frames_320, results_320 = data, timed['results']
        else:
            del data, timed
    figures['resolutions'] = per_res
    return figures, frames_320, results_320


def _headline_times(res: str, timed: dict) -> dict[str, float]:
    """The headline keys of one resolution from its :func:`time_tracker` dict.

    Returns
    -------
    dict
        ``fps_<res>`` (1000 / median), ``p99_ms_<res>``, ``median_ms_<res>`` over every pass's
        end-to-end frame times (``samples_<res>`` of them), the first pass's
        ``fps_<res>_first_pass`` and ``p99_ms_<res>_first_pass``, and, when ``timed`` has
        ``best_of``, ``fps_<res>_best_of`` and ``p99_ms_<res>_best_of`` (of each frame's
        fastest pass: no latency percentile, the cost without the host's interruptions).
    """
    end_to_end = timed['stages']['end_to_end']
    pooled = timed['all_passes']
    out = {f'fps_{res}': pooled['fps'], f'p99_ms_{res}': pooled['p99_ms'],
           f'median_ms_{res}': pooled['median_ms'], f'samples_{res}': pooled['n'],
           f'fps_{res}_first_pass': timed['fps'], f'p99_ms_{res}_first_pass': end_to_end['p99_ms']}
    if 'best_of' in timed:
        out[f'fps_{res}_best_of'] = timed['best_of']['fps']
        out[f'p99_ms_{res}_best_of'] = timed['best_of']['p99_ms']
    return out


def _peer_figures(frames_320: list, results_320: list,
                  say: Callable[[str], None]) -> dict[str, Any]:
    """Score the tracker and the convex-hull peer on the 320x240 frames (:func:`compare_peer`).

    Returns
    -------
    dict
        ``peer`` (the :func:`compare_peer` dict), ``tracker_stretched_tip_mm`` and
        ``peer_stretched_tip_mm`` (mean error of the paired tips, mm), the two
        ``*_stretched_tip_recall`` and ``stretched_tip_protocol`` (how they are scored).
    """
    say('convex-hull peer on the 320x240 frames')
    peer = compare_peer(frames_320, results_320)
    return {
        'peer': peer,
        'tracker_stretched_tip_mm': peer['tracker_mean_mm'],
        'peer_stretched_tip_mm': peer['peer_mean_mm'],
        'tracker_stretched_tip_recall': peer['tracker_recall'],
        'peer_stretched_tip_recall': peer['peer_recall'],
        'stretched_tip_protocol': (
            'tips reported as stretched paired one to one with the true stretched tips, nearest '
            f'first, within {peer["gate_mm"]:.0f} mm; mean error of the pairs (see recall)'),
    }


def _sklearn_figures(tracker: Any, frames_320: list,
                     say: Callable[[str], None]) -> dict[str, Any]:
    """Time scikit-learn's ``predict`` against the tracker's forests (:func:`compare_sklearn`).

    Returns
    -------
    dict
        ``sklearn`` (the :func:`compare_sklearn` dict) and ``sklearn_speedup`` (scikit-learn
        time / project time, per frame).
    """
    say('scikit-learn predict vs CompactForest on the same samples')
    comparison = compare_sklearn(tracker, frames_320)
    return {'sklearn': comparison, 'sklearn_speedup': comparison['speedup']}


def _replay_figures(model_dir: Path, seed: int, replay_seconds: float, threads: int,
                    cascade_starts: int, say: Callable[[str], None]) -> dict[str, Any]:
    """Replay a ``replay_seconds`` s sample bag in a child process (:func:`bench_replay`).

    The bag and the replay's output live in a temporary folder, removed afterwards.

    Returns
    -------
    dict
        ``replay`` (the :func:`bench_replay` dict), ``replay_fps`` and ``replay_fps_wall``
        (frames/s after the setup and over the whole call) and ``peak_rss_mb`` (the child's
        peak RSS, MB: the node-like memory figure).
    """
    say(f'replaying a {replay_seconds:g} s sample bag in a child process')
    with tempfile.TemporaryDirectory(prefix='ihpe_bench_') as tmp:
        replay = bench_replay(model_dir, seed, replay_seconds, Path(tmp), threads,
                              cascade_starts)
    figures = {'replay': replay, 'replay_fps': replay['fps'],
               'replay_fps_wall': replay.get('fps_wall', math.nan),
               'peak_rss_mb': replay['peak_rss_mb']}
    if math.isfinite(replay.get('model_load_s', math.nan)):
        # The node's case: one load in a fresh process.
        figures['model_load_s'] = replay['model_load_s']
    return figures


# ---------------------------------------------------------------------------------- report
def _fmt(value: Any, spec: str = '.2f') -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return 'n/a'
    return format(value, spec)


def format_report(report: dict) -> str:
    """The report as a table a person can read."""
    lines = _settings_lines(report)
    lines += _stage_table_lines(report)
    lines += _speed_lines(report)
    lines += _model_lines(report)
    lines += _sklearn_lines(report)
    lines += _peer_lines(report)
    lines += _replay_lines(report)
    lines += _memory_lines(report)
    return '\n'.join(lines)


def _settings_lines(report: dict) -> list[str]:
    """The run's settings and, where known, the load average at its start."""
    lines = [f"ihpe-ros bench: {report['frames']} frames per resolution, seed {report['seed']}, "
             f"{report['threads']} thread(s), models {report['model_dir']}, cascade starts "
             f"{report.get('cascade_starts', 1)}"]
    if report.get('load_average'):
        lines.append('load average at start: ' + ' '.join(f'{x:.2f}' for x in
                                                           report['load_average'])
                     + f" on {report.get('cpu_count')} CPUs (figures are only as good as an "
                       'idle machine)')
    return lines


def _stage_table_lines(report: dict) -> list[str]:
    """A blank line, then per stage the median, p90 and p99 (ms) at each resolution."""
    res = report['resolutions']
    head = f"{'stage':<18}" + ''.join(f"{r + ' med':>13}{'p90':>8}{'p99':>8}" for r in res)
    lines = ['', head + '   (ms, first pass)', '-' * len(head)]
    for stage in STAGES:
        row = f'{stage:<18}'
        for r in res:
            s = res[r]['stages'][stage]
            row += f"{_fmt(s['median_ms'], '13.2f')}{_fmt(s['p90_ms'], '8.2f')}" \
                   f"{_fmt(s['p99_ms'], '8.2f')}"
        lines.append(row)
    return lines


def _speed_lines(report: dict) -> list[str]:
    """A blank line, then frames/s and hands found per resolution (and the best-of passes)."""
    res = report['resolutions']
    lines = ['']
    for r in res:
        pooled = res[r]['all_passes']
        lines.append(f"{r}: {_fmt(pooled['fps'], '.1f')} frames/s (1000 / median end to end over "
                     f"{pooled['repeats']} passes, {pooled['n']} frame times; p99 "
                     f"{_fmt(pooled['p99_ms'], '.2f')} ms), hands found "
                     f"{res[r]['hands']}/{report['frames']}")
        lines.append(f"  first pass: {_fmt(res[r]['fps'], '.1f')} frames/s (1000 / median), "
                     f"{_fmt(res[r]['throughput_fps'], '.1f')} frames/s throughput, p99 "
                     f"{_fmt(res[r]['stages']['end_to_end']['p99_ms'], '.2f')} ms")
        best = res[r].get('best_of')
        if best:
            lines.append(f"  each frame's best of {best['repeats']} passes (the cost without the "
                         f"host's interruptions): median {_fmt(best['median_ms'], '.2f')} ms = "
                         f"{_fmt(best['fps'], '.1f')} frames/s")
    return lines


def _model_lines(report: dict) -> list[str]:
    """The models' load time (fresh process, first and reloads in this one, s) and the size of
    their files (MB)."""
    fresh = 'model_load_s' in report.get('replay', {})
    where = "in a fresh process, the replay child's" if fresh else 'the first in this process'
    return [f"model load {_fmt(report['model_load_s'], '.3f')} s ({where}; in this process "
            f"first {_fmt(report['model_load_first_s'], '.3f')} s, median of reloads "
            f"{_fmt(report.get('model_load_warm_s'), '.3f')} s), model files "
            f"{report['model_bytes'] / 1e6:.2f} MB"]


def _sklearn_lines(report: dict) -> list[str]:
    """The scikit-learn comparison (ms per frame and per large batch); none when not run."""
    sk = report.get('sklearn')
    if not sk:
        return []
    return [
        f"forests vs scikit-learn predict (same {sk['n_forests']} forests, same samples, max "
        f"|diff| {sk['max_abs_diff']:.2g}): per frame "
        f"{_fmt(sk['per_frame_ms_project'], '.3f')} vs "
        f"{_fmt(sk['per_frame_ms_sklearn'], '.3f')} ms = {_fmt(sk['speedup'], '.1f')}x; "
        f"batch of {sk['large_batch']}: {_fmt(sk['large_batch_ms_project'], '.1f')} vs "
        f"{_fmt(sk['large_batch_ms_sklearn'], '.1f')} ms = "
        f"{_fmt(sk['large_batch_speedup'], '.1f')}x (median voters per frame "
        f"{sk['voters_median']:.0f})"]


def _peer_lines(report: dict) -> list[str]:
    """Stretched-fingertip errors (mm), recall and precision of the tracker and of the peer."""
    p = report['peer']
    lines = []
    for method, label in (('tracker', 'tracker'), ('peer', 'convex-hull peer')):
        lines.append(
            f"stretched fingertips, {label} ({p['tips']} true tips, 320x240, paired one to one "
            f"within {p['gate_mm']:.0f} mm): mean {_fmt(p[f'{method}_mean_mm'], '.1f')} mm, "
            f"median {_fmt(p[f'{method}_median_mm'], '.1f')} mm, recall "
            f"{_fmt(p[f'{method}_recall'], '.2f')}, precision "
            f"{_fmt(p[f'{method}_precision'], '.2f')}")
    lines.append(
        f"  tracker named tip of every stretched finger: mean "
        f"{_fmt(p['tracker_named_mean_mm'], '.1f')} mm (median "
        f"{_fmt(p['tracker_named_median_mm'], '.1f')}); peer nearest tip without pairing: mean "
        f"{_fmt(p['peer_nearest_mean_mm'], '.1f')} mm; peer "
        f"{_fmt(p['peer_ms']['median_ms'], '.2f')} ms per frame with its segmentation "
        f"({_fmt(p['peer_hull_ms']['median_ms'], '.2f')} ms given the mask)")
    return lines


def _replay_lines(report: dict) -> list[str]:
    """The replay's frames/s, wall and setup time (s) and peak RSS (MB); none when not run."""
    rp = report.get('replay')
    if not rp:
        return []
    if 'error' in rp:
        return [f"replay failed: {rp['error']}"]
    lines = [f"replay: {rp['frames']} frames, {_fmt(rp['fps'], '.1f')} frames/s "
             f"(bag read, decode, track, encode, write); {rp['wall_s']:.2f} s with "
             f"{rp['setup_s']:.2f} s of setup (opening the bag, message types) = "
             f"{_fmt(rp['fps_wall'], '.1f')} frames/s over the whole call; hands "
             f"{rp['hands']}, peak RSS of the replay process "
             f"{_fmt(rp['peak_rss_mb'], '.0f')} MB"]
    if rp.get('first_tracker_error'):
        lines.append(f"  replay tracker errors (first): {rp['first_tracker_error']}")
    return lines


def _memory_lines(report: dict) -> list[str]:
    """Peak RSS (MB) of the node-like replay process and of this bench process."""
    who = ('node-like replay process' if 'replay' in report
           else 'no replay run: this bench process')
    return [f"peak RSS ({who}) {_fmt(report['peak_rss_mb'], '.0f')} MB; "
            f"this bench process {_fmt(report['bench_process_peak_rss_mb'], '.0f')} MB "
            '(holds the rendered frames and the scikit-learn copies)']


def to_json(report: dict) -> str:
    """The report as JSON (NaN written as null)."""
    def clean(value: Any) -> Any:
        if isinstance(value, dict):
            return {k: clean(v) for k, v in value.items()}
        if isinstance(value, (list, tuple)):
            return [clean(v) for v in value]
        if isinstance(value, (np.floating, float)):
            return float(value) if math.isfinite(value) else None
        if isinstance(value, np.integer):
            return int(value)
        return value
    return json.dumps(clean(report), indent=1, sort_keys=True)
