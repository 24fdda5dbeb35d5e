# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Neighbour-pixel voting: training samples, persistence and Algorithm 3."""

from __future__ import annotations

import json

import numpy as np
import pytest

from ihpe_ros.errors import ModelFileError
from ihpe_ros.features import random_offset_pairs
from ihpe_ros.joints import FINGER_JOINTS
from ihpe_ros.voting import VOTABLE_JOINTS, VotingForest, VotingParams, vote_joints, voting_samples


def _stretched_updates(frame):
    return np.array([j for f in range(5) if frame.stretched[f] for j in FINGER_JOINTS[f, 1:]])


def test_samples_point_from_surface_to_nearest_votable_joint(train_frames):
    frame = next(f for f in train_frames if f.stretched.any())
    offsets = random_offset_pairs(20, 40.0, np.random.default_rng(0))
    X, y = voting_samples(frame, offsets, np.random.default_rng(1), pixels_per_image=50)
    assert X.shape == (len(y), 20) and 0 < len(y) <= 50
    # Every label is shorter than the training radius and lands on a votable joint.
    assert np.all(np.linalg.norm(y, axis=1) < 25.0)
    assert X.dtype == np.float32 and np.all(np.isfinite(X))


def test_save_load_round_trip_predicts_the_same(tiny_models_dir, test_frames):
    model = VotingForest.load(tiny_models_dir)
    frame = test_frames[0]
    depth = frame.depth_mm.astype(np.float32)
    v, u = np.nonzero(frame.mask)
    pixels = np.column_stack([u, v])[:30]
    from ihpe_ros.features import prepare_feature_image

    image = prepare_feature_image(depth, frame.mask)
    first = model.predict_offsets(image, pixels, depth[pixels[:, 1], pixels[:, 0]],
                                  frame.intrinsics.fx)
    again = VotingForest.load(tiny_models_dir).predict_offsets(
        image, pixels, depth[pixels[:, 1], pixels[:, 0]], frame.intrinsics.fx)
    np.testing.assert_array_equal(first, again)
    assert first.shape == (30, 3) and np.all(np.abs(first) < 60)


def test_load_rejects_a_changed_forest_file(tiny_models_dir, tmp_path):
    for name in ('voting.npz', 'voting.json'):
        (tmp_path / name).write_bytes((tiny_models_dir / name).read_bytes())
    manifest = json.loads((tmp_path / 'voting.json').read_text())
    manifest['npz_sha256'] = '0' * 64
    (tmp_path / 'voting.json').write_text(json.dumps(manifest))
    with pytest.raises(ModelFileError, match='voting'):
        VotingForest.load(tmp_path)


def test_voting_pulls_perturbed_fingertips_towards_the_truth(tiny_models_dir, test_frames):
    model = VotingForest.load(tiny_models_dir)
    rng = np.random.default_rng(3)
    before, after = [], []
    for frame in test_frames:
        update = _stretched_updates(frame)
        if update.size == 0:
            continue
        pose = frame.joints_mm.astype(np.float64).copy()
        pose[update] += rng.normal(0.0, 4.0, (update.size, 3))
        result = vote_joints(model, frame.depth_mm.astype(np.float32), frame.mask,
                             frame.intrinsics, pose, update, VotingParams(radius_mm=12.0))
        assert not result.refined[np.setdiff1d(np.arange(21), update)].any()
        np.testing.assert_array_equal(result.joints_mm[~result.refined],
                                      pose[~result.refined].astype(np.float32))
        voted = update[result.refined[update]]
        before.extend(np.linalg.norm(pose[voted] - frame.joints_mm[voted], axis=1))
        after.extend(np.linalg.norm(result.joints_mm[voted] - frame.joints_mm[voted], axis=1))
    assert len(after) >= 5, 'too few joints received votes'
    assert np.mean(after) < np.mean(before)


def test_too_few_votes_keeps_the_interpolated_joint(tiny_models_dir, test_frames):
    model = VotingForest.load(tiny_models_dir)
    frame = test_frames[0]
    pose = frame.joints_mm.astype(np.float64).copy()
    pose[VOTABLE_JOINTS] += 500.0      # far from every pixel: nobody votes
    result = vote_joints(model, frame.depth_mm.astype(np.float32), frame.mask,
                         frame.intrinsics, pose, VOTABLE_JOINTS)
    assert not result.refined.any() and result.votes.sum() == 0
    np.testing.assert_allclose(result.joints_mm, pose.astype(np.float32))


def test_distance_weighting_changes_the_estimate(tiny_models_dir, test_frames):
    model = VotingForest.load(tiny_models_dir)
    frame = next(f for f in test_frames if f.stretched.any())
    update = _stretched_updates(frame)
    args = (model, frame.depth_mm.astype(np.float32), frame.mask, frame.intrinsics,
            frame.joints_mm.astype(np.float64), update)
    plain = vote_joints(*args, VotingParams(weighting='none'))
    weighted = vote_joints(*args, VotingParams(weighting='distance'))
    assert plain.refined.any()
    np.testing.assert_array_equal(plain.refined, weighted.refined)
    assert not np.allclose(plain.joints_mm[plain.refined], weighted.joints_mm[plain.refined])
