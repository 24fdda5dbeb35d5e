# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Kinematic hand: subjects (hand shapes), joint angles, joint limits and forward kinematics.

Hand frame (right hand): origin at the wrist joint centre, ``x`` radial (towards the thumb and
index), ``y`` distal (wrist to middle MCP), ``z`` volar (out of the palm). Flexion bends a finger
towards ``+z``.

Joint angles are an array of shape (5, 4), degrees, rows in finger order index, middle, ring,
little, thumb:

* fingers: ``[mcp_flex, mcp_abd, pip_flex, dip_flex]`` (abduction positive towards the thumb);
* thumb: ``[cmc_flex, cmc_abd, mcp_flex, ip_flex]`` (CMC flexion moves the thumb across the palm,
  CMC abduction moves it away from the index).

Bone lengths follow adult anthropometry (hand length wrist to middle tip 170-200 mm across the
subjects, finger widths 14-22 mm). MSRA's thumb joints 17-20 are placed at the thumb CMC, MCP, IP
and tip.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = [
    'ANGLE_LIMITS_DEG',
    'HandPose',
    'HandShape',
    'NUM_SUBJECTS',
    'clip_angles',
    'dip_limits',
    'forward_kinematics',
    'hand_primitives',
    'subject_shape',
]

NUM_SUBJECTS = 9

#: (5, 4, 2) float: lower/upper limit of each angle, degrees (see module docstring for order).
ANGLE_LIMITS_DEG = np.array([
    [[-20, 90], [-22, 22], [0, 110], [0, 80]],    # index
    [[-20, 90], [-15, 15], [0, 110], [0, 80]],    # middle
    [[-20, 90], [-15, 15], [0, 110], [0, 80]],    # ring
    [[-20, 90], [-25, 25], [0, 110], [0, 80]],    # little
    [[-20, 65], [-15, 45], [-10, 60], [-15, 80]],  # thumb: cmc flex, cmc abd, mcp, ip
], dtype=np.float64)


