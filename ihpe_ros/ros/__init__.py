# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""ROS-facing code of ihpe_ros.

Only the two ``*_node`` modules import rclpy; everything else here (message <-> numpy conversion,
message building, the node logic, smoothing and gestures) works on plain field names shared by
rclpy's generated messages and rosbags' message classes, so replay and tests run without ROS 2.

=====================  ===========================================================  =========
module                 what it does                                                 rclpy?
=====================  ===========================================================  =========
``image_codec``        ``sensor_msgs/Image`` and ``CameraInfo`` <-> numpy             no
``messages``           output messages from a ``TrackResult`` via a message factory   no
``node_core``          newest-frame-wins, camera_info cache, counters, diagnostics    no
``smoothing``          One Euro filter over the joints                                no
``gestures``           click / zoom detection from ``hand/fingertips``                no
``tracker_node``       the ``tracker`` executable                                      yes
``gestures_node``      the ``gestures`` executable                                     yes
=====================  ===========================================================  =========
"""
