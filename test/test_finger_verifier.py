# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""The learned stretched-finger verifier: features, training, model file, use in the tracker."""

from __future__ import annotations

import json

import numpy as np
import pytest

from ihpe_ros.errors import ModelFileError
from ihpe_ros.experiment import detection_scores
from ihpe_ros.finger_verifier import (
    BASELINE_FEATURES,
    CANDIDATE_PARAMS,
    FEATURE_NAMES,
    FingerVerifier,
    candidate_features,
    train_finger_verifier,
    verifier_samples,
)
from ihpe_ros.fingers import (
    CANDIDATE_FEATURES,
    DetectedFinger,
    FingerParams,
    assign_fingers,
    meets_thresholds,
)
from ihpe_ros.joints import FINGER_JOINTS
from ihpe_ros.synth import generate_camera_mix, generate_frames
from ihpe_ros.tracker import HandTracker, TrackerConfig


def _straight_hand() -> np.ndarray:
    """(21, 3) mm: wrist at the origin, five straight fingers along -y, 20 mm apart, z 400."""
    joints = np.zeros((21, 3))
    joints[:, 2] = 400.0
    for finger in range(5):
        chain = FINGER_JOINTS[finger]
        x = 20.0 * finger - 40.0
        joints[chain, 0] = x
        joints[chain, 1] = -80.0 - 25.0 * np.arange(4)
    return joints


def _candidate(joints_mm: np.ndarray) -> DetectedFinger:
    return DetectedFinger(tip_uv=np.zeros(2, np.float32), root_uv=np.zeros(2, np.float32),
                          joints_uv=np.zeros((4, 2), np.float32),
                          joints_mm=np.asarray(joints_mm, np.float32), width_mm=15.0,
                          length_mm=75.0,
                          features=np.arange(len(CANDIDATE_FEATURES), dtype=np.float32))


def test_baseline_features_measure_agreement_with_the_baseline():
    hand = _straight_hand()
    on_index = _candidate(hand[FINGER_JOINTS[0]] + [0.0, 0.0, 3.0])
    x = candidate_features([on_index], hand)
    assert x.shape == (1, len(FEATURE_NAMES))
    np.testing.assert_array_equal(x[0, :len(CANDIDATE_FEATURES)],
                                  np.arange(len(CANDIDATE_FEATURES)))
    tip_d, root_d, straight = x[0, len(CANDIDATE_FEATURES):]
    assert tip_d == pytest.approx(3.0) and root_d == pytest.approx(3.0)
    assert straight == pytest.approx(1.0)
    # Fold every baseline finger towards the camera: whichever is nearest is no longer straight.
    bent = hand.copy()
    for chain in FINGER_JOINTS:
        bent[chain[2:], 1] = bent[chain[1], 1]
        bent[chain[2:], 2] -= [25.0, 50.0]
    far = candidate_features([on_index], bent)[0]
    assert far[FEATURE_NAMES.index('baseline_straightness')] < 0.9
    assert far[FEATURE_NAMES.index('baseline_tip_distance_mm')] > 20.0
    assert len(BASELINE_FEATURES) == len(FEATURE_NAMES) - len(CANDIDATE_FEATURES)


def _separable(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(n, len(FEATURE_NAMES))).astype(np.float32)
    y = (x[:, 0] + 0.5 * x[:, 9] > 0).astype(np.float32)
    return x, y


def test_training_learns_a_separable_rule_and_the_file_round_trips(tmp_path):
    x, y = _separable(600, 0)
    verifier = train_finger_verifier(x, y, n_trees=8, max_depth=8, threshold=0.5)
    xt, yt = _separable(300, 1)
    score = verifier.forest.predict(xt[:, verifier.columns])[:, 0]
    assert np.mean((score >= 0.5) == (yt > 0)) > 0.85
    verifier.save(tmp_path)
    loaded = FingerVerifier.load(tmp_path)
    np.testing.assert_array_equal(loaded.forest.predict(xt[:, loaded.columns]),
                                  verifier.forest.predict(xt[:, verifier.columns]))
    assert loaded.threshold == 0.5 and loaded.candidate_params == CANDIDATE_PARAMS


