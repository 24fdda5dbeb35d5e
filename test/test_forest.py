# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Tests of the compact forest: equality with scikit-learn, lazy traversal, stacking."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from ihpe_ros.forest import CompactForest, train_forest


def _data(n: int = 600, f: int = 40, seed: int = 0):
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(n, f)).astype(np.float32) * 50.0
    y = np.stack([X[:, 0] + 0.5 * X[:, 3], np.abs(X[:, 7]), X[:, 1] * (X[:, 2] > 0)], axis=1)
    return X, y


@pytest.mark.parametrize('kind', ['extra', 'random'])
@pytest.mark.parametrize('max_depth', [3, 20])
def test_compact_equals_sklearn(kind, max_depth):
    X, y = _data()
    model = train_forest(X, y, kind=kind, n_trees=4, max_depth=max_depth, max_features=10,
                         random_state=1)
    forest, used = CompactForest.from_sklearn(model)
    Xt, _ = _data(300, seed=5)
    expected = model.predict(Xt)
    assert_allclose(forest.predict(Xt[:, used]), expected, rtol=1e-5, atol=1e-4)
    assert forest.predict(Xt[:, used]).dtype == np.float32
    assert forest.n_trees == 4 and forest.n_outputs == 3
    assert forest.max_depth <= max_depth


def test_thresholds_exact_at_float32_boundaries():
    """Samples exactly on a threshold go the same way as in scikit-learn."""
    X, y = _data(200, 8)
    model = train_forest(X, y, n_trees=2, max_depth=6, max_features=8)
    forest, used = CompactForest.from_sklearn(model)
    thresholds = np.concatenate([e.tree_.threshold[e.tree_.children_left >= 0]
                                 for e in model.estimators_])
    feats = np.concatenate([e.tree_.feature[e.tree_.children_left >= 0]
                            for e in model.estimators_])
    Xb = np.repeat(X[:1], thresholds.size, axis=0)
    Xb[np.arange(thresholds.size), feats] = thresholds.astype(np.float32)
    Xb = np.concatenate([Xb, np.nextafter(Xb, np.float32(np.inf))])
    assert_allclose(forest.predict(Xb[:, used]), model.predict(Xb), rtol=1e-5,
                    atol=1e-4)
    # One sample at a time: the tracker's hot path (a separate traversal loop).
    expected = model.predict(Xb)
    for row in range(0, Xb.shape[0], 7):
        assert_allclose(forest.predict(Xb[row:row + 1, used]), expected[row:row + 1],
                        rtol=1e-5, atol=1e-4)


def test_nan_features_go_left_in_every_traversal():
    # Right when x > threshold: NaN goes left, like -inf, in predict and predict_lazy alike
    # (the features the trackers read are never NaN; this keeps the two paths equal anyway).
    X, y = _data(200, 8)
    forest, used = CompactForest.from_sklearn(train_forest(X, y, n_trees=3, max_depth=4,
                                                           max_features=4))
    nan = np.full((1, forest.n_features), np.nan, np.float32)
    minus_inf = np.full((1, forest.n_features), -np.inf, np.float32)
    assert_allclose(forest.predict(nan), forest.predict(minus_inf))
    assert_allclose(forest.predict_lazy(lambda s, f: nan[s, f], 1), forest.predict(nan))
    assert not np.allclose(forest.predict(nan), forest.predict(-minus_inf))


def test_feature_ids_keep_only_used_columns():
    X, y = _data(300, 30)
    model = train_forest(X, y, n_trees=2, max_depth=2, max_features=30)
    ids = np.arange(100, 130)
    forest, used = CompactForest.from_sklearn(model, feature_ids=ids)
    assert forest.n_features == used.size < 30
    assert np.all(np.isin(used, ids))
    assert_allclose(forest.predict(X[:, used - 100]), model.predict(X), rtol=1e-5, atol=1e-4)
    with pytest.raises(ValueError, match='feature_ids'):
        CompactForest.from_sklearn(model, feature_ids=np.arange(3))


def test_predict_lazy_equals_predict_and_reads_few_features():
    X, y = _data()
    model = train_forest(X, y, n_trees=8, max_depth=20, max_features=10)
    forest, used = CompactForest.from_sklearn(model)
    Xu = X[:50, used]
    reads = []

    def feature_fn(sample_idx, feature_idx):
        reads.append(sample_idx.size)
        return Xu[sample_idx, feature_idx]

    assert_allclose(forest.predict_lazy(feature_fn, 50), forest.predict(Xu), rtol=1e-6)
    assert sum(reads) <= 50 * 8 * forest.max_depth


def test_custom_traversal_with_traversal_arrays_equals_predict():
    X, y = _data()
    model = train_forest(X, y, n_trees=5, max_depth=12, max_features=10)
    forest, used = CompactForest.from_sklearn(model, values_dtype=np.float16)
    Xu = np.ascontiguousarray(X[:40, used])
    child, threshold, feature, roots = forest.traversal_arrays()
    assert np.all(np.isinf(threshold[forest.children_left < 0]))
    node = np.tile(roots, len(Xu))
    sample = np.repeat(np.arange(len(Xu)), forest.n_trees)
    for _ in range(forest.max_depth):
        node = child[2 * node + (Xu[sample, feature[node]] > threshold[node])]
    assert np.all(forest.children_left[node] < 0)
    np.testing.assert_array_equal(forest.leaf_mean(node, len(Xu)), forest.predict(Xu))
    # Each row is the mean of the trees' leaves (float16 values read as float32).
    leaves = forest.values[forest.leaf_index[node]].astype(np.float32).reshape(40, 5, 3)
    assert_allclose(forest.leaf_mean(node, 40), leaves.mean(axis=1), rtol=1e-6)


