# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""The paper's metrics, checked by hand-made cases and against published results."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
import pytest

from ihpe_ros.commands import convert, evaluate
from ihpe_ros.datasets import results
from ihpe_ros.errors import IhpeError
from ihpe_ros.evaluation import format_table, joint_errors, summarize, write_report
from ihpe_ros.joints import FINGER_JOINTS, FINGERTIPS, ICVL16, MSRA21, NYU14

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / 'shared' / 'real'
PUBLISHED = SHARED / 'published_results'
SAMPLES = REPO / 'msg_samples' / 'sample_predictions'
needs_published = pytest.mark.skipif(
    not PUBLISHED.is_dir(), reason=f'{PUBLISHED} (shared real data) is absent')


def _offset_case():
    """Two frames; prediction = GT shifted along x by a known error per joint and frame."""
    gt = np.zeros((2, 21, 3))
    gt[..., 2] = 400
    shift = np.zeros((2, 21))
    shift[0] = np.arange(21)           # frame 0: joint j off by j mm
    shift[1] = 2 * np.arange(21)       # frame 1: joint j off by 2j mm
    pred = gt.copy()
    pred[..., 0] += shift
    return gt, pred, shift


def test_joint_errors_are_euclidean_and_nan_safe():
    gt = np.zeros((1, 2, 3))
    pred = np.array([[[3.0, 4.0, 0.0], [np.nan, 0, 0]]])
    errors = joint_errors(gt, pred)
    assert errors[0, 0] == 5.0 and math.isnan(errors[0, 1])
    with pytest.raises(ValueError, match='shape'):
        joint_errors(gt, pred[:, :1])


def test_summary_follows_the_papers_definitions():
    gt, pred, shift = _offset_case()
    s = summarize(gt, pred, MSRA21)
    assert s['frames'] == 2
    assert s['mean_mm'] == pytest.approx(shift.mean())
    np.testing.assert_allclose(s['per_joint_mm'], shift.mean(axis=0))
    per_finger = [shift[:, f].mean() for f in FINGER_JOINTS]
    np.testing.assert_allclose(s['per_finger_mm'], per_finger)
    np.testing.assert_allclose(s['per_fingertip_mm'], shift[:, FINGERTIPS].mean(axis=0))
    # "all fingers": the mean of the five fingers' errors; the wrist (joint 0) is in no finger
    assert s['all_fingers_mm'] == pytest.approx(np.mean(per_finger))
    assert s['all_fingers_mm'] == pytest.approx(shift[:, 1:].mean())
    assert s['all_fingertips_mm'] == pytest.approx(shift[:, FINGERTIPS].mean())
    assert 'stretched_fingers_mm' not in s


def test_stretched_metrics_use_only_frames_where_the_finger_is_stretched():
    gt, pred, shift = _offset_case()
    flags = np.zeros((2, 5), bool)
    flags[0, 0] = True   # index stretched in frame 0 only
    flags[:, 4] = True   # thumb stretched in both frames
    s = summarize(gt, pred, MSRA21, flags)
    index = shift[0, FINGER_JOINTS[0]].mean()
    thumb = shift[:, FINGER_JOINTS[4]].mean()
    assert s['stretched_frames'] == [1, 0, 0, 0, 2]
    assert s['stretched_per_finger_mm'][0] == pytest.approx(index)
    assert math.isnan(s['stretched_per_finger_mm'][1])
    assert s['stretched_fingers_mm'] == pytest.approx((index + thumb) / 2)
    tips = (shift[0, FINGERTIPS[0]] + shift[:, FINGERTIPS[4]].mean()) / 2
    assert s['stretched_fingertips_mm'] == pytest.approx(tips)


def test_threshold_curve_counts_the_worst_joint():
    gt, pred, _ = _offset_case()     # worst errors: 20 mm (frame 0) and 40 mm (frame 1)
    curve = summarize(gt, pred, MSRA21)['threshold_curve']
    assert curve['thresholds_mm'][0] == 0 and curve['thresholds_mm'][-1] == 80
    assert len(curve['fraction']) == 81
    assert curve['fraction'][19] == 0.0 and curve['fraction'][20] == 0.5
    assert curve['fraction'][39] == 0.5 and curve['fraction'][40] == 1.0


