# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""A learned check of stretched-finger candidates (an extension of paper section 3.1).

The contour detector of :mod:`ihpe_ros.fingers` decides with fixed thresholds (length, width,
distance to the palm, sharpness), and moving them only trades recall for precision. Here the
detector runs with loose thresholds (:data:`CANDIDATE_PARAMS`), and a small regression forest
scores each candidate from its shape (:data:`ihpe_ros.fingers.CANDIDATE_FEATURES`) and from how
well it agrees with the baseline's pose (:data:`BASELINE_FEATURES`): the score estimates the
probability that the candidate's tip lies within ``match_mm`` of the tip of a finger that is
really stretched out. A candidate is kept when it passes the detector's own thresholds (the
paper's decision) or scores at least ``threshold``: the forest only adds fingers the thresholds
miss, so on data unlike its synthetic training set it cannot take away what the paper's
detector finds. At most five are kept, those passing the thresholds first, then by score.

Training (:func:`train_finger_verifier`) runs the tracker's own steps (segmentation, the baseline
cascade, the loose detector) on labelled frames and labels each candidate by that rule; the
forest is scikit-learn's, exported to :class:`ihpe_ros.forest.CompactForest` and saved with a
manifest like every other model. The paper has no such step; it is measured in the README.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any, Callable, Iterable

import numpy as np

from ihpe_ros.fingers import (
    CANDIDATE_FEATURES,
    DetectedFinger,
    FingerParams,
    thresholds_met,
)
from ihpe_ros.forest import CompactForest
from ihpe_ros.joints import FINGER_JOINTS, FINGERTIPS
from ihpe_ros.model_io import inconsistent_model, load_model, require_msra_layout, save_model

__all__ = ['BASELINE_FEATURES', 'CANDIDATE_PARAMS', 'FEATURE_NAMES', 'FingerVerifier',
           'candidate_features', 'train_finger_verifier', 'verifier_samples']

MODEL_KIND = 'finger_verifier'
MODEL_NAME = 'finger_verifier'

#: Features from the baseline pose: the distance (mm) of the candidate's tip to the nearest
#: baseline fingertip and of its root to the nearest baseline root, and how straight the
#: baseline holds the finger whose tip is nearest (root-to-tip distance over the bone lengths,
#: 1 = straight).
BASELINE_FEATURES = ('baseline_tip_distance_mm', 'baseline_root_distance_mm',
                     'baseline_straightness')
FEATURE_NAMES = CANDIDATE_FEATURES + BASELINE_FEATURES

#: The loose detector whose candidates the verifier judges: shorter, wider, blunter fingers and
#: tips nearer the palm than :class:`~ihpe_ros.fingers.FingerParams`' defaults, up to eight.
CANDIDATE_PARAMS = FingerParams(tip_min_dist_r=1.2, tip_min_dist_mm=35.0,
                                min_finger_length_mm=20.0, max_finger_width_mm=35.0,
                                max_tip_angle_deg=90.0, max_fingers=8)


