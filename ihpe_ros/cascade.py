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
import numbers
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


def _mean_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Mean Euclidean distance between corresponding points of ``a`` and ``b`` (..., 3), mm."""
    return np.linalg.norm(a - b, axis=-1).mean()


@dataclass
class _TrainingSamples:
    """What :meth:`CascadedHandRegressor.fit` trains a stage's forests on.

    A sample is one initial pose of a training frame (``n_init`` per frame).

    Attributes
    ----------
    images : list of N ndarray of shape (h + 2, w + 2), float32, mm
        Padded feature image of each frame's hand box (:func:`_crop`).
    intrinsics : list of N Intrinsics
        The camera of each image (principal point moved into the box).
    owner : ndarray of shape (S,), int
        Frame of each sample.
    fold : ndarray of shape (S,), int
        Fold of each sample's frame, 0 to ``max(update_folds, 1) - 1``, for the out-of-fold
        updates (``CascadedHandRegressor._train_stage``).
    """

    images: list[np.ndarray]
    intrinsics: list[Intrinsics]
    owner: np.ndarray
    fold: np.ndarray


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
        self._validate_params()
        rng = np.random.default_rng(self.random_state)
        t_start = time.perf_counter()
        layout, images, intrs, truth, segs = self._segment_training_frames(frames)
        self._set_layout(layout)
        say(f'segmented {len(images)} frames in {time.perf_counter() - t_start:.1f} s')
        self.mean_palm_, self.mean_palm_length_, self.mean_fingers_ = (
            self._mean_shapes(truth, segs))
        owner, palm = self._training_initial_palms(segs, rng)              # (S,), (S, P, 3)
        # Folds by frame (all initialisations of a frame in one fold) for out-of-fold updates.
        fold = (rng.permutation(len(images)) % max(self.update_folds, 1))[owner]
        samples = _TrainingSamples(images, intrs, owner, fold)
        target = truth[owner]                                               # (S, J, 3)
        say(f'initial palm error {_mean_distance(palm, target[:, self._palm_idx]):.1f} mm')
        self.palm_stages_, palm = self._fit_palm_stages(samples, palm, target, rng, say)
        self.finger_stages_ = self._fit_finger_stages(samples, palm, target, rng, say)
        self.n_training_frames_ = len(images)
        self.training_time_s_ = time.perf_counter() - t_start
        return self

    def _validate_params(self) -> None:
        """Raise ValueError, naming the parameter, for settings :meth:`fit` cannot train with."""
        if self.segmentation not in ('auto', 'segmenter', 'mask'):
            raise ValueError(f"segmentation must be 'auto', 'segmenter' or 'mask', got "
                             f'{self.segmentation!r}')
        # (The forest settings scikit-learn validates itself, max_features among them, are left
        # to it.)
        least = {'n_init': 1, 'n_candidates': 1, 'n_palm_stages': 0, 'n_finger_stages': 0,
                 'update_folds': 0}
        for name, low in least.items():
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
                raise ValueError(f'{name} must be an integer >= {low}, got {value!r}')
        if self.finger_candidates is not None and (
                isinstance(self.finger_candidates, bool)
                or not isinstance(self.finger_candidates, (int, np.integer))
                or self.finger_candidates < 1):
            raise ValueError(f'finger_candidates must be None or an integer >= 1, got '
                             f'{self.finger_candidates!r}')

    def _segment_training_frames(self, frames: Iterable[LabelledFrame]
                                 ) -> tuple[JointLayout, list[np.ndarray], list[Intrinsics],
                                            np.ndarray, list[SimpleSegment]]:
        """Segment the labelled frames and crop each to its hand (:meth:`fit`'s first step).

        Frames without joints, and frames where no hand is found, are skipped.

        Parameters
        ----------
        frames : iterable of LabelledFrame

        Returns
        -------
        layout : JointLayout
            The frames' common joint layout.
        images : list of N ndarray of shape (h + 2, w + 2), float32, mm
            Padded feature image of each kept frame's hand box (:func:`_crop`).
        intrinsics : list of N Intrinsics
            The camera of each image (principal point moved into the box).
        truth : ndarray of shape (N, J, 3), float64, mm
            Ground-truth joints of each kept frame, ``layout`` order, camera optical frame.
        segments : list of N SimpleSegment
            ``center_mm`` ((3,) float64, mm) and ``forearm_dir_uv`` of each kept frame's hand.

        Raises
        ------
        ValueError
            If the frames mix joint layouts or fewer than 2 frames are kept.
        """
        segmenter = None if self.segmentation == 'mask' else segment_hand
        images, intrs, truths, segs = [], [], [], []
        layout: JointLayout | None = None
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
        return layout, images, intrs, np.stack(truths), segs

    def _mean_shapes(self, truth: np.ndarray, segs: list[SimpleSegment]
                     ) -> tuple[np.ndarray, float, np.ndarray]:
        """The mean palm and fingers in the normalised hand frame (the initial pose's shapes).

        Parameters
        ----------
        truth : ndarray of shape (N, J, 3), float64, mm
            Ground-truth joints, the layout's order.
        segs : list of N SimpleSegment
            The frames' segments (``center_mm``, (3,) float64, mm).

        Returns
        -------
        mean_palm : ndarray of shape (P, 3), float64, mm
            Palm joints relative to the segment's centre, rotated by ``-theta`` (the frame's
            true hand angle), averaged over the frames.
        mean_palm_length : float, mm
            Mean distance from the first palm joint to the middle finger's root.
        mean_fingers : ndarray of shape (5, K, 3), float64, mm
            Each finger's joints after its root, relative to the root, rotated by ``-theta``,
            averaged over the frames.
        """
        gt_palm = truth[:, self._palm_idx]                                  # (N, P, 3)
        gt_theta = self._palm_angle(gt_palm)
        centers = np.stack([s.center_mm for s in segs])
        mean_palm = _rotate(gt_palm - centers[:, None], -gt_theta[:, None]).mean(axis=0)
        mean_palm_length = float(np.linalg.norm(
            gt_palm[:, self.middle_in_palm_] - gt_palm[:, 0], axis=-1).mean())
        fingers = np.asarray(self.layout_.finger_joints)                    # (5, K+1)
        rel = truth[:, fingers[:, 1:]] - truth[:, fingers[:, :1]]           # (N, 5, K, 3)
        mean_fingers = _rotate(rel, -gt_theta[:, None, None]).mean(axis=0)
        return mean_palm, mean_palm_length, mean_fingers

    def _training_initial_palms(self, segs: list[SimpleSegment], rng: np.random.Generator
                                ) -> tuple[np.ndarray, np.ndarray]:
        """``n_init`` initial palms per frame: the first unperturbed, the others perturbed.

        Each perturbation draws a rotation (``init_rotation_deg``, normal), a scale
        (``init_scale``, uniform) and a shift (``init_translation_mm``, normal on x, y, z) from
        ``rng`` (:func:`_perturbed_palm`).

        Parameters
        ----------
        segs : list of N SimpleSegment
            The frames' segments (``center_mm``, ``forearm_dir_uv``).
        rng : numpy.random.Generator

        Returns
        -------
        owner : ndarray of shape (S,), int
            Frame of each sample, S = N * ``n_init`` (a frame's samples are consecutive).
        palm : ndarray of shape (S, P, 3), float64, mm
            Initial palm joints of each sample, camera optical frame.
        """
        m = self.n_init
        owner = np.repeat(np.arange(len(segs)), m)                          # (S,)
        palm = np.empty((len(segs) * m, len(self._palm_idx), 3))
        for i, seg in enumerate(segs):
            base, _ = self._initial_palm(seg)
            for k in range(m):
                p = base
                if k > 0:
                    dtheta = math.radians(self.init_rotation_deg) * rng.standard_normal()
                    scale = 1.0 + self.init_scale * rng.uniform(-1.0, 1.0)
                    shift = self.init_translation_mm * rng.standard_normal(3)
                    p = _perturbed_palm(base, seg.center_mm, dtheta, scale, shift)
                palm[i * m + k] = p
        return owner, palm

    def _fit_palm_stages(self, samples: _TrainingSamples, palm: np.ndarray, target: np.ndarray,
                         rng: np.random.Generator, say: Callable[[str], None]
                         ) -> tuple[list[dict], np.ndarray]:
        """Train the ``n_palm_stages`` palm stages, each on the residual its input leaves.

        Parameters
        ----------
        samples : _TrainingSamples
        palm : ndarray of shape (S, P, 3), float64, mm
            Initial palm joints of each sample.
        target : ndarray of shape (S, J, 3), float64, mm
            Ground-truth joints of each sample's frame.
        rng : numpy.random.Generator
        say : callable
            Called with one line per stage.

        Returns
        -------
        stages : list of dict
            One per stage: ``forest``, ``joint``, ``offsets``, ``use_ref_depth``
            (:meth:`_fit_residual_forest`).
        palm : ndarray of shape (S, P, 3), float64, mm
            The palm joints after the last stage.
        """
        target_palm = target[:, self._palm_idx]                             # (S, P, 3)
        stages = []
        for t in range(self.n_palm_stages):
            t0 = time.perf_counter()
            theta = self._palm_angle(palm)
            bank = random_pose_features(self.n_candidates, len(self._palm_idx),
                                        self.palm_offset_mm, rng)
            stage, step = self._fit_residual_forest(samples, bank, self._palm_idx, palm, palm,
                                                    target_palm, theta, rng)
            palm = palm + step
            stages.append(stage)
            err = _mean_distance(palm, target_palm)
            say(f'palm stage {t + 1}/{self.n_palm_stages}: {len(palm)} samples, '
                f"{stage['forest'].n_nodes} nodes, train palm error {err:.1f} mm, "
                f'{time.perf_counter() - t0:.1f} s')
        return stages, palm

    def _fit_finger_stages(self, samples: _TrainingSamples, palm: np.ndarray,
                           target: np.ndarray, rng: np.random.Generator,
                           say: Callable[[str], None]) -> list[dict]:
        """Train the ``n_finger_stages`` finger stages from the mean fingers on the final palm.

        The hand angle ``theta`` is the final palm's, for all finger stages.

        Parameters
        ----------
        samples : _TrainingSamples
        palm : ndarray of shape (S, P, 3), float64, mm
            Palm joints of each sample after the palm stages (fixed from here on).
        target : ndarray of shape (S, J, 3), float64, mm
            Ground-truth joints of each sample's frame.
        rng : numpy.random.Generator
        say : callable
            Called with one line per stage.

        Returns
        -------
        list of dict
            One per stage, its five finger forests stacked (:meth:`_fit_finger_stage`).
        """
        fingers = np.asarray(self.layout_.finger_joints)                    # (5, K+1)
        theta = self._palm_angle(palm)                                      # (S,)
        cur = self._initial_fingers(palm)                                   # (S, 5, K, 3)
        target_fingers = target[:, fingers[:, 1:]]                          # (S, 5, K, 3)
        stages = []
        for t in range(self.n_finger_stages):
            t0 = time.perf_counter()
            stage, cur = self._fit_finger_stage(samples, palm, cur, target_fingers, theta, rng)
            stages.append(stage)
            err = _mean_distance(cur, target_fingers)
            say(f"finger stage {t + 1}/{self.n_finger_stages}: {stage['forest'].n_nodes} nodes, "
                f'train finger error {err:.1f} mm, {time.perf_counter() - t0:.1f} s')
        return stages

    def _fit_finger_stage(self, samples: _TrainingSamples, palm: np.ndarray, cur: np.ndarray,
                          target: np.ndarray, theta: np.ndarray, rng: np.random.Generator
                          ) -> tuple[dict, np.ndarray]:
        """Train one finger stage: a forest per finger, stacked into one stage.

        Each finger's features are indexed by its root (on the palm) and its current joints.

        Parameters
        ----------
        samples : _TrainingSamples
        palm : ndarray of shape (S, P, 3), float64, mm
            Palm joints of each sample.
        cur, target : ndarray of shape (S, 5, K, 3), float64, mm
            Current estimate and ground truth of each finger's joints after its root.
        theta : ndarray of shape (S,), float64, radians
            In-plane hand angle of each sample.
        rng : numpy.random.Generator

        Returns
        -------
        stage : dict
            ``forest`` (the five forests stacked, one traversal), ``joint``, ``offsets``,
            ``use_ref_depth`` (the five forests' features concatenated).
        cur : ndarray of shape (S, 5, K, 3), float64, mm
            The finger joints after this stage (all fingers updated at once).
        """
        fingers = np.asarray(self.layout_.finger_joints)                    # (5, K+1)
        parts, steps = [], []
        for f, chain in enumerate(fingers):
            ref_joints = np.concatenate([palm[:, self.root_in_palm_[f]][:, None], cur[:, f]],
                                        axis=1)                             # (S, K+1, 3)
            n_bank = (self.n_candidates if self.finger_candidates is None
                      else self.finger_candidates)
            bank = random_pose_features(n_bank, len(chain), self.finger_offset_mm, rng)
            part, step = self._fit_residual_forest(samples, bank, chain, ref_joints, cur[:, f],
                                                   target[:, f], theta, rng)
            parts.append(part)
            steps.append(step)
        stage = {'forest': CompactForest.stack([p['forest'] for p in parts]),
                 'joint': np.concatenate([p['joint'] for p in parts]).astype(np.intp),
                 'offsets': np.concatenate([p['offsets'] for p in parts]),
                 'use_ref_depth': np.concatenate([p['use_ref_depth'] for p in parts])}
        return stage, cur + np.stack(steps, axis=1)

    def _fit_residual_forest(self, samples: _TrainingSamples, bank: dict[str, np.ndarray],
                             ref_ids: np.ndarray, ref_joints: np.ndarray, estimate: np.ndarray,
                             target: np.ndarray, theta: np.ndarray, rng: np.random.Generator
                             ) -> tuple[dict, np.ndarray]:
        """Fit one forest to the residual ``R(-theta) (target - estimate)`` from a feature bank.

        Parameters
        ----------
        samples : _TrainingSamples
        bank : dict
            Candidate features (:func:`~ihpe_ros.features.random_pose_features`); their
            ``joint`` indexes ``ref_joints``.
        ref_ids : ndarray of shape (R,), int
            Layout index of each reference joint.
        ref_joints : ndarray of shape (S, R, 3), float64, mm
            Current estimate of the reference joints of each sample.
        estimate, target : ndarray of shape (S, Q, 3), float64, mm
            Current estimate and ground truth of the joints the forest regresses.
        theta : ndarray of shape (S,), float64, radians
            In-plane hand angle of each sample.
        rng : numpy.random.Generator

        Returns
        -------
        stage : dict
            ``forest`` (CompactForest, Q * 3 outputs) and the features it uses: ``joint``
            ((F,) intp, layout index), ``offsets`` ((F, 2, 2) float32, mm), ``use_ref_depth``
            ((F,) bool).
        step : ndarray of shape (S, Q, 3), float64, mm
            The forest's update of ``estimate`` (:meth:`_train_stage`), camera optical frame.
        """
        X = self._bank_features(samples.images, samples.intrinsics, samples.owner, ref_joints,
                                theta, bank)
        y = _rotate(target - estimate, -theta[:, None]).reshape(len(estimate), -1)
        compact, used, delta = self._train_stage(X, y, rng, samples.fold)
        stage = {'forest': compact,
                 'joint': ref_ids[bank['joint'][used]].astype(np.intp),
                 'offsets': bank['offsets'][used],
                 'use_ref_depth': bank['use_ref_depth'][used]}
        return stage, _rotate(delta.reshape(estimate.shape), theta[:, None])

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
            # One thread: with several, scikit-learn adds the trees in the order the threads
            # finish, and the last bit of a sum (so, rarely, the model) would depend on --jobs.
            part.set_params(n_jobs=1)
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
            _check_loaded_params(model, arrays)
            model._set_layout(layout_by_name(manifest['layout']))
            model.mean_palm_length_ = float(manifest['mean_palm_length_mm'])
            if not (math.isfinite(model.mean_palm_length_) and model.mean_palm_length_ > 0):
                raise ValueError(f'mean_palm_length_mm must be a positive number, got '
                                 f'{manifest["mean_palm_length_mm"]!r}')
            model.mean_palm_ = arrays['mean_palm'].astype(np.float64)
            model.mean_fingers_ = arrays['mean_fingers'].astype(np.float64)
            if not (np.isfinite(model.mean_palm_).all()
                    and np.isfinite(model.mean_fingers_).all()):
                raise ValueError('mean_palm and mean_fingers must be finite')
            n_palm = len(model.layout_.palm_joints)
            fingers = np.asarray(model.layout_.finger_joints)
            if model.mean_palm_.shape != (n_palm, 3) or model.mean_fingers_.shape != (
                    fingers.shape[0], fingers.shape[1] - 1, 3):
                raise ValueError('mean shapes do not match the layout')
            model.n_training_frames_ = manifest.get('n_training_frames')
            model.palm_stages_ = [cls._load_stage(arrays, f'palm{t}_', n_palm * 3, 1)
                                  for t in range(model.n_palm_stages)]
            model.finger_stages_ = [
                cls._load_stage(arrays, f'finger{t}_', (fingers.shape[1] - 1) * 3,
                                fingers.shape[0])
                for t in range(model.n_finger_stages)]
            for stage in model.palm_stages_ + model.finger_stages_:
                joint = stage['joint']
                if joint.size and (joint.min() < 0 or joint.max() >= model.layout_.num_joints):
                    raise ValueError('a feature refers to a joint outside the layout')
        return model

    @staticmethod
    def _load_stage(arrays: dict[str, np.ndarray], prefix: str, n_outputs: int,
                    n_groups: int) -> dict:
        forest = CompactForest.from_arrays(arrays, prefix)
        if forest.n_outputs != n_outputs or forest.n_groups != n_groups:
            raise ValueError(f'{prefix}values has {forest.n_groups} forests of '
                             f'{forest.n_outputs} outputs, expected {n_groups} of {n_outputs}')
        stage = {'forest': forest, 'joint': arrays[prefix + 'joint'].astype(np.intp),
                 'offsets': arrays[prefix + 'offsets'].astype(np.float32),
                 'use_ref_depth': arrays[prefix + 'use_ref_depth'].astype(bool)}
        n = forest.n_features
        if stage['joint'].shape != (n,) or stage['offsets'].shape != (n, 2, 2) or stage[
                'use_ref_depth'].shape != (n,):
            raise ValueError(f"{prefix} feature arrays do not match the forest's {n} features")
        if not np.isfinite(stage['offsets']).all():
            raise ValueError(f'{prefix}offsets must be finite')
        return stage

    @property
    def nbytes(self) -> int:
        """Bytes of all stage arrays in memory."""
        self._check_fitted()
        return int(sum(s['forest'].nbytes + s['offsets'].nbytes
                       for s in self.palm_stages_ + self.finger_stages_))


def _check_loaded_params(model: CascadedHandRegressor, arrays: dict[str, np.ndarray]) -> None:
    """Raise ValueError when a loaded cascade's manifest parameters do not fit its arrays.

    The stage counts must be integers >= 0 (0: the initial pose, as :meth:`fit` allows) and
    name exactly the stages stored (``palm0_`` ... and ``finger0_`` ...); the start
    perturbations must be finite and non-negative (a manifest edited by hand would otherwise
    load and give other poses, or fail on every frame).
    """
    for name, prefix in (('n_palm_stages', 'palm'), ('n_finger_stages', 'finger')):
        count = getattr(model, name)
        if not isinstance(count, numbers.Integral) or isinstance(count, bool) or count < 0:
            raise ValueError(f'{name} must be an integer >= 0, got {count!r}')
        stored = {key[len(prefix):].split('_', 1)[0] for key in arrays
                  if key.startswith(prefix) and key[len(prefix):len(prefix) + 1].isdigit()}
        if stored != {str(t) for t in range(count)}:
            raise ValueError(f'{name} is {count}, but the file holds {prefix} stages '
                             f'{sorted(stored, key=int)}')
    for name in ('init_rotation_deg', 'init_translation_mm', 'init_scale'):
        value = getattr(model, name)
        if (not isinstance(value, numbers.Real) or isinstance(value, bool)
                or not math.isfinite(value) or value < 0):
            raise ValueError(f'{name} must be a finite number >= 0, got {value!r}')
