# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Neighbour-pixel voting (paper section 3.2, Algorithms 2 and 3).

Training (Algorithm 2): every sampled foreground pixel of a training image is a sample whose label
is the 3D offset from the pixel's surface point to its nearest ground-truth joint; one regression
forest (Table 4: 8 trees, depth 20, 200 candidate features per split, 5 samples per leaf) learns
the offset from depth-difference features centred on the pixel.

Testing (Algorithm 3): given the pose after interpolation (the baseline with each detected
stretched finger replaced by the joints the finger detector interpolated), the foreground pixels
whose nearest joint is a joint to update and lies closer than ``radius_mm`` vote for it: each vote
is the pixel's surface point plus the forest's offset, and the joint becomes the mean of its votes.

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
from ihpe_ros.errors import ModelFileError
from ihpe_ros.features import (
    pixel_features,
    prepare_feature_image,
    random_offset_pairs,
    read_feature_image,
)
from ihpe_ros.forest import CompactForest, train_forest
from ihpe_ros.frames import LabelledFrame
from ihpe_ros.joints import FINGER_JOINTS, NUM_JOINTS
from ihpe_ros.model_io import load_model, save_model

__all__ = ['VotingForest', 'VotingParams', 'VoteResult', 'vote_joints', 'voting_samples']

