# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""The README's live-like held-out set, shared by the tools that measure on it.

Frames of subject 8 with a body, table and objects behind the hand, from both cameras (as
``ihpe-ros evaluate --synthetic --scene --cameras both``); ``--seed 8008`` and ``--seed 9009``
are the README's two sets.
"""

from __future__ import annotations

import argparse
from collections.abc import Iterator

from ihpe_ros.commands.train import parse_subjects
from ihpe_ros.frames import LabelledFrame
from ihpe_ros.synth import generate_camera_mix


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``--subjects``, ``--frames-per-gesture``, ``--seed`` and ``--models``."""
    parser.add_argument('--subjects', default='8')
    parser.add_argument('--frames-per-gesture', type=int, default=12)
    parser.add_argument('--seed', type=int, default=8008)
    parser.add_argument('--models', default=None, help='model folder (default: the shipped one)')


def frames(args: argparse.Namespace) -> Iterator[LabelledFrame]:
    """The set the parsed arguments name, rendered as it is iterated."""
    rendered, _ = generate_camera_mix(parse_subjects(args.subjects), args.frames_per_gesture,
                                      args.seed, cameras='both', scene=True)
    return rendered