def test_float16_values_close_and_smaller():
    X, y = _data()
    model = train_forest(X, y, n_trees=4)
    f32, used = CompactForest.from_sklearn(model)
    f16, _ = CompactForest.from_sklearn(model, values_dtype=np.float16)
    assert f16.values.dtype == np.float16 and f16.nbytes < f32.nbytes
    assert_allclose(f16.predict(X[:, used]), f32.predict(X[:, used]), rtol=2e-3, atol=0.05)


def test_stack_evaluates_forests_in_one_traversal():
    X, y = _data()
    forests, cols = [], []
    for seed in range(3):
        model = train_forest(X, y + seed, n_trees=3, max_features=10, random_state=seed)
        forest, used = CompactForest.from_sklearn(model)
        forests.append(forest)
        cols.append(used)
    stacked = CompactForest.stack(forests)
    assert stacked.n_groups == 3 and stacked.n_trees == 9
    Xs = np.concatenate([X[:, c] for c in cols], axis=1)
    expected = np.concatenate([f.predict(X[:, c]) for f, c in zip(forests, cols)], axis=1)
    assert_allclose(stacked.predict(Xs), expected, rtol=1e-6, atol=1e-5)
    assert_allclose(stacked.predict_lazy(lambda s, k: Xs[s, k], X.shape[0]), expected,
                    rtol=1e-6, atol=1e-5)


def test_arrays_roundtrip_and_validation():
    X, y = _data()
    forest, used = CompactForest.from_sklearn(train_forest(X, y, n_trees=2))
    again = CompactForest.from_arrays(forest.to_arrays('p_'), 'p_')
    assert_allclose(again.predict(X[:, used]), forest.predict(X[:, used]))
    arrays = forest.to_arrays()
    arrays['threshold'] = arrays['threshold'][:-1]
    with pytest.raises(ValueError, match='threshold'):
        CompactForest.from_arrays(arrays)
    with pytest.raises(ValueError, match=r'expected X of shape'):
        forest.predict(X)


def test_train_forest_rejects_unknown_kind():
    X, y = _data(50)
    with pytest.raises(ValueError, match='forest kind'):
        train_forest(X, y, kind='boosted')


def test_saved_arrays_leave_out_the_left_children_of_depth_first_trees():
    rng = np.random.default_rng(3)
    X = rng.normal(size=(300, 6)).astype(np.float32)
    y = X[:, :2] @ np.array([[1.0, 0.5], [-0.5, 2.0]])
    forest, used = CompactForest.from_sklearn(train_forest(X, y, n_trees=3, max_depth=6,
                                                           max_features=3))
    X = X[:, used]
    arrays = forest.to_arrays('f_')
    assert 'f_children_left' not in arrays and 'f_leaf_index' not in arrays
    back = CompactForest.from_arrays(arrays, 'f_')
    np.testing.assert_array_equal(back.children_left, forest.children_left)
    np.testing.assert_array_equal(back.predict(X), forest.predict(X))
    # A forest numbered otherwise keeps its left children: swap the two subtrees of a root.
    left, right = forest.children_left.copy(), forest.children_right.copy()
    root = int(forest.roots[0])
    left[root], right[root] = right[root], left[root]
    swapped = CompactForest(left, right, forest.feature, forest.threshold, forest.leaf_index,
                            forest.values, forest.roots, forest.tree_group, forest.n_features,
                            forest.max_depth)
    kept = swapped.to_arrays()
    assert 'children_left' in kept
    np.testing.assert_array_equal(CompactForest.from_arrays(kept).children_left, left)


def test_a_forest_deeper_than_its_recorded_depth_is_an_error_not_a_wrong_answer():
    X, y = _data()
    forest, used = CompactForest.from_sklearn(train_forest(X, y, n_trees=2, max_depth=8,
                                                           max_features=10))
    arrays = forest.to_arrays()
    arrays['meta'] = np.array([forest.n_features, forest.max_depth - 2], np.int64)
    # Refused when built (a model file's load), not on the first frame it meets.
    with pytest.raises(ValueError, match='deeper than its max_depth'):
        CompactForest.from_arrays(arrays)


def test_a_cycle_or_a_shared_child_is_an_error_not_a_hang():
    """Node arrays that are not a forest (children looping back to a root) are refused when the
    forest is built, instead of a traversal that loops or ends on an inner node."""
    X, y = _data()
    forest, _ = CompactForest.from_sklearn(train_forest(X, y, n_trees=2, max_depth=6,
                                                        max_features=10))
    inner = np.flatnonzero(forest.children_left >= 0)
    fields = dict(feature=forest.feature, threshold=forest.threshold,
                  leaf_index=forest.leaf_index, values=forest.values, roots=forest.roots,
                  tree_group=forest.tree_group, n_features=forest.n_features,
                  max_depth=forest.max_depth)
    # Every split's right child is its tree's root: cycles everywhere.
    right = forest.children_right.copy()
    right[inner] = np.where(inner >= forest.roots[-1], forest.roots[-1], forest.roots[0])
    with pytest.raises(ValueError, match='children loop'):
        CompactForest(forest.children_left, right, **fields)
