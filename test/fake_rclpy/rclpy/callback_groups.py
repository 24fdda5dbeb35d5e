# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Stand-in for rclpy.callback_groups."""


class CallbackGroup:
    pass


class MutuallyExclusiveCallbackGroup(CallbackGroup):
    pass


class ReentrantCallbackGroup(CallbackGroup):
    pass
