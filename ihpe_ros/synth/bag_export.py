# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Write scripted synthetic sequences as rosbag2 folders like ``ros2 bag record`` of a RealSense.

A bag ``out_dir/name/`` holds ``sensor_msgs/msg/Image`` (16UC1, little endian, mm) on
:data:`DEPTH_TOPIC` and ``sensor_msgs/msg/CameraInfo`` on :data:`INFO_TOPIC`, both stamped alike
at ``fps``, offering the QoS realsense-ros publishes its images with (:func:`camera_qos`:
reliable, keep last 10, volatile) as ``offered_qos_profiles``. Beside it:

* ``name.groundtruth.csv``: ``stamp_ns,hand,stretched_index … stretched_thumb,j0_x … j20_z``
  (mm, camera optical frame), one row per frame;
* ``name.script.json``: the kind, seed, fps, intrinsics and the scripted phase events with stamps.
"""

from __future__ import annotations

import csv
import json
import math
import shutil
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from ihpe_ros.camera import Intrinsics
from ihpe_ros.errors import BagError
from ihpe_ros.frames import LabelledFrame
from ihpe_ros.synth.engine import render_frame
from ihpe_ros.synth.hand import HandShape, subject_shape
from ihpe_ros.synth.sensor import SensorModel
from ihpe_ros.synth.sequences import KINDS, SequenceFrame, script_sequence

__all__ = ['BAG_INTRINSICS', 'DEPTH_TOPIC', 'FRAME_ID', 'INFO_TOPIC', 'START_STAMP_NS',
           'camera_qos', 'groundtruth_header', 'write_sequence_bag']

DEPTH_TOPIC = '/camera/camera/depth/image_rect_raw'
INFO_TOPIC = '/camera/camera/depth/camera_info'
FRAME_ID = 'camera_depth_optical_frame'
#: Stamp of the first frame: 2026-01-01T00:00:00Z, ns.
START_STAMP_NS = 1_767_225_600_000_000_000
#: A RealSense D4xx depth stream at 640x480 (fx ~ 385) scaled to 320x240 (keeps bags small).
BAG_INTRINSICS = Intrinsics(192.6, 192.6, 159.5, 119.7, 320, 240)


def groundtruth_header() -> list[str]:
    """Column names of the ``*.groundtruth.csv`` sidecar."""
    cols = ['stamp_ns', 'hand'] + [f'stretched_{f}' for f in
                                   ('index', 'middle', 'ring', 'little', 'thumb')]
    cols += [f'j{j}_{c}' for j in range(21) for c in 'xyz']
    return cols


def camera_qos() -> list:
    """The QoS a RealSense driver offers on its depth image and camera_info topics, as
    ``ros2 bag record`` stores it: reliable, volatile, keep last 10 (realsense-ros's
    ``IMAGE_QOS = "SYSTEM_DEFAULT"`` and ``DEFAULT_QOS = "DEFAULT"``, reliable with the ROS 2
    middlewares). ``ros2 bag play`` offers it again, so both reliable subscribers (RViz) and
    best-effort ones (the tracker node's default) receive the played frames."""
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )
    infinite = QosTime(sec=9223372036, nsec=854775807)
    return [Qos(history=QosHistory.KEEP_LAST, depth=10, reliability=QosReliability.RELIABLE,
                durability=QosDurability.VOLATILE, deadline=infinite, lifespan=infinite,
                liveliness=QosLiveliness.AUTOMATIC, liveliness_lease_duration=infinite,
                avoid_ros_namespace_conventions=False)]


