"""The LaP3 core against independent oracles (docs/algorithm.md §4-7).

Every expected value here is computed by hand from the formulas of docs/algorithm.md (or by
scikit-learn), never by calling the function under test:

* UCB = v + 2 Cp sqrt(2 g(n_parent) / n_child), g = sqrt (authors' code) or log (paper text),
  visits counting pending candidates, values mapped (v - shift) / scale; the MCTS walk takes the
  best child at each level (§5);
* the split: the SVM boundary equals scikit-learn's ``SVC.decision_function`` on the same
  standardised input, and 2-means reaches scikit-learn's ``KMeans`` objective (§4);
* the CMA-ES warm start: the log-weighted recombination of the leaf's best <= top_k samples and
  sigma0 = max(sigma_min, mean per-coordinate std) * sigma_mult (§6);
* back-propagation: n += 1, max and sum of utilities updated on the walked path only (§7).
"""

import math

import numpy as np
import pytest
from sklearn.cluster import KMeans
from sklearn.svm import SVC

from lap3 import LaP3Config, Space, make_optimizer
from lap3.partition.split import SplitConfig, split_node, two_means
from lap3.partition.tree import Node, PartitionTree
from lap3.partition.ucb import select_leaf, ucb_scores
from lap3.samplers import CMAESSampler, LeafContext
from lap3.samplers.cmaes import warm_start

from .conftest import ackley


# -- oracles -----------------------------------------------------------------------------------
def ucb_oracle(v: float, n: int, pending: int, n_parent: int, cp: float, form: str,
               shift: float = 0.0, scale: float = 1.0) -> float:
    """docs/algorithm.md §5, written out."""
    g = math.sqrt(n_parent) if form == "sqrt" else math.log(n_parent)
    return (v - shift) / scale + 2.0 * cp * math.sqrt(2.0 * g / (n + pending))


def node_value(node: Node, value: str) -> float:
    return node.vmax if value == "max" else node.vsum / node.n


def oracle_walk(tree: PartitionTree, cp: float, value: str, form: str, shift: float = 0.0,
                scale: float = 1.0) -> list[tuple[int, ...]] | None:
    """The root-to-leaf path (as child-choice tuples) that the documented walk (§5) takes; None
    when a level has a tie (then the walk is random)."""
    node = tree.root
    out = [node.path]
    while True:
        ch = tree.expand(node)  # the tree's structure, not its selection
        if ch is None:
            return out
        n_par = node.n + node.pending
        s = [ucb_oracle(node_value(c, value), c.n, c.pending, n_par, cp, form, shift, scale)
             for c in ch]
        if abs(s[0] - s[1]) < 1e-9:
            return None
        node = ch[int(np.argmax(s))]
        out.append(node.path)


def all_nodes(tree: PartitionTree, expand: bool = False) -> list[Node]:
    """Every node built so far (or of the full tree with ``expand``)."""
    out, stack = [], [tree.root]
    while stack:
        node = stack.pop()
        out.append(node)
        ch = tree.expand(node) if expand else node.children
        stack.extend(ch or ())
    return out


def four_blob_tree(seed: int = 0, per: int = 15) -> PartitionTree:
    rng = np.random.default_rng(seed)
    centres = np.array([[0.0, 0.0], [6.0, 0.0], [0.0, 6.0], [6.0, 6.0]])
    Z = np.concatenate([c + 0.5 * rng.standard_normal((per, 2)) for c in centres])
    u = rng.standard_normal(Z.shape[0])
    tree = PartitionTree(Z, u, leaf_size=10, config=SplitConfig(), entropy=seed, epoch=1)
    tree.build_all()
    return tree


def inertia(P: np.ndarray, labels: np.ndarray) -> float:
    return float(sum(((P[labels == k] - P[labels == k].mean(axis=0)) ** 2).sum()
                     for k in np.unique(labels)))


def _standardised(Z: np.ndarray, u: np.ndarray, weight: float = 1.0) -> np.ndarray:
    """§4 as documented: z-scored latent / sqrt(k), z-scored value."""
    k = Z.shape[1]
    return np.hstack([(Z - Z.mean(0)) / Z.std(0) / math.sqrt(k),
                      weight * ((u - u.mean()) / u.std())[:, None]])


# -- 1. UCB --------------------------------------------------------------------------------------
def _node(n: int, vmax: float, vsum: float, pending: int = 0) -> Node:
    return Node(indices=np.arange(n), path=(0,), n=n, vmax=vmax, vsum=vsum, pending=pending)


