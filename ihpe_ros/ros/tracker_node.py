# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""``ros2 run ihpe_ros tracker``: the hand-tracking node (rclpy, ROS 2 Jazzy). Thin by design.

Subscribes (relative names, so namespaces and remaps apply):
  ``camera/depth/image_rect_raw`` (sensor_msgs/Image, 16UC1 mm / 32FC1 m / mono16) and
  ``camera/depth/camera_info`` (sensor_msgs/CameraInfo), sensor-data QoS (best effort, keep last)
  unless ``reliable_qos`` is true.
Publishes ``hand/joints``, ``hand/fingertips``, ``hand/skeleton``, ``hand/debug_image`` (if
``publish_debug_image``) and ``/diagnostics`` (every ``diagnostics_period`` s); see
:mod:`ihpe_ros.ros.messages` for the encodings.

Threading: the image callback only stores the newest message (:meth:`TrackerCore.offer`) and
triggers a guard condition; the guard condition's callback, in its own mutually exclusive callback
group, processes the newest frame. With the :class:`MultiThreadedExecutor` used by :func:`main`,
frames that arrive while one is processed replace each other (counted as dropped), so latency
stays about one processing time. Every callback catches its exceptions; rejections are logged at
most once per ``log_throttle`` seconds per reason (rclpy's ``throttle_duration_sec`` throttles per
call site, which would hide all reasons but the first), with the count of the suppressed ones.
"""

from __future__ import annotations

import sys
import threading
import time
from typing import Any

try:
    import rclpy
    from rcl_interfaces.msg import (
        FloatingPointRange,
        IntegerRange,
        ParameterDescriptor,
        SetParametersResult,
    )
    from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
    from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
    from rclpy.node import Node
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
except ImportError as _err:  # no ROS 2 environment: main() explains, nothing else works
    rclpy = None
    _IMPORT_ERROR: ImportError | None = _err
    Node = object
else:
    _IMPORT_ERROR = None

from ihpe_ros.ros.node_core import NodeConfig, TrackerCore

__all__ = ['DEPTH_TOPIC', 'INFO_TOPIC', 'PARAMETERS', 'TrackerNode', 'main']

DEPTH_TOPIC = 'camera/depth/image_rect_raw'
INFO_TOPIC = 'camera/depth/camera_info'
MISSING_ROS = ('rclpy is not importable ({err}) — source a ROS 2 Jazzy setup '
               '(source /opt/ros/jazzy/setup.bash) and run again')

#: name -> (default, description, range (lo, hi) or None, read_only); config/tracker.yaml
#: mirrors it.
PARAMETERS: dict[str, tuple[Any, str, tuple | None, bool]] = {
    'reliable_qos': (False, 'Subscribe with reliable QoS instead of sensor-data (best effort) QoS',
                     None, True),
    'queue_depth': (1, 'Subscription history depth (keep last)', (1, 100), True),
    'publish_debug_image': (False, 'Publish hand/debug_image (bgr8 overlay of mask and skeleton)',
                            None, False),
    'smoothing': (False, 'Smooth the joints over time with a One Euro filter', None, False),
    'smoothing_min_cutoff': (1.0, 'One Euro minimum cutoff, Hz (lower: smoother, more lag)',
                             (0.01, 30.0), False),
    'smoothing_beta': (0.01, 'One Euro speed coefficient, 1/mm (higher: less lag when fast)',
                       (0.0, 10.0), False),
    'smoothing_d_cutoff': (1.0, 'One Euro derivative cutoff, Hz', (0.01, 30.0), False),
    'diagnostics_period': (1.0, 'Seconds between /diagnostics messages', (0.1, 60.0), True),
    'log_throttle': (5.0, 'Log each rejection reason at most once per this many seconds',
                     (0.0, 3600.0), False),
    'min_depth_m': (0.15, 'Nearest depth where the hand is looked for, m', (0.05, 5.0), True),
    'max_depth_m': (1.2, 'Farthest depth where the hand is looked for, m', (0.1, 10.0), True),
    'refine': (True, 'Refine the stretched-out fingers by neighbour-pixel voting (IHPE); '
               'false gives the cascade baseline only', None, True),
    'verify_fingers': (True, 'Let the learned verifier add stretched-finger candidates the '
                       'detector thresholds reject (false: the thresholds alone)', None, True),
    'learned_naming': (True, 'Name the stretched fingers with the learned namer (false: by '
                       'the nearest baseline fingers, Eq. 3 of the paper)', None, True),
    'cascade_starts': (1, 'Initial palms the baseline cascade starts from, fused by the median; '
                       'more are more accurate and slower (5: 4-9 % less joint error for about '
                       '1.3 ms more per frame at 320x240)', (1, 9), True),
    'vote_radius_mm': (10.0, 'Pixels closer than this to a joint of a stretched finger vote '
                       'for it, mm', (2.0, 50.0), True),
    'max_width': (400, 'Wider depth images are tracked decimated by an integer factor to at '
                  'most this many columns (640x480 -> 320x240); 0: never decimate',
                  (0, 4096), True),
    'min_focal_px': (120.0, 'Decimate no further than this focal length, pixels (424x240 at '
                     'f = 211 px stays whole)', (0.0, 2000.0), True),
    'model_dir': ('', 'Tracker model folder; empty: the models shipped with the package',
                  None, True),
    'depth_unit_mm': (1.0, 'Millimetres per unit of a 16UC1 depth image: 1 (REP 118, RealSense '
                      'D400); 0.125 for an SR300/SR305, 0.25 for an L515', (0.01, 10.0), True),
}


def _descriptor(name: str) -> Any:
    default, description, bounds, read_only = PARAMETERS[name]
    d = ParameterDescriptor(name=name, description=description, read_only=read_only)
    if bounds is not None and isinstance(default, float):
        d.floating_point_range = [FloatingPointRange(from_value=float(bounds[0]),
                                                     to_value=float(bounds[1]), step=0.0)]
    elif bounds is not None:
        d.integer_range = [IntegerRange(from_value=int(bounds[0]), to_value=int(bounds[1]),
                                        step=1)]
    return d


def _rclpy_factory() -> Any:
    """The message factory of rclpy's own message classes (imported only when needed)."""
    from ihpe_ros.ros.messages import ImportlibFactory
    return ImportlibFactory()


