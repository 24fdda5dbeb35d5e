# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Scripted hand motions at a fixed frame rate: a pinch-and-release click, a two-finger zoom and
a wave, with smooth (cosine-eased) interpolation between key poses and a slow drift of the hand.

Each script yields :class:`SequenceFrame` items (pose + the phase it is in) and a list of phase
events for the sidecar ``*.script.json``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ihpe_ros.synth.hand import HandPose, HandShape, clip_angles, forward_kinematics
from ihpe_ros.synth.poses import click_key_angles, view_rotation, zoom_key_angles

__all__ = ['KINDS', 'SequenceFrame', 'script_sequence']

KINDS = ('click', 'zoom', 'wave')


@dataclass
class SequenceFrame:
    """One frame of a scripted motion.

    Attributes
    ----------
    t_s : float
        Time since the start, seconds.
    pose : HandPose
    phase : str
        Name of the scripted phase the frame is in.
    """

    t_s: float
    pose: HandPose
    phase: str


def _ease(x: np.ndarray | float) -> np.ndarray | float:
    """Cosine ease-in/out on [0, 1]."""
    return 0.5 - 0.5 * np.cos(np.pi * np.clip(x, 0.0, 1.0))


def _interp_keys(t: float, keys: list[tuple[float, np.ndarray]]) -> np.ndarray:
    """Eased interpolation of key values at time ``t`` (keys sorted by time)."""
    if t <= keys[0][0]:
        return keys[0][1]
    for (t0, a0), (t1, a1) in zip(keys[:-1], keys[1:]):
        if t <= t1:
            w = _ease((t - t0) / max(t1 - t0, 1e-9))
            return a0 + (a1 - a0) * w
    return keys[-1][1]


def _click_keys(shape: HandShape, seconds: float, rng: np.random.Generator):
    # Ready-to-click: index and thumb ~50-60 mm apart, halfway between wide open and closed.
    open_a, closed = click_key_angles(shape)
    n_clicks = max(2, int(seconds // 1.4))
    keys = [(0.0, open_a)]
    events = []
    period = seconds / (n_clicks + 0.5)
    for k in range(n_clicks):
        start = 0.35 * period + k * period + rng.uniform(-0.05, 0.05)
        close_t = start + 0.25
        open_t = close_t + 0.18 + rng.uniform(0.0, 0.1)
        keys += [(start, open_a), (close_t, closed), (open_t, closed),
                 (open_t + 0.25, open_a)]
        events += [{'event': 'pinch_start', 't_s': start},
                   {'event': 'pinch_closed', 't_s': close_t},
                   {'event': 'pinch_release', 't_s': open_t},
                   {'event': 'pinch_open', 't_s': open_t + 0.25}]
    keys.append((seconds, open_a))
    return keys, events


def _zoom_keys(shape: HandShape, seconds: float, rng: np.random.Generator):
    # Index and thumb stay straight (well inside the stretched rule all along) and the other
    # three fingers folded, as the zoom gesture asks; the spread between the two tips changes
    # with the index's and the thumb's abduction only (about 75 mm -> 165 mm -> 75 mm).
    small, large = zoom_key_angles()
    t0, t1, t2, t3 = 0.1 * seconds, 0.45 * seconds, 0.55 * seconds, 0.9 * seconds
    keys = [(0.0, small), (t0, small), (t1, large), (t2, large), (t3, small), (seconds, small)]
    events = [{'event': 'spread_start', 't_s': t0}, {'event': 'spread_end', 't_s': t1},
              {'event': 'close_start', 't_s': t2}, {'event': 'close_end', 't_s': t3}]
    return keys, events


def _wave_keys(shape: HandShape, seconds: float, rng: np.random.Generator):
    open_a = np.zeros((5, 4))
    open_a[:4] = [[5.0, 8.0, 5.0, 3.0], [5.0, 0.0, 5.0, 3.0], [5.0, -6.0, 5.0, 3.0],
                  [5.0, -12.0, 5.0, 3.0]]
    open_a[4] = [-5.0, 8.0, 5.0, 5.0]
    return [(0.0, open_a), (seconds, open_a)], [{'event': 'wave_start', 't_s': 0.0},
                                                 {'event': 'wave_end', 't_s': seconds}]


def script_sequence(kind: str, shape: HandShape, seconds: float, fps: float,
                    rng: np.random.Generator, distance_mm: float = 450.0,
                    yaw_deg: float | None = None) -> tuple[list[SequenceFrame], list[dict]]:
    """Frames and phase events of a scripted motion.

    Parameters
    ----------
    kind : {'click', 'zoom', 'wave'}
    shape : HandShape
    seconds, fps : float
    rng : numpy Generator
    distance_mm : float
        Depth of the palm centre, mm.
    yaw_deg : float, optional
        Mean yaw of the hand about the camera's vertical, degrees (0: palm towards the camera;
        drawn within +-20 of it). Default 25 for click and zoom (the hand turned a little, as
        when pointing at a screen beside the camera), 0 for the wave.

    Returns
    -------
    frames : list of SequenceFrame
    events : list of dict
        ``{'event': name, 't_s': seconds}`` in time order (zoom adds ``spread_mm`` per event).
    """
    if kind not in KINDS:
        raise ValueError(f'unknown sequence kind {kind!r}; expected one of {KINDS}')
    keys, events = {'click': _click_keys, 'zoom': _zoom_keys, 'wave': _wave_keys}[kind](
        shape, seconds, rng)
    n = int(round(seconds * fps))
    if yaw_deg is None:
        yaw_deg = 0.0 if kind == 'wave' else 25.0
    yaw0 = rng.uniform(-20.0, 20.0) + float(yaw_deg)
    pitch0 = rng.uniform(10.0, 30.0)     # hand held out towards the camera (see sample_view)
    roll0 = rng.uniform(-15.0, 15.0)
    centre0 = np.array([rng.uniform(-40.0, 40.0), rng.uniform(-20.0, 30.0), distance_mm])
    wrist = np.array([rng.uniform(-10.0, 10.0), rng.uniform(-5.0, 5.0)])
    palm_centre = np.array([0.0, 0.5 * shape.mcp_mm[1, 1], 0.0])
    frames = []
    for i in range(n):
        t = i / fps
        angles = clip_angles(_interp_keys(t, keys))
        drift = np.array([8.0 * np.sin(0.9 * t), 5.0 * np.sin(1.3 * t + 1.0),
                          10.0 * np.sin(0.7 * t + 2.0)])
        yaw, roll = yaw0 + 4.0 * np.sin(0.8 * t), roll0 + 3.0 * np.sin(1.1 * t)
        if kind == 'wave':
            drift[0] += 110.0 * np.sin(2.0 * np.pi * t / 1.2)
            roll += 22.0 * np.sin(2.0 * np.pi * t / 1.2 + 0.4)
        rotation = view_rotation(yaw, pitch0, roll)
        centre = centre0 + drift
        pose = HandPose(angles_deg=angles, wrist_deg=wrist, rotation=rotation,
                        translation_mm=centre - rotation @ palm_centre, forearm_mm=380.0)
        phase = 'idle'
        for ev in events:
            if ev['t_s'] <= t:
                phase = ev['event']
        frames.append(SequenceFrame(t_s=t, pose=pose, phase=phase))
    if kind == 'zoom':
        for ev in events:
            k = min(n - 1, int(round(ev['t_s'] * fps)))
            j = forward_kinematics(shape, frames[k].pose.angles_deg)
            ev['spread_mm'] = round(float(np.linalg.norm(j[4] - j[20])), 1)
    return frames, events
