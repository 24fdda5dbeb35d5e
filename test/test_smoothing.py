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


def _step(frames):
    """A 0 -> 100 step at 30 Hz through the filter, beta 0; ``frames``: (value, t) pairs."""
    f = OneEuroFilter(min_cutoff_hz=1.0, beta=0.0)
    return [round(float(f(np.array([v]), t)[0]), 1) for v, t in frames]


def test_a_repeated_or_late_sample_does_not_throw_the_smoothing_away():
    # Any dt <= 0 used to restart the filter: one duplicate stamp jumped the output to the raw
    # value and the motion's smoothing was lost.
    clean = _step([(0, 0.0), (100, 1 / 30), (100, 2 / 30), (100, 3 / 30), (100, 4 / 30)])
    repeated = _step([(0, 0.0), (100, 1 / 30), (100, 1 / 30), (100, 2 / 30), (100, 3 / 30)])
    late = _step([(0, 0.0), (100, 1 / 30), (100, 1 / 30 - 0.02), (100, 2 / 30), (100, 3 / 30)])
    assert clean[1] < 30 and repeated[2] == repeated[1]        # the repeat: the estimate again
    assert repeated[3:] == clean[2:4]
    assert late[2] == 100.0 and late[3:] == clean[2:4]          # late: as it is, state kept
    # Back in time by more than the reset gap (a bag played again): a restart.
    assert _step([(0, 5.0), (100, 1.0)]) == [0.0, 100.0]


def test_a_sample_that_is_not_finite_resets_and_leaves_no_nan_behind():
    f = OneEuroFilter()
    f(np.array([1.0, 2.0]), 0.0)
    out = f(np.array([np.nan, 2.0]), 1 / 30)
    assert np.isnan(out[0]) and out[1] == 2.0
    np.testing.assert_array_equal(f(np.array([3.0, 4.0]), 2 / 30), [3.0, 4.0])
    assert np.isfinite(f(np.array([3.5, 4.5]), 3 / 30)).all()
