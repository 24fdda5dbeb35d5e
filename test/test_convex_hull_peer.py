# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""The convex-hull fingertip peer used by the benchmark."""

from __future__ import annotations

import numpy as np

from ihpe_ros.convex_hull_peer import (
    convex_hull_fingertips,
    match_tips_one_to_one,
    match_tips_to_truth,
)
from ihpe_ros.joints import FINGERTIPS


def test_finds_the_tips_of_stretched_synthetic_fingers(test_frames):
    errors = []
    for frame in test_frames:
        if not frame.stretched.any():
            continue
        tips = convex_hull_fingertips(frame.mask, frame.depth_mm.astype(np.float32),
                                      frame.intrinsics)
        assert tips.ndim == 2 and tips.shape[1] == 3
        truth = frame.joints_mm[FINGERTIPS[frame.stretched]]
        errors.extend(match_tips_to_truth(tips, truth))
    errors = np.array(errors)
    assert errors.size > 0
    assert np.nanmedian(errors) < 40.0


def test_empty_mask_gives_no_tips(test_frames):
    frame = test_frames[0]
    empty = np.zeros_like(frame.mask)
    assert convex_hull_fingertips(empty, frame.depth_mm, frame.intrinsics).shape == (0, 3)
    assert np.isnan(match_tips_to_truth(np.zeros((0, 3)), np.ones((2, 3)))).all()


def test_one_to_one_matching_pairs_each_tip_once_within_the_gate():
    truth = np.array([[0.0, 0.0, 400.0], [30.0, 0.0, 400.0], [200.0, 0.0, 400.0]])
    # Two reported tips near the first true tip, one near the second, one far from all.
    tips = np.array([[1.0, 0.0, 400.0], [4.0, 0.0, 400.0], [28.0, 0.0, 400.0],
                     [500.0, 0.0, 400.0]])
    match = match_tips_one_to_one(tips, truth, gate_mm=40.0)
    np.testing.assert_allclose(match.errors_mm[:2], [1.0, 2.0])
    assert np.isnan(match.errors_mm[2])          # nothing within 40 mm of the third
    assert match.false_tips == 2                 # the second near-duplicate and the far one
    assert match.partners.tolist() == [0, 2, -1]  # which reported tip each true tip took
    # Nearest-tip matching, by contrast, lets one reported tip serve two true tips.
    assert match_tips_to_truth(tips[:1], truth[:2]).tolist() == [1.0, 29.0]
    empty = match_tips_one_to_one(np.zeros((0, 3)), truth)
    assert np.isnan(empty.errors_mm).all() and empty.false_tips == 0
    assert empty.partners.tolist() == [-1, -1, -1]
    # A NaN tip pairs with nothing and counts as false.
    nan_tip = match_tips_one_to_one(np.array([[np.nan, 0.0, 400.0], [1.0, 0.0, 400.0]]),
                                    truth[:1])
    assert nan_tip.errors_mm.tolist() == [1.0] and nan_tip.false_tips == 1
