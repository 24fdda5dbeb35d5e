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
#: Lifetime of every marker, s: if the tracker stops publishing (a stalled camera, frames
#: rejected), RViz drops the last hand after this long instead of showing it for ever.
MARKER_LIFETIME_S = 0.5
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
        #: typename -> (class, ((field, constant default or None, default maker or None), ...))
        self._specs: dict[str, tuple[type, tuple]] = {}

    def cls(self, typename: str) -> type:
        return self.typestore.types[typename]

    def _default_maker(self, desc: tuple) -> tuple[Any, Any]:
        """``(constant, None)`` for an immutable default, ``(None, maker)`` for a fresh one."""
        from rosbags.typesys.store import Nodetype
        kind, rest = desc
        if kind == Nodetype.BASE:
            name = rest[0]
            if name == 'string' or name == 'wstring':
                return '', None
            if name == 'bool':
                return False, None
            if name.startswith('float'):
                return 0.0, None
            return 0, None
        if kind == Nodetype.NAME:
            return None, lambda: self.new(rest)
        inner, size = rest
        if inner[0] == Nodetype.BASE and inner[1][0] not in ('string', 'wstring'):
            dtype = _NUMPY_TYPES.get(inner[1][0], np.float64)
            length = size if kind == Nodetype.ARRAY else 0
            return None, lambda: np.zeros(length, dtype=dtype)
        if kind == Nodetype.ARRAY:
            makers = [self._default_maker(inner) for _ in range(size)]
            return None, lambda: [c if m is None else m() for c, m in makers]
        return None, list

    def _default(self, desc: tuple) -> Any:
        constant, maker = self._default_maker(desc)
        return constant if maker is None else maker()

    def _spec(self, typename: str) -> tuple[type, tuple]:
        spec = self._specs.get(typename)
        if spec is None:
            _, fielddefs = self.typestore.fielddefs[typename]
            spec = (self.typestore.types[typename],
                    tuple((name, *self._default_maker(desc)) for name, desc in fielddefs))
            self._specs[typename] = spec
        return spec

    def new(self, typename: str, **fields: Any) -> Any:
        cls, spec = self._spec(typename)
        values = {}
        for name, constant, maker in spec:
            if name in fields:
                values[name] = fields.pop(name)
            else:
                values[name] = constant if maker is None else maker()
        if fields:
            raise TypeError(f'{typename} has no fields {sorted(fields)}')
        return cls(**values)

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
    time = factory.cls('builtin_interfaces/msg/Time')(sec=stamp.sec, nanosec=stamp.nanosec)
    return factory.cls('std_msgs/msg/Header')(stamp=time, frame_id=stamp.frame_id)


# Messages whose every field is set are made by calling their class directly (the same for rclpy
# and rosbags, and much cheaper than ``factory.new``); coordinates come as Python floats.
def _points(factory: MessageFactory, xyz_m: list) -> list:
    point = factory.cls('geometry_msgs/msg/Point')
    return [point(x=x, y=y, z=z) for x, y, z in xyz_m]


def _poses(factory: MessageFactory, xyz_m: list) -> list:
    point = factory.cls('geometry_msgs/msg/Point')
    quat = factory.cls('geometry_msgs/msg/Quaternion')
    pose = factory.cls('geometry_msgs/msg/Pose')
    return [pose(position=point(x=x, y=y, z=z), orientation=quat(x=0.0, y=0.0, z=0.0, w=1.0))
            for x, y, z in xyz_m]


def _colors(factory: MessageFactory, rgba: tuple) -> list:
    color = factory.cls('std_msgs/msg/ColorRGBA')
    return [color(r=r, g=g, b=b, a=a) for r, g, b, a in rgba]


def _vector(factory: MessageFactory, x: float, y: float, z: float) -> Any:
    return factory.cls('geometry_msgs/msg/Vector3')(x=float(x), y=float(y), z=float(z))


def _joints_m(result: TrackResult) -> list:
    """The 21 joints as ``[[x, y, z], ...]`` Python floats, metres."""
    return (np.asarray(result.joints_mm, dtype=np.float64).reshape(NUM_JOINTS, 3)
            / 1000.0).tolist()


