# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Poses: the 17 MSRA15 gestures as angle templates, random poses, viewpoints, the stretched rule.

Stretched rule
--------------
A finger is *stretched out* when its joints are near-collinear and extended, decided from the
joint angles only:

* index, middle, ring, little: ``mcp_flex + pip_flex + dip_flex < 35°`` (MCP abduction is
  irrelevant; hyperextension counts as flexion of its absolute size);
* thumb: ``|mcp_flex| + |ip_flex| < 35°`` **and** ``cmc_flex < 25°`` (a straight thumb laid across
  the palm is not stretched out).

With total flexion under 35° the tip lies at least ~0.93 of the finger length from the root, so
the finger sticks out of the palm's silhouette where a contour-based detector sees it.

Gestures
--------
Our reading of the MSRA15 gesture names: ``1`` index; ``2`` index+middle; ``3`` thumb+index+middle;
``4`` four fingers; ``5`` open hand; ``6`` thumb touches little, three fingers out; ``7`` thumb
touches ring; ``8`` thumb touches middle; ``9`` thumb touches index (OK); ``I`` little; ``IP``
index+little; ``L`` thumb+index; ``MP`` middle+little; ``RP`` ring+little; ``T`` thumb only;
``TIP`` thumb+index+little; ``Y`` thumb+little.