def candidate_features(detected: list[DetectedFinger],
                       baseline_joints_mm: np.ndarray) -> np.ndarray:
    """Feature rows of the candidates (:data:`FEATURE_NAMES`).

    Parameters
    ----------
    detected : list of DetectedFinger
        From :func:`ihpe_ros.fingers.detect_stretched_fingers` (``features`` filled in).
    baseline_joints_mm : ndarray of shape (21, 3)
        The baseline pose, MSRA order, mm.

    Returns
    -------
    ndarray of shape (len(detected), len(FEATURE_NAMES)), float32
        A row is NaN where a candidate has no (or malformed) ``features``.
    """
    base = np.asarray(baseline_joints_mm, np.float64).reshape(-1, 3)
    chains = base[FINGER_JOINTS]                                        # (5, 4, 3)
    # Lengths as np.linalg.norm(..., axis=-1) computes them (sqrt of the sum of squares).
    bones = chains[:, 1:] - chains[:, :-1]                              # np.diff
    bones = np.sqrt(np.add.reduce(bones * bones, axis=2)).sum(axis=1)
    span = chains[:, -1] - chains[:, 0]
    straightness = np.sqrt(np.add.reduce(span * span, axis=1)) / np.maximum(bones, 1e-6)
    rows = np.zeros((len(detected), len(FEATURE_NAMES)), np.float32)
    n_shape = len(CANDIDATE_FEATURES)
    good = _described(detected)
    if len(good) < len(detected):
        rows[:] = np.nan              # not from the detector: never accepted by score
    if not good:
        return rows
    joints = np.array([detected[k].joints_mm for k in good])              # (G, 4, 3)
    # Distances as np.linalg.norm(..., axis=1) computes them, for all candidates at once.
    tip_d = base[FINGERTIPS][None] - joints[:, None, 3]                  # (G, 5, 3)
    tip_d = np.sqrt(np.add.reduce(tip_d * tip_d, axis=2))
    root_d = chains[None, :, 0] - joints[:, None, 0]
    root_d = np.sqrt(np.add.reduce(root_d * root_d, axis=2))
    nearest = np.argmin(tip_d, axis=1)
    at = np.arange(len(good))
    rows[good, :n_shape] = np.array([detected[k].features for k in good])
    rows[good, n_shape] = tip_d[at, nearest]
    rows[good, n_shape + 1] = root_d.min(axis=1)
    rows[good, n_shape + 2] = straightness[nearest]
    return rows


def _described(detected: list[DetectedFinger]) -> list[int]:
    """Indices of the candidates with a full row of :data:`CANDIDATE_FEATURES`."""
    return [k for k, finger in enumerate(detected)
            if finger.features is not None and len(finger.features) == len(CANDIDATE_FEATURES)]


def _passes_thresholds(detected: list[DetectedFinger], params: FingerParams,
                       rows: np.ndarray | None = None) -> np.ndarray:
    """:func:`ihpe_ros.fingers.meets_thresholds` of every candidate, in one pass.

    Parameters
    ----------
    detected : list of DetectedFinger
    params : FingerParams
    rows : ndarray of shape (len(detected), len(FEATURE_NAMES)), float32, optional
        :func:`candidate_features` of ``detected``: when every candidate's ``features`` are the
        detector's (float32, of :data:`CANDIDATE_FEATURES`' length), their first columns hold
        them as they are, and are tested instead of stacking the features again.

    Returns
    -------
    ndarray of shape (len(detected),), bool
    """
    n_shape = len(CANDIDATE_FEATURES)
    if rows is not None and all(_detector_features(finger) for finger in detected):
        return thresholds_met(rows[:, :n_shape], params)
    x = np.full((len(detected), n_shape), np.nan)
    good = [k for k, finger in enumerate(detected)
            if finger.features is not None and len(finger.features) >= n_shape]
    if good:
        x[good] = np.array([np.asarray(detected[k].features)[:n_shape] for k in good])
    return thresholds_met(x, params)


def _detector_features(finger: DetectedFinger) -> bool:
    """Whether ``finger.features`` is a float32 row of :data:`CANDIDATE_FEATURES`, as the
    detector fills it in."""
    x = finger.features
    return getattr(x, 'dtype', None) == np.float32 and len(x) == len(CANDIDATE_FEATURES)