def dip_limits(pip_deg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Range of DIP flexion allowed for a PIP flexion (the usual DIP ~ 2/3 PIP coupling).

    Parameters
    ----------
    pip_deg : ndarray of shape (...,), degrees

    Returns
    -------
    lo, hi : ndarray of shape (...,), degrees
    """
    pip = np.asarray(pip_deg, dtype=np.float64)
    lo = np.clip(0.35 * pip - 10.0, 0.0, 80.0)
    hi = np.clip(0.95 * pip + 15.0, 0.0, 80.0)
    return lo, hi


def clip_angles(angles_deg: np.ndarray) -> np.ndarray:
    """Clip joint angles (5, 4) to :data:`ANGLE_LIMITS_DEG` and the DIP-PIP coupling."""
    a = np.clip(np.asarray(angles_deg, dtype=np.float64), ANGLE_LIMITS_DEG[..., 0],
                ANGLE_LIMITS_DEG[..., 1])
    lo, hi = dip_limits(a[:4, 2])
    a[:4, 3] = np.clip(a[:4, 3], lo, hi)
    return a


@dataclass(frozen=True)
class HandShape:
    """One subject's hand.

    Attributes
    ----------
    name : str
        Subject id, ``'0'`` … ``'8'``.
    mcp_mm : ndarray of shape (5, 3)
        Finger roots in the hand frame (thumb: the CMC joint), mm.
    bones_mm : ndarray of shape (5, 3)
        Segment lengths root-to-next, next-to-next, last-to-tip per finger, mm.
    radii_mm : ndarray of shape (5, 4)
        Surface radius at each of the 4 finger joints (root … tip), mm.
    splay_deg : ndarray of shape (4,)
        Rest splay of index … little about the palm normal (positive towards the thumb).
    palm_radius_mm : float
        Half the palm thickness, mm.
    forearm_radius_mm : float
        Radius of each of the two forearm capsules at the wrist, mm.
    """

    name: str
    mcp_mm: np.ndarray
    bones_mm: np.ndarray
    radii_mm: np.ndarray
    splay_deg: np.ndarray
    palm_radius_mm: float
    forearm_radius_mm: float
    thumb_frame: np.ndarray = field(repr=False, default=None)

    @property
    def hand_length_mm(self) -> float:
        """Wrist to middle fingertip with the fingers straight, mm."""
        return float(np.linalg.norm(self.mcp_mm[1]) + self.bones_mm[1].sum())


# Base (scale 1) anthropometry, mm: adult hand length ~190 mm.
_BASE_MCP = np.array([[27.0, 84.0, 0.0], [8.0, 88.0, 0.0], [-10.0, 84.0, 0.0],
                      [-26.0, 76.0, 0.0], [20.0, 24.0, 7.0]])
_BASE_BONES = np.array([[44.0, 26.0, 23.0], [48.0, 30.0, 24.0], [45.0, 29.0, 24.0],
                        [36.0, 21.0, 21.0], [44.0, 32.0, 29.0]])
_BASE_RADII = np.array([[9.2, 8.6, 7.9, 7.3], [9.4, 8.8, 8.1, 7.5], [9.0, 8.4, 7.7, 7.2],
                        [8.2, 7.7, 7.2, 6.8], [12.0, 10.4, 9.7, 8.6]])
_BASE_SPLAY = np.array([7.0, 0.0, -7.0, -15.0])


def _thumb_frame() -> np.ndarray:
    """Thumb base frame (columns local x, y, z in the hand frame); y is the rest direction."""
    ty = np.array([0.62, 0.70, 0.36])
    ty /= np.linalg.norm(ty)
    tz = np.array([-0.62, 0.15, 0.77])
    tz -= ty * (tz @ ty)
    tz /= np.linalg.norm(tz)
    tx = np.cross(ty, tz)
    return np.stack([tx, ty, tz], axis=1)


def subject_shape(subject: int | str) -> HandShape:
    """Return the hand shape of subject ``0`` … ``8`` (fixed, independent of any seed).

    Subjects differ in overall size (hand length 170-200 mm), finger length ratios, finger widths
    and palm width.
    """
    s = int(subject)
    if not 0 <= s < NUM_SUBJECTS:
        raise ValueError(f'subject must be 0..{NUM_SUBJECTS - 1}, got {subject!r}')
    rng = np.random.default_rng(np.random.SeedSequence([0x5EED, s]))
    # Hand lengths spread evenly over 172-199 mm, shuffled by a fixed permutation.
    scale = (172.0 + 27.0 * ((s * 5) % NUM_SUBJECTS) / (NUM_SUBJECTS - 1)) / 190.0
    finger_ratio = 1.0 + rng.uniform(-0.06, 0.06)          # long- vs short-fingered
    per_finger = 1.0 + rng.uniform(-0.04, 0.04, size=(5, 1))
    width = 1.0 + rng.uniform(-0.10, 0.10)                  # palm width
    thick = 1.0 + rng.uniform(-0.06, 0.06)                  # finger/palm thickness
    mcp = _BASE_MCP.copy()
    mcp[:, 0] *= width
    mcp[:, 1] /= finger_ratio ** 0.5
    mcp *= scale
    bones = _BASE_BONES * scale * finger_ratio * per_finger
    # Keep the middle finger the reference for the hand length range.
    bones[1] = _BASE_BONES[1] * scale * finger_ratio
    radii = _BASE_RADII * np.clip(scale, 0.96, 1.05) * thick
    splay = _BASE_SPLAY + rng.uniform(-2.0, 2.0, size=4)
    return HandShape(name=str(s), mcp_mm=mcp, bones_mm=bones, radii_mm=radii, splay_deg=splay,
                     palm_radius_mm=float(12.5 * scale * thick),
                     forearm_radius_mm=float(21.0 * scale * thick), thumb_frame=_thumb_frame())


@dataclass
class HandPose:
    """A hand pose: joint angles, wrist angles and the hand's placement in the camera frame.

    Attributes
    ----------
    angles_deg : ndarray of shape (5, 4), float64, degrees
    wrist_deg : ndarray of shape (2,), float64, degrees
        Wrist flexion (palm towards forearm) and radial deviation; they orient the forearm.
    rotation : ndarray of shape (3, 3), float64
        Hand frame to camera optical frame.
    translation_mm : ndarray of shape (3,), float64
        Wrist position in the camera frame, mm.
    forearm_mm : float
        Forearm length drawn from the wrist, mm.
    """

    angles_deg: np.ndarray
    wrist_deg: np.ndarray = field(default_factory=lambda: np.zeros(2))
    rotation: np.ndarray = field(default_factory=lambda: np.diag([1.0, -1.0, -1.0]))
    translation_mm: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 500.0]))
    forearm_mm: float = 300.0


def _rx(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([o, z, z], -1), np.stack([z, c, -s], -1),
                     np.stack([z, s, c], -1)], -2)


def _rz(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1),
                     np.stack([z, z, o], -1)], -2)


def forward_kinematics(shape: HandShape, angles_deg: np.ndarray) -> np.ndarray:
    """Joint positions in the hand frame.

    Parameters
    ----------
    shape : HandShape
    angles_deg : ndarray of shape (5, 4), degrees

    Returns
    -------
    ndarray of shape (21, 3), float64, mm, hand frame, MSRA order.
    """
    a = np.radians(np.asarray(angles_deg, dtype=np.float64))
    joints = np.zeros((21, 3))
    splay = np.radians(np.append(shape.splay_deg, 0.0))
    base = np.repeat(np.eye(3)[None], 5, axis=0)
    base[4] = shape.thumb_frame
    # Bone k of finger f: B_f @ Rz(splay + abd) @ Rx(cumulative flexion) @ e_y.
    cum = np.cumsum(a[:, [0, 2, 3]], axis=1)                      # (5, 3)
    abd = splay + a[:, 1]
    rz = _rz(abd)
    ey = np.stack([np.zeros_like(cum), np.cos(cum), np.sin(cum)], axis=-1)  # (5, 3, 3)
    # Rz positive turns y towards -x; abduction is towards +x (thumb side), so negate x.
    dirs = np.einsum('fij,fkj->fki', rz, ey)
    dirs[:, :, 0] *= -1.0
    dirs = np.einsum('fij,fkj->fki', base, dirs)
    lengths = shape.bones_mm[:, :, None]
    pts = shape.mcp_mm[:, None, :] + np.cumsum(dirs * lengths, axis=1)   # (5, 3, 3)
    for f in range(5):
        joints[1 + 4 * f] = shape.mcp_mm[f]
        joints[2 + 4 * f:5 + 4 * f] = pts[f]
    return joints


def to_camera(pose: HandPose, points_hand: np.ndarray) -> np.ndarray:
    """Map hand-frame points (..., 3) to the camera optical frame, mm."""
    return points_hand @ pose.rotation.T + pose.translation_mm


def forearm_direction(wrist_deg: np.ndarray) -> np.ndarray:
    """Unit vector (3,) from the wrist along the forearm, hand frame."""
    flex, dev = np.radians(np.asarray(wrist_deg, dtype=np.float64))
    d = np.array([0.0, -1.0, 0.0])
    d = _rx(np.array(-flex)) @ d
    return _rz(np.array(dev)) @ d


#: Part ids of the surface primitives.
PART_HAND = 1
PART_FOREARM = 2


#: One tapered capsule: end points (3,) mm, their radii mm, and its part id.
_Capsule = tuple[np.ndarray, np.ndarray, float, float, int]


def _finger_capsules(shape: HandShape, j: np.ndarray) -> list[_Capsule]:
    """Three tapered phalanges per finger, on the joints ``j`` (21, 3) mm, hand frame.

    The tip joint is the skin tip, so the last capsule's end is pulled back by its radius.
    """
    capsules = []
    for f in range(5):
        idx = [1 + 4 * f + k for k in range(4)]
        r = shape.radii_mm[f]
        for k in range(3):
            a_pt, b_pt = j[idx[k]], j[idx[k + 1]]
            if k == 2:
                d = b_pt - a_pt
                b_pt = b_pt - d / max(np.linalg.norm(d), 1e-6) * r[3]
            capsules.append((a_pt, b_pt, r[k], r[k + 1], PART_HAND))
    return capsules


def _palm_capsules(shape: HandShape, j: np.ndarray) -> list[_Capsule]:
    """The palm on the joints ``j`` (21, 3) mm, hand frame: metacarpals from the carpus to each
    MCP, knuckle and carpal bars, the wrist flattened by two capsules along x, and the thenar
    eminence and web."""
    pr = shape.palm_radius_mm
    mcp = j[[1, 5, 9, 13]]
    xs = mcp[:, 0]
    carpus = np.stack([0.45 * xs + 1.0, np.full(4, 14.0), np.full(4, 1.5)], axis=1)
    capsules = [(carpus[k], mcp[k] - np.array([0.0, 2.0, 0.0]), pr * 1.02, pr * (0.92 - 0.04 * k),
                 PART_HAND) for k in range(4)]
    capsules += [(mcp[k], mcp[k + 1], pr * 0.85, pr * 0.8, PART_HAND) for k in range(3)]
    capsules.append((carpus[0], carpus[3], pr * 1.15, pr * 1.1, PART_HAND))
    fr = shape.forearm_radius_mm
    capsules.append((np.array([fr * 0.4, 4.0, 0.0]), carpus[0], fr * 0.78, pr, PART_HAND))
    capsules.append((np.array([-fr * 0.4, 4.0, 0.0]), carpus[3], fr * 0.78, pr, PART_HAND))
    capsules.append((j[17] + np.array([-4.0, -6.0, -2.0]), j[18], shape.radii_mm[4, 0] * 1.05,
                     shape.radii_mm[4, 1], PART_HAND))
    capsules.append((0.5 * (j[17] + j[18]), mcp[0] + np.array([-4.0, -14.0, 0.0]), pr * 0.75,
                     pr * 0.75, PART_HAND))
    return capsules


def _forearm_capsules(shape: HandShape, pose: HandPose) -> list[_Capsule]:
    """The forearm, hand frame: one round cone widening towards the elbow, cut into three
    pieces so that each piece's screen bounding box stays tight."""
    fr = shape.forearm_radius_mm
    d = forearm_direction(pose.wrist_deg)
    start = np.array([0.0, 2.0, 0.0]) + d * 2.0
    cuts = np.array([0.0, 0.2, 0.5, 1.0])
    radius = fr * (0.98 + 0.4 * cuts)
    return [(start + d * pose.forearm_mm * cuts[k], start + d * pose.forearm_mm * cuts[k + 1],
             radius[k], radius[k + 1], PART_FOREARM) for k in range(3)]


def hand_primitives(shape: HandShape, pose: HandPose,
                    joints_hand: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Surface of the hand and forearm as tapered capsules, in the camera frame.

    Parameters
    ----------
    shape : HandShape
    pose : HandPose
    joints_hand : ndarray of shape (21, 3), optional
        Precomputed :func:`forward_kinematics` output.

    Returns
    -------
    dict with ``pa``, ``pb`` (N, 3) float64 mm endpoints, ``ra``, ``rb`` (N,) float64 mm radii and
    ``part`` (N,) int (:data:`PART_HAND` or :data:`PART_FOREARM`): the fingers' capsules, then
    the palm's, then the forearm's.
    """
    j = forward_kinematics(shape, pose.angles_deg) if joints_hand is None else joints_hand
    capsules = _finger_capsules(shape, j) + _palm_capsules(shape, j) + _forearm_capsules(shape,
                                                                                          pose)
    pa, pb, ra, rb, part = zip(*capsules)
    return {'pa': to_camera(pose, np.array(pa)), 'pb': to_camera(pose, np.array(pb)),
            'ra': np.array(ra), 'rb': np.array(rb), 'part': np.array(part, dtype=np.int8)}
