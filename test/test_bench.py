# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""The benchmark runs end to end on a few frames and reports sane figures (no timing limits)."""

from __future__ import annotations

import argparse
import json
import math

import numpy as np
import pytest

from ihpe_ros.bench import STAGES, format_report, run_bench, sklearn_forests, summarise, to_json
from ihpe_ros.forest import CompactForest, train_forest

HEADLINE = ('fps_320x240', 'fps_640x480', 'p99_ms_320x240', 'p99_ms_640x480', 'sklearn_speedup',
            'replay_fps', 'peak_rss_mb', 'model_load_s', 'peer_stretched_tip_mm',
            'tracker_stretched_tip_mm')


@pytest.fixture(scope='module')
def report(tiny_models_dir):
    return run_bench(tiny_models_dir, frames=3, seed=1, replay_seconds=0.2)


def test_report_has_the_headline_keys_with_sane_values(report):
    for key in HEADLINE:
        assert key in report, key
        assert isinstance(report[key], float) and math.isfinite(report[key]), (key, report[key])
    for key in ('fps_320x240', 'fps_640x480', 'sklearn_speedup', 'replay_fps', 'model_load_s'):
        assert report[key] > 0, key
    assert 10 < report['peak_rss_mb'] < 100_000
    assert report['model_bytes'] > 0
    assert report['p99_ms_320x240'] >= report['median_ms_320x240'] > 0


def test_every_stage_is_timed_at_both_resolutions(report):
    for res in ('320x240', '640x480'):
        stages = report['resolutions'][res]['stages']
        assert set(stages) == set(STAGES)
        for name in ('decode', 'segmentation', 'encode', 'track_total', 'end_to_end'):
            s = stages[name]
            assert s['n'] == 3, (res, name)
            assert 0 <= s['median_ms'] <= s['p90_ms'] <= s['p99_ms'], (res, name, s)
        assert stages['end_to_end']['median_ms'] >= stages['decode']['median_ms']
        # Each frame's best of the 3 passes is at most its first-pass time, so every percentile
        # of the best times is at most the first pass's.
        best = report['resolutions'][res]['best_of']
        first = stages['end_to_end']
        assert best['repeats'] == 3 and best['n'] == 3
        assert 0 < best['median_ms'] <= first['median_ms'] + 1e-9
        assert best['median_ms'] <= best['p99_ms'] <= first['p99_ms'] + 1e-9
        assert report[f'p99_ms_{res}_best_of'] == best['p99_ms']
        assert report[f'fps_{res}_best_of'] == pytest.approx(1000.0 / best['median_ms'])


def test_sklearn_copies_agree_and_replay_saw_every_frame(report):
    assert report['sklearn']['max_abs_diff'] < 1e-3
    assert report['replay']['frames'] == 6          # 0.2 s at 30 frames/s
    # Frames per second after the setup, and over the whole call: the first is the higher one.
    assert 0 < report['replay']['setup_s'] < report['replay']['wall_s']
    assert report['replay_fps'] > report['replay_fps_wall'] > 0
    assert report['peer']['tips'] > 0


def test_json_and_table_render(report, tmp_path):
    data = json.loads(to_json(report))
    assert set(HEADLINE) <= set(data)
    text = format_report(report)
    for stage in STAGES:
        assert stage in text
    assert 'scikit-learn' in text and 'convex-hull' in text
    assert 'peak RSS (node-like replay process)' in text
    # Without a replay the memory figure is the bench process's, and the table says so; a
    # failed replay's reason is printed as text.
    no_replay = {k: v for k, v in report.items() if k != 'replay'}
    assert 'peak RSS (no replay run: this bench process)' in format_report(no_replay)
    failed = dict(report, replay={'error': 'boom', 'fps': float('nan'),
                                  'peak_rss_mb': float('nan')})
    assert 'replay failed: boom' in format_report(failed)


def test_sklearn_rebuild_matches_the_compact_forest():
    rng = np.random.default_rng(0)
    X = rng.normal(size=(400, 12)).astype(np.float32)
    y = np.column_stack([X[:, 0] * 3 + X[:, 1], np.sin(X[:, 2])])
    compact, _ = CompactForest.from_sklearn(train_forest(X, y, n_trees=3, max_depth=6,
                                                         max_features=6))
    stacked = CompactForest.stack([compact, compact])
    models = sklearn_forests(stacked)
    assert len(models) == 2
    Xs = rng.normal(size=(50, stacked.n_features)).astype(np.float32)
    ours = stacked.predict(Xs)
    theirs = np.concatenate([m.predict(Xs[:, cols]) for m, cols in models], axis=1)
    np.testing.assert_allclose(ours, theirs, atol=1e-5)


def test_summarise_percentiles_and_empty():
    s = summarise(np.arange(1, 101, dtype=float))
    assert s['n'] == 100 and s['median_ms'] == pytest.approx(50.5)
    assert s['p90_ms'] < s['p99_ms'] <= 100
    assert math.isnan(summarise([])['median_ms'])