Besides these, the two poses the gestures node reads (:data:`HMI_GESTURES`): ``click``, a
thumb-index pinch anywhere between touching and ~50 mm open with the other three fingers relaxed,
and ``zoom``, index and thumb straight at any spread with the other three folded. They are the
key poses of the scripted click and zoom sequences (:mod:`ihpe_ros.synth.sequences`), which
``ihpe-ros train --gestures all`` adds to the training set (measured in the README: within a
retrain's noise, so the shipped models keep the 17).
"""

from __future__ import annotations

import numpy as np

from ihpe_ros.synth.hand import (
    ANGLE_LIMITS_DEG,
    HandPose,
    HandShape,
    clip_angles,
    forward_kinematics,
)

__all__ = [
    'ALL_GESTURES',
    'GESTURES',
    'HMI_GESTURES',
    'click_key_angles',
    'hmi_angles',
    'zoom_key_angles',
    'STRETCH_FLEX_DEG',
    'gesture_angles',
    'pinch_angles',
    'random_angles',
    'sample_view',
    'stretched_from_angles',
    'vary_angles',
]

GESTURES = ('1', '2', '3', '4', '5', '6', '7', '8', '9', 'I', 'IP', 'L', 'MP', 'RP', 'T',
            'TIP', 'Y')
#: The gestures node's poses, drawn between their sequence's key poses (see the module docstring).
HMI_GESTURES = ('click', 'zoom')
#: Every gesture the synthetic engine renders; a gesture's index here seeds its frames.
ALL_GESTURES = GESTURES + HMI_GESTURES
#: Total flexion (degrees) under which a finger counts as stretched out.
STRETCH_FLEX_DEG = 35.0
#: CMC flexion (degrees) under which a straight thumb counts as stretched out.
THUMB_CMC_STRETCH_DEG = 25.0

# Finger states: angles [mcp_flex, mcp_abd, pip, dip] for fingers.
_OUT = np.array([5.0, 0.0, 5.0, 3.0])
_FOLD = np.array([80.0, 0.0, 100.0, 60.0])
_HALF = np.array([45.0, 0.0, 55.0, 35.0])
# Thumb: [cmc_flex, cmc_abd, mcp, ip].
_T_OUT = np.array([-5.0, 8.0, 5.0, 5.0])
_T_FOLD = np.array([45.0, 5.0, 45.0, 45.0])     # tucked over the folded fingers
_T_SIDE = np.array([15.0, 0.0, 20.0, 20.0])      # alongside the index

# (index, middle, ring, little, thumb) with 'o' out, 'f' folded, 'p' pinching the thumb.
_TEMPLATES = {
    '1': 'offfF', '2': 'oofff', '3': 'ooffo', '4': 'ooooF', '5': 'ooooo', '6': 'ooopP',
    '7': 'oopoP', '8': 'opooP', '9': 'poooP', 'I': 'fffoF', 'IP': 'offoF', 'L': 'offfo',
    'MP': 'fofoF', 'RP': 'ffooF', 'T': 'ffffo', 'TIP': 'offoo', 'Y': 'fffoo',
}
_SPREAD = np.array([8.0, 0.0, -6.0, -12.0])


def gesture_angles(shape: HandShape, gesture: str) -> np.ndarray:
    """Template joint angles (5, 4), degrees, of an MSRA15 gesture for one subject.

    Pinch gestures (6-9) are solved by inverse kinematics so that the two tips touch.
    """
    if gesture not in _TEMPLATES:
        raise ValueError(f'unknown gesture {gesture!r}; expected one of {GESTURES}')
    code = _TEMPLATES[gesture]
    a = np.zeros((5, 4))
    for f in range(4):
        a[f] = {'o': _OUT, 'f': _FOLD, 'p': _HALF}[code[f]]
        if code[f] == 'o':
            a[f, 1] = _SPREAD[f]
    thumb = code[4]
    if thumb == 'o':
        a[4] = _T_OUT
    elif thumb == 'P':
        a[4] = _T_SIDE
    elif code[:4].count('o') >= 3:
        a[4] = np.array([50.0, 0.0, 20.0, 15.0])   # straight thumb across the palm (gesture 4)
    else:
        a[4] = _T_FOLD
    a = clip_angles(a)
    if 'p' in code:
        a = pinch_angles(shape, a, code.index('p'))
    return a


# Relaxed (partly folded) middle, ring and little fingers for pointing-style gestures.
_RELAXED = np.array([[60.0, 0.0, 80.0, 50.0], [65.0, 0.0, 85.0, 55.0], [70.0, 0.0, 90.0, 60.0]])
# Middle, ring and little folded into the palm (the MSRA templates' folded finger).
_FOLDED = np.array([[80.0, 0.0, 100.0, 60.0]] * 3)


def click_key_angles(shape: HandShape) -> tuple[np.ndarray, np.ndarray]:
    """Key poses (5, 4) degrees of a click: ``(ready, closed)``.

    ``closed``: thumb and index tips touching, the other three fingers relaxed; ``ready``: halfway
    from there to a loosely open index and thumb (tips ~50-60 mm apart).
    """
    open_a = np.zeros((5, 4))
    open_a[0] = [20.0, 5.0, 25.0, 12.0]
    open_a[1:4] = _RELAXED
    open_a[4] = [-5.0, 20.0, 5.0, 5.0]
    closed = pinch_angles(shape, open_a, 0)
    return clip_angles(closed + 0.5 * (open_a - closed)), closed


def zoom_key_angles() -> tuple[np.ndarray, np.ndarray]:
    """Key poses (5, 4) degrees of a zoom: ``(small, large)`` spread of the straight index and
    thumb (tips ~75 and ~165 mm apart), the other three fingers folded."""
    small = np.zeros((5, 4))
    small[0] = [5.0, 12.0, 5.0, 3.0]
    small[1:4] = _FOLDED
    small[4] = [-5.0, -5.0, 5.0, 5.0]
    large = small.copy()
    large[0, 1] = -12.0
    large[4, 1] = 40.0
    return clip_angles(small), clip_angles(large)


def hmi_angles(shape: HandShape, gesture: str, rng: np.random.Generator) -> np.ndarray:
    """Angles (5, 4) degrees of an :data:`HMI_GESTURES` pose at a random phase of its motion.

    ``click``: between closed and 1.2 times the way to ready (closed a third of the time, as a
    click holds it); ``zoom``: anywhere between the small and the large spread.
    """
    if gesture == 'click':
        ready, closed = click_key_angles(shape)
        w = 0.0 if rng.random() < 1 / 3 else rng.uniform(0.0, 1.2)
        return clip_angles(closed + w * (ready - closed))
    if gesture == 'zoom':
        small, large = zoom_key_angles()
        return clip_angles(small + rng.uniform(0.0, 1.0) * (large - small))
    raise ValueError(f'unknown HMI gesture {gesture!r}; expected one of {HMI_GESTURES}')


def _tip_gap(shape: HandShape, a: np.ndarray, finger: int) -> np.ndarray:
    j = forward_kinematics(shape, a)
    tip_f = j[4 + 4 * finger]
    tip_t = j[20]
    return tip_f - tip_t


def pinch_angles(shape: HandShape, angles_deg: np.ndarray, finger: int,
                 gap_mm: float | None = None, iterations: int = 40) -> np.ndarray:
    """Adjust the thumb and one finger so that their tips touch (or stand ``gap_mm`` apart).

    Damped least squares on the thumb's four angles and the finger's MCP/PIP/DIP flexion, within
    the joint limits.

    Parameters
    ----------
    shape : HandShape
    angles_deg : ndarray of shape (5, 4), starting angles, degrees
    finger : int
        0 index … 3 little.
    gap_mm : float, optional
        Target distance between the tip *centres*; default: the two tip radii (skin contact).

    Returns
    -------
    ndarray of shape (5, 4), degrees
    """
    if gap_mm is None:
        gap_mm = 0.8 * (shape.radii_mm[finger, 3] + shape.radii_mm[4, 3])
    a = clip_angles(angles_deg)
    free = [(4, 0), (4, 1), (4, 2), (4, 3), (finger, 0), (finger, 2)]
    for _ in range(iterations):
        g = _tip_gap(shape, a, finger)
        dist = np.linalg.norm(g)
        # Residual: the gap vector minus its target length along the same direction.
        res = g - g / max(dist, 1e-6) * gap_mm
        if np.linalg.norm(res) < 0.3:
            break
        jac = np.zeros((3, len(free)))
        for k, (f, i) in enumerate(free):
            b = a.copy()
            b[f, i] += 1.0
            if f == finger and i == 2:
                b[f, 3] += 2.0 / 3.0
            gb = _tip_gap(shape, b, finger)
            jac[:, k] = (gb - gb / max(np.linalg.norm(gb), 1e-6) * gap_mm) - res
        step = -np.linalg.solve(jac.T @ jac + 4.0 * np.eye(len(free)), jac.T @ res)
        step = np.clip(step, -10.0, 10.0)
        for k, (f, i) in enumerate(free):
            a[f, i] += step[k]
            if f == finger and i == 2:
                a[f, 3] += step[k] * 2.0 / 3.0
        a = clip_angles(a)
    return a


def stretched_from_angles(angles_deg: np.ndarray) -> np.ndarray:
    """Stretched-out flags (5,) bool from joint angles (5, 4), by the module docstring's rule."""
    a = np.asarray(angles_deg, dtype=np.float64)
    flex = np.abs(a[:4, 0]) + np.abs(a[:4, 2]) + np.abs(a[:4, 3])
    out = np.zeros(5, dtype=bool)
    out[:4] = flex < STRETCH_FLEX_DEG
    out[4] = (abs(a[4, 2]) + abs(a[4, 3]) < STRETCH_FLEX_DEG) and a[4, 0] < THUMB_CMC_STRETCH_DEG
    return out


def vary_angles(angles_deg: np.ndarray, rng: np.random.Generator,
                sigma_deg: float = 6.0) -> np.ndarray:
    """Natural per-frame variation around a template: Gaussian jitter, clipped to the limits.

    Stretched fingers get a smaller jitter on flexion so that the gesture stays recognisable.
    """
    a = np.asarray(angles_deg, dtype=np.float64).copy()
    out = stretched_from_angles(a)
    jitter = rng.normal(0.0, sigma_deg, size=(5, 4))
    jitter[:, 1] *= 0.6
    jitter[out] *= 0.5
    a += jitter
    a[:4, 3] += 0.5 * jitter[:4, 2]
    return clip_angles(a)


def random_angles(rng: np.random.Generator) -> np.ndarray:
    """A free random pose within the limits: each finger's curl drawn independently."""
    a = np.zeros((5, 4))
    for f in range(4):
        curl = rng.choice([0.0, rng.uniform(0.0, 1.0), 1.0], p=[0.35, 0.4, 0.25])
        a[f, 0] = curl * 85.0 + rng.normal(0, 8)
        a[f, 2] = curl * 100.0 + rng.normal(0, 8)
        a[f, 3] = a[f, 2] * 0.66 + rng.normal(0, 6)
        a[f, 1] = rng.uniform(*ANGLE_LIMITS_DEG[f, 1]) * 0.8
    lo, hi = ANGLE_LIMITS_DEG[4, :, 0], ANGLE_LIMITS_DEG[4, :, 1]
    a[4] = rng.uniform(lo, hi)
    return clip_angles(a)


def _rot(axis: np.ndarray, angle_rad: float) -> np.ndarray:
    axis = axis / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle_rad) * k + (1 - np.cos(angle_rad)) * (k @ k)


