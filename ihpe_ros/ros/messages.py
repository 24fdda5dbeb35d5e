# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Output messages built from a :class:`~ihpe_ros.result.TrackResult`, for rclpy and rosbags alike.

A *message factory* hides the one difference between rclpy's generated message classes and
rosbags' dataclasses that matters here: how a message is constructed. rclpy messages have defaults
for every field; rosbags' need every field, uint8 sequences as numpy arrays.
:class:`RosbagsFactory` fills the missing fields from the typestore; :class:`ImportlibFactory`
imports the rclpy message classes (``geometry_msgs.msg.PoseArray`` ...) and needs the ROS 2
Python packages on ``sys.path``.

Topics and their encoding
-------------------------
Every message carries the input image's ``header`` (stamp and ``frame_id``), except
``/diagnostics`` which carries the time it was made.

``hand/joints`` — ``geometry_msgs/PoseArray``: the 21 joints in the canonical MSRA order
(0 wrist; 1-4 index MCP, PIP, DIP, TIP; 5-8 middle; 9-12 ring; 13-16 little; 17-20 thumb), metres,
camera optical frame, identity orientation. **Empty** ``poses`` when no hand was found.

``hand/fingertips`` — ``visualization_msgs/MarkerArray``, always exactly 5 markers, one per finger:

=============  =======================================================================
field          value
=============  =======================================================================
``ns``         ``'fingertips'``
``id``         finger: 0 index, 1 middle, 2 ring, 3 little, 4 thumb (:data:`FINGER_NAMES`)
``type``       ``SPHERE`` (2)
``action``     ``ADD`` (0) when a hand was found; ``DELETE`` (2) when not (RViz removes it)
``text``       ``'<finger>:stretched'``, ``'<finger>:folded'`` or ``'<finger>:none'`` (no hand)
``pose``       position = the fingertip, metres; identity orientation
``scale``      0.025 m when stretched, 0.015 m when folded
``color``      green (0.1, 0.9, 0.2, 1.0) stretched; grey (0.6, 0.6, 0.6, 0.8) folded;
               alpha 0 when no hand
=============  =======================================================================

A subscriber decodes finger identity from ``id`` (or the text before ``':'``) and the state from
``action`` and the text after ``':'``; :func:`ihpe_ros.ros.gestures.decode_fingertips` does this.

``hand/skeleton`` — ``visualization_msgs/MarkerArray`` with two markers, ``ns`` ``'skeleton'``:
id 0 ``LINE_LIST`` of the 20 bones (40 points, a colour per finger), id 1 ``SPHERE_LIST`` of the
21 joints; both ``DELETE`` when no hand.

