# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Wiring of the rclpy tracker node against the stand-in in test/fake_rclpy.

Verified here: parameters (names, defaults, descriptors, ranges, read_only), topic names
(relative), QoS choice, callback -> publish with rosbags' real message classes, newest-frame-wins
through the guard condition, exception containment, main()'s Jazzy lifecycle, and the one-line
error without rclpy. NOT verified: real rclpy/DDS behaviour, executor threading, remapping.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

FAKE = Path(__file__).resolve().parent / 'fake_rclpy'
sys.path.insert(0, str(FAKE))

import rclpy  # noqa: E402
from ihpe_test_doubles import BlobTracker, disk, image, info  # noqa: E402
from rcl_interfaces import msg as rcl_msg  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import ReliabilityPolicy  # noqa: E402

from ihpe_ros.ros import tracker_node  # noqa: E402
from ihpe_ros.ros.messages import RosbagsFactory  # noqa: E402

F = RosbagsFactory()
ROOT = Path(__file__).resolve().parents[1]

if not getattr(rclpy, 'STATE', None):
    pytest.skip('a real rclpy shadows the stand-in', allow_module_level=True)


def make(**overrides):
    params = [Parameter(k, value=v) for k, v in overrides.items()]
    return tracker_node.TrackerNode(tracker=BlobTracker(), factory=F, parameter_overrides=params)


def test_fake_rcl_interfaces_match_jazzy_fields():
    for name in ('ParameterDescriptor', 'FloatingPointRange', 'IntegerRange',
                 'SetParametersResult'):
        fields = [n for n, _ in F.typestore.fielddefs[f'rcl_interfaces/msg/{name}'][1]]
        assert list(getattr(rcl_msg, name).__dataclass_fields__) == fields


def test_parameters_declared_with_descriptors_and_yaml_defaults():
    from ruamel.yaml import YAML  # rosbags' YAML library

    node = make()
    assert set(node.parameters) == set(tracker_node.PARAMETERS)
    for name, d in node.descriptors.items():
        assert d.description
        default = tracker_node.PARAMETERS[name][0]
        if isinstance(default, (int, float)) and not isinstance(default, bool):
            assert d.floating_point_range or d.integer_range, name
    assert node.descriptors['model_dir'].read_only
    yaml_params = YAML(typ='safe').load((ROOT / 'config' / 'tracker.yaml').read_text())
    from_file = yaml_params['/**/hand_tracker']['ros__parameters']
    assert from_file == {k: v[0] for k, v in tracker_node.PARAMETERS.items()}
    # Of the same types too (5 == 5.0, but rclpy refuses an integer for a double parameter).
    assert {k: type(v) for k, v in from_file.items()} == {
        k: type(v[0]) for k, v in tracker_node.PARAMETERS.items()}
    # As a params file gives them: every value as an override, and the node starts.
    node = make(**from_file)
    assert {k: p.value for k, p in node.parameters.items()} == from_file


def test_an_override_of_the_wrong_type_is_refused_as_rclpy_does():
    with pytest.raises(rclpy.node.InvalidParameterTypeException, match='log_throttle'):
        make(log_throttle=5)
    with pytest.raises(rclpy.node.InvalidParameterTypeException, match='queue_depth'):
        make(queue_depth=2.0)


def test_topics_and_qos():
    node = make()
    subs = {s.topic: s for s in node.subscriptions_}
    pubs = {p.topic: p for p in node.publishers_}
    assert set(subs) == {'camera/depth/image_rect_raw', 'camera/depth/camera_info'}
    assert set(pubs) == {'hand/joints', 'hand/fingertips', 'hand/skeleton', 'hand/debug_image',
                         '/diagnostics'}
    assert subs['camera/depth/image_rect_raw'].qos.reliability == ReliabilityPolicy.BEST_EFFORT
    assert subs['camera/depth/image_rect_raw'].qos.depth == 1
    assert node.image_sub.callback_group is not node.work.callback_group
    reliable = make(reliable_qos=True)
    assert reliable.image_sub.qos.reliability == ReliabilityPolicy.RELIABLE
    assert node.diag_timer.timer_period_sec == 1.0


def test_callback_to_publish_newest_frame_wins():
    node = make()
    pubs = {p.topic: p for p in node.publishers_}
    node.info_sub.callback(info())
    for k in range(3):
        node.image_sub.callback(image(disk(), sec=10 + k))
    assert node.work.triggered == 3
    node.work.callback()
    node.work.callback()  # nothing pending: publishes nothing
    assert len(pubs['hand/joints'].published) == 1
    assert pubs['hand/joints'].published[0].header.stamp.sec == 12
    assert len(pubs['hand/fingertips'].published[0].markers) == 5
    assert pubs['hand/debug_image'].published == []
    node.diag_timer.callback()
    diag = pubs['/diagnostics'].published[0]
    values = {kv.key: kv.value for kv in diag.status[0].values}
    assert values['frames_dropped'] == '2' and values['frames_processed'] == '1'
    assert diag.status[0].hardware_id == 'cam_depth'