_ORIGIN = ((0.0, 0.0, 0.0),)
_WHITE = ((1.0, 1.0, 1.0, 1.0),)
_STRETCHED = tuple(float(c) for c in STRETCHED_RGBA)
_FOLDED = tuple(float(c) for c in FOLDED_RGBA)
_NONE = _FOLDED[:3] + (0.0,)
#: Bone endpoints in LINE_LIST order and their colours (a colour per finger).
_BONE_JOINTS = tuple(int(j) for pair in BONES for j in pair)
_BONE_RGBA = tuple(tuple(float(c) for c in FINGER_RGB[k // 4] + (1.0,))
                   for k in range(len(BONES)) for _ in range(2))


def joints_pose_array(factory: MessageFactory, stamp: Stamp, result: TrackResult) -> Any:
    """``hand/joints``: a PoseArray of 21 poses in metres, or empty when no hand."""
    poses = _poses(factory, _joints_m(result)) if result.hand else []
    return factory.new('geometry_msgs/msg/PoseArray', header=header(factory, stamp), poses=poses)


def fingertip_markers(factory: MessageFactory, stamp: Stamp, result: TrackResult) -> Any:
    """``hand/fingertips``: 5 SPHERE markers, encoding as in the module docstring table."""
    if result.hand:
        joints = _joints_m(result)
        stretched = np.asarray(result.stretched, dtype=bool).reshape(-1).tolist()
    markers = []
    lifetime = _lifetime(factory)
    for finger, name in enumerate(FINGER_NAMES):
        if result.hand:
            on = bool(stretched[finger])
            state, action = ('stretched' if on else 'folded'), ADD
            size = STRETCHED_SCALE_M if on else FOLDED_SCALE_M
            rgba = _STRETCHED if on else _FOLDED
            tip = joints[FINGERTIPS[finger]]
        else:
            state, action, size = 'none', DELETE, FOLDED_SCALE_M
            rgba, tip = _NONE, _ORIGIN[0]
        markers.append(factory.new(
            'visualization_msgs/msg/Marker', header=header(factory, stamp), ns=FINGERTIP_NS,
            id=finger, type=SPHERE, action=action, pose=_poses(factory, (tip,))[0],
            scale=_vector(factory, size, size, size), color=_colors(factory, (rgba,))[0],
            lifetime=lifetime, text=f'{name}:{state}'))
    return factory.new('visualization_msgs/msg/MarkerArray', markers=markers)


def _lifetime(factory: MessageFactory) -> Any:
    """A ``builtin_interfaces/Duration`` of :data:`MARKER_LIFETIME_S`."""
    seconds = int(MARKER_LIFETIME_S)
    return factory.new('builtin_interfaces/msg/Duration', sec=seconds,
                       nanosec=int(round((MARKER_LIFETIME_S - seconds) * 1e9)))


def skeleton_markers(factory: MessageFactory, stamp: Stamp, result: TrackResult) -> Any:
    """``hand/skeleton``: LINE_LIST of bones (id 0) and SPHERE_LIST of joints (id 1)."""
    action = ADD if result.hand else DELETE
    if result.hand:
        joints = _joints_m(result)
        bone_points = _points(factory, [joints[j] for j in _BONE_JOINTS])
        bone_colors = _colors(factory, _BONE_RGBA)
        joint_points = _points(factory, joints)
    else:
        bone_points, bone_colors, joint_points = [], [], []
    bones = factory.new(
        'visualization_msgs/msg/Marker', header=header(factory, stamp), ns=SKELETON_NS, id=0,
        type=LINE_LIST, action=action, pose=_poses(factory, _ORIGIN)[0],
        scale=_vector(factory, 0.005, 0.0, 0.0), color=_colors(factory, _WHITE)[0],
        points=bone_points, colors=bone_colors, lifetime=_lifetime(factory), text='bones')
    spheres = factory.new(
        'visualization_msgs/msg/Marker', header=header(factory, stamp), ns=SKELETON_NS, id=1,
        type=SPHERE_LIST, action=action, pose=_poses(factory, _ORIGIN)[0],
        scale=_vector(factory, 0.01, 0.01, 0.01), color=_colors(factory, _WHITE)[0],
        points=joint_points, lifetime=_lifetime(factory), text='joints')
    return factory.new('visualization_msgs/msg/MarkerArray', markers=[bones, spheres])


def overlay_image_msg(factory: MessageFactory, stamp: Stamp, overlay_bgr: np.ndarray) -> Any:
    """``hand/debug_image``: a bgr8 ``sensor_msgs/Image`` of ``overlay_bgr`` (H, W, 3) uint8."""
    fields = image_fields(overlay_bgr, 'bgr8')
    fields['data'] = factory.uint8_array(fields['data'])
    return factory.new('sensor_msgs/msg/Image', header=header(factory, stamp), **fields)
