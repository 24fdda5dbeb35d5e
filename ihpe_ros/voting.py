# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Neighbour-pixel voting (paper section 3.2, Algorithms 2 and 3).

Training (Algorithm 2): every sampled foreground pixel of a training image is a sample whose label
is the 3D offset from the pixel's surface point to its nearest ground-truth joint; one regression
forest (Table 4: 8 trees, depth 20, 200 candidate features per split, 5 samples per leaf) learns
the offset from depth-difference features centred on the pixel.

Testing (Algorithm 3): given the pose after interpolation (the baseline with each detected
stretched finger replaced by the joints the finger detector interpolated), the foreground pixels
whose nearest joint is a joint to update and lies closer than ``radius_mm`` vote for it (its
``max_voters`` nearest, 32 by default): each vote is the pixel's surface point plus the forest's
offset, and the joint becomes the mean of its votes.

Deviations from the paper, each measured (see the README):

* Training pixels are those whose nearest joint is a finger joint beyond the root (PIP, DIP, TIP)
  and lies within ``train_radius_mm``: these are the only pixels that ever vote at test time, so
  the forest's capacity is spent on them. (The paper samples every foreground pixel.)
* Offsets are metric (mm, scaled by the focal length), so the forest works on any camera.
* With fewer than ``min_votes`` votes inside ``radius_mm`` the radius is doubled once; if the joint
  still has too few votes it keeps its interpolated position and is not marked refined.
* ``weighting='distance'`` weighs each vote by a Gaussian of its pixel's distance to the joint
  (the weighted voting the paper names as future work).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Iterable

import numpy as np

from ihpe_ros.camera import Intrinsics
from ihpe_ros.features import (
    BACKGROUND_MM,
    pixel_features,
    prepare_feature_image,
    random_offset_pairs,
    read_feature_image,
)
from ihpe_ros.forest import CompactForest, train_forest
from ihpe_ros.frames import LabelledFrame
from ihpe_ros.joints import FINGER_JOINTS, NUM_JOINTS
from ihpe_ros.model_io import inconsistent_model, load_model, require_msra_layout, save_model

__all__ = ['VotingForest', 'VotingParams', 'VoteResult', 'shift_along_fingers',
           'vote_joints', 'voting_samples']

MODEL_KIND = 'voting'
MODEL_NAME = 'voting'
#: (15,) int: the joints voting can update: PIP, DIP and TIP of every finger.
VOTABLE_JOINTS = FINGER_JOINTS[:, 1:].reshape(-1)
VOTABLE_JOINTS.flags.writeable = False
#: Threshold of leaves in the traversal table: above any feature, finite (so products stay so).
_LEAF_THRESHOLD = np.float32(1e30)


@dataclass(frozen=True)
class VotingParams:
    """Test-time settings of neighbour-pixel voting (Algorithm 3).

    Attributes
    ----------
    radius_mm : float
        A pixel votes for its nearest joint when that joint is closer than this (Table 4: 10 mm).
    min_votes : int
        Fewest votes a joint needs; below it the radius is doubled once, then the joint is left
        as interpolated.
    weighting : {'none', 'distance'}
        Plain mean of the votes (the paper) or a Gaussian weight of each voter's distance.
    sigma_mm : float
        Width of the distance weight, mm.
    max_voters : int
        At most this many voters per joint (the nearest ones), to bound the time per frame.
    axial_shift_mm, axial_shift_per_px : tuple of 3 float
        After voting, each refined PIP, DIP and TIP moves along its finger, towards the tip, by
        ``axial_shift_mm + axial_shift_per_px * pixel_mm`` mm, where ``pixel_mm`` is the size of
        a pixel at the joint's depth (depth / focal length, mm; :func:`shift_along_fingers`).
        The mean of the votes falls short of the joint, the more so the coarser the pixels: the
        forest's offsets shrink towards zero and a fingertip's voters all lie on one side of it.
        The defaults were fitted on training subjects 0-7 with ``tools/calibrate_voting.py``
        (never on the held-out subject); zeros give the paper's plain mean.
    """

    radius_mm: float = 10.0
    min_votes: int = 3
    weighting: str = 'none'
    sigma_mm: float = 6.0
    max_voters: int = 32
    axial_shift_mm: tuple[float, float, float] = (-0.59, 3.04, 2.32)
    axial_shift_per_px: tuple[float, float, float] = (0.92, 0.70, 1.84)


@dataclass
class VoteResult:
    """Output of :func:`vote_joints`.

    Attributes
    ----------
    joints_mm : ndarray of shape (21, 3), float32
        The pose after voting, mm.
    refined : ndarray of shape (21,), bool
        Joints whose position came from votes.
    votes : ndarray of shape (21,), int
        Votes each joint received.
    spread_mm : ndarray of shape (21,), float32
        Root-mean-square distance of the votes to their mean, mm (0 where no votes).
    """

    joints_mm: np.ndarray
    refined: np.ndarray
    votes: np.ndarray
    spread_mm: np.ndarray