def test_bad_frames_logged_once_per_reason_and_counted():
    node = make()
    node.info_sub.callback(info())
    for _ in range(5):
        node.image_sub.callback(image(disk(), encoding='rgb8'))
        node.work.callback()
    node.image_sub.callback(image(disk(), height=0))
    node.work.callback()
    node.image_sub.callback(object())  # not even an Image
    node.work.callback()
    warnings = [t for level, t in node.get_logger().records if level == 'warning']
    assert len(warnings) == 3
    assert node.core.stats.rejected == {'encoding': 5, 'empty': 1, 'header': 1}


def test_a_depth_window_the_wrong_way_round_fails_at_start():
    with pytest.raises(ValueError, match='min_depth_m .* must be below max_depth_m'):
        make(min_depth_m=2.0, max_depth_m=0.5)


def test_parameter_changes_apply():
    node = make()
    res = node.set_parameters([Parameter('publish_debug_image', value=True)])
    assert res[0].successful and node.core.config.publish_debug_image
    assert not node.set_parameters([Parameter('smoothing_beta', value=-1.0)])[0].successful
    assert not node.set_parameters([Parameter('model_dir', value='/x')])[0].successful
    node.info_sub.callback(info())
    node.image_sub.callback(image(disk()))
    node.work.callback()
    debug = [p for p in node.publishers_ if p.topic == 'hand/debug_image'][0]
    assert debug.published[0].encoding == 'bgr8'


def test_main_lifecycle(monkeypatch):
    made = []

    class Node(tracker_node.TrackerNode):
        def __init__(self):
            super().__init__(tracker=BlobTracker(), factory=F)
            made.append(self)

    monkeypatch.setattr(tracker_node, 'TrackerNode', Node)
    rclpy.STATE['spin_raises'] = KeyboardInterrupt()
    try:
        assert tracker_node.main([]) == 0
    finally:
        rclpy.STATE['spin_raises'] = None
    assert made[0].destroyed and not rclpy.ok()


@pytest.mark.parametrize('module, name', [('tracker_node', 'tracker'),
                                          ('gestures_node', 'gestures')])
def test_main_without_rclpy_prints_one_line(module, name):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    code = f'from ihpe_ros.ros.{module} import main; main()'
    proc = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          env=env, cwd=ROOT, timeout=60)
    assert proc.returncode == 1
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f'ihpe_ros {name}: rclpy is not importable')
    assert 'source /opt/ros/jazzy/setup.bash' in lines[0]


def test_package_init_does_not_import_rclpy():
    proc = subprocess.run(
        [sys.executable, '-c', 'import sys, ihpe_ros.ros, ihpe_ros.ros.node_core, '
         'ihpe_ros.replay, ihpe_ros.ros.gestures; print("rclpy" in sys.modules)'],
        capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert proc.stdout.strip() == 'False', proc.stderr


def test_launch_file_parses():
    source = (ROOT / 'launch' / 'tracker.launch.py').read_text()
    compile(source, 'tracker.launch.py', 'exec')
    assert 'import rclpy' not in source
    for arg in ('camera_namespace', 'depth_topic', 'info_topic', 'config'):
        assert f"'{arg}'" in source
    np.testing.assert_equal('remappings' in source, True)


def test_cascade_starts_parameter_reaches_the_tracker_settings():
    from ihpe_ros.cascade import MAX_STARTS

    node = make(cascade_starts=5)
    assert node.core.config.cascade_starts == 5
    (bounds,) = node.descriptors['cascade_starts'].integer_range
    assert (bounds.from_value, bounds.to_value) == (1, MAX_STARTS)
    assert node.descriptors['cascade_starts'].read_only


def test_readme_parameter_table_matches_the_node():
    text = (ROOT / 'README.md').read_text(encoding='utf-8')
    table = text[text.index('| parameter | default | range | set at run time | meaning |'):]
    rows = [line.split(' | ') for line in table.split('\n\n')[0].splitlines()[2:]]
    documented = {}
    for cells in rows:
        names = [n.strip('`| ') for n in cells[0].split(',')]
        for name in names:
            documented[name] = cells[3] == 'no (read-only)'
    assert documented == {name: spec[3] for name, spec in tracker_node.PARAMETERS.items()}


@pytest.mark.parametrize('namespace, name', [(None, '/hand_tracker: hand tracker'),
                                             ('/left', '/left/hand_tracker: hand tracker')])
def test_diagnostics_are_named_after_the_node(namespace, name):
    # diagnostic_updater's '<node>: <task>': two namespaced trackers stay apart.
    kwargs = {} if namespace is None else {'namespace': namespace}
    node = tracker_node.TrackerNode(tracker=BlobTracker(), factory=F, **kwargs)
    assert node.core.diagnostics(0).status[0].name == name


def test_a_depth_unit_parameter_scales_integer_depth_before_tracking():
    # The node tracks an SR305's 1/8-mm 16UC1 depth as millimetres with depth_unit_mm 0.125.
    seen = []

    class Recording(BlobTracker):
        def track_mm(self, depth_mm, intrinsics):
            seen.append(float(np.max(depth_mm)))
            return super().track_mm(depth_mm, intrinsics)

    from rclpy.parameter import Parameter

    node = tracker_node.TrackerNode(tracker=Recording(), factory=F,
                                    parameter_overrides=[Parameter('depth_unit_mm', value=0.125)])
    assert node.core.config.depth_unit_mm == 0.125
    node.info_sub.callback(info())
    node.image_sub.callback(image(disk() * 8))
    node.work.callback()
    assert seen and seen[0] == pytest.approx(float(np.max(disk())))