def write_sequence_bag(out_dir: Path, name: str, kind: str, seed: int, storage: str = 'mcap',
                       compression: bool = True, intrinsics: Intrinsics = BAG_INTRINSICS,
                       fps: float = 30.0, seconds: float = 3.5, subject: int = 0,
                       scene: bool = True, noise: bool = True,
                       distance_mm: float = 450.0, yaw_deg: float | None = None) -> Path:
    """Render a scripted motion and write it as a rosbag2 folder with its sidecars.

    Parameters
    ----------
    out_dir : Path
        Folder to write ``name/``, ``name.groundtruth.csv`` and ``name.script.json`` into.
    name : str
        Bag name.
    kind : {'click', 'zoom', 'wave'}
    seed : int
    storage : {'mcap', 'sqlite3'}
    compression : bool
        zstd compression: of the storage's chunks for mcap (what ``ros2 bag record`` with an mcap
        zstd preset writes, readable by Foxglove and any MCAP reader), of each message for
        sqlite3.
    intrinsics : Intrinsics
    fps, seconds : float
    subject : int
        Hand shape, 0 … 8.
    scene, noise : bool
        Torso/table behind the hand; sensor effects.
    distance_mm : float
        Depth of the palm centre at the start, mm.
    yaw_deg : float, optional
        Mean yaw of the hand (:func:`ihpe_ros.synth.sequences.script_sequence`).

    Returns
    -------
    Path
        The bag folder.
    """
    from rosbags.typesys import Stores, get_typestore

    if kind not in KINDS:
        raise BagError(f'sequence kind must be one of {KINDS}, got {kind!r}')
    plugin = _storage_plugin(storage)
    n_frames = seconds * fps
    if not (math.isfinite(n_frames) and round(n_frames) >= 1):
        raise BagError(f'a sequence needs at least one frame: {seconds} s at {fps} frames/s')
    out_dir = Path(out_dir)
    bag_dir = _new_bag_dir(out_dir, name)
    shape = subject_shape(subject)
    frames, events = script_sequence(kind, shape, seconds, fps, _sequence_rng(seed, kind),
                                     distance_mm, yaw_deg)
    typestore = get_typestore(Stores.ROS2_JAZZY)
    period_ns = int(round(1e9 / fps))
    # Rendered as written: one frame in memory at a time.
    rendered = _render_sequence(frames, shape, intrinsics, seed, kind, name, scene, noise)
    writer = _bag_writer(bag_dir, plugin, compression)
    rows = []
    try:
        with writer:
            connections = _add_camera_connections(writer, typestore)
            for i, frame in enumerate(rendered):
                stamp_ns = _stamp_ns(i, period_ns)
                _write_camera_messages(writer, connections, typestore, intrinsics,
                                       frame.depth_mm, stamp_ns)
                rows.append(_groundtruth_row(stamp_ns, frame))
    except BaseException as err:
        # (Interrupted or failed: no half bag that would block the next export.)
        shutil.rmtree(bag_dir, ignore_errors=True)
        if isinstance(err, OSError):
            raise BagError(f'could not write bag {str(bag_dir)!r}: {err}') from err
        raise
    _write_groundtruth_csv(out_dir / f'{name}.groundtruth.csv', rows)
    script = _script_record(kind, seed, fps, seconds, len(frames), subject, intrinsics,
                            _stamped_phases(events, fps, period_ns))
    _write_script_json(out_dir / f'{name}.script.json', script)
    return bag_dir


def _storage_plugin(storage: str):
    """The rosbags storage plugin of a ``storage`` name.

    Parameters
    ----------
    storage : {'mcap', 'sqlite3'}

    Returns
    -------
    rosbags.rosbag2.StoragePlugin

    Raises
    ------
    BagError
        For any other name.
    """
    from rosbags.rosbag2 import StoragePlugin

    plugins = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}
    if storage not in plugins:
        raise BagError(f'bag storage must be one of {sorted(plugins)}, got {storage!r}')
    return plugins[storage]


def _new_bag_dir(out_dir: Path, name: str) -> Path:
    """The bag folder ``out_dir/name``, refused if it exists; ``out_dir`` is created.

    Parameters
    ----------
    out_dir : Path
    name : str

    Returns
    -------
    Path
        ``out_dir / name``, not yet created (the bag writer creates it).

    Raises
    ------
    BagError
        If ``out_dir / name`` exists already.
    """
    bag_dir = out_dir / name
    if bag_dir.exists():
        raise BagError(f'bag folder {str(bag_dir)!r} exists already; not overwriting')
    out_dir.mkdir(parents=True, exist_ok=True)
    return bag_dir


