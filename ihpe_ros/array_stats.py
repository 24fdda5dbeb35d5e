# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Means and medians of small 1-D arrays, without the overhead of numpy's functions.

``np.median`` and ``ndarray.mean`` cost several microseconds a call in argument handling, more
than the arithmetic on the few hundred values the per-frame stages hand them (tens of calls a
frame). These give the same values, bit for bit, on non-empty 1-D arrays without NaN.
"""

from __future__ import annotations

import numpy as np

__all__ = ['mean', 'median', 'median_float']


def median(x: np.ndarray):
    """``np.median(x)`` of a float array: the same value and dtype (a float32 array's median is
    float32; numpy's median of an integer array is float64, this one's would not be)."""
    n = x.size
    k = n // 2
    if n % 2:
        return np.partition(x, k)[k]
    p = np.partition(x, (k - 1, k))
    # Times a half of the array's own type: exact, and of that type under numpy 1 and 2 alike
    # (``/ 2`` gives float64 under numpy 1's scalar casting).
    return (p[k - 1] + p[k]) * x.dtype.type(0.5)


def median_float(x: np.ndarray) -> float:
    """``float(np.median(x.astype(np.float64)))``: the median in double precision."""
    n = x.size
    k = n // 2
    if n % 2:
        return float(np.partition(x, k)[k])
    p = np.partition(x, (k - 1, k))
    return (float(p[k - 1]) + float(p[k])) / 2


def mean(x: np.ndarray) -> float:
    """``x.mean()`` of an integer or float64 array: the same float64 value (not for float32
    arrays, whose ``mean`` numpy keeps in float32)."""
    return np.add.reduce(x) / x.size
