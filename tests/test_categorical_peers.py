"""The categorical peers of the compiler task (nevergrad, OpenTuner) and `lap3 plan` on it."""

from __future__ import annotations

import random
from pathlib import Path

import numpy as np
import pytest

from lap3 import make_optimizer
from lap3.cli import main
from lap3.envs.compiler import toolchain as tc
from lap3.envs.compiler.passes import parse_flags
from lap3.space import Space

N_VARS, K = 12, 4
TARGET = np.arange(N_VARS) % K


def hamming(X: np.ndarray) -> np.ndarray:
    """Positions whose argmax differs from TARGET (0 at the optimum)."""
    return (X.reshape(len(X), N_VARS, K).argmax(axis=2) != TARGET).sum(axis=1).astype(float)


def best_after(method: str, seed: int, budget: int, **opts: object) -> float:
    opt = make_optimizer(method, Space.gaussian(0.0, 1.0, dim=N_VARS * K), seed=seed, **opts)
    while opt.n_told < budget:
        X = opt.ask(2)
        opt.tell(X, hamming(X))
    return opt.best_value


@pytest.mark.parametrize(("method", "opts"), [
    ("nevergrad", {"choices": K, "optimizer": "DiscreteOnePlusOne"}),
    ("nevergrad", {"choices": K, "optimizer": "NGOpt", "budget_hint": 60}),
    ("opentuner", {"choices": K}),
])
def test_categorical_peer_beats_random_with_twice_the_budget(method: str, opts: dict[str, object]) -> None:
    seeds = range(6)
    peer = np.mean([best_after(method, s, 60, **opts) for s in seeds])
    rand = np.mean([best_after("random", s, 120) for s in seeds])
    assert peer < rand - 1.0, (peer, rand)


@pytest.mark.parametrize("method", ["nevergrad", "opentuner"])
def test_categorical_asks_are_one_hot_and_seeded(method: str, tmp_path: Path,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    import logging

    monkeypatch.chdir(tmp_path)
    handlers = list(logging.getLogger().handlers)
    sp = Space.gaussian(0.0, 1.0, dim=N_VARS * K)
    state = random.getstate()
    a = make_optimizer(method, sp, seed=3, choices=K)
    b = make_optimizer(method, sp, seed=3, choices=K)
    Xa, Xb = a.ask(4), b.ask(4)
    np.testing.assert_array_equal(Xa, Xb)
    blocks = Xa.reshape(4, N_VARS, K)
    assert set(np.unique(blocks)) <= {0.0, 1.0} and (blocks.sum(axis=2) == 1).all()
    a.tell(Xa, hamming(Xa))
    b.tell(Xb, hamming(Xb))
    np.testing.assert_array_equal(a.ask(2), b.ask(2))
    if method == "opentuner":
        assert random.getstate() == state  # the caller's global generator is left alone
    # nor the caller's logging, nor files in the working directory
    assert logging.getLogger().handlers == handlers and logging.Formatter.__module__ == "logging"
    assert not any(getattr(h, "baseFilename", "").endswith("opentuner.log")
                   for h in logging.getLogger().handlers)
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(ValueError, match="does not divide"):
        make_optimizer(method, Space.gaussian(0.0, 1.0, dim=10), seed=0, choices=K)


def test_nevergrad_takes_points_it_did_not_propose() -> None:
    opt = make_optimizer("nevergrad", Space.gaussian(0.0, 1.0, dim=N_VARS * K), seed=0, choices=K,
                         optimizer="DiscreteOnePlusOne")
    x = np.zeros((1, N_VARS * K))
    x[0].reshape(N_VARS, K)[np.arange(N_VARS), TARGET] = 1.0
    opt.tell(x, hamming(x))  # the optimum, told without an ask
    assert opt.best_value == 0.0
    # after its initial point, 1+1 mutates the best it was told: the optimum
    assert hamming(opt.ask(3))[1:].max() <= 3


def test_plan_compiler_task_prints_and_writes_the_sequence(
        capsys: pytest.CaptureFixture[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("LAP3_COMPILER_CACHE", str(tmp_path / "cache"))
    out = tmp_path / "passes.txt"
    code = main(["plan", "compiler-qsort", "--method", "random", "--budget", "4", "--out", str(out)])
    text = capsys.readouterr().out
    assert code == 0
    assert "executed instructions" in text and "-O3" in text and "rollouts    4" in text
    seq = parse_flags(out.read_text())
    assert len(seq) == 45
    assert f"passes: {out.read_text().strip()}" in text
    # without the toolchain: one clear line, exit 1
    tc.find_toolchain.cache_clear()
    monkeypatch.setattr(tc.shutil, "which", lambda name: None)
    monkeypatch.setattr(tc.os, "access", lambda *a: False)
    try:
        code = main(["plan", "compiler-aes", "--budget", "2"])
    finally:
        tc.find_toolchain.cache_clear()
    err = capsys.readouterr().err
    assert code == 1 and "not found" in err and "apt-get install" in err and "Traceback" not in err


def test_minimize_and_the_planner_tell_nevergrad_the_budget() -> None:
    import lap3

    res = lap3.minimize(lambda X: (np.atleast_2d(X) ** 2).sum(1), (-1, 1), 12, dim=3,
                        method="nevergrad", seed=0, vectorized=True)
    assert res.optimizer.config.budget_hint == 12 and res.nfev == 12
    kept = lap3.minimize(lambda X: (np.atleast_2d(X) ** 2).sum(1), (-1, 1), 12, dim=3,
                         method="nevergrad", seed=0, vectorized=True, budget_hint=500)
    assert kept.optimizer.config.budget_hint == 500
    planner = lap3.Planner("nevergrad", horizon=4, action_dim=2, budget=9,
                           evaluate=lambda s, A: -(A**2).sum(axis=(1, 2)))
    planner.plan(None)
    assert planner.last_result is not None
    assert planner.last_result.optimizer.config.budget_hint == 9
