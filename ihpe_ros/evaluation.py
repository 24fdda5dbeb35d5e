# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""The paper's metrics (section 4.1.2) on arrays of ground-truth and predicted joints.

Definitions, for N frames and a layout's joints (all errors are 3D Euclidean distances, mm):

- ``mean_mm``: the *average 3D distance error*, the mean over every frame and joint.
- ``per_joint_mm``: the same per joint (the paper's Fig. 2 bars).
- ``per_finger_mm[f]``: the *all fingers error* of finger f, the mean over frames and the joints
  of finger f (root to tip as in ``layout.finger_joints``; MSRA: MCP, PIP, DIP, TIP). The wrist
  and palm centre belong to no finger, so they are not counted: the paper defines the metric as
  the error "for joints in each finger".
- ``all_fingers_mm``: the mean of the five ``per_finger_mm`` (the paper's Table 5 reports this
  "mean of five fingers").
- ``per_fingertip_mm`` / ``all_fingertips_mm``: the same for each finger's tip only.
- ``stretched_per_finger_mm[f]`` / ``stretched_per_fingertip_mm[f]``: as above over the frames
  in which finger f is stretched out; ``stretched_fingers_mm`` / ``stretched_fingertips_mm`` the
  mean over the fingers that are stretched in at least one frame (Table 6).
- ``threshold_curve``: the fraction of frames whose worst joint error is at most t, for
  t = 0, 1, ..., 80 mm (Taylor et al.'s "all joints within distance" curve).

Missing values:

- a joint that the ground truth never has, or that the prediction's layout cannot give (lost in
  a layout conversion, :func:`scorable_joints`), is not scored (``unscored_joints``);
- a scored joint that the prediction leaves NaN in a frame where the ground truth has it is a
  *missing prediction* (no hand found, a method's failure): it is counted
  (``missing_predictions``, ``frames_with_missing``), left out of the means, and its frame
  fails every threshold of the curve, so that leaving hard joints out never improves a score;
- a ground-truth joint that is NaN in some frames only is left out of those frames.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np

from ihpe_ros.joints import FINGER_NAMES, JointLayout, convert_joints

__all__ = [
    'THRESHOLDS_MM',
    'format_table',
    'joint_errors',
    'scorable_joints',
    'summarize',
    'threshold_curve',
    'write_report',
]

#: Thresholds of the "worst joint error below t" curve, mm.
THRESHOLDS_MM = np.arange(0, 81, 1, dtype=np.float64)


def joint_errors(gt_mm: np.ndarray, pred_mm: np.ndarray) -> np.ndarray:
    """Euclidean error of every joint in every frame.

    Parameters
    ----------
    gt_mm, pred_mm : ndarray of shape (N, J, 3)
        Ground truth and prediction, mm, same frame and layout.

    Returns
    -------
    ndarray of shape (N, J), float64
        Errors, mm; NaN where either joint is NaN.
    """
    gt = np.asarray(gt_mm, dtype=np.float64)
    pred = np.asarray(pred_mm, dtype=np.float64)
    if gt.shape != pred.shape or gt.ndim != 3 or gt.shape[2] != 3:
        raise ValueError(f'ground truth {gt.shape} and prediction {pred.shape} must both have '
                         'shape (N, J, 3)')
    return np.sqrt(np.sum((gt - pred) ** 2, axis=2))


def _nanmean(values: np.ndarray) -> float:
    values = np.asarray(values, dtype=np.float64)
    finite = values[~np.isnan(values)]
    return float(finite.mean()) if finite.size else math.nan


def threshold_curve(errors: np.ndarray, thresholds_mm: np.ndarray = THRESHOLDS_MM,
                    failed: np.ndarray | None = None) -> np.ndarray:
    """Fraction of frames whose worst joint error is at most each threshold.

    Parameters
    ----------
    errors : ndarray of shape (N, J)
        Per-joint errors, mm (NaN ignored; frames with no valid joint are left out).
    thresholds_mm : ndarray of shape (T,)
    failed : ndarray of shape (N,), bool, optional
        Frames that fail every threshold whatever their errors (a missing prediction); they
        count even without a valid joint.

    Returns
    -------
    ndarray of shape (T,), float64, in [0, 1]
    """
    errors = np.asarray(errors, dtype=np.float64)
    failed = np.zeros(len(errors), bool) if failed is None else np.asarray(failed, bool)
    valid = ~np.all(np.isnan(errors), axis=1) | failed
    if not valid.any():
        return np.full(len(thresholds_mm), math.nan)
    worst = np.full(int(valid.sum()), np.inf)
    scored = valid & ~failed
    worst[~failed[valid]] = np.nanmax(errors[scored], axis=1) if scored.any() else []
    return (worst[None, :] <= np.asarray(thresholds_mm, np.float64)[:, None]).mean(axis=1)


def _missing_predictions(gt_mm: np.ndarray, pred_mm: np.ndarray,
                         scored: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """Which joints are scored, and where a scored joint's prediction is missing.

    Parameters
    ----------
    gt_mm, pred_mm : ndarray of shape (N, J, 3)
    scored : ndarray of shape (J,), bool, or None
        The joints the prediction's layout can give; None: all.

    Returns
    -------
    scored : ndarray of shape (J,), bool
        The given ones that the ground truth has in at least one frame.
    missing : ndarray of shape (N, J), bool
        Scored joints, finite in the ground truth, NaN (or not finite) in the prediction.
    """
    gt_ok = np.isfinite(np.asarray(gt_mm, np.float64)).all(axis=2)
    pred_ok = np.isfinite(np.asarray(pred_mm, np.float64)).all(axis=2)
    scored = gt_ok.any(axis=0) & (True if scored is None else np.asarray(scored, bool))
    return scored, gt_ok & ~pred_ok & scored[None, :]


def scorable_joints(from_layout: JointLayout, to_layout: JointLayout) -> np.ndarray:
    """(J,) bool: the joints of ``to_layout`` that poses in ``from_layout`` convert to (the
    others are NaN after :func:`ihpe_ros.joints.convert_joints`, so they are not scored)."""
    if from_layout.name == to_layout.name:
        return np.ones(to_layout.num_joints, bool)
    probe = convert_joints(np.zeros((1, from_layout.num_joints, 3)), from_layout, to_layout)
    return np.isfinite(probe[0]).all(axis=1)


def summarize(gt_mm: np.ndarray, pred_mm: np.ndarray, layout: JointLayout,
              stretched: np.ndarray | None = None, scored: np.ndarray | None = None) -> dict:
    """All the paper's metrics for one method (see the module docstring for definitions).

    Parameters
    ----------
    gt_mm, pred_mm : ndarray of shape (N, J, 3)
        mm, same frame, ``layout`` order.
    layout : JointLayout
    stretched : ndarray of shape (N, 5), bool, optional
        Ground-truth stretched-out flags (index, middle, ring, little, thumb).
    scored : ndarray of shape (J,), bool, optional
        The joints the prediction's layout gives (:func:`scorable_joints`); default all. A
        scored joint the prediction leaves NaN is a missing prediction, not an unscored joint.

    Returns
    -------
    dict
        JSON-ready: ``frames``, ``layout``, ``joint_names``, ``mean_mm``, ``per_joint_mm`` (J),
        ``per_finger_mm`` (5), ``per_fingertip_mm`` (5), ``all_fingers_mm``,
        ``all_fingertips_mm``, ``threshold_curve`` (``thresholds_mm``, ``fraction``),
        ``unscored_joints`` (names), ``missing_predictions`` and ``frames_with_missing``
        (counts; see the module docstring); with
        ``stretched`` also ``stretched_frames`` (5), ``stretched_per_finger_mm`` (5),
        ``stretched_per_fingertip_mm`` (5), ``stretched_fingers_mm``,
        ``stretched_fingertips_mm``. NaN marks a value with no data.
    """
    errors = joint_errors(gt_mm, pred_mm)
    if errors.shape[1] != layout.num_joints:
        raise ValueError(f'joints have {errors.shape[1]} columns, layout {layout.name!r} has '
                         f'{layout.num_joints}')
    scored, missing = _missing_predictions(gt_mm, pred_mm, scored)
    errors[:, ~scored] = np.nan
    fingers = [list(f) for f in layout.finger_joints]
    tips = list(layout.fingertips)
    per_finger = [_nanmean(errors[:, f]) for f in fingers]
    per_tip = [_nanmean(errors[:, t]) for t in tips]
    summary = {
        'frames': int(errors.shape[0]),
        'layout': layout.name,
        'joint_names': list(layout.joint_names),
        'finger_names': list(FINGER_NAMES),
        'mean_mm': _nanmean(errors),
        'per_joint_mm': [_nanmean(errors[:, j]) for j in range(layout.num_joints)],
        'per_finger_mm': per_finger,
        'per_fingertip_mm': per_tip,
        'all_fingers_mm': _nanmean(np.array(per_finger)),
        'all_fingertips_mm': _nanmean(np.array(per_tip)),
        'threshold_curve': {
            'thresholds_mm': THRESHOLDS_MM.tolist(),
            'fraction': threshold_curve(errors, failed=missing.any(axis=1)).tolist(),
        },
        'unscored_joints': [name for name, ok in zip(layout.joint_names, scored) if not ok],
        'missing_predictions': int(missing.sum()),
        'frames_with_missing': int(missing.any(axis=1).sum()),
    }
    if stretched is not None:
        flags = np.asarray(stretched, dtype=bool)
        if flags.shape != (errors.shape[0], len(FINGER_NAMES)):
            raise ValueError(f'stretched must have shape ({errors.shape[0]}, 5), got '
                             f'{flags.shape}')
        s_finger = [_nanmean(errors[flags[:, i]][:, f]) for i, f in enumerate(fingers)]
        s_tip = [_nanmean(errors[flags[:, i], t]) for i, t in enumerate(tips)]
        summary.update({
            'stretched_frames': [int(n) for n in flags.sum(axis=0)],
            'stretched_per_finger_mm': s_finger,
            'stretched_per_fingertip_mm': s_tip,
            'stretched_fingers_mm': _nanmean(np.array(s_finger)),
            'stretched_fingertips_mm': _nanmean(np.array(s_tip)),
        })
    return summary


def _json_ready(value):
    if isinstance(value, float):
        return None if math.isnan(value) else value
    if isinstance(value, dict):
        return {k: _json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_ready(v) for v in value]
    return value


def _is_summary(obj: dict) -> bool:
    return 'frames' in obj and 'mean_mm' in obj


def _csv_rows(name: str, summary: dict):
    def fmt(v):
        return '' if v is None or (isinstance(v, float) and math.isnan(v)) else f'{v:.4f}'

    yield name, 'overall', 'frames', summary['frames']
    for key in ('mean_mm', 'all_fingers_mm', 'all_fingertips_mm', 'stretched_fingers_mm',
                'stretched_fingertips_mm'):
        if key in summary:
            yield name, 'overall', key, fmt(summary[key])
    for joint, value in zip(summary['joint_names'], summary['per_joint_mm']):
        yield name, 'joint_mm', joint, fmt(value)
    for key in ('per_finger_mm', 'per_fingertip_mm', 'stretched_per_finger_mm',
                'stretched_per_fingertip_mm'):
        if key in summary:
            for finger, value in zip(FINGER_NAMES, summary[key]):
                yield name, key.removesuffix('_mm'), finger, fmt(value)
    curve = summary['threshold_curve']
    for t, frac in zip(curve['thresholds_mm'], curve['fraction']):
        yield name, 'fraction_worst_below_mm', f'{t:g}', fmt(frac)


def _run_rows(report: dict):
    """CSV rows of a tracker run's own figures (``section`` ``run``): frames, hands found and
    the detection's precision and recall, where the report has them."""
    for key in ('frames', 'hand_found', 'stretched_labelled_frames'):
        if not _is_summary(report) and isinstance(report.get(key), int):
            yield '', 'run', key, report[key]
    detection = report.get('detection')
    if isinstance(detection, dict):
        for key in ('precision', 'recall'):
            value = detection.get(key)
            yield '', 'run', f'detection_{key}', '' if value is None or value != value else \
                f'{value:.4f}'


def write_report(summary: dict, json_path: str | Path | None = None,
                 csv_path: str | Path | None = None) -> None:
    """Save a summary (or a dict of name -> summary) as JSON and/or CSV.

    JSON holds the summary as is (NaN as null). The CSV has one value per row:
    ``method,section,item,value`` (sections ``overall``, ``joint_mm``, ``per_finger``,
    ``per_fingertip``, ``stretched_per_finger``, ``stretched_per_fingertip``,
    ``fraction_worst_below_mm``, and for a tracker run ``run``: frames, hands found, detection
    precision and recall).
    """
    if json_path is not None:
        # Serialised first: a value JSON cannot hold fails before the file is touched.
        text = json.dumps(_json_ready(summary), indent=1, allow_nan=False) + '\n'
        Path(json_path).write_text(text, encoding='utf-8')
    if csv_path is not None:
        named = {'': summary} if _is_summary(summary) else {
            k: v for k, v in summary.items() if isinstance(v, dict) and _is_summary(v)}
        with open(csv_path, 'w', encoding='utf-8', newline='') as handle:
            writer = csv.writer(handle)
            writer.writerow(['method', 'section', 'item', 'value'])
            for name, one in named.items():
                writer.writerows(_csv_rows(name, one))
            writer.writerows(_run_rows(summary))


def format_table(named_summaries: dict[str, dict]) -> str:
    """A plain-text table of per-joint and summary errors, one column per method."""
    names = list(named_summaries)
    first = named_summaries[names[0]]
    width = max(10, *(len(n) for n in names))
    label_width = max(26, *(len(j) for j in first['joint_names']))

    def row(label, values):
        cells = ['-'.rjust(width) if v is None or (isinstance(v, float) and math.isnan(v))
                 else f'{v:{width}.2f}' for v in values]
        return f'{label:<{label_width}} ' + ' '.join(cells)

    lines = [f'{"error (mm)":<{label_width}} ' + ' '.join(n.rjust(width) for n in names)]
    lines.append(f'{"frames":<{label_width}} ' + ' '.join(
        str(s['frames']).rjust(width) for s in named_summaries.values()))
    for j, joint in enumerate(first['joint_names']):
        lines.append(row(joint, [s['per_joint_mm'][j] for s in named_summaries.values()]))
    lines.append('-' * len(lines[0]))
    for key, suffix in (('per_finger_mm', 'finger'), ('per_fingertip_mm', 'tip'),
                        ('stretched_per_finger_mm', 'finger, stretched'),
                        ('stretched_per_fingertip_mm', 'tip, stretched')):
        if key in first:
            for f, finger in enumerate(FINGER_NAMES):
                lines.append(row(f'{finger} {suffix}',
                                 [s.get(key, [None] * 5)[f] for s in named_summaries.values()]))
    lines.append('-' * len(lines[0]))
    keys = [('mean error', 'mean_mm'), ('all fingers', 'all_fingers_mm'),
            ('all fingertips', 'all_fingertips_mm'),
            ('stretching-out fingers', 'stretched_fingers_mm'),
            ('stretching-out fingertips', 'stretched_fingertips_mm')]
    for label, key in keys:
        if any(key in s for s in named_summaries.values()):
            lines.append(row(label, [s.get(key) for s in named_summaries.values()]))
    for t in (10, 20, 30, 40, 50):
        lines.append(row(f'frames worst <= {t} mm (%)', [
            100 * s['threshold_curve']['fraction'][t] for s in named_summaries.values()]))
    return '\n'.join(lines)
