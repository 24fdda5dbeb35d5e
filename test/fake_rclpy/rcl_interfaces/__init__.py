# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Stand-in for the rcl_interfaces message package (field names as in ROS 2 Jazzy)."""
