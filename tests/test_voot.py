"""VOOT and RandDOOT (appendix G): tree invariants, the two samplers, configuration errors, and a
statistical check against random search with twice the budget."""

from __future__ import annotations

import math

import numpy as np
import pytest

import lap3
from lap3 import Space, make_optimizer
from lap3.optimizers import VOOT, RandDOOT
from lap3.optimizers.voot import _ActionTree

H, A = 6, 2
TARGET = np.random.default_rng(7).uniform(-1.5, 1.5, (10, A))
SPACES = {"gauss": Space.gaussian(0.0, 1.0, dim=H * A), "box": Space.box(-2.0, 2.0, dim=H * A)}


def steps_cost(X: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """Sum over plan steps of (weighted) squared distances to a per-step target."""
    X = np.atleast_2d(X)
    h = X.shape[1] // A
    per_step = ((X.reshape(-1, h, A) - TARGET[:h]) ** 2).sum(axis=2)
    w = np.ones(h) if weights is None else weights
    return (per_step * w).sum(axis=1)


def drive(opt: _ActionTree, sizes: list[int], tell_last: bool = True) -> list[np.ndarray]:
    """Ask in the given batch sizes, telling each batch (in reverse order every other time)."""
    asked = []
    for k, n in enumerate(sizes):
        X = opt.ask(n)
        asked.append(X)
        if tell_last or k < len(sizes) - 1:
            order = np.arange(n)[:: -1 if k % 2 else 1]
            opt.tell(X[order], steps_cost(X[order]))
    return asked


def all_nodes(opt: _ActionTree) -> range:
    return range(opt.n_nodes)


# -- tree invariants --------------------------------------------------------------------------
@pytest.mark.parametrize("method", ["voot", "randdoot"])
@pytest.mark.parametrize("space", list(SPACES), ids=list(SPACES))
@pytest.mark.parametrize("max_depth", [None, 4])
def test_tree_invariants(method: str, space: str, max_depth: int | None) -> None:
    opt = make_optimizer(method, SPACES[space], seed=0, max_depth=max_depth)
    assert isinstance(opt, _ActionTree)
    drive(opt, [1, 5, 3, 20, 7, 1, 12, 9], tell_last=False)  # the last 9 stay pending
    c = opt.config
    D = H if max_depth is None else max_depth
    assert opt.tree_depth == D
    told_values = set((-opt.store.values).tolist())
    n_pending = 0
    for u in all_nodes(opt):
        N, P, V = opt.node_stats(u)
        kids = opt.children(u)
        depth = int(opt._depth[u])
        assert opt.n_children(u) == len(kids)
        if depth == D:
            assert kids == []
            n_pending += P
            if N:
                assert V in told_values  # a leaf's value is the best reward told through it
            else:
                assert V == -np.inf
            continue
        assert kids, "every node above the tree's bottom has a child"
        if depth == H - 1:
            # last level of a full-horizon tree: every visit adds an action (no exact re-evaluation)
            assert len(kids) == N + P
        else:
            # progressive widening: a child is added only while m < k * n^alpha
            assert len(kids) <= max(1, math.ceil(c.widening_k * (N + P) ** c.widening_alpha))
        stats = [opt.node_stats(k) for k in kids]
        assert N == sum(s[0] for s in stats)  # told visits add up
        assert P == sum(s[1] for s in stats)  # so do pending ones
        assert V == max(s[2] for s in stats)  # max backup: the best value below
        assert all(int(opt._depth[k]) == depth + 1 and int(opt._parent[k]) == u for k in kids)
    root = opt.node_stats(0)
    assert root[0] == opt.n_told and root[1] == opt.n_pending == n_pending == 9
    assert root[2] == -opt.best_value
    # the best told plan starts with the actions along the path of best values
    u, acts = 0, []
    while opt.children(u):
        u = max(opt.children(u), key=lambda k: opt.node_stats(k)[2])
        acts.append(opt._act[u])
    assert opt.best_x is not None
    np.testing.assert_array_equal(opt.best_x[: D * A], np.concatenate(acts))


@pytest.mark.parametrize("method", ["voot", "randdoot"])
def test_one_batch_spreads_over_the_tree(method: str) -> None:
    opt = make_optimizer(method, SPACES["gauss"], seed=1)
    X = opt.ask(20)
    assert len(np.unique(X, axis=0)) == 20
    assert opt.n_children(0) > 1  # pending (virtual) visits make the root widen within one batch
    assert opt.node_stats(0) == (0, 20, -np.inf)


@pytest.mark.parametrize("method", ["voot", "randdoot"])
def test_tail_beyond_max_depth_comes_from_the_prior(method: str) -> None:
    space = Space.box(-1.0, 3.0, dim=H * A)
    opt = make_optimizer(method, space, seed=2, max_depth=2)
    X = np.concatenate(drive(opt, [10] * 6))
    assert opt.tree_depth == 2 and int(opt._depth[: opt.n_nodes].max()) == 2
    tail = X[:, 2 * A :]
    assert (tail >= -1.0).all() and (tail <= 3.0).all()
    assert len(np.unique(tail, axis=0)) == len(tail)  # a fresh prior draw each time
    assert abs(tail.mean() - 1.0) < 0.15  # uniform in the box


@pytest.mark.parametrize("method", ["voot", "randdoot"])
def test_foreign_tells_are_stored_not_in_the_tree(method: str) -> None:
    opt = make_optimizer(method, SPACES["gauss"], seed=3)
    drive(opt, [4, 4])
    nodes, root = opt.n_nodes, opt.node_stats(0)
    Xf = np.full((2, H * A), 0.25)
    Xf[1] = TARGET[:H].ravel()
    opt.tell(Xf, [np.nan, -5.0])
    assert opt.n_told == 10 and opt.n_nodes == nodes and opt.node_stats(0) == root
    np.testing.assert_array_equal(opt.best_x, Xf[1])
    drive(opt, [3])
    assert opt.node_stats(0)[0] == 11


def test_action_dim_default_and_explicit() -> None:
    assert make_optimizer("voot", Space.gaussian(0.0, 1.0, dim=10)).action_dim == 2  # type: ignore[attr-defined]
    opt = make_optimizer("randdoot", Space.box(-1, 1, dim=5))
    assert (opt.action_dim, opt.horizon) == (1, 5)  # type: ignore[attr-defined]
    opt = make_optimizer("voot", Space.gaussian(0.0, 1.0, dim=10), action_dim=5)
    assert (opt.action_dim, opt.horizon) == (5, 2)  # type: ignore[attr-defined]


# -- VOOT: Voronoi cells ----------------------------------------------------------------------
class RecordingVOOT(VOOT):
    """Records, for each in-tree widening, the siblings, their values and the new action."""

    def _setup_sampler(self) -> None:
        super()._setup_sampler()
        self.records: list[tuple[np.ndarray, np.ndarray, np.ndarray, bool]] = []

    def _widen(self, u: int, d: int) -> int:
        kids = self.children(u)
        sites, values = self._act[kids].copy(), self._V[kids].copy()
        explored = self.n_explore
        c = super()._widen(u, d)
        self.records.append((sites, values, self._act[c].copy(), self.n_explore > explored))
        return c


@pytest.mark.parametrize("space", list(SPACES), ids=list(SPACES))
@pytest.mark.parametrize("exploration", [0.0, 0.3])
def test_voot_new_children_lie_in_the_best_childs_voronoi_cell(space: str, exploration: float) -> None:
    opt = RecordingVOOT(SPACES[space], seed=4, exploration=exploration)
    drive(opt, [1] * 40 + [8] * 10)
    local = 0
    for sites, values, a, explored in opt.records:
        if explored:
            assert exploration > 0 or not np.isfinite(values).any()
            continue
        local += 1
        b = int(np.argmax(values))  # the best told sibling
        d2 = ((sites - a) ** 2).sum(axis=1)
        assert d2[b] <= d2.min() + 1e-12
        assert d2[b] > 0  # a new action, not a copy of the best
    assert local == opt.n_local > 50 and opt.n_fallback == 0
    # prior draws: the exploration coin, or no sibling told yet (pending ones in a batch)
    with_told = [r[3] for r in opt.records if np.isfinite(r[1]).any()]
    if exploration == 0.0:
        assert not any(with_told)
    else:
        assert 0.15 < np.mean(with_told) < 0.45


def test_voot_pure_exploration_draws_from_the_prior() -> None:
    opt = VOOT(SPACES["gauss"], seed=5, exploration=1.0)
    drive(opt, [5] * 10)
    assert opt.n_local == 0 and opt.n_explore > 0


# -- RandDOOT: axis-aligned cells ---------------------------------------------------------------
@pytest.mark.parametrize("space,action_dim", [("gauss", 2), ("box", 2), ("box", 3)])
def test_randdoot_cells_partition_the_action_range(space: str, action_dim: int) -> None:
    opt = RandDOOT(SPACES[space], seed=6, action_dim=action_dim)
    drive(opt, [1] * 30 + [10] * 8)
    horizon = H * A // action_dim
    # the box's bounds, or x0 +- cell_sigmas * sigma0 = 0 +- 2 * 1 for the Gaussian space
    root_lo, root_hi = np.full(action_dim, -2.0), np.full(action_dim, 2.0)
    split_nodes = 0
    for u in all_nodes(opt):
        if int(opt._depth[u]) >= horizon:
            continue
        lo, hi, cell_kids = opt.cells(u)
        assert cell_kids == opt.children(u)  # one cell per child, in creation order
        assert (lo >= root_lo).all() and (hi <= root_hi).all() and (lo < hi).all()
        acts = opt._act[cell_kids]
        assert ((acts >= lo) & (acts <= hi)).all()  # every action lies in its own cell
        vol = np.prod(hi - lo, axis=1)
        assert vol.sum() == pytest.approx(np.prod(root_hi - root_lo), rel=1e-12)
        for i in range(len(vol)):  # disjoint interiors: cells only touch
            overlap = np.minimum(hi[i], hi[i + 1 :]) - np.maximum(lo[i], lo[i + 1 :])
            assert (overlap.min(axis=1) <= 1e-12).all()
        split_nodes += len(cell_kids) > 2
    assert split_nodes > 3


def test_randdoot_splits_the_optimistic_cell_along_its_longest_side() -> None:
    opt = RandDOOT(Space.box(0.0, 1.0, dim=2), seed=7, action_dim=2, exploration=0.0)
    for _ in range(30):
        X = opt.ask(1)
        opt.tell(X, ((X - 0.3) ** 2).sum(axis=1))
    lo, hi, kids = opt.cells(0)
    widths = hi - lo
    # exploration 0: the best cell is split every time, so the best action's cell is the smallest
    best = int(np.argmax(opt._V[kids]))
    assert np.prod(widths[best]) == np.prod(widths, axis=1).min()
    # halving the longest side keeps every cell's aspect ratio within 2
    assert (widths.max(axis=1) / widths.min(axis=1) <= 2.0 + 1e-12).all()
    assert np.abs(opt._act[kids[best]] - 0.3).max() < 0.1


# -- configuration ------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "method,options,match",
    [("voot", {"action_dim": 4}, "action_dim=4 does not divide"),
     ("randdoot", {"action_dim": 5}, "action_dim=5 does not divide"),
     ("voot", {"action_dim": 0}, "action_dim: expected a positive integer"),
     ("voot", {"action_dim": 2.0}, "action_dim: expected an? .*integer"),
     ("voot", {"exploration": 1.5}, "exploration: expected a probability"),
     ("randdoot", {"exploration": -0.1}, "exploration: expected a finite number"),
     ("voot", {"widening_k": 0.0}, "widening_k"),
     ("randdoot", {"widening_alpha": 1.5}, "widening_alpha"),
     ("voot", {"max_depth": 0}, "max_depth"),
     ("randdoot", {"ucb_c": -1.0}, "ucb_c"),
     ("voot", {"shrink": 1.0}, "shrink"),
     ("voot", {"max_tries": 0}, "max_tries"),
     ("voot", {"local_sigma": np.inf}, "local_sigma"),
     ("randdoot", {"cell_sigmas": 0.0}, "cell_sigmas"),
     ("randdoot", {"local_sigma": 0.1}, "unknown option")])
