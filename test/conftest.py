# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Shared fixtures: small synthetic data sets and tiny models trained on them once per session."""

from __future__ import annotations

from pathlib import Path

import pytest

SHARED_REAL = Path(__file__).resolve().parents[1].parent / 'shared' / 'real'


def synth_frames(subjects, frames_per_gesture, seed, **kwargs):
    """A list of synthetic frames (see :func:`ihpe_ros.synth.generate_frames`)."""
    from ihpe_ros.synth import generate_frames

    return list(generate_frames([str(s) for s in subjects], frames_per_gesture, seed, **kwargs))


@pytest.fixture(scope='session')
def train_frames():
    """Synthetic training frames of subjects 0-7 (two per gesture)."""
    return synth_frames(range(8), 2, seed=11)


@pytest.fixture(scope='session')
def test_frames():
    """Synthetic frames of the held-out subject 8."""
    return synth_frames([8], 1, seed=12)


@pytest.fixture(scope='session')
def tiny_models_dir(tmp_path_factory, train_frames):
    """A folder with a tiny cascade and voting forest, trained in a few seconds."""
    from ihpe_ros.cascade import CascadedHandRegressor
    from ihpe_ros.voting import VotingForest

    folder = tmp_path_factory.mktemp('tiny_models')
    cascade = CascadedHandRegressor(n_trees=2, max_depth=8, n_candidates=100, max_features=40,
                                    n_init=1, random_state=0)
    cascade.fit(train_frames).save(folder)
    VotingForest(n_trees=2, max_depth=10, n_candidates=100, max_features=40,
                 pixels_per_image=100, random_state=0).fit(train_frames).save(folder)
    return folder
