# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Subcommands of the ``ihpe-ros`` tool: one module each (``HELP``, ``add_arguments``, ``run``).

A command module imports only the standard library at module level, so that ``ihpe-ros --help``
stays fast; heavy imports happen inside ``run``.
"""

from __future__ import annotations

import argparse
import math


def add_synthetic_view_arguments(parser: argparse.ArgumentParser) -> None:
    """``--scene`` and ``--cameras``: how synthetic frames are rendered (train, evaluate).

    ``parser`` may also be an argument group of a parser.
    """
    parser.add_argument('--scene', action='store_true',
                        help='synthetic: render a body, table and objects behind the hand')
    parser.add_argument('--cameras', default='msra', choices=('msra', 'realsense', 'both'),
                        help='synthetic: the 320x240 MSRA camera, random 640x480 RealSense-like '
                             'cameras, or half of the frames each (default msra)')


def positive_int(text: str) -> int:
    """An argparse type: an integer >= 1 (forest sizes, counts)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected an integer >= 1, got {text!r}') from None
    if value < 1:
        raise argparse.ArgumentTypeError(f'expected an integer >= 1, got {text!r}')
    return value


def nonnegative_int(text: str) -> int:
    """An argparse type: an integer >= 0 (counts where 0 turns a step off)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected an integer >= 0, got {text!r}') from None
    if value < 0:
        raise argparse.ArgumentTypeError(f'expected an integer >= 0, got {text!r}')
    return value


def positive_number(text: str) -> float:
    """An argparse type: a finite number > 0 (strengths, scales)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected a finite number > 0, got {text!r}') from None
    if not (math.isfinite(value) and value > 0.0):
        raise argparse.ArgumentTypeError(f'expected a finite number > 0, got {text!r}')
    return value


def seconds(text: str) -> float:
    """An argparse type: a finite number of seconds >= 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected a finite number >= 0, got {text!r}') from None
    if not (math.isfinite(value) and value >= 0.0):
        raise argparse.ArgumentTypeError(f'expected a finite number >= 0, got {text!r}')
    return value


def fraction(text: str) -> float:
    """An argparse type: a number from 0 to 1."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected a number from 0 to 1, got {text!r}') from None
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f'expected a number from 0 to 1, got {text!r}')
    return value


def image_side(text: str) -> int:
    """An argparse type: an image width or height, 1 to 4096 pixels (what the readers take)."""
    value = positive_int(text)
    if value > 4096:
        raise argparse.ArgumentTypeError(f'expected 1 to 4096 pixels, got {text!r}')
    return value

