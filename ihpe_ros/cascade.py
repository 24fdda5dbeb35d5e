# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Cascaded hierarchical regression (Algorithm 1 of the paper): palm stages, then finger stages.

Conventions
-----------
* Joints are in the frame's layout (``frame.layout``), mm, camera optical frame.
* The *hand's in-plane angle* ``theta`` rotates the normalised hand frame (fingers pointing up the
  image, ``(0, -1)``) onto the camera's x-y plane: ``camera_xy = R(theta) @ hand_xy``. It is taken
  from the current palm estimate (first palm joint -> middle-finger root) at every stage, and, for
  the initial pose, from the segmenter's forearm direction when there is one.
* Every stage regresses the residual ``R(-theta) (truth - estimate)`` (mm, rotation-normalised)
  from pose-indexed depth-difference features (:func:`ihpe_ros.features.pose_indexed_features`)
  whose offsets are metric (mm) and rotated by ``theta``: models transfer across resolutions and
  focal lengths.
* Palm stages regress ``layout.palm_joints``; finger stages regress, per finger, the joints after
  its root, with the palm fixed. The five finger forests of a stage are stacked into one
  :class:`~ihpe_ros.forest.CompactForest` and evaluated in a single traversal.
"""

from __future__ import annotations

import math
import operator
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ihpe_ros.camera import Intrinsics
from ihpe_ros.features import (
    BACKGROUND_MM,
    pose_indexed_features,
    prepare_feature_image,
    random_pose_features,
)
from ihpe_ros.forest import CompactForest, train_forest
from ihpe_ros.frames import LabelledFrame
from ihpe_ros.joints import JointLayout, layout_by_name
from ihpe_ros.model_io import inconsistent_model, load_model, save_model
from ihpe_ros.segmentation import segment_hand

__all__ = ['MAX_STARTS', 'CascadedHandRegressor', 'SimpleSegment', 'segment_from_mask']

MODEL_KIND = 'cascade'
MODEL_NAME = 'cascade'
#: Most initial palms :meth:`CascadedHandRegressor.predict` can start from (``n_starts``).
MAX_STARTS = 9


@dataclass
class SimpleSegment:
    """The fields of a hand segment the cascade uses (duck-typed ``HandSegment``).

    Attributes
    ----------
    found : bool
    mask : ndarray of shape (H, W), bool
    center_mm : ndarray of shape (3,), float, mm
    forearm_dir_uv : ndarray of shape (2,) or None
    bbox : tuple of int (x0, y0, x1, y1) or None
    reason : str
    """

    found: bool
    mask: np.ndarray | None = None
    center_mm: np.ndarray | None = None
    forearm_dir_uv: np.ndarray | None = None
    bbox: tuple[int, int, int, int] | None = None
    reason: str = ''


def segment_from_mask(depth_mm: np.ndarray, intrinsics: Intrinsics,
                      mask: np.ndarray) -> SimpleSegment:
    """A segment from a given hand mask: 3D centroid of the masked valid pixels, no forearm.

    Parameters
    ----------
    depth_mm : ndarray of shape (H, W), mm
    intrinsics : Intrinsics
    mask : ndarray of shape (H, W), bool
    """
    depth = np.asarray(depth_mm, dtype=np.float32)
    mask = np.asarray(mask, dtype=bool) & (depth > 0) & np.isfinite(depth)
    vv, uu = np.nonzero(mask)
    if vv.size == 0:
        return SimpleSegment(found=False, reason='empty hand mask')
    z = depth[vv, uu].astype(np.float64)
    pts = intrinsics.unproject(np.stack([uu, vv, z], axis=1))
    bbox = (int(uu.min()), int(vv.min()), int(uu.max()) + 1, int(vv.max()) + 1)
    return SimpleSegment(found=True, mask=mask, center_mm=pts.mean(axis=0), bbox=bbox)


def _rotate(v: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Rotate the x-y components of (..., 3) vectors by ``theta`` radians.

    ``theta`` broadcasts against ``v.shape[:-1]``; z is unchanged.
    """
    v = np.asarray(v, dtype=np.float64)
    c = np.cos(theta)
    s = np.sin(theta)
    x = c * v[..., 0] - s * v[..., 1]
    # Filled in place (np.stack of a broadcast z cost more than the rotation on a few joints).
    out = np.empty(x.shape + (3,))
    out[..., 0] = x
    out[..., 1] = s * v[..., 0] + c * v[..., 1]
    out[..., 2] = v[..., 2]
    return out