def _sequence_rng(seed: int, kind: str) -> np.random.Generator:
    """The stream the motion script of a ``kind`` sequence is drawn from."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), KINDS.index(kind), 0xBA6]))


def _frame_rng(seed: int, index: int) -> np.random.Generator:
    """The stream of frame ``index``'s scene and sensor randomness (the same for every kind)."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), index, 0xF]))


def _stamp_ns(index: int, period_ns: int) -> int:
    """Stamp of frame ``index``: :data:`START_STAMP_NS` plus ``index`` periods, integer ns."""
    return START_STAMP_NS + index * period_ns


def _render_sequence(frames: list[SequenceFrame], shape: HandShape, intrinsics: Intrinsics,
                     seed: int, kind: str, name: str, scene: bool,
                     noise: bool) -> Iterator[LabelledFrame]:
    """Render the scripted frames one at a time, in one scene for the whole sequence.

    The scene is anchored at the palm centre of the first frame, so that it stays put while the
    hand moves. The sensor and the anchor are set up at once; the frames are rendered lazily, as
    the iterator is consumed.

    Parameters
    ----------
    frames : list of SequenceFrame
        The script's frames, at least one.
    shape : HandShape
    intrinsics : Intrinsics
    seed : int
        Seeds each frame's stream (:func:`_frame_rng`) and, with ``scene``, the scene.
    kind, name : str
        Gesture label of every frame; frame ``i`` is named ``name/iiiiii``.
    scene, noise : bool
        Torso/table behind the hand; sensor effects.

    Returns
    -------
    iterator of LabelledFrame
        ``depth_mm`` (H, W) uint16 mm, ``joints_mm`` (21, 3) float32 mm, camera optical frame,
        ``stretched`` (5,) bool; one per script frame, in order.
    """
    sensor = SensorModel() if noise else SensorModel.off()
    first = frames[0].pose
    anchor = first.rotation @ np.array([0.0, 0.5 * shape.mcp_mm[1, 1], 0.0]) \
        + first.translation_mm
    scene_seed = int(seed) if scene else False
    return (render_frame(shape, sf.pose, intrinsics, _frame_rng(seed, i), scene=scene_seed,
                         sensor=sensor, gesture=kind, name=f'{name}/{i:06d}',
                         scene_anchor_mm=anchor)
            for i, sf in enumerate(frames))


def _bag_writer(bag_dir: Path, plugin, compression: bool):
    """A rosbag2 writer (bag format version 9) of ``bag_dir``, not opened yet.

    Parameters
    ----------
    bag_dir : Path
    plugin : rosbags.rosbag2.StoragePlugin
    compression : bool
        zstd: mcap chunks, or each message of a sqlite3 bag.

    Returns
    -------
    rosbags.rosbag2.Writer
        To be opened as a context manager.
    """
    from rosbags.rosbag2 import CompressionFormat, StoragePlugin, Writer

    from ihpe_ros.bagio import compression_mode

    writer = Writer(bag_dir, version=9, storage_plugin=plugin)
    if compression:
        storage = 'mcap' if plugin == StoragePlugin.MCAP else 'sqlite3'
        writer.set_compression(compression_mode(storage), CompressionFormat.ZSTD)
    return writer


def _add_camera_connections(writer, typestore) -> tuple:
    """Add the depth image and camera info topics, both offering :func:`camera_qos`.

    Parameters
    ----------
    writer : rosbags.rosbag2.Writer
        Open.
    typestore : rosbags Typestore
        ROS 2 Jazzy's types (the message definitions stored in the bag).

    Returns
    -------
    image, info : rosbags.interfaces.Connection
        Of :data:`DEPTH_TOPIC` (``sensor_msgs/msg/Image``) and :data:`INFO_TOPIC`
        (``sensor_msgs/msg/CameraInfo``), added in this order.
    """
    qos = camera_qos()
    image = writer.add_connection(DEPTH_TOPIC, 'sensor_msgs/msg/Image',
                                  typestore=typestore, offered_qos_profiles=qos)
    info = writer.add_connection(INFO_TOPIC, 'sensor_msgs/msg/CameraInfo',
                                 typestore=typestore, offered_qos_profiles=qos)
    return image, info