``hand/debug_image`` — ``sensor_msgs/Image`` ``bgr8``: the depth in grey, the hand mask tinted,
the skeleton drawn (:func:`ihpe_ros.overlay.render_overlay`).
"""

from __future__ import annotations

import array
import importlib
from typing import Any, Protocol

import numpy as np

from ihpe_ros.joints import FINGER_NAMES, FINGERTIPS, NUM_JOINTS
from ihpe_ros.overlay import BONES, FINGER_RGB
from ihpe_ros.result import TrackResult
from ihpe_ros.ros.image_codec import image_fields

__all__ = [
    'FINGERTIP_NS',
    'ImportlibFactory',
    'MessageFactory',
    'RosbagsFactory',
    'Stamp',
    'fingertip_markers',
    'header',
    'joints_pose_array',
    'overlay_image_msg',
    'skeleton_markers',
]

FINGERTIP_NS = 'fingertips'
SKELETON_NS = 'skeleton'
SPHERE, LINE_LIST, SPHERE_LIST = 2, 5, 7
ADD, DELETE = 0, 2
STRETCHED_SCALE_M, FOLDED_SCALE_M = 0.025, 0.015
STRETCHED_RGBA = (0.1, 0.9, 0.2, 1.0)
FOLDED_RGBA = (0.6, 0.6, 0.6, 0.8)


class MessageFactory(Protocol):
    """How message objects are made; see :class:`RosbagsFactory` and :class:`ImportlibFactory`."""

    def cls(self, typename: str) -> type:
        """The message class of ``typename`` (``'pkg/msg/Name'``)."""

    def new(self, typename: str, **fields: Any) -> Any:
        """A message of ``typename`` with ``fields`` set and every other field at its default."""

    def uint8_array(self, data: bytes) -> Any:
        """A value for a ``uint8[]`` field holding ``data``."""

    def byte(self, value: int) -> Any:
        """A value for a ``byte`` field."""


class RosbagsFactory:
    """Builds rosbags message dataclasses (for replay and tests); missing fields get defaults.

    Parameters
    ----------
    typestore : rosbags Typestore, optional
        Default: the ROS 2 Jazzy store.
    """

    def __init__(self, typestore: Any = None) -> None:
        if typestore is None:
            from ihpe_ros.bagio import jazzy_typestore
            typestore = jazzy_typestore()
        self.typestore = typestore

    def cls(self, typename: str) -> type:
        return self.typestore.types[typename]

    def _default(self, desc: tuple) -> Any:
        from rosbags.typesys.store import Nodetype
        kind, rest = desc
        if kind == Nodetype.BASE:
            name = rest[0]
            if name == 'string' or name == 'wstring':
                return ''
            if name == 'bool':
                return False
            if name.startswith('float'):
                return 0.0
            return 0
        if kind == Nodetype.NAME:
            return self.new(rest)
        inner, size = rest
        if inner[0] == Nodetype.BASE and inner[1][0] not in ('string', 'wstring'):
            dtype = _NUMPY_TYPES.get(inner[1][0], np.float64)
            return np.zeros(size if kind == Nodetype.ARRAY else 0, dtype=dtype)
        if kind == Nodetype.ARRAY:
            return [self._default(inner) for _ in range(size)]
        return []

    def new(self, typename: str, **fields: Any) -> Any:
        _, fielddefs = self.typestore.fielddefs[typename]
        values = {}
        for name, desc in fielddefs:
            values[name] = fields.pop(name) if name in fields else self._default(desc)
        if fields:
            raise TypeError(f'{typename} has no fields {sorted(fields)}')
        return self.typestore.types[typename](**values)

    def uint8_array(self, data: bytes) -> np.ndarray:
        return np.frombuffer(bytes(data), dtype=np.uint8)

    def byte(self, value: int) -> int:
        return int(value)


_NUMPY_TYPES = {
    'bool': np.bool_, 'byte': np.uint8, 'char': np.uint8, 'int8': np.int8, 'uint8': np.uint8,
    'int16': np.int16, 'uint16': np.uint16, 'int32': np.int32, 'uint32': np.uint32,
    'int64': np.int64, 'uint64': np.uint64, 'float32': np.float32, 'float64': np.float64,
}


class ImportlibFactory:
    """Builds rclpy (rosidl-generated) messages: ``'geometry_msgs/msg/Pose'`` ->
    ``geometry_msgs.msg.Pose``. Needs a sourced ROS 2 environment; imports nothing from rclpy."""

    def __init__(self) -> None:
        self._classes: dict[str, type] = {}

    def cls(self, typename: str) -> type:
        if typename not in self._classes:
            package, _, name = typename.split('/')
            module = importlib.import_module(f'{package}.msg')
            self._classes[typename] = getattr(module, name)
        return self._classes[typename]

    def new(self, typename: str, **fields: Any) -> Any:
        return self.cls(typename)(**fields)

    def uint8_array(self, data: bytes) -> array.array:
        return array.array('B', bytes(data))

    def byte(self, value: int) -> bytes:
        return bytes([int(value)])


class Stamp:
    """The header of an input message, kept as plain values: ``sec``, ``nanosec``, ``frame_id``."""

    __slots__ = ('sec', 'nanosec', 'frame_id')

    def __init__(self, sec: int, nanosec: int, frame_id: str) -> None:
        self.sec, self.nanosec, self.frame_id = int(sec), int(nanosec), str(frame_id)

    @classmethod
    def of(cls, msg: object) -> Stamp:
        """Read ``msg.header`` (rclpy or rosbags); raises AttributeError if it has none."""
        head = msg.header
        return cls(head.stamp.sec, head.stamp.nanosec, head.frame_id)

    @classmethod
    def from_ns(cls, ns: int, frame_id: str = '') -> Stamp:
        return cls(ns // 1_000_000_000, ns % 1_000_000_000, frame_id)

    @property
    def ns(self) -> int:
        return self.sec * 1_000_000_000 + self.nanosec

    def __eq__(self, other: object) -> bool:
        return (isinstance(other, Stamp)
                and (self.sec, self.nanosec, self.frame_id)
                == (other.sec, other.nanosec, other.frame_id))

    def __repr__(self) -> str:
        return f'Stamp({self.sec}, {self.nanosec}, {self.frame_id!r})'


def header(factory: MessageFactory, stamp: Stamp) -> Any:
    """A ``std_msgs/Header`` with ``stamp``'s time and frame."""
    time = factory.new('builtin_interfaces/msg/Time', sec=stamp.sec, nanosec=stamp.nanosec)
    return factory.new('std_msgs/msg/Header', stamp=time, frame_id=stamp.frame_id)


def _point(factory: MessageFactory, xyz_m: np.ndarray) -> Any:
    return factory.new('geometry_msgs/msg/Point', x=float(xyz_m[0]), y=float(xyz_m[1]),
                       z=float(xyz_m[2]))


