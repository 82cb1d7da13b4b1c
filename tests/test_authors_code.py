"""The six places where the authors' released LaP3 fixes what the paper leaves open, each an
option checked against a hand-worked case, and ``preset="paper"`` selecting all of them
(docs/protocol.md): one candidate per selection, told samples joining their leaf, the CMA-ES
warm start, raw 2-means with 10 restarts and the SVM on every sample, splits above 20 samples,
and the CNN(|frames - batch mean|) latent."""

import math

import cma
import numpy as np
import pytest
from sklearn.cluster import KMeans
from sklearn.svm import SVC

from lap3 import LaP3Config, Space, make_optimizer
from lap3.optimizers.presets import AUTHORS_CODE, PAPER_PLANNER, preset
from lap3.partition.split import SplitConfig, split_node
from lap3.partition.tree import PartitionTree
from lap3.planning.episode import run_episode
from lap3.samplers.cmaes import warm_start


# -- the warm start -----------------------------------------------------------------------------
def test_cma_warm_start_mean_is_the_weighted_best_half_worked_by_hand():
    """k = 4 samples: mu = 2, weights ln(2.5) - ln(1), ln(2.5) - ln(2), normalised."""
    X = np.array([[0.0, 0.0, 0.0], [4.0, 0.0, 0.0], [0.0, 8.0, 0.0], [1.0, 1.0, 1.0], [9.0, 9.0, 9.0]])
    u = np.array([3.0, 2.0, 1.0, 0.0, -5.0])  # best first: rows 0, 1, 2, 3 (row 4 is not in the top 4)
    mean, _ = warm_start(X, u, 4, 1.0, 0.0, 1.0, "cma")
    w1, w2 = math.log(2.5), math.log(2.5) - math.log(2.0)
    expect = (w1 * X[0] + w2 * X[1]) / (w1 + w2)
    np.testing.assert_allclose(mean, expect, rtol=1e-14)
    rmean, rsig = warm_start(X, u, 4, 1.0, 0.0, 1.0, "recombine")  # lap3's: all four, log weights
    w = np.log(4.5) - np.log(np.arange(1, 5))
    np.testing.assert_allclose(rmean, (w / w.sum()) @ X[:4], rtol=1e-14)
    assert rsig == pytest.approx(X[:4].std(axis=0).mean())


def _hand_csa(top: np.ndarray, sigma0: float) -> float:
    """One cumulative step-size adaptation from p_sigma = 0 (Hansen's tutorial), by hand."""
    k, d = top.shape
    mu = k // 2
    w = np.array([math.log((k + 1) / 2) - math.log(i) for i in range(1, mu + 1)])
    w /= w.sum()
    mueff = 1 / float(np.sum(w**2))
    cs = (mueff + 2) / (d + mueff + 3)
    ds = 1 + 2 * max(0.0, math.sqrt((mueff - 1) / (d + 1)) - 1) + cs
    shift = (w @ top[:mu] - top.mean(axis=0)) / sigma0
    norm = math.sqrt(cs * (2 - cs) * mueff) * float(np.linalg.norm(shift))
    chi = math.sqrt(d) * (1 - 1 / (4 * d) + 1 / (21 * d * d))
    return sigma0 * math.exp(min(1.0, max(-1.0, cs / ds * (norm / chi - 1))))


@pytest.mark.parametrize("dim,k,pycma303", [(432, 20, 0.9855032380274648), (432, 7, 0.9916466830058792),
                                            (10, 20, 0.9164875052206931)])
def test_cma_warm_start_step_matches_the_authors_pycma(dim, k, pycma303):
    """sigma1 / sigma0 against the hand formula, and against pycma 3.0.3 (the authors' pinned
    version) on the same data: the factors were measured by running pycma 3.0.3 (numpy 1.26)
    with ``CMAEvolutionStrategy(top.mean(0), sigma0, {'popsize': k}); ask(); tell(top, f)``."""
    rng = np.random.default_rng(dim + k)
    X = rng.standard_normal((40, dim)) * 2 + 1
    u = rng.standard_normal(40)
    top = X[np.argsort(-u, kind="stable")[:k]]
    sigma0 = max(1.0, float(top.std(axis=0).mean()))
    _, sigma = warm_start(X, u, k, 1.0, 1.0, 8.0, "cma")
    assert sigma == pytest.approx(_hand_csa(top, sigma0), rel=1e-12)
    assert sigma / sigma0 == pytest.approx(pycma303, rel=1e-5)


