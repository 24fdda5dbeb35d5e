# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Regression forests: training with scikit-learn, a compact array format, fast numpy inference.

A :class:`CompactForest` keeps each tree exactly as scikit-learn's ``tree_`` does -- parallel
arrays by node id -- with the trees concatenated and their node ids made global:

* ``children_left``, ``children_right`` : (n_nodes,) int32, global node ids, -1 at leaves;
* ``feature`` : (n_nodes,) int32, column of ``X`` tested at the node (0 at leaves);
* ``threshold`` : (n_nodes,) float32, go left when ``float32(x) <= threshold``;
* ``leaf_index`` : (n_nodes,) int32, row of ``values`` for leaves, -1 for split nodes;
* ``values`` : (n_leaves, n_outputs) float32 or float16, the leaf predictions;
* ``roots`` : (n_trees,) int32, node id of each tree's root;
* ``tree_group`` : (n_trees,) int32, which output group a tree belongs to (several forests
  stacked into one to be evaluated in a single traversal; 0 for a single forest).

A forest's prediction is the mean of its trees' leaf values, as in scikit-learn. Inference loops
over depth levels (at most ``max_depth`` vectorised steps), never over samples or trees.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ['CompactForest', 'FOREST_ARRAYS', 'train_forest']

#: Array names of a forest in a model file, with their dtypes' kinds.
FOREST_ARRAYS = ('children_left', 'children_right', 'feature', 'threshold', 'leaf_index',
                 'values', 'roots', 'tree_group')


def _float32_floor(threshold: np.ndarray) -> np.ndarray:
    """Largest float32 not above each float64 threshold (so ``x32 <= t64`` iff ``x32 <= t32``)."""
    t64 = np.asarray(threshold, dtype=np.float64)
    t32 = t64.astype(np.float32)
    above = t32.astype(np.float64) > t64
    t32[above] = np.nextafter(t32[above], np.float32(-np.inf))
    return t32


def _next_node_left(children_right: np.ndarray) -> np.ndarray:
    """``children_left`` of a depth-first numbered forest: the next node, -1 at leaves."""
    ids = np.arange(children_right.shape[0], dtype=np.int32)
    return np.where(children_right >= 0, ids + 1, -1).astype(children_right.dtype)


def _check_depth(children_left: np.ndarray, children_right: np.ndarray, roots: np.ndarray,
                 leaf: np.ndarray, max_depth: int) -> None:
    """Raise ValueError unless every path from the roots ends on a leaf within ``max_depth``
    splits (a deeper tree, or a cycle, would make a fixed-length traversal end inside it)."""
    frontier = np.asarray(roots, dtype=np.intp)
    for _ in range(max(int(max_depth), 0) + 1):
        splits = frontier[~leaf[frontier]]
        if splits.size == 0:
            return
        frontier = np.concatenate([children_left[splits], children_right[splits]]).astype(np.intp)
    raise ValueError(f'forest is deeper than its max_depth {max_depth} (or its children loop)')


