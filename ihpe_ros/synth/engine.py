# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""The synthetic data engine: labelled depth frames per subject, gesture and frame.

Every frame is rendered from its own random stream, seeded by ``(seed, subject, gesture,
frame)``, so the frames of a subject do not depend on which other subjects are requested and the
same seed gives the same bytes, with any number of worker processes.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Iterator, Sequence
from functools import lru_cache

import numpy as np

from ihpe_ros.camera import MSRA_INTRINSICS, Intrinsics
from ihpe_ros.frames import LabelledFrame
from ihpe_ros.synth.hand import (
    PART_FOREARM,
    PART_HAND,
    HandPose,
    HandShape,
    forward_kinematics,
    hand_primitives,
    subject_shape,
    to_camera,
)
from ihpe_ros.synth.poses import (
    ALL_GESTURES,
    GESTURES,
    HMI_GESTURES,
    gesture_angles,
    hmi_angles,
    place_hand,
    random_angles,
    sample_view,
    stretched_from_angles,
    vary_angles,
    view_rotation,
)
from ihpe_ros.synth.render import RenderBuffers, render_primitives
from ihpe_ros.synth.scene import render_scene
from ihpe_ros.synth.sensor import SensorModel, apply_sensor, to_uint16_mm

__all__ = ['REALSENSE', 'frame_task', 'generate_frames', 'random_realsense_intrinsics',
           'render_frame', 'sample_pose']

#: Marker for ``intrinsics``: draw RealSense-like 640x480 intrinsics (fx 380-620) per frame.
REALSENSE = 'realsense'
#: Pixels where the rendered (noisy) depth departs from the clean hand surface by more than this
#: are not in the ground-truth hand mask (flying pixels), mm.
MASK_TOLERANCE_MM = 25.0


def random_realsense_intrinsics(rng: np.random.Generator) -> Intrinsics:
    """RealSense-like 640x480 intrinsics: fx 380-620, square pixels, centre near (320, 240)."""
    fx = rng.uniform(380.0, 620.0)
    return Intrinsics(fx, fx * (1.0 + rng.normal(0.0, 0.002)), 320.0 + rng.normal(0.0, 4.0),
                      240.0 + rng.normal(0.0, 3.0), 640, 480)


def sample_pose(shape: HandShape, angles_deg: np.ndarray, intr: Intrinsics,
                rng: np.random.Generator, depth_range_mm: tuple[float, float] = (250.0, 900.0),
                view: tuple[float, float, float] | None = None) -> HandPose:
    """Place a hand with the given angles at a random viewpoint and distance, fully in the image.

    Parameters
    ----------
    shape : HandShape
    angles_deg : ndarray of shape (5, 4), degrees
    intr : Intrinsics
    rng : numpy Generator
    depth_range_mm : (float, float)
        Range of the palm centre's depth, mm.
    view : (yaw, pitch, roll) degrees, optional
        Default: :func:`ihpe_ros.synth.poses.sample_view`.
    """
    rotation = view_rotation(*(sample_view(rng) if view is None else view))
    joints_hand = forward_kinematics(shape, angles_deg)
    z_lo, z_hi = depth_range_mm
    # Nearer hands are more common (MSRA15 and desk use): density falling with distance.
    z = z_lo + (z_hi - z_lo) * rng.random() ** 1.7
    pose = None
    for attempt in range(12):
        # Hand extent in pixels at this depth: keep its centre far enough from the borders.
        margin = 0.55 * shape.hand_length_mm / z * min(intr.fx, intr.fy)
        lo_u, hi_u = margin, intr.width - margin
        lo_v, hi_v = margin, intr.height - margin
        u = rng.uniform(lo_u, hi_u) if hi_u > lo_u else intr.width / 2
        v = rng.uniform(lo_v, hi_v) if hi_v > lo_v else intr.height / 2
        centre = intr.unproject(np.array([u, v, z]))
        pose = place_hand(shape, angles_deg, rotation, centre, rng)
        uvz = intr.project(to_camera(pose, joints_hand))
        inside = ((uvz[:, 0] >= 2) & (uvz[:, 0] <= intr.width - 3) & (uvz[:, 1] >= 2)
                  & (uvz[:, 1] <= intr.height - 3) & (uvz[:, 2] > 100))
        if inside.all():
            break
        z = min(z_hi, z * 1.12)
    return pose


def _clip_forearm(prims: dict[str, np.ndarray], near_mm: float = 60.0) -> None:
    """Shorten forearm capsules that would reach behind the near plane (in place)."""
    for i in np.flatnonzero(prims['part'] == PART_FOREARM):
        a, b = prims['pa'][i], prims['pb'][i]
        if b[2] < near_mm:
            s = (a[2] - near_mm) / max(a[2] - b[2], 1e-6)
            frac = float(np.clip(s, 0.05, 1.0))
            prims['pb'][i] = a + (b - a) * frac
            prims['rb'][i] = prims['ra'][i] + (prims['rb'][i] - prims['ra'][i]) * frac