@dataclass
class FingerVerifier:
    """Scores stretched-finger candidates and keeps the likely ones.

    Attributes
    ----------
    forest : CompactForest
        One output: the estimated probability that a candidate is a stretched finger.
    columns : ndarray of shape (forest.n_features,), int
        The columns of :func:`candidate_features` the forest reads, in its order.
    threshold : float
        Lowest score kept.
    candidate_params : FingerParams
        The detector settings the forest was trained on (use the same at test time).
    match_mm : float
        The training label: the candidate's tip within this distance of a true stretched tip.
    manifest : dict
        The model file's manifest (training data and metrics), empty when not loaded.
    """

    forest: CompactForest
    columns: np.ndarray
    threshold: float = 0.5
    candidate_params: FingerParams = CANDIDATE_PARAMS
    match_mm: float = 25.0
    manifest: dict = field(default_factory=dict)

    def scores(self, detected: list[DetectedFinger], baseline_joints_mm: np.ndarray) -> np.ndarray:
        """``(len(detected),)`` float32 scores in [0, 1] (0 for candidates without features)."""
        if not detected:
            return np.zeros(0, np.float32)
        return self._scores(candidate_features(detected, baseline_joints_mm))

    def _scores(self, rows: np.ndarray) -> np.ndarray:
        """:meth:`scores` from the :func:`candidate_features` rows."""
        x = rows[:, self.columns]
        finite = np.isfinite(x).all(axis=1)
        score = self.forest.predict(x if finite.all() else np.nan_to_num(x))[:, 0].astype(
            np.float32)
        # A candidate the features cannot describe (missing, NaN, inf) scores 0.
        score[~finite] = 0.0
        return score

    def keep(self, detected: list[DetectedFinger], baseline_joints_mm: np.ndarray,
             thresholds: FingerParams | None = None) -> list[DetectedFinger]:
        """The accepted candidates, at most five.

        Parameters
        ----------
        detected : list of DetectedFinger
            Candidates of the loose detector (``candidate_params``).
        baseline_joints_mm : ndarray of shape (21, 3)
        thresholds : FingerParams, optional
            Candidates passing these (:func:`ihpe_ros.fingers.meets_thresholds`) are kept
            whatever their score; None keeps by score alone.

        Returns
        -------
        list of DetectedFinger
            Those passing ``thresholds`` first, then by decreasing score.
        """
        if not detected:
            return []
        rows = candidate_features(detected, baseline_joints_mm)
        score = self._scores(rows)
        passes = (_passes_thresholds(detected, thresholds, rows) if thresholds is not None
                  else np.zeros(len(detected), bool))
        order = np.lexsort((-score, ~passes))
        return [detected[i] for i in order if passes[i] or score[i] >= self.threshold][:5]

    def save(self, directory: str | Path, extra_manifest: dict | None = None
             ) -> tuple[Path, Path]:
        """Write ``finger_verifier.npz`` and ``finger_verifier.json`` into ``directory``."""
        manifest = {
            'kind': MODEL_KIND,
            'features': list(FEATURE_NAMES),
            'threshold': float(self.threshold),
            'match_mm': float(self.match_mm),
            'candidate_params': asdict(self.candidate_params),
            'joint_layout': 'msra',
        }
        manifest.update(extra_manifest or {})
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        arrays = self.forest.to_arrays('forest_')
        arrays['columns'] = np.asarray(self.columns, np.int16)
        return save_model(directory, arrays, manifest, name=MODEL_NAME)

    @classmethod
    def load(cls, directory: str | Path) -> FingerVerifier:
        """Load from ``directory``; :class:`~ihpe_ros.errors.ModelFileError` if bad."""
        arrays, manifest = load_model(directory, kind=MODEL_KIND, name=MODEL_NAME)
        with inconsistent_model('finger verifier', directory):
            require_msra_layout(manifest)
            if list(manifest['features']) != list(FEATURE_NAMES):
                raise ValueError(f'features {manifest["features"]} are not this version\'s '
                                 f'{list(FEATURE_NAMES)}')
            forest = CompactForest.from_arrays(arrays, 'forest_')
            columns = arrays['columns'].astype(np.intp)
            if (forest.n_outputs != 1 or columns.shape != (forest.n_features,)
                    or columns.min(initial=0) < 0
                    or columns.max(initial=0) >= len(FEATURE_NAMES)):
                raise ValueError(f'the forest reads {forest.n_features} features (columns '
                                 f'{columns.tolist()}) and gives {forest.n_outputs} outputs; '
                                 f'expected columns of {len(FEATURE_NAMES)} features and 1 '
                                 f'output')
            known = {f.name for f in fields(FingerParams)}
            params = {k: (tuple(v) if isinstance(v, list) else v)
                      for k, v in manifest['candidate_params'].items() if k in known}
            threshold, match_mm = float(manifest['threshold']), float(manifest['match_mm'])
            if not (math.isfinite(threshold) and threshold >= 0.0):
                raise ValueError(f'threshold must be a finite number >= 0, got '
                                 f'{manifest["threshold"]!r}')
            if not (math.isfinite(match_mm) and match_mm > 0):
                raise ValueError(f'match_mm must be a positive number, got '
                                 f'{manifest["match_mm"]!r}')
            return cls(forest=forest, columns=columns, threshold=threshold,
                       candidate_params=FingerParams(**params), match_mm=match_mm,
                       manifest=manifest)


