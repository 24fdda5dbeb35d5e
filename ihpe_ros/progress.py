# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""A tiny progress bar for long runs: rate and time left on stderr, one final line when piped."""

from __future__ import annotations

import sys
import time
from typing import TextIO

__all__ = ['Progress', 'format_seconds']


def format_seconds(seconds: float) -> str:
    """``'1:02:03'``, ``'2:03'`` or ``'?'`` for a duration in seconds."""
    if seconds != seconds or seconds in (float('inf'), float('-inf')) or seconds < 0:
        return '?'
    s = int(round(seconds))
    h, rem = divmod(s, 3600)
    m, s = divmod(rem, 60)
    return f'{h}:{m:02d}:{s:02d}' if h else f'{m}:{s:02d}'


class Progress:
    """Progress of ``total`` items, drawn on ``stream`` (stderr) as a bar with rate and ETA.

    On a terminal the bar is redrawn at most 10 times a second; otherwise nothing is printed
    until the final summary line (written when the ``with`` block ends).

    Parameters
    ----------
    total : int
        Number of items expected (0 or less: unknown).
    desc : str
        Label printed before the bar.
    stream : file, optional
        Default ``sys.stderr``.
    unit : str
        Name of an item in the rate, e.g. ``'frames'``.
    """

    def __init__(self, total: int, desc: str = '', stream: TextIO | None = None,
                 unit: str = 'it'):
        self.total = int(total)
        self.desc = desc
        self.unit = unit
        self.stream = sys.stderr if stream is None else stream
        self.count = 0
        self._start = time.monotonic()
        self._last_draw = 0.0
        self._tty = bool(getattr(self.stream, 'isatty', lambda: False)())

    def __enter__(self) -> Progress:
        self._start = time.monotonic()
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close()

    @property
    def elapsed(self) -> float:
        """Seconds since the start."""
        return time.monotonic() - self._start

    @property
    def rate(self) -> float:
        """Items per second so far."""
        e = self.elapsed
        return self.count / e if e > 0 else 0.0

    def line(self) -> str:
        """The current status line (without a line end)."""
        rate = self.rate
        if self.total > 0:
            frac = min(1.0, self.count / self.total)
            bar = '#' * int(frac * 24) + '-' * (24 - int(frac * 24))
            left = (self.total - self.count) / rate if rate > 0 else float('nan')
            return (f'{self.desc} [{bar}] {self.count}/{self.total} {rate:.1f} {self.unit}/s '
                    f'elapsed {format_seconds(self.elapsed)} left {format_seconds(left)}')
        return f'{self.desc} {self.count} {rate:.1f} {self.unit}/s elapsed ' \
               f'{format_seconds(self.elapsed)}'

    def update(self, n: int = 1) -> None:
        """Count ``n`` more items done."""
        self.count += n
        if self._tty:
            now = time.monotonic()
            if now - self._last_draw >= 0.1 or self.count == self.total:
                self._last_draw = now
                self.stream.write('\r' + self.line() + '\x1b[K')
                self.stream.flush()

    def close(self) -> None:
        """Print the final line (once)."""
        if self.stream is None:
            return
        self.stream.write(('\r' if self._tty else '') + self.line() + '\n')
        self.stream.flush()
        self.stream = None
        self._tty = False