def render_frame(shape: HandShape, pose: HandPose, intr: Intrinsics, rng: np.random.Generator,
                 scene: bool | int = False, sensor: SensorModel | None = None,
                 gesture: str = '', name: str = '',
                 scene_anchor_mm: np.ndarray | None = None) -> LabelledFrame:
    """Render one labelled frame of a posed hand.

    Parameters
    ----------
    shape : HandShape
    pose : HandPose
    intr : Intrinsics
    rng : numpy Generator
        Stream for the scene and sensor randomness.
    scene : bool or int
        Add torso/table/ball/wall (:func:`ihpe_ros.synth.scene.render_scene`), drawn from
        ``rng`` when True, or from its own stream seeded by the int (a scene that stays the
        same over a sequence).
    sensor : SensorModel, optional
        Default: ``SensorModel()``; ``SensorModel.off()`` for clean depth.
    gesture, name : str
        Labels copied into the frame.
    scene_anchor_mm : ndarray of shape (3,), optional
        Point the scene is placed around (default: the palm centre).

    Returns
    -------
    LabelledFrame
        ``depth_mm`` (H, W) uint16 mm (0 invalid), ``mask`` (H, W) bool hand pixels (not the
        forearm or scene), ``joints_mm`` (21, 3) float32 camera frame, ``stretched`` (5,) bool.
    """
    sensor = SensorModel() if sensor is None else sensor
    joints_hand = forward_kinematics(shape, pose.angles_deg)
    joints = to_camera(pose, joints_hand)
    prims = hand_primitives(shape, pose, joints_hand)
    _clip_forearm(prims)
    buf = RenderBuffers(np.full((intr.height, intr.width), np.inf),
                        np.zeros((intr.height, intr.width), np.int8),
                        np.zeros((intr.height, intr.width), np.float32))
    render_primitives(intr, prims['pa'], prims['pb'], prims['ra'], prims['rb'], prims['part'],
                      buf)
    if scene is not False and scene is not None:
        anchor = scene_anchor_mm
        if anchor is None:
            anchor = to_camera(pose, np.array([0.0, 0.5 * shape.mcp_mm[1, 1], 0.0]))
        scene_rng = rng if scene is True else np.random.default_rng(
            np.random.SeedSequence([int(scene), 0x5CE]))
        render_scene(intr, buf, anchor, scene_rng)
    noisy = apply_sensor(buf.depth, buf.cos_incidence, sensor, rng)
    depth = to_uint16_mm(noisy, sensor.quantise)
    clean = np.where(np.isfinite(buf.depth), buf.depth, 0.0)
    mask = ((buf.part == PART_HAND) & (depth > 0)
            & (np.abs(depth.astype(np.float64) - clean) < MASK_TOLERANCE_MM))
    return LabelledFrame(depth_mm=depth, intrinsics=intr, joints_mm=joints.astype(np.float32),
                         stretched=stretched_from_angles(pose.angles_deg), mask=mask,
                         subject=shape.name, gesture=gesture, name=name)


def _frame_rng(seed: int, subject: int, gesture_index: int, frame: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([int(seed), int(subject),
                                                         int(gesture_index), int(frame)]))


def frame_task(task: tuple) -> LabelledFrame:
    """Render the frame described by ``(subject, gesture_index, frame, seed, intrinsics, scene,
    noise, random_poses)`` (the unit of work of :func:`generate_frames`; picklable)."""
    subject, g_index, frame, seed, intrinsics, scene, noise, random_poses = task
    rng = _frame_rng(seed, subject, g_index, frame)
    shape = subject_shape(subject)
    intr = random_realsense_intrinsics(rng) if intrinsics == REALSENSE else intrinsics
    if rng.random() < random_poses:
        gesture = 'random'
        angles = random_angles(rng)
    else:
        gesture = ALL_GESTURES[g_index]
        template = (hmi_angles(shape, gesture, rng) if gesture in HMI_GESTURES
                    else _template(shape, gesture))
        angles = vary_angles(template, rng)
    pose = sample_pose(shape, angles, intr, rng)
    sensor = SensorModel() if noise else SensorModel.off()
    name = f'P{subject}/{gesture}/{frame:06d}'
    return render_frame(shape, pose, intr, rng, scene=scene, sensor=sensor, gesture=gesture,
                        name=name)


@lru_cache(maxsize=256)
def _template_cached(subject: str, gesture: str) -> np.ndarray:
    # Templates are pure functions of (subject, gesture); the pinch inverse kinematics costs
    # ~10 ms, so it is computed once per process.
    a = gesture_angles(subject_shape(subject), gesture)
    a.setflags(write=False)
    return a


def _template(shape: HandShape, gesture: str) -> np.ndarray:
    return _template_cached(shape.name, gesture)


