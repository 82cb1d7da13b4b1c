"""Partition invariants (Algorithm 2) and selection (UCB) tests."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lap3.partition import PartitionTree, SplitConfig, select_leaf, split_node, two_means
from lap3.partition.ucb import ucb_scores


def make_tree(n=300, k=3, seed=0, leaf_size=20, **cfg):
    rng = np.random.default_rng(seed)
    Z = rng.uniform(-2, 2, size=(n, k))
    u = -((Z - 0.5) ** 2).sum(1)
    return PartitionTree(Z, u, leaf_size, SplitConfig(**cfg), entropy=7, epoch=1)


def test_every_sample_in_exactly_one_leaf():
    tree = make_tree()
    leaves = tree.build_all()
    assert len(leaves) > 4
    allidx = np.concatenate([lf.indices for lf in leaves])
    assert np.array_equal(np.sort(allidx), np.arange(300))


def test_good_child_max_at_least_bad_and_counts_add_up():
    tree = make_tree()
    tree.build_all()
    stack = [tree.root]
    checked = 0
    while stack:
        node = stack.pop()
        if node.children is None:
            continue
        good, bad = node.children
        assert good.vmax >= bad.vmax
        assert good.n + bad.n == node.n
        assert np.isclose(max(good.vmax, bad.vmax), node.vmax)
        checked += 1
        stack.extend(node.children)
    assert checked > 3


def test_membership_walk_agrees_with_assignment():
    tree = make_tree()
    leaves = tree.build_all()
    located = tree.locate(tree.Z)
    for i, leaf in enumerate(located):
        assert i in set(leaf.indices.tolist())
    for leaf in leaves:
        assert tree.contains(leaf, tree.Z[leaf.indices]).all()
        others = np.setdiff1d(np.arange(300), leaf.indices)
        assert not tree.contains(leaf, tree.Z[others]).any()


def test_lazy_expansion_equals_full_build():
    t1 = make_tree(seed=3)
    t2 = make_tree(seed=3)
    rng = np.random.default_rng(0)
    path = select_leaf(t1, rng, cp=0.0)  # expands one path lazily
    full = {lf.path: lf.indices.tolist() for lf in t2.build_all()}
    assert path[-1].path in full
    assert path[-1].indices.tolist() == full[path[-1].path]


def test_nodes_below_threshold_stay_leaves():
    tree = make_tree(n=19, leaf_size=20)
    assert tree.build_all() == [tree.root]


@pytest.mark.parametrize("case", ["constant", "duplicates", "one_value", "tiny"])
def test_degenerate_data_never_crashes(case):
    rng = np.random.default_rng(1)
    if case == "constant":
        Z, u = np.ones((50, 4)), np.zeros(50)
    elif case == "duplicates":
        Z = np.repeat(rng.normal(size=(2, 4)), 25, axis=0)
        u = np.repeat([0.0, 1.0], 25)
    elif case == "one_value":
        Z, u = rng.normal(size=(50, 4)), np.full(50, 3.0)
    else:
        Z, u = rng.normal(size=(3, 2)), np.array([1.0, 2.0, 3.0])
    tree = PartitionTree(Z, u, 2, SplitConfig(), entropy=1, epoch=0)
    leaves = tree.build_all()
    assert sum(lf.indices.size for lf in leaves) == Z.shape[0]


def test_two_means_identical_points_returns_none():
    assert two_means(np.ones((10, 3)), np.random.default_rng(0)) is None


def test_split_separates_clusters_and_picks_good_by_max():
    rng = np.random.default_rng(0)
    Z = np.vstack([rng.normal(-3, 0.3, (30, 2)), rng.normal(3, 0.3, (30, 2))])
    u = np.r_[np.full(30, 1.0), np.full(30, 5.0)]
    res = split_node(Z, u, rng, SplitConfig())
    assert res is not None
    good = res.labels == res.good_label
    assert good[30:].all() and not good[:30].any()


def test_ucb_prefers_higher_max_with_zero_cp_and_explores_with_large_cp():
    tree = make_tree()
    good, bad = tree.expand(tree.root)
    s0 = ucb_scores([good, bad], tree.root.n, 0.0, "max", "sqrt", 0.0, 1.0)
    assert s0[0] >= s0[1]
    bad.n = 1  # a rarely visited node gets a huge bonus
    s1 = ucb_scores([good, bad], tree.root.n, 10.0, "max", "log", 0.0, 1.0)
    assert s1[1] > s1[0]


def test_notree_selection_returns_a_leaf_path():
    tree = make_tree()
    path = select_leaf(tree, np.random.default_rng(0), cp=0.1, descend=False)
    assert path[0] is tree.root and path[-1].children is None


@settings(max_examples=25, deadline=None)
@given(st.integers(5, 60), st.integers(1, 5), st.integers(0, 10_000))
def test_fuzzed_partition_invariants(n, k, seed):
    rng = np.random.default_rng(seed)
    Z = np.round(rng.normal(size=(n, k)), 1)  # rounding makes ties and duplicates
    u = np.round(rng.normal(size=n), 1)
    tree = PartitionTree(Z, u, 4, SplitConfig(), entropy=seed, epoch=0)
    leaves = tree.build_all()
    allidx = np.sort(np.concatenate([lf.indices for lf in leaves]))
    assert np.array_equal(allidx, np.arange(n))


def test_svm_on_repeated_rows_is_the_svm_on_them_merged_with_weights():
    """Discrete latents repeat rows. The split's SVM merges identical (row, label) pairs into
    one of weight m; oracle: scikit-learn's RBF SVC fitted on every repeated row, whose
    decision values it must reproduce (to the solver's tolerance), conflicting labels included."""
    from sklearn.svm import SVC

    from lap3.partition.split import _merge_duplicates

    rng = np.random.default_rng(3)
    base = rng.integers(0, 3, size=(25, 4)).astype(float)  # few distinct values, as MiniGrid's
    X = base[rng.integers(0, len(base), 400)]
    y = (X.sum(1) + rng.normal(0, 1.0, len(X)) > 4).astype(np.intp)  # overlapping labels
    Xm, ym, w, inv = _merge_duplicates(X, y)
    assert w is not None and inv is not None and len(Xm) < 60 and w.sum() == len(X)
    np.testing.assert_array_equal(Xm[inv], X)
    np.testing.assert_array_equal(ym[inv], y)
    gamma = 0.25
    full = SVC(kernel="rbf", gamma=gamma, C=1.0, tol=1e-6).fit(X, y)
    merged = SVC(kernel="rbf", gamma=gamma, C=1.0, tol=1e-6).fit(Xm, ym, sample_weight=w)
    np.testing.assert_allclose(merged.decision_function(X), full.decision_function(X), atol=1e-4)
    # unique rows pass through unchanged
    U = rng.normal(size=(30, 3))
    out = _merge_duplicates(U, rng.integers(0, 2, 30))
    assert out[0] is U and out[2] is None and out[3] is None


def test_split_on_a_repeated_latent_matches_the_unmerged_boundary():
    """Through split_node: on a latent of few distinct rows the split's boundary is that of an
    RBF SVC fitted on all the (repeated) rows against the 2-means clusters (labels and decision
    values, to libsvm's tolerance)."""
    from sklearn.svm import SVC

    from lap3.partition.split import _zscore, two_means

    rng = np.random.default_rng(8)
    Z = rng.integers(0, 2, size=(300, 4)).astype(float)
    u = Z @ np.array([1.0, 0.5, 0.0, 0.0]) + rng.normal(0, 0.3, 300)
    cfg = SplitConfig(standardize=True)
    res = split_node(Z, u, np.random.default_rng(0), cfg)
    assert res is not None
    Zs, _, _ = _zscore(Z)
    P = np.column_stack([Zs / 2.0, _zscore(u[:, None])[0][:, 0]])
    clusters = two_means(P, np.random.default_rng(0), cfg.kmeans_restarts)
    ref = SVC(kernel="rbf", gamma=1.0 / 4, C=cfg.svm_c, tol=1e-6).fit(Zs, clusters)
    np.testing.assert_array_equal(res.labels, ref.predict(Zs))
    np.testing.assert_allclose(res.svm.decision(Zs), ref.decision_function(Zs), atol=2e-3)
