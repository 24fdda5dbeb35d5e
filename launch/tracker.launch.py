# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Launch the hand tracker (and optionally the gestures node) on a depth camera.

    ros2 launch ihpe_ros tracker.launch.py camera_namespace:=/camera/camera \\
        depth_topic:=depth/image_rect_raw info_topic:=depth/camera_info

Defaults fit ``ros2 launch realsense2_camera rs_launch.py`` (topics
``/camera/camera/depth/image_rect_raw`` and ``/camera/camera/depth/camera_info``).
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node


def generate_launch_description():
    default_config = os.path.join(get_package_share_directory('ihpe_ros'), 'config',
                                  'tracker.yaml')
    camera_ns = LaunchConfiguration('camera_namespace')
    args = [
        DeclareLaunchArgument('camera_namespace', default_value='/camera/camera',
                              description='Namespace of the camera driver topics'),
        DeclareLaunchArgument('depth_topic', default_value='depth/image_rect_raw',
                              description='Depth image topic, relative to camera_namespace'),
        DeclareLaunchArgument('info_topic', default_value='depth/camera_info',
                              description='CameraInfo topic, relative to camera_namespace'),
        DeclareLaunchArgument('config', default_value=default_config,
                              description='Parameter file (see config/tracker.yaml)'),
        DeclareLaunchArgument('namespace', default_value='',
                              description='Namespace of the tracker outputs (hand/...)'),
        DeclareLaunchArgument('gestures', default_value='false',
                              description='Also start the gestures node'),
    ]
    tracker = Node(
        package='ihpe_ros', executable='tracker', name='hand_tracker',
        namespace=LaunchConfiguration('namespace'), output='screen',
        parameters=[LaunchConfiguration('config')],
        remappings=[
            ('camera/depth/image_rect_raw',
             PathJoinSubstitution([camera_ns, LaunchConfiguration('depth_topic')])),
            ('camera/depth/camera_info',
             PathJoinSubstitution([camera_ns, LaunchConfiguration('info_topic')])),
        ])
    gestures = Node(
        package='ihpe_ros', executable='gestures', name='hand_gestures',
        namespace=LaunchConfiguration('namespace'), output='screen',
        parameters=[LaunchConfiguration('config')],
        condition=IfCondition(LaunchConfiguration('gestures')))
    return LaunchDescription(args + [tracker, gestures])
