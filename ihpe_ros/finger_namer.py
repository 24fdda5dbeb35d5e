# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""A learned naming of the detected stretched fingers (an extension of the paper's Eq. 3).

Eq. 3 names each detected finger after the baseline finger whose four joints are nearest
(:func:`ihpe_ros.fingers.assign_fingers`). The baseline's fingertips are 20-25 mm off in the
median, so about one detected finger in nine gets another finger's name, and then both that
finger's refined joints and the other's baseline joints are wrong. Here a multinomial logistic
regression estimates, for each detected finger, the probability that it is the index, middle,
ring, little finger or thumb, from where it lies in the baseline's palm frame (wrist and finger
roots, the cascade's most accurate joints), its distances to each baseline finger (Eq. 3's own
cost among them), its shape, the name Eq. 3 gives it and where it lies among the other detected
fingers (:data:`NAMING_FEATURES`). The names are then the assignment, no finger claimed twice,
of the highest joint probability (the least sum of ``-log p``): Eq. 3 with a learned cost.

Training (:func:`namer_samples`, :func:`train_finger_namer`) runs the tracker's own steps
(segmentation, cascade, detection and verifier) on labelled frames; a detected finger whose tip
is within ``match_mm`` of a true stretched fingertip (one to one, nearest first) is a sample
labelled with that finger. The model is scikit-learn's ``LogisticRegression`` on standardised
features, saved as plain arrays (feature means and scales, a (5, F) weight matrix, 5 intercepts)
with a manifest like every other model: a 32-tree forest on the same features named the
held-out fingers about as well (within a point of accuracy) in 0.18 ms per frame against 0.07.
Measured in the README.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable

import numpy as np

from ihpe_ros.convex_hull_peer import match_tips_one_to_one
from ihpe_ros.fingers import DetectedFinger, assign_fingers, best_assignment
from ihpe_ros.joints import FINGER_JOINTS, FINGER_NAMES, FINGERTIPS, NUM_FINGERS, WRIST
from ihpe_ros.model_io import inconsistent_model, load_model, require_msra_layout, save_model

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


def _columns(first: str, count: int = 1) -> slice:
    """The slice of :data:`NAMING_FEATURES` from column ``first``, ``count`` wide."""
    start = NAMING_FEATURES.index(first)
    return slice(start, start + count)


_TIP, _ROOT = _columns('tip_x', 3), _columns('root_x', 3)
_TIP_TO_TIPS, _ROOT_TO_ROOTS = _columns('tip_to_index_tip', 5), _columns('root_to_index_root', 5)
_CHAIN, _EXCESS = _columns('chain_to_index', 5), _columns('chain_excess_index_mm', 5)
_SHAPE, _COUNT = _columns('length', 2), NAMING_FEATURES.index('n_detected')
_EQ3 = NAMING_FEATURES.index('eq3_index')
_RANK, _LOWER, _HIGHER = (NAMING_FEATURES.index(n) for n in ('rank_x', 'n_lower_x', 'n_higher_x'))

#: Least probability a name is given, so that ``-log p`` stays finite.
_MIN_PROBABILITY = 1e-3