class TrackerNode(Node):
    """The tracker node.

    Parameters
    ----------
    tracker : object with ``track_mm(depth_mm, intrinsics) -> TrackResult``, optional
        For tests; default: the HandTracker of the node's parameters.
    factory : MessageFactory, optional
        For tests; default: rclpy's message classes.
    **node_kwargs
        Passed to :class:`rclpy.node.Node` (e.g. ``parameter_overrides``).
    """

    def __init__(self, *, tracker: Any = None, factory: Any = None, **node_kwargs: Any) -> None:
        super().__init__('hand_tracker', **node_kwargs)
        self._declare_parameters()
        self.factory = factory if factory is not None else _rclpy_factory()
        self._last_log: dict[str, float] = {}
        self._suppressed: dict[str, int] = {}
        self._log_lock = threading.Lock()   # (the image and work callbacks may log at once)
        self.core = self._make_core(tracker)
        self.input_qos = self._input_qos()
        self.io_group = MutuallyExclusiveCallbackGroup()
        self.work_group = MutuallyExclusiveCallbackGroup()
        self._subscribe()
        self._make_publishers()
        self._make_worker_and_timer()
        self.add_on_set_parameters_callback(self.parameters_callback)
        self.core.start_window(self.get_clock().now().nanoseconds)
        self._hardware_id = ''
        kind = 'reliable' if self.get_parameter('reliable_qos').value else 'best-effort'
        self.get_logger().info(f'hand tracker ready: {DEPTH_TOPIC} + {INFO_TOPIC}, {kind} QoS')

    # -- set-up steps of __init__, in this order ------------------------------------------
    def _declare_parameters(self) -> None:
        """Declare every parameter of :data:`PARAMETERS` with its default and descriptor."""
        for name, (default, *_rest) in PARAMETERS.items():
            self.declare_parameter(name, default, _descriptor(name))

    def _make_core(self, tracker: Any) -> TrackerCore:
        """The node's :class:`TrackerCore`, its tracker made now: model errors stop start-up."""
        core = TrackerCore(self.factory, tracker=tracker, config=self._config(),
                           log=self._log_rejection,
                           diagnostic_name=f'{self._full_name()}: hand tracker')
        core.ensure_tracker()
        return core

    def _input_qos(self) -> Any:
        """The subscriptions' QoS: keep last ``queue_depth``, reliable or sensor-data reliability.

        Returns
        -------
        rclpy.qos.QoSProfile
        """
        depth = int(self.get_parameter('queue_depth').value)
        if self.get_parameter('reliable_qos').value:
            return QoSProfile(depth=depth, history=HistoryPolicy.KEEP_LAST,
                              reliability=ReliabilityPolicy.RELIABLE)
        return QoSProfile(depth=depth, history=HistoryPolicy.KEEP_LAST,
                          reliability=qos_profile_sensor_data.reliability)

    def _subscribe(self) -> None:
        """Subscribe to the depth images (``image_sub``) and CameraInfo (``info_sub``).

        Both with ``input_qos``, in the io callback group.
        """
        cls = self.factory.cls
        self.image_sub = self.create_subscription(
            cls('sensor_msgs/msg/Image'), DEPTH_TOPIC, self.image_callback, self.input_qos,
            callback_group=self.io_group)
        self.info_sub = self.create_subscription(
            cls('sensor_msgs/msg/CameraInfo'), INFO_TOPIC, self.info_callback, self.input_qos,
            callback_group=self.io_group)

    def _make_publishers(self) -> None:
        """Create the four hand publishers (depth 5) and the ``/diagnostics`` one (depth 10)."""
        cls = self.factory.cls
        out_qos = QoSProfile(depth=5)
        self.joints_pub = self.create_publisher(cls('geometry_msgs/msg/PoseArray'),
                                                'hand/joints', out_qos)
        self.fingertips_pub = self.create_publisher(cls('visualization_msgs/msg/MarkerArray'),
                                                    'hand/fingertips', out_qos)
        self.skeleton_pub = self.create_publisher(cls('visualization_msgs/msg/MarkerArray'),
                                                  'hand/skeleton', out_qos)
        self.debug_pub = self.create_publisher(cls('sensor_msgs/msg/Image'), 'hand/debug_image',
                                               out_qos)
        self.diag_pub = self.create_publisher(cls('diagnostic_msgs/msg/DiagnosticArray'),
                                              '/diagnostics', QoSProfile(depth=10))

    def _make_worker_and_timer(self) -> None:
        """Create the frame worker (``work``) and the diagnostics timer (``diag_timer``).

        ``work`` is the guard condition the image callback triggers, in the work callback group;
        ``diag_timer`` fires every ``diagnostics_period`` s, in the io group.
        """
        self.work = self.create_guard_condition(self.work_callback,
                                                callback_group=self.work_group)
        self.diag_timer = self.create_timer(float(self.get_parameter('diagnostics_period').value),
                                            self.diagnostics_callback,
                                            callback_group=self.io_group)

    def _full_name(self) -> str:
        """The node's name with its namespace, e.g. ``/left/hand_tracker``."""
        return self.get_namespace().rstrip('/') + '/' + self.get_name()

    def _config(self, overrides: dict | None = None) -> NodeConfig:
        values = {name: self.get_parameter(name).value for name in PARAMETERS}
        values.update(overrides or {})
        return NodeConfig.from_parameters(values)

    def _log_rejection(self, reason: str, text: str) -> None:
        """Log a rejection at most once per ``log_throttle`` seconds per reason, with the count
        of those held back since."""
        period = float(self.get_parameter('log_throttle').value)
        with self._log_lock:
            now = time.monotonic()
            if now - self._last_log.get(reason, -1e18) < period:
                self._suppressed[reason] = self._suppressed.get(reason, 0) + 1
                return
            more = self._suppressed.pop(reason, 0)
            self._last_log[reason] = now
        suffix = f' ({more} more "{reason}" since the last report)' if more else ''
        self.get_logger().warning(f'[{reason}] {text}{suffix}')

    # -- callbacks ------------------------------------------------------------------------
    def image_callback(self, msg: Any) -> None:
        try:
            self.core.offer(msg, self.get_clock().now().nanoseconds)
            self.work.trigger()
        except Exception as err:  # noqa: BLE001 - never let a callback raise
            self._log_rejection('callback', f'image callback failed: {err!r}')

    def info_callback(self, msg: Any) -> None:
        self.core.on_camera_info(msg)  # catches everything itself

    def work_callback(self) -> None:
        try:
            out = self.core.process_pending(self.get_clock().now().nanoseconds)
            if out is None:
                return
            self._hardware_id = out.stamp.frame_id
            self.joints_pub.publish(out.joints)
            self.fingertips_pub.publish(out.fingertips)
            self.skeleton_pub.publish(out.skeleton)
            if out.debug_image is not None:
                self.debug_pub.publish(out.debug_image)
        except Exception as err:  # noqa: BLE001
            self._log_rejection('callback', f'processing or publishing failed: {err!r}')

    def diagnostics_callback(self) -> None:
        try:
            self.diag_pub.publish(self.core.diagnostics(self.get_clock().now().nanoseconds,
                                                        self._hardware_id))
        except Exception as err:  # noqa: BLE001
            self._log_rejection('callback', f'diagnostics failed: {err!r}')

    def parameters_callback(self, params: list) -> Any:
        changes = {p.name: p.value for p in params if p.name in PARAMETERS}
        try:
            config = self._config(changes)
            if config.smoothing:
                from ihpe_ros.ros.smoothing import OneEuroFilter
                OneEuroFilter(config.smoothing_min_cutoff, config.smoothing_beta,
                              config.smoothing_d_cutoff)
        except (TypeError, ValueError) as err:
            return SetParametersResult(successful=False, reason=str(err))
        self.core.configure(config)
        return SetParametersResult(successful=True)


def _missing_ros(program: str) -> int:
    print(f'ihpe_ros {program}: ' + MISSING_ROS.format(err=_IMPORT_ERROR), file=sys.stderr)
    return 1


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run ihpe_ros tracker`` (Jazzy style)."""
    if rclpy is None:
        sys.exit(_missing_ros('tracker'))
    rclpy.init(args=args)
    node = executor = None
    try:
        node = TrackerNode()
        executor = MultiThreadedExecutor(num_threads=2)
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception as err:  # noqa: BLE001 - start-up errors (e.g. model files): one line
        print(f'ihpe_ros tracker: error: {err}', file=sys.stderr)
        return 1
    finally:
        if executor is not None:
            executor.shutdown()     # (its threads out of the callbacks before the node goes)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