def test_joints_the_predictions_layout_lacks_are_not_scored():
    gt, pred, shift = _offset_case()
    pred[:, 0] = np.nan               # no wrist in the prediction's layout
    lacks_wrist = np.ones(21, bool)
    lacks_wrist[0] = False
    s = summarize(gt, pred, MSRA21, scored=lacks_wrist)
    assert s['per_joint_mm'][0] != s['per_joint_mm'][0]  # NaN
    assert s['mean_mm'] == pytest.approx(shift[:, 1:].mean())
    assert s['threshold_curve']['fraction'][40] == 1.0
    assert s['unscored_joints'] == [MSRA21.joint_names[0]] and s['missing_predictions'] == 0


def test_missing_predictions_are_counted_and_fail_the_curve():
    # Leaving the hard joints (or frames) out must not improve a score: a NaN where the ground
    # truth has a joint is a missing prediction, not a joint to skip.
    gt, pred, shift = _offset_case()  # worst errors: 20 mm (frame 0) and 40 mm (frame 1)
    full = summarize(gt, pred, MSRA21)
    pred[1, FINGERTIPS] = np.nan      # frame 1 without its tips
    s = summarize(gt, pred, MSRA21)
    assert s['missing_predictions'] == 5 and s['frames_with_missing'] == 1
    assert s['unscored_joints'] == []
    # The means are over the joints given (and say how many were not) ...
    kept = np.ones_like(shift, bool)
    kept[1, FINGERTIPS] = False
    assert s['mean_mm'] == pytest.approx(shift[kept].mean())
    # ... and the frame with missing joints fails every threshold.
    assert full['threshold_curve']['fraction'][40] == 1.0
    assert s['threshold_curve']['fraction'][80] == 0.5
    assert s['threshold_curve']['fraction'][20] == 0.5
    # A prediction with no joint at all in a frame: that frame fails too.
    pred[0] = np.nan
    assert summarize(gt, pred, MSRA21)['threshold_curve']['fraction'][80] == 0.0


def test_scorable_joints_follow_the_layout_conversion():
    from ihpe_ros.evaluation import scorable_joints
    from ihpe_ros.joints import ICVL16

    assert scorable_joints(MSRA21, MSRA21).all()
    into_icvl = scorable_joints(MSRA21, ICVL16)
    assert into_icvl.shape == (16,) and 0 < into_icvl.sum() < 16


def test_write_report_json_has_no_nan_and_csv_rows(tmp_path):
    gt, pred, _ = _offset_case()
    pred[:, 0] = np.nan
    s = summarize(gt, pred, MSRA21, np.ones((2, 5), bool))
    write_report({'baseline': s, 'refined': s}, tmp_path / 'r.json', tmp_path / 'r.csv')
    data = json.loads((tmp_path / 'r.json').read_text())
    assert data['refined']['per_joint_mm'][0] is None
    rows = (tmp_path / 'r.csv').read_text().splitlines()
    assert rows[0] == 'method,section,item,value'
    assert any(r.startswith('refined,overall,stretched_fingertips_mm,') for r in rows)
    assert 'stretched' in format_table({'baseline': s})


# ----------------------------------------------------------------------------- published results

@needs_published
@pytest.mark.parametrize('method, mean_mm, tips_mm', [
    ('CVPR18_ICVL_V2V_PoseNet', 6.28, 6.887),
    ('CVPR14_LRF_Results', 12.58, 17.459),
])
def test_published_icvl_errors_reproduce(method, mean_mm, tips_mm):
    gt, layout, _ = results.load_joints_file(
        PUBLISHED / 'groundtruth' / 'icvl' / 'icvl_test_groundtruth_label.txt', 'icvl')
    pred, _, _ = results.load_joints_file(PUBLISHED / 'results' / 'icvl' / f'{method}.txt',
                                          'icvl')
    s = summarize(gt, pred, layout)
    assert layout is ICVL16 and s['frames'] == 1596
    assert s['mean_mm'] == pytest.approx(mean_mm, abs=0.01)
    assert s['all_fingertips_mm'] == pytest.approx(tips_mm, abs=0.001)