def test_bad_config_gives_clear_errors(method: str, options: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        make_optimizer(method, Space.gaussian(0.0, 1.0, dim=6), **options)


def test_registered_and_exported() -> None:
    assert {"voot", "randdoot"} <= set(lap3.available_methods())
    assert type(make_optimizer("voot", SPACES["gauss"])) is VOOT
    assert type(make_optimizer("randdoot", SPACES["gauss"])) is RandDOOT


# -- statistics ---------------------------------------------------------------------------------
@pytest.mark.parametrize("method", ["voot", "randdoot"])
def test_beats_random_search_with_twice_the_budget(method: str) -> None:
    """H=10 plan steps of 2 actions, cost a discounted sum of per-step quadratics (early steps
    weigh most, as in sequential decisions); median best over 5 seeds at N vs random at 2N."""
    weights = 0.6 ** np.arange(10)
    space = Space.gaussian(0.0, 1.0, dim=20)
    N = 1000

    def f(X: np.ndarray) -> np.ndarray:
        return steps_cost(X, weights)

    ours = [lap3.minimize(f, space, N, method=method, seed=s, vectorized=True, batch_size=10).fun
            for s in range(5)]
    rs = [lap3.minimize(f, space, 2 * N, method="random", seed=100 + s, vectorized=True,
                        batch_size=10).fun for s in range(5)]
    assert np.median(ours) < np.median(rs)
