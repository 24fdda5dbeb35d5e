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


class _GenericForest:
    """Hides the CompactForest type, so predict_offsets takes the generic lazy traversal."""

    def __init__(self, forest):
        self._forest = forest

    def predict_lazy(self, feature_fn, n_samples=1):
        return self._forest.predict_lazy(feature_fn, n_samples)

    def __getattr__(self, name):
        return getattr(self._forest, name)


def test_batched_traversal_equals_generic_lazy_traversal(tiny_models_dir, test_frames):
    model = VotingForest.load(tiny_models_dir)
    generic = VotingForest.load(tiny_models_dir)
    generic.forest_ = _GenericForest(generic.forest_)
    from ihpe_ros.features import prepare_feature_image

    rng = np.random.default_rng(5)
    for frame in test_frames[:4]:
        depth = frame.depth_mm.astype(np.float32)
        image = prepare_feature_image(depth, frame.mask)
        h, w = depth.shape
        v, u = np.nonzero(frame.mask)
        # Hand pixels, image corners and edges, and very near pixels (probes far outside).
        pixels = np.concatenate([np.column_stack([u, v])[::7],
                                 [[0, 0], [w - 1, h - 1], [0, h - 1], [w - 1, 0], [w // 2, 0]]])
        z = depth[pixels[:, 1], pixels[:, 0]].copy()
        z[z <= 0] = 400.0
        for pixel_depth in (z, rng.uniform(0.5, 40.0, len(z)).astype(np.float32)):
            fast = model.predict_offsets(image, pixels, pixel_depth, frame.intrinsics.fx)
            slow = generic.predict_offsets(image, pixels, pixel_depth, frame.intrinsics.fx)
            np.testing.assert_array_equal(fast, slow)
    assert model.predict_offsets(image, pixels[:0], z[:0], frame.intrinsics.fx).shape == (0, 3)


def test_offsets_from_the_depth_and_mask_equal_those_from_the_feature_image(tiny_models_dir,
                                                                            test_frames):
    from ihpe_ros.features import prepare_feature_image

    generic = VotingForest.load(tiny_models_dir)
    generic.forest_ = _GenericForest(generic.forest_)
    for model in (VotingForest.load(tiny_models_dir), generic):
        for frame in test_frames[:3]:
            depth = frame.depth_mm.astype(np.float32)
            v, u = np.nonzero(frame.mask)
            pixels = np.column_stack([u, v])[::5]
            z = depth[pixels[:, 1], pixels[:, 0]]
            image = prepare_feature_image(depth, frame.mask)
            want = model.predict_offsets(image, pixels, z, frame.intrinsics.fx)
            got = model.predict_offsets(None, pixels, z, frame.intrinsics.fx,
                                        source=(depth, frame.mask))
            np.testing.assert_array_equal(got, want)
        with pytest.raises(ValueError, match='feature_image or source'):
            model.predict_offsets(None, pixels, z, frame.intrinsics.fx)


def _reference_vote(forest, depth, mask, intrinsics, pose, update, params):
    """Algorithm 3 written joint by joint (the straightforward loop), for comparison."""
    from ihpe_ros.features import prepare_feature_image

    pose = np.asarray(pose, dtype=np.float64)
    joints = pose.astype(np.float32)
    refined = np.zeros(21, bool)
    votes = np.zeros(21, np.int64)
    spread = np.zeros(21, np.float32)
    update = np.unique(update)
    search = 2.0 * params.radius_mm
    uvz = intrinsics.project(pose[update])
    reach = search * intrinsics.fx / np.maximum(uvz[:, 2], 1.0)
    h, w = depth.shape
    u0 = int(max(0, np.floor((uvz[:, 0] - reach).min())))
    u1 = int(min(w, np.ceil((uvz[:, 0] + reach).max()) + 1))
    v0 = int(max(0, np.floor((uvz[:, 1] - reach).min())))
    v1 = int(min(h, np.ceil((uvz[:, 1] + reach).max()) + 1))
    vv, uu = np.nonzero(mask[v0:v1, u0:u1] & (depth[v0:v1, u0:u1] > 0))
    pixels = np.column_stack([uu + u0, vv + v0])
    z = depth[pixels[:, 1], pixels[:, 0]].astype(np.float64)
    points = intrinsics.unproject(np.column_stack([pixels.astype(np.float64), z]))
    distances = np.linalg.norm(points[:, None, :] - pose[None], axis=2)
    nearest = np.argmin(distances, axis=1)
    distance = distances[np.arange(len(points)), nearest]
    image = prepare_feature_image(depth, mask)
    for joint in update:
        own = np.flatnonzero((nearest == joint) & (distance < search))
        inside = own[distance[own] < params.radius_mm]
        if inside.size < params.min_votes:
            inside = own
        if inside.size < params.min_votes:
            continue
        chosen = inside[np.argsort(distance[inside], kind='stable')[:params.max_voters]]
        offsets = forest.predict_offsets(image, pixels[chosen], z[chosen].astype(np.float32),
                                         intrinsics.fx)
        ballots = points[chosen] + offsets
        if params.weighting == 'distance':
            weight = np.exp(-0.5 * (distance[chosen] / params.sigma_mm) ** 2)
            estimate = (ballots * weight[:, None]).sum(axis=0) / weight.sum()
        else:
            estimate = ballots.mean(axis=0)
        joints[joint] = estimate
        refined[joint] = True
        votes[joint] = chosen.size
        spread[joint] = np.sqrt(np.mean(np.sum((ballots - estimate) ** 2, axis=1)))
    return joints, refined, votes, spread


@pytest.mark.parametrize('params', [VotingParams(), VotingParams(radius_mm=6.0, max_voters=5),
                                    VotingParams(min_votes=40),
                                    VotingParams(weighting='distance', sigma_mm=4.0)])
def test_vote_joints_equals_the_joint_by_joint_algorithm(tiny_models_dir, test_frames, params):
    model = VotingForest.load(tiny_models_dir)
    rng = np.random.default_rng(11)
    checked = 0
    for frame in test_frames:
        update = _stretched_updates(frame)
        if update.size == 0:
            continue
        pose = frame.joints_mm.astype(np.float64) + rng.normal(0.0, 3.0, (21, 3))
        depth = frame.depth_mm.astype(np.float32)
        got = vote_joints(model, depth, frame.mask, frame.intrinsics, pose, update, params)
        joints, refined, votes, spread = _reference_vote(model, depth, frame.mask,
                                                         frame.intrinsics, pose, update, params)
        np.testing.assert_array_equal(got.refined, refined)
        np.testing.assert_array_equal(got.votes, votes)
        np.testing.assert_allclose(got.joints_mm, joints, rtol=0, atol=1e-3)
        np.testing.assert_allclose(got.spread_mm, spread, rtol=0, atol=1e-3)
        assert np.all(got.votes <= params.max_voters)
        checked += int(refined.any())
    if params.min_votes <= params.max_voters:
        assert checked >= 3


def test_vote_joints_prepares_the_feature_image_itself(tiny_models_dir, test_frames):
    from ihpe_ros.features import prepare_feature_image

    model = VotingForest.load(tiny_models_dir)
    frame = next(f for f in test_frames if f.stretched.any())
    depth = frame.depth_mm.astype(np.float32)
    args = (model, depth, frame.mask, frame.intrinsics, frame.joints_mm.astype(np.float64),
            _stretched_updates(frame), VotingParams())
    own = vote_joints(*args)
    given = vote_joints(*args, prepare_feature_image(depth, frame.mask))
    assert own.refined.any()
    for a, b in zip((own.joints_mm, own.refined, own.votes, own.spread_mm),
                    (given.joints_mm, given.refined, given.votes, given.spread_mm)):
        np.testing.assert_array_equal(a, b)


def test_shift_along_fingers_moves_only_refined_joints_by_the_given_distance():
    from ihpe_ros.joints import FINGER_JOINTS
    from ihpe_ros.voting import shift_along_fingers

    joints = np.zeros((21, 3), np.float32)
    joints[:, 2] = 500.0
    for finger, chain in enumerate(FINGER_JOINTS):
        joints[chain, 0] = 20.0 * finger
        joints[chain, 1] = -25.0 * np.arange(4)            # each finger points along -y
    refined = np.zeros(21, bool)
    refined[FINGER_JOINTS[0, 1:]] = True                  # index PIP, DIP, TIP
    refined[FINGER_JOINTS[4, 3]] = True                   # thumb TIP only
    out = shift_along_fingers(joints, refined, (1.0, 2.0, 3.0), (0.0, 0.0, 2.0), 250.0)
    assert out.dtype == joints.dtype
    pixel_mm = 500.0 / 250.0
    expected_index = np.array([1.0, 2.0, 3.0 + 2.0 * pixel_mm])
    np.testing.assert_allclose(joints[FINGER_JOINTS[0, 1:], 1] - out[FINGER_JOINTS[0, 1:], 1],
                               expected_index, atol=1e-4)
    np.testing.assert_allclose(out[FINGER_JOINTS[0, 1:]][:, [0, 2]],
                               joints[FINGER_JOINTS[0, 1:]][:, [0, 2]])
    assert joints[FINGER_JOINTS[4, 3], 1] - out[FINGER_JOINTS[4, 3], 1] == pytest.approx(7.0)
    untouched = ~refined
    np.testing.assert_array_equal(out[untouched], joints[untouched])
    np.testing.assert_array_equal(shift_along_fingers(joints, refined, (0.0, 0.0, 0.0)), joints)


def test_level_order_numbers_every_node_once_with_the_children_side_by_side(tiny_models_dir):
    forest = VotingForest.load(tiny_models_dir).forest_
    old_ids, left = forest.level_order()
    n = forest.n_nodes
    np.testing.assert_array_equal(np.sort(old_ids), np.arange(n))
    np.testing.assert_array_equal(old_ids[:forest.n_trees], forest.roots)
    split = forest.children_left[old_ids] >= 0
    np.testing.assert_array_equal(old_ids[left[split]], forest.children_left[old_ids[split]])
    np.testing.assert_array_equal(old_ids[left[split] + 1],
                                  forest.children_right[old_ids[split]])
    np.testing.assert_array_equal(left[~split], np.flatnonzero(~split))
    # Level by level: a node's children come after it.
    assert np.all(left[split] > np.flatnonzero(split))


@pytest.mark.parametrize('radius_mm, min_votes, max_voters',
                         [(10.0, 3, 32), (6.0, 3, 5), (10.0, 28, 64), (10.0, 40, 32),
                          (10.0, 55, 64), (10.0, 1, 0)])
def test_choose_voters_follows_the_radius_min_votes_and_max_voters_rules(radius_mm, min_votes,
                                                                          max_voters):
    from ihpe_ros.voting import _choose_voters

    rng = np.random.default_rng(5)
    joint = rng.choice(VOTABLE_JOINTS[:6], 300)
    # Whole millimetres, so many distances tie (the earlier candidate goes first).
    distance = np.floor(rng.uniform(0.0, 2.0 * radius_mm, joint.size))
    candidates = np.sort(rng.choice(5000, joint.size, replace=False))
    voters, votes = _choose_voters(candidates, joint, distance, radius_mm, min_votes,
                                   max_voters)
    want, want_votes = [], np.zeros(21, np.int64)
    for j in range(21):
        own = np.flatnonzero(joint == j)
        chosen = own[distance[own] < radius_mm]
        if chosen.size < min_votes:
            chosen = own
        if chosen.size < min_votes:
            continue
        chosen = chosen[np.argsort(distance[chosen], kind='stable')[:max_voters]]
        want.extend(candidates[chosen])
        want_votes[j] = chosen.size
    np.testing.assert_array_equal(votes, want_votes)
    np.testing.assert_array_equal(voters, np.array(want, dtype=np.intp))
    assert votes.sum() == voters.size


def test_the_search_box_holds_every_pixel_a_point_within_reach_projects_to():
    """Points within the reach of near, off-axis joints land inside the box (the nearer and the
    more off-axis, the farther from the joint's own projection); a joint nearer than the reach
    gets the whole image."""
    from ihpe_ros.camera import Intrinsics
    from ihpe_ros.voting import _search_box

    intr = Intrinsics(240.0, 300.0, 160.0, 120.0, 320, 240)
    rng = np.random.default_rng(3)
    for joint in ([55.0, -35.0, 100.0], [-25.0, 15.0, 45.0], [0.0, 0.0, 400.0]):
        joints = np.array([joint])
        rows, cols = _search_box(intr, joints, 20.0, (240, 320))
        d = rng.normal(size=(20_000, 3))
        d *= 20.0 * rng.uniform(0, 1, (len(d), 1)) ** (1 / 3) / np.linalg.norm(d, axis=1)[:, None]
        u, v = np.floor(intr.project(joints + d)[:, :2] + 0.5).T
        seen = (u >= 0) & (u < 320) & (v >= 0) & (v < 240)
        assert seen.sum() > 1000
        assert np.all((u[seen] >= cols.start) & (u[seen] < cols.stop))
        assert np.all((v[seen] >= rows.start) & (v[seen] < rows.stop))
    assert _search_box(intr, np.array([[5.0, 0.0, 15.0]]), 20.0, (240, 320)) == (
        slice(0, 240), slice(0, 320))


@pytest.mark.parametrize('z_mm', [0.0, -30.0, 5.0])
def test_a_joint_at_or_behind_the_camera_does_not_break_voting(tiny_models_dir, test_frames,
                                                                  z_mm):
    model = VotingForest.load(tiny_models_dir)
    frame = test_frames[0]
    pose = frame.joints_mm.astype(np.float64).copy()
    tips = FINGER_JOINTS[1, 1:]
    pose[tips[-1]] = [40.0, 25.0, z_mm]
    depth = frame.depth_mm.astype(np.float32)
    result = vote_joints(model, depth, frame.mask, frame.intrinsics, pose, tips)
    assert np.all(np.isfinite(result.joints_mm))
    # The other joints of the finger are still voted for, from the whole image's pixels.
    assert result.refined[tips[:-1]].any()
    # That joint alone: no pixel is near it, nothing is refined.
    alone = vote_joints(model, depth, frame.mask, frame.intrinsics, pose, tips[-1:])
    assert not alone.refined.any()


def test_the_search_box_holds_the_points_on_the_reach_sphere():
    """The farthest points within reach lie on the sphere of that radius: sampled there, the
    points of near joints far off the axis of a wide-angle camera (up to 45 degrees, where the
    box's sqrt(1 + (X / Z)^2) matters) still land inside the box."""
    from ihpe_ros.camera import Intrinsics
    from ihpe_ros.voting import _search_box

    intr = Intrinsics(100.0, 120.0, 320.0, 240.0, 640, 480)
    rng = np.random.default_rng(4)
    for joint in ([100.0, 0.0, 100.0], [-60.0, 50.0, 80.0], [0.0, 0.0, 60.0]):
        joints = np.array([joint])
        rows, cols = _search_box(intr, joints, 20.0, (480, 640))
        d = rng.normal(size=(200_000, 3))
        d *= 20.0 * (1 - 1e-9) / np.linalg.norm(d, axis=1)[:, None]
        u, v = np.floor(intr.project(joints + d)[:, :2] + 0.5).T
        assert np.all((u >= 0) & (u < 640) & (v >= 0) & (v < 480))    # none clipped
        assert np.all((u >= cols.start) & (u < cols.stop))
        assert np.all((v >= rows.start) & (v < rows.stop))


def test_one_joint_nearer_than_the_reach_makes_the_search_box_the_whole_image():
    from ihpe_ros.camera import Intrinsics
    from ihpe_ros.voting import _search_box

    intr = Intrinsics(240.0, 300.0, 160.0, 120.0, 320, 240)
    joints = np.array([[0.0, 0.0, 400.0], [5.0, 0.0, 15.0]])
    assert _search_box(intr, joints, 20.0, (240, 320)) == (slice(0, 240), slice(0, 320))


def test_back_project_equals_unproject():
    from ihpe_ros.camera import Intrinsics
    from ihpe_ros.voting import _back_project

    intr = Intrinsics(240.0, 300.0, 160.5, 119.5, 320, 240)     # fx != fy, cx != cy
    rng = np.random.default_rng(6)
    u, v = rng.integers(0, 320, 50), rng.integers(0, 240, 50)
    depth = rng.uniform(200.0, 1200.0, 50).astype(np.float32)
    points = _back_project(u, v, depth, intr)
    assert points.dtype == np.float64
    np.testing.assert_allclose(points, intr.unproject(
        np.column_stack([u, v, depth]).astype(np.float64)), rtol=1e-12)


def test_hand_pixels_are_the_masked_pixels_with_depth_inside_the_box():
    from ihpe_ros.voting import _hand_pixels

    depth = np.zeros((6, 8), np.float32)
    depth[1:5, 2:7] = 500.0
    depth[2, 3] = 0.0                                   # a dropout on the hand
    mask = np.zeros((6, 8), bool)
    mask[1:5, 1:7] = True                               # column 1: hand without depth
    box = (slice(2, 6), slice(1, 8))
    u, v, d = _hand_pixels(depth, mask, box)
    inside = np.zeros_like(mask)
    inside[box] = True
    want_v, want_u = np.nonzero(mask & inside & (depth > 0))
    np.testing.assert_array_equal(u, want_u)
    np.testing.assert_array_equal(v, want_v)
    np.testing.assert_array_equal(d, depth[want_v, want_u])
    assert d.dtype == np.float32


def test_the_vote_walk_reads_the_right_pixel_of_a_box_beyond_float32_integers():
    # A box of 5000 x 4000 pixels (an undecimated 4K image, max_width 0): flat indices pass
    # 2**24, where float32 holds only even integers. One split: right when the voter's pixel
    # reads more than its left neighbour; only the voter's pixel (index 19,999,997) is raised.
    from ihpe_ros.voting import _LEAF_THRESHOLD, _walk_to_leaves

    steps = np.zeros((3, 4), np.int32)
    steps[:, 0] = np.array([0.0, _LEAF_THRESHOLD, _LEAF_THRESHOLD], np.float32).view(np.int32)
    steps[:, 1] = [1, 1, 2]                  # root's children 1 (left) and 2; leaves loop
    steps[:, 3] = [0, 1, 1]
    probes = np.array([[0.0, 0.0, -1.0, 0.0]], np.float32)
    crop = np.zeros((4000, 5000), np.float32)
    crop[3999, 4997] = 10.0
    lanes = np.array([[4997.0, 3999.0, 4997.0, 3999.0]], np.float32)
    leaf = _walk_to_leaves(steps, probes, np.array([0]), np.ones((1, 4), np.float32), lanes,
                           crop, (0, 0, 4999, 3999), False, 1)
    assert leaf.tolist() == [2]