def _pose(factory: MessageFactory, xyz_m: np.ndarray) -> Any:
    quat = factory.new('geometry_msgs/msg/Quaternion', x=0.0, y=0.0, z=0.0, w=1.0)
    return factory.new('geometry_msgs/msg/Pose', position=_point(factory, xyz_m),
                       orientation=quat)


def _color(factory: MessageFactory, rgba: tuple) -> Any:
    r, g, b, a = (float(c) for c in rgba)
    return factory.new('std_msgs/msg/ColorRGBA', r=r, g=g, b=b, a=a)


def _vector(factory: MessageFactory, x: float, y: float, z: float) -> Any:
    return factory.new('geometry_msgs/msg/Vector3', x=float(x), y=float(y), z=float(z))


def _joints_m(result: TrackResult) -> np.ndarray:
    return np.asarray(result.joints_mm, dtype=np.float64).reshape(NUM_JOINTS, 3) / 1000.0


def joints_pose_array(factory: MessageFactory, stamp: Stamp, result: TrackResult) -> Any:
    """``hand/joints``: a PoseArray of 21 poses in metres, or empty when no hand."""
    poses = [_pose(factory, p) for p in _joints_m(result)] if result.hand else []
    return factory.new('geometry_msgs/msg/PoseArray', header=header(factory, stamp), poses=poses)


def fingertip_markers(factory: MessageFactory, stamp: Stamp, result: TrackResult) -> Any:
    """``hand/fingertips``: 5 SPHERE markers, encoding as in the module docstring table."""
    joints = _joints_m(result)
    stretched = np.asarray(result.stretched, dtype=bool).reshape(-1)
    markers = []
    for finger, name in enumerate(FINGER_NAMES):
        if result.hand:
            on = bool(stretched[finger])
            state, action = ('stretched' if on else 'folded'), ADD
            size = STRETCHED_SCALE_M if on else FOLDED_SCALE_M
            rgba = STRETCHED_RGBA if on else FOLDED_RGBA
            tip = joints[FINGERTIPS[finger]]
        else:
            state, action, size = 'none', DELETE, FOLDED_SCALE_M
            rgba, tip = FOLDED_RGBA[:3] + (0.0,), np.zeros(3)
        markers.append(factory.new(
            'visualization_msgs/msg/Marker', header=header(factory, stamp), ns=FINGERTIP_NS,
            id=finger, type=SPHERE, action=action, pose=_pose(factory, tip),
            scale=_vector(factory, size, size, size), color=_color(factory, rgba),
            text=f'{name}:{state}'))
    return factory.new('visualization_msgs/msg/MarkerArray', markers=markers)


def skeleton_markers(factory: MessageFactory, stamp: Stamp, result: TrackResult) -> Any:
    """``hand/skeleton``: LINE_LIST of bones (id 0) and SPHERE_LIST of joints (id 1)."""
    joints = _joints_m(result)
    action = ADD if result.hand else DELETE
    if result.hand:
        bone_points = [_point(factory, joints[j]) for pair in BONES for j in pair]
        bone_colors = [_color(factory, FINGER_RGB[k // 4] + (1.0,))
                       for k in range(len(BONES)) for _ in range(2)]
        joint_points = [_point(factory, p) for p in joints]
    else:
        bone_points, bone_colors, joint_points = [], [], []
    bones = factory.new(
        'visualization_msgs/msg/Marker', header=header(factory, stamp), ns=SKELETON_NS, id=0,
        type=LINE_LIST, action=action, pose=_pose(factory, np.zeros(3)),
        scale=_vector(factory, 0.005, 0.0, 0.0), color=_color(factory, (1.0, 1.0, 1.0, 1.0)),
        points=bone_points, colors=bone_colors, text='bones')
    spheres = factory.new(
        'visualization_msgs/msg/Marker', header=header(factory, stamp), ns=SKELETON_NS, id=1,
        type=SPHERE_LIST, action=action, pose=_pose(factory, np.zeros(3)),
        scale=_vector(factory, 0.01, 0.01, 0.01), color=_color(factory, (1.0, 1.0, 1.0, 1.0)),
        points=joint_points, text='joints')
    return factory.new('visualization_msgs/msg/MarkerArray', markers=[bones, spheres])


def overlay_image_msg(factory: MessageFactory, stamp: Stamp, overlay_bgr: np.ndarray) -> Any:
    """``hand/debug_image``: a bgr8 ``sensor_msgs/Image`` of ``overlay_bgr`` (H, W, 3) uint8."""
    fields = image_fields(overlay_bgr, 'bgr8')
    fields['data'] = factory.uint8_array(fields['data'])
    return factory.new('sensor_msgs/msg/Image', header=header(factory, stamp), **fields)