def verifier_samples(frames: Iterable[Any], pipeline: Callable[[Any], tuple | None],
                     match_mm: float = 25.0) -> tuple[np.ndarray, np.ndarray, int]:
    """Labelled candidate features from labelled frames.

    Parameters
    ----------
    frames : iterable of LabelledFrame
        With ``joints_mm`` (MSRA layout) and ``stretched``.
    pipeline : callable
        ``frame -> (candidates, baseline_joints_mm)`` or None when no hand is found: the
        tracker's segmentation, cascade and loose detection on that frame.
    match_mm : float
        A candidate is positive when its tip is within this distance of a true stretched tip.

    Returns
    -------
    x : ndarray of shape (N, len(FEATURE_NAMES)), float32
    y : ndarray of shape (N,), float32
        1 for positives, 0 otherwise.
    n_frames : int
        Frames used.
    """
    xs, ys, n_frames = [], [], 0
    for frame in frames:
        if frame.joints_mm is None or frame.stretched is None:
            continue
        n_frames += 1
        out = pipeline(frame)
        if out is None or not out[0]:
            continue
        detected, baseline = out
        true_tips = np.asarray(frame.joints_mm, np.float64)[FINGERTIPS][np.asarray(
            frame.stretched, bool)]
        xs.append(candidate_features(detected, baseline))
        tips = np.stack([f.joints_mm[3] for f in detected]).astype(np.float64)
        if len(true_tips):
            nearest = np.linalg.norm(tips[:, None] - true_tips[None], axis=2).min(axis=1)
            ys.append((nearest < match_mm).astype(np.float32))
        else:
            ys.append(np.zeros(len(detected), np.float32))
    if not xs:
        return np.zeros((0, len(FEATURE_NAMES)), np.float32), np.zeros(0, np.float32), n_frames
    return np.concatenate(xs), np.concatenate(ys), n_frames


def train_finger_verifier(x: np.ndarray, y: np.ndarray, threshold: float = 0.5,
                          n_trees: int = 32, max_depth: int = 14, min_samples_leaf: int = 5,
                          match_mm: float = 25.0, random_state: int = 0) -> FingerVerifier:
    """Fit the verifier's forest (scikit-learn RandomForestRegressor) on labelled candidates.

    Parameters
    ----------
    x : ndarray of shape (N, len(FEATURE_NAMES))
    y : ndarray of shape (N,)
        0/1 labels.
    threshold, match_mm : float
        Stored in the model (see :class:`FingerVerifier`).
    n_trees, max_depth, min_samples_leaf, random_state : int
        Forest settings.
    """
    from sklearn.ensemble import RandomForestRegressor

    x = np.asarray(x, np.float32)
    y = np.asarray(y, np.float32)
    if not (math.isfinite(threshold) and threshold >= 0.0):
        raise ValueError(f'threshold must be a finite number >= 0 (above 1: no candidate is '
                         f'added by its score), got {threshold!r}')
    if x.ndim != 2 or x.shape[1] != len(FEATURE_NAMES) or len(x) != len(y):
        raise ValueError(f'need x of shape (N, {len(FEATURE_NAMES)}) and y of shape (N,), got '
                         f'{x.shape} and {y.shape}')
    if len(np.unique(y)) < 2:
        raise ValueError(f'need positive and negative candidates, got {len(y)} labelled '
                         f'{sorted(set(y.tolist()))}')
    model = RandomForestRegressor(n_estimators=n_trees, max_depth=max_depth,
                                  min_samples_leaf=min_samples_leaf, max_features=0.5,
                                  random_state=random_state, n_jobs=1)
    model.fit(x, y)
    forest, columns = CompactForest.from_sklearn(model)
    return FingerVerifier(forest=forest, columns=np.asarray(columns, np.intp),
                          threshold=threshold, match_mm=match_mm)