def test_cma_warm_start_matches_installed_pycma_with_csa_in_high_dimension():
    rng = np.random.default_rng(5)
    X = rng.standard_normal((30, 432)) * 3
    u = rng.standard_normal(30)
    order = np.argsort(-u, kind="stable")[:20]
    top = X[order]
    sigma0 = max(1.0, float(top.std(axis=0).mean()))
    es = cma.CMAEvolutionStrategy(top.mean(axis=0), sigma0, {
        "popsize": 20, "verbose": -9, "seed": 1, "AdaptSigma": cma.sigma_adaptation.CMAAdaptSigmaCSA})
    es.ask()
    es.tell(list(top), list(-u[order]))
    mean, sigma = warm_start(X, u, 20, 1.0, 1.0, 8.0, "cma")
    np.testing.assert_allclose(mean, es.mean, rtol=1e-12, atol=1e-12)
    assert sigma == pytest.approx(float(es.sigma), rel=1e-6)


def test_warm_start_rule_is_validated():
    with pytest.raises(ValueError, match="warm_start"):
        LaP3Config(warm_start="tell")
    with pytest.raises(ValueError, match="warm_start"):
        warm_start(np.zeros((3, 2)), np.arange(3.0), 3, 1.0, 0.0, 1.0, "mean")


# -- told samples join their leaf -----------------------------------------------------------------
def _tree_optimizer(grow: bool):
    space = Space.box(np.full(2, -5.0), np.full(2, 5.0))
    opt = make_optimizer("lap3", space, seed=0, n_init=30, leaf_size=10, repartition_every=1000,
                         grow_leaves=grow, persist=False, latent="x")
    X = opt.ask(30)
    opt.tell(X, (X**2).sum(axis=1))
    return opt


@pytest.mark.parametrize("grow", [True, False])
def test_grow_leaves_appends_told_samples_to_the_leaf_and_its_ancestors(grow):
    opt = _tree_optimizer(grow)
    x = opt.ask(1)
    path = list(opt.last_path)
    assert len(path) >= 2
    before = [node.n for node in path]
    opt.tell(x, np.array([-1.0]))  # better than every sample so far (values are >= 0)
    row = opt.store.n - 1
    for node, n0 in zip(path, before, strict=True):
        assert node.n == n0 + 1 and node.vmax == 1.0  # step 5 either way
        assert node.grown_rows == ([row] if grow else [])
        assert node.grown_utility == ([1.0] if grow else [])
    # The next warm start in that leaf sees the sample (and only with grow_leaves).
    seen = []
    orig = opt.sampler.propose

    def spy(ctx, n):
        seen.append((ctx.key, ctx.indices.copy(), ctx.utility.copy()))
        return orig(ctx, n)

    opt.sampler.propose = spy
    for _ in range(40):
        opt.tell(opt.ask(1), np.array([50.0]))
        if seen[-1][0] == path[-1].path:
            break
    key, idx, util = next(s for s in seen if s[0] == path[-1].path)
    assert (row in idx) == grow
    if grow:
        assert util[list(idx).index(row)] == 1.0


