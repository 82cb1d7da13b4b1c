"""The novelty bonus on the tree's utilities (lap3.partition.novelty, LaP3Config.novelty)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from sklearn.neighbors import NearestNeighbors

from lap3 import LaP3Config
from lap3.optimizers.lap3 import LaP3
from lap3.partition import novelty as novelty_mod
from lap3.partition.novelty import KnnNovelty, knn_novelty, novelty_utility
from lap3.space import Space


@pytest.mark.parametrize("n,k", [(40, 1), (40, 5), (700, 10)])  # 700 > one block of rows
def test_knn_novelty_matches_scikit_learn_neighbours(n: int, k: int) -> None:
    Z = np.random.default_rng(n + k).normal(size=(n, 3)) * [1.0, 5.0, 0.1] + 100.0
    dist, _ = NearestNeighbors(n_neighbors=k + 1).fit(Z).kneighbors(Z)  # itself first
    ref = dist[:, 1:].mean(axis=1)
    np.testing.assert_allclose(knn_novelty(Z, k), ref / ref.max(), rtol=1e-7, atol=1e-9)


def test_an_isolated_latent_is_the_most_novel_and_duplicates_are_not() -> None:
    Z = np.zeros((30, 2))
    Z[:10, 0] = np.arange(10) * 0.01  # a tight cluster
    Z[10:29] = [1.0, 1.0]  # 19 duplicates
    Z[29] = [-5.0, 3.0]  # alone
    nov = knn_novelty(Z, 3)
    assert nov[29] == 1.0 and np.all(nov[:29] < 0.2)
    assert np.all(nov[10:29] == 0.0)


def test_knn_novelty_edge_cases_and_bad_input() -> None:
    assert knn_novelty(np.ones((1, 2)), 5).tolist() == [0.0]  # no other row
    assert knn_novelty(np.ones((4, 2)), 2).tolist() == [0.0] * 4  # all equal
    two = knn_novelty(np.array([[0.0], [2.0]]), 10)  # k above n - 1: every other row
    assert two.tolist() == [1.0, 1.0]
    with pytest.raises(ValueError, match="k must be"):
        knn_novelty(np.ones((4, 2)), 0)
    with pytest.raises(ValueError, match="2-D"):
        knn_novelty(np.ones(4), 1)


def test_kept_distances_give_the_fresh_result_bit_for_bit_as_the_samples_grow() -> None:
    """KnnNovelty against knn_novelty (and so against scikit-learn, above) on a growing set:
    identical at every size, also across a block boundary (512 rows) and when rows change."""
    rng = np.random.default_rng(0)
    Z = rng.normal(size=(1100, 40)) * np.linspace(0.1, 5.0, 40)
    cache = KnnNovelty()
    for n in (2, 20, 21, 40, 300, 520, 600, 1100):
        np.testing.assert_array_equal(cache(Z[:n], 10), knn_novelty(Z[:n], 10))
    assert cache._D is not None and cache._D.shape == (1100, 1100)
    np.testing.assert_array_equal(cache._D, cache._D.T)
    moved = Z.copy()
    moved[7] += 3.0  # an earlier latent changed (a re-encoding latent): start afresh
    np.testing.assert_array_equal(cache(moved, 10), knn_novelty(moved, 10))
    fewer = Z[:50] * 2.0  # fewer rows than before
    np.testing.assert_array_equal(cache(fewer, 3), knn_novelty(fewer, 3))


def test_kept_distances_fall_back_to_blocks_above_the_cap(monkeypatch) -> None:
    monkeypatch.setattr(novelty_mod, "CACHE_MAX_ROWS", 30)
    Z = np.random.default_rng(1).normal(size=(60, 3))
    cache = KnnNovelty()
    cache(Z[:20], 4)
    np.testing.assert_array_equal(cache(Z, 4), knn_novelty(Z, 4))
    assert cache._D is None


def test_novelty_utility_adds_weight_times_range_times_novelty() -> None:
    Z = np.array([[0.0], [0.1], [0.2], [3.0]])
    u = np.array([-4.0, -1.0, -2.0, -9.0])
    nov = knn_novelty(Z, 1)
    np.testing.assert_allclose(novelty_utility(u, Z, 0.5, 1), u + 0.5 * 8.0 * nov)
    assert novelty_utility(u, Z, 0.5, 1)[3] == -9.0 + 0.5 * 8.0  # the isolated one: + w * range
    assert novelty_utility(u, Z, 0.0, 1) is u
    flat = np.full(4, -3.0)
    assert novelty_utility(flat, Z, 0.5, 1).tolist() == flat.tolist()  # no range, no bonus


def test_lap3_builds_its_tree_on_the_bonus_and_returns_the_true_best() -> None:
    space = Space.box(np.zeros(2), np.ones(2))
    opt = LaP3(space, seed=3, config=LaP3Config(n_init=30, novelty=0.5, novelty_k=3,
                                                repartition_every=10))
    X = opt.ask(30)
    values = ((X - 0.2) ** 2).sum(axis=1)
    features = np.c_[X[:, :1], np.zeros(30)]
    features[0] = [50.0, 50.0]  # one rare latent
    opt.tell(X, values, features)
    opt.ask(5)  # builds the tree
    assert opt.tree is not None
    u = -values
    expect = u + 0.5 * np.ptp(u) * knn_novelty(features, 3)
    np.testing.assert_allclose(opt.tree.utility, expect)
    assert opt.tree.utility[0] == pytest.approx(u[0] + 0.5 * np.ptp(u))
    assert opt.best_value == values.min()  # the bonus never enters the result
    regions = opt.diagnostics()  # per-leaf values are the objective's, not the bonus's
    rows = np.concatenate([r["rows"] for r in regions])
    assert sorted(rows.tolist()) == list(range(30))
    for r in regions:
        assert r["best_value"] == values[r["rows"]].min()
    Y = opt.ask(10)  # the next rebuild reuses the 30 samples' distances
    opt.tell(Y, ((Y - 0.2) ** 2).sum(axis=1), np.c_[Y[:, :1], np.zeros(10)])
    opt.ask(1)
    assert opt._novelty._Z is not None and len(opt._novelty._Z) == len(opt.tree.Z) == 40
    np.testing.assert_array_equal(opt._novelty._Z, opt.tree.Z)


@pytest.mark.parametrize("field,value,msg", [("novelty", -0.1, "novelty: expected a finite"),
                                             ("novelty", float("nan"), "novelty: expected"),
                                             ("novelty_k", 0, "novelty_k: expected an integer")])
def test_bad_novelty_options_name_the_field(field: str, value: float, msg: str) -> None:
    with pytest.raises(ValueError, match=msg):
        LaP3Config(**{field: value})


def test_benchmark_labels_set_the_novelty_options() -> None:
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    import bench_minigrid
    import bench_nav

    _, opts, *_ = bench_minigrid.method_options("lap3-cat-state-nov0.3-novk30")
    assert (opts["novelty"], opts["novelty_k"]) == (0.3, 30)
    _, opts, *_ = bench_nav.method_options("lap3-ar-strict-nov0.5", "MazeS4")
    assert opts["novelty"] == 0.5
    assert bench_nav.method_options("lap3-ar-strict", "MazeS4")[1]["novelty"] == 0.0