def test_training_needs_both_classes_and_the_right_width():
    x, y = _separable(50, 2)
    with pytest.raises(ValueError, match='positive and negative'):
        train_finger_verifier(x, np.ones_like(y))
    with pytest.raises(ValueError, match='need x of shape'):
        train_finger_verifier(x[:, :3], y)


def test_a_tampered_manifest_is_a_model_file_error(tmp_path):
    x, y = _separable(200, 3)
    train_finger_verifier(x, y, n_trees=2, max_depth=4).save(tmp_path)
    manifest_path = tmp_path / 'finger_verifier.json'
    manifest = json.loads(manifest_path.read_text())
    manifest['features'] = manifest['features'][:-1]
    manifest_path.write_text(json.dumps(manifest))
    with pytest.raises(ModelFileError, match='finger_verifier|finger verifier'):
        FingerVerifier.load(tmp_path)


def test_keep_thresholds_and_orders_by_score():
    x, y = _separable(400, 4)
    verifier = train_finger_verifier(x, y, n_trees=8, max_depth=6, threshold=0.5)
    hand = _straight_hand()
    candidates = []
    for k, level in enumerate((-2.0, 2.0, -1.0, 1.5, 0.5)):      # feature 0 decides the label
        finger = _candidate(hand[FINGER_JOINTS[k]])
        finger.features = np.zeros(len(CANDIDATE_FEATURES), np.float32)
        finger.features[0] = level
        candidates.append(finger)
    score = verifier.scores(candidates, hand)
    assert score[1] > 0.5 > score[0] and score[3] > 0.5 > score[2]
    kept = [next(i for i, c in enumerate(candidates) if c is f)
            for f in verifier.keep(candidates, hand)]
    assert kept == sorted(np.flatnonzero(score >= 0.5).tolist(), key=lambda i: -score[i])
    assert 0 not in kept and 1 in kept
    assert verifier.keep([], hand) == []
    # A candidate without features scores 0 and is never kept by score.
    bare = _candidate(hand[FINGER_JOINTS[0]])
    bare.features = None
    assert verifier.scores([bare], hand).tolist() == [0.0]
    assert verifier.keep([bare], hand) == []


def test_candidates_passing_the_thresholds_are_kept_whatever_their_score():
    x, y = _separable(400, 5)
    verifier = train_finger_verifier(x, y, n_trees=4, max_depth=6, threshold=1.01)  # none by score
    hand = _straight_hand()
    good = _candidate(hand[FINGER_JOINTS[0]])
    good.features = np.zeros(len(CANDIDATE_FEATURES), np.float32)
    values = {'visible_length_mm': 60.0, 'width_mm': 15.0, 'tip_distance_mm': 90.0,
              'tip_distance_r': 3.0, 'tip_cos': 0.9}
    for name, value in values.items():
        good.features[CANDIDATE_FEATURES.index(name)] = value
    short = _candidate(hand[FINGER_JOINTS[1]])
    short.features = good.features.copy()
    short.features[CANDIDATE_FEATURES.index('visible_length_mm')] = 25.0
    assert meets_thresholds(good, FingerParams()) and not meets_thresholds(short, FingerParams())
    kept = verifier.keep([short, good], hand, FingerParams())
    assert len(kept) == 1 and kept[0] is good
    assert verifier.keep([short, good], hand) == []


