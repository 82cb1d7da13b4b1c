"""PETS's probabilistic ensemble and TS-inf trajectory sampling (lap3.models), against oracles:
known linear dynamics and noise levels, hand-built members with known behaviour, a brute-force
per-particle loop, and model-based planning in the true system."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")

import lap3  # noqa: E402
from lap3.models import DynamicsModel, ProbabilisticEnsemble  # noqa: E402
from lap3.models.ensemble import EnsembleLinear  # noqa: E402

torch.set_num_threads(1)

# -- a noisy linear system with a known reward: x' = A x + B u + N(0, SIG^2), r = -|x|^2 + N(0, SR^2)
A_TRUE = np.array([[0.9, 0.2], [-0.1, 0.8]])
B_TRUE = np.array([[0.5], [0.3]])
SIG, SR = 0.05, 0.02


def linear_data(n: int, seed: int) -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng(seed)
    x = rng.uniform(-1, 1, (n, 2))
    u = rng.uniform(-1, 1, (n, 1))
    mu = x @ A_TRUE.T + u @ B_TRUE.T
    r_mu = -(x ** 2).sum(axis=1)
    return x, u, mu + SIG * rng.standard_normal((n, 2)), r_mu + SR * rng.standard_normal(n), mu, r_mu


def small(obs_dim: int = 2, action_dim: int = 1, **kw: object) -> DynamicsModel:
    opts: dict[str, object] = {"ensemble_size": 3, "hidden": 32, "layers": 2, "seed": 0, "lr": 3e-3}
    opts.update(kw)
    return DynamicsModel(obs_dim, action_dim, **opts)  # type: ignore[arg-type]


@pytest.fixture(scope="module")
def trained() -> tuple[DynamicsModel, dict[str, object]]:
    x, u, nx, r, _, _ = linear_data(1500, seed=0)
    model = small()
    hist = model.fit(x, u, nx, r, epochs=100, batch_size=64, seed=0)
    return model, hist


def test_fit_learns_known_linear_dynamics_and_noise(trained: tuple[DynamicsModel, dict]) -> None:
    model, hist = trained
    val = hist["val_nll"]
    assert len(val) == hist["epochs_run"] == 100 and len(hist["train_loss"]) == 100
    assert hist["val_nll_init"] > 1.0 and min(val) < hist["val_nll_init"] - 1.5
    assert np.mean(val[-10:]) < np.mean(val[:10])
    assert hist["val_nll"][hist["best_epoch"] - 1] == min(val)  # the best snapshot is kept

    x, u, nx, r, mu, r_mu = linear_data(500, seed=1)  # held out
    p = model.predict(x, u)
    assert p.next_obs.shape == (3, 500, 2) and p.reward is not None and p.reward.shape == (3, 500)
    assert np.sqrt(np.mean((p.mean_next_obs - mu) ** 2)) < 0.2 * SIG  # the true mean, in units
    assert np.sqrt(np.mean((p.reward.mean(axis=0) - r_mu) ** 2)) < 0.03
    # the learned aleatoric noise is the true noise level (oracle: SIG, SR)
    np.testing.assert_allclose(np.sqrt(p.next_obs_var.mean(axis=(0, 1))), SIG, rtol=0.15)
    assert p.reward_var is not None
    np.testing.assert_allclose(np.sqrt(p.reward_var.mean()), SR, rtol=0.4)
    # the NLL in the data's units nears that of the true model (scipy-free Gaussian formula)
    oracle = np.mean(np.concatenate([
        0.5 * np.log(2 * np.pi * SIG ** 2) + 0.5 * ((nx - mu) / SIG) ** 2,
        (0.5 * np.log(2 * np.pi * SR ** 2) + 0.5 * ((r - r_mu) / SR) ** 2)[:, None]], axis=1))
    nll = model.nll(x, u, nx, r)
    assert oracle - 0.05 < nll < oracle + 0.15


def test_logvar_stays_in_learned_bounds(trained: tuple[DynamicsModel, dict]) -> None:
    model, _ = trained
    ens = model.ensemble
    lo, hi = ens.min_logvar.detach(), ens.max_logvar.detach()
    assert torch.all(hi < 0.5) and torch.all(lo > -10.0)  # the penalty tightened both bounds
    # PETS's softplus pair maps R onto (lo, lo + softplus(hi - lo)), a little above hi
    top = lo + torch.nn.functional.softplus(hi - lo)
    with torch.no_grad():
        for scale in (1.0, 1e3, 1e5):
            x = scale * torch.randn(200, ens.in_dim, generator=torch.Generator().manual_seed(1))
            _, logvar = ens(x)
            assert torch.all(logvar >= lo) and torch.all(logvar <= top)
        _, far = ens(1e5 * torch.randn(200, ens.in_dim, generator=torch.Generator().manual_seed(2)))
        # far from the data the raw log-variance runs off and the soft bounds saturate
        assert torch.any(torch.isclose(far, top.expand_as(far), atol=1e-2)) or \
            torch.any(torch.isclose(far, lo.expand_as(far), atol=1e-2))


def test_loss_is_gaussian_nll_plus_bound_penalty_plus_decay() -> None:
    ens = ProbabilisticEnsemble(3, 2, ensemble_size=4, hidden=8, layers=2, weight_decay=0.1, seed=3)
    with torch.no_grad():
        ens.max_logvar.copy_(torch.tensor([0.3, 1.2]))
        ens.min_logvar.copy_(torch.tensor([-4.0, -7.0]))
    g = torch.Generator().manual_seed(0)
    x, y = torch.randn(4, 10, 3, generator=g), torch.randn(4, 10, 2, generator=g)
    mean, logvar = ens(x)
    # oracle: torch.distributions' log-density, constant included
    nll = -torch.distributions.Normal(mean, torch.exp(0.5 * logvar)).log_prob(y).mean(dim=(1, 2))
    decay = sum(0.05 * (lin.weight ** 2).sum() for lin in ens.linears if isinstance(lin, EnsembleLinear))
    want = nll.sum() + 0.01 * (1.5 - (-11.0)) + decay
    torch.testing.assert_close(ens.nll(x, y), nll)
    torch.testing.assert_close(ens.loss(x, y), want)
    ens.loss(x, y).backward()
    # d(loss)/d(bounds) carries the +-0.01 of the penalty (and the NLL's own pull)
    assert ens.max_logvar.grad is not None and ens.min_logvar.grad is not None


# -- hand-built members ---------------------------------------------------------------------


def hand_built(deltas: list[list[float]], rewards: list[float]) -> DynamicsModel:
    """A model whose member e moves the state by ``deltas[e]`` and pays ``rewards[e]`` each step,
    with (numerically) no noise and an identity normalisation."""
    d = len(deltas[0])
    m = DynamicsModel(d, 1, ensemble_size=len(deltas), hidden=4, layers=1, seed=0)
    with torch.no_grad():
        last = m.ensemble.linears[-1]
        assert isinstance(last, EnsembleLinear)
        last.weight.zero_()
        last.bias.zero_()
        last.bias[:, 0, :d] = torch.tensor(deltas)
        last.bias[:, 0, d] = torch.tensor(rewards)
        last.bias[:, 0, d + 1:] = -30.0
        m.ensemble.max_logvar.fill_(-30.0)
        m.ensemble.min_logvar.fill_(-40.0)
    return m


def test_ts_inf_particle_keeps_its_member() -> None:
    H, P, B = 7, 10, 3
    m = hand_built([[0.0], [0.0]], [1.0, -1.0])
    seqs = np.random.default_rng(0).standard_normal((B, H, 1))
    per = m.propagate(np.zeros(1), seqs, particles=P, per_particle=True, seed=0)
    assert per.shape == (B, P)
    assert set(np.unique(per)) == {-H, H}  # never a mixture of members along a trajectory
    np.testing.assert_array_equal((per == H).sum(axis=1), P // 2)  # members share particles
    np.testing.assert_array_equal(per[:, : P // 2], H)  # particle p follows member p // (P / E)
    np.testing.assert_array_equal(m.propagate(np.zeros(1), seqs, particles=P, seed=0), 0.0)

    # members that move the state apart, scored by a reward function of the next state
    m2 = hand_built([[1.0], [-1.0]], [0.0, 0.0])
    per2 = m2.propagate(np.zeros(1), seqs, particles=4, per_particle=True, seed=0,
                        reward_fn=lambda o, a, no: no[:, 0])
    tri = H * (H + 1) / 2
    np.testing.assert_allclose(per2, np.tile([tri, tri, -tri, -tri], (B, 1)), atol=1e-3)


def test_propagate_returns_each_particles_visited_states() -> None:
    H, B = 5, 3
    m = hand_built([[1.0], [-1.0]], [0.0, 0.0])  # member 0 adds 1 per step, member 1 takes 1
    seqs = np.zeros((B, H, 1))
    ret, states = m.propagate(np.full(1, 0.5), seqs, particles=4, per_particle=True, seed=0,
                              reward_fn=lambda o, a, no: no[:, 0], return_states=True)
    assert states.shape == (B, 4, H, 1)
    steps = np.arange(1, H + 1, dtype=float)
    for p, sign in enumerate((1, 1, -1, -1)):  # particles 0, 1 follow member 0; 2, 3 member 1
        np.testing.assert_allclose(states[:, p, :, 0], np.broadcast_to(0.5 + sign * steps, (B, H)),
                                   atol=1e-5)
    np.testing.assert_allclose(ret, states[..., 0].sum(axis=2), atol=1e-4)  # rewards: next states


def test_termination_zeroes_later_rewards() -> None:
    m = hand_built([[1.0]], [1.0])
    seen: list[tuple[int, ...]] = []

    def done(o: np.ndarray) -> np.ndarray:
        seen.append(o.shape)
        return o[:, 0] > 2.5

    ret = m.propagate(np.zeros(1), np.zeros((2, 6, 1)), particles=3, termination=done, seed=0)
    # states 1, 2, 3 (terminal: its reward counts), then nothing
    np.testing.assert_allclose(ret, [3.0, 3.0], atol=1e-4)
    assert seen == [(6, 1)] * 6
    np.testing.assert_allclose(m.propagate(np.zeros(1), np.zeros((2, 6, 1)), particles=3), 6.0,
                               atol=1e-4)


def test_propagate_equals_brute_force_particle_loop() -> None:
    m = DynamicsModel(2, 1, ensemble_size=2, hidden=8, layers=2, seed=4)
    with torch.no_grad():  # a non-trivial normalisation and a random net, noise made negligible
        m.in_mean.copy_(torch.tensor([0.1, -0.2, 0.3]))
        m.in_std.copy_(torch.tensor([2.0, 0.5, 1.5]))
        m.out_mean.copy_(torch.tensor([0.05, -0.1, 0.7]))
        m.out_std.copy_(torch.tensor([0.3, 0.2, 2.0]))
        m.ensemble.max_logvar.fill_(-30.0)
        m.ensemble.min_logvar.fill_(-40.0)
    B, H, P = 3, 5, 4
    seqs = np.random.default_rng(1).uniform(-2, 2, (B, H, 1))
    s0 = np.array([0.2, -0.4])

    def brute(thr: float) -> tuple[np.ndarray, int, list[float]]:
        out, ended, peaks = np.zeros((B, P)), 0, []
        for b in range(B):
            for p in range(P):
                e, s, alive, peak = p // (P // 2), s0.copy(), True, -np.inf
                for t in range(H):
                    pred = m.predict(s[None], seqs[b, t][None])
                    assert pred.reward is not None
                    nxt = pred.next_obs[e, 0]
                    if alive:
                        out[b, p] += pred.reward[e, 0]
                    if alive and nxt[0] > thr:
                        alive, ended = False, ended + 1
                    s = nxt
                    peak = max(peak, float(nxt[0]))
                peaks.append(peak)
        return out, ended, peaks

    thr = float(np.median(brute(np.inf)[2]))
    want, ended, _ = brute(thr)
    assert 0 < ended < B * P  # the termination matters for some particles only
    got = m.propagate(s0, seqs, particles=P, per_particle=True, termination=lambda o: o[:, 0] > thr)
    np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(m.propagate(s0, seqs, particles=P, termination=lambda o: o[:, 0] > thr),
                               want.mean(axis=1), rtol=1e-4, atol=1e-4)


# -- determinism and saving -------------------------------------------------------------------


def test_same_seed_same_fit_and_same_propagate(tmp_path: Path) -> None:
    x, u, nx, r, _, _ = linear_data(300, seed=2)
    rng_before = torch.get_rng_state()
    a, b = small(hidden=16), small(hidden=16)
    ha = a.fit(x, u, nx, r, epochs=5, batch_size=32, seed=7)
    hb = b.fit(x, u, nx, r, epochs=5, batch_size=32, seed=7)
    assert ha == hb
    for (k, va), vb in zip(a.state_dict().items(), b.state_dict().values(), strict=True):
        assert torch.equal(va, vb), k
    seqs = np.random.default_rng(3).standard_normal((6, 4, 1))
    pa = a.propagate(x[0], seqs, particles=6, seed=11)
    np.testing.assert_array_equal(pa, b.propagate(x[0], seqs, particles=6, seed=11))
    assert not np.array_equal(pa, a.propagate(x[0], seqs, particles=6, seed=12))
    # seed=None: the model's own stream, which repeats per model seed
    np.testing.assert_array_equal(a.propagate(x[0], seqs, particles=6), b.propagate(x[0], seqs, particles=6))
    c = small(hidden=16)
    hc = c.fit(x, u, nx, r, epochs=5, batch_size=32, seed=8)
    assert hc["train_loss"] != ha["train_loss"]
    assert torch.equal(torch.get_rng_state(), rng_before)  # torch's global stream untouched

    path = tmp_path / "model.npz"
    a.to_npz(path)
    with np.load(path, allow_pickle=False) as f:
        assert "config" in f.files
    back = DynamicsModel.from_npz(path)
    assert back.config() == a.config()
    np.testing.assert_array_equal(back.predict(x[:5], u[:5]).next_obs, a.predict(x[:5], u[:5]).next_obs)
    np.testing.assert_array_equal(back.propagate(x[0], seqs, particles=6, seed=11), pa)


def test_early_stopping_keeps_the_best_snapshot() -> None:
    x, u, nx, r, _, _ = linear_data(200, seed=4)
    m = small(hidden=16, lr=0.05)  # a large step: validation wanders, patience stops it
    hist = m.fit(x, u, nx, r, epochs=200, batch_size=16, seed=0, patience=3)
    k = hist["best_epoch"]
    assert hist["epochs_run"] < 200 and hist["epochs_run"] == k + 3 and k > 0
    assert hist["val_nll"][k - 1] == min([hist["val_nll_init"], *hist["val_nll"]])
    # the kept weights are those after epoch k: a replay of k epochs gives the same weights
    replay = small(hidden=16, lr=0.05)
    replay.fit(x, u, nx, r, epochs=k, batch_size=16, seed=0)
    for va, vb in zip(m.state_dict().values(), replay.state_dict().values(), strict=True):
        assert torch.equal(va, vb)


def test_constant_columns_get_unit_std() -> None:
    x, u, nx, r, _, _ = linear_data(200, seed=6)
    x[:, 1] = 0.5  # a constant observation coordinate: its std is floored to 1, not divided by 0
    nx[:, 1] = 0.5
    m = small(hidden=16)
    hist = m.fit(x, u, nx, r, epochs=3, batch_size=32, seed=0)
    assert m.in_std[1] == 1.0 and m.out_std[1] == 1.0 and np.all(np.isfinite(hist["val_nll"]))
    assert np.all(np.isfinite(m.predict(x[:4], u[:4]).next_obs))


# -- planning -------------------------------------------------------------------------------

GOAL = np.array([0.8, 0.5])
START = np.array([-0.8, -0.6])


def point_mass(x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The true system: x' = x + 0.1 clip(u, -1, 1), reward -|x' - GOAL|^2."""
    nx = x + 0.1 * np.clip(u, -1, 1)
    return nx, -((nx - GOAL) ** 2).sum(axis=-1)


