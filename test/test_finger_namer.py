# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""The learned stretched-finger namer: features, labels, training, model file, tracker use."""

from __future__ import annotations

import json

import numpy as np
import pytest

from ihpe_ros.errors import ModelFileError
from ihpe_ros.finger_namer import (
    NAMING_FEATURES,
    FingerNamer,
    match_detections,
    namer_samples,
    naming_features,
    train_finger_namer,
)
from ihpe_ros.fingers import DetectedFinger, assign_fingers
from ihpe_ros.joints import FINGER_JOINTS
from ihpe_ros.synth import generate_camera_mix
from ihpe_ros.tracker import HandTracker, TrackerConfig


def _hand(rng: np.random.Generator | None = None) -> np.ndarray:
    """(21, 3) mm: wrist at the origin, roots 20 mm apart at y = -80, fingers along -y, z 400;
    the thumb from the index side, sideways. ``rng`` moves every joint by up to 3 mm."""
    joints = np.zeros((21, 3))
    joints[:, 2] = 400.0
    for finger in range(4):
        chain = FINGER_JOINTS[finger]
        joints[chain, 0] = 20.0 * finger - 30.0
        joints[chain, 1] = -80.0 - 25.0 * np.arange(4)
    thumb = FINGER_JOINTS[4]
    joints[thumb, 0] = -45.0 - 20.0 * np.arange(4)
    joints[thumb, 1] = -30.0 - 10.0 * np.arange(4)
    if rng is not None:
        joints += rng.uniform(-3.0, 3.0, joints.shape)
    return joints


def _detection(joints_mm: np.ndarray) -> DetectedFinger:
    return DetectedFinger(tip_uv=np.zeros(2, np.float32), root_uv=np.zeros(2, np.float32),
                          joints_uv=np.zeros((4, 2), np.float32),
                          joints_mm=np.asarray(joints_mm, np.float32), width_mm=15.0,
                          length_mm=75.0)


def test_features_describe_each_detection_in_the_palm_frame():
    hand = _hand()
    on_ring = _detection(hand[FINGER_JOINTS[2]])
    on_index = _detection(hand[FINGER_JOINTS[0]] + [0.0, 0.0, 4.0])
    rows = naming_features([on_ring, on_index], hand)
    assert rows.shape == (2, len(NAMING_FEATURES))
    col = {name: k for k, name in enumerate(NAMING_FEATURES)}
    # The ring finger's tip: to the little finger's side of the index's (palm x), beyond the
    # roots (palm y > 1), on the ring's own baseline tip.
    assert rows[0, col['tip_x']] > rows[1, col['tip_x']]
    assert rows[0, col['tip_y']] > 1.0 and rows[1, col['tip_y']] > 1.0
    assert rows[0, col['tip_to_ring_tip']] == pytest.approx(0.0, abs=1e-6)
    assert rows[1, col['chain_excess_index_mm']] == pytest.approx(0.0, abs=1e-6)
    assert rows[1, col['chain_to_index']] * np.hypot(10.0, 80.0) == pytest.approx(8.0, rel=1e-5)
    # Eq. 3's names, and the order among the detections.
    assert rows[0, col['eq3_ring']] == 1.0 and rows[1, col['eq3_index']] == 1.0
    assert rows[0, col['n_lower_x']] == 1 and rows[0, col['n_higher_x']] == 0
    assert rows[1, col['rank_x']] == 0.0 and rows[0, col['n_detected']] == 2
    broken = _detection(np.full((4, 3), np.nan))
    assert not np.isfinite(naming_features([broken], hand)).all()
    assert naming_features([], hand).shape == (0, len(NAMING_FEATURES))


def test_detections_are_matched_one_to_one_nearest_first():
    hand = _hand()
    stretched = np.array([True, True, False, False, False])
    near_middle = _detection(hand[FINGER_JOINTS[1]] + [2.0, 0.0, 0.0])
    nearer_middle = _detection(hand[FINGER_JOINTS[1]] + [1.0, 0.0, 0.0])
    on_ring = _detection(hand[FINGER_JOINTS[2]])        # not stretched: no match
    far = _detection(hand[FINGER_JOINTS[0]] + [0.0, 0.0, 60.0])
    labels = match_detections([near_middle, nearer_middle, on_ring, far], hand, stretched,
                              match_mm=10.0)
    assert labels.tolist() == [-1, 1, -1, -1]
    assert match_detections([far], hand, stretched, match_mm=80.0).tolist() == [0]
    assert match_detections([], hand, stretched).size == 0


