# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""The convex-hull fingertip peer used by the benchmark."""

from __future__ import annotations

import numpy as np

from ihpe_ros.convex_hull_peer import convex_hull_fingertips, match_tips_to_truth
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