def shift_along_fingers(joints_mm: np.ndarray, refined: np.ndarray,
                        shift_mm: tuple[float, float, float],
                        shift_per_px: tuple[float, float, float] = (0.0, 0.0, 0.0),
                        focal_px: float = 1.0) -> np.ndarray:
    """Move the refined PIP, DIP and TIP of each finger along the finger.

    Parameters
    ----------
    joints_mm : ndarray of shape (21, 3)
        Pose, MSRA order, camera frame, mm.
    refined : ndarray of shape (21,), bool
        Joints that came from votes; only these move.
    shift_mm, shift_per_px : tuple of 3 float
        For PIP, DIP and TIP: the joint moves ``shift_mm + shift_per_px * z / focal_px`` mm
        (``z`` its depth, so ``z / focal_px`` is the pixel size there), positive towards the
        tip, along the unit vector from the finger's PIP to its TIP.
    focal_px : float
        Focal length of the image the joints were found in, pixels.

    Returns
    -------
    ndarray of shape (21, 3), same dtype as ``joints_mm``
    """
    out = np.array(joints_mm, copy=True)
    base = np.asarray(shift_mm, np.float64).reshape(3)
    slope = np.asarray(shift_per_px, np.float64).reshape(3)
    refined = np.asarray(refined, bool)
    if not (base.any() or slope.any()) or not refined.any():
        return out
    chains = FINGER_JOINTS[:, 1:]                                        # (5, 3) PIP, DIP, TIP
    pose = out[chains].astype(np.float64)                                # (5, 3, 3)
    axis = pose[:, 2] - pose[:, 0]
    # np.linalg.norm(axis, axis=1, keepdims=True), as it computes it.
    length = np.sqrt(np.add.reduce(axis * axis, axis=1, keepdims=True))
    axis = np.divide(axis, length, out=np.zeros_like(axis), where=length > 1e-6)
    pixel_mm = pose[:, :, 2] / max(float(focal_px), 1e-6)                # (5, 3)
    distance = base[None, :] + slope[None, :] * pixel_mm                 # (5, 3)
    move = refined[chains]
    moved = pose + axis[:, None, :] * distance[:, :, None]
    out[chains[move]] = moved[move].astype(out.dtype)
    return out


def _surface_points(depth_mm: np.ndarray, pixels_uv: np.ndarray,
                    intrinsics: Intrinsics) -> np.ndarray:
    """(N, 2) int pixels with valid depth -> (N, 3) float64 surface points, mm."""
    u, v = pixels_uv[:, 0], pixels_uv[:, 1]
    return _back_project(u, v, depth_mm[v, u], intrinsics)