def test_model_based_mpc_reaches_the_goal() -> None:
    assert "cem" in lap3.available_methods()
    rng = np.random.default_rng(0)
    x, u = rng.uniform(-1.5, 1.5, (2000, 2)), rng.uniform(-1, 1, (2000, 2))
    nx, r = point_mass(x, u)
    model = small(2, 2, hidden=48)
    model.fit(x, u, nx, r, epochs=50, batch_size=64, seed=0)

    def evaluate(s: np.ndarray, seqs: np.ndarray) -> np.ndarray:
        return model.propagate(s, np.clip(seqs, -1, 1), particles=6)

    planner = lap3.Planner("cem", horizon=8, action_dim=2, evaluate=evaluate, budget=150,
                           sigma0=1.0, seed=0, replan_every=1, popsize=30)
    s = START.copy()
    for _ in range(25):
        s, _ = point_mass(s, planner.act(s))
    rs, rr = START.copy(), np.random.default_rng(5)
    for _ in range(25):
        rs, _ = point_mass(rs, rr.uniform(-1, 1, 2))
    dist, rand_dist = np.linalg.norm(s - GOAL), np.linalg.norm(rs - GOAL)
    assert dist < 0.25 and dist < 0.2 * rand_dist, (dist, rand_dist)


# -- errors -----------------------------------------------------------------------------------


