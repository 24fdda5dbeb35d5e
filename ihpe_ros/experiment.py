# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""The paper's experiment: baseline against refined tracker over a labelled dataset.

One pass over the frames runs the tracker once per frame (the result carries the baseline estimate
too), collects both poses and the stretched-finger detections, and scores them with
:func:`ihpe_ros.evaluation.summarize` (Tables 5 and 6, Figs. 2-4 of the paper).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterable

import numpy as np

from ihpe_ros.evaluation import scorable_joints, summarize
from ihpe_ros.frames import LabelledFrame
from ihpe_ros.joints import (
    FINGER_NAMES,
    MSRA21,
    NUM_FINGERS,
    NUM_JOINTS,
    JointLayout,
    convert_joints,
)
from ihpe_ros.tracker import HandTracker

__all__ = ['ExperimentResult', 'detection_scores', 'run_experiment']


@dataclass
class ExperimentResult:
    """Poses and detections of a tracker run over labelled frames.

    Attributes
    ----------
    gt_mm, baseline_mm, refined_mm : ndarray of shape (N, 21, 3), float32, mm
        Ground truth and the two estimates; NaN rows where no hand was found.
    gt_stretched, detected : ndarray of shape (N, 5), bool
        Ground-truth stretched flags (all False in frames without labels) and the tracker's
        detections (finger identity included).
    hand_found : ndarray of shape (N,), bool
    total_ms : ndarray of shape (N,), float64
        Tracker time per frame, ms.
    names : list of str
    layout : JointLayout
        Layout of ``gt_mm`` and of the estimates (converted from MSRA's where the dataset's
        differs, e.g. ICVL's 16 joints).
    has_stretched_labels : bool
        Whether any frame carried stretched-finger labels.
    stretched_labelled : ndarray of shape (N,), bool, optional
        The frames that did (default: all when ``has_stretched_labels``).
    """

    gt_mm: np.ndarray
    baseline_mm: np.ndarray
    refined_mm: np.ndarray
    gt_stretched: np.ndarray
    detected: np.ndarray
    hand_found: np.ndarray
    total_ms: np.ndarray
    names: list = field(default_factory=list)
    layout: JointLayout = MSRA21
    has_stretched_labels: bool = True
    stretched_labelled: np.ndarray | None = None

    def _labelled(self) -> np.ndarray:
        """(N,) bool: the frames with stretched-finger labels."""
        if self.stretched_labelled is not None:
            return np.asarray(self.stretched_labelled, bool)
        return np.full(len(self.hand_found), bool(self.has_stretched_labels))

    def detected_tip_errors(self) -> dict:
        """Tip errors split by detection outcome (MSRA layout only), in the frames with a hand
        and stretched-finger labels.

        ``true_positive``: stretched fingers detected and named correctly (refined and baseline
        tip error of the same fingers); ``missed``: stretched fingers not detected (their tips
        stay as the baseline gave them).
        """
        if self.layout.name != MSRA21.name:
            return {}
        found = self.hand_found & self._labelled()
        tips = np.asarray(MSRA21.fingertips)
        gt = self.gt_mm[found][:, tips]
        refined = np.linalg.norm(self.refined_mm[found][:, tips] - gt, axis=-1)
        baseline = np.linalg.norm(self.baseline_mm[found][:, tips] - gt, axis=-1)
        truth, detected = self.gt_stretched[found], self.detected[found]
        hit, missed = truth & detected, truth & ~detected
        return {'true_positive': {'count': int(hit.sum()),
                                  'refined': _tip_error_stats(refined[hit]),
                                  'baseline': _tip_error_stats(baseline[hit])},
                'missed': {'count': int(missed.sum()), **_tip_error_stats(refined[missed])},
                'false_positive': int((~truth & detected).sum())}

    def report(self) -> dict:
        """``baseline``, ``refined`` (metric summaries), ``detection`` and run statistics.

        Over every frame: a frame without a hand is a missing prediction (left out of the
        means, failing every threshold of the curve, :func:`ihpe_ros.evaluation.summarize`),
        and its stretched fingers are misses of the detection. Stretched-finger metrics and the
        detection count the frames with labels only (``stretched_labelled_frames``).
        """
        labelled = self._labelled()
        any_labels = bool(labelled.any())
        stretched = self.gt_stretched & labelled[:, None] if any_labels else None
        scored = scorable_joints(MSRA21, self.layout)
        return {
            'frames': int(len(self.hand_found)),
            'hand_found': int(self.hand_found.sum()),
            'stretched_labelled_frames': int(labelled.sum()),
            'baseline': summarize(self.gt_mm, self.baseline_mm, self.layout, stretched, scored),
            'refined': summarize(self.gt_mm, self.refined_mm, self.layout, stretched, scored),
            'detection': (detection_scores(self.gt_stretched[labelled], self.detected[labelled])
                          if any_labels else None),
            'detected_stretched_tips': self.detected_tip_errors() if any_labels else None,
            'median_ms': float(np.median(self.total_ms)) if self.total_ms.size else 0.0,
        }


