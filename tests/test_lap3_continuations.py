"""Continuations in LaP3's warm start (``suffix``): a draw keeps a prefix of the leaf's best."""

import numpy as np
import pytest

import lap3
from lap3 import Space
from lap3.planning.action_noise import AR1Actions
from lap3.samplers import CMAESSampler, LeafContext, warm_start

H, A = 12, 2


def leaf(seed: int = 0, m: int = 30) -> LeafContext:
    rng = np.random.default_rng(seed)
    X = rng.normal(0, 3.0, (m, H * A))
    util = rng.normal(size=m)
    return LeafContext((0,), 1, np.arange(m), X, util, None)


def draws(suffix: float, n: int = 400, seed: int = 7) -> np.ndarray:
    s = CMAESSampler(Space.gaussian(np.zeros(H * A), 8.0), np.random.default_rng(seed),
                     persist=False, sigma_min=1.0, horizon=H, suffix=suffix)
    X, toks = s.propose(leaf(), n)
    assert toks == [None] * n
    return X


def cut(row: np.ndarray, best: np.ndarray, plain: np.ndarray) -> int:
    """The step t at which ``row`` stops being ``best`` and is ``plain`` (the same draw without
    continuations) from then on; -1 when it is neither."""
    for t in range(1, H):
        c = t * A
        if np.array_equal(row[:c], best[:c]) and np.array_equal(row[c:], plain[c:]):
            return t
    return -1


def test_every_continuation_is_the_best_samples_prefix_then_the_warm_start_draw():
    ctx = leaf()
    best = ctx.X[int(np.argmax(ctx.utility))]
    plain, cont = draws(0.0), draws(1.0)
    cuts = np.array([cut(r, best, p) for r, p in zip(cont, plain, strict=True)])
    assert (cuts >= 1).all()  # every row: a prefix of the best, the same draw after it
    counts = np.bincount(cuts, minlength=H)[1:]
    assert (counts > 0).all()  # every step 1 .. H-1 is a cut (400 draws, 11 steps)
    assert counts.max() < 3 * counts.min()  # about uniform


def test_the_share_of_continuations_is_suffix_and_zero_changes_nothing():
    ctx = leaf()
    best = ctx.X[int(np.argmax(ctx.utility))]
    plain, half = draws(0.0, 2000), draws(0.5, 2000)
    kept = np.array([cut(r, best, p) >= 1 for r, p in zip(half, plain, strict=True)])
    same = np.all(half == plain, axis=1)
    assert (kept | same).all()
    assert 0.45 < kept.mean() < 0.55
    base = CMAESSampler(Space.gaussian(np.zeros(H * A), 8.0), np.random.default_rng(7),
                        persist=False, sigma_min=1.0, horizon=H)
    np.testing.assert_array_equal(base.propose(ctx, 2000)[0], plain)


def test_a_continuation_follows_the_best_plans_actions_through_the_ar1_map():
    basis = AR1Actions(H, A, 0.9)
    ctx = leaf()
    best = ctx.X[int(np.argmax(ctx.utility))]
    plain, cont = draws(0.0, 50), draws(1.0, 50)
    a_best = basis.to_actions(best)[0]
    for row, p in zip(cont, plain, strict=True):
        t = cut(row, best, p)
        a = basis.to_actions(row)[0]
        np.testing.assert_allclose(a[:t], a_best[:t], rtol=0, atol=1e-12)
        assert not np.allclose(a[t], a_best[t])


def test_lap3_passes_suffix_to_its_warm_start():
    sp = Space.gaussian(np.zeros(H * A), 8.0)

    def run(suffix: float) -> tuple[np.ndarray, np.ndarray]:
        opt = lap3.make_optimizer("lap3", sp, seed=3, horizon=H, n_init=20, repartition_every=20,
                                  persist=False, suffix=suffix)
        X = opt.ask(20)
        opt.tell(X, np.abs(X).sum(1))
        return X, opt.ask(40)

    X0, C0 = run(0.0)
    X1, C1 = run(1.0)
    np.testing.assert_array_equal(X0, X1)  # the initial design is not touched
    # every continuation starts with the first step of one of the told samples
    firsts = {tuple(r) for r in X1[:, :A]}
    assert all(tuple(r) in firsts for r in C1[:, :A])
    assert not any(tuple(r) in firsts for r in C0[:, :A])


def test_without_continuations_the_draws_are_the_generators_own():
    """suffix 0 draws nothing more: two proposals are mean + sigma * the stream's normals, as
    before continuations existed (stored benchmark trials stay reproducible)."""
    ctx = leaf()
    s = CMAESSampler(Space.gaussian(np.zeros(H * A), 8.0), np.random.default_rng(5),
                     persist=False, sigma_min=1.0, horizon=H, suffix=0.0)
    mean, sigma = warm_start(ctx.X, ctx.utility, 20, 1.0, 1.0, 8.0)
    rng = np.random.default_rng(5)
    for _ in range(2):
        np.testing.assert_array_equal(s.propose(ctx, 9)[0],
                                      mean + sigma * rng.standard_normal((9, H * A)))


@pytest.mark.parametrize("bad", [-0.1, 1.5])
def test_bad_suffix_is_named(bad):
    with pytest.raises(ValueError, match="suffix"):
        lap3.make_optimizer("lap3", Space.gaussian(np.zeros(12), 1.0), seed=0, suffix=bad).ask(1)


def test_planner_from_preset_plans_as_run_episode_does():
    """Planner.from_preset gives the recommended navigation preset (continuations included):
    the same plan and return as run_episode with preset='recommended' on the same seed."""
    from lap3.planning.episode import run_episode
    from lap3.tasks import make_task

    ep = run_episode("FourRooms", "lap3", preset="recommended", budget=60, seed=3)
    task = make_task("FourRooms", seed=3, **ep.task_options)
    p = lap3.Planner.from_preset("recommended", horizon=task.horizon, action_dim=task.action_dim,
                                 evaluate=task.evaluate, task="FourRooms", budget=60,
                                 sigma0=float(task.space.sigma0), batch_size=20, seed=3)
    cfg = p.new_optimizer().config
    assert (cfg.suffix, cfg.novelty, p.basis.rho) == (0.5, 2.0, 0.95)
    np.testing.assert_array_equal(p.plan(task.initial_state()), ep.x)
    plain = lap3.Planner("lap3", horizon=task.horizon, action_dim=task.action_dim,
                         evaluate=task.evaluate, budget=60)
    assert (plain.new_optimizer().config.suffix, plain.basis.rho) == (0.0, 0.0)
    with pytest.raises(ValueError, match="preset"):
        lap3.Planner.from_preset("recomended", horizon=4, action_dim=2, evaluate=task.evaluate)