def _write_camera_messages(writer, connections: tuple, typestore, intr: Intrinsics,
                           depth: np.ndarray, stamp_ns: int) -> None:
    """Write one frame's depth image, then its camera info, both at ``stamp_ns``.

    Parameters
    ----------
    writer : rosbags.rosbag2.Writer
        Open.
    connections : tuple
        The image and info connections of :func:`_add_camera_connections`.
    typestore : rosbags Typestore
    intr : Intrinsics
    depth : ndarray of shape (intr.height, intr.width), uint16, mm
        0 where invalid.
    stamp_ns : int
        Header stamp and bag timestamp of both messages, integer ns.
    """
    c_img, c_info = connections
    image, info = _messages(typestore, intr, depth, stamp_ns)
    writer.write(c_img, stamp_ns, typestore.serialize_cdr(image, image.__msgtype__))
    writer.write(c_info, stamp_ns, typestore.serialize_cdr(info, info.__msgtype__))


def _messages(typestore, intr: Intrinsics, depth: np.ndarray, stamp_ns: int) -> tuple:
    """A depth frame's ``sensor_msgs/msg/Image`` and ``CameraInfo``, sharing one header.

    Parameters
    ----------
    typestore : rosbags Typestore
    intr : Intrinsics
    depth : ndarray of shape (intr.height, intr.width), mm
        Written as 16UC1, little endian.
    stamp_ns : int
        Header stamp, integer ns; ``frame_id`` is :data:`FRAME_ID`.

    Returns
    -------
    image, info
        The Image and the CameraInfo messages.
    """
    header = _header(typestore, stamp_ns)
    return _depth_image(typestore, header, intr, depth), _camera_info(typestore, header, intr)


def _header(typestore, stamp_ns: int):
    """A ``std_msgs/msg/Header`` at ``stamp_ns`` (integer ns) in :data:`FRAME_ID`."""
    t = typestore.types
    stamp = t['builtin_interfaces/msg/Time'](sec=stamp_ns // 1_000_000_000,
                                            nanosec=stamp_ns % 1_000_000_000)
    return t['std_msgs/msg/Header'](stamp=stamp, frame_id=FRAME_ID)


def _depth_image(typestore, header, intr: Intrinsics, depth: np.ndarray):
    """A 16UC1 little-endian ``sensor_msgs/msg/Image`` of ``depth``.

    Parameters
    ----------
    typestore : rosbags Typestore
    header : std_msgs/msg/Header
    intr : Intrinsics
        Image size.
    depth : ndarray of shape (intr.height, intr.width), mm
        Cast to ``<u2``; rows unpadded (``step`` = 2 * width bytes).

    Returns
    -------
    sensor_msgs/msg/Image
        ``data`` a (2 * height * width,) uint8 array.
    """
    data = np.ascontiguousarray(depth.astype('<u2')).view(np.uint8).reshape(-1)
    return typestore.types['sensor_msgs/msg/Image'](
        header=header, height=intr.height, width=intr.width, encoding='16UC1', is_bigendian=0,
        step=2 * intr.width, data=data)