@dataclass
class CompactForest:
    """A forest (or several stacked forests) as flat numpy arrays; see the module docstring.

    Attributes
    ----------
    n_features : int
        Number of columns of ``X`` that ``predict`` expects.
    n_groups : int
        Number of stacked forests; ``predict`` returns ``n_groups * n_outputs`` columns.
    max_depth : int
        Depth of the deepest tree (number of splits on the longest root-to-leaf path).
    """

    children_left: np.ndarray
    children_right: np.ndarray
    feature: np.ndarray
    threshold: np.ndarray
    leaf_index: np.ndarray
    values: np.ndarray
    roots: np.ndarray
    tree_group: np.ndarray
    n_features: int
    max_depth: int

    def __post_init__(self) -> None:
        n = self.children_left.shape[0]
        for name in ('children_right', 'feature', 'threshold', 'leaf_index'):
            if getattr(self, name).shape != (n,):
                raise ValueError(f'forest array {name!r} must have shape ({n},), '
                                 f'got {getattr(self, name).shape}')
        if self.values.ndim != 2:
            raise ValueError(f'forest values must be 2-D, got shape {self.values.shape}')
        if self.roots.shape != self.tree_group.shape:
            raise ValueError('forest roots and tree_group must have the same shape')
        leaf = self.children_left < 0
        for name in ('children_left', 'children_right'):
            child = getattr(self, name)
            bad = n and (int(child.min()) < -1 or int(child.max()) >= n)
            if bad or not np.array_equal(child < 0, leaf):
                raise ValueError(f'forest {name} must hold node ids below {n}, -1 exactly at '
                                 'the leaves')
        if np.any(self.roots < 0) or np.any(self.roots >= max(n, 1)):
            raise ValueError(f'forest roots must be node ids below {n}')
        if not np.array_equal(self.leaf_index >= 0, leaf):
            raise ValueError('forest leaf_index must be >= 0 exactly at the leaves')
        if n and int(self.leaf_index.max()) >= self.values.shape[0]:
            raise ValueError('forest leaf_index points past the values array')
        if not np.isfinite(self.values).all():
            raise ValueError('forest values must be finite')
        if self.tree_group.size and int(self.tree_group.min()) < 0:
            raise ValueError('forest tree_group must be >= 0')
        _check_depth(self.children_left, self.children_right, self.roots, leaf, self.max_depth)
        # Traversal arrays: leaves loop onto themselves, so a fixed number of steps suffices.
        # intp, not int32: ndarray.take converts int32 indices on every call, a quarter of a
        # traversal's time on these small index arrays (the cost: 12 more bytes a node, about
        # 27 MB for the shipped models).
        ids = np.arange(n, dtype=np.intp)
        self._feature = np.where(leaf, 0, self.feature).astype(np.intp)
        self._threshold = np.where(leaf, np.float32(np.inf), self.threshold).astype(np.float32)
        if np.isnan(self._threshold).any():
            raise ValueError('forest thresholds must be numbers at the splits')
        self._is_split = ~leaf
        # child[2 * node + (x > threshold)]: one gather per level instead of two and a select.
        self._child = np.empty(2 * n, dtype=np.intp)
        self._child[0::2] = np.where(leaf, ids, self.children_left)
        self._child[1::2] = np.where(leaf, ids, self.children_right)
        self._roots = self.roots.astype(np.intp)
        counts = np.bincount(self.tree_group, minlength=self.n_groups)
        self._tree_weight = (1.0 / counts[self.tree_group]).astype(np.float32)
        # Trees sorted by group, equal counts: average by a reshape.
        self._regular = bool(np.all(np.diff(self.tree_group) >= 0) and np.all(counts == counts[0]))
        self._leaf_rows = self.leaf_index.astype(np.int32)
        self._n_groups = self.n_groups

    # ------------------------------------------------------------------ construction
    @property
    def n_trees(self) -> int:
        return int(self.roots.shape[0])

    @property
    def n_nodes(self) -> int:
        return int(self.children_left.shape[0])

    @property
    def n_outputs(self) -> int:
        return int(self.values.shape[1])

    @property
    def n_groups(self) -> int:
        return int(self.tree_group.max()) + 1 if self.tree_group.size else 1

    @classmethod
    def from_sklearn(cls, model, feature_ids: np.ndarray | None = None,
                     values_dtype=np.float32) -> tuple[CompactForest, np.ndarray]:
        """Convert a fitted scikit-learn forest or tree regressor.

        Parameters
        ----------
        model : sklearn RandomForestRegressor, ExtraTreesRegressor or DecisionTreeRegressor
            Fitted on ``X`` with ``n_features_in_`` columns.
        feature_ids : ndarray of shape (n_features_in_,), optional
            Identifier of each training column (e.g. its index in a feature bank); default
            ``arange(n_features_in_)``.
        values_dtype : numpy dtype
            float32 (exact) or float16 (half the size) leaf values.

        Returns
        -------
        forest : CompactForest
            Keeps only the columns the trees use, renumbered ``0 .. n_used - 1``.
        used_ids : ndarray of shape (n_used,)
            ``feature_ids`` of the kept columns, in their new order: build ``X`` for
            :meth:`predict` as ``X_full[:, used_columns]``.
        """
        estimators = getattr(model, 'estimators_', [model])
        n_in = int(model.n_features_in_)
        feature_ids = np.arange(n_in) if feature_ids is None else np.asarray(feature_ids)
        if feature_ids.shape != (n_in,):
            raise ValueError(f'feature_ids must have shape ({n_in},), got {feature_ids.shape}')
        lefts, rights, feats, thrs, leaf_idx, vals, roots = [], [], [], [], [], [], []
        offset = 0
        n_leaves = 0
        depth = 0
        for est in estimators:
            tree = est.tree_
            left = tree.children_left.astype(np.int64)
            right = tree.children_right.astype(np.int64)
            leaf = left < 0
            lefts.append(np.where(leaf, -1, left + offset))
            rights.append(np.where(leaf, -1, right + offset))
            feats.append(np.where(leaf, -1, tree.feature))
            thrs.append(np.where(leaf, 0.0, tree.threshold))
            index = np.full(left.shape[0], -1, dtype=np.int64)
            index[leaf] = n_leaves + np.arange(int(leaf.sum()))
            leaf_idx.append(index)
            value = tree.value[leaf]
            vals.append(value.reshape(value.shape[0], -1))
            roots.append(offset)
            offset += left.shape[0]
            n_leaves += int(leaf.sum())
            depth = max(depth, int(tree.max_depth))
        feature = np.concatenate(feats)
        used = np.unique(feature[feature >= 0])
        remap = np.full(n_in, -1, dtype=np.int64)
        remap[used] = np.arange(used.size)
        leaf = np.concatenate(lefts) < 0
        forest = cls(
            children_left=np.concatenate(lefts).astype(np.int32),
            children_right=np.concatenate(rights).astype(np.int32),
            feature=np.where(leaf, 0, remap[np.maximum(feature, 0)]).astype(np.int32),
            threshold=_float32_floor(np.concatenate(thrs)),
            leaf_index=np.concatenate(leaf_idx).astype(np.int32),
            values=np.concatenate(vals).astype(values_dtype),
            roots=np.asarray(roots, dtype=np.int32),
            tree_group=np.zeros(len(roots), dtype=np.int32),
            n_features=int(used.size),
            max_depth=depth,
        )
        return forest, feature_ids[used]

    @classmethod
    def stack(cls, forests: Sequence[CompactForest]) -> CompactForest:
        """Stack forests with the same ``n_outputs`` into one, evaluated in a single traversal.

        Columns of the stacked ``X`` are the forests' columns one after the other; the output has
        ``len(forests) * n_outputs`` columns, forest by forest.
        """
        if not forests:
            raise ValueError('cannot stack an empty list of forests')
        n_out = forests[0].n_outputs
        if any(f.n_outputs != n_out for f in forests):
            raise ValueError('stacked forests must have the same n_outputs, got '
                             f'{[f.n_outputs for f in forests]}')
        parts = {name: [] for name in FOREST_ARRAYS}
        node_off = leaf_off = feat_off = group_off = 0
        for f in forests:
            leaf = f.children_left < 0
            parts['children_left'].append(np.where(leaf, -1, f.children_left + node_off))
            parts['children_right'].append(np.where(leaf, -1, f.children_right + node_off))
            parts['feature'].append(np.where(leaf, 0, f.feature + feat_off))
            parts['threshold'].append(f.threshold)
            parts['leaf_index'].append(np.where(leaf, f.leaf_index + leaf_off, -1))
            parts['values'].append(f.values)
            parts['roots'].append(f.roots + node_off)
            parts['tree_group'].append(f.tree_group + group_off)
            node_off += f.n_nodes
            leaf_off += f.values.shape[0]
            feat_off += f.n_features
            group_off += f.n_groups
        dtype = np.result_type(*[f.values.dtype for f in forests])
        arrays = {name: np.concatenate(parts[name]) for name in FOREST_ARRAYS}
        return cls(**{name: arrays[name].astype(
            dtype if name == 'values' else (np.float32 if name == 'threshold' else np.int32))
            for name in FOREST_ARRAYS},
            n_features=feat_off, max_depth=max(f.max_depth for f in forests))

    # ------------------------------------------------------------------ (de)serialisation
    def to_arrays(self, prefix: str = '') -> dict[str, np.ndarray]:
        """Arrays to save (names prefixed with ``prefix``).

        ``leaf_index`` is left out (leaves are numbered in node order, so it is rebuilt on
        load), and so is ``children_left`` when every split's left child is the next node (as
        scikit-learn's depth-first builder numbers them: then ``children_right`` says it all);
        ``feature`` is int16 when it fits, and ``meta`` holds (n_features, max_depth).
        """
        skip = {'leaf_index'}
        if np.array_equal(self.children_left, _next_node_left(self.children_right)):
            skip.add('children_left')
        arrays = {prefix + name: getattr(self, name) for name in FOREST_ARRAYS
                  if name not in skip}
        if self.n_features < np.iinfo(np.int16).max:
            arrays[prefix + 'feature'] = self.feature.astype(np.int16)
        arrays[prefix + 'meta'] = np.array([self.n_features, self.max_depth], dtype=np.int64)
        return arrays

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray], prefix: str = '') -> CompactForest:
        """Inverse of :meth:`to_arrays`; raises ValueError (or KeyError) on inconsistent arrays."""
        meta = arrays[prefix + 'meta']
        fields = {name: arrays[prefix + name] for name in FOREST_ARRAYS
                  if prefix + name in arrays or name not in ('leaf_index', 'children_left')}
        if 'children_left' not in fields:
            fields['children_left'] = _next_node_left(np.asarray(fields['children_right']))
        if 'leaf_index' not in fields:
            leaf = np.asarray(fields['children_left']) < 0
            fields['leaf_index'] = np.where(leaf, np.cumsum(leaf) - 1, -1).astype(np.int32)
        fields['feature'] = np.asarray(fields['feature']).astype(np.int32)
        if np.any(fields['feature'] < 0) or np.any(fields['feature'] >= max(int(meta[0]), 1)):
            raise ValueError(f'forest {prefix}feature indexes outside 0..{int(meta[0]) - 1}')
        return cls(**fields, n_features=int(meta[0]), max_depth=int(meta[1]))

    @property
    def nbytes(self) -> int:
        """Bytes of the stored arrays."""
        return int(sum(getattr(self, name).nbytes for name in FOREST_ARRAYS))

    # ------------------------------------------------------------------ inference
    def traversal_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The arrays of a custom level-by-level traversal (leaves loop onto themselves).

        Returns
        -------
        child : ndarray of shape (2 * n_nodes,), int32
            ``child[2 * node + (x > threshold[node])]`` is the next node; a leaf's children are
            itself.
        threshold : ndarray of shape (n_nodes,), float32
            ``+inf`` at the leaves (so any finite ``x`` stays there).
        feature : ndarray of shape (n_nodes,), int32
            Column tested at each node (0 at the leaves).
        roots : ndarray of shape (n_trees,), intp
        """
        return self._child, self._threshold, self._feature, self._roots

    def level_order(self) -> tuple[np.ndarray, np.ndarray]:
        """Renumber the nodes level by level, with the children of each split side by side.

        All trees go together: the roots first (new ids ``0 .. n_trees - 1``), then every
        tree's second level, and so on; the two children of a split get consecutive ids, so a
        traversal step is ``left + (x > threshold)``, and the first levels of all trees share a
        few cache lines (the voting forest's traversal, :mod:`ihpe_ros.voting`).

        Returns
        -------
        old_ids : ndarray of shape (n_nodes,), int64
            The forest's node id of each new id.
        left : ndarray of shape (n_nodes,), int64
            New id of each new node's left child (its right child is the next id); a leaf's is
            itself.
        """
        child = self.traversal_arrays()[0]
        split = self.children_left >= 0
        n = self.n_nodes
        old_ids = np.empty(n, dtype=np.int64)
        left = np.empty(n, dtype=np.int64)
        level = np.asarray(self.roots, dtype=np.int64)
        old_ids[:level.size] = level
        first, count = 0, level.size
        while level.size:
            inner = split[level]
            parents = level[inner]
            ids = np.arange(first, first + level.size)
            left[ids[inner]] = count + 2 * np.arange(parents.size)
            left[ids[~inner]] = ids[~inner]
            kids = np.empty((parents.size, 2), dtype=np.int64)
            kids[:, 0] = child[2 * parents]
            kids[:, 1] = child[2 * parents + 1]
            if count + kids.size > n:
                raise ValueError('forest nodes are reached more than once from the roots (a '
                                 'cycle or a shared child)')
            old_ids[count:count + kids.size] = kids.reshape(-1)
            first, count = count, count + kids.size
            level = kids.reshape(-1)
        if count != n:
            raise ValueError(f'the forest has {n - count} nodes no root reaches')
        return old_ids, left

    def leaf_mean(self, node: np.ndarray, n_samples: int) -> np.ndarray:
        """Prediction from the final nodes of a traversal.

        Parameters
        ----------
        node : ndarray of shape (n_samples * n_trees,), int
            Leaf reached by each (sample, tree), sample-major (``np.tile(roots, n_samples)``
            order).
        n_samples : int

        Returns
        -------
        ndarray of shape (n_samples, n_groups * n_outputs), float32
        """
        return self._finish(node, n_samples)

    def _finish(self, node: np.ndarray, n_samples: int) -> np.ndarray:
        """Average the leaf values of the final nodes: (n_samples * n_trees,) -> (N, G * O)."""
        # float16 -> float32 is exact; converting only the leaves reached keeps one copy of
        # the values in memory.
        rows = self._leaf_rows.take(node)
        if rows.size and rows.min() < 0:
            raise ValueError(f'a traversal of {self.max_depth} levels ended on an inner node: '
                             'the forest is deeper than its recorded max_depth')
        leaf_values = self.values.take(rows, axis=0).astype(np.float32, copy=False)
        g, o = self._n_groups, self.values.shape[1]
        if self._regular:
            per_group = self.n_trees // g
            leaf_values = leaf_values.reshape(n_samples, g, per_group, o)
            # ``mean(axis=2, dtype=np.float32)``: the same float32 sum and division, without
            # the overhead of ``ndarray.mean`` (called 18 times a frame on one sample).
            total = np.add.reduce(leaf_values, axis=2, dtype=np.float32)
            return (total / np.float32(per_group)).reshape(n_samples, g * o)
        leaf_values = leaf_values.reshape(n_samples, self.n_trees, o)
        weighted = leaf_values * self._tree_weight[None, :, None]
        out = np.zeros((n_samples, g, o), dtype=np.float32)
        for k in range(g):
            out[:, k] = weighted[:, self.tree_group == k].sum(axis=1)
        return out.reshape(n_samples, g * o)

    def predict(self, X: np.ndarray) -> np.ndarray:
        """Predict from precomputed features.

        Parameters
        ----------
        X : ndarray of shape (N, n_features)
            Features, cast to float32 as scikit-learn does.

        Returns
        -------
        ndarray of shape (N, n_groups * n_outputs), float32
        """
        X = np.ascontiguousarray(X, dtype=np.float32)
        if X.ndim != 2 or X.shape[1] != self.n_features:
            raise ValueError(f'expected X of shape (N, {self.n_features}), got {X.shape}')
        n = X.shape[0]
        flat = X.reshape(-1)
        feature, threshold, child = self._feature, self._threshold, self._child
        # ndarray.take rather than fancy indexing: the same gather with less per-call overhead
        # (a third less time per level on these small index arrays).
        if n == 1:
            node = self._roots
            for _ in range(self.max_depth):
                go_right = flat.take(feature.take(node)) > threshold.take(node)
                node = child.take(2 * node + go_right)
            return self._finish(node, 1)
        base = np.repeat(np.arange(n, dtype=np.intp) * self.n_features, self.n_trees)
        node = np.tile(self._roots, n)
        for _ in range(self.max_depth):
            go_right = flat.take(base + feature.take(node)) > threshold.take(node)
            node = child.take(2 * node + go_right)
        return self._finish(node, n)

    def predict_lazy(self, feature_fn: Callable[[np.ndarray, np.ndarray], np.ndarray],
                     n_samples: int = 1) -> np.ndarray:
        """Predict computing only the features the trees visit.

        Parameters
        ----------
        feature_fn : callable
            ``feature_fn(sample_idx (K,) int, feature_idx (K,) int) -> (K,) float32``: the value of
            column ``feature_idx[k]`` of sample ``sample_idx[k]``.
        n_samples : int

        Returns
        -------
        ndarray of shape (n_samples, n_groups * n_outputs), float32
        """
        sample = np.repeat(np.arange(n_samples, dtype=np.intp), self.n_trees)
        node = np.tile(self.roots.astype(np.intp), n_samples)
        active = np.arange(node.size, dtype=np.intp)
        for _ in range(self.max_depth):
            active = active[self._is_split[node[active]]]
            if active.size == 0:
                break
            at = node[active]
            x = np.asarray(feature_fn(sample[active], self._feature[at]), dtype=np.float32)
            # Right when x > threshold, as in predict and the voting traversal (NaN goes left).
            node[active] = self._child[2 * at + (x > self._threshold[at])]
        return self._finish(node, n_samples)


def train_forest(X: np.ndarray, y: np.ndarray, *, kind: str = 'extra', n_trees: int = 8,
                 max_depth: int = 20, max_features: int | float = 200, min_samples_leaf: int = 5,
                 min_impurity_decrease: float = 1e-6, random_state: int | None = 0,
                 n_jobs: int | None = 1):
    """Fit a scikit-learn regression forest with the paper's Table 4 settings.

    Parameters
    ----------
    X : ndarray of shape (N, F), float32
        Candidate features (a random bank; each split tries ``max_features`` of them).
    y : ndarray of shape (N, O), float
        Targets.
    kind : {'extra', 'random'}
        ExtraTreesRegressor (random thresholds, fast) or RandomForestRegressor (best threshold,
        bootstrap). Measured on cascade data (1360 synthetic frames x 3 initialisations):
        RandomForest trains ~5x slower for ~15 % lower held-out error; at equal training time
        ExtraTrees on 3x the frames is more accurate (26 vs 30 mm), hence the default.
    n_trees, max_depth, max_features, min_samples_leaf, min_impurity_decrease : see sklearn.
        ``max_features`` is clipped to ``F``.
    random_state : int or None
    n_jobs : int or None

    Returns
    -------
    fitted sklearn forest regressor
    """
    from sklearn.ensemble import ExtraTreesRegressor, RandomForestRegressor

    if kind not in ('extra', 'random'):
        raise ValueError(f"forest kind must be 'extra' or 'random', got {kind!r}")
    if isinstance(max_features, int):
        max_features = min(max_features, X.shape[1])
    cls = ExtraTreesRegressor if kind == 'extra' else RandomForestRegressor
    params = dict(n_estimators=n_trees, max_depth=max_depth, max_features=max_features,
                  min_samples_leaf=min_samples_leaf, min_impurity_decrease=min_impurity_decrease,
                  random_state=random_state, n_jobs=n_jobs)
    if kind == 'random':
        params['bootstrap'] = True
    model = cls(**params)
    model.fit(np.asarray(X, dtype=np.float32), np.asarray(y, dtype=np.float64))
    return model