# -- the split --------------------------------------------------------------------------------------
def test_split_above_twenty_samples_with_the_authors_leaf_size():
    """The authors split a node with more than 20 samples: leaf_size 21 (lap3: at least 20)."""
    rng = np.random.default_rng(0)
    for n, splits in ((20, False), (21, True)):
        Z = np.vstack([rng.normal(-3, 0.3, (n // 2, 2)), rng.normal(3, 0.3, (n - n // 2, 2))])
        u = Z[:, 0].copy()
        tree = PartitionTree(Z, u, leaf_size=AUTHORS_CODE["leaf_size"], config=SplitConfig(),
                             entropy=0, epoch=0)
        assert (tree.expand(tree.root) is not None) == splits
        lap3_tree = PartitionTree(Z, u, leaf_size=20, config=SplitConfig(), entropy=0, epoch=0)
        assert lap3_tree.expand(lap3_tree.root) is not None  # lap3 splits at 20 already


def test_raw_two_means_with_ten_restarts_reaches_kmeans_on_latent_and_value():
    """standardize=False clusters the raw [latent, value] rows (the authors'), so a latent on a
    0-255 scale outweighs the value; 10 restarts reach scikit-learn's KMeans(n_init=10)."""
    rng = np.random.default_rng(1)
    Z = np.vstack([rng.normal(0, 20, (60, 5)), rng.normal(120, 20, (60, 5))])  # pixel scale
    u = rng.standard_normal(120)  # the value is noise at this scale
    cfg = SplitConfig(standardize=False, kmeans_restarts=10, svm_max_samples=None)
    res = split_node(Z, u, np.random.default_rng(1), cfg)
    assert res is not None
    P = np.hstack([Z, u[:, None]])
    km = KMeans(2, n_init=10, random_state=0).fit(P)
    agree = np.mean(res.labels == km.labels_)
    assert max(agree, 1 - agree) == 1.0  # the two latent blobs, whatever the value says


def test_svm_on_every_sample_equals_sklearn_fitted_on_all_rows():
    rng = np.random.default_rng(2)
    n, k = 700, 3  # more rows than lap3's default cap of 500
    Z = rng.standard_normal((n, k))
    u = Z[:, 0] + 0.5 * rng.standard_normal(n)
    res = split_node(Z, u, np.random.default_rng(2), SplitConfig(svm_max_samples=None))
    capped = split_node(Z, u, np.random.default_rng(2), SplitConfig())
    assert res is not None and capped is not None
    Zs = (Z - Z.mean(0)) / Z.std(0)
    # The split's clusters are its training labels; refit them on all rows with scikit-learn.
    P = np.hstack([Zs / math.sqrt(k), ((u - u.mean()) / u.std())[:, None]])
    from lap3.partition.split import two_means

    clusters = two_means(P, np.random.default_rng(2), SplitConfig().kmeans_restarts)
    svc = SVC(kernel="rbf", gamma=1.0 / k, C=1.0).fit(Zs, clusters)
    assert len(res.svm.sv) == len(svc.support_)  # support vectors drawn from all 700 rows
    q = rng.standard_normal((200, k))
    qs = (q - Z.mean(0)) / Z.std(0)
    np.testing.assert_allclose(res.svm.decision(qs), svc.decision_function(qs), atol=2e-3)
    assert len(capped.svm.sv) < len(svc.support_)


def test_config_passes_the_split_options_on():
    space = Space.box(np.zeros(2), np.ones(2))
    opt = make_optimizer("lap3", space, seed=0, kmeans_restarts=10, svm_max_samples=None, standardize=False)
    split = opt._split
    assert (split.kmeans_restarts, split.svm_max_samples, split.standardize) == (10, None, False)
    with pytest.raises(ValueError, match="kmeans_restarts"):
        LaP3Config(kmeans_restarts=0)
    with pytest.raises(ValueError, match="svm_max_samples"):
        LaP3Config(svm_max_samples=3)


# -- the preset ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("task", ["MazeS3", "FourRooms", "SelectObj"])
def test_paper_preset_selects_all_six(task):
    p = preset("paper", "lap3", "nav", task)
    for key, value in AUTHORS_CODE.items():
        assert p.method[key] == value
    assert p.planner == PAPER_PLANNER == {"batch_size": 1}
    assert p.task["latent"] == "cnn-authors"
    r = preset("recommended", "lap3", "nav", task)
    assert r.planner.get("batch_size") is None and r.task.get("latent") is None
    assert r.method.get("warm_start", "recombine") == "recombine" and not r.method.get("grow_leaves", False)
    mg = preset("paper", "lap3", "minigrid", "DoorKey")
    assert mg.planner == {"batch_size": 1} and mg.method["warm_start"] == "cma"


def test_paper_preset_plans_one_candidate_per_selection():
    ep = run_episode("SelectObj", "lap3", preset="paper", budget=60, seed=0,
                     task_options={"latent": "positions"})
    assert ep.planner_options["batch_size"] == 1
    ep20 = run_episode("SelectObj", "lap3", preset="paper", budget=60, seed=0, batch_size=20,
                       task_options={"latent": "positions"})
    assert ep20.planner_options["batch_size"] == 20


# -- random shooting's sigma (a protocol fix of the same issue) ----------------------------------------
def test_paper_random_shooting_draws_actions_from_unit_normals():
    assert preset("paper", "random", "nav", "MazeS3").method == {"sigma": 1.0}
    assert preset("recommended", "random", "nav", "MazeS3").method == {}
    space = Space.gaussian(np.zeros(400), 8.0)
    x1 = make_optimizer("random", space, seed=0, sigma=1.0).ask(500)
    x8 = make_optimizer("random", space, seed=0).ask(500)
    assert x1.std() == pytest.approx(1.0, rel=0.01) and x8.std() == pytest.approx(8.0, rel=0.01)
    box = Space.box(np.zeros(3), np.ones(3))
    xb = make_optimizer("random", box, seed=0, sigma=1.0).ask(1000)
    assert xb.min() >= 0 and xb.max() <= 1 and xb.std() == pytest.approx(np.sqrt(1 / 12), rel=0.05)
    with pytest.raises(ValueError, match="sigma"):
        make_optimizer("random", space, sigma=-1.0)


def test_code_choices_off_are_lap3s_defaults():
    from lap3.optimizers.presets import CODE_CHOICES_OFF

    assert set(CODE_CHOICES_OFF) == set(AUTHORS_CODE)
    default = LaP3Config()
    for key, value in CODE_CHOICES_OFF.items():
        assert getattr(default, key) == value != AUTHORS_CODE[key]
