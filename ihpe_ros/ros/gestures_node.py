# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""``ros2 run ihpe_ros gestures``: click and zoom events from ``hand/fingertips`` (rclpy, Jazzy).

The example for users writing their own downstream node: subscribe to ``hand/fingertips``, decode
it with :func:`ihpe_ros.ros.gestures.decode_fingertips`, keep the logic in a pure class
(:class:`~ihpe_ros.ros.gestures.GestureDetector`), publish stamped standard messages
(``gestures/click`` PointStamped, ``gestures/zoom`` Vector3Stamped).
"""

from __future__ import annotations

import sys
from typing import Any

try:
    import rclpy
    from rcl_interfaces.msg import (
        FloatingPointRange,
        IntegerRange,
        ParameterDescriptor,
        SetParametersResult,
    )
    from rclpy.executors import ExternalShutdownException
    from rclpy.node import Node
    from rclpy.qos import QoSProfile
except ImportError as _err:
    rclpy = None
    _IMPORT_ERROR: ImportError | None = _err
    Node = object
else:
    _IMPORT_ERROR = None

from ihpe_ros.ros.gestures import (
    GESTURE_TOPICS,
    GestureConfig,
    GestureDetector,
    decode_fingertips,
    event_message,
)

__all__ = ['GESTURE_PARAMETERS', 'GesturesNode', 'main']

#: name -> (default, description, (lo, hi)).
GESTURE_PARAMETERS: dict[str, tuple[Any, str, tuple]] = {
    'press_mm': (25.0, 'Thumb-index distance below which a pinch presses, mm', (5.0, 200.0)),
    'release_mm': (45.0, 'Thumb-index distance above which a pinch releases, mm', (5.0, 300.0)),
    'min_hold_frames': (2, 'Frames the pinch must hold before the click', (1, 100)),
    'min_hold_ms': (60.0, 'Time the pinch must hold before the click, ms', (0.0, 5000.0)),
    'zoom_min_frames': (2, 'Frames the two-finger pose must hold before zoom starts', (1, 100)),
    'zoom_min_spread_mm': (60.0, 'Smallest start spread for a zoom, mm', (1.0, 300.0)),
    'zoom_start_mm': (12.0, 'The zoom shows once the spread has moved this far from its start '
                            'spread, mm (0: at once)', (0.0, 200.0)),
    'zoom_follow_mm': (12.0, 'A running zoom goes on with the other pair when its two tips are '
                             'this close to the last tips of the zoom pair, mm (0: never)',
                       (0.0, 100.0)),
    'zoom_grace_frames': (5, 'Frames in a row the zoom pair may go unseen before the zoom ends',
                          (0, 100)),
    'zoom_median_frames': (3, 'The zoom reports the median spread of the pair over this many '
                              'last frames (1: no filter)', (1, 30)),
    'lost_grace_frames': (2, 'Frames in a row without the hand (or its thumb and index tips) '
                             'that a held pinch and a zoom survive', (0, 30)),
    'max_gap_ms': (500.0, 'A frame more than this after (or before) the last one starts '
                          'afresh: no pinch or zoom carries over a stall, ms', (10.0, 60000.0)),
}


def _descriptor(name: str) -> Any:
    default, description, (lo, hi) = GESTURE_PARAMETERS[name]
    d = ParameterDescriptor(name=name, description=description)
    if isinstance(default, float):
        # (The message fields take only a float, or an int: an int bound of a float parameter
        # would make rclpy raise at start-up.)
        d.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi),
                                                     step=0.0)]
    else:
        d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
    return d


class GesturesNode(Node):
    """Click/zoom node; ``factory`` is for tests (default: rclpy message classes)."""

    def __init__(self, *, factory: Any = None, **node_kwargs: Any) -> None:
        super().__init__('hand_gestures', **node_kwargs)
        for name, (default, *_rest) in GESTURE_PARAMETERS.items():
            self.declare_parameter(name, default, _descriptor(name))
        if factory is None:
            from ihpe_ros.ros.messages import ImportlibFactory
            factory = ImportlibFactory()
        self.factory = factory
        self.detector = GestureDetector(self._config())
        qos = QoSProfile(depth=5)
        self.fingertips_sub = self.create_subscription(
            factory.cls('visualization_msgs/msg/MarkerArray'), 'hand/fingertips',
            self.fingertips_callback, qos)
        self.pubs = {topic: self.create_publisher(factory.cls(msgtype), topic, qos)
                     for topic, msgtype in GESTURE_TOPICS.items()}
        self.add_on_set_parameters_callback(self.parameters_callback)

    def _config(self, changes: dict | None = None) -> GestureConfig:
        values = {n: self.get_parameter(n).value for n in GESTURE_PARAMETERS}
        values.update(changes or {})
        return GestureConfig(**values)

    def fingertips_callback(self, msg: Any) -> None:
        try:
            for event in self.detector.update(decode_fingertips(msg)):
                topic, out = event_message(self.factory, event)
                self.pubs[topic].publish(out)
        except Exception as err:  # noqa: BLE001 - never let a callback raise
            self.get_logger().warning(f'gesture update failed: {err!r}',
                                      throttle_duration_sec=5.0)

    def parameters_callback(self, params: list) -> Any:
        changes = {p.name: p.value for p in params if p.name in GESTURE_PARAMETERS}
        try:
            config = self._config(changes)
        except (TypeError, ValueError) as err:
            return SetParametersResult(successful=False, reason=str(err))
        self.detector.config = config
        return SetParametersResult(successful=True)


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run ihpe_ros gestures`` (Jazzy style)."""
    if rclpy is None:
        print('ihpe_ros gestures: rclpy is not importable '
              f'({_IMPORT_ERROR}) — source a ROS 2 Jazzy setup '
              '(source /opt/ros/jazzy/setup.bash) and run again', file=sys.stderr)
        sys.exit(1)
    rclpy.init(args=args)
    node = None
    try:
        node = GesturesNode()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception as err:  # noqa: BLE001 - start-up errors (a parameter of the wrong type,
        # out of its range, or two that disagree): one line
        print(f'ihpe_ros gestures: error: {err}', file=sys.stderr)
        return 1
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
