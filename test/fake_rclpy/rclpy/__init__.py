# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Test stand-in for rclpy (see test/fake_rclpy/README.md). Records calls; no middleware."""

STATE = {'init_args': None, 'initialised': False, 'spun': [], 'shutdown': 0,
         'spin_raises': None}


def init(*, args=None, context=None, domain_id=None, signal_handler_options=None):
    STATE['init_args'] = args
    STATE['initialised'] = True


def ok(*, context=None):
    return STATE['initialised']


def spin(node, executor=None):
    STATE['spun'].append(node)
    if STATE['spin_raises'] is not None:
        raise STATE['spin_raises']


def shutdown(*, context=None, uninstall_handlers=None):
    if not STATE['initialised']:
        raise RuntimeError('rclpy.shutdown() called twice')
    STATE['initialised'] = False
    STATE['shutdown'] += 1


def try_shutdown(*, context=None, uninstall_handlers=None):
    if STATE['initialised']:
        shutdown()
