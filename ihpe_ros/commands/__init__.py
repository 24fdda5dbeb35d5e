# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Subcommands of the ``ihpe-ros`` tool: one module each (``HELP``, ``add_arguments``, ``run``).

A command module imports only the standard library at module level, so that ``ihpe-ros --help``
stays fast; heavy imports happen inside ``run``.
"""

from __future__ import annotations

import argparse


def add_synthetic_view_arguments(parser: argparse.ArgumentParser) -> None:
    """``--scene`` and ``--cameras``: how synthetic frames are rendered (train, evaluate).

    ``parser`` may also be an argument group of a parser.
    """
    parser.add_argument('--scene', action='store_true',
                        help='synthetic: render a body, table and objects behind the hand')
    parser.add_argument('--cameras', default='msra', choices=('msra', 'realsense', 'both'),
                        help='synthetic: the 320x240 MSRA camera, random 640x480 RealSense-like '
                             'cameras, or half of the frames each (default msra)')
