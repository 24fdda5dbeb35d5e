# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""One Euro filter."""

import numpy as np
import pytest

from ihpe_ros.ros.smoothing import OneEuroFilter


def test_first_sample_passes_and_noise_is_reduced():
    rng = np.random.default_rng(0)
    f = OneEuroFilter(min_cutoff_hz=1.0, beta=0.0)
    truth = np.full((21, 3), 500.0)
    noisy = [truth + rng.normal(0, 5, truth.shape) for _ in range(120)]
    out = [f(x, k / 30) for k, x in enumerate(noisy)]
    np.testing.assert_array_equal(out[0], noisy[0])      # the first sample passes unchanged
    raw_err = 5.0
    assert np.std(np.array(out[60:]) - truth) < raw_err / 2


def test_fast_motion_has_less_lag_with_beta():
    lag = {}
    for beta in (0.0, 0.5):
        f = OneEuroFilter(min_cutoff_hz=1.0, beta=beta)
        for k in range(30):
            y = f(np.array([10.0 * k]), k / 30)
        lag[beta] = 290 - y[0]
    assert lag[0.5] < lag[0.0] / 2


def test_reset_on_gap_and_shape_change():
    f = OneEuroFilter(reset_after_s=0.2)
    f(np.zeros(3), 0.0)
    np.testing.assert_array_equal(f(np.full(3, 100.0), 1.0), np.full(3, 100.0))
    np.testing.assert_array_equal(f(np.ones(4), 1.01), np.ones(4))
    f.reset()
    np.testing.assert_array_equal(f(np.full(4, 7.0), 1.02), np.full(4, 7.0))


def test_bad_parameters():
    with pytest.raises(ValueError, match='positive'):
        OneEuroFilter(min_cutoff_hz=0)