def generate_frames(subjects: Iterable[int | str], frames_per_gesture: int, seed: int,
                    intrinsics: Intrinsics | str = MSRA_INTRINSICS, scene: bool = False,
                    noise: bool = True, gestures: Sequence[str] | None = None,
                    random_poses: float = 0.0, jobs: int = 1) -> Iterator[LabelledFrame]:
    """Yield labelled synthetic frames, subject by subject, gesture by gesture.

    Parameters
    ----------
    subjects : iterable of int or str
        Subject ids 0 … 8 (:func:`ihpe_ros.synth.hand.subject_shape`).
    frames_per_gesture : int
    seed : int
    intrinsics : Intrinsics or ``'realsense'``
        Camera to render through (default MSRA15's 320x240); ``'realsense'`` draws 640x480
        intrinsics with fx 380-620 per frame.
    scene : bool
        Add torso/table/ball/wall behind and below the hand.
    noise : bool
        Sensor effects on (default) or a perfect sensor.
    gestures : sequence of str, optional
        Names from :data:`~ihpe_ros.synth.poses.ALL_GESTURES`: the 17 MSRA15 gestures (the
        default) and the gestures node's ``click`` and ``zoom``.
    random_poses : float
        Fraction of frames (drawn per frame) replaced by free random poses (gesture ``'random'``).
    jobs : int
        Worker processes; the output order and bytes do not depend on it.

    Yields
    ------
    LabelledFrame
    """
    names = GESTURES if gestures is None else tuple(gestures)
    unknown = [g for g in names if g not in ALL_GESTURES]
    if unknown:
        raise ValueError(f'unknown gestures {unknown!r}; expected names from {ALL_GESTURES}')
    subject_ids = [int(s) for s in subjects]
    for s in subject_ids:
        subject_shape(s)   # validates
    tasks = [(s, ALL_GESTURES.index(g), k, int(seed), intrinsics, bool(scene), bool(noise),
              float(random_poses))
             for s in subject_ids for g in names for k in range(int(frames_per_gesture))]
    if jobs <= 1 or len(tasks) < 8:
        for task in tasks:
            yield frame_task(task)
        return
    import multiprocessing
    # 'forkserver' where the platform has it: plain 'fork' of a process that already runs
    # threads (OpenCV's, BLAS's, a test runner's) can deadlock the children. Results come back
    # in task order, each rendered from its own seed, so the output is the same as with one job.
    methods = multiprocessing.get_all_start_methods()
    ctx = multiprocessing.get_context('forkserver' if 'forkserver' in methods else 'spawn')
    with ctx.Pool(int(jobs), initializer=_worker_init) as pool:
        yield from pool.imap(frame_task, tasks, chunksize=8)


def _worker_init() -> None:
    import cv2
    cv2.setNumThreads(1)


#: Camera choices of :func:`generate_camera_mix`.
CAMERA_CHOICES = ('msra', 'realsense', 'both')


def generate_camera_mix(subjects: Sequence[int | str], frames_per_gesture: int, seed: int,
                        cameras: str = 'msra', scene: bool = False, random_poses: float = 0.0,
                        jobs: int = 1, gestures: Sequence[str] | None = None
                        ) -> tuple[Iterator[LabelledFrame], int]:
    """Frames from the MSRA camera, random RealSense-like cameras, or half of them each.

    Parameters
    ----------
    subjects, frames_per_gesture, seed, scene, random_poses, jobs, gestures : see
        :func:`generate_frames`.
    cameras : {'msra', 'realsense', 'both'}
        ``'msra'``: the 320x240 f=241.42 camera; ``'realsense'``: 640x480 with fx 380-620 drawn
        per frame; ``'both'``: half of ``frames_per_gesture`` each (different seeds; the MSRA
        camera takes the odd one).

    Returns
    -------
    (iterator of LabelledFrame, int)
        The frames and how many there will be.
    """
    if cameras not in CAMERA_CHOICES:
        raise ValueError(f'cameras must be one of {CAMERA_CHOICES}, got {cameras!r}')
    kinds = ('msra', 'realsense') if cameras == 'both' else (cameras,)
    total = int(frames_per_gesture)
    # Split as evenly as it goes, the MSRA camera taking the odd frame.
    per_camera = [(total + k) // len(kinds) for k in range(len(kinds) - 1, -1, -1)]
    names = GESTURES if gestures is None else tuple(gestures)
    parts = [generate_frames(subjects, n, seed + 7919 * k, scene=scene,
                             random_poses=random_poses, jobs=jobs, gestures=names,
                             intrinsics='realsense' if kind == 'realsense' else MSRA_INTRINSICS)
             for k, (kind, n) in enumerate(zip(kinds, per_camera)) if n > 0]
    count = len(subjects) * len(names) * sum(per_camera)
    return itertools.chain(*parts), count
