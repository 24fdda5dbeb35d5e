# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Stand-in for rclpy.parameter.Parameter (name + value only)."""


class Parameter:
    def __init__(self, name, type_=None, value=None):
        self.name = name
        self.type_ = type_
        self.value = value

    def __repr__(self):
        return f'Parameter({self.name!r}, value={self.value!r})'
