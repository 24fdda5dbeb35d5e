# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Subcommands of the ``ihpe-ros`` tool: one module each (``HELP``, ``add_arguments``, ``run``).

A command module imports only the standard library at module level, so that ``ihpe-ros --help``
stays fast; heavy imports happen inside ``run``.
"""

from __future__ import annotations

import argparse
import math
from typing import Any, Callable


def add_synthetic_view_arguments(parser: argparse.ArgumentParser) -> None:
    """``--scene`` and ``--cameras``: how synthetic frames are rendered (train, evaluate).

    ``parser`` may also be an argument group of a parser.
    """
    parser.add_argument('--scene', action='store_true',
                        help='synthetic: render a body, table and objects behind the hand')
    parser.add_argument('--cameras', default='msra', choices=('msra', 'realsense', 'both'),
                        help='synthetic: the 320x240 MSRA camera, random 640x480 RealSense-like '
                             'cameras, or half of the frames each (default msra)')


def _checked(parse: Callable[[str], Any], accept: Callable[[Any], bool], expected: str,
             name: str, doc: str) -> Callable[[str], Any]:
    """An argparse type: ``parse`` the text, keep the value if ``accept`` it, else a usage error
    saying what was ``expected``."""
    def check(text: str) -> Any:
        try:
            value = parse(text)
        except ValueError:
            value = None
        if value is None or not accept(value):
            raise argparse.ArgumentTypeError(f'expected {expected}, got {text!r}')
        return value

    check.__name__ = check.__qualname__ = name
    check.__doc__ = doc
    return check


positive_int = _checked(int, lambda v: v >= 1, 'an integer >= 1', 'positive_int',
                        'An argparse type: an integer >= 1 (forest sizes, counts).')
nonnegative_int = _checked(int, lambda v: v >= 0, 'an integer >= 0', 'nonnegative_int',
                           'An argparse type: an integer >= 0 (counts where 0 turns a step off).')
positive_number = _checked(float, lambda v: math.isfinite(v) and v > 0.0, 'a finite number > 0',
                           'positive_number',
                           'An argparse type: a finite number > 0 (strengths, scales).')
seconds = _checked(float, lambda v: math.isfinite(v) and v >= 0.0, 'a finite number >= 0',
                   'seconds', 'An argparse type: a finite number of seconds >= 0.')
fraction = _checked(float, lambda v: 0.0 <= v <= 1.0, 'a number from 0 to 1', 'fraction',
                    'An argparse type: a number from 0 to 1.')


def image_side(text: str) -> int:
    """An argparse type: an image width or height, 1 to 4096 pixels (what the readers take)."""
    value = positive_int(text)
    if value > 4096:
        raise argparse.ArgumentTypeError(f'expected 1 to 4096 pixels, got {text!r}')
    return value


def refuse_overwrites(inputs: dict[str, str], outputs: dict[str, str | None]) -> None:
    """Raise IhpeError when an output path names an input or another output.

    Parameters
    ----------
    inputs : dict
        Path -> what it is (``'the input image'``); paths compared once resolved.
    outputs : dict
        Option -> path (None or '' when not given), in the order they are checked.
    """
    import os

    from ihpe_ros.errors import IhpeError

    taken = {os.path.realpath(path): label for path, label in inputs.items() if path}
    for option, path in outputs.items():
        if not path:
            continue
        clash = taken.get(os.path.realpath(path))
        if clash is not None:
            raise IhpeError(f'{option} {path!r} would overwrite {clash}')
        taken[os.path.realpath(path)] = f'the {option} output'