def _toy_samples(n_frames: int, seed: int):
    """Frames of the toy hand with one to three stretched fingers, detected at their true
    joints (plus noise), and a baseline whose roots are right but whose other finger joints
    are all off sideways by one amount of up to 30 mm (more than the fingers' spacing)."""
    rng = np.random.default_rng(seed)
    frames = []
    for _ in range(n_frames):
        truth = _hand(rng)
        baseline = truth.copy()
        baseline[FINGER_JOINTS[:, 1:].ravel(), 0] += rng.uniform(-30.0, 30.0)
        fingers = rng.choice(5, size=int(rng.integers(1, 4)), replace=False)
        detected = [_detection(truth[FINGER_JOINTS[f]] + rng.normal(0, 2.0, (4, 3)))
                    for f in fingers]
        rng.shuffle(detected)
        stretched = np.zeros(5, bool)
        stretched[fingers] = True
        frames.append((truth, stretched, detected, baseline))
    return frames


def _replay(outputs):
    """A stand-in pipeline: the given (detected, baseline) of each frame in turn."""
    it = iter(outputs)
    return lambda frame: next(it)


def _toy_training_set(n_frames: int, seed: int):
    """:func:`namer_samples` of :func:`_toy_samples`: (x, y, n_frames)."""
    frames = _toy_samples(n_frames, seed)
    return namer_samples([_Frame(t, s) for t, s, _, _ in frames],
                         _replay([(d, b) for _, _, d, b in frames]))


class _Frame:
    def __init__(self, joints_mm, stretched):
        self.joints_mm, self.stretched = joints_mm, stretched


def _naming_accuracy(name, frames) -> float:
    right = total = 0
    for truth, stretched, detected, baseline in frames:
        labels = match_detections(detected, truth, stretched)
        names = {id(d): f for f, d in name(detected, baseline).items()}
        right += sum(int(names[id(d)] == labels[i]) for i, d in enumerate(detected))
        total += len(detected)
    return right / total


def test_a_trained_namer_names_better_than_eq3_where_the_baseline_tips_are_off(tmp_path):
    x, y, n = _toy_training_set(400, 0)
    assert n == 400 and x.shape == (len(y), len(NAMING_FEATURES)) and len(y) > 600
    namer = train_finger_namer(x, y)
    test = _toy_samples(150, 1)
    learned = _naming_accuracy(namer.assign, test)
    eq3 = _naming_accuracy(assign_fingers, test)
    # The roots carry the name; Eq. 3 is misled by the baseline's other joints.
    assert learned > 0.9 and learned > eq3 + 0.1
    for _, _, detected, baseline in test[:20]:
        names = namer.assign(detected, baseline)
        assert len(names) == len(detected) and len({id(d) for d in names.values()}) == len(names)
    namer.save(tmp_path)
    loaded = FingerNamer.load(tmp_path)
    _, _, detected, baseline = test[0]
    np.testing.assert_array_equal(loaded.probabilities(detected, baseline),
                                  namer.probabilities(detected, baseline))


def test_a_namer_falls_back_to_eq3_on_non_finite_joints():
    x, y, _ = _toy_training_set(60, 2)
    namer = train_finger_namer(x, y)
    hand = _hand()
    detected = [_detection(hand[FINGER_JOINTS[3]]),
                _detection(np.r_[hand[FINGER_JOINTS[1]][:3], [[np.nan] * 3]])]
    assert np.isnan(namer.probabilities(detected, hand)[1]).all()
    assert namer.assign(detected, hand) == assign_fingers(detected, hand)
    assert namer.assign([], hand) == {}


def test_training_needs_labels_of_two_fingers_and_the_right_width():
    x = np.zeros((10, len(NAMING_FEATURES)), np.float32)
    with pytest.raises(ValueError, match='two fingers'):
        train_finger_namer(x, np.zeros(10, int))
    with pytest.raises(ValueError, match='need x of shape'):
        train_finger_namer(x[:, :3], np.arange(10) % 5)
    with pytest.raises(ValueError, match='labels in'):
        train_finger_namer(x, np.full(10, 7))


def test_a_tampered_namer_file_is_a_model_file_error(tmp_path):
    x, y, _ = _toy_training_set(40, 3)
    train_finger_namer(x, y).save(tmp_path)
    manifest_path = tmp_path / 'finger_namer.json'
    manifest = json.loads(manifest_path.read_text())
    manifest['features'] = manifest['features'][:-1]
    manifest_path.write_text(json.dumps(manifest))
    with pytest.raises(ModelFileError, match='finger namer'):
        FingerNamer.load(tmp_path)
    (tmp_path / 'finger_namer.npz').write_bytes(b'not a zip archive')
    with pytest.raises(ModelFileError):
        FingerNamer.load(tmp_path)


def test_the_shipped_namer_names_held_out_fingers_at_least_as_well_as_eq3():
    from ihpe_ros.commands.train import naming_with_and_without

    frames = list(generate_camera_mix(['8'], 4, seed=517, cameras='both', scene=True)[0])
    tracker = HandTracker()
    assert tracker.namer is not None and tracker.config.learned_naming
    scores = naming_with_and_without(tracker, tracker.namer, frames)
    assert scores['matched_detections'] > 60
    learned, eq3 = scores['namer']['naming_accuracy'], scores['eq3']['naming_accuracy']
    assert learned >= eq3 and learned > 0.85