def test_samples_are_labelled_by_distance_to_true_stretched_tips(test_frames):
    frame = next(f for f in test_frames if f.stretched.sum() >= 2)
    truth = frame.joints_mm.astype(np.float64)
    near = _candidate(truth[FINGER_JOINTS[int(np.argmax(frame.stretched))]])
    far = _candidate(truth[FINGER_JOINTS[0]] + [0.0, 0.0, 200.0])
    x, y, n = verifier_samples([frame], lambda f: ([near, far], truth))
    assert n == 1 and x.shape == (2, len(FEATURE_NAMES))
    assert y.tolist() == [1.0, 0.0]
    x, y, n = verifier_samples([frame], lambda f: None)
    assert n == 1 and len(y) == 0


def _detection_counts(tracker: HandTracker, frames) -> np.ndarray:
    """(true positives, false positives, false negatives) of stretched-finger detection."""
    truth = np.array([frame.stretched for frame in frames])
    found = np.array([tracker.track_mm(frame.depth_mm.astype(np.float32),
                                       frame.intrinsics).stretched for frame in frames])
    scores = detection_scores(truth, found)
    return np.array([scores['tp'], scores['fp'], scores['fn']])


def test_the_shipped_verifier_finds_more_stretched_fingers_than_the_thresholds():
    frames = list(generate_camera_mix(['8'], 4, seed=515, cameras='both', scene=True)[0])
    with_verifier = HandTracker()
    assert with_verifier.verifier is not None
    thresholds = HandTracker(config=TrackerConfig(verify_fingers=False))
    tp_v, fp_v, fn_v = _detection_counts(with_verifier, frames)
    tp_t, fp_t, fn_t = _detection_counts(thresholds, frames)
    assert tp_v + fn_v == tp_t + fn_t > 20
    assert tp_v > tp_t                                   # recall up
    assert tp_v / (tp_v + fp_v) > tp_t / (tp_t + fp_t) - 0.05   # precision about kept


def test_candidates_of_the_tracker_match_its_own_detection():
    frame = next(iter(generate_frames(['8'], 1, seed=516, scene=True, gestures=['5'])))
    tracker = HandTracker(config=TrackerConfig(verify_fingers=False))
    out = tracker.finger_candidates(frame.depth_mm.astype(np.float32), frame.intrinsics,
                                    FingerParams())
    assert out is not None
    detected, baseline = out
    result = tracker.track_mm(frame.depth_mm.astype(np.float32), frame.intrinsics)
    np.testing.assert_allclose(baseline, result.baseline_joints_mm, atol=1e-4)
    assert sorted(assign_fingers(detected, baseline)) == np.flatnonzero(result.stretched).tolist()
    assert all(f.features is not None and f.features.shape == (len(CANDIDATE_FEATURES),)
               for f in detected)
    blank = np.zeros_like(frame.depth_mm, dtype=np.float32)
    assert tracker.finger_candidates(blank, frame.intrinsics, FingerParams()) is None


def test_train_fingers_command_writes_a_model_the_tracker_loads(tmp_path, tiny_models_dir):
    import shutil

    from ihpe_ros.cli import main

    for path in tiny_models_dir.iterdir():
        shutil.copy(path, tmp_path / path.name)
    code = main(['train', 'fingers', '--format', 'synthetic', '--subjects', '0-1',
                 '--frames-per-gesture', '2', '--test-subject', '8',
                 '--test-frames-per-gesture', '1', '--trees', '4', '--max-depth', '6',
                 '--models', str(tmp_path), '--out', str(tmp_path)])
    assert code == 0
    verifier = FingerVerifier.load(tmp_path)
    assert verifier.manifest['training_data']['subjects'] == ['0', '1']
    assert verifier.manifest['training_data']['n_frames'] == 68
    held_out = verifier.manifest['held_out']
    assert held_out['subject'] == '8' and held_out['n_frames'] == 17
    assert 0.0 <= held_out['verifier']['recall'] <= 1.0
    assert HandTracker(tmp_path).verifier is not None