def test_ucb_scores_by_hand_both_forms_with_pending_shift_and_scale():
    a = _node(3, vmax=0.5, vsum=0.9, pending=1)  # 4 visits
    b = _node(12, vmax=0.8, vsum=6.0)
    # sqrt form, n_parent 16: g = 4. a: 0.5 + 2 * 1 * sqrt(8 / 4); b: 0.8 + 2 sqrt(8 / 12).
    np.testing.assert_allclose(ucb_scores([a, b], 16, 1.0, "max", "sqrt", 0.0, 1.0),
                               [0.5 + 2 * math.sqrt(2), 0.8 + 2 * math.sqrt(2 / 3)], rtol=1e-12)
    # log form: g = ln 16 = 2.7725887...
    np.testing.assert_allclose(ucb_scores([a, b], 16, 1.0, "max", "log", 0.0, 1.0),
                               [0.5 + 2 * math.sqrt(2 * 2.772588722239781 / 4),
                                0.8 + 2 * math.sqrt(2 * 2.772588722239781 / 12)], rtol=1e-12)
    # mean value (vsum / n, pending not part of the mean), shift and scale, cp 0.25.
    np.testing.assert_allclose(
        ucb_scores([a, b], 16, 0.25, "mean", "sqrt", -1.0, 4.0),
        [(0.3 + 1.0) / 4.0 + 0.5 * math.sqrt(2), (0.5 + 1.0) / 4.0 + 0.5 * math.sqrt(2 / 3)],
        rtol=1e-12)
    rng = np.random.default_rng(0)
    for _ in range(200):
        kids = [_node(int(rng.integers(1, 50)), float(rng.normal()), float(rng.normal()),
                      int(rng.integers(0, 5))) for _ in range(3)]
        n_par = int(rng.integers(3, 400))
        cp, shift, scale = float(rng.uniform(0, 3)), float(rng.normal()), float(rng.uniform(.1, 5))
        for form in ("sqrt", "log"):
            for value in ("max", "mean"):
                want = [ucb_oracle(node_value(c, value), c.n, c.pending, n_par, cp, form, shift,
                                   scale) for c in kids]
                got = ucb_scores(kids, n_par, cp, value, form, shift, scale)
                np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)


def _two_leaf_tree() -> PartitionTree:
    rng = np.random.default_rng(1)
    Z = np.concatenate([rng.normal(-3, 0.3, (30, 2)), rng.normal(3, 0.3, (30, 2))])
    u = np.concatenate([rng.uniform(0, 0.5, 30), rng.uniform(0, 1.0, 30)])
    tree = PartitionTree(Z, u, leaf_size=40, config=SplitConfig(), entropy=0, epoch=1)
    assert tree.expand(tree.root) is not None and not any(map(tree.expand, tree.root.children))
    return tree


@pytest.mark.parametrize("form", ["sqrt", "log"])
def test_select_leaf_takes_the_less_visited_child_when_exploration_pays(form):
    tree = _two_leaf_tree()
    good, bad = tree.root.children
    good.n, good.vmax, bad.n, bad.vmax = 58, 1.0, 2, 0.6
    tree.root.n = 60
    g = math.sqrt(60) if form == "sqrt" else math.log(60)
    # Exact bonus gap between the two children at cp = 1, by hand.
    gap = 2 * math.sqrt(2 * g) * (1 / math.sqrt(2) - 1 / math.sqrt(58))
    rng = np.random.default_rng(0)
    assert select_leaf(tree, rng, cp=0.0, form=form)[-1] is good  # no exploration: max wins
    # cp so that the bonus gap is 1.15x the value gap (0.4): the bad child wins by hand, but
    # would lose with a bonus 2 sqrt(2) times smaller (or, for the sqrt form, with g = log).
    cp = 1.15 * 0.4 / gap
    assert ucb_oracle(0.6, 2, 0, 60, cp, form) > ucb_oracle(1.0, 58, 0, 60, cp, form)
    assert select_leaf(tree, rng, cp=cp, form=form)[-1] is bad
    assert select_leaf(tree, rng, cp=0.85 * 0.4 / gap, form=form)[-1] is good
    # Pending candidates count as visits: 10 pending on the bad child tip it back.
    bad.pending = 10
    assert ucb_oracle(0.6, 2, 10, 60, cp, form) < ucb_oracle(1.0, 58, 0, 60, cp, form)
    assert select_leaf(tree, rng, cp=cp, form=form)[-1] is good


def test_select_leaf_sqrt_and_log_disagree_where_the_hand_computation_says():
    tree = _two_leaf_tree()
    good, bad = tree.root.children
    good.n, good.vmax, bad.n, bad.vmax = 58, 1.0, 2, 0.6
    tree.root.n = 60
    rng = np.random.default_rng(0)
    # sqrt(60) = 7.75 > ln(60) = 4.09: pick cp where only the sqrt bonus is large enough.
    gaps = {f: 2 * math.sqrt(2 * g) * (1 / math.sqrt(2) - 1 / math.sqrt(58))
            for f, g in (("sqrt", math.sqrt(60)), ("log", math.log(60)))}
    cp = 0.4 / math.sqrt(gaps["sqrt"] * gaps["log"])  # between the two thresholds
    assert select_leaf(tree, rng, cp=cp, form="sqrt")[-1] is bad
    assert select_leaf(tree, rng, cp=cp, form="log")[-1] is good