def test_the_tracker_names_with_the_namer_only_when_told():
    learned = HandTracker()
    frame = next(f for f in generate_camera_mix(['8'], 2, seed=518, cameras='msra', scene=True)[0]
                 if len((learned.detected_fingers(f.depth_mm.astype(np.float32), f.intrinsics)
                         or ([], None))[0]) >= 2)
    calls = []
    real = learned.namer

    class CountingNamer:
        def assign(self, detected, baseline):
            calls.append(len(detected))
            return real.assign(detected, baseline)

    learned.namer = CountingNamer()
    result = learned.track_mm(frame.depth_mm.astype(np.float32), frame.intrinsics)
    assert result.hand and len(calls) == 1 and calls[0] == int(result.stretched.sum())
    plain = HandTracker(config=TrackerConfig(learned_naming=False))
    plain.namer = CountingNamer()
    plain.track_mm(frame.depth_mm.astype(np.float32), frame.intrinsics)
    assert len(calls) == 1


def test_a_degenerate_baseline_palm_falls_back_to_eq3_and_the_tracker_does_not_crash():
    hand = _hand()
    detected = [_detection(hand[FINGER_JOINTS[0]]), _detection(hand[FINGER_JOINTS[2]])]
    x, y, _ = _toy_training_set(60, 4)
    namer = train_finger_namer(x, y)
    # The middle finger's root on the wrist; then also the index root on the little finger's.
    on_wrist = hand.copy()
    on_wrist[FINGER_JOINTS[1, 0]] = on_wrist[0]
    flat = on_wrist.copy()
    flat[FINGER_JOINTS[0, 0]] = flat[FINGER_JOINTS[3, 0]]
    for baseline in (on_wrist, flat, np.full((21, 3), 400.0)):
        assert not np.isfinite(naming_features(detected, baseline)).all()
        assert namer.assign(detected, baseline) == assign_fingers(detected, baseline)
    # Through the tracker: a cascade that puts every joint on one point.
    tracker = HandTracker()
    frame = next(f for f in generate_camera_mix(['8'], 1, seed=519, cameras='msra',
                                                scene=True)[0] if f.stretched.any())

    class OnePoint:
        def predict(self, depth, intrinsics, segment=None):
            return np.tile(np.asarray(segment.center_mm, np.float32), (21, 1))

    tracker.cascade = OnePoint()
    result = tracker.track_mm(frame.depth_mm.astype(np.float32), frame.intrinsics)
    # A finger was detected, so the namer ran on the degenerate baseline.
    assert result.hand and result.stretched.any() and np.isfinite(result.joints_mm).all()


def test_training_maps_the_fingers_seen_to_their_rows_whatever_is_missing():
    """Samples of only some fingers (two, or three with gaps): the regression's rows go to those
    fingers, the others get a probability of about 0, and assign never picks them alone."""
    x, y, _ = _toy_training_set(400, 5)
    for kept in ([1, 3], [0, 2, 4]):
        sel = np.isin(y, kept)
        namer = train_finger_namer(x[sel], y[sel])
        p = namer._softmax(x[sel])
        assert p.shape == (int(sel.sum()), 5)
        np.testing.assert_allclose(p.sum(axis=1), 1.0, rtol=1e-9)
        absent = [f for f in range(5) if f not in kept]
        assert p[:, absent].max() < 1e-6
        assert np.mean(np.asarray(kept)[np.argmax(p[:, kept], axis=1)] == y[sel]) > 0.9


def test_a_namer_file_with_a_bad_gate_is_a_model_file_error(tmp_path):
    x, y, _ = _toy_training_set(40, 6)
    train_finger_namer(x, y).save(tmp_path)
    manifest_path = tmp_path / 'finger_namer.json'
    manifest = json.loads(manifest_path.read_text())
    manifest['match_mm'] = float('nan')
    manifest_path.write_text(json.dumps(manifest))
    with pytest.raises(ModelFileError, match='match_mm'):
        FingerNamer.load(tmp_path)


def test_train_names_command_writes_a_namer_the_tracker_loads(tmp_path, tiny_models_dir):
    import shutil

    from ihpe_ros.cli import main

    for path in tiny_models_dir.iterdir():
        shutil.copy(path, tmp_path / path.name)
    code = main(['train', 'names', '--format', 'synthetic', '--subjects', '0-1',
                 '--frames-per-gesture', '2', '--test-subject', '8',
                 '--test-frames-per-gesture', '1', '--models', str(tmp_path),
                 '--out', str(tmp_path)])
    assert code == 0
    namer = FingerNamer.load(tmp_path)
    data = namer.manifest['training_data']
    assert data['subjects'] == ['0', '1'] and data['n_frames'] == 68
    assert data['n_samples'] == sum(data['samples_per_finger']) > 20
    held_out = namer.manifest['held_out']
    assert held_out['subject'] == '8' and held_out['n_frames'] == 17
    for key in ('namer', 'eq3'):
        assert 0.0 <= held_out[key]['naming_accuracy'] <= 1.0
    assert HandTracker(tmp_path).namer is not None
