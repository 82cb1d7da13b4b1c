"""Leaf budgets, the "most diluted region first" splitting policy (appendix B.5) and batches
spread over the top-UCB leaves by pending visits."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lap3 import Space
from lap3.diagnostics import c_k_estimate
from lap3.partition import PartitionTree, SplitConfig, select_leaf
from lap3.registry import make_optimizer

from .conftest import ackley, assert_resumes_exactly
from .paired import ACTIVE, BUDGET, PAIRED, assert_beats, best_values, random_search_2x

SMALL = {"n_init": 10, "repartition_every": 10, "leaf_size": 8}


def make_tree(max_leaves=None, policy="breadth", n=400, seed=0):
    rng = np.random.default_rng(seed)
    Z = rng.uniform(-2, 2, size=(n, 3))
    u = -np.abs(Z - 0.5).sum(1) ** 0.5  # heavy spread in some regions
    return PartitionTree(Z, u, 20, SplitConfig(), entropy=7, epoch=1, max_leaves=max_leaves,
                         split_policy=policy, dim=3)


def leaf_sets(tree):
    return {lf.path: lf.indices.tolist() for lf in tree.build_all()}


@pytest.mark.parametrize("policy", ["breadth", "diluted"])
@pytest.mark.parametrize("budget", [1, 2, 5, 9])
def test_leaf_budget_partitions_every_sample(policy, budget):
    tree = make_tree(budget, policy)
    leaves = tree.build_all()
    assert len(leaves) == budget
    idx = np.sort(np.concatenate([lf.indices for lf in leaves]))
    assert np.array_equal(idx, np.arange(400))
    for lf in leaves:  # membership walk agrees with the truncated tree
        assert tree.contains(lf, tree.Z[lf.indices]).all()


def test_large_budget_gives_algorithm_2_tree_for_both_policies():
    full = leaf_sets(make_tree())
    assert leaf_sets(make_tree(10_000, "breadth")) == full
    assert leaf_sets(make_tree(10_000, "diluted")) == full


def test_breadth_budget_splits_shallowest_first():
    depths = [lf.depth for lf in make_tree(4, "breadth").build_all()]
    assert sorted(depths) == [2, 2, 2, 2]


def test_diluted_policy_splits_the_largest_c_k_leaf():
    for seed in range(4):
        two = make_tree(2, "diluted", seed=seed)
        good, bad = two.root.children
        c = [c_k_estimate(-two.utility[ch.indices], 0.5, dim=3) for ch in (good, bad)]
        three = make_tree(3, "diluted", seed=seed)
        split = [ch.children is not None for ch in three.root.children]
        assert split == [c[0] >= c[1], c[0] < c[1]]


def test_bad_policy_and_budget_are_named():
    with pytest.raises(ValueError, match="split_policy"):
        make_tree(4, "widest")
    with pytest.raises(ValueError, match="max_leaves"):
        make_tree(0)
    sp = Space.box(-1, 1, dim=2)
    with pytest.raises(ValueError, match="needs max_leaves"):
        make_optimizer("lap3", sp, split_policy="diluted")
    with pytest.raises(ValueError, match="batch"):
        make_optimizer("lap3", sp, batch="spread")


def test_pending_visits_lower_the_exploration_bonus():
    tree = make_tree()
    rng = np.random.default_rng(0)
    first = select_leaf(tree, rng, cp=5.0, form="log")
    for node in first:
        node.pending += 50
    second = select_leaf(tree, rng, cp=5.0, form="log")
    assert second[-1] is not first[-1]


def test_ucb_batch_spreads_over_leaves_and_clears_pending():
    opt = make_optimizer("lap3", Space.box(-5, 5, dim=4), seed=1, batch="ucb", cp=0.5,
                         normalize=True, **SMALL)
    spread = []
    for _ in range(12):
        X = opt.ask(8)
        assert X.shape == (8, 4)
        if opt.tree is not None:
            leaves = {path[-1].path for _, path, _ in opt._ticket_info.values()}
            spread.append(len(leaves))
        opt.tell(X, ackley(X))
        if opt.tree is not None:
            stack = [opt.tree.root]
            while stack:
                node = stack.pop()
                assert node.pending == 0
                stack.extend(node.children or ())
    assert max(spread) > 1


@pytest.mark.parametrize("opts", [{"batch": "ucb"}, {"max_leaves": 4, "split_policy": "diluted"},
                                  {"max_leaves": 3}])
def test_options_reproducible_resumable_and_improve(opts):
    sp = Space.box(-5, 10, dim=3)
    assert_resumes_exactly("lap3", sp, ackley, steps=30, seed=9, **SMALL, **opts)
    # With the tree steering (fresh CMA-ES per selection, Cp 0.5; under the defaults these
    # options leave a short run unchanged): beats random search given twice the budget, on 20
    # paired seeds.
    assert_beats(best_values("lap3", BUDGET, **PAIRED, **ACTIVE, **opts), random_search_2x())


@settings(max_examples=25, deadline=None)
@given(st.integers(5, 60), st.integers(1, 4), st.integers(1, 12), st.integers(0, 10_000))
def test_fuzzed_budgeted_trees_partition_degenerate_data(n, k, budget, seed):
    rng = np.random.default_rng(seed)
    Z = np.round(rng.normal(size=(n, k)), 1)  # ties and duplicates
    u = np.round(rng.normal(size=n), 1)
    for policy in ("breadth", "diluted"):
        tree = PartitionTree(Z, u, 4, SplitConfig(), entropy=seed, epoch=0, max_leaves=budget,
                             split_policy=policy, dim=k)
        leaves = tree.build_all()
        assert 1 <= len(leaves) <= budget
        assert np.array_equal(np.sort(np.concatenate([lf.indices for lf in leaves])),
                              np.arange(n))