@needs_published
@pytest.mark.parametrize('method, mean_mm, tips_mm', [
    ('CVPR18_NYU_V2V_PoseNet', 8.419, 10.043),
    ('ICCVW17_NYU_DeepPrior++', 12.238, 16.066),
])
def test_published_nyu_errors_reproduce(method, mean_mm, tips_mm):
    gt, layout, _ = results.load_joints_file(
        PUBLISHED / 'groundtruth' / 'nyu' / 'nyu_test_groundtruth_label.txt', 'nyu')
    pred, _, _ = results.load_joints_file(PUBLISHED / 'results' / 'nyu' / f'{method}.txt',
                                          'nyu')
    s = summarize(gt, pred, layout)
    assert layout is NYU14 and s['frames'] == 8252
    assert s['mean_mm'] == pytest.approx(mean_mm, abs=0.001)
    assert s['all_fingertips_mm'] == pytest.approx(tips_mm, abs=0.001)
    # the published evaluation's y-up frame (fy = -587.07) gives the same 3D errors
    gt_uvd = results.read_uvd_labels(
        PUBLISHED / 'groundtruth' / 'nyu' / 'nyu_test_groundtruth_label.txt', 14)
    pred_uvd = results.read_uvd_labels(PUBLISHED / 'results' / 'nyu' / f'{method}.txt', 14)

    def y_up(uvd):
        z = uvd[..., 2]
        return np.stack([(uvd[..., 0] - 320) * z / 588.03, (uvd[..., 1] - 240) * z / -587.07, z],
                        axis=-1)

    assert np.nanmean(joint_errors(y_up(gt_uvd), y_up(pred_uvd))) == pytest.approx(s['mean_mm'])
    np.testing.assert_allclose(y_up(gt_uvd)[..., 1], -gt[..., 1])


# ----------------------------------------------------------------------------- command line

def _parse(module, argv):
    parser = argparse.ArgumentParser()
    module.add_arguments(parser)
    return parser.parse_args(argv)


def test_evaluate_cli_on_the_shipped_sample_writes_json_csv_plots(tmp_path, capsys):
    pytest.importorskip('matplotlib')
    args = _parse(evaluate, [
        '--format', 'icvl', '--gt', str(SAMPLES / 'icvl_gt.txt'),
        '--pred', str(SAMPLES / 'icvl_v2v_posenet.txt'), '--json', str(tmp_path / 'e.json'),
        '--csv', str(tmp_path / 'e.csv'), '--plots', str(tmp_path / 'plots')])
    assert evaluate.run(args) == 0
    data = json.loads((tmp_path / 'e.json').read_text())
    for key in ('frames', 'mean_mm', 'per_joint_mm', 'per_finger_mm', 'per_fingertip_mm',
                'all_fingers_mm', 'all_fingertips_mm', 'threshold_curve'):
        assert key in data
    assert data['frames'] == 100 and len(data['per_joint_mm']) == 16
    assert data['mean_mm'] == pytest.approx(7.56, abs=0.01)
    assert {p.name for p in (tmp_path / 'plots').iterdir()} == {
        'per_joint.png', 'threshold_curve.png', 'per_finger.png'}
    assert 'all fingertips' in capsys.readouterr().out


def test_evaluate_cli_with_stretched_labels_and_two_methods(tmp_path):
    pytest.importorskip('matplotlib')
    rng = np.random.default_rng(0)
    gt = rng.uniform(-50, 50, (5, 21, 3)) + [0, 0, 400]
    results.write_result_file(tmp_path / 'gt.csv', gt, MSRA21,
                              stretched=rng.random((5, 5)) < 0.6)
    results.write_result_file(tmp_path / 'a.csv', gt + 3.0, MSRA21)
    results.write_result_file(tmp_path / 'b.csv', gt + 1.0, MSRA21)
    args = _parse(evaluate, ['--format', 'msra', '--gt', str(tmp_path / 'gt.csv'),
                             '--pred', str(tmp_path / 'a.csv'), '--name', 'baseline',
                             '--pred', str(tmp_path / 'b.csv'), '--name', 'refined',
                             '--json', str(tmp_path / 'e.json'), '--plots', str(tmp_path / 'p')])
    assert evaluate.run(args) == 0
    assert (tmp_path / 'p' / 'per_finger_stretched.png').stat().st_size > 1000
    data = json.loads((tmp_path / 'e.json').read_text())
    assert data['baseline']['mean_mm'] == pytest.approx(3 * math.sqrt(3), rel=1e-5)
    assert data['refined']['stretched_fingertips_mm'] == pytest.approx(math.sqrt(3), rel=1e-5)


