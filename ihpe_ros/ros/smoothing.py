# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""The One Euro filter (Casiez, Roussel and Vogel, CHI 2012), vectorised over joint arrays.

A low-pass filter whose cutoff rises with the signal's speed: little jitter at rest, little lag in
fast motion. ``cutoff = min_cutoff + beta * |filtered derivative|`` per coordinate.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ['OneEuroFilter']


def _alpha(cutoff_hz: np.ndarray | float, dt_s: float) -> np.ndarray | float:
    tau = 1.0 / (2.0 * math.pi * np.asarray(cutoff_hz, dtype=np.float64))
    return 1.0 / (1.0 + tau / dt_s)


class OneEuroFilter:
    """One Euro filter over arrays of any fixed shape (e.g. joints (21, 3) in mm).

    Parameters
    ----------
    min_cutoff_hz : float
        Cutoff at rest, Hz (lower = smoother, more lag).
    beta : float
        Speed coefficient, 1/(unit of the signal) (higher = less lag in fast motion).
    d_cutoff_hz : float
        Cutoff of the derivative's filter, Hz.
    reset_after_s : float
        A gap between samples longer than this restarts the filter (no smoothing across gaps).
    """

    def __init__(self, min_cutoff_hz: float = 1.0, beta: float = 0.01,
                 d_cutoff_hz: float = 1.0, reset_after_s: float = 0.5) -> None:
        if min_cutoff_hz <= 0 or d_cutoff_hz <= 0 or beta < 0 or reset_after_s <= 0:
            raise ValueError(f'One Euro parameters must be positive, got min_cutoff='
                             f'{min_cutoff_hz!r}, beta={beta!r}, d_cutoff={d_cutoff_hz!r}, '
                             f'reset_after={reset_after_s!r}')
        self.min_cutoff_hz = float(min_cutoff_hz)
        self.beta = float(beta)
        self.d_cutoff_hz = float(d_cutoff_hz)
        self.reset_after_s = float(reset_after_s)
        self.reset()

    def reset(self) -> None:
        """Forget the history; the next sample passes through unchanged."""
        self._x: np.ndarray | None = None
        self._dx: np.ndarray | None = None
        self._t: float | None = None

    def __call__(self, x: np.ndarray, t_s: float) -> np.ndarray:
        """Filter one sample.

        Parameters
        ----------
        x : ndarray
            The sample; same shape every call (a new shape restarts the filter).
        t_s : float
            Its time, seconds.

        Returns
        -------
        ndarray of x's shape, float64
            The filtered sample. A sample with a coordinate that is not finite resets the filter
            and comes back as it is. A repeated time gives the current estimate; a late sample
            (earlier by at most ``reset_after_s``) comes back as it is, the estimate untouched.
            A gap, or time going back, longer than ``reset_after_s`` restarts the filter.
        """
        x = np.asarray(x, dtype=np.float64)
        if not np.isfinite(x).all():
            self.reset()
            return x.copy()
        if self._x is None or self._t is None or self._x.shape != x.shape:
            return self._start(x, t_s)
        dt = t_s - self._t
        if abs(dt) > self.reset_after_s:
            return self._start(x, t_s)
        if dt == 0:
            return self._x.copy()
        if dt < 0:
            return x.copy()
        dx = (x - self._x) / dt
        a_d = _alpha(self.d_cutoff_hz, dt)
        dx_hat = a_d * dx + (1 - a_d) * self._dx
        cutoff = self.min_cutoff_hz + self.beta * np.abs(dx_hat)
        a = _alpha(cutoff, dt)
        x_hat = a * x + (1 - a) * self._x
        self._x, self._dx, self._t = x_hat, dx_hat, float(t_s)
        return x_hat.copy()

    def _start(self, x: np.ndarray, t_s: float) -> np.ndarray:
        self._x, self._dx, self._t = x.copy(), np.zeros_like(x), float(t_s)
        return x.copy()