def _palm_frame(baseline: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Origin (3,), rotation (3, 3) (rows x, y, z) and palm length (mm) of a (21, 3) pose.

    The rotation is NaN when the palm has no direction (the middle finger's root on the wrist,
    or a non-finite pose): the features are then non-finite and the namer falls back to Eq. 3.
    """
    origin = baseline[WRIST]
    y = (baseline[FINGER_JOINTS[1, 0]] - origin).tolist()
    length = math.sqrt(y[0] * y[0] + y[1] * y[1] + y[2] * y[2])
    if not length > 1e-6:                      # (also NaN)
        return origin, np.full((3, 3), np.nan), 1.0
    y = [c / length for c in y]
    x = (baseline[FINGER_JOINTS[3, 0]] - baseline[FINGER_JOINTS[0, 0]]).tolist()
    along = x[0] * y[0] + x[1] * y[1] + x[2] * y[2]
    x = [a - along * b for a, b in zip(x, y)]
    if x[0] * x[0] + x[1] * x[1] + x[2] * x[2] < 1e-12:
        # Degenerate palm (all roots on one line with the wrist): any x normal to y.
        x = _cross(y, [0.0, 0.0, 1.0] if abs(y[2]) < 0.9 else [1.0, 0.0, 0.0])
    norm = math.sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2])
    if not norm > 1e-9:
        return origin, np.full((3, 3), np.nan), length
    x = [c / norm for c in x]
    return origin, np.array([x, y, _cross(x, y)]), length


def _cross(a: list[float], b: list[float]) -> list[float]:
    """Cross product of two 3-vectors given as lists (np.cross costs far more on these)."""
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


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
    n = len(det)
    rows = np.zeros((n, len(NAMING_FEATURES)), np.float32)
    if not n:
        return rows
    base = np.asarray(baseline_joints_mm, np.float64).reshape(-1, 3)
    chains = base[FINGER_JOINTS]                                            # (5, 4, 3)
    joints = np.array([f.joints_mm for f in det], np.float64)               # (D, 4, 3)
    origin, rotation, palm = _palm_frame(base)
    tip = (joints[:, 3] - origin) @ rotation.T / palm
    rows[:, _TIP] = tip
    rows[:, _ROOT] = (joints[:, 0] - origin) @ rotation.T / palm
    offsets = joints[:, None] - chains[None]                                # (D, 5, 4, 3)
    joint_d2 = np.einsum('dfjk,dfjk->dfj', offsets, offsets)                # (D, 5, 4)
    rows[:, _TIP_TO_TIPS] = np.sqrt(joint_d2[:, :, 3]) / palm
    rows[:, _ROOT_TO_ROOTS] = np.sqrt(joint_d2[:, :, 0]) / palm
    squared = joint_d2.sum(axis=2)                                          # (D, 5)
    chain = np.sqrt(squared)
    rows[:, _CHAIN] = chain / palm
    rows[:, _EXCESS] = chain - chain.min(axis=1, keepdims=True)
    rows[:, _SHAPE] = np.array([[f.length_mm, f.width_mm] for f in det], np.float64) / palm
    rows[:, _COUNT] = n
    rows[np.arange(n), _EQ3 + best_assignment(squared)] = 1.0
    tip_x = tip[:, 0]
    below = tip_x[None, :] < tip_x[:, None]            # [i, j]: tip j has a smaller palm x
    lower = below.sum(axis=1)
    rows[:, _RANK] = lower / max(n - 1, 1)
    rows[:, _LOWER] = lower
    rows[:, _HIGHER] = below.sum(axis=0)
    return rows


def match_detections(detected: list[DetectedFinger], joints_mm: np.ndarray,
                     stretched: np.ndarray, match_mm: float = 25.0) -> np.ndarray:
    """The true finger of each detected finger, or -1.

    Detected tips and true stretched tips are paired one to one, nearest first, within
    ``match_mm`` (:func:`ihpe_ros.convex_hull_peer.match_tips_one_to_one`, the bench's rule).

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
    partners = match_tips_one_to_one(tips, truth, match_mm).partners      # per true tip
    paired = partners >= 0
    out[partners[paired]] = fingers[paired]
    return out


@dataclass
class FingerNamer:
    """Names detected stretched fingers from learned probabilities.

    Attributes
    ----------
    mean, scale : ndarray of shape (len(NAMING_FEATURES),), float64
        Standardisation of the features (``(x - mean) / scale``).
    coef : ndarray of shape (5, len(NAMING_FEATURES)), float64
        Weights of the five fingers (index, middle, ring, little, thumb) ...
    intercept : ndarray of shape (5,), float64
        ... and their intercepts: the probabilities are the softmax of
        ``coef @ standardised + intercept``.
    match_mm : float
        The training label's gate (see :func:`match_detections`).
    manifest : dict
        The model file's manifest (training data and metrics), empty when not loaded.
    """

    mean: np.ndarray
    scale: np.ndarray
    coef: np.ndarray
    intercept: np.ndarray
    match_mm: float = 25.0
    manifest: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.match_mm) and self.match_mm > 0):
            raise ValueError(f'finger namer match_mm must be a positive number, got '
                             f'{self.match_mm!r}')
        n = len(NAMING_FEATURES)
        shapes = {'mean': (n,), 'scale': (n,), 'coef': (NUM_FINGERS, n),
                  'intercept': (NUM_FINGERS,)}
        for name, shape in shapes.items():
            value = np.asarray(getattr(self, name), np.float64)
            if value.shape != shape or not np.isfinite(value).all():
                raise ValueError(f'finger namer {name} must be finite of shape {shape}, got '
                                 f'{value.shape}')
            setattr(self, name, value)
        if np.any(self.scale <= 0):
            raise ValueError('finger namer scales must be positive')
        # The standardisation folded into the weights: logits = x @ weight + bias.
        self._weight = (self.coef / self.scale).T                         # (F, 5)
        self._bias = self.intercept - self._weight.T @ self.mean

    def probabilities(self, detected: list[DetectedFinger],
                      baseline_joints_mm: np.ndarray) -> np.ndarray:
        """``(min(len(detected), 5), 5)`` float64: each detected finger's name probabilities.

        NaN rows where a detected finger cannot be described (non-finite joints).
        """
        return self._softmax(naming_features(detected, baseline_joints_mm))

    def _softmax(self, rows: np.ndarray) -> np.ndarray:
        """(D, F) feature rows -> (D, 5) probabilities (NaN rows where a feature is)."""
        logits = rows.astype(np.float64) @ self._weight + self._bias
        logits -= logits.max(axis=1, keepdims=True)
        p = np.exp(logits)
        return p / p.sum(axis=1, keepdims=True)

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
        best = best_assignment(-np.log(np.maximum(p, _MIN_PROBABILITY)))
        return {int(f): det[i] for i, f in enumerate(best)}

    def save(self, directory: str | Path, extra_manifest: dict | None = None
             ) -> tuple[Path, Path]:
        """Write ``finger_namer.npz`` and ``finger_namer.json`` into ``directory``."""
        manifest = {
            'kind': MODEL_KIND,
            'features': list(NAMING_FEATURES),
            'outputs': list(FINGER_NAMES),
            'model': 'multinomial logistic regression on standardised features',
            'match_mm': float(self.match_mm),
            'joint_layout': 'msra',
        }
        manifest.update(extra_manifest or {})
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        arrays = {'mean': self.mean, 'scale': self.scale, 'coef': self.coef,
                  'intercept': self.intercept}
        return save_model(directory, arrays, manifest, name=MODEL_NAME)

    @classmethod
    def load(cls, directory: str | Path) -> FingerNamer:
        """Load from ``directory``; :class:`~ihpe_ros.errors.ModelFileError` if bad."""
        n = len(NAMING_FEATURES)
        arrays, manifest = load_model(directory, kind=MODEL_KIND, name=MODEL_NAME, expected={
            'mean': ((n,), 'f'), 'scale': ((n,), 'f'), 'coef': ((NUM_FINGERS, n), 'f'),
            'intercept': ((NUM_FINGERS,), 'f')})
        with inconsistent_model('finger namer', directory):
            require_msra_layout(manifest)
            if list(manifest['features']) != list(NAMING_FEATURES):
                raise ValueError(f'features {manifest["features"]} are not this version\'s '
                                 f'{list(NAMING_FEATURES)}')
            if list(manifest['outputs']) != list(FINGER_NAMES):
                raise ValueError(f'outputs {manifest["outputs"]} are not {list(FINGER_NAMES)}')
            if not all(np.isfinite(arrays[k]).all() for k in ('mean', 'scale', 'coef',
                                                               'intercept')):
                raise ValueError('mean, scale, coef and intercept must be finite')
            return cls(mean=arrays['mean'], scale=arrays['scale'], coef=arrays['coef'],
                       intercept=arrays['intercept'], match_mm=float(manifest['match_mm']),
                       manifest=manifest)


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