def test_evaluate_cli_errors(tmp_path):
    args = _parse(evaluate, ['--format', 'icvl', '--gt', str(SAMPLES / 'icvl_gt.txt')])
    with pytest.raises(IhpeError, match='--pred'):
        evaluate.run(args)
    results.write_uvd_labels(tmp_path / 'short.txt', np.ones((3, 16, 3)))
    args = _parse(evaluate, ['--format', 'icvl', '--gt', str(SAMPLES / 'icvl_gt.txt'),
                             '--pred', str(tmp_path / 'short.txt')])
    with pytest.raises(IhpeError, match='3 frames'):
        evaluate.run(args)
    args = _parse(evaluate, ['--format', 'msra', '--data', str(tmp_path)])
    with pytest.raises(IhpeError, match='no subject folders'):
        evaluate.run(args)


def test_convert_uvd_to_result_and_back(tmp_path):
    args = _parse(convert, [str(SAMPLES / 'icvl_v2v_posenet.txt'), str(tmp_path / 'v2v.csv'),
                            '--format', 'icvl'])
    assert convert.run(args) == 0
    args = _parse(convert, [str(tmp_path / 'v2v.csv'), str(tmp_path / 'v2v.txt'),
                            '--format', 'icvl', '--to', 'uvd'])
    assert convert.run(args) == 0
    original = results.read_uvd_labels(SAMPLES / 'icvl_v2v_posenet.txt', 16)
    np.testing.assert_allclose(results.read_uvd_labels(tmp_path / 'v2v.txt', 16), original,
                               atol=1e-3)
    args = _parse(convert, [str(tmp_path / 'v2v.csv'), str(tmp_path / 'x.txt'),
                            '--format', 'icvl', '--to', 'msra-joints'])
    with pytest.raises(IhpeError, match='missing'):
        convert.run(args)


# ------------------------------------------------------------------ evaluate: bad input, honestly
def _gt_and_noisy(tmp_path, names=None):
    rng = np.random.default_rng(3)
    gt = rng.uniform(-80, 80, (6, 21, 3))
    gt[..., 2] += 500
    pred = gt + rng.normal(0, 10, gt.shape)
    results.write_result_file(tmp_path / 'gt.csv', gt, MSRA21, names=names)
    return gt, pred


def _evaluate_json(tmp_path, *argv):
    from ihpe_ros.cli import main

    out = tmp_path / 'out.json'
    out.unlink(missing_ok=True)
    assert main(['evaluate', '--format', 'msra', '--gt', str(tmp_path / 'gt.csv'), *argv,
                 '--json', str(out)]) == 0
    return json.loads(out.read_text())


def test_predictions_left_out_never_score_better(tmp_path, capsys):
    gt, pred = _gt_and_noisy(tmp_path)
    worse = pred.copy()
    worse[:, FINGERTIPS] += 80.0                       # bad tips ...
    dropped = pred.copy()
    dropped[:, FINGERTIPS] = np.nan                    # ... or no tips at all
    for name, joints in (('good', pred), ('worse', worse), ('dropped', dropped)):
        results.write_result_file(tmp_path / f'{name}.csv', joints, MSRA21)
    good = _evaluate_json(tmp_path, '--pred', str(tmp_path / 'good.csv'))
    gone = _evaluate_json(tmp_path, '--pred', str(tmp_path / 'dropped.csv'))
    assert gone['missing_predictions'] == 6 * 5 and gone['frames_with_missing'] == 6
    assert 'joint estimates missing' in capsys.readouterr().out
    # Every frame lacks its tips: none is within any threshold (it was 76 % against 59 %).
    assert max(gone['threshold_curve']['fraction']) == 0.0
    assert max(good['threshold_curve']['fraction']) > 0.5
    both = _evaluate_json(tmp_path, '--pred', str(tmp_path / 'good.csv'),
                          '--pred', str(tmp_path / 'dropped.csv'))
    assert both['dropped']['unscored_joints'] == []


def test_a_prediction_file_with_inf_is_refused_and_writes_nothing(tmp_path):
    from ihpe_ros.cli import main

    gt, pred = _gt_and_noisy(tmp_path)
    results.write_result_file(tmp_path / 'inf.csv', pred, MSRA21)
    text = (tmp_path / 'inf.csv').read_text().splitlines()
    fields = text[-1].split(',')
    fields[5] = 'inf'
    text[-1] = ','.join(fields)
    (tmp_path / 'inf.csv').write_text('\n'.join(text) + '\n')
    out = tmp_path / 'out.json'
    assert main(['evaluate', '--format', 'msra', '--gt', str(tmp_path / 'gt.csv'), '--pred',
                 str(tmp_path / 'inf.csv'), '--json', str(out)]) != 0
    assert not out.exists()
    with pytest.raises(results.DatasetFormatError, match=r'inf\.csv:\d+: a coordinate is inf'):
        results.read_result_file(tmp_path / 'inf.csv')
    labels = tmp_path / 'huge.txt'
    results.write_uvd_labels(labels, np.full((1, 16, 3), 100.0), names=['a.png'])
    labels.write_text(labels.read_text().replace('100.000000', '1e200', 1))
    with pytest.raises(results.DatasetFormatError, match=r'huge\.txt:1: .*within float32'):
        results.read_uvd_labels(labels, 16)


