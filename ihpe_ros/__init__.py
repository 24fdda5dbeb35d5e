# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""ihpe_ros: interactive hand pose estimation from depth images (IHPE), for ROS 2."""

__version__ = '0.1.0'
