# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""``ihpe-ros replay --params-file``: the nodes' parameter file, read as the nodes would."""

from __future__ import annotations

from pathlib import Path

import pytest

from ihpe_ros.errors import IhpeError
from ihpe_ros.ros.gestures_node import GESTURE_PARAMETERS
from ihpe_ros.ros.params_file import node_parameters, read_params_file
from ihpe_ros.ros.tracker_node import PARAMETERS

CONFIG = Path(__file__).resolve().parents[1] / 'config' / 'tracker.yaml'


def _write(tmp_path, text):
    path = tmp_path / 'p.yaml'
    path.write_text(text)
    return path


def test_the_shipped_config_gives_every_default():
    data = read_params_file(CONFIG)
    assert node_parameters(data, 'hand_tracker', PARAMETERS, CONFIG) == {
        k: v[0] for k, v in PARAMETERS.items()}
    assert node_parameters(data, 'hand_gestures', GESTURE_PARAMETERS, CONFIG) == {
        k: v[0] for k, v in GESTURE_PARAMETERS.items()}


def test_sections_match_by_name_in_any_namespace_and_later_ones_win(tmp_path):
    path = _write(tmp_path, '/**:\n  ros__parameters:\n    use_sim_time: true\n'
                            '    press_mm: 30.0\n'
                            '/left/hand_gestures:\n  ros__parameters:\n    press_mm: 20.0\n'
                            'hand_tracker:\n  ros__parameters:\n    cascade_starts: 5\n')
    data = read_params_file(path)
    assert node_parameters(data, 'hand_gestures', GESTURE_PARAMETERS, path) == {'press_mm': 20.0}
    assert node_parameters(data, 'hand_tracker', PARAMETERS, path) == {'cascade_starts': 5}


@pytest.mark.parametrize('text, message', [
    ('hand_gestures:\n  ros__parameters:\n    press_mm: 30\n', 'press_mm must be a float'),
    ('hand_gestures:\n  ros__parameters:\n    pres_mm: 30.0\n', "no parameter 'pres_mm'"),
    ('hand_gestures:\n  ros__parameters:\n    press_mm: 900.0\n', 'outside 5.0..200.0'),
    ('hand_gestures:\n  press_mm: 30.0\n', 'expected a ros__parameters mapping'),
    ('- a\n- b\n', 'expected node names'),
    ('a: [\n', 'not YAML'),
])
def test_a_bad_parameter_file_is_one_clear_error(tmp_path, text, message):
    path = _write(tmp_path, text)
    with pytest.raises(IhpeError, match=message):
        node_parameters(read_params_file(path), 'hand_gestures', GESTURE_PARAMETERS, path)


def test_replay_runs_with_the_files_settings(tmp_path, monkeypatch):
    # The gesture thresholds and the tracker's settings of the file reach the replay; the
    # command's own options go over the file.
    import argparse

    from ihpe_ros.commands import replay as replay_command

    path = _write(tmp_path, '/**/hand_tracker:\n  ros__parameters:\n    smoothing: true\n'
                            '    cascade_starts: 3\n    diagnostics_period: 0.5\n'
                            '/**/hand_gestures:\n  ros__parameters:\n    press_mm: 35.0\n'
                            '    release_mm: 60.0\n')
    parser = argparse.ArgumentParser()
    replay_command.add_arguments(parser)
    args = parser.parse_args(['in', '--output', 'out', '--params-file', str(path),
                              '--debug-image'])
    config, gestures, period = replay_command._configs(args)
    assert (config.smoothing, config.cascade_starts, config.publish_debug_image) == (True, 3, True)
    assert (gestures.press_mm, gestures.release_mm, period) == (35.0, 60.0, 0.5)
    bad = _write(tmp_path, 'hand_gestures:\n  ros__parameters:\n    press_mm: 50.0\n')
    with pytest.raises(IhpeError, match='press_mm < release_mm'):
        replay_command._configs(parser.parse_args(['in', '--output', 'o', '--params-file',
                                                   str(bad)]))


def test_replay_gestures_follow_the_files_thresholds(tmp_path, capsys):
    from ihpe_ros.cli import main
    from ihpe_ros.resources import samples_dir

    zoom = samples_dir() / 'zoom'
    assert main(['replay', str(zoom), '--output', str(tmp_path / 'a'), '--gestures',
                 '--no-progress']) == 0
    assert '0 clicks, 59 zoom messages' in capsys.readouterr().out
    strict = _write(tmp_path, 'hand_gestures:\n  ros__parameters:\n    zoom_start_mm: 200.0\n')
    assert main(['replay', str(zoom), '--output', str(tmp_path / 'b'), '--gestures',
                 '--no-progress', '--params-file', str(strict)]) == 0
    out = capsys.readouterr().out
    assert '0 clicks, 0 zoom messages' in out
    assert 'not the defaults: zoom_start_mm=200.0' in out      # what the file changed, said