#: Hand frame -> camera frame with the palm facing the camera and the fingers pointing up.
PALM_TO_CAMERA = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])


def view_rotation(yaw_deg: float, pitch_deg: float, roll_deg: float) -> np.ndarray:
    """Hand-to-camera rotation (3, 3).

    ``yaw`` turns the hand about its own long axis (0 = palm to the camera, 180 = back),
    ``pitch`` tilts the fingers towards (+) or away from the camera, ``roll`` turns the hand in
    the image plane (0 = fingers up, forearm entering from the bottom).
    """
    r_yaw = _rot(np.array([0.0, 1.0, 0.0]), np.radians(yaw_deg))
    r_pitch = _rot(np.array([1.0, 0.0, 0.0]), np.radians(pitch_deg))
    r_roll = _rot(np.array([0.0, 0.0, 1.0]), np.radians(roll_deg))
    return r_roll @ r_pitch @ PALM_TO_CAMERA @ r_yaw


def sample_view(rng: np.random.Generator) -> tuple[float, float, float]:
    """Draw (yaw, pitch, roll) degrees like MSRA15's and a live camera's viewpoints.

    Palm-facing (60 %) or back-facing (40 %) with yaw ~ N(0, 35°) clipped to ±90° (so side
    views occur but are rarer), pitch ~ N(25°, 18°) clipped to [-10°, 70°], image-plane roll
    within ±95° of fingers-up (the forearm comes from the bottom or the sides).

    The pitch leans towards the camera: a person in front of a camera (MSRA15's capture, a desk
    or a robot's HMI) holds the hand out towards it, so the forearm recedes behind the hand; a
    forearm much nearer to the camera than the hand is rare in such use. MSRA15's own viewpoint
    statistics (Sun et al., CVPR 2015) span pitch -10° to 90° the same way.
    """
    yaw = float(np.clip(rng.normal(0.0, 35.0), -90.0, 90.0))
    yaw += 180.0 if rng.random() < 0.4 else 0.0
    pitch = float(np.clip(rng.normal(25.0, 18.0), -10.0, 70.0))
    roll = rng.uniform(-95.0, 95.0) if rng.random() < 0.8 else rng.normal(0.0, 20.0)
    return float(yaw), pitch, float(roll)


def place_hand(shape: HandShape, angles_deg: np.ndarray, rotation: np.ndarray,
               centre_mm: np.ndarray, rng: np.random.Generator) -> HandPose:
    """A :class:`HandPose` whose palm centre sits at ``centre_mm`` (camera frame)."""
    palm_centre = np.array([0.0, 0.5 * shape.mcp_mm[1, 1], 0.0])
    translation = np.asarray(centre_mm, dtype=np.float64) - rotation @ palm_centre
    wrist = np.array([rng.normal(0.0, 15.0), rng.normal(0.0, 8.0)])
    return HandPose(angles_deg=np.asarray(angles_deg, dtype=np.float64), wrist_deg=wrist,
                    rotation=rotation, translation_mm=translation,
                    forearm_mm=float(rng.uniform(260.0, 420.0)))
