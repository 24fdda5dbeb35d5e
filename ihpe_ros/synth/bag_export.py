# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Write scripted synthetic sequences as rosbag2 folders like ``ros2 bag record`` of a RealSense.

A bag ``out_dir/name/`` holds ``sensor_msgs/msg/Image`` (16UC1, little endian, mm) on
:data:`DEPTH_TOPIC` and ``sensor_msgs/msg/CameraInfo`` on :data:`INFO_TOPIC`, both stamped alike
at ``fps``, with the RealSense driver's sensor-data QoS (best effort, keep last 5, volatile) as
``offered_qos_profiles``. Beside it:

* ``name.groundtruth.csv``: ``stamp_ns,hand,stretched_index … stretched_thumb,j0_x … j20_z``
  (mm, camera optical frame), one row per frame;
* ``name.script.json``: the kind, seed, fps, intrinsics and the scripted phase events with stamps.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from ihpe_ros.camera import Intrinsics
from ihpe_ros.errors import BagError
from ihpe_ros.synth.engine import render_frame
from ihpe_ros.synth.hand import subject_shape
from ihpe_ros.synth.sensor import SensorModel
from ihpe_ros.synth.sequences import KINDS, script_sequence

__all__ = ['BAG_INTRINSICS', 'DEPTH_TOPIC', 'FRAME_ID', 'INFO_TOPIC', 'START_STAMP_NS',
           'groundtruth_header', 'camera_qos', 'write_sequence_bag']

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


def _messages(typestore, intr: Intrinsics, depth: np.ndarray, stamp_ns: int):
    t = typestore.types
    stamp = t['builtin_interfaces/msg/Time'](sec=stamp_ns // 1_000_000_000,
                                            nanosec=stamp_ns % 1_000_000_000)
    header = t['std_msgs/msg/Header'](stamp=stamp, frame_id=FRAME_ID)
    data = np.ascontiguousarray(depth.astype('<u2')).view(np.uint8).reshape(-1)
    image = t['sensor_msgs/msg/Image'](header=header, height=intr.height, width=intr.width,
                                       encoding='16UC1', is_bigendian=0, step=2 * intr.width,
                                       data=data)
    k = intr.k_matrix().reshape(-1)
    p = np.array([intr.fx, 0.0, intr.cx, 0.0, 0.0, intr.fy, intr.cy, 0.0, 0.0, 0.0, 1.0, 0.0])
    roi = t['sensor_msgs/msg/RegionOfInterest'](x_offset=0, y_offset=0, height=0, width=0,
                                                do_rectify=False)
    info = t['sensor_msgs/msg/CameraInfo'](
        header=header, height=intr.height, width=intr.width, distortion_model='plumb_bob',
        d=np.zeros(5), k=k, r=np.eye(3).reshape(-1), p=p, binning_x=0, binning_y=0, roi=roi)
    return image, info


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
        zstd per-message compression.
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
    from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    if kind not in KINDS:
        raise BagError(f'sequence kind must be one of {KINDS}, got {kind!r}')
    plugins = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}
    if storage not in plugins:
        raise BagError(f'bag storage must be one of {sorted(plugins)}, got {storage!r}')
    out_dir = Path(out_dir)
    bag_dir = out_dir / name
    if bag_dir.exists():
        raise BagError(f'bag folder {str(bag_dir)!r} exists already; not overwriting')
    out_dir.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), KINDS.index(kind), 0xBA6]))
    shape = subject_shape(subject)
    frames, events = script_sequence(kind, shape, seconds, fps, rng, distance_mm,
                                     yaw_deg)
    typestore = get_typestore(Stores.ROS2_JAZZY)
    sensor = SensorModel() if noise else SensorModel.off()
    period_ns = int(round(1e9 / fps))
    first = frames[0].pose
    anchor = first.rotation @ np.array([0.0, 0.5 * shape.mcp_mm[1, 1], 0.0]) \
        + first.translation_mm
    rows = []
    writer = Writer(bag_dir, version=9, storage_plugin=plugins[storage])
    if compression:
        writer.set_compression(CompressionMode.MESSAGE, CompressionFormat.ZSTD)
    try:
        with writer:
            qos = camera_qos()
            c_img = writer.add_connection(DEPTH_TOPIC, 'sensor_msgs/msg/Image',
                                          typestore=typestore, offered_qos_profiles=qos)
            c_info = writer.add_connection(INFO_TOPIC, 'sensor_msgs/msg/CameraInfo',
                                           typestore=typestore, offered_qos_profiles=qos)
            for i, sf in enumerate(frames):
                stamp = START_STAMP_NS + i * period_ns
                frame_rng = np.random.default_rng(np.random.SeedSequence([int(seed), i, 0xF]))
                # One scene for the whole sequence, anchored where the hand starts.
                frame = render_frame(shape, sf.pose, intrinsics, frame_rng,
                                     scene=int(seed) if scene else False, sensor=sensor,
                                     gesture=kind, name=f'{name}/{i:06d}',
                                     scene_anchor_mm=anchor)
                image, info = _messages(typestore, intrinsics, frame.depth_mm, stamp)
                writer.write(c_img, stamp, typestore.serialize_cdr(image, image.__msgtype__))
                writer.write(c_info, stamp, typestore.serialize_cdr(info, info.__msgtype__))
                rows.append([stamp, 1] + [int(s) for s in frame.stretched]
                            + [f'{v:.3f}' for v in frame.joints_mm.reshape(-1)])
    except OSError as err:
        raise BagError(f'could not write bag {str(bag_dir)!r}: {err}') from err
    with open(out_dir / f'{name}.groundtruth.csv', 'w', newline='') as fh:
        w = csv.writer(fh)
        w.writerow(groundtruth_header())
        w.writerows(rows)
    script = {
        'kind': kind, 'seed': int(seed), 'fps': fps, 'seconds': seconds, 'frames': len(frames),
        'subject': str(subject), 'depth_topic': DEPTH_TOPIC, 'info_topic': INFO_TOPIC,
        'intrinsics': {'fx': intrinsics.fx, 'fy': intrinsics.fy, 'cx': intrinsics.cx,
                       'cy': intrinsics.cy, 'width': intrinsics.width,
                       'height': intrinsics.height},
        'phases': [dict(ev, stamp_ns=START_STAMP_NS + int(round(ev['t_s'] * fps)) * period_ns)
                   for ev in events],
    }
    (out_dir / f'{name}.script.json').write_text(json.dumps(script, indent=1) + '\n')
    return bag_dir
