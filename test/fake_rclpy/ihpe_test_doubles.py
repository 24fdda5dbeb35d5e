# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""A deterministic test-double tracker for wiring tests (not a hand tracker).

``BlobTracker.track`` finds the nearest valid depth blob (pixels within 80 mm of the minimum
depth); with at least ``min_pixels`` pixels it returns a "hand": all 21 joints at the blob's 3D
centroid except the fingertips, spread 10 mm apart in x, and the thumb tip at the centroid +
``pinch_mm`` (so tests control the thumb-index distance through the image). Stretched flags are
given by the constructor.

Also message builders shared by the tests (rosbags' Jazzy classes): ``disk``, ``image``, ``info``.
"""

from __future__ import annotations

import numpy as np

from ihpe_ros.joints import FINGERTIPS
from ihpe_ros.result import TrackResult
from ihpe_ros.ros.image_codec import encode_depth
from ihpe_ros.ros.messages import RosbagsFactory


class BlobTracker:
    def __init__(self, min_pixels: int = 20, stretched=(True, True, True, True, True)):
        self.min_pixels = min_pixels
        self.stretched = np.array(stretched, bool)
        self.calls = []

    def track_mm(self, depth, intrinsics):
        if depth.dtype != np.float32 or depth.ndim != 2:
            raise TypeError(f'expected (H, W) float32 mm, got {depth.dtype} {depth.shape}')
        self.calls.append((depth.shape, intrinsics))
        valid = depth > 0
        if valid.sum() < self.min_pixels:
            return TrackResult.no_hand('no blob')
        near = depth[valid].min()
        mask = valid & (depth < near + 80.0)
        if mask.sum() < self.min_pixels:
            return TrackResult.no_hand('blob too small')
        v, u = np.nonzero(mask)
        uvz = np.stack([u, v, depth[mask]], axis=1)
        centre = intrinsics.unproject(uvz).mean(axis=0)
        joints = np.repeat(centre[None, :], 21, axis=0)
        for k, tip in enumerate(FINGERTIPS[:4]):
            joints[tip, 0] += 10.0 * (k + 1)
        joints[FINGERTIPS[4]] = joints[FINGERTIPS[0]] + np.array([0.0, float(near) / 20.0, 0.0])
        return TrackResult(hand=True, joints_mm=joints.astype(np.float32),
                           stretched=self.stretched.copy(), confidence=np.ones(21, np.float32),
                           refined=np.zeros(21, bool), mask=mask, timings_ms={'total': 0.1})


F = RosbagsFactory()
K = np.array([60.0, 0, 40, 0, 60, 30, 0, 0, 1])


def disk(depth_mm=500.0, shape=(60, 80), centre=(30, 40), radius=6):
    v, u = np.mgrid[:shape[0], :shape[1]]
    d = np.zeros(shape)
    d[(v - centre[0]) ** 2 + (u - centre[1]) ** 2 <= radius ** 2] = depth_mm
    return d


def image(depth, sec=1, nanosec=0, frame='cam_depth', enc='16UC1', **change):
    fields = encode_depth(depth, enc)
    fields.update(change)
    if isinstance(fields['data'], bytes):
        fields['data'] = F.uint8_array(fields['data'])
    stamp = F.new('builtin_interfaces/msg/Time', sec=sec, nanosec=nanosec)
    return F.new('sensor_msgs/msg/Image',
                 header=F.new('std_msgs/msg/Header', stamp=stamp, frame_id=frame), **fields)


def info(k=K, width=80, height=60, p=None, **fields):
    """A CameraInfo as drivers fill it: ``K`` and ``P = [K|0]`` (or the given ``p``); other
    fields (``binning_x``, ``roi`` ...) as given."""
    k = np.asarray(k, float)
    if p is None:
        p = np.zeros(12)
        p[[0, 1, 2, 4, 5, 6, 8, 9, 10]] = k
    return F.new('sensor_msgs/msg/CameraInfo', width=width, height=height, k=k,
                 p=np.asarray(p, float), **fields)