def _tip_error_stats(errors: np.ndarray) -> dict:
    if errors.size == 0:
        return {'mean_mm': float('nan'), 'median_mm': float('nan')}
    return {'mean_mm': float(errors.mean()), 'median_mm': float(np.median(errors))}


def detection_scores(truth: np.ndarray, detected: np.ndarray) -> dict:
    """Precision and recall of stretched-finger detection, identity-aware.

    A finger counts as a true positive only when it is stretched in the ground truth and the
    detector named that same finger.

    Parameters
    ----------
    truth, detected : ndarray of shape (N, 5), bool

    Returns
    -------
    dict
        ``precision``, ``recall`` over all fingers, ``per_finger`` (name -> precision, recall,
        support), and the counts ``tp``, ``fp``, ``fn``.
    """
    truth = np.asarray(truth, bool).reshape(-1, NUM_FINGERS)
    detected = np.asarray(detected, bool).reshape(-1, NUM_FINGERS)

    def scores(t: np.ndarray, d: np.ndarray) -> dict:
        tp, fp, fn = int((t & d).sum()), int((~t & d).sum()), int((t & ~d).sum())
        return {'precision': tp / (tp + fp) if tp + fp else float('nan'),
                'recall': tp / (tp + fn) if tp + fn else float('nan'),
                'tp': tp, 'fp': fp, 'fn': fn, 'support': int(t.sum())}

    overall = scores(truth, detected)
    overall['per_finger'] = {name: scores(truth[:, f], detected[:, f])
                             for f, name in enumerate(FINGER_NAMES)}
    return overall


def run_experiment(frames: Iterable[LabelledFrame], tracker: HandTracker,
                   progress=None) -> ExperimentResult:
    """Run the tracker over labelled frames and keep baseline, refined pose and detections.

    Parameters
    ----------
    frames : iterable of LabelledFrame
        Frames with joints in one layout (MSRA's or another: the tracker's MSRA joints are
        mapped to it), and stretched flags where known.
    tracker : HandTracker
    progress : object with ``update(n)``, optional

    Returns
    -------
    ExperimentResult
    """
    gt, base, refined, gt_s, det, found, total, names = [], [], [], [], [], [], [], []
    layout = None
    labelled = []
    for frame in frames:
        if frame.joints_mm is None:
            raise ValueError(f'frame {frame.name!r} has no joint labels')
        if layout is None:
            layout = frame.layout
        elif frame.layout.name != layout.name:
            raise ValueError(f'frame {frame.name!r} is in layout {frame.layout.name!r}, '
                             f'earlier frames in {layout.name!r}')
        result = tracker.track_mm(np.asarray(frame.depth_mm, np.float32), frame.intrinsics)
        gt.append(np.asarray(frame.joints_mm, np.float32))
        labelled.append(frame.stretched is not None)
        gt_s.append(np.zeros(NUM_FINGERS, bool) if frame.stretched is None
                    else np.asarray(frame.stretched, bool))
        found.append(result.hand)
        for out, pose in ((base, result.baseline_joints_mm), (refined, result.joints_mm)):
            if not result.hand:
                pose = np.full((NUM_JOINTS, 3), np.nan, np.float32)
            if layout.name != MSRA21.name:
                pose = convert_joints(pose, MSRA21, layout)
            out.append(np.asarray(pose, np.float32))
        det.append(np.asarray(result.stretched, bool))
        total.append(result.timings_ms.get('total', 0.0))
        names.append(frame.name)
        if progress is not None:
            progress.update(1)
    empty = np.zeros((0, 21, 3), np.float32)
    return ExperimentResult(
        gt_mm=np.stack(gt) if gt else empty, baseline_mm=np.stack(base) if base else empty,
        refined_mm=np.stack(refined) if refined else empty,
        gt_stretched=np.array(gt_s, bool).reshape(-1, NUM_FINGERS),
        detected=np.array(det, bool).reshape(-1, NUM_FINGERS),
        hand_found=np.array(found, bool), total_ms=np.array(total, np.float64), names=names,
        layout=layout or MSRA21, has_stretched_labels=any(labelled),
        stretched_labelled=np.array(labelled, bool))