def _rotate_fast(v: np.ndarray, theta: float) -> np.ndarray:
    """Rotate the x-y components of (K, 3) vectors by one angle ``theta`` (radians)."""
    c, s = math.cos(theta), math.sin(theta)
    rot = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
    return v @ rot


def _perturbed_palm(palm: np.ndarray, center: np.ndarray, angle: float, scale: float,
                    shift_mm: np.ndarray) -> np.ndarray:
    """Training's perturbation of an initial palm (P, 3) mm: turned by ``angle`` (radians) in
    the image plane and scaled by ``scale`` about ``center`` (3,) mm, then shifted by
    ``shift_mm`` (3,)."""
    return center + scale * _rotate(palm - center, np.array(angle)) + shift_mm


def _rotate_batch(v: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Rotate the x-y components of (B, K, 3) vectors by one angle per batch ``theta`` (B,)."""
    if v.shape[0] == 1:
        return _rotate_fast(v[0], float(theta[0]))[None]
    return _rotate(v, theta[:, None])


def _angle_of(direction_xy: np.ndarray) -> np.ndarray:
    """In-plane angle that maps the hand frame's up (0, -1) onto ``direction_xy`` (..., 2)."""
    return np.arctan2(direction_xy[..., 0], -direction_xy[..., 1])


def _crop(depth_mm: np.ndarray, mask: np.ndarray, intrinsics: Intrinsics,
          bbox: tuple[int, int, int, int] | None) -> tuple[np.ndarray, Intrinsics]:
    """Padded feature image of the mask's box (reads outside are background either way)."""
    if bbox is None:
        vv, uu = np.nonzero(mask)
        bbox = (int(uu.min()), int(vv.min()), int(uu.max()) + 1, int(vv.max()) + 1)
    x0, y0, x1, y1 = bbox
    h, w = y1 - y0, x1 - x0
    image = np.full((h + 2, w + 2), BACKGROUND_MM, dtype=np.float32)
    image[1:-1, 1:-1] = prepare_feature_image(depth_mm[y0:y1, x0:x1], mask[y0:y1, x0:x1])
    intr = Intrinsics(intrinsics.fx, intrinsics.fy, intrinsics.cx - x0, intrinsics.cy - y0,
                      max(1, x1 - x0), max(1, y1 - y0))
    return image, intr


class CascadedHandRegressor:
    """Cascaded hierarchical hand-pose regressor (paper Section 2, Algorithm 1).

    Parameters
    ----------
    n_palm_stages, n_finger_stages : int
        T1 and T2 of the paper (3 and 3).
    n_trees, max_depth, max_features, min_samples_leaf, min_impurity_decrease : forest settings
        (paper Table 4: 8, 20, 200, 5, 1e-6).
    forest_kind : {'extra', 'random'}
        ExtraTrees (random thresholds, fast) or RandomForest (best threshold).
    n_candidates : int
        Size of each palm stage's random bank of candidate features (almost all end up used, and
        inference cost grows with the number used).
    finger_candidates : int, optional
        The same for each finger forest (None: ``n_candidates``); a finger stage evaluates five.
        300 costs no accuracy against 600 (measured: 43.2 vs 42.8 mm held out) and halves the
        finger stages' feature time.
    palm_offset_mm, finger_offset_mm : float
        Largest probe distance from the reference joint, mm.
    n_init : int
        Initialisations per training image (the first unperturbed, the others perturbed).
    init_rotation_deg, init_translation_mm, init_scale : float
        Standard deviation of the rotation and translation perturbations, half-range of the scale.
    segmentation : {'auto', 'segmenter', 'mask'}
        How training frames are segmented: with :func:`ihpe_ros.segmentation.segment_hand`
        (consistent with test time; 'auto' is the same), or from the ground-truth mask.
    values_dtype : {'float16', 'float32'}
        Leaf values as stored.
    min_segment_iou : float
        Training frames whose segmentation overlaps the ground-truth mask less than this (IoU)
        are segmented from the ground-truth mask instead.
    update_folds : int
        Training samples are moved to the next stage by forests that did not see their frame
        (``update_folds``-fold, by frame; the shipped forest is trained on all frames). 0 or 1:
        in-sample updates (faster, but later stages then learn from too-small residuals).
    random_state : int
    n_jobs : int
        scikit-learn threads.
    verbose : bool
        Print one line per stage.
    """

    def __init__(self, n_palm_stages: int = 3, n_finger_stages: int = 3, n_trees: int = 8,
                 max_depth: int = 20, max_features: int = 200, min_samples_leaf: int = 5,
                 min_impurity_decrease: float = 1e-6, forest_kind: str = 'extra',
                 n_candidates: int = 600, finger_candidates: int | None = 300,
                 palm_offset_mm: float = 80.0,
                 finger_offset_mm: float = 50.0, n_init: int = 3,
                 init_rotation_deg: float = 15.0, init_translation_mm: float = 12.0,
                 init_scale: float = 0.1, segmentation: str = 'auto',
                 values_dtype: str = 'float16', min_segment_iou: float = 0.5,
                 update_folds: int = 2,
                 random_state: int = 0, n_jobs: int = 1, verbose: bool = False) -> None:
        self.n_palm_stages = n_palm_stages
        self.n_finger_stages = n_finger_stages
        self.n_trees = n_trees
        self.max_depth = max_depth
        self.max_features = max_features
        self.min_samples_leaf = min_samples_leaf
        self.min_impurity_decrease = min_impurity_decrease
        self.forest_kind = forest_kind
        self.n_candidates = n_candidates
        self.finger_candidates = finger_candidates
        self.palm_offset_mm = palm_offset_mm
        self.finger_offset_mm = finger_offset_mm
        self.n_init = n_init
        self.init_rotation_deg = init_rotation_deg
        self.init_translation_mm = init_translation_mm
        self.init_scale = init_scale
        self.segmentation = segmentation
        self.values_dtype = values_dtype
        self.min_segment_iou = min_segment_iou
        self.update_folds = update_folds
        self.random_state = random_state
        self.n_jobs = n_jobs
        self.verbose = verbose

    # ------------------------------------------------------------------ geometry helpers
    def _palm_angle(self, palm: np.ndarray) -> np.ndarray:
        """In-plane angle of palm estimates (..., P, 3): first palm joint -> middle root."""
        d = palm[..., self.middle_in_palm_, :2] - palm[..., 0, :2]
        return _angle_of(d)

    def _initial_palm(self, seg: Any) -> tuple[np.ndarray, float]:
        """Mean palm shape at the segment's centre, rotated to its forearm direction."""
        theta = 0.0
        fdir = getattr(seg, 'forearm_dir_uv', None)
        if fdir is not None and np.all(np.isfinite(fdir)):
            theta = float(_angle_of(-np.asarray(fdir, dtype=np.float64)))
        center = np.asarray(seg.center_mm, dtype=np.float64)
        palm = center + _rotate(self.mean_palm_, np.array(theta))
        return palm, theta

    def _initial_fingers(self, palm: np.ndarray) -> np.ndarray:
        """(S, P, 3) palm estimates -> (S, 5, K, 3) initial finger joints after the roots."""
        theta = self._palm_angle(palm)                                     # (S,)
        length = np.linalg.norm(palm[:, self.middle_in_palm_] - palm[:, 0], axis=-1)
        scale = np.clip(length / self.mean_palm_length_, 0.8, 1.25)       # (S,)
        roots = palm[:, self.root_in_palm_]                                # (S, 5, 3)
        offsets = _rotate(self.mean_fingers_[None], theta[:, None, None])  # (S, 5, K, 3)
        return roots[:, :, None, :] + scale[:, None, None, None] * offsets

    def _segment(self, frame: LabelledFrame, segmenter: Callable | None) -> Any:
        depth = np.asarray(frame.depth_mm, dtype=np.float32)
        if segmenter is not None:
            seg = segmenter(depth, frame.intrinsics)
            if seg.found and frame.mask is None:
                return seg
            if seg.found:
                # Training only: refuse segmentations that missed the labelled hand.
                truth = np.asarray(frame.mask, dtype=bool)
                union = np.count_nonzero(seg.mask | truth)
                iou = np.count_nonzero(seg.mask & truth) / max(union, 1)
                if iou >= self.min_segment_iou:
                    return seg
        if frame.mask is not None:
            return segment_from_mask(depth, frame.intrinsics, frame.mask)
        return segment_from_mask(depth, frame.intrinsics, depth > 0)

    # ------------------------------------------------------------------ training
    def fit(self, frames: Iterable[LabelledFrame], progress: Callable[[str], None] | None = None
            ) -> CascadedHandRegressor:
        """Train all stages on labelled frames.

        Parameters
        ----------
        frames : iterable of LabelledFrame
            Depth, intrinsics, joints (``frame.layout`` order, mm) and, for ``segmentation='mask'``
            or as a fallback, the hand mask. All frames must share one layout.
        progress : callable, optional
            Called with a short message after each step.

        Returns
        -------
        self
        """
        say = progress or (print if self.verbose else (lambda _msg: None))
        rng = np.random.default_rng(self.random_state)
        if self.segmentation not in ('auto', 'segmenter', 'mask'):
            raise ValueError(f"segmentation must be 'auto', 'segmenter' or 'mask', got "
                             f'{self.segmentation!r}')
        segmenter = None if self.segmentation == 'mask' else segment_hand
        images, intrs, truths, segs = [], [], [], []
        layout: JointLayout | None = None
        t_start = time.perf_counter()
        for frame in frames:
            if frame.joints_mm is None:
                continue
            if layout is None:
                layout = frame.layout
            elif frame.layout.name != layout.name:
                raise ValueError(f'frames mix joint layouts {layout.name!r} and '
                                 f'{frame.layout.name!r}')
            seg = self._segment(frame, segmenter)
            if not seg.found:
                continue
            depth = np.asarray(frame.depth_mm, dtype=np.float32)
            image, intr = _crop(depth, seg.mask, frame.intrinsics, getattr(seg, 'bbox', None))
            images.append(image)
            intrs.append(intr)
            truths.append(np.asarray(frame.joints_mm, dtype=np.float64))
            segs.append(SimpleSegment(True, None, np.asarray(seg.center_mm, np.float64),
                                      getattr(seg, 'forearm_dir_uv', None)))
        if layout is None or len(images) < 2:
            raise ValueError(f'need at least 2 labelled frames with a hand, got {len(images)}')
        self._set_layout(layout)
        n_frames = len(images)
        truth = np.stack(truths)                                            # (N, J, 3)
        say(f'segmented {n_frames} frames in {time.perf_counter() - t_start:.1f} s')

        palm_idx = np.asarray(layout.palm_joints)
        gt_palm = truth[:, palm_idx]                                        # (N, P, 3)
        gt_theta = self._palm_angle(gt_palm)
        centers = np.stack([s.center_mm for s in segs])
        self.mean_palm_ = _rotate(gt_palm - centers[:, None], -gt_theta[:, None]).mean(axis=0)
        self.mean_palm_length_ = float(np.linalg.norm(
            gt_palm[:, self.middle_in_palm_] - gt_palm[:, 0], axis=-1).mean())
        fingers = np.asarray(layout.finger_joints)                          # (5, K+1)
        rel = truth[:, fingers[:, 1:]] - truth[:, fingers[:, :1]]           # (N, 5, K, 3)
        self.mean_fingers_ = _rotate(rel, -gt_theta[:, None, None]).mean(axis=0)

        # Initialisations: n_init per frame, the first unperturbed.
        m = self.n_init
        owner = np.repeat(np.arange(n_frames), m)                           # (S,)
        palm = np.empty((n_frames * m, len(palm_idx), 3))
        for i, seg in enumerate(segs):
            base, theta0 = self._initial_palm(seg)
            for k in range(m):
                p = base
                if k > 0:
                    dtheta = math.radians(self.init_rotation_deg) * rng.standard_normal()
                    scale = 1.0 + self.init_scale * rng.uniform(-1.0, 1.0)
                    shift = self.init_translation_mm * rng.standard_normal(3)
                    p = _perturbed_palm(base, segs[i].center_mm, dtheta, scale, shift)
                palm[i * m + k] = p
        target_palm = gt_palm[owner]
        # Folds by frame (all initialisations of a frame in one fold) for out-of-fold updates.
        fold = (rng.permutation(n_frames) % max(self.update_folds, 1))[owner]
        say(f'initial palm error {np.linalg.norm(palm - target_palm, axis=-1).mean():.1f} mm')

        self.palm_stages_ = []
        for t in range(self.n_palm_stages):
            t0 = time.perf_counter()
            theta = self._palm_angle(palm)
            bank = random_pose_features(self.n_candidates, len(palm_idx), self.palm_offset_mm, rng)
            X = self._bank_features(images, intrs, owner, palm, theta, bank)
            y = _rotate(target_palm - palm, -theta[:, None]).reshape(len(palm), -1)
            compact, used, delta = self._train_stage(X, y, rng, fold)
            stage = {'forest': compact,
                     'joint': palm_idx[bank['joint'][used]].astype(np.intp),
                     'offsets': bank['offsets'][used],
                     'use_ref_depth': bank['use_ref_depth'][used]}
            delta = delta.reshape(palm.shape)
            palm = palm + _rotate(delta, theta[:, None])
            self.palm_stages_.append(stage)
            err = np.linalg.norm(palm - target_palm, axis=-1).mean()
            say(f'palm stage {t + 1}/{self.n_palm_stages}: {len(palm)} samples, '
                f'{compact.n_nodes} nodes, train palm error {err:.1f} mm, '
                f'{time.perf_counter() - t0:.1f} s')

        # Finger stages.
        k_joints = fingers.shape[1] - 1
        theta = self._palm_angle(palm)
        cur = self._initial_fingers(palm)                                   # (S, 5, K, 3)
        target = truth[owner][:, fingers[:, 1:]]                            # (S, 5, K, 3)
        self.finger_stages_ = []
        for t in range(self.n_finger_stages):
            t0 = time.perf_counter()
            compacts, joints, offsets, use_ref, deltas = [], [], [], [], []
            for f in range(fingers.shape[0]):
                stage_joints = np.concatenate([palm[:, self.root_in_palm_[f]][:, None], cur[:, f]],
                                              axis=1)                       # (S, K+1, 3)
                bank = random_pose_features(self.finger_candidates or self.n_candidates,
                                            k_joints + 1,
                                            self.finger_offset_mm, rng)
                X = self._bank_features(images, intrs, owner, stage_joints, theta, bank)
                y = _rotate(target[:, f] - cur[:, f], -theta[:, None]).reshape(len(cur), -1)
                compact, used, delta = self._train_stage(X, y, rng, fold)
                compacts.append(compact)
                joints.append(fingers[f][bank['joint'][used]])
                offsets.append(bank['offsets'][used])
                use_ref.append(bank['use_ref_depth'][used])
                deltas.append(delta.reshape(len(cur), k_joints, 3))
            for f in range(fingers.shape[0]):
                cur[:, f] = cur[:, f] + _rotate(deltas[f], theta[:, None])
            stacked = CompactForest.stack(compacts)
            self.finger_stages_.append({
                'forest': stacked, 'joint': np.concatenate(joints).astype(np.intp),
                'offsets': np.concatenate(offsets), 'use_ref_depth': np.concatenate(use_ref)})
            err = np.linalg.norm(cur - target, axis=-1).mean()
            say(f'finger stage {t + 1}/{self.n_finger_stages}: {stacked.n_nodes} nodes, '
                f'train finger error {err:.1f} mm, {time.perf_counter() - t0:.1f} s')
        self.n_training_frames_ = n_frames
        self.training_time_s_ = time.perf_counter() - t_start
        return self

    def _set_layout(self, layout: JointLayout) -> None:
        lengths = {len(f) for f in layout.finger_joints}
        if len(lengths) != 1 or lengths == {1}:
            raise ValueError(f'layout {layout.name!r}: the cascade needs fingers of equal length '
                             f'(at least 2 joints), got {sorted(lengths)}')
        self.layout_ = layout
        self._palm_idx = np.asarray(layout.palm_joints, dtype=np.intp)
        self._finger_rest = np.asarray(layout.finger_joints, dtype=np.intp)[:, 1:].copy()
        palm = list(layout.palm_joints)
        self.root_in_palm_ = np.array([palm.index(f[0]) for f in layout.finger_joints])
        self.middle_in_palm_ = int(self.root_in_palm_[1])

    def _train_stage(self, X: np.ndarray, y: np.ndarray, rng: np.random.Generator,
                     fold: np.ndarray) -> tuple[CompactForest, np.ndarray, np.ndarray]:
        """Fit a stage forest; return it, its used bank columns, and the training update.

        With ``update_folds >= 2`` the update of each training sample comes from forests trained
        without its frame (out-of-fold), so that later stages see residuals as large as at test
        time; otherwise it is the in-sample prediction.
        """
        forest = self._train(X, y, rng)
        compact, used = CompactForest.from_sklearn(forest, values_dtype=self.values_dtype)
        if self.update_folds < 2:
            return compact, used, compact.predict(X[:, used])
        delta = np.empty(y.shape, dtype=np.float32)
        for k in range(self.update_folds):
            held = fold == k
            if not held.any():
                continue
            if held.all():
                delta[held] = compact.predict(X[held][:, used])
                continue
            part = self._train(X[~held], y[~held], rng)
            delta[held] = part.predict(X[held]).reshape(int(held.sum()), -1)
        return compact, used, delta

    def _train(self, X: np.ndarray, y: np.ndarray, rng: np.random.Generator):
        return train_forest(X, y, kind=self.forest_kind, n_trees=self.n_trees,
                            max_depth=self.max_depth, max_features=self.max_features,
                            min_samples_leaf=self.min_samples_leaf,
                            min_impurity_decrease=self.min_impurity_decrease,
                            random_state=int(rng.integers(2**31 - 1)), n_jobs=self.n_jobs)

    @staticmethod
    def _bank_features(images, intrs, owner, joints, theta, bank) -> np.ndarray:
        """Features of every sample for a bank: (S, n_candidates) float32."""
        X = np.empty((len(owner), bank['joint'].shape[0]), dtype=np.float32)
        starts = np.flatnonzero(np.r_[True, owner[1:] != owner[:-1]])
        ends = np.r_[starts[1:], len(owner)]
        for a, b in zip(starts, ends):
            i = owner[a]
            X[a:b] = pose_indexed_features(images[i], intrs[i], joints[a:b], theta[a:b],
                                           bank['joint'], bank['offsets'], bank['use_ref_depth'],
                                           padded=True)
        return X

    # ------------------------------------------------------------------ inference
    def _check_fitted(self) -> None:
        if not hasattr(self, 'palm_stages_'):
            raise RuntimeError('CascadedHandRegressor is not fitted; call fit() or load()')

    def start_perturbations(self, n_starts: int) -> np.ndarray:
        """How :meth:`predict` perturbs the initial palm for each of ``n_starts`` starts.

        A fixed pattern on the scale of the training's perturbations (``init_rotation_deg``,
        ``init_translation_mm``, ``init_scale``): unperturbed, rotated both ways, shifted right,
        left, down and up, scaled up and down, in that order, the first ``n_starts`` of them.
        Odd counts keep the set symmetric (3: the rotations; 5: and the x shifts; 7: and the y
        shifts; 9: and the scales).

        Parameters
        ----------
        n_starts : int
            1 to :data:`MAX_STARTS`.

        Returns
        -------
        ndarray of shape (n_starts, 4), float64
            Per start: in-plane rotation about the segment's centre (radians), scale about it,
            and shift along the camera's x and y (mm).
        """
        n_starts = operator.index(n_starts)
        if not 1 <= n_starts <= MAX_STARTS:
            raise ValueError(f'n_starts must be 1 to {MAX_STARTS}, got {n_starts}')
        r, t, s = math.radians(self.init_rotation_deg), self.init_translation_mm, self.init_scale
        pattern = np.array([[0, 1, 0, 0], [r, 1, 0, 0], [-r, 1, 0, 0], [0, 1, t, 0],
                            [0, 1, -t, 0], [0, 1, 0, t], [0, 1, 0, -t], [0, 1 + s, 0, 0],
                            [0, 1 - s, 0, 0]], dtype=np.float64)
        return pattern[:n_starts]

    def _initial_palms(self, segment: Any, starts: np.ndarray) -> np.ndarray:
        """(K, P, 3) float64 mm: the initial palm perturbed by each of ``starts`` ((K, 4), as
        :meth:`start_perturbations` gives them) as in training (rotation and scale about the
        segment's centre, then the shift); the unperturbed start is the initial palm itself."""
        palm, _ = self._initial_palm(segment)
        center = np.asarray(segment.center_mm, dtype=np.float64)
        palms = np.empty((starts.shape[0],) + palm.shape)
        for k, (angle, scale, dx, dy) in enumerate(starts):
            palms[k] = palm if (angle, scale, dx, dy) == (0.0, 1.0, 0.0, 0.0) else (
                _perturbed_palm(palm, center, angle, scale, np.array([dx, dy, 0.0])))
        return palms

    def _hand_angles(self, joints: np.ndarray) -> np.ndarray:
        """(K, J, 3) poses -> (K,) float64 in-plane angles (first palm joint -> middle root)."""
        if joints.shape[0] == 1:
            # The hot one-start case, with scalar math.
            view, p0 = joints[0], self._palm_idx[0]
            mid = self._palm_idx[self.middle_in_palm_]
            return np.array([math.atan2(view[mid, 0] - view[p0, 0], view[p0, 1] - view[mid, 1])])
        return self._palm_angle(joints[:, self._palm_idx])

    def _run_stages(self, image: np.ndarray, intr: Intrinsics, joints: np.ndarray) -> None:
        """Algorithm 1 on a batch of poses ``joints`` (K, J, 3) float64 mm, in place: the palm
        stages from the palm joints it holds, then the fingers' initial joints and stages."""
        n = joints.shape[0]
        palm_idx, rest = self._palm_idx, self._finger_rest
        for stage in self.palm_stages_:
            theta = self._hand_angles(joints)
            X = pose_indexed_features(image, intr, joints, theta, stage['joint'],
                                      stage['offsets'], stage['use_ref_depth'], padded=True)
            delta = stage['forest'].predict(X).reshape(n, -1, 3)
            joints[:, palm_idx] += _rotate_batch(delta, theta)
        theta = self._hand_angles(joints)
        joints[:, rest] = self._initial_fingers(joints[:, palm_idx])
        for stage in self.finger_stages_:
            X = pose_indexed_features(image, intr, joints, theta, stage['joint'],
                                      stage['offsets'], stage['use_ref_depth'], padded=True)
            delta = stage['forest'].predict(X).reshape(n, -1, 3)
            joints[:, rest.reshape(-1)] += _rotate_batch(delta, theta)

    def predict(self, depth_mm: np.ndarray, intrinsics: Intrinsics, segment: Any = None,
                return_timings: bool = False, n_starts: int = 1):
        """Estimate the joints of the hand in one depth frame.

        Parameters
        ----------
        depth_mm : ndarray of shape (H, W), uint16 or float32, mm
        intrinsics : Intrinsics
            The frame's camera (any resolution or focal length).
        segment : HandSegment, optional
            Precomputed segmentation (``mask``, ``center_mm``, ``forearm_dir_uv``, ``bbox``);
            computed with :func:`ihpe_ros.segmentation.segment_hand` when None.
        return_timings : bool
            Also return a dict of stage times in ms.
        n_starts : int
            1 (the paper's cascade) to :data:`MAX_STARTS`: run the whole cascade from this many
            initial palms (:meth:`start_perturbations`) and take the per-coordinate median of
            the results; more accurate and slower (figures in the README's Accuracy section).

        Returns
        -------
        ndarray of shape (J, 3), float32
            Joints in the training layout, mm, camera optical frame; all NaN when no hand was
            found.
        """
        self._check_fitted()
        starts = None if n_starts == 1 else self.start_perturbations(n_starts)
        timings: dict[str, float] = {}
        t0 = time.perf_counter()
        depth = np.asarray(depth_mm)
        if segment is None:
            segment = segment_hand(depth.astype(np.float32, copy=False), intrinsics)
            timings['segment_ms'] = (time.perf_counter() - t0) * 1e3
        out = np.full((self.layout_.num_joints, 3), np.nan, dtype=np.float32)
        if not segment.found:
            return (out, timings) if return_timings else out
        t1 = time.perf_counter()
        image, intr = _crop(depth, segment.mask, intrinsics, getattr(segment, 'bbox', None))
        if starts is None:
            # The paper's cascade (the hot path): the unperturbed initial palm only.
            joints = np.zeros((1, self.layout_.num_joints, 3), dtype=np.float64)
            joints[0, self._palm_idx] = self._initial_palm(segment)[0]
        else:
            joints = np.zeros((starts.shape[0], self.layout_.num_joints, 3), dtype=np.float64)
            joints[:, self._palm_idx] = self._initial_palms(segment, starts)
        self._run_stages(image, intr, joints)
        timings['cascade_ms'] = (time.perf_counter() - t1) * 1e3
        # The per-coordinate median of the starts' poses (the pose itself for one start).
        out[:] = joints[0] if len(joints) == 1 else np.median(joints, axis=0)
        return (out, timings) if return_timings else out

    def predict_frames(self, frames: Iterable[LabelledFrame], use_mask: bool = False
                       ) -> np.ndarray:
        """Predict every frame: (N, J, 3) float32 mm (NaN rows where no hand was found).

        With ``use_mask`` the frames' ground-truth masks replace the segmenter.
        """
        out = []
        for frame in frames:
            seg = None
            if use_mask and frame.mask is not None:
                seg = segment_from_mask(frame.depth_mm, frame.intrinsics, frame.mask)
            out.append(self.predict(frame.depth_mm, frame.intrinsics, segment=seg))
        return np.stack(out) if out else np.zeros((0, 0, 3), np.float32)

    # ------------------------------------------------------------------ persistence
    _PARAMS = ('n_palm_stages', 'n_finger_stages', 'n_trees', 'max_depth', 'max_features',
               'min_samples_leaf', 'min_impurity_decrease', 'forest_kind', 'n_candidates',
               'finger_candidates',
               'palm_offset_mm', 'finger_offset_mm', 'n_init', 'init_rotation_deg',
               'init_translation_mm', 'init_scale', 'segmentation', 'values_dtype',
               'min_segment_iou', 'update_folds', 'random_state')

    def get_params(self) -> dict[str, Any]:
        """Constructor parameters (scikit-learn style)."""
        return {name: getattr(self, name) for name in self._PARAMS}

    def save(self, directory: str | Path, extra_manifest: dict[str, Any] | None = None
             ) -> tuple[Path, Path]:
        """Write ``cascade.npz`` and ``cascade.json`` into ``directory`` (created if missing).

        Parameters
        ----------
        directory : str or Path
        extra_manifest : dict, optional
            Training data description, command, metrics, ... merged into the manifest.
        """
        self._check_fitted()
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        arrays: dict[str, np.ndarray] = {
            'mean_palm': self.mean_palm_.astype(np.float32),
            'mean_fingers': self.mean_fingers_.astype(np.float32),
        }
        for kind, stages in (('palm', self.palm_stages_), ('finger', self.finger_stages_)):
            for t, stage in enumerate(stages):
                prefix = f'{kind}{t}_'
                arrays.update(stage['forest'].to_arrays(prefix))
                arrays[prefix + 'joint'] = stage['joint'].astype(np.int16)
                arrays[prefix + 'offsets'] = stage['offsets'].astype(np.float32)
                arrays[prefix + 'use_ref_depth'] = stage['use_ref_depth'].astype(np.uint8)
        manifest = {
            'kind': MODEL_KIND,
            'layout': self.layout_.name,
            'n_joints': self.layout_.num_joints,
            'params': self.get_params(),
            'mean_palm_length_mm': self.mean_palm_length_,
            'features': {'type': 'pose-indexed depth difference, metric offsets (mm) rotated by '
                                 'the in-plane hand angle', 'background_mm': BACKGROUND_MM},
            'n_training_frames': getattr(self, 'n_training_frames_', None),
            'training_time_s': getattr(self, 'training_time_s_', None),
        }
        manifest.update(extra_manifest or {})
        return save_model(directory, arrays, manifest, name=MODEL_NAME)

    @classmethod
    def load(cls, directory: str | Path) -> CascadedHandRegressor:
        """Load a cascade written by :meth:`save`; raises ModelFileError on any problem."""
        arrays, manifest = load_model(directory, kind=MODEL_KIND, name=MODEL_NAME)
        path = Path(directory)
        with inconsistent_model('cascade model', path):
            model = cls(**manifest['params'])
            model._set_layout(layout_by_name(manifest['layout']))
            model.mean_palm_length_ = float(manifest['mean_palm_length_mm'])
            model.mean_palm_ = arrays['mean_palm'].astype(np.float64)
            model.mean_fingers_ = arrays['mean_fingers'].astype(np.float64)
            n_palm = len(model.layout_.palm_joints)
            fingers = np.asarray(model.layout_.finger_joints)
            if model.mean_palm_.shape != (n_palm, 3) or model.mean_fingers_.shape != (
                    fingers.shape[0], fingers.shape[1] - 1, 3):
                raise ValueError('mean shapes do not match the layout')
            model.n_training_frames_ = manifest.get('n_training_frames')
            model.palm_stages_ = [cls._load_stage(arrays, f'palm{t}_', n_palm * 3)
                                  for t in range(model.n_palm_stages)]
            model.finger_stages_ = [
                cls._load_stage(arrays, f'finger{t}_', (fingers.shape[1] - 1) * 3)
                for t in range(model.n_finger_stages)]
            for stage in model.palm_stages_ + model.finger_stages_:
                if stage['joint'].size and stage['joint'].max() >= model.layout_.num_joints:
                    raise ValueError('a feature refers to a joint outside the layout')
        return model

    @staticmethod
    def _load_stage(arrays: dict[str, np.ndarray], prefix: str, n_outputs: int) -> dict:
        forest = CompactForest.from_arrays(arrays, prefix)
        if forest.n_outputs != n_outputs:
            raise ValueError(f'{prefix}values has {forest.n_outputs} outputs, '
                             f'expected {n_outputs}')
        stage = {'forest': forest, 'joint': arrays[prefix + 'joint'].astype(np.intp),
                 'offsets': arrays[prefix + 'offsets'].astype(np.float32),
                 'use_ref_depth': arrays[prefix + 'use_ref_depth'].astype(bool)}
        n = forest.n_features
        if stage['joint'].shape != (n,) or stage['offsets'].shape != (n, 2, 2) or stage[
                'use_ref_depth'].shape != (n,):
            raise ValueError(f"{prefix} feature arrays do not match the forest's {n} features")
        return stage

    @property
    def nbytes(self) -> int:
        """Bytes of all stage arrays in memory."""
        self._check_fitted()
        return int(sum(s['forest'].nbytes + s['offsets'].nbytes
                       for s in self.palm_stages_ + self.finger_stages_))
