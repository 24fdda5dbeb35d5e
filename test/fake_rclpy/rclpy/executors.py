# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Stand-in for rclpy.executors."""


class ExternalShutdownException(Exception):
    pass


class SingleThreadedExecutor:
    def __init__(self, *, context=None):
        self.nodes = []

    def add_node(self, node):
        self.nodes.append(node)
        return True

    def spin(self):
        import rclpy
        for node in self.nodes:
            rclpy.spin(node)

    def shutdown(self, timeout_sec=None):
        return True


class MultiThreadedExecutor(SingleThreadedExecutor):
    def __init__(self, num_threads=None, *, context=None):
        super().__init__(context=context)
        self.num_threads = num_threads
