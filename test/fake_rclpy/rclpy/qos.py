# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Stand-in for rclpy.qos: the policy enums and profiles the nodes use."""

import enum


class ReliabilityPolicy(enum.IntEnum):
    SYSTEM_DEFAULT = 0
    RELIABLE = 1
    BEST_EFFORT = 2


class HistoryPolicy(enum.IntEnum):
    SYSTEM_DEFAULT = 0
    KEEP_LAST = 1
    KEEP_ALL = 2


class DurabilityPolicy(enum.IntEnum):
    SYSTEM_DEFAULT = 0
    TRANSIENT_LOCAL = 1
    VOLATILE = 2


class QoSProfile:
    def __init__(self, *, depth=None, history=HistoryPolicy.KEEP_LAST,
                 reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE,
                 **kwargs):
        if depth is None and history == HistoryPolicy.KEEP_LAST:
            raise ValueError('QoSProfile with KEEP_LAST needs a depth')
        self.depth = depth
        self.history = history
        self.reliability = reliability
        self.durability = durability

    def __repr__(self):
        return (f'QoSProfile(depth={self.depth}, reliability={self.reliability.name}, '
                f'history={self.history.name})')


qos_profile_sensor_data = QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT)
qos_profile_system_default = QoSProfile(depth=10)