def _reference_features(detected, baseline):
    """candidate_features candidate by candidate (np.linalg.norm per row)."""
    base = np.asarray(baseline, np.float64).reshape(-1, 3)
    chains = base[FINGER_JOINTS]
    bones = np.linalg.norm(np.diff(chains, axis=1), axis=2).sum(axis=1)
    straightness = np.linalg.norm(chains[:, -1] - chains[:, 0], axis=1) / np.maximum(bones, 1e-6)
    rows = np.zeros((len(detected), len(FEATURE_NAMES)), np.float32)
    for row, finger in zip(rows, detected):
        if finger.features is None or len(finger.features) != len(CANDIDATE_FEATURES):
            row[:] = np.nan
            continue
        tip_d = np.linalg.norm(base[[4, 8, 12, 16, 20]] - finger.joints_mm[3], axis=1)
        root_d = np.linalg.norm(chains[:, 0] - finger.joints_mm[0], axis=1)
        nearest = int(np.argmin(tip_d))
        row[:len(CANDIDATE_FEATURES)] = finger.features
        row[len(CANDIDATE_FEATURES):] = (tip_d[nearest], root_d.min(), straightness[nearest])
    return rows


def test_fast_scoring_and_keeping_equal_the_plain_forest_and_thresholds():
    from ihpe_ros.joints import FINGERTIPS

    assert FINGERTIPS.tolist() == [4, 8, 12, 16, 20]
    x, y = _separable(600, 6)
    verifier = train_finger_verifier(x, y, n_trees=8, max_depth=10, threshold=0.4)
    rng = np.random.default_rng(9)
    hand = _straight_hand()
    xt, _ = _separable(200, 7)
    strict = FingerParams()
    for trial in range(40):
        count = int(rng.integers(1, 9))
        candidates = []
        for k in range(count):
            finger = _candidate(hand[FINGER_JOINTS[k % 5]] + rng.normal(0, 15, (4, 3)))
            finger.features = xt[trial * 5 + k % 5, :len(CANDIDATE_FEATURES)].copy()
            # Some pass the detector's thresholds whatever the forest says.
            if rng.random() < 0.4:
                for name, value in (('visible_length_mm', 60.0), ('width_mm', 15.0),
                                    ('tip_distance_mm', 90.0), ('tip_distance_r', 3.0),
                                    ('tip_cos', 0.9)):
                    finger.features[CANDIDATE_FEATURES.index(name)] = value
            if rng.random() < 0.1:
                finger.features = (None if rng.random() < 0.5
                                   else np.append(finger.features, np.float32(1.0)))
            elif rng.random() < 0.1:
                finger.features[int(rng.integers(len(CANDIDATE_FEATURES)))] = np.nan
            candidates.append(finger)
        rows = candidate_features(candidates, hand)
        np.testing.assert_array_equal(rows, _reference_features(candidates, hand))
        described = np.isfinite(rows[:, verifier.columns]).all(axis=1)
        want = verifier.forest.predict(np.nan_to_num(rows[:, verifier.columns]))[:, 0]
        want = np.where(described, want, 0.0).astype(np.float32)
        np.testing.assert_array_equal(verifier.scores(candidates, hand), want)
        passes = np.array([meets_thresholds(f, strict) for f in candidates])
        order = np.lexsort((-want, ~passes))
        expected = [candidates[i] for i in order if passes[i] or want[i] >= 0.4][:5]
        got = verifier.keep(candidates, hand, strict)
        assert [id(f) for f in got] == [id(f) for f in expected]


@pytest.mark.parametrize('threshold', [-0.1, float('nan'), float('inf')])
def test_a_threshold_the_loader_would_refuse_is_refused_before_training(threshold, capsys):
    from ihpe_ros.cli import main

    x, y = _separable(40, 5)
    with pytest.raises(ValueError, match='threshold'):
        train_finger_verifier(x, y, n_trees=2, max_depth=3, threshold=threshold)
    with pytest.raises(SystemExit):
        main(['train', 'fingers', '--out', 'x', '--threshold', str(threshold)])
    assert 'expected a finite number >= 0' in capsys.readouterr().err

