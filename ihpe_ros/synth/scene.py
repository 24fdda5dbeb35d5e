# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""What a live camera sees besides the hand: the torso and head behind it (150-600 mm behind, as
in the SR305 frames of ``../shared/real``), a table below, a ball, a far wall."""

from __future__ import annotations

import numpy as np

from ihpe_ros.camera import Intrinsics
from ihpe_ros.synth.render import RenderBuffers, render_plane, render_primitives

__all__ = ['PART_BODY', 'PART_OBJECT', 'PART_TABLE', 'PART_WALL', 'render_scene']

PART_BODY = 3
PART_TABLE = 4
PART_OBJECT = 5
PART_WALL = 6


def render_scene(intr: Intrinsics, buffers: RenderBuffers, hand_centre_mm: np.ndarray,
                 rng: np.random.Generator, body: bool = True, table: bool | None = None,
                 ball: bool | None = None, wall: bool | None = None) -> RenderBuffers:
    """Add a torso 300-600 mm behind the hand, maybe a table, a ball and a wall (in place).

    The table is left out when it would lie above the camera (then it would hide the hand).

    Parameters
    ----------
    intr : Intrinsics
    buffers : RenderBuffers
        Buffers that already hold the hand.
    hand_centre_mm : ndarray of shape (3,)
        Palm centre, camera frame, mm.
    rng : numpy Generator
    body, table, ball, wall : bool or None
        None = random (table 50 %, ball 35 %, wall 15 %).
    """
    c = np.asarray(hand_centre_mm, dtype=np.float64)
    table = rng.random() < 0.5 if table is None else table
    ball = rng.random() < 0.35 if ball is None else ball
    wall = rng.random() < 0.15 if wall is None else wall
    if body:
        # Torso: a wide vertical round cone (chest), shoulders and a head above it.
        behind = rng.uniform(150.0, 600.0)
        zc = c[2] + behind
        xc = c[0] + rng.uniform(-150.0, 150.0)
        top = c[1] - rng.uniform(50.0, 250.0)
        r = rng.uniform(150.0, 190.0)
        pa = np.array([[xc, top + 0.6 * r, zc + r], [xc - 1.1 * r, top, zc + 0.5 * r],
                       [xc, top - 0.9 * r, zc + 0.3 * r]])
        pb = np.array([[xc, top + 1200.0, zc + r], [xc + 1.1 * r, top, zc + 0.5 * r],
                       [xc, top - 1.3 * r, zc + 0.3 * r]])
        ra = np.array([r, 0.45 * r, 0.5 * r])
        rb = np.array([r * 1.05, 0.45 * r, 0.45 * r])
        render_primitives(intr, pa, pb, ra, rb, np.full(3, PART_BODY, np.int8), buffers)
    if table:
        # Horizontal (slightly tilted) plane 80-350 mm below the hand, ending at a far edge.
        below = c[1] + rng.uniform(80.0, 350.0)
        tilt = np.radians(rng.normal(0.0, 4.0))
        n = np.array([0.0, np.cos(tilt), np.sin(tilt)])
        far = c[2] + rng.uniform(100.0, 900.0)
        height = float(n @ np.array([0.0, below, c[2]]))
        # Only a table the camera looks down on: with the camera below its top, the camera
        # would see its underside, and the hand above it would be hidden (in 2 of 204 live-like
        # frames, wholly). The draws above are made either way, so no other frame changes.
        if height > 0.0:
            render_plane(intr, buffers, n, height, PART_TABLE, (100.0, far))
    if ball:
        r = rng.uniform(30.0, 70.0)
        side = rng.choice([-1.0, 1.0])
        centre = c + np.array([side * rng.uniform(150.0, 300.0), rng.uniform(-60.0, 160.0),
                               rng.uniform(0.0, 250.0)])
        p = centre[None]
        render_primitives(intr, p, p.copy(), np.array([r]), np.array([r]),
                          np.array([PART_OBJECT], np.int8), buffers)
    if wall:
        d = c[2] + rng.uniform(1200.0, 3000.0)
        yaw = np.radians(rng.normal(0.0, 15.0))
        n = np.array([np.sin(yaw), 0.0, np.cos(yaw)])
        render_plane(intr, buffers, n, float(d * n[2]), PART_WALL)
    return buffers