@pytest.mark.parametrize("value", ["max", "mean"])
@pytest.mark.parametrize("form", ["sqrt", "log"])
def test_select_leaf_walk_matches_hand_walk_on_a_deep_tree(form, value):
    tree = four_blob_tree()
    nodes = all_nodes(tree)
    assert max(nd.depth for nd in nodes) >= 2
    rng = np.random.default_rng(7)
    checked = 0
    for trial in range(60):
        for nd in nodes:  # arbitrary statistics, so every level's choice is exercised
            nd.n = int(rng.integers(1, 60))
            nd.pending = int(rng.integers(0, 4))
            nd.vmax = float(rng.normal())
            nd.vsum = float(rng.normal()) * nd.n
        cp = float(rng.choice([0.05, 0.3, 1.0, 3.0]))
        shift, scale = float(rng.normal()), float(rng.uniform(0.2, 3.0))
        want = oracle_walk(tree, cp, value, form, shift, scale)
        if want is None:
            continue
        got = select_leaf(tree, rng, cp, value, form, shift, scale)
        assert [nd.path for nd in got] == want, trial
        checked += 1
    assert checked >= 50


def test_select_leaf_without_descent_lets_every_leaf_compete_under_the_root_count():
    tree = four_blob_tree()
    leaves = tree.build_all()
    assert len(leaves) >= 3
    rng = np.random.default_rng(3)
    for _ in range(40):
        for nd in all_nodes(tree):
            nd.n, nd.pending = int(rng.integers(1, 60)), int(rng.integers(0, 3))
            nd.vmax = float(rng.normal())
            nd.vsum = nd.vmax * nd.n
        n_root = tree.root.n + tree.root.pending
        s = [ucb_oracle(lf.vmax, lf.n, lf.pending, n_root, 1.0, "sqrt") for lf in leaves]
        path = select_leaf(tree, rng, 1.0, "max", "sqrt", descend=False)
        assert path[-1] is leaves[int(np.argmax(s))]
        assert path[0] is tree.root and all(
            b.parent is a for a, b in zip(path, path[1:], strict=False))


def test_lap3_walk_is_the_hand_walk_on_normalised_values():
    """The optimiser passes Cp, the form, the node value and the value normalisation (shift =
    -worst value, scale = value range) to the walk: its selections equal the hand walk."""
    for form, value in (("sqrt", "max"), ("log", "mean")):
        opt = make_optimizer("lap3", Space.box(-5, 5, dim=3), seed=4, n_init=30, leaf_size=8,
                             repartition_every=10_000, repartition_growth=0.0, cp=0.7, ucb=form,
                             node_value=value, normalize=True)
        told = []
        X = opt.ask(30)
        told.extend(ackley(X))
        opt.tell(X, ackley(X))
        X = opt.ask(1)  # builds the tree
        told.extend(ackley(X))
        opt.tell(X, ackley(X))
        checked = 0
        for _ in range(25):
            vhi, vlo = max(told), min(told)
            want = oracle_walk(opt.tree, 0.7, value, form, shift=-vhi, scale=vhi - vlo)
            X = opt.ask(1)
            if want is not None:
                assert [nd.path for nd in opt.last_path] == want
                checked += 1
            told.extend(ackley(X))
            opt.tell(X, ackley(X))
        assert checked >= 20
        assert len({nd.path for nd in opt.tree.build_all()}) >= 3