def _nearest_joints(points: np.ndarray, joints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nearest joint of each point and its distance.

    Parameters
    ----------
    points : ndarray of shape (N, 3), mm
    joints : ndarray of shape (J, 3), mm

    Returns
    -------
    nearest : ndarray of shape (N,), int
    distance : ndarray of shape (N,), float64, mm
    """
    # |p - q|^2 = |p|^2 - 2 p.q + |q|^2 in float32 about the joints' mean (one matrix product),
    # then the exact float64 distance to the winner only.
    # (2 q) is exact, so p @ (2 q).T equals 2 (p @ q.T) bit for bit.
    centre = np.add.reduce(joints, axis=0) / joints.shape[0]           # joints.mean(axis=0)
    p = (points - centre).astype(np.float32)
    q = (joints - centre).astype(np.float32)
    squared = p @ (q + q).T
    np.subtract((q * q).sum(axis=1)[None, :], squared, out=squared)
    nearest = np.argmin(squared, axis=1)
    delta = points - joints[nearest]
    delta *= delta
    # The row sums (x + y) + z, as delta.sum(axis=1) adds three numbers.
    distance = np.sqrt(delta[:, 0] + delta[:, 1] + delta[:, 2])
    return nearest, distance


def voting_samples(frame: LabelledFrame, offsets: np.ndarray, rng: np.random.Generator,
                   pixels_per_image: int = 300, train_radius_mm: float = 25.0,
                   mask: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Training samples of one image (Algorithm 2).

    Parameters
    ----------
    frame : LabelledFrame
        Needs ``depth_mm``, ``joints_mm`` (21, 3) and a hand mask (``mask`` or ``frame.mask``).
    offsets : ndarray of shape (F, 2, 2), float32
        The feature bank: metric offset pairs, mm.
    rng : numpy.random.Generator
    pixels_per_image : int
        At most this many pixels are sampled, uniformly among the eligible ones.
    train_radius_mm : float
        Eligible pixels have their nearest joint among the votable joints and closer than this.
    mask : ndarray of shape (H, W), bool, optional
        Hand mask to use instead of ``frame.mask`` (e.g. the segmenter's).

    Returns
    -------
    X : ndarray of shape (n, F), float32
        Depth-difference features, mm.
    y : ndarray of shape (n, 3), float32
        Offset from each pixel's surface point to its nearest joint, mm.
    """
    depth = np.asarray(frame.depth_mm, dtype=np.float32)
    hand = mask if mask is not None else frame.mask
    if hand is None or frame.joints_mm is None:
        raise ValueError(f'frame {frame.name!r} needs a hand mask and joints for voting samples')
    hand = hand & (depth > 0)
    v, u = np.nonzero(hand)
    empty = (np.zeros((0, len(offsets)), np.float32), np.zeros((0, 3), np.float32))
    if u.size == 0:
        return empty
    pixels = np.column_stack([u, v])
    points = _surface_points(depth, pixels, frame.intrinsics)
    joints = np.asarray(frame.joints_mm, dtype=np.float64)
    nearest, nearest_distance = _nearest_joints(points, joints)
    eligible = np.isin(nearest, VOTABLE_JOINTS) & (nearest_distance < train_radius_mm)
    chosen = np.flatnonzero(eligible)
    if chosen.size == 0:
        return empty
    if chosen.size > pixels_per_image:
        chosen = rng.choice(chosen, pixels_per_image, replace=False)
    image = prepare_feature_image(depth, hand)
    X = pixel_features(image, pixels[chosen], depth[v[chosen], u[chosen]], offsets,
                       focal_px=frame.intrinsics.fx)
    y = (joints[nearest[chosen]] - points[chosen]).astype(np.float32)
    return X, y


class VotingForest:
    """The per-pixel offset forest of neighbour-pixel voting.

    Parameters
    ----------
    n_trees, max_depth, max_features, min_samples_leaf, min_impurity_decrease :
        Forest settings (paper Table 4: 8, 20, 200, 5, 1e-6).
    forest_kind : {'extra', 'random'}
        ExtraTrees (random thresholds, like Table 4's 50 thresholds per feature) or RandomForest.
    n_candidates : int
        Size of the random bank of candidate offset pairs.
    max_offset_mm : float
        Largest probe distance from the pixel, mm.
    pixels_per_image, train_radius_mm : see :func:`voting_samples`.
    random_state : int
    n_jobs : int
        scikit-learn threads.
    """

    def __init__(self, n_trees: int = 8, max_depth: int = 20, max_features: int = 200,
                 min_samples_leaf: int = 5, min_impurity_decrease: float = 1e-6,
                 forest_kind: str = 'extra', n_candidates: int = 400,
                 max_offset_mm: float = 40.0, pixels_per_image: int = 300,
                 train_radius_mm: float = 25.0, random_state: int = 0, n_jobs: int = 1) -> None:
        self.n_trees = n_trees
        self.max_depth = max_depth
        self.max_features = max_features
        self.min_samples_leaf = min_samples_leaf
        self.min_impurity_decrease = min_impurity_decrease
        self.forest_kind = forest_kind
        self.n_candidates = n_candidates
        self.max_offset_mm = max_offset_mm
        self.pixels_per_image = pixels_per_image
        self.train_radius_mm = train_radius_mm
        self.random_state = random_state
        self.n_jobs = n_jobs

    _PARAMS = ('n_trees', 'max_depth', 'max_features', 'min_samples_leaf',
               'min_impurity_decrease', 'forest_kind', 'n_candidates', 'max_offset_mm',
               'pixels_per_image', 'train_radius_mm', 'random_state')

    def get_params(self) -> dict:
        return {name: getattr(self, name) for name in self._PARAMS}

    def fit(self, frames: Iterable[LabelledFrame], masks: Iterable[np.ndarray] | None = None
            ) -> VotingForest:
        """Train on labelled frames (Algorithm 2).

        Parameters
        ----------
        frames : iterable of LabelledFrame
            With depth, joints (21, 3) and hand masks.
        masks : iterable of ndarray (H, W) bool, optional
            Masks to use instead of the frames' own, in the same order.
        """
        rng = np.random.default_rng(self.random_state)
        offsets = random_offset_pairs(self.n_candidates, self.max_offset_mm, rng, p_zero=0.3)
        mask_iter = iter(masks) if masks is not None else None
        xs, ys = [], []
        n_frames = 0
        for frame in frames:
            mask = next(mask_iter) if mask_iter is not None else None
            X, y = voting_samples(frame, offsets, rng, self.pixels_per_image,
                                  self.train_radius_mm, mask)
            xs.append(X)
            ys.append(y)
            n_frames += 1
        X = np.concatenate(xs) if xs else np.zeros((0, self.n_candidates), np.float32)
        y = np.concatenate(ys) if ys else np.zeros((0, 3), np.float32)
        if len(X) < 2 * self.min_samples_leaf:
            raise ValueError(f'too few voting samples ({len(X)}) from {n_frames} frames')
        model = train_forest(X, y, kind=self.forest_kind, n_trees=self.n_trees,
                             max_depth=self.max_depth, max_features=self.max_features,
                             min_samples_leaf=self.min_samples_leaf,
                             min_impurity_decrease=self.min_impurity_decrease,
                             random_state=self.random_state, n_jobs=self.n_jobs)
        # Keep only the offset pairs the trees read, in the compact forest's column order.
        self.forest_, used = CompactForest.from_sklearn(model, values_dtype=np.float16)
        self.offsets_ = offsets[used]
        self.n_training_samples_ = int(len(X))
        self.n_training_frames_ = n_frames
        return self

    def _check_fitted(self) -> None:
        if not hasattr(self, 'forest_'):
            raise RuntimeError('VotingForest is not fitted; call fit() or load()')

    def predict_offsets(self, feature_image: np.ndarray | None, pixels_uv: np.ndarray,
                        depth_at_pixels: np.ndarray, focal_px: float, *,
                        source: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
        """Offsets from pixels' surface points to their nearest joint.

        Parameters
        ----------
        feature_image : ndarray of shape (H, W), float32, or None
            From :func:`ihpe_ros.features.prepare_feature_image`; None to make it from
            ``source``, only where the probes read.
        pixels_uv : ndarray of shape (N, 2), int
        depth_at_pixels : ndarray of shape (N,), float32, mm
        focal_px : float
            The camera's focal length, pixels (offsets are metric).
        source : (depth_mm, mask), optional
            The depth image (mm) and hand mask, (H, W) each; needed without ``feature_image``.

        Returns
        -------
        ndarray of shape (N, 3), float32, mm
        """
        self._check_fitted()
        if feature_image is None and source is None:
            raise ValueError('predict_offsets needs feature_image or source=(depth_mm, mask)')
        n = len(pixels_uv)
        if n == 0:
            return np.zeros((0, 3), np.float32)
        pixels_uv = np.asarray(pixels_uv)
        depth_at_pixels = np.asarray(depth_at_pixels, dtype=np.float32)
        if isinstance(self.forest_, CompactForest):
            return self._predict_pixels(feature_image, pixels_uv, depth_at_pixels, focal_px,
                                        source)
        if feature_image is None:
            feature_image = _feature_image_around(source[0], source[1], pixels_uv,
                                                  depth_at_pixels, self, focal_px)
        # Any other forest object (e.g. a recording wrapper): the generic lazy traversal.
        offsets = self.offsets_                                             # (F_used, 2, 2)
        scale = (np.float32(focal_px) / np.maximum(depth_at_pixels, 1.0)).astype(np.float32)
        u0 = pixels_uv[:, 0].astype(np.float32)
        v0 = pixels_uv[:, 1].astype(np.float32)

        def feature_fn(sample: np.ndarray, feature: np.ndarray) -> np.ndarray:
            s = scale[sample]
            pair = offsets[feature]
            first = read_feature_image(feature_image, u0[sample] + pair[:, 0, 0] * s,
                                       v0[sample] + pair[:, 0, 1] * s)
            second = read_feature_image(feature_image, u0[sample] + pair[:, 1, 0] * s,
                                        v0[sample] + pair[:, 1, 1] * s)
            return first - second

        return self.forest_.predict_lazy(feature_fn, n)

    def _node_table(self) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray,
                                   np.ndarray | None, float]:
        """The voting forest as one record per node, built once per (forest, offsets).

        The nodes are renumbered level by level, all trees together, with the two children of
        a split side by side: the right child is the left child plus one, so a traversal step is
        ``left + (feature > threshold)``, and the first levels of every tree share a few cache
        lines.

        Returns
        -------
        steps : ndarray of shape (n_nodes, 4), int32
            ``(threshold, left, feature, leaf)`` by new node id: the threshold's float32 bits
            (``_LEAF_THRESHOLD`` at leaves), the left child's new id (a leaf's is itself), the
            node's offset pair (row of ``probes``; 0 at leaves) and 1 at leaves, else 0.
        probes : ndarray of shape (n_features, 4), float32
            ``(du1, dv1, du2, dv2)`` of each offset pair, mm.
        values : ndarray of shape (n_nodes, n_outputs), float32, or None
            Leaf values by new node id (0 at splits); None when the forest is not one group of
            trees (then :meth:`CompactForest.leaf_mean` averages, through ``old_ids``).
        roots : ndarray of shape (n_trees,), int32
            New id of each tree's root.
        old_ids : ndarray of shape (n_nodes,), int32, or None
            The forest's node id of each new id (None with ``values``).
        reach_mm : float
            Largest absolute offset component, mm.
        """
        key = getattr(self, '_table_key', (None, None))
        if key[0] is not self.forest_ or key[1] is not self.offsets_:
            self._table = _level_order_table(self.forest_, self.offsets_)
            self._table_key = (self.forest_, self.offsets_)
        return self._table

    def _predict_pixels(self, feature_image: np.ndarray | None, pixels_uv: np.ndarray,
                        depth_at_pixels: np.ndarray, focal_px: float,
                        source: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
        """:meth:`predict_offsets` of a CompactForest: all trees and voters in one traversal.

        Every (tree, voter) walks down one level per step (leaves loop onto themselves); the
        probes read a crop of the feature image around the voters, bordered with background wide
        enough for the longest probe, so no read needs a bounds test. The arithmetic is that of
        :func:`ihpe_ros.features.read_feature_image` in float32, and the trees are averaged in
        their order as :meth:`CompactForest.leaf_mean` does, so the outputs are the same.
        With ``feature_image`` None, the crop is made from ``source = (depth_mm, mask)`` by
        :func:`~ihpe_ros.features.prepare_feature_image` (the same values, only where read).

        Parameters
        ----------
        feature_image, source, focal_px : see :meth:`predict_offsets`.
        pixels_uv : ndarray of shape (N, 2), int
            The voters' pixels, N > 0.
        depth_at_pixels : ndarray of shape (N,), float32, mm

        Returns
        -------
        ndarray of shape (N, 3), float32, mm
        """
        forest = self.forest_
        steps, probes, values, roots, old_ids, reach_mm = self._node_table()
        shape = (feature_image if feature_image is not None else source[0]).shape
        u = pixels_uv[:, 0].astype(np.float32)
        v = pixels_uv[:, 1].astype(np.float32)
        px_per_mm = (np.float32(focal_px) / np.maximum(depth_at_pixels, 1.0)).astype(np.float32)
        box, clip = _probe_box(u, v, px_per_mm, reach_mm, shape)
        crop = _bordered_crop(feature_image, source, box)
        lane_px_per_mm, lane_pixels = _lanes(u, v, px_per_mm, forest.n_trees)
        leaf = _walk_to_leaves(steps, probes, roots, lane_px_per_mm, lane_pixels, crop, box,
                               clip, forest.max_depth)
        if values is None:
            n = len(pixels_uv)
            sample_major = leaf.reshape(forest.n_trees, n).T.reshape(-1)       # leaf_mean's order
            return forest.leaf_mean(old_ids.take(sample_major), n)
        return _mean_over_trees(values, leaf, forest.n_trees)

    def save(self, directory: str | Path, extra_manifest: dict | None = None) -> tuple[Path, Path]:
        """Write ``voting.npz`` and ``voting.json`` into ``directory``."""
        self._check_fitted()
        arrays = self.forest_.to_arrays('forest_')
        arrays['offsets'] = self.offsets_
        manifest = {
            'kind': MODEL_KIND,
            'params': self.get_params(),
            'joint_layout': 'msra',
            'votable_joints': [int(j) for j in VOTABLE_JOINTS],
            'features': {'type': 'pixel depth difference', 'offsets': 'metric mm x focal / depth',
                         'n_candidates': self.n_candidates, 'max_offset_mm': self.max_offset_mm},
            'training': {'samples': self.n_training_samples_, 'frames': self.n_training_frames_},
        }
        manifest.update(extra_manifest or {})
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        return save_model(directory, arrays, manifest, name=MODEL_NAME)

    @classmethod
    def load(cls, directory: str | Path) -> VotingForest:
        """Load ``voting.npz`` and ``voting.json`` from ``directory``; ModelFileError if bad."""
        arrays, manifest = load_model(directory, kind=MODEL_KIND, name=MODEL_NAME)
        with inconsistent_model('voting model', directory):
            require_msra_layout(manifest)
            params = {k: v for k, v in manifest['params'].items() if k in cls._PARAMS}
            model = cls(**params)
            model.forest_ = CompactForest.from_arrays(arrays, 'forest_')
            model.offsets_ = arrays['offsets'].astype(np.float32)
            if model.offsets_.shape != (model.forest_.n_features, 2, 2):
                raise ValueError(f'offsets have shape {model.offsets_.shape}, the forest reads '
                                 f'{model.forest_.n_features} features')
            if model.forest_.n_outputs != 3:
                raise ValueError(f'the forest has {model.forest_.n_outputs} outputs, expected 3')
            model._node_table()     # build the traversal table now, not on the first frame
            training = manifest.get('training', {})
            model.n_training_samples_ = training.get('samples', 0)
            model.n_training_frames_ = training.get('frames', 0)
        model.manifest_ = manifest
        return model


def _level_order_table(forest: CompactForest, offsets: np.ndarray) -> tuple:
    """:meth:`VotingForest._node_table` of ``forest`` and its ``(n_features, 2, 2)`` offsets."""
    _, threshold, feature, roots = forest.traversal_arrays()
    old_ids, left = forest.level_order()
    leaf = forest.children_left[old_ids] < 0
    probes = np.ascontiguousarray(np.asarray(offsets, np.float32).reshape(-1, 4))
    steps = np.zeros((forest.n_nodes, 4), dtype=np.int32)
    steps[:, 0] = np.where(leaf, _LEAF_THRESHOLD, threshold[old_ids]).astype(
        np.float32).view(np.int32)
    steps[:, 1] = left
    steps[:, 2] = np.where(leaf, 0, feature[old_ids])
    steps[:, 3] = leaf
    values = None
    if forest.n_groups == 1:
        # float16 -> float32 is exact, as in CompactForest.leaf_mean.
        values = np.zeros((forest.n_nodes, forest.n_outputs), dtype=np.float32)
        values[leaf] = forest.values[forest.leaf_index[old_ids[leaf]]].astype(np.float32)
    new_roots = np.arange(len(roots), dtype=np.int32)
    reach = float(np.abs(probes).max()) if probes.size else 0.0
    # The forest's node ids are needed only to average through CompactForest.leaf_mean.
    old_ids = old_ids.astype(np.int32) if values is None else None
    return steps, probes, values, new_roots, old_ids, reach


def _probe_box(u: np.ndarray, v: np.ndarray, px_per_mm: np.ndarray, reach_mm: float,
               shape: tuple[int, int]) -> tuple[tuple[int, int, int, int], bool]:
    """The box of pixels the voters' probes can land on.

    A probe lies at most ``reach_mm * px_per_mm`` pixels from its voter along u and v, so the
    voters' bounding box widened by that (plus 2 for the rounding) holds every probe. When that
    box would cover more than four times the image, the voters are very near (huge probe reach):
    the box is then the image with a one-pixel border, and the probes are clipped into it.

    Parameters
    ----------
    u, v : ndarray of shape (N,), float32
        The voters' pixel columns and rows, N > 0.
    px_per_mm : ndarray of shape (N,), float32
        Pixels per mm at each voter's depth (focal length / depth).
    reach_mm : float
        Largest absolute offset component, mm.
    shape : (H, W)
        The image's size, pixels.

    Returns
    -------
    box : (ulo, vlo, uhi, vhi), int
        First and last column and row of the box (inclusive), in image pixels; may reach past
        the image. ``(-1, -1, W, H)`` when ``clip``.
    clip : bool
        Whether the probes must be clipped into the box.
    """
    h, w = shape
    margin = int(np.ceil(reach_mm * float(px_per_mm.max()))) + 2
    ulo, uhi = int(np.floor(u.min())) - margin, int(np.ceil(u.max())) + margin
    vlo, vhi = int(np.floor(v.min())) - margin, int(np.ceil(v.max())) + margin
    if (uhi - ulo + 1) * (vhi - vlo + 1) > 4 * (h + 2) * (w + 2):
        return (-1, -1, w, h), True
    return (ulo, vlo, uhi, vhi), False


def _bordered_crop(feature_image: np.ndarray | None,
                   source: tuple[np.ndarray, np.ndarray] | None,
                   box: tuple[int, int, int, int]) -> np.ndarray:
    """The feature image over a box, :data:`BACKGROUND_MM` where the box leaves the image.

    Parameters
    ----------
    feature_image : ndarray of shape (H, W), float32, or None
        From :func:`prepare_feature_image`; None to make the part inside the box from
        ``source``.
    source : (depth_mm, mask), optional
        The depth image (mm) and hand mask, (H, W) each; used without ``feature_image``.
    box : (ulo, vlo, uhi, vhi), int
        From :func:`_probe_box`.

    Returns
    -------
    ndarray of shape (vhi - vlo + 1, uhi - ulo + 1), float32, mm
        Row ``r``, column ``c`` is the feature image at pixel ``(ulo + c, vlo + r)``.
    """
    ulo, vlo, uhi, vhi = box
    h, w = (feature_image if feature_image is not None else source[0]).shape
    crop = np.full((vhi - vlo + 1, uhi - ulo + 1), np.float32(BACKGROUND_MM), dtype=np.float32)
    iu0, iu1, iv0, iv1 = max(ulo, 0), min(uhi + 1, w), max(vlo, 0), min(vhi + 1, h)
    if iu1 > iu0 and iv1 > iv0:
        inner = crop[iv0 - vlo:iv1 - vlo, iu0 - ulo:iu1 - ulo]
        if feature_image is not None:
            inner[:] = feature_image[iv0:iv1, iu0:iu1]
        else:
            prepare_feature_image(source[0][iv0:iv1, iu0:iu1], source[1][iv0:iv1, iu0:iu1],
                                  out=inner)
    return crop


def _lanes(u: np.ndarray, v: np.ndarray, px_per_mm: np.ndarray,
           n_trees: int) -> tuple[np.ndarray, np.ndarray]:
    """What places the probes of each (tree, voter) lane: its scale and its pixel, per column.

    Lanes are tree-major: lane ``t * N + i`` is voter ``i`` in tree ``t`` (K = n_trees * N).
    The four columns match a probe record ``(du1, dv1, du2, dv2)``, so a lane's probe pixels
    are ``lane_pixels + offsets * lane_px_per_mm``.

    Parameters
    ----------
    u, v : ndarray of shape (N,), float32
        The voters' pixel columns and rows.
    px_per_mm : ndarray of shape (N,), float32
        Pixels per mm at each voter's depth.
    n_trees : int

    Returns
    -------
    lane_px_per_mm : ndarray of shape (K, 4), float32
        The voter's ``px_per_mm`` in every column.
    lane_pixels : ndarray of shape (K, 4), float32
        The voter's ``(u, v, u, v)``.
    """
    per_voter = np.empty((u.size, 4), dtype=np.float32)
    per_voter[:] = px_per_mm[:, None]
    lane_px_per_mm = np.tile(per_voter, (n_trees, 1))
    per_voter[:, 0::2] = u[:, None]
    per_voter[:, 1::2] = v[:, None]
    return lane_px_per_mm, np.tile(per_voter, (n_trees, 1))


def _walk_to_leaves(steps: np.ndarray, probes: np.ndarray, roots: np.ndarray,
                    lane_px_per_mm: np.ndarray, lane_pixels: np.ndarray, crop: np.ndarray,
                    box: tuple[int, int, int, int], clip: bool, max_depth: int) -> np.ndarray:
    """The leaf each (tree, voter) lane reaches, all lanes one level per step.

    At each level a lane places its node's two probes at ``lane_pixels + offsets *
    lane_px_per_mm``, rounds them to the nearest pixel (``x.5`` up, as
    :func:`~ihpe_ros.features.read_feature_image` does, in float32), reads the crop there and
    goes to ``left + (first - second > threshold)``; a leaf's threshold is above any feature and
    its left child is itself, so finished lanes stay put.

    Parameters
    ----------
    steps, probes, roots :
        From :meth:`VotingForest._node_table`: ``(threshold, left, feature, leaf)`` per node,
        ``(du1, dv1, du2, dv2)`` per offset pair (mm), the root of each tree.
    lane_px_per_mm, lane_pixels : ndarray of shape (K, 4), float32
        From :func:`_lanes` (K = n_trees * N, tree-major).
    crop : ndarray of shape (Hc, Wc), float32, mm
        From :func:`_bordered_crop` over ``box``; read in place of the feature image.
    box : (ulo, vlo, uhi, vhi), int
        The crop's first and last column and row, image pixels.
    clip : bool
        Clip the probes into ``box`` (every probe lands in it otherwise).
    max_depth : int
        Levels to walk: the forest's depth.

    Returns
    -------
    ndarray of shape (K,), int32
        New id of each lane's leaf.

    Raises
    ------
    ValueError
        If a lane is still on an inner node after ``max_depth`` levels.
    """
    ulo, vlo, uhi, vhi = box
    wc = uhi - ulo + 1
    flat = crop.reshape(-1)
    # (u, v) -> u + v * wc - origin, exact in float32 while |u + v * wc| < 2**24 (every image
    # of the default max_width); float64 beyond, for the huge boxes of undecimated 4K images.
    exact = np.float32 if (abs(vlo) + vhi + 2) * wc + abs(ulo) + uhi < 2**24 else np.float64
    to_index = np.array([1.0, wc], dtype=exact)
    origin = exact(vlo * wc + ulo)
    high = np.array([uhi, vhi, uhi, vhi], np.float32)          # with clip: (W, H, W, H)
    k = lane_pixels.shape[0]
    node = np.repeat(roots, k // roots.size)
    # Scratch arrays, filled in place at every level: each lane's node record (and views of
    # its fields), probe pixels, flat crop indices, reads and decisions.
    step = np.empty((k, 4), dtype=np.int32)
    threshold = step[:, 0].view(np.float32)
    left = step[:, 1]
    pair = step[:, 2]
    probe = np.empty((k, 4), dtype=np.float32)
    pairs = probe.reshape(2 * k, 2)
    index = np.empty(2 * k, dtype=exact)
    flat_index = np.empty(2 * k, dtype=np.intp)
    reads = np.empty(2 * k, dtype=np.float32)
    feature = np.empty(k, dtype=np.float32)
    go_right = np.empty(k, dtype=bool)
    for _ in range(max_depth):
        steps.take(node, axis=0, out=step, mode='clip')                # (K, 4)
        probes.take(pair, axis=0, out=probe, mode='clip')
        probe *= lane_px_per_mm
        probe += lane_pixels
        probe += np.float32(0.5)
        np.floor(probe, out=probe)
        if clip:
            np.maximum(probe, np.float32(-1.0), out=probe)              # the box's (-1, -1)
            np.minimum(probe, high, out=probe)
        np.matmul(pairs, to_index, out=index)                          # (2K,)
        index -= origin
        flat_index[:] = index
        flat.take(flat_index, out=reads, mode='clip')
        np.subtract(reads[0::2], reads[1::2], out=feature)
        np.greater(feature, threshold, out=go_right)
        np.add(left, go_right, out=node)
    steps.take(node, axis=0, out=step, mode='clip')
    if k and int(step[:, 3].min()) == 0:
        raise ValueError(f'a traversal of {max_depth} levels ended on an inner node: '
                         'the forest is deeper than its recorded max_depth')
    return node


def _mean_over_trees(values: np.ndarray, leaf: np.ndarray, n_trees: int) -> np.ndarray:
    """The mean of the trees' leaf values, in tree order, as CompactForest.leaf_mean computes it.

    Parameters
    ----------
    values : ndarray of shape (n_nodes, O), float32
        Leaf values by new node id (:meth:`VotingForest._node_table`).
    leaf : ndarray of shape (n_trees * N,), int
        Leaf of each lane, tree-major (:func:`_walk_to_leaves`).
    n_trees : int

    Returns
    -------
    ndarray of shape (N, O), float32
    """
    per_tree = values.take(leaf, axis=0).reshape(n_trees, -1, values.shape[1])
    # A reduction over the outer axis adds the trees one after the other, in their order.
    return np.add.reduce(per_tree, axis=0) / np.float32(n_trees)


def _search_box(intrinsics: Intrinsics, joints_mm: np.ndarray, reach_mm: float,
                shape: tuple[int, int]) -> tuple[slice, slice]:
    """The box of pixels that can show a point within ``reach_mm`` of a joint.

    A point ``d`` (``|d| <= r``) from a joint at ``(X, Y, Z)`` projects at most
    ``f r sqrt(1 + (X / Z)^2) / (Z - r)`` pixels from the joint's projection along u (with
    ``fx``; along v with ``fy`` and ``Y``): the nearer and more off-axis the point, the farther.
    A joint nearer than ``reach_mm`` (or behind the camera) can see such points anywhere: the
    box is then the whole image.

    Parameters
    ----------
    intrinsics : Intrinsics
    joints_mm : ndarray of shape (J, 3), float64, mm, camera optical frame
        Finite.
    reach_mm : float
    shape : (H, W)
        The image's size, pixels.

    Returns
    -------
    rows, columns : slice
        The box ``[rows, columns]``, clipped to the image; empty (stop == start) when the
        joints project off it.
    """
    h, w = shape
    z = joints_mm[:, 2:3]                                                 # (J, 1)
    if not (z > reach_mm).all():
        return slice(0, h), slice(0, w)
    # u and v side by side, as Intrinsics.project and the bound above compute each.
    focal = np.array([intrinsics.fx, intrinsics.fy])
    uv = focal * joints_mm[:, :2] / z + np.array([intrinsics.cx, intrinsics.cy])
    reach = focal * (reach_mm / (z - reach_mm)) * np.sqrt(1.0 + (joints_mm[:, :2] / z) ** 2)
    (u0, v0), (u1, v1) = np.floor((uv - reach).min(axis=0)), np.ceil((uv + reach).max(axis=0))
    u0, v0 = int(max(0, u0)), int(max(0, v0))
    u1, v1 = int(min(w, u1 + 1)), int(min(h, v1 + 1))
    return slice(v0, max(v1, v0)), slice(u0, max(u1, u0))


def _hand_pixels(depth_mm: np.ndarray, mask: np.ndarray,
                 box: tuple[slice, slice]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The hand pixels with valid depth inside a box, in raster order.

    Parameters
    ----------
    depth_mm : ndarray of shape (H, W), float32, mm (0 invalid)
    mask : ndarray of shape (H, W), bool
        Hand mask.
    box : (rows, columns) slices
        From :func:`_search_box`; may be empty.

    Returns
    -------
    u, v : ndarray of shape (N,), intp
        Column and row of each pixel in the whole image.
    depth : ndarray of shape (N,), float32, mm
        Its depth (``depth_mm``'s dtype), positive.
    """
    box_depth = depth_mm[box]
    valid = mask[box] & (box_depth > 0)
    v, u = np.nonzero(valid)
    depth = box_depth[valid]
    u += box[1].start
    v += box[0].start
    return u, v, depth


def _back_project(u: np.ndarray, v: np.ndarray, depth_mm: np.ndarray,
                  intrinsics: Intrinsics) -> np.ndarray:
    """Surface points of pixels, as :meth:`Intrinsics.unproject` computes them (float64).

    Written into one array, without the copies ``unproject(column_stack(...))`` makes.

    Parameters
    ----------
    u, v : ndarray of shape (N,), int
        Pixel column and row.
    depth_mm : ndarray of shape (N,), float32, mm
    intrinsics : Intrinsics

    Returns
    -------
    ndarray of shape (N, 3), float64, mm, camera optical frame
    """
    points = np.empty((u.size, 3), dtype=np.float64)
    points[:, 2] = depth_mm
    z = points[:, 2]
    np.multiply(u - intrinsics.cx, z, out=points[:, 0])
    points[:, 0] /= intrinsics.fx
    np.multiply(v - intrinsics.cy, z, out=points[:, 1])
    points[:, 1] /= intrinsics.fy
    return points


def _choose_voters(candidates: np.ndarray, joint: np.ndarray, distance_mm: np.ndarray,
                   radius_mm: float, min_votes: int,
                   max_voters: int) -> tuple[np.ndarray, np.ndarray]:
    """The voters of each joint, by the rules of :class:`VotingParams`.

    A joint's voters are its candidates closer than ``radius_mm``; with fewer than
    ``min_votes`` of them, all its candidates; with still fewer, none. At most ``max_voters``
    are kept, the nearest (ties in the order of ``candidates``).

    Parameters
    ----------
    candidates : ndarray of shape (C,), intp
        Pixel indices; each pixel's nearest joint is one to update and lies within twice
        ``radius_mm``.
    joint : ndarray of shape (C,), intp
        Nearest joint of each candidate, 0 to 20.
    distance_mm : ndarray of shape (C,), float64, mm
        Distance of each candidate's surface point to that joint.
    radius_mm : float
    min_votes, max_voters : int

    Returns
    -------
    voters : ndarray of shape (V,), intp
        The chosen entries of ``candidates``, sorted by joint, then by distance.
    votes : ndarray of shape (21,), int64
        Voters of each joint (``votes.sum() == V``).
    """
    near = distance_mm < radius_mm
    own = np.bincount(joint, minlength=NUM_JOINTS)
    inside = np.bincount(joint[near], minlength=NUM_JOINTS)
    enough = inside >= min_votes
    votes = np.where(enough, inside, np.where(own >= min_votes, own, 0))
    votes = np.minimum(votes, max(int(max_voters), 0))
    # Only the pixels that can vote are sorted: those inside the radius of a joint with enough
    # of them, all of a joint without (the others' order does not matter). Sorted by joint then
    # distance, a joint's voters are the first of its run.
    can = (near | ~enough[joint]) & (votes[joint] > 0)
    candidates, joint, distance_mm = candidates[can], joint[can], distance_mm[can]
    # np.lexsort((distance_mm, joint)) in two stable sorts, the second a radix sort of the
    # joints (0 to 20: uint8), twice as fast on a thousand candidates.
    order = np.argsort(distance_mm, kind='stable')
    order = order[np.argsort(joint[order].astype(np.uint8), kind='stable')]
    candidates, joint = candidates[order], joint[order]
    run = np.bincount(joint, minlength=NUM_JOINTS)
    rank = np.arange(candidates.size) - (np.cumsum(run) - run)[joint]
    return candidates[rank < votes[joint]], votes


def _average_ballots(ballots_mm: np.ndarray, count: np.ndarray,
                     weight: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Mean of each joint's ballots and their spread about it.

    Parameters
    ----------
    ballots_mm : ndarray of shape (V, 3), float64, mm
        The votes, grouped by joint: the first ``count[0]``, then the next ``count[1]``, ...
    count : ndarray of shape (K,), int
        Ballots of each voted joint, all positive, summing to V.
    weight : ndarray of shape (V,), float64, optional
        Weight of each ballot (normalised per joint here); None for the plain mean.

    Returns
    -------
    estimate : ndarray of shape (K, 3), float64, mm
        The (weighted) mean of each joint's ballots.
    spread : ndarray of shape (K,), float64, mm
        Root-mean-square distance of the ballots to their estimate (unweighted).
    """
    starts = np.cumsum(count) - count
    if weight is None:
        estimate = np.add.reduceat(ballots_mm, starts, axis=0) / count[:, None]
    else:
        total = np.maximum(np.add.reduceat(weight, starts), 1e-12)
        weight = weight / np.repeat(total, count)
        estimate = np.add.reduceat(ballots_mm * weight[:, None], starts, axis=0)
    residual = ballots_mm - np.repeat(estimate, count, axis=0)
    residual *= residual
    squared = residual[:, 0] + residual[:, 1] + residual[:, 2]       # np.sum(r ** 2, axis=1)
    return estimate, np.sqrt(np.add.reduceat(squared, starts) / count)


def vote_joints(forest: VotingForest, depth_mm: np.ndarray, mask: np.ndarray,
                intrinsics: Intrinsics, pose_mm: np.ndarray, update: np.ndarray,
                params: VotingParams = VotingParams(),
                feature_image: np.ndarray | None = None) -> VoteResult:
    """Re-estimate joints by neighbour-pixel voting (Algorithm 3).

    Parameters
    ----------
    forest : VotingForest
    depth_mm : ndarray of shape (H, W), float32, mm (0 invalid)
    mask : ndarray of shape (H, W), bool
        Hand mask.
    intrinsics : Intrinsics
    pose_mm : ndarray of shape (21, 3)
        The pose after interpolation (theta^0 of the paper), mm.
    update : ndarray of int
        Joints to re-estimate (PIP, DIP, TIP of the detected stretched fingers).
    params : VotingParams
    feature_image : ndarray of shape (H, W), float32, optional
        Precomputed :func:`prepare_feature_image` of ``depth_mm`` and ``mask``.

    Returns
    -------
    VoteResult
    """
    pose = np.asarray(pose_mm, dtype=np.float64)
    # The pose as given, no joint refined; the voted joints are filled in at the end.
    result = VoteResult(pose.astype(np.float32), np.zeros(NUM_JOINTS, bool),
                        np.zeros(NUM_JOINTS, np.int64), np.zeros(NUM_JOINTS, np.float32))
    # The joints to update as flags (np.unique's sorted result, without its cost).
    votable = np.zeros(NUM_JOINTS, bool)
    votable[np.asarray(update, dtype=np.intp)] = True
    if not votable.any() or not np.all(np.isfinite(pose)):
        return result

    search_mm = 2.0 * params.radius_mm
    box = _search_box(intrinsics, pose[votable], search_mm, depth_mm.shape)
    u, v, pixel_depth = _hand_pixels(depth_mm, mask, box)
    if u.size == 0:
        return result
    points = _back_project(u, v, pixel_depth, intrinsics)
    nearest, distance = _nearest_joints(points, pose)
    candidates = np.flatnonzero(votable[nearest] & (distance < search_mm))
    if candidates.size == 0:
        return result
    voters, votes = _choose_voters(candidates, nearest[candidates], distance[candidates],
                                   params.radius_mm, params.min_votes, params.max_voters)
    if voters.size == 0:
        return result

    # Without a feature image, it is made only where the probes land.
    offsets = forest.predict_offsets(feature_image, np.column_stack([u[voters], v[voters]]),
                                     pixel_depth[voters].astype(np.float32), intrinsics.fx,
                                     source=(depth_mm, mask))
    ballots = points[voters] + offsets.astype(np.float64)
    weight = None
    if params.weighting == 'distance':
        weight = np.exp(-0.5 * (distance[voters] / params.sigma_mm) ** 2)
    voted = np.flatnonzero(votes)                                      # ascending joints
    count = votes[voted]
    estimate, spread = _average_ballots(ballots, count, weight)
    result.joints_mm[voted] = estimate
    result.refined[voted] = True
    result.votes[voted] = count
    result.spread_mm[voted] = spread
    return result


def _feature_image_around(depth_mm: np.ndarray, mask: np.ndarray, pixels_uv: np.ndarray,
                          depth_at_pixels: np.ndarray, forest: VotingForest,
                          focal_px: float) -> np.ndarray:
    """:func:`prepare_feature_image` filled only where the voters' probes can land.

    Elsewhere the image holds :data:`BACKGROUND_MM`, which no probe reads: every probe lies
    within ``max |offset| * focal_px / depth`` pixels of its voter.
    """
    h, w = depth_mm.shape
    reach = float(np.abs(forest.offsets_).max()) if forest.offsets_.size else 0.0
    scale = np.float32(focal_px) / np.maximum(depth_at_pixels, np.float32(1.0))
    margin = int(np.ceil(reach * float(scale.max()))) + 2
    u0 = max(int(pixels_uv[:, 0].min()) - margin, 0)
    u1 = min(int(pixels_uv[:, 0].max()) + margin + 1, w)
    v0 = max(int(pixels_uv[:, 1].min()) - margin, 0)
    v1 = min(int(pixels_uv[:, 1].max()) + margin + 1, h)
    image = np.full((h, w), np.float32(BACKGROUND_MM), dtype=np.float32)
    image[v0:v1, u0:u1] = prepare_feature_image(depth_mm[v0:v1, u0:u1], mask[v0:v1, u0:u1])
    return image
