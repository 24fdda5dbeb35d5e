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
    parser.add_argument('--no-progress', action='store_true', help='no progress bar')


def run(args: argparse.Namespace) -> int:
    from ihpe_ros.replay import replay_bag
    from ihpe_ros.ros.node_core import NodeConfig

    config = NodeConfig(publish_debug_image=args.debug_image, smoothing=args.smoothing,
                           model_dir=args.model_dir)
    summary = replay_bag(args.bag, args.output, gestures=args.gestures,
                         depth_topic=args.depth_topic, info_topic=args.info_topic,
                         overlay_dir=args.overlay, storage=args.storage,
                         progress=not args.no_progress, config=config)
    print(summary.text())
    if summary.interrupted:
        print('ihpe-ros replay: interrupted; the output bag holds the frames replayed so far',
              file=sys.stderr)
        return 130
    return 0
