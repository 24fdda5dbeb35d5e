# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Stand-in for rclpy.node.Node: records entities, enforces descriptor ranges like rclpy does."""

import re
import time

from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult

from rclpy.parameter import Parameter

_TOPIC = re.compile(r'^(~/|/)?[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*$')


class InvalidParameterValueException(Exception):
    pass


class InvalidParameterTypeException(Exception):
    """As rclpy: an override whose type differs from the declared default's."""


class _Entity:
    def __init__(self, kind, msg_type, topic, callback, qos, callback_group):
        if not _TOPIC.match(topic):
            raise ValueError(f'invalid topic name {topic!r}')
        self.kind, self.msg_type, self.topic = kind, msg_type, topic
        self.callback, self.qos, self.callback_group = callback, qos, callback_group
        self.published = []

    def publish(self, msg):
        if not isinstance(msg, self.msg_type):
            raise TypeError(f'{self.topic}: expected {self.msg_type.__name__}, got '
                            f'{type(msg).__name__}')
        self.published.append(msg)


class _Timer:
    def __init__(self, period, callback, callback_group):
        if period <= 0:
            raise ValueError('timer period must be positive')
        self.timer_period_sec, self.callback = period, callback
        self.callback_group = callback_group
        self.cancelled = False

    def cancel(self):
        self.cancelled = True


class _GuardCondition:
    def __init__(self, callback, callback_group):
        self.callback, self.callback_group = callback, callback_group
        self.triggered = 0

    def trigger(self):
        self.triggered += 1


class _Logger:
    def __init__(self):
        self.records = []

    def _log(self, level, msg, kwargs):
        allowed = {'throttle_duration_sec', 'throttle_time_source_type', 'once', 'skip_first'}
        if set(kwargs) - allowed:
            raise TypeError(f'unexpected logging arguments {sorted(set(kwargs) - allowed)}')
        self.records.append((level, str(msg)))
        return True

    def debug(self, msg, **kwargs):
        return self._log('debug', msg, kwargs)

    def info(self, msg, **kwargs):
        return self._log('info', msg, kwargs)

    def warning(self, msg, **kwargs):
        return self._log('warning', msg, kwargs)

    def error(self, msg, **kwargs):
        return self._log('error', msg, kwargs)

    def fatal(self, msg, **kwargs):
        return self._log('fatal', msg, kwargs)


class _Time:
    def __init__(self, nanoseconds):
        self.nanoseconds = nanoseconds


class _Clock:
    def __init__(self):
        self.fixed_ns = None

    def now(self):
        return _Time(self.fixed_ns if self.fixed_ns is not None else time.time_ns())


class Node:
    def __init__(self, node_name, *, context=None, cli_args=None, namespace=None,
                 use_global_arguments=True, enable_rosout=True, start_parameter_services=True,
                 parameter_overrides=None, allow_undeclared_parameters=False,
                 automatically_declare_parameters_from_overrides=False,
                 enable_logger_service=False):
        self._name = node_name
        self._namespace = namespace or '/'
        self._overrides = {p.name: p.value for p in (parameter_overrides or [])}
        self.parameters = {}
        self.descriptors = {}
        self.subscriptions_ = []
        self.publishers_ = []
        self.timers_ = []
        self.guards_ = []
        self._on_set = []
        self._logger = _Logger()
        self._clock = _Clock()
        self.destroyed = False

    # parameters
    def _check(self, name, value):
        d = self.descriptors[name]
        if d.floating_point_range:
            r = d.floating_point_range[0]
            if not r.from_value <= value <= r.to_value:
                raise InvalidParameterValueException(f'{name}={value!r} out of range')
        if d.integer_range:
            r = d.integer_range[0]
            if not r.from_value <= value <= r.to_value:
                raise InvalidParameterValueException(f'{name}={value!r} out of range')
        current = self.parameters.get(name)
        if current is not None and type(current.value) is not type(value):
            raise InvalidParameterValueException(f'{name}: type changed')

    def declare_parameter(self, name, value=None, descriptor=None, ignore_override=False):
        if name in self.parameters:
            raise RuntimeError(f'parameter {name!r} declared twice')
        if descriptor is not None and not isinstance(descriptor, ParameterDescriptor):
            raise TypeError('descriptor must be a ParameterDescriptor')
        self.descriptors[name] = descriptor or ParameterDescriptor()
        if name in self._overrides and not ignore_override:
            override = self._overrides[name]
            # rclpy takes the parameter's type from the default: an override of another type
            # (5 for a double, 1.0 for an integer) stops the node at start-up.
            if value is not None and type(override) is not type(value):
                raise InvalidParameterTypeException(
                    f'{name}: override {override!r} is not of the type of the default {value!r}')
            value = override
        self._check(name, value)
        self.parameters[name] = Parameter(name, value=value)
        return self.parameters[name]

    def get_parameter(self, name):
        return self.parameters[name]

    def add_on_set_parameters_callback(self, callback):
        self._on_set.insert(0, callback)

    def set_parameters(self, parameter_list):
        results = []
        for param in parameter_list:
            if self.descriptors[param.name].read_only:
                results.append(SetParametersResult(successful=False, reason='read-only'))
                continue
            try:
                self._check(param.name, param.value)
            except InvalidParameterValueException as err:
                results.append(SetParametersResult(successful=False, reason=str(err)))
                continue
            result = SetParametersResult(successful=True)
            for callback in self._on_set:
                result = callback([param])
                if not result.successful:
                    break
            if result.successful:
                self.parameters[param.name] = param
            results.append(result)
        return results

    # entities
    def create_subscription(self, msg_type, topic, callback, qos_profile, *, callback_group=None,
                            event_callbacks=None, qos_overriding_options=None, raw=False):
        sub = _Entity('subscription', msg_type, topic, callback, qos_profile, callback_group)
        self.subscriptions_.append(sub)
        return sub

    def create_publisher(self, msg_type, topic, qos_profile, *, callback_group=None,
                         event_callbacks=None, qos_overriding_options=None,
                         publisher_class=None):
        pub = _Entity('publisher', msg_type, topic, None, qos_profile, callback_group)
        self.publishers_.append(pub)
        return pub

    def create_timer(self, timer_period_sec, callback, callback_group=None, clock=None,
                     autostart=True):
        timer = _Timer(timer_period_sec, callback, callback_group)
        self.timers_.append(timer)
        return timer

    def create_guard_condition(self, callback, callback_group=None):
        guard = _GuardCondition(callback, callback_group)
        self.guards_.append(guard)
        return guard

    def get_logger(self):
        return self._logger

    def get_clock(self):
        return self._clock

    def get_name(self):
        return self._name

    def get_namespace(self):
        return self._namespace

    def destroy_node(self):
        self.destroyed = True