def _camera_info(typestore, header, intr: Intrinsics):
    """The ``sensor_msgs/msg/CameraInfo`` of a rectified stream with intrinsics ``intr``.

    Parameters
    ----------
    typestore : rosbags Typestore
    header : std_msgs/msg/Header
    intr : Intrinsics
        Focal lengths and principal point in pixels.

    Returns
    -------
    sensor_msgs/msg/CameraInfo
        ``plumb_bob`` with zero ``d`` (5,), ``k`` (9,) the camera matrix, ``r`` (9,) identity,
        ``p`` (12,) ``[K|0]``, no binning, an empty (full-image) roi; float64 arrays.
    """
    t = typestore.types
    k = intr.k_matrix().reshape(-1)
    p = np.array([intr.fx, 0.0, intr.cx, 0.0, 0.0, intr.fy, intr.cy, 0.0, 0.0, 0.0, 1.0, 0.0])
    roi = t['sensor_msgs/msg/RegionOfInterest'](x_offset=0, y_offset=0, height=0, width=0,
                                                do_rectify=False)
    return t['sensor_msgs/msg/CameraInfo'](
        header=header, height=intr.height, width=intr.width, distortion_model='plumb_bob',
        d=np.zeros(5), k=k, r=np.eye(3).reshape(-1), p=p, binning_x=0, binning_y=0, roi=roi)


def _groundtruth_row(stamp_ns: int, frame: LabelledFrame) -> list:
    """One frame's row of the ground-truth CSV (columns of :func:`groundtruth_header`).

    Parameters
    ----------
    stamp_ns : int
        Integer ns.
    frame : LabelledFrame
        ``stretched`` (5,) bool, ``joints_mm`` (21, 3) float32 mm, camera optical frame.

    Returns
    -------
    list
        ``stamp_ns``, 1 (hand), the five stretched flags as 0/1, then the 63 joint coordinates as
        strings with 3 decimals, mm.
    """
    return ([stamp_ns, 1] + [int(s) for s in frame.stretched]
            + [f'{v:.3f}' for v in frame.joints_mm.reshape(-1)])


def _write_groundtruth_csv(path: Path, rows: list[list]) -> None:
    """Write the header of :func:`groundtruth_header` and ``rows`` to the CSV at ``path``."""
    with open(path, 'w', newline='') as fh:
        w = csv.writer(fh)
        w.writerow(groundtruth_header())
        w.writerows(rows)


def _stamped_phases(events: list[dict], fps: float, period_ns: int) -> list[dict]:
    """The script's phase events, each with ``stamp_ns``: that of the frame nearest ``t_s``.

    Parameters
    ----------
    events : list of dict
        ``{'event': name, 't_s': seconds, ...}`` (:func:`script_sequence`).
    fps : float
    period_ns : int
        Frame period, integer ns.

    Returns
    -------
    list of dict
        Copies of ``events`` with ``stamp_ns`` (integer ns) added last.
    """
    return [dict(ev, stamp_ns=_stamp_ns(int(round(ev['t_s'] * fps)), period_ns))
            for ev in events]


def _script_record(kind: str, seed: int, fps: float, seconds: float, n_frames: int,
                   subject: int, intr: Intrinsics, phases: list[dict]) -> dict:
    """The content of ``name.script.json``.

    Parameters
    ----------
    kind : str
    seed : int
    fps, seconds : float
    n_frames : int
    subject : int
        Stored as a string.
    intr : Intrinsics
        Stored as ``fx``, ``fy``, ``cx``, ``cy`` (pixels), ``width``, ``height``.
    phases : list of dict
        :func:`_stamped_phases`.

    Returns
    -------
    dict
        In the key order written.
    """
    return {
        'kind': kind, 'seed': int(seed), 'fps': fps, 'seconds': seconds, 'frames': n_frames,
        'subject': str(subject), 'depth_topic': DEPTH_TOPIC, 'info_topic': INFO_TOPIC,
        'intrinsics': {'fx': intr.fx, 'fy': intr.fy, 'cx': intr.cx, 'cy': intr.cy,
                       'width': intr.width, 'height': intr.height},
        'phases': phases,
    }


def _write_script_json(path: Path, script: dict) -> None:
    """Write ``script`` to ``path`` as JSON, indented by one space, with a final newline."""
    path.write_text(json.dumps(script, indent=1) + '\n')