def test_predictions_are_paired_with_the_ground_truth_by_frame_name(tmp_path):
    names = [f'f{i:03d}' for i in range(6)]
    gt, pred = _gt_and_noisy(tmp_path, names)
    order = [3, 0, 5, 1, 4, 2]
    results.write_result_file(tmp_path / 'same.csv', pred, MSRA21, names=names)
    results.write_result_file(tmp_path / 'shuffled.csv', pred[order], MSRA21,
                              names=[names[i] for i in order])
    same = _evaluate_json(tmp_path, '--pred', str(tmp_path / 'same.csv'))
    shuffled = _evaluate_json(tmp_path, '--pred', str(tmp_path / 'shuffled.csv'))
    assert shuffled['mean_mm'] == pytest.approx(same['mean_mm'])
    results.write_result_file(tmp_path / 'other.csv', pred, MSRA21,
                              names=names[:5] + ['elsewhere'])
    with pytest.raises(IhpeError, match="name different frames.*'f005'"):
        evaluate.run(_parse(evaluate, ['--format', 'msra', '--gt', str(tmp_path / 'gt.csv'),
                                       '--pred', str(tmp_path / 'other.csv')]))


@pytest.mark.parametrize('extra, message', [
    (['--csv', 'GT'], r'--csv .* would overwrite'),
    (['--json', 'OUT', '--csv', 'OUT'], r'--csv .* would overwrite the --json output'),
    (['--models', 'M'], '--models not used with --gt'),
    (['--subjects', '8'], '--subjects not used with --gt'),
])
def test_evaluate_refuses_outputs_over_inputs_and_options_it_would_ignore(tmp_path, extra,
                                                                            message):
    gt, pred = _gt_and_noisy(tmp_path)
    results.write_result_file(tmp_path / 'p.csv', pred, MSRA21)
    before = (tmp_path / 'gt.csv').read_bytes()
    paths = {'GT': str(tmp_path / 'gt.csv'), 'OUT': str(tmp_path / 'o.json'), 'M': 'models'}
    argv = ['--format', 'msra', '--gt', str(tmp_path / 'gt.csv'), '--pred',
            str(tmp_path / 'p.csv')] + [paths.get(a, a) for a in extra]
    with pytest.raises(IhpeError, match=message):
        evaluate.run(_parse(evaluate, argv))
    assert (tmp_path / 'gt.csv').read_bytes() == before and not (tmp_path / 'o.json').exists()


@pytest.mark.parametrize('argv, message', [
    (['--data', 'D', '--format', 'msra', '--pred', 'p.csv'], '--pred not used with --data'),
    (['--data', 'D', '--format', 'msra', '--labels', 'l.txt'], '--labels not used with --data'),
    (['--data', 'D', '--format', 'icvl', '--subjects', '3'], '--subjects not used with --data'),
    (['--data', 'D', '--format', 'msra', '--stretched', 's.txt'], '--stretched not used'),
    (['--synthetic', '--fx', '200'], '--fx not used with --synthetic'),
    (['--synthetic', '--format', 'icvl'], 'renders MSRA-layout frames'),
    (['--synthetic', '--subjects', 'x'], 'the synthetic subjects are 0 to 8'),
    (['--synthetic', '--subjects', '99'], 'the synthetic subjects are 0 to 8'),
])
def test_evaluate_on_data_refuses_options_it_would_ignore(tmp_path, argv, message):
    argv = [str(tmp_path) if a == 'D' else a for a in argv]
    with pytest.raises(IhpeError, match=message):
        evaluate.run(_parse(evaluate, argv))


def test_synthetic_subjects_are_each_taken_once():
    assert evaluate.synthetic_subjects(['8', 'P8']) == ['8']
    assert evaluate.synthetic_subjects(['0-2', '1']) == ['0', '1', '2']
    assert evaluate.synthetic_subjects(None) == ['8']