MODEL_KIND = 'voting'
MODEL_NAME = 'voting'
#: (15,) int: the joints voting can update: PIP, DIP and TIP of every finger.
VOTABLE_JOINTS = FINGER_JOINTS[:, 1:].reshape(-1)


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
    """

    radius_mm: float = 10.0
    min_votes: int = 3
    weighting: str = 'none'
    sigma_mm: float = 6.0
    max_voters: int = 32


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


def _surface_points(depth_mm: np.ndarray, pixels_uv: np.ndarray,
                    intrinsics: Intrinsics) -> np.ndarray:
    """(N, 2) int pixels with valid depth -> (N, 3) float64 surface points, mm."""
    z = depth_mm[pixels_uv[:, 1], pixels_uv[:, 0]].astype(np.float64)
    return intrinsics.unproject(np.column_stack([pixels_uv.astype(np.float64), z]))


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
    centre = joints.mean(axis=0)
    p = (points - centre).astype(np.float32)
    q = (joints - centre).astype(np.float32)
    squared = (q * q).sum(axis=1)[None, :] - 2.0 * (p @ q.T)
    nearest = np.argmin(squared, axis=1)
    distance = np.linalg.norm(points - joints[nearest], axis=1)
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

    def predict_offsets(self, feature_image: np.ndarray, pixels_uv: np.ndarray,
                        depth_at_pixels: np.ndarray, focal_px: float) -> np.ndarray:
        """Offsets from pixels' surface points to their nearest joint.

        Parameters
        ----------
        feature_image : ndarray of shape (H, W), float32
            From :func:`ihpe_ros.features.prepare_feature_image`.
        pixels_uv : ndarray of shape (N, 2), int
        depth_at_pixels : ndarray of shape (N,), float32, mm
        focal_px : float
            The camera's focal length, pixels (offsets are metric).

        Returns
        -------
        ndarray of shape (N, 3), float32, mm
        """
        self._check_fitted()
        n = len(pixels_uv)
        if n == 0:
            return np.zeros((0, 3), np.float32)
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
        try:
            params = {k: v for k, v in manifest['params'].items() if k in cls._PARAMS}
            model = cls(**params)
            model.forest_ = CompactForest.from_arrays(arrays, 'forest_')
            model.offsets_ = arrays['offsets'].astype(np.float32)
            if model.offsets_.shape != (model.forest_.n_features, 2, 2):
                raise ValueError(f'offsets have shape {model.offsets_.shape}, the forest reads '
                                 f'{model.forest_.n_features} features')
            if model.forest_.n_outputs != 3:
                raise ValueError(f'the forest has {model.forest_.n_outputs} outputs, expected 3')
        except (KeyError, TypeError, ValueError) as err:
            raise ModelFileError(f'voting model in {str(directory)!r} is inconsistent: '
                                 f'{err}') from err
        training = manifest.get('training', {})
        model.n_training_samples_ = training.get('samples', 0)
        model.n_training_frames_ = training.get('frames', 0)
        model.manifest_ = manifest
        return model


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
    joints = pose.astype(np.float32)
    refined = np.zeros(NUM_JOINTS, bool)
    votes = np.zeros(NUM_JOINTS, np.int64)
    spread = np.zeros(NUM_JOINTS, np.float32)
    update = np.unique(np.asarray(update, dtype=np.intp))
    if update.size == 0 or not np.all(np.isfinite(pose)):
        return VoteResult(joints, refined, votes, spread)

    # Candidate pixels: the hand pixels in the image box around the joints to update.
    search_mm = 2.0 * params.radius_mm
    uvz = intrinsics.project(pose[update])
    z = np.maximum(uvz[:, 2], 1.0)
    reach_px = search_mm * intrinsics.fx / z
    h, w = depth_mm.shape
    u0 = int(max(0, np.floor((uvz[:, 0] - reach_px).min())))
    u1 = int(min(w, np.ceil((uvz[:, 0] + reach_px).max()) + 1))
    v0 = int(max(0, np.floor((uvz[:, 1] - reach_px).min())))
    v1 = int(min(h, np.ceil((uvz[:, 1] + reach_px).max()) + 1))
    if u1 <= u0 or v1 <= v0:
        return VoteResult(joints, refined, votes, spread)
    box = mask[v0:v1, u0:u1] & (depth_mm[v0:v1, u0:u1] > 0)
    vv, uu = np.nonzero(box)
    if uu.size == 0:
        return VoteResult(joints, refined, votes, spread)
    pixels = np.column_stack([uu + u0, vv + v0])
    points = _surface_points(depth_mm, pixels, intrinsics)
    nearest, nearest_distance = _nearest_joints(points, pose)
    votable = np.zeros(NUM_JOINTS, bool)
    votable[update] = True
    wanted = votable[nearest] & (nearest_distance < search_mm)
    if not np.any(wanted):
        return VoteResult(joints, refined, votes, spread)

    # Choose the voters of each joint: within the radius, or twice it when too few.
    voter_idx = []
    for joint in update:
        own = np.flatnonzero(wanted & (nearest == joint))
        inside = own[nearest_distance[own] < params.radius_mm]
        if inside.size < params.min_votes:
            inside = own
        if inside.size < params.min_votes:
            continue
        order = np.argsort(nearest_distance[inside])[:params.max_voters]
        voter_idx.append(inside[order])
    if not voter_idx:
        return VoteResult(joints, refined, votes, spread)
    voters = np.concatenate(voter_idx)
    if feature_image is None:
        feature_image = prepare_feature_image(depth_mm, mask)
    voter_depth = depth_mm[pixels[voters, 1], pixels[voters, 0]].astype(np.float32)
    offsets = forest.predict_offsets(feature_image, pixels[voters], voter_depth, intrinsics.fx)
    ballots = points[voters] + offsets.astype(np.float64)

    start = 0
    for chosen in voter_idx:
        stop = start + chosen.size
        joint = nearest[chosen[0]]
        joint_ballots = ballots[start:stop]
        if params.weighting == 'distance':
            weight = np.exp(-0.5 * (nearest_distance[chosen] / params.sigma_mm) ** 2)
            weight = weight / max(weight.sum(), 1e-12)
            estimate = (joint_ballots * weight[:, None]).sum(axis=0)
        else:
            estimate = joint_ballots.mean(axis=0)
        joints[joint] = estimate
        refined[joint] = True
        votes[joint] = chosen.size
        spread[joint] = np.sqrt(np.mean(np.sum((joint_ballots - estimate) ** 2, axis=1)))
        start = stop
    return VoteResult(joints, refined, votes, spread)
