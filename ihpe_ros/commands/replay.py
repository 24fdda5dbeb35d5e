# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""``ihpe-ros replay BAG --output OUT_BAG``: the tracker node's logic on a rosbag2, without ROS."""

from __future__ import annotations

import argparse
import sys

HELP = 'replay a rosbag2 through the hand tracker and write its output topics to a new bag'


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('bag', metavar='BAG', help='input rosbag2 (folder, .mcap or .db3)')
    parser.add_argument('--output', '-o', metavar='OUT_BAG', required=True,
                        help='output bag folder (must not exist yet)')
    parser.add_argument('--gestures', action='store_true',
                        help='also detect click/zoom and write /gestures/click, /gestures/zoom')
    parser.add_argument('--depth-topic', metavar='T',
                        help='depth sensor_msgs/Image topic (default: found by type)')
    parser.add_argument('--info-topic', metavar='T',
                        help='sensor_msgs/CameraInfo topic (default: found by type)')
    parser.add_argument('--overlay', metavar='DIR',
                        help='write overlay PNGs (and overlay.mp4 where OpenCV can) to DIR')
    parser.add_argument('--storage', choices=('mcap', 'sqlite3'), default='mcap',
                        help='storage of the output bag (default: mcap)')
    parser.add_argument('--models', '--model-dir', dest='model_dir', metavar='DIR', default='',
                        help='tracker model folder (default: the shipped models)')
    parser.add_argument('--debug-image', action='store_true',
                        help='also write /hand/debug_image (bgr8 overlay) to the output bag')
    parser.add_argument('--smoothing', action='store_true',
                        help='smooth the joints with a One Euro filter')
    parser.add_argument('--params-file', metavar='YAML', default=None,
                        help="the nodes' ROS 2 parameter file (e.g. config/tracker.yaml): its "
                             'hand_tracker and hand_gestures settings, as a live node would '
                             'run (the options above override it)')
    parser.add_argument('--no-progress', action='store_true', help='no progress bar')


def _configs(args: argparse.Namespace) -> tuple:
    """``(NodeConfig, GestureConfig, diagnostics period s)`` of ``--params-file`` (defaults
    without one) with the command's options over it."""
    from dataclasses import replace

    from ihpe_ros.errors import IhpeError
    from ihpe_ros.ros.gestures import GestureConfig
    from ihpe_ros.ros.node_core import NodeConfig
    from ihpe_ros.ros.tracker_node import PARAMETERS

    tracker: dict = {}
    gestures: dict = {}
    if args.params_file:
        from ihpe_ros.ros.gestures_node import GESTURE_PARAMETERS
        from ihpe_ros.ros.params_file import node_parameters, read_params_file

        data = read_params_file(args.params_file)
        tracker = node_parameters(data, 'hand_tracker', PARAMETERS, args.params_file)
        gestures = node_parameters(data, 'hand_gestures', GESTURE_PARAMETERS, args.params_file)
        declared = {**PARAMETERS, **GESTURE_PARAMETERS}
        changed = {name: value for name, value in {**tracker, **gestures}.items()
                   if value != declared[name][0]}
        print(f'{args.params_file}: {len(tracker)} hand_tracker and {len(gestures)} '
              f'hand_gestures parameters; not the defaults: '
              + (', '.join(f'{k}={v!r}' for k, v in changed.items()) or 'none'))
    try:
        config = NodeConfig.from_parameters(tracker)
        gesture_config = GestureConfig(**gestures)
    except (TypeError, ValueError) as err:
        raise IhpeError(f'{args.params_file}: {err}') from err
    config = replace(config, publish_debug_image=args.debug_image or config.publish_debug_image,
                     smoothing=args.smoothing or config.smoothing,
                     model_dir=args.model_dir or config.model_dir)
    period_s = tracker.get('diagnostics_period', PARAMETERS['diagnostics_period'][0])
    return config, gesture_config, float(period_s)


def run(args: argparse.Namespace) -> int:
    from ihpe_ros.replay import replay_bag

    config, gesture_config, period_s = _configs(args)
    summary = replay_bag(args.bag, args.output, gestures=args.gestures,
                         depth_topic=args.depth_topic, info_topic=args.info_topic,
                         overlay_dir=args.overlay, storage=args.storage,
                         progress=not args.no_progress, config=config,
                         gesture_config=gesture_config, diagnostics_period_s=period_s)
    print(summary.text())
    if summary.interrupted:
        print('ihpe-ros replay: interrupted; the output bag holds the frames replayed so far',
              file=sys.stderr)
        return 130
    return 0