def test_bad_inputs_raise_value_errors_naming_the_problem() -> None:
    m = small()
    x, u, nx, r, _, _ = linear_data(50, seed=5)
    bad_r = r.copy()
    bad_r[3] = np.nan
    cases = [
        (lambda: m.fit(x[:, :1], u, nx, r), r"obs: expected shape \(N, 2\)"),
        (lambda: m.fit(x, u[:40], nx, r), r"actions: expected shape \(50, 1\)"),
        (lambda: m.fit(x, u, nx, r[:, None]), r"rewards: expected shape \(50,\)"),
        (lambda: m.fit(x, u, nx, bad_r), "rewards: contains NaN or inf"),
        (lambda: m.fit(x, u, nx), "rewards: needed"),
        (lambda: m.fit(x[:5], u[:5], nx[:5], r[:5]), r"too few transitions \(5\)"),
        (lambda: m.fit(x, u, nx, r, val_fraction=1.0), "val_fraction"),
        (lambda: m.fit(x, u, nx, r, epochs=0), "epochs"),
        (lambda: m.propagate(np.zeros(3), np.zeros((2, 4, 1)), particles=3), r"obs0: expected shape \(2,\)"),
        (lambda: m.propagate(np.zeros(2), np.zeros((2, 4, 2)), particles=3), "action_seqs: expected shape"),
        (lambda: m.propagate(np.zeros(2), np.zeros((4, 1)), particles=3), "action_seqs: expected shape"),
        (lambda: m.propagate([np.inf, 0], np.zeros((2, 4, 1)), particles=3), "obs0: contains NaN"),
        (lambda: m.propagate(np.zeros(2), np.zeros((2, 4, 1)), particles=4), "multiple of the ensemble"),
        (lambda: m.propagate(np.zeros(2), np.zeros((2, 4, 1)), particles=3,
                             termination=lambda o: o[:2, 0] > 0), r"termination: expected an array of shape"),
        (lambda: small(learn_reward=False).propagate(np.zeros(2), np.zeros((1, 2, 1)), particles=3),
         "reward_fn: needed"),
        (lambda: DynamicsModel(0, 1), "obs_dim"),
        (lambda: small(weight_decay=[0.1, 0.2]), "weight_decay"),
        (lambda: ProbabilisticEnsemble(2, 1, init_min_logvar=1.0, init_max_logvar=0.0), "min < max"),
    ]
    for call, match in cases:
        with pytest.raises(ValueError, match=match):
            call()


def test_models_need_torch_with_an_install_hint_and_core_lap3_does_not() -> None:
    code = textwrap.dedent("""
        import sys
        class Block:
            def find_spec(self, name, path=None, target=None):
                if name == "torch" or name.startswith("torch."):
                    raise ImportError("blocked")
        sys.meta_path.insert(0, Block())
        import lap3
        assert not any(m == "torch" or m.startswith("lap3.models") for m in sys.modules)
        try:
            import lap3.models
        except ImportError as exc:
            print(exc)
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert "pip install 'lap3[torch]'" in out.stdout