def train_finger_namer(x: np.ndarray, y: np.ndarray, c: float = 1.0, match_mm: float = 25.0,
                       max_iter: int = 2000) -> FingerNamer:
    """Fit the namer (scikit-learn LogisticRegression, multinomial, on standardised features).

    Parameters
    ----------
    x : ndarray of shape (N, len(NAMING_FEATURES))
    y : ndarray of shape (N,), int in 0..4
        Samples of at least two fingers; a finger without samples gets probability ~0.
    c : float
        Inverse L2 regularisation strength (scikit-learn's ``C``).
    match_mm : float
        Stored in the model.
    max_iter : int
        L-BFGS iterations.
    """
    from sklearn.linear_model import LogisticRegression

    x = np.asarray(x, np.float64)
    y = np.asarray(y)
    if x.ndim != 2 or x.shape[1] != len(NAMING_FEATURES) or len(x) != len(y):
        raise ValueError(f'need x of shape (N, {len(NAMING_FEATURES)}) and y of shape (N,), '
                         f'got {x.shape} and {y.shape}')
    if len(y) == 0 or y.min() < 0 or y.max() >= NUM_FINGERS:
        raise ValueError(f'need labels in 0..{NUM_FINGERS - 1}, got {len(y)} samples')
    if not np.isfinite(x).all():
        raise ValueError('need finite features')
    present = np.unique(y)
    if present.size < 2:
        raise ValueError(f'need samples of at least two fingers, got only '
                         f'{FINGER_NAMES[int(y[0])]}')
    mean = x.mean(axis=0)
    scale = x.std(axis=0)
    scale[scale < 1e-9] = 1.0                  # a constant column: weight 0 either way
    model = LogisticRegression(C=c, max_iter=max_iter)
    model.fit((x - mean) / scale, y)
    coef = np.zeros((NUM_FINGERS, x.shape[1]))
    intercept = np.full(NUM_FINGERS, -30.0)    # fingers never seen: probability ~0
    if present.size == 2:
        # scikit-learn keeps one row for two classes: the logit of the second.
        coef[present[1]], intercept[present[1]] = model.coef_[0], model.intercept_[0]
        intercept[present[0]] = 0.0
    else:
        coef[present], intercept[present] = model.coef_, model.intercept_
    return FingerNamer(mean=mean, scale=scale, coef=coef, intercept=intercept,
                       match_mm=match_mm)
