# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""A learned naming of the detected stretched fingers (an extension of the paper's Eq. 3).

Eq. 3 names each detected finger after the baseline finger whose four joints are nearest
(:func:`ihpe_ros.fingers.assign_fingers`). The baseline's fingertips are 20-25 mm off in the
median, so about one detected finger in nine gets another finger's name, and then both that
finger's refined joints and the other's baseline joints are wrong. Here a small forest estimates,
for each detected finger, the probability that it is the index, middle, ring, little finger or
thumb, from where it lies in the baseline's palm frame (wrist and finger roots, the cascade's
most accurate joints), its distances to each baseline finger (Eq. 3's own cost among them), its
shape, the name Eq. 3 gives it and where it lies among the other detected fingers
(:data:`NAMING_FEATURES`). The names are then the assignment, no finger claimed twice, of the
highest joint probability (the least sum of ``-log p``): Eq. 3 with a learned cost.

Training (:func:`namer_samples`, :func:`train_finger_namer`) runs the tracker's own steps
(segmentation, cascade, detection and verifier) on labelled frames; a detected finger whose tip
is within ``match_mm`` of a true stretched fingertip (one to one, nearest first) is a sample
labelled with that finger. The forest is scikit-learn's ``RandomForestRegressor`` on one-hot
labels (its squared-error splits are the Gini splits of a classifier, and its averaged leaves
are class frequencies), exported to :class:`ihpe_ros.forest.CompactForest` and saved with a
manifest like every other model. Measured in the README.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable

import numpy as np

from ihpe_ros.errors import ModelFileError
from ihpe_ros.fingers import _PERMUTATIONS, DetectedFinger, assign_fingers
from ihpe_ros.forest import CompactForest
from ihpe_ros.joints import FINGER_JOINTS, FINGER_NAMES, FINGERTIPS, NUM_FINGERS, WRIST
from ihpe_ros.model_io import load_model, save_model

__all__ = ['FingerNamer', 'NAMING_FEATURES', 'match_detections', 'namer_samples',
           'naming_features', 'train_finger_namer']

MODEL_KIND = 'finger_namer'
MODEL_NAME = 'finger_namer'

#: The columns of :func:`naming_features`. Positions are in the baseline's palm frame (origin
#: the wrist, y towards the middle finger's root, x from the index root towards the little
#: finger's, z = x cross y) and, like every length but the ``_mm`` ones, in palm lengths
#: (wrist to middle root). ``chain_*`` is Eq. 3's distance (the root of the summed squared
#: distances of the four joints) to each baseline finger, ``chain_excess_*_mm`` its excess over
#: the least of the five; ``eq3_*`` is 1 for the name Eq. 3 gives; ``rank_x`` is the fraction
#: of the other detected fingers whose tip has a smaller palm x, ``n_lower_x`` and
#: ``n_higher_x`` their counts on either side.
NAMING_FEATURES = (
    ('tip_x', 'tip_y', 'tip_z', 'root_x', 'root_y', 'root_z')
    + tuple(f'tip_to_{n}_tip' for n in FINGER_NAMES)
    + tuple(f'root_to_{n}_root' for n in FINGER_NAMES)
    + tuple(f'chain_to_{n}' for n in FINGER_NAMES)
    + tuple(f'chain_excess_{n}_mm' for n in FINGER_NAMES)
    + ('length', 'width', 'n_detected')
    + tuple(f'eq3_{n}' for n in FINGER_NAMES)
    + ('rank_x', 'n_lower_x', 'n_higher_x'))

#: Least probability a name is given, so that ``-log p`` stays finite.
_MIN_PROBABILITY = 1e-3


def _palm_frame(baseline: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Origin (3,), rotation (3, 3) (rows x, y, z) and palm length (mm) of a (21, 3) pose."""
    origin = baseline[WRIST]
    roots = baseline[FINGER_JOINTS[:, 0]]
    y = roots[1] - origin
    length = float(np.linalg.norm(y))
    y = y / max(length, 1e-6)
    x = roots[3] - roots[0]
    x = x - (x @ y) * y
    norm = float(np.linalg.norm(x))
    if norm < 1e-6:
        # Degenerate palm (all roots on one line with the wrist): any x normal to y.
        x = np.cross(y, [0.0, 0.0, 1.0] if abs(y[2]) < 0.9 else [1.0, 0.0, 0.0])
        norm = float(np.linalg.norm(x))
    x = x / norm
    return origin, np.stack([x, y, np.cross(x, y)]), max(length, 1e-6)


def naming_features(detected: list[DetectedFinger], baseline_joints_mm: np.ndarray) -> np.ndarray:
    """Feature rows of the detected fingers (:data:`NAMING_FEATURES`).

    Parameters
    ----------
    detected : list of DetectedFinger
        At most five (the first five are described).
    baseline_joints_mm : ndarray of shape (21, 3)
        The baseline pose, MSRA order, mm.

    Returns
    -------
    ndarray of shape (min(len(detected), 5), len(NAMING_FEATURES)), float32
        Non-finite where a joint is.
    """
    det = list(detected)[:NUM_FINGERS]
    rows = np.zeros((len(det), len(NAMING_FEATURES)), np.float32)
    if not det:
        return rows
    base = np.asarray(baseline_joints_mm, np.float64).reshape(-1, 3)
    chains = base[FINGER_JOINTS]                                            # (5, 4, 3)
    joints = np.stack([np.asarray(f.joints_mm, np.float64) for f in det])  # (D, 4, 3)
    origin, rotation, palm = _palm_frame(base)
    tip_h = (joints[:, 3] - origin) @ rotation.T / palm                     # (D, 3)
    root_h = (joints[:, 0] - origin) @ rotation.T / palm
    tip_d = np.linalg.norm(joints[:, None, 3] - chains[None, :, 3], axis=2)   # (D, 5)
    root_d = np.linalg.norm(joints[:, None, 0] - chains[None, :, 0], axis=2)
    squared = np.sum((joints[:, None] - chains[None]) ** 2, axis=(2, 3))      # (D, 5)
    chain = np.sqrt(squared)
    eq3 = np.zeros((len(det), NUM_FINGERS))
    for finger, detection in assign_fingers(det, base).items():
        eq3[next(i for i, d in enumerate(det) if d is detection), finger] = 1.0
    lower = np.sum(tip_h[None, :, 0] < tip_h[:, None, 0], axis=1)
    higher = np.sum(tip_h[None, :, 0] > tip_h[:, None, 0], axis=1)
    shape = np.array([[f.length_mm, f.width_mm] for f in det], np.float64) / palm
    rows[:] = np.column_stack([
        tip_h, root_h, tip_d / palm, root_d / palm, chain / palm,
        chain - chain.min(axis=1, keepdims=True), shape, np.full(len(det), len(det)), eq3,
        lower / max(len(det) - 1, 1), lower, higher])
    return rows


def match_detections(detected: list[DetectedFinger], joints_mm: np.ndarray,
                     stretched: np.ndarray, match_mm: float = 25.0) -> np.ndarray:
    """The true finger of each detected finger, or -1.

    Detected tips and true stretched tips are paired one to one, nearest first, within
    ``match_mm``.

    Parameters
    ----------
    detected : list of DetectedFinger
    joints_mm : ndarray of shape (21, 3)
        Ground truth, MSRA order, mm.
    stretched : ndarray of shape (5,), bool
    match_mm : float

    Returns
    -------
    ndarray of shape (len(detected),), int
    """
    out = np.full(len(detected), -1, np.intp)
    fingers = np.flatnonzero(np.asarray(stretched, bool))
    if not len(detected) or not fingers.size:
        return out
    tips = np.stack([np.asarray(f.joints_mm[3], np.float64) for f in detected])
    truth = np.asarray(joints_mm, np.float64)[FINGERTIPS[fingers]]
    distance = np.linalg.norm(tips[:, None] - truth[None], axis=2)            # (D, S)
    distance = np.where(np.isfinite(distance), distance, np.inf)
    taken_d, taken_f = np.zeros(len(detected), bool), np.zeros(fingers.size, bool)
    for flat in np.argsort(distance, axis=None, kind='stable'):
        i, k = divmod(int(flat), fingers.size)
        if distance[i, k] > match_mm:
            break
        if not taken_d[i] and not taken_f[k]:
            out[i], taken_d[i], taken_f[k] = fingers[k], True, True
    return out


@dataclass
class FingerNamer:
    """Names detected stretched fingers from learned probabilities.

    Attributes
    ----------
    forest : CompactForest
        Five outputs: the probability of index, middle, ring, little finger and thumb.
    columns : ndarray of shape (forest.n_features,), int
        The columns of :func:`naming_features` the forest reads, in its order.
    match_mm : float
        The training label's gate (see :func:`match_detections`).
    manifest : dict
        The model file's manifest (training data and metrics), empty when not loaded.
    """

    forest: CompactForest
    columns: np.ndarray
    match_mm: float = 25.0
    manifest: dict = field(default_factory=dict)

    def probabilities(self, detected: list[DetectedFinger],
                      baseline_joints_mm: np.ndarray) -> np.ndarray:
        """``(min(len(detected), 5), 5)`` float32: each detected finger's name probabilities.

        NaN rows where a detected finger cannot be described (non-finite joints).
        """
        rows = naming_features(detected, baseline_joints_mm)
        if not len(rows):
            return np.zeros((0, NUM_FINGERS), np.float32)
        x = rows[:, self.columns]
        finite = np.isfinite(x).all(axis=1)
        p = self.forest.predict(np.where(np.isfinite(x), x, 0.0))[:, :NUM_FINGERS]
        p = np.clip(p, 0.0, 1.0).astype(np.float32)
        p[~finite] = np.nan
        return p

    def assign(self, detected: list[DetectedFinger],
               baseline_joints_mm: np.ndarray) -> dict[int, DetectedFinger]:
        """Name the detected fingers (at most five), no finger claimed twice.

        Falls back to Eq. 3 (:func:`ihpe_ros.fingers.assign_fingers`) when a detected finger
        or the baseline is not finite.

        Returns
        -------
        dict of int to DetectedFinger
            Finger index (0 index, 1 middle, 2 ring, 3 little, 4 thumb) to its detection.
        """
        det = list(detected)[:NUM_FINGERS]
        if not det:
            return {}
        p = self.probabilities(det, baseline_joints_mm)
        if not np.isfinite(p).all():
            return assign_fingers(det, baseline_joints_mm)
        cost = -np.log(np.maximum(p, _MIN_PROBABILITY))
        perms = _PERMUTATIONS[len(det)]
        totals = cost[np.arange(len(det))[None, :], perms].sum(axis=1)
        best = perms[int(np.argmin(totals))]
        return {int(f): det[i] for i, f in enumerate(best)}

    def save(self, directory: str | Path, extra_manifest: dict | None = None
             ) -> tuple[Path, Path]:
        """Write ``finger_namer.npz`` and ``finger_namer.json`` into ``directory``."""
        manifest = {
            'kind': MODEL_KIND,
            'features': list(NAMING_FEATURES),
            'outputs': list(FINGER_NAMES),
            'match_mm': float(self.match_mm),
            'joint_layout': 'msra',
        }
        manifest.update(extra_manifest or {})
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        arrays = self.forest.to_arrays('forest_')
        arrays['columns'] = np.asarray(self.columns, np.int16)
        return save_model(directory, arrays, manifest, name=MODEL_NAME)

    @classmethod
    def load(cls, directory: str | Path) -> FingerNamer:
        """Load from ``directory``; :class:`~ihpe_ros.errors.ModelFileError` if bad."""
        arrays, manifest = load_model(directory, kind=MODEL_KIND, name=MODEL_NAME)
        try:
            if list(manifest['features']) != list(NAMING_FEATURES):
                raise ValueError(f'features {manifest["features"]} are not this version\'s '
                                 f'{list(NAMING_FEATURES)}')
            if list(manifest['outputs']) != list(FINGER_NAMES):
                raise ValueError(f'outputs {manifest["outputs"]} are not {list(FINGER_NAMES)}')
            forest = CompactForest.from_arrays(arrays, 'forest_')
            columns = arrays['columns'].astype(np.intp)
            if (forest.n_outputs != NUM_FINGERS or columns.shape != (forest.n_features,)
                    or columns.min(initial=0) < 0
                    or columns.max(initial=0) >= len(NAMING_FEATURES)):
                raise ValueError(f'the forest reads {forest.n_features} features (columns '
                                 f'{columns.tolist()}) and gives {forest.n_outputs} outputs; '
                                 f'expected columns of {len(NAMING_FEATURES)} features and '
                                 f'{NUM_FINGERS} outputs')
            return cls(forest=forest, columns=columns, match_mm=float(manifest['match_mm']),
                       manifest=manifest)
        except (KeyError, TypeError, ValueError) as err:
            raise ModelFileError(f'finger namer in {str(directory)!r} is inconsistent: '
                                 f'{err}') from err


def namer_samples(frames: Iterable[Any], pipeline: Callable[[Any], tuple | None],
                  match_mm: float = 25.0) -> tuple[np.ndarray, np.ndarray, int]:
    """Labelled naming features from labelled frames.

    Parameters
    ----------
    frames : iterable of LabelledFrame
        With ``joints_mm`` (MSRA layout) and ``stretched``.
    pipeline : callable
        ``frame -> (detected, baseline_joints_mm)`` or None when no hand is found: the
        tracker's segmentation, cascade, detection and verifier on that frame
        (:meth:`ihpe_ros.tracker.HandTracker.detected_fingers`).
    match_mm : float
        See :func:`match_detections`.

    Returns
    -------
    x : ndarray of shape (N, len(NAMING_FEATURES)), float32
    y : ndarray of shape (N,), int
        The true finger of each sample (0 index ... 4 thumb).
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
        detected, baseline = list(out[0])[:NUM_FINGERS], out[1]
        label = match_detections(detected, frame.joints_mm, frame.stretched, match_mm)
        rows = naming_features(detected, baseline)
        keep = (label >= 0) & np.isfinite(rows).all(axis=1)
        xs.append(rows[keep])
        ys.append(label[keep])
    if not xs:
        return np.zeros((0, len(NAMING_FEATURES)), np.float32), np.zeros(0, np.intp), n_frames
    return np.concatenate(xs), np.concatenate(ys), n_frames


def train_finger_namer(x: np.ndarray, y: np.ndarray, n_trees: int = 32, max_depth: int = 20,
                       min_samples_leaf: int = 3, match_mm: float = 25.0,
                       random_state: int = 0) -> FingerNamer:
    """Fit the namer's forest (scikit-learn RandomForestRegressor on one-hot labels).

    Parameters
    ----------
    x : ndarray of shape (N, len(NAMING_FEATURES))
    y : ndarray of shape (N,), int in 0..4
    n_trees, max_depth, min_samples_leaf, random_state : int
        Forest settings (half the features tried per split).
    match_mm : float
        Stored in the model.
    """
    from sklearn.ensemble import RandomForestRegressor

    x = np.asarray(x, np.float32)
    y = np.asarray(y)
    if x.ndim != 2 or x.shape[1] != len(NAMING_FEATURES) or len(x) != len(y):
        raise ValueError(f'need x of shape (N, {len(NAMING_FEATURES)}) and y of shape (N,), '
                         f'got {x.shape} and {y.shape}')
    if len(y) == 0 or y.min() < 0 or y.max() >= NUM_FINGERS:
        raise ValueError(f'need labels in 0..{NUM_FINGERS - 1}, got {len(y)} samples')
    if len(np.unique(y)) < 2:
        raise ValueError(f'need samples of at least two fingers, got only '
                         f'{FINGER_NAMES[int(y[0])]}')
    model = RandomForestRegressor(n_estimators=n_trees, max_depth=max_depth,
                                  min_samples_leaf=min_samples_leaf, max_features=0.5,
                                  random_state=random_state, n_jobs=1)
    model.fit(x, np.eye(NUM_FINGERS, dtype=np.float64)[y])
    forest, columns = CompactForest.from_sklearn(model)
    return FingerNamer(forest=forest, columns=np.asarray(columns, np.intp), match_mm=match_mm)
