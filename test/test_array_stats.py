# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""The per-frame statistics equal numpy's, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from ihpe_ros.array_stats import mean, median, median_float


@pytest.mark.parametrize('dtype', [np.float32, np.float64, np.int32, np.uint16])
@pytest.mark.parametrize('n', [1, 2, 3, 4, 17, 256, 1001])
def test_mean_and_medians_equal_numpy(dtype, n):
    x = np.random.default_rng(n).uniform(150, 1200, n).astype(dtype)
    before = x.copy()
    if x.dtype.kind == 'f':
        expected = np.median(x)
        got = median(x)
        assert got == expected and np.asarray(got).dtype == np.asarray(expected).dtype
    expected64 = float(np.median(x.astype(np.float64)))
    assert median_float(x) == expected64 and type(median_float(x)) is float
    if x.dtype != np.float32:
        assert mean(x) == x.mean() and np.asarray(mean(x)).dtype == np.float64
    # The input is left as it was (partition works on a copy).
    assert np.array_equal(x, before)


def test_float32_median_differs_from_the_double_one_where_numpy_does():
    # Two float32 values whose mean is not a float32: np.median rounds it, the double does not.
    x = np.array([1.0, np.nextafter(np.float32(1.0), np.float32(2.0))], np.float32)
    assert median(x) == np.median(x) and median_float(x) == float(np.median(x.astype(float)))
    assert float(median(x)) != median_float(x)