def test_an_msra_subject_or_gesture_folder_is_ground_truth_too(tmp_path):
    from ihpe_ros.datasets.msra import MsraWriter
    from ihpe_ros.synth import GESTURES, generate_frames

    with MsraWriter(tmp_path / 'msra') as writer:
        for frame in generate_frames(['8'], 1, 0, gestures=GESTURES[:2]):
            writer.write(frame)
    root, _, _ = results.load_joints_file(tmp_path / 'msra', 'msra')
    subject, _, flags = results.load_joints_file(tmp_path / 'msra' / 'P8', 'msra')
    gesture, _, _ = results.load_joints_file(tmp_path / 'msra' / 'P8' / GESTURES[1], 'msra')
    np.testing.assert_array_equal(subject, root)
    np.testing.assert_array_equal(gesture, root[1:])
    assert flags is not None and flags.shape == (2, 5)


def test_a_figure_this_run_cannot_draw_is_not_left_from_an_earlier_one(tmp_path, capsys):
    from ihpe_ros.cli import main

    gt, pred = _gt_and_noisy(tmp_path)
    flags = np.zeros((6, 5), bool)
    flags[:, 0] = True
    results.write_result_file(tmp_path / 'gt_flags.csv', gt, MSRA21, stretched=flags)
    results.write_result_file(tmp_path / 'p.csv', pred, MSRA21)
    plots = tmp_path / 'plots'
    assert main(['evaluate', '--format', 'msra', '--gt', str(tmp_path / 'gt_flags.csv'),
                 '--pred', str(tmp_path / 'p.csv'), '--plots', str(plots)]) == 0
    assert (plots / 'per_finger_stretched.png').is_file()
    assert main(['evaluate', '--format', 'msra', '--gt', str(tmp_path / 'gt.csv'),
                 '--pred', str(tmp_path / 'p.csv'), '--plots', str(plots)]) == 0
    assert not (plots / 'per_finger_stretched.png').exists()
    assert 'removed' in capsys.readouterr().out
    assert (plots / 'per_joint.png').is_file()


def test_msra_ground_truth_with_stretched_labels_in_some_folders_only_is_refused(tmp_path):
    from ihpe_ros.datasets.msra import STRETCHED_FILE, MsraWriter
    from ihpe_ros.synth import GESTURES, generate_frames

    with MsraWriter(tmp_path / 'msra') as writer:
        for frame in generate_frames(['8'], 1, 0, gestures=GESTURES[:3]):
            writer.write(frame)
    (tmp_path / 'msra' / 'P8' / GESTURES[1] / STRETCHED_FILE).unlink()
    with pytest.raises(results.DatasetFormatError, match=r'stretched\.txt in 2 of 3 gesture'):
        results.load_joints_file(tmp_path / 'msra', 'msra')
    with pytest.raises(results.DatasetFormatError, match=r'stretched\.txt in 2 of 3 gesture'):
        results.load_joints_file(tmp_path / 'msra' / 'P8', 'msra')


def test_convert_keeps_frame_names_and_stretched_flags(tmp_path):
    # Names are how evaluate pairs frames; a convert that drops them pairs by order silently.
    names = [f'seq/{i:04d}.png' for i in range(4)]
    rng = np.random.default_rng(2)
    joints = rng.uniform(-50, 50, (4, 21, 3)) + [0, 0, 500]
    flags = rng.random((4, 5)) < 0.5
    results.write_result_file(tmp_path / 'in.csv', joints, MSRA21, names=names, stretched=flags)
    for to, out in (('result', 'out.csv'), ('uvd', 'out.txt')):
        assert convert.run(_parse(convert, [str(tmp_path / 'in.csv'), str(tmp_path / out),
                                            '--format', 'msra', '--to', to])) == 0
    assert results.read_result_file(tmp_path / 'out.csv')[3] == names
    assert results.read_uvd_labels_with_names(tmp_path / 'out.txt', 21)[0] == names
    (tmp_path / 'm').mkdir()
    joint_txt = str(tmp_path / 'm' / 'joint.txt')
    assert convert.run(_parse(convert, [str(tmp_path / 'in.csv'), joint_txt, '--format', 'msra',
                                        '--to', 'msra-joints'])) == 0
    _, _, back = results.load_joints_file(tmp_path / 'm' / 'joint.txt', 'msra')
    np.testing.assert_array_equal(back, flags)