def test_command_writes_json(tiny_models_dir, tmp_path, capsys):
    from ihpe_ros.commands import bench

    parser = argparse.ArgumentParser()
    bench.add_arguments(parser)
    out = tmp_path / 'bench.json'
    args = parser.parse_args(['--frames', '1', '--models', str(tiny_models_dir), '--json',
                              str(out), '--replay-seconds', '0', '--no-sklearn'])
    assert bench.run(args) == 0
    assert 'end_to_end' in capsys.readouterr().out
    data = json.loads(out.read_text())
    assert set(HEADLINE) <= set(data)
    assert data['sklearn_speedup'] is None and data['fps_320x240'] > 0


@pytest.mark.parametrize('flag', ['--frames', '--threads', '--repeats'])
def test_command_rejects_bad_counts_before_any_work(flag, capsys):
    from ihpe_ros.commands import bench

    parser = argparse.ArgumentParser()
    bench.add_arguments(parser)
    with pytest.raises(SystemExit):
        parser.parse_args([flag, '0'])
    assert 'expected an integer >= 1' in capsys.readouterr().err


def test_command_times_the_tracker_with_more_cascade_starts(tiny_models_dir, tmp_path):
    from ihpe_ros.commands import bench
    from ihpe_ros.errors import IhpeError

    parser = argparse.ArgumentParser()
    bench.add_arguments(parser)
    out = tmp_path / 'bench.json'
    args = parser.parse_args(['--frames', '1', '--models', str(tiny_models_dir), '--json',
                              str(out), '--replay-seconds', '0.2', '--no-sklearn',
                              '--repeats', '1', '--cascade-starts', '3'])
    assert bench.run(args) == 0
    data = json.loads(out.read_text())
    assert data['cascade_starts'] == 3
    # The replay child tracked every frame with the same setting.
    assert data['replay']['frames'] > 0 and data['replay']['first_tracker_error'] is None
    assert data['replay']['cascade_starts'] == 3
    with pytest.raises(IhpeError, match='--cascade-starts'):
        bench.run(parser.parse_args(['--cascade-starts', '0']))


def test_a_failed_replay_reports_the_last_line_of_its_error(tmp_path):
    from ihpe_ros.bench import bench_replay

    # A missing model folder: the child exits with a traceback; its last line is the reason.
    result = bench_replay(tmp_path / 'no_models', seed=1, seconds=0.1, workdir=tmp_path)
    assert result['error'].startswith('ihpe_ros.errors.ModelFileError: model folder')
    assert math.isnan(result['fps']) and math.isnan(result['peak_rss_mb'])


def test_headline_times_pool_every_pass_and_say_how_many(report):
    # The p99 of 150 frames rests on two of them; the headline pools the three passes.
    for res in ('320x240', '640x480'):
        pooled = report['resolutions'][res]['all_passes']
        assert pooled['repeats'] == 3 and pooled['n'] == 9 == report[f'samples_{res}']
        assert report[f'p99_ms_{res}'] == pooled['p99_ms']
        assert report[f'fps_{res}'] == pytest.approx(1000.0 / pooled['median_ms'])
        first = report['resolutions'][res]['stages']['end_to_end']
        assert report[f'p99_ms_{res}_first_pass'] == first['p99_ms']
        # The pooled times hold the first pass's and the best passes' alike.
        best = report['resolutions'][res]['best_of']
        assert best['median_ms'] <= pooled['p99_ms'] + 1e-9


def test_model_load_is_a_fresh_process_and_the_peer_pays_its_segmentation(report):
    # The node loads its models once, in a new process: the headline is the replay child's.
    assert report['model_load_s'] == report['replay']['model_load_s']
    assert report['model_load_warm_s'] > 0 and report['model_load_first_s'] > 0
    # The peer's speed on its own includes making its mask.
    peer = report['peer']
    assert peer['peer_ms']['median_ms'] > peer['peer_hull_ms']['median_ms'] > 0
    assert 'with its segmentation' in format_report(report)


def test_the_replay_child_runs_on_the_threads_it_is_given(tmp_path, tiny_models_dir,
                                                          monkeypatch):
    # OpenCV ignores OMP_NUM_THREADS: the child must pin it itself.
    import subprocess

    from ihpe_ros import bench

    seen = {}
    real_run = subprocess.run

    def spy(cmd, **kwargs):
        seen['cmd'] = cmd
        return real_run(cmd, **kwargs)

    monkeypatch.setattr(bench.subprocess, 'run', spy)
    out = bench.bench_replay(tiny_models_dir, 1, 0.2, tmp_path, threads=1)
    assert out['frames'] == 6
    script = seen['cmd'][2]
    assert 'limit_threads(int(sys.argv[5]))' in script and seen['cmd'][-1] == '1'
