# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""The baseline-versus-refined experiment and its detection scores."""

from __future__ import annotations

import numpy as np
import pytest

from ihpe_ros.experiment import detection_scores, run_experiment
from ihpe_ros.tracker import HandTracker


def test_detection_scores_are_identity_aware():
    truth = np.array([[1, 1, 0, 0, 0], [1, 0, 0, 0, 1]], bool)
    detected = np.array([[1, 0, 1, 0, 0], [1, 0, 0, 0, 1]], bool)
    scores = detection_scores(truth, detected)
    assert (scores['tp'], scores['fp'], scores['fn']) == (3, 1, 1)
    assert scores['precision'] == 0.75 and scores['recall'] == 0.75
    assert scores['per_finger']['middle']['recall'] == 0.0
    assert np.isnan(scores['per_finger']['little']['precision'])


def test_experiment_reports_baseline_and_refined(tiny_models_dir, test_frames):
    result = run_experiment(test_frames[:6], HandTracker(tiny_models_dir))
    report = result.report()
    assert report['frames'] == 6
    assert 0 < report['hand_found'] <= 6
    for key in ('baseline', 'refined'):
        assert report[key]['frames'] == report['frames']
        assert report[key]['frames_with_missing'] == report['frames'] - report['hand_found']
        assert len(report[key]['per_joint_mm']) == 21
        assert report[key]['mean_mm'] > 0
    # The same figures from the tracker's own outputs, computed here independently.
    tracker = HandTracker(tiny_models_dir)
    errors = {'baseline': [], 'refined': []}
    truth, detected = [], []
    for frame in test_frames[:6]:
        r = tracker.track_mm(frame.depth_mm.astype(np.float32), frame.intrinsics)
        truth.append(np.asarray(frame.stretched, bool))
        detected.append(np.asarray(r.stretched, bool) if r.hand else np.zeros(5, bool))
        if r.hand:
            for key, pose in (('baseline', r.baseline_joints_mm), ('refined', r.joints_mm)):
                errors[key].append(np.linalg.norm(pose - frame.joints_mm, axis=1))
    for key, per_frame in errors.items():
        assert report[key]['mean_mm'] == pytest.approx(float(np.mean(per_frame)), rel=1e-5)
        np.testing.assert_allclose(report[key]['per_joint_mm'], np.mean(per_frame, axis=0),
                                   rtol=1e-5)
    expected = detection_scores(np.array(truth), np.array(detected))
    assert (report['detection']['tp'], report['detection']['fp'],
            report['detection']['fn']) == (expected['tp'], expected['fp'], expected['fn'])


def test_frames_without_a_hand_or_labels_are_scored_as_such(tiny_models_dir, test_frames):
    # A frame where no hand is found must not vanish from the scores: its stretched fingers
    # are misses of the detection and it fails every threshold of the curve. A frame without
    # stretched labels must not take the other frames' labels away.
    from dataclasses import replace

    frames = list(test_frames[:4])
    stretched = [f for f in frames if np.asarray(f.stretched).any()]
    assert stretched, 'the test frames need a stretched finger'
    blank = replace(stretched[0], depth_mm=np.zeros_like(stretched[0].depth_mm),
                    name='blank')
    unlabelled = replace(frames[1], stretched=None, name='unlabelled')
    tracker = HandTracker(tiny_models_dir)
    report = run_experiment(frames + [blank, unlabelled], tracker).report()
    alone = run_experiment(frames, tracker).report()
    assert report['frames'] == 6 and report['hand_found'] == alone['hand_found'] + 1
    assert report['stretched_labelled_frames'] == 5
    # The blank frame's stretched fingers are misses; the unlabelled frame counts nowhere.
    lost = int(np.asarray(blank.stretched).sum())
    assert report['detection']['fn'] == alone['detection']['fn'] + lost
    assert report['detection']['tp'] == alone['detection']['tp']
    assert report['detection']['fp'] == alone['detection']['fp']
    for key in ('baseline', 'refined'):
        assert report[key]['frames_with_missing'] == alone[key]['frames_with_missing'] + 1
        curve = np.array(report[key]['threshold_curve']['fraction'])
        assert curve[-1] <= 5 / 6 + 1e-9
        assert report[key]['stretched_fingertips_mm'] is not None


def test_evaluate_synthetic_writes_baseline_refined_and_detection(tiny_models_dir, tmp_path):
    import json

    from ihpe_ros.cli import main

    out = tmp_path / 'eval.json'
    code = main(['evaluate', '--synthetic', '--subjects', '8', '--frames-per-gesture', '1',
                 '--models', str(tiny_models_dir), '--json', str(out), '--csv',
                 str(tmp_path / 'eval.csv')])
    assert code == 0
    report = json.loads(out.read_text())
    # The CSV carries the run's own figures too, not only the two summaries.
    rows = (tmp_path / 'eval.csv').read_text().splitlines()
    assert ',run,frames,17' in rows
    recall = next(r for r in rows if r.startswith(',run,detection_recall,'))
    assert float(recall.rsplit(',', 1)[1]) == pytest.approx(report['detection']['recall'],
                                                            abs=1e-4)
    assert report['frames'] == 17
    for key in ('baseline', 'refined'):
        assert set(report[key]) >= {'mean_mm', 'per_joint_mm', 'all_fingers_mm',
                                    'all_fingertips_mm', 'stretched_fingertips_mm'}
    assert set(report['detection']) >= {'precision', 'recall', 'per_finger'}


def test_train_voting_command_writes_a_loadable_model(tmp_path):
    from ihpe_ros.cli import main
    from ihpe_ros.voting import VotingForest

    code = main(['train', 'voting', '--format', 'synthetic', '--subjects', '0-1',
                 '--frames-per-gesture', '1', '--trees', '2', '--max-depth', '6',
                 '--candidates', '40', '--max-features', '20', '--out', str(tmp_path)])
    assert code == 0
    model = VotingForest.load(tmp_path)
    assert model.n_trees == 2 and model.n_training_frames_ == 34
    assert model.manifest_['training_data']['subjects'] == ['0', '1']


def test_detected_tip_errors_split_by_outcome(tiny_models_dir, test_frames):
    result = run_experiment(test_frames[:6], HandTracker(tiny_models_dir))
    split = result.report()['detected_stretched_tips']
    found = result.hand_found
    truth, detected = result.gt_stretched[found], result.detected[found]
    assert split['true_positive']['count'] == int((truth & detected).sum())
    assert split['missed']['count'] == int((truth & ~detected).sum())
    assert split['false_positive'] == int((~truth & detected).sum())
