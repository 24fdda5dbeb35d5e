# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Synthetic depth hands with exact ground truth (issue 3): kinematic hand, poses, renderer,
sensor model, scenes, motion scripts and rosbag2 export."""

from ihpe_ros.camera import MSRA_INTRINSICS
from ihpe_ros.synth.bag_export import write_sequence_bag
from ihpe_ros.synth.engine import (
    CAMERA_CHOICES,
    REALSENSE,
    generate_camera_mix,
    generate_frames,
    random_realsense_intrinsics,
    render_frame,
    sample_pose,
)
from ihpe_ros.synth.hand import HandPose, HandShape, subject_shape
from ihpe_ros.synth.poses import GESTURES, stretched_from_angles
from ihpe_ros.synth.sensor import SensorModel

__all__ = [
    'CAMERA_CHOICES',
    'GESTURES',
    'HandPose',
    'HandShape',
    'MSRA_INTRINSICS',
    'REALSENSE',
    'SensorModel',
    'generate_camera_mix',
    'generate_frames',
    'random_realsense_intrinsics',
    'render_frame',
    'sample_pose',
    'stretched_from_angles',
    'subject_shape',
    'write_sequence_bag',
]