# -- 2. the split against scikit-learn ---------------------------------------------------------
def _blobs(seed: int, n: int = 40, k: int = 3):
    """Two tight, far apart blobs whose values differ too: every sensible 2-means gives the
    blobs."""
    rng = np.random.default_rng(seed)
    side = np.repeat([0, 1], n // 2)
    Z = 0.5 * rng.standard_normal((n, k)) + 4.0 * side[:, None] + rng.normal(size=k)
    u = 0.5 * rng.normal(size=n) + 4.0 * side
    return Z, u, side


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_svm_boundary_equals_sklearn_svc_decision_function(seed):
    Z, u, side = _blobs(seed, n=60, k=3)
    res = split_node(Z, u, np.random.default_rng(seed), SplitConfig())
    assert res is not None
    assert np.array_equal(res.labels, side) or np.array_equal(res.labels, 1 - side)
    mean, std = Z.mean(axis=0), Z.std(axis=0)
    np.testing.assert_allclose(res.mean, mean, rtol=1e-12)
    np.testing.assert_allclose(res.scale, std, rtol=1e-12)
    Zs = (Z - mean) / std
    rng = np.random.default_rng(seed + 10)
    Zq = np.concatenate([Z, rng.uniform(Z.min(0) - 1, Z.max(0) + 1, (200, 3))])
    Zqs = (Zq - mean) / std
    # §4's SVM (RBF, gamma = 1 / k, C = 1) on the clusters, which here are the blobs; the
    # cluster ids are the split's own (which blob is 0 is arbitrary).
    y = res.labels
    svc = SVC(kernel="rbf", gamma=1.0 / 3, C=1.0).fit(Zs, y)
    # The split fits libsvm on the precomputed kernel: the same problem, solved to libsvm's
    # stopping tolerance (1e-3) along a path that rounding may change.
    np.testing.assert_allclose(res.svm.decision(Zqs), svc.decision_function(Zqs), rtol=0, atol=2e-3)
    ref = svc.decision_function(Zqs)
    clear = np.abs(ref) > 5e-3
    assert np.array_equal(res.svm.decision(Zqs)[clear] > 0, ref[clear] > 0)
    assert np.array_equal(res.predict(Zq), svc.predict(Zqs))
    # The good side holds the higher max utility.
    assert u[res.labels == res.good_label].max() == u.max()
    assert np.array_equal(res.is_good(Zq), svc.predict(Zqs) == res.good_label)


@pytest.mark.parametrize("seed", [3, 4, 5])
def test_split_is_sklearn_svc_on_the_two_means_clusters_of_the_documented_input(seed):
    """Overlapping data: the split's SVM is scikit-learn's SVC fitted on the 2-means clusters of
    [z-scored latent / sqrt(k), z-scored value] (the split's generator, so the same restarts);
    2-means itself is checked against KMeans below."""
    rng = np.random.default_rng(seed)
    n, k = 80, 4
    Z = rng.standard_normal((n, k))
    u = Z[:, 0] + 0.3 * rng.standard_normal(n)
    res = split_node(Z, u, np.random.default_rng(seed), SplitConfig())
    assert res is not None
    P = _standardised(Z, u)
    clusters = two_means(P, np.random.default_rng(seed), restarts=SplitConfig().kmeans_restarts)
    assert clusters is not None
    assert inertia(P, clusters) <= KMeans(2, n_init=10, random_state=0).fit(P).inertia_ * 1.01
    Zs = (Z - Z.mean(0)) / Z.std(0)
    svc = SVC(kernel="rbf", gamma=1.0 / k, C=1.0).fit(Zs, clusters)
    assert np.array_equal(res.labels, svc.predict(Zs))
    Zqs = (1.5 * rng.standard_normal((300, k)) - Z.mean(0)) / Z.std(0)
    # The split fits libsvm on the precomputed kernel: the same problem, solved to libsvm's
    # stopping tolerance (1e-3) along a path that rounding may change.
    np.testing.assert_allclose(res.svm.decision(Zqs), svc.decision_function(Zqs), rtol=0, atol=2e-3)
    ref = svc.decision_function(Zqs)
    clear = np.abs(ref) > 5e-3
    assert np.array_equal(res.svm.decision(Zqs)[clear] > 0, ref[clear] > 0)


@pytest.mark.parametrize("seed", range(6))
def test_two_means_reaches_kmeans_objective_on_standardised_input(seed):
    rng = np.random.default_rng(seed)
    n, k = 120, 5
    Z = rng.standard_normal((n, k)) + rng.choice([-1.5, 1.5], size=(n, 1)) * rng.normal(size=k)
    u = -(Z**2).sum(1) + rng.normal(size=n)
    P = _standardised(Z, u)
    km = KMeans(2, n_init=10, random_state=seed).fit(P)
    labels = two_means(P, np.random.default_rng(seed), restarts=3)
    assert labels is not None
    assert inertia(P, labels) <= km.inertia_ * (1 + 1e-2)
    # A Lloyd fixed point: every point is nearest to its own cluster's mean.
    c = np.stack([P[labels == j].mean(0) for j in (0, 1)])
    d = ((P[:, None, :] - c[None]) ** 2).sum(-1)
    assert np.all(d[np.arange(n), labels] <= d.min(1) + 1e-9)


def test_two_means_equals_kmeans_labels_on_well_separated_data():
    for seed in range(5):
        Z, u, side = _blobs(seed, n=50, k=4)
        P = _standardised(Z, u)
        km = KMeans(2, n_init=10, random_state=0).fit(P).labels_
        labels = two_means(P, np.random.default_rng(seed))
        assert labels is not None
        assert np.array_equal(labels, km) or np.array_equal(labels, 1 - km)
        assert np.array_equal(km, side) or np.array_equal(km, 1 - side)


# -- 3. the CMA-ES warm start ------------------------------------------------------------------
def warm_oracle(X: np.ndarray, utility: np.ndarray, top_k: int, sigma_mult: float,
                sigma_min: float) -> tuple[np.ndarray, float]:
    """§6: best <= top_k samples, weights ln(k + 1/2) - ln(i), normalised; sigma0 =
    max(sigma_min, mean over coordinates of the population std) * sigma_mult."""
    best = sorted(range(len(utility)), key=lambda i: -utility[i])[:top_k]
    k = len(best)
    w = np.array([math.log(k + 0.5) - math.log(i) for i in range(1, k + 1)])
    w = w / w.sum()
    mean = sum(wi * X[j] for wi, j in zip(w, best, strict=True))
    spread = float(np.mean([np.sqrt(np.mean((X[best, d] - X[best, d].mean()) ** 2))
                            for d in range(X.shape[1])]))
    return mean, max(sigma_min, spread) * sigma_mult


def _leaf(seed: int, m: int, dim: int = 3, scale: float = 0.4) -> LeafContext:
    rng = np.random.default_rng(seed)
    X = rng.normal(1.0, scale, (m, dim)) * np.arange(1, dim + 1)
    util = -((X - 1.0) ** 2).sum(1)
    return LeafContext(key=(0, 1), epoch=1, indices=np.arange(m) + 7, X=X, utility=util,
                       region=None, holds_best=True)


CASES = [  # (m samples, top_k, sigma_mult, sigma_min, whether sigma_min binds)
    (12, 5, 1.0, 0.0, False),
    (30, 20, 1.5, 0.0, False),
    (4, 20, 1.0, 0.0, False),    # fewer samples than top_k: all of them
    (12, 5, 1.5, 3.0, True),     # the floor binds
    (30, 20, 0.5, 4.0, True),
]


@pytest.mark.parametrize("m,top_k,mult,smin,binds", CASES)
def test_fresh_warm_start_draws_from_the_hand_computed_gaussian(m, top_k, mult, smin, binds):
    ctx = _leaf(m, m)
    mean, sigma = warm_oracle(ctx.X, ctx.utility, top_k, mult, smin)
    spread_sigma = warm_oracle(ctx.X, ctx.utility, top_k, mult, 0.0)[1]
    assert (sigma > 1.5 * spread_sigma) == binds
    space = Space.gaussian(np.zeros(3), 1.0)
    s = CMAESSampler(space, np.random.default_rng(0), top_k=top_k, sigma_mult=mult,
                     sigma_min=smin, persist=False)
    n = 20_000
    X, toks = s.propose(ctx, n)
    assert X.shape == (n, 3) and toks == [None] * n
    np.testing.assert_allclose(X.mean(0), mean, atol=5 * sigma / math.sqrt(n))
    np.testing.assert_allclose(X.std(0), sigma, rtol=0.03)
    assert abs(np.corrcoef(X.T)[np.triu_indices(3, 1)]).max() < 0.05  # isotropic


@pytest.mark.parametrize("m,top_k,mult,smin,binds", CASES)
def test_persistent_cma_run_starts_at_the_hand_computed_mean_and_step(m, top_k, mult, smin,
                                                                      binds):
    ctx = _leaf(m + 100, m)
    mean, sigma = warm_oracle(ctx.X, ctx.utility, top_k, mult, smin)
    space = Space.gaussian(np.zeros(3), 1.0)
    s = CMAESSampler(space, np.random.default_rng(0), top_k=top_k, sigma_mult=mult,
                     sigma_min=smin, persist=True)
    _, toks = s.propose(ctx, 2)
    run = s.streams[toks[0][0]].cma  # tokens are (run id, candidate id)
    np.testing.assert_allclose(run.mean, mean, rtol=1e-12, atol=1e-12)
    assert run.sigma == pytest.approx(sigma, rel=1e-12)


@pytest.mark.parametrize("restart", ["leaf", "prior"])
def test_persistent_run_goes_on_when_another_leaf_ties_its_best_and_a_record_starts_a_new_one(
        restart):
    """Many samples can share the best value (latents decoding to one molecule); after a
    rebuild the leaf holding one of them continues the run that reached the value. A record
    elsewhere starts a run from that leaf's warm start whatever the ``restart`` rule (which is
    for runs started when no other is alive)."""
    space = Space.gaussian(np.zeros(3), 1.0)
    s = CMAESSampler(space, np.random.default_rng(0), persist=True, top_k=6, restart=restart)

    def leaf(key: tuple[int, ...], rows: range, best: float, holds_best: bool = True) -> LeafContext:
        rng = np.random.default_rng(len(key))
        util = -np.abs(rng.normal(size=len(rows))) - 0.5
        util[3] = best
        return LeafContext(key=key, epoch=len(key), indices=np.asarray(rows),
                           X=rng.normal(size=(len(rows), 3)), utility=util, region=None,
                           holds_best=holds_best)

    _, toks = s.propose(leaf((0,), range(10), 1.0), 4)
    first = toks[0][0]
    _, toks = s.propose(leaf((1,), range(30, 40), 0.5, holds_best=False), 4)
    assert toks == [None] * 4 and len(s.streams) == 1  # elsewhere: warm-start draws, no new run
    s.on_rebuild()  # the run's anchor (row 3) is not in the next leaf, which ties its value
    _, toks = s.propose(leaf((1, 0), range(10, 20), 1.0), 4)
    assert {t[0] for t in toks} == {first} and len(s.streams) == 1
    s.on_rebuild()  # a strictly better sample elsewhere is a new record: a new run starts there
    record = leaf((1, 1, 0), range(20, 30), 2.0)
    _, toks = s.propose(record, 4)
    assert toks[0][0] != first and len(s.streams) == 2
    assert s.streams[toks[0][0]].anchor == 23
    mean, sigma = warm_oracle(record.X, record.utility, 6, 1.0, 0.0)
    np.testing.assert_allclose(s.streams[toks[0][0]].cma.mean, mean, rtol=1e-12, atol=1e-12)
    assert s.streams[toks[0][0]].cma.sigma == pytest.approx(sigma, rel=1e-12)


@pytest.mark.parametrize("restart", ["leaf", "wide", "prior"])
def test_a_run_that_stalls_is_retired_and_the_restart_starts_where_the_rule_says(restart):
    """``stall``: a run retires after that many of its candidates in a row failed to improve
    its best; an improvement resets the count. The next run starts by the ``restart`` rule."""
    space = Space.gaussian(np.full(3, 0.25), 0.7)
    s = CMAESSampler(space, np.random.default_rng(0), popsize=4, top_k=5, persist=True,
                     stall=8, restart=restart)
    ctx = _leaf(3, 12)  # its best utility is > -3, so a value of 10 never improves on it
    rows = iter(range(1000, 2000))

    def tell(toks: list, values: list[float]) -> None:
        s.observe(toks, np.array(values), np.array([next(rows) for _ in toks]))

    _, toks = s.propose(ctx, 4)
    first = toks[0][0]
    tell(toks, [10.0] * 4)
    _, toks = s.propose(ctx, 3)
    tell(toks, [10.0, 10.0, -100.0])  # 6 without improvement, then a record: the count restarts
    for _ in range(2):
        _, toks = s.propose(ctx, 4)
        assert {t[0] for t in toks} == {first}
        tell(toks, [10.0] * 4)  # 4, then 8 in a row without improvement
    assert s.n_retired == 0
    _, toks = s.propose(ctx, 4)
    assert toks[0][0] != first and first not in s.streams and s.n_retired == 1
    run = s.streams[toks[0][0]].cma
    mean, sigma = warm_oracle(ctx.X, ctx.utility, 5, 1.0, 0.0)
    if restart == "prior":
        mean = space.x0
    if restart != "leaf":
        sigma = 0.7
    np.testing.assert_allclose(run.mean, mean, rtol=1e-12, atol=1e-12)
    assert run.sigma == pytest.approx(sigma, rel=1e-12)


@pytest.mark.parametrize("elitist", [False, True])
def test_elitist_runs_are_pycmas_plus_selection(elitist):
    """``elitist``: a persistent run is pycma's CMA-ES with ``CMA_elitist``. Oracle: a plain
    pycma run from the same mean, step and normal draws, told the same values (an objective
    whose values rise with time, so that the best-ever point is re-injected every generation)."""
    import cma

    space = Space.gaussian(np.zeros(4), 1.0)
    s = CMAESSampler(space, np.random.default_rng(5), popsize=6, top_k=5, persist=True,
                     first_from_prior=True, elitist=elitist)
    draws = np.random.default_rng(5)
    ref = cma.CMAEvolutionStrategy(np.zeros(4), 1.0, {
        "randn": lambda *shape: draws.standard_normal(shape), "seed": np.nan, "verbose": -9,
        "popsize": 6, "CMA_elitist": elitist, "AdaptSigma": cma.sigma_adaptation.CMAAdaptSigmaCSA,
        "tolfun": 0.0, "tolfunhist": 0.0, "tolflatfitness": 1e9, "tolstagnation": int(1e9)})
    ctx = _leaf(3, 12, dim=4)
    rows = iter(range(1000, 2000))
    for gen in range(5):
        X, toks = s.propose(ctx, 6)
        R = np.array(ref.ask())
        np.testing.assert_allclose(X, R, rtol=1e-12, atol=1e-12)
        vals = (X**2).sum(1) + 10.0 * gen
        s.observe(toks, vals, np.array([next(rows) for _ in toks]))
        ref.tell(list(R), vals.tolist())
    run = s.streams[toks[0][0]].cma
    assert run.es.opts["CMA_elitist"] is elitist
    np.testing.assert_allclose(run.mean, ref.mean, rtol=1e-12, atol=1e-12)


def test_stall_and_restart_are_validated():
    with pytest.raises(ValueError, match="stall"):
        LaP3Config(stall=-1)
    with pytest.raises(ValueError, match="restart"):
        LaP3Config(restart="random")
    with pytest.raises(ValueError, match="restart"):
        CMAESSampler(Space.gaussian(np.zeros(2), 1.0), np.random.default_rng(0), restart="x")


def test_without_stall_a_run_that_never_improves_goes_on():
    s = CMAESSampler(Space.gaussian(np.zeros(3), 1.0), np.random.default_rng(0), popsize=4)
    ctx = _leaf(3, 12)
    _, toks = s.propose(ctx, 4)
    for k in range(50):
        s.observe(toks, np.full(4, 10.0), np.arange(4) + 4 * k + 100)
        _, again = s.propose(ctx, 4)
        assert {t[0] for t in again} == {toks[0][0]}
        toks = again
    assert s.n_retired == 0


def test_lap3_passes_stall_to_its_runs_on_a_plateau():
    """Through the optimiser: on a constant objective no run improves, so with ``stall`` runs
    retire one after another; without it the first run goes on."""
    retired = {}
    for stall in (0, 40):
        opt = make_optimizer("lap3", Space.gaussian(np.zeros(3), 1.0), seed=0, n_init=20,
                             persist=True, stall=stall)
        for _ in range(20):
            X = opt.ask(10)
            opt.tell(X, np.ones(len(X)))
        retired[stall] = opt.sampler.n_retired
    assert retired[0] == 0 and retired[40] >= 3


def test_lap3_passes_elitist_to_its_runs():
    """Through the optimiser: ``elitist=True`` makes every persistent run pycma-elitist."""
    for elitist in (False, True):
        opt = make_optimizer("lap3", Space.box(-5, 5, dim=3), seed=0, n_init=20,
                             elitist=elitist)
        for _ in range(10):
            X = opt.ask(5)
            opt.tell(X, (X**2).sum(1))
        assert opt.sampler.streams
        assert all(st.cma.es.opts["CMA_elitist"] is elitist for st in opt.sampler.streams.values())


@pytest.mark.parametrize("dim", [3, 7])
def test_default_stall_is_ten_candidates_per_dimension(dim):
    """The default (``stall=None``) retires a run after exactly 10 D candidates without
    improvement: on a constant objective the first run ends after 10 D of its own candidates."""
    opt = make_optimizer("lap3", Space.gaussian(np.zeros(dim), 1.0), seed=0, n_init=20)
    assert opt.config.stall is None and opt.sampler.stall == 10 * dim
    X = opt.ask(20)
    opt.tell(X, np.ones(20))
    told = 0
    while opt.sampler.n_retired == 0:
        X = opt.ask(1)
        opt.tell(X, np.ones(1))
        told += 1
        assert told <= 10 * dim + 1
    assert told == 10 * dim + 1  # the retired run is noticed at the next ask


def test_lap3_warm_starts_from_the_selected_leafs_best_samples():
    """Inside the optimiser: the first CMA-ES run starts from the walked leaf's own samples
    (those the leaf held at build time), with the sigma_min floor applied."""
    for smin, persist in ((0.0, True), (5.0, True), (5.0, False)):
        opt = make_optimizer("lap3", Space.gaussian(np.zeros(4), 1.0), seed=1, n_init=40,
                             leaf_size=10, top_k=8, sigma_mult=1.3, sigma_min=smin,
                             persist=persist, first_from_prior=False)
        X = opt.ask(40)
        opt.tell(X, ackley(X))
        n = 4000 if not persist else 1
        Xc = opt.ask(n)
        leaf = opt.last_path[-1]
        assert 0 < leaf.indices.size < 40
        vals = ackley(X)  # the store rows are the asked order
        mean, sigma = warm_oracle(X[leaf.indices], -vals[leaf.indices], 8, 1.3, smin)
        if smin:
            assert sigma == pytest.approx(6.5)
        if persist:
            run = next(iter(opt.sampler.streams.values())).cma
            np.testing.assert_allclose(run.mean, mean, rtol=1e-12, atol=1e-12)
            assert run.sigma == pytest.approx(sigma, rel=1e-12)
        else:
            np.testing.assert_allclose(Xc.mean(0), mean, atol=5 * sigma / math.sqrt(n))
            np.testing.assert_allclose(Xc.std(0), sigma, rtol=0.06)


# -- 4. back-propagation -----------------------------------------------------------------------
def _snapshot(tree: PartitionTree) -> dict[tuple[int, ...], tuple[int, float, float, int]]:
    return {nd.path: (nd.n, nd.vmax, nd.vsum, nd.pending) for nd in all_nodes(tree)}


@pytest.mark.parametrize("opts", [{}, {"cp": 1.0, "ucb": "sqrt"}, {"persist": False},
                                  {"node_value": "mean", "cp": 0.5}])
def test_tell_credits_the_walked_path_and_nothing_else(opts):
    opt = make_optimizer("lap3", Space.box(-5, 5, dim=3), seed=2, n_init=30, leaf_size=6,
                         repartition_every=10_000, repartition_growth=0.0, **opts)
    X = opt.ask(30)
    opt.tell(X, ackley(X))
    depths = []
    for step in range(12):
        q = 1 + step % 3
        before = _snapshot(opt.tree) if opt.tree is not None else {}
        Xc = opt.ask(q)
        path = {nd.path for nd in opt.last_path}
        depths.append(len(path) - 1)
        asked = _snapshot(opt.tree)  # includes nodes first built by this walk
        for p, (n, vmax, vsum, pend) in asked.items():
            assert pend == (q if p in path else 0), (step, p)
            if p in before:  # asking changes no statistics
                assert (n, vmax, vsum) == before[p][:3], (step, p)
        u = -ackley(Xc)
        opt.tell(Xc, -u)
        told = _snapshot(opt.tree)
        assert told.keys() == asked.keys()
        for p, (n, vmax, vsum, pend) in told.items():
            n0, vmax0, vsum0, _ = asked[p]
            if p in path:  # §7: n += 1 and v = max(v, value) per sample, up the path
                assert (n, vmax, pend) == (n0 + q, max(vmax0, float(u.max())), 0), (step, p)
                assert vsum == pytest.approx(vsum0 + float(u.sum()), rel=1e-12, abs=1e-12)
            else:
                assert (n, vmax, vsum, pend) == (n0, vmax0, vsum0, 0), (step, p)
    assert max(depths) >= 2  # the path has ancestors between the root and the leaf


def test_values_told_after_a_rebuild_credit_nothing():
    opt = make_optimizer("lap3", Space.box(-5, 5, dim=2), seed=0, n_init=20, leaf_size=6,
                         repartition_every=5, repartition_growth=0.0)
    X = opt.ask(20)
    opt.tell(X, ackley(X))
    late = opt.ask(1)  # asked from the first tree, told after the second is built
    for _ in range(5):
        Xc = opt.ask(1)
        opt.tell(Xc, ackley(Xc))
    first = opt.tree
    Xc = opt.ask(1)
    assert opt.tree is not first  # rebuilt
    before = _snapshot(opt.tree)
    opt.tell(late, ackley(late))
    after = _snapshot(opt.tree)
    assert after == before
    opt.tell(Xc, ackley(Xc))
    leaf = after[opt.last_path[-1].path]
    assert _snapshot(opt.tree)[opt.last_path[-1].path][0] == leaf[0] + 1


def test_diagonal_warm_start_steps_each_coordinate_by_its_own_spread_worked_by_hand():
    # best two of three (utility 3, 2): (0, 0, 0) and (2, 0, 0.5). Log weights ln 2.5 - ln 1 and
    # ln 2.5 - ln 2, i.e. 0.8040 and 0.1960; per-coordinate stds (1, 0, 0.25), mean spread 5/12,
    # so the agreed coordinate gets the floor 1e-3 * 5/12.
    X = np.array([[0.0, 0.0, 0.0], [2.0, 0.0, 0.5], [10.0, 10.0, 10.0]])
    util = np.array([3.0, 2.0, 1.0])
    w1 = math.log(2.5) / (math.log(2.5) + math.log(1.25))
    mean, step = warm_start(X, util, top_k=2, sigma_mult=2.0, sigma_min=0.0,
                            fallback_sigma=1.0, rule="diagonal")
    np.testing.assert_allclose(mean, [2 * (1 - w1), 0.0, 0.5 * (1 - w1)], rtol=1e-12)
    np.testing.assert_allclose(step, [2.0, 2 * 1e-3 * 5 / 12, 0.5], rtol=1e-12)
    _, floored = warm_start(X, util, 2, 1.0, 0.3, 1.0, rule="diagonal")
    np.testing.assert_allclose(floored, [1.0, 0.3, 0.3], rtol=1e-12)  # sigma_min per coordinate
    s = CMAESSampler(Space.gaussian(np.zeros(3), 1.0), np.random.default_rng(0), top_k=2,
                     sigma_mult=2.0, persist=False, warm_start="diagonal")
    ctx = LeafContext(key=(0,), epoch=0, indices=np.arange(3), X=X, utility=util, region=None,
                      holds_best=True)
    draws, _ = s.propose(ctx, 20_000)
    np.testing.assert_allclose(draws.std(0), step, rtol=0.03)
