"""Control simulators (docs/tasks.md §12): the common interface of all ten tasks of table 3, and
the classic-control ones (pendulum, continuous acrobot) against Gymnasium itself."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from lap3.envs.classic_control import AcrobotSim, PendulumSim
from lap3.envs.control_sims import CONTROL_TASKS, ControlSim, make_sim

pytest.importorskip("mujoco")
pytestmark = pytest.mark.filterwarnings("ignore:MuJoCo:UserWarning")


def acts(sim: ControlSim, shape: tuple[int, ...], seed: int = 0, scale: float = 1.0) -> np.ndarray:
    """Uniform actions in the bounds widened by ``scale`` about their centre."""
    mid, half = (sim.action_high + sim.action_low) / 2, (sim.action_high - sim.action_low) / 2
    u = np.random.default_rng(seed).uniform(-1, 1, (*shape, sim.action_dim))
    return np.asarray(mid + scale * half * u)


def _env(env_id: str) -> Any:
    return gym.make(env_id).unwrapped


@pytest.fixture(scope="module", params=CONTROL_TASKS)
def sim(request: pytest.FixtureRequest) -> ControlSim:
    return make_sim(request.param, seed=3)


def test_the_interface_has_its_shapes(sim: ControlSim) -> None:
    sim.reset(3)
    assert sim.action_low.shape == sim.action_high.shape == (sim.action_dim,)
    assert np.all(sim.action_low < sim.action_high)
    assert sim.observation().shape == (sim.obs_dim,)
    assert sim.snapshot().shape == (sim.state_size,)
    assert sim.episode_steps == {"pendulum": 200, "acrobot": 200, "reacher": 50,
                                 "pusher": 100}.get(sim.name, 1000)
    assert sim.obs_termination(sim.observation()[None]).tolist() == [False]
    s = sim.snapshot()
    s[:] = 0.0
    assert not np.array_equal(sim.snapshot(), s)  # a new array


def test_restoring_a_snapshot_reproduces_a_run_bit_for_bit(sim: ControlSim) -> None:
    sim.reset(3)
    for a in acts(sim, (7,), seed=5, scale=0.3):
        sim.step(a)
    s0 = sim.snapshot()
    A = acts(sim, (20,), seed=1, scale=1.2)
    first = [(sim.step(a), sim.observation()) for a in A]
    end = sim.snapshot()
    assert not np.array_equal(end, s0)
    sim.restore(s0)
    assert np.array_equal(sim.snapshot(), s0)
    again = [(sim.step(a), sim.observation()) for a in A]
    assert [r for r, _ in again] == [r for r, _ in first]
    assert all(np.array_equal(o, p) for (_, o), (_, p) in zip(again, first, strict=True))
    assert np.array_equal(sim.snapshot(), end)


def _sequential(sim: ControlSim, s0: np.ndarray, A: np.ndarray) -> list[float]:
    out = []
    for seq in A:
        sim.restore(s0)
        total = 0.0
        for a in seq:
            r, term = sim.step(a)
            total += r
            if term:
                break
        out.append(total)
    return out


def test_batched_rollout_equals_sequential_steps_from_mid_run(sim: ControlSim) -> None:
    sim.reset(3)
    for a in acts(sim, (10,), seed=2, scale=0.3):  # mid-run, in contact where there is any
        sim.step(a)
    s0 = sim.snapshot()
    A = acts(sim, (6, 12), seed=1, scale=1.3)  # some actions outside the bounds
    batched = sim.rollout(s0, A)
    assert batched.shape == (6,)
    assert np.array_equal(sim.snapshot(), s0)  # the rollout leaves the simulator where it was
    np.testing.assert_allclose(batched, _sequential(sim, s0, A), rtol=0, atol=1e-12)
    if sim.name != "inverted_pendulum":  # its returns are step counts
        assert len(set(np.round(batched, 9))) == len(batched)


def test_short_rollouts_equal_sequential_steps_bit_for_bit(sim: ControlSim) -> None:
    """Up to 7 steps numpy sums in order, so any difference is the simulation's (such as a
    rollout that drops MuJoCo's solver warm start: ~1e-14)."""
    sim.reset(3)
    for a in acts(sim, (10,), seed=2, scale=0.3):
        sim.step(a)
    s0 = sim.snapshot()
    A = acts(sim, (6, 5), seed=3)
    np.testing.assert_array_equal(sim.rollout(s0, A), _sequential(sim, s0, A))


def test_rollout_clips_the_actions_to_the_bounds(sim: ControlSim) -> None:
    sim.reset(3)
    s0 = sim.snapshot()
    A = acts(sim, (3, 8), seed=4, scale=3.0)
    clipped = np.clip(A, sim.action_low, sim.action_high)
    assert not np.array_equal(A, clipped)
    np.testing.assert_array_equal(sim.rollout(s0, A), sim.rollout(s0, clipped))
    assert sim.rollout(s0, A[:, :0]).tolist() == [0.0] * 3


def test_threads_give_the_same_returns(sim: ControlSim) -> None:
    sim.reset(3)
    two = make_sim(sim.name, seed=3, threads=2)
    A = acts(sim, (16, 6), seed=7)
    np.testing.assert_array_equal(sim.rollout(sim.snapshot(), A), two.rollout(two.snapshot(), A))
    per_thread = getattr(two, "_thread_data", None)
    if per_thread is not None:  # MuJoCo: threads sharing one MjData would race
        assert len({id(d) for d in per_thread}) == 2


def test_rollout_features_are_the_states_after_every_tenth_step_and_the_last(
        sim: ControlSim) -> None:
    from lap3.envs.control_sims import feature_steps

    assert feature_steps(25) == [9, 19, 24] and feature_steps(10) == [9]
    sim.reset(5)
    s0 = sim.snapshot()
    A = acts(sim, (3, 25), seed=8)
    returns, feats = sim.rollout(s0, A, features=True)
    np.testing.assert_array_equal(returns, sim.rollout(s0, A))
    data = getattr(sim, "data", None)
    for b in range(3):
        sim.restore(s0)
        states = []
        for a in A[b]:
            sim.step(a)
            states.append(np.concatenate([data.qpos, data.qvel]) if data is not None
                          else sim.snapshot())
        want = np.concatenate([states[t] for t in (9, 19, 24)])
        np.testing.assert_allclose(feats[b], want, rtol=0, atol=1e-9)
    sim.restore(s0)


def test_bad_inputs_name_the_problem(sim: ControlSim) -> None:
    sim.reset(3)
    s0, n = sim.snapshot(), sim.action_dim
    with pytest.raises(ValueError, match="actions: expected shape"):
        sim.rollout(s0, np.zeros((2, 3, n + 1)))
    with pytest.raises(ValueError, match="actions: expected shape"):
        sim.rollout(s0, np.zeros((3, n)))
    with pytest.raises(ValueError, match="actions: expected finite"):
        sim.rollout(s0, np.full((1, 2, n), np.nan))
    with pytest.raises(ValueError, match="action: expected shape"):
        sim.step(np.zeros(n + 1))
    with pytest.raises(ValueError, match="state: expected shape"):
        sim.restore(np.zeros(sim.state_size + 1))
    with pytest.raises(ValueError, match="obs: expected shape"):
        sim.obs_termination(np.zeros(sim.obs_dim))
    with pytest.raises(ValueError, match="threads: expected a positive integer"):
        make_sim(sim.name, threads=0)
    assert np.array_equal(sim.snapshot(), s0)


def test_make_sim_knows_the_ten_tasks_in_the_tables_order() -> None:
    assert CONTROL_TASKS == ("swimmer", "acrobot", "hopper", "pendulum", "halfcheetah",
                             "reacher", "pusher", "ant", "inverted_pendulum", "walker2d")
    with pytest.raises(ValueError, match="name: expected one of swimmer, acrobot, .*walker2d"):
        make_sim("Hopper")


@pytest.mark.parametrize("seed", [0, 1, 7])
def test_resets_are_gymnasiums(seed: int) -> None:
    for sim, env_id in ((PendulumSim(), "Pendulum-v1"), (AcrobotSim(), "Acrobot-v1")):
        env = _env(env_id)
        obs, _ = env.reset(seed=seed)
        sim.reset(seed)
        assert np.array_equal(sim.snapshot(), env.state)
        np.testing.assert_allclose(sim.observation(), obs, rtol=1e-6, atol=1e-6)


def test_pendulum_is_gymnasiums_pendulum_v1() -> None:
    sim, env = PendulumSim(seed=4), _env("Pendulum-v1")
    env.reset(seed=4)
    A = np.random.default_rng(0).uniform(-3, 3, (80, 1))  # outside [-2, 2] too: clipped
    A[60:] = 3.0
    for t, a in enumerate(A):
        if t == 60:  # then fast: the speed is bounded
            env.state = np.array([1.0, 7.9])
            sim.restore(env.state)
        obs, r, term, _, _ = env.step(np.clip(a, -2, 2))
        assert sim.step(a) == (pytest.approx(r, rel=0, abs=1e-12), False)
        np.testing.assert_allclose(sim.snapshot(), env.state, rtol=0, atol=1e-12)
        np.testing.assert_allclose(sim.observation(), obs, rtol=1e-6, atol=1e-6)
        assert not term and r <= 0


def test_acrobot_with_torques_minus_one_zero_one_is_gymnasiums_acrobot_v1() -> None:
    sim, env = AcrobotSim(seed=4), _env("Acrobot-v1")
    env.reset(seed=4)
    rng = np.random.default_rng(0)
    ks = list(rng.integers(0, 3, 120))
    for t, k in enumerate(ks + ks[:30]):
        if t == len(ks):  # then spinning fast, the angles wrapping and the speeds bounded
            env.state = np.array([3.0, -3.0, 12.0, -27.0])
            sim.restore(env.state)
        obs, _, term, _, _ = env.step(int(k))
        torque = np.array([k - 1.0]) * (1.5 if k != 1 else 1.0)  # beyond [-1, 1]: clipped
        r, t = sim.step(torque)
        s = env.state
        np.testing.assert_allclose(sim.snapshot(), s, rtol=0, atol=1e-12)
        np.testing.assert_allclose(sim.observation(), obs, rtol=1e-6, atol=1e-6)
        assert r == pytest.approx(-np.cos(s[0]) - np.cos(s[0] + s[1]), abs=1e-12)
        assert (r > 1.0) == term and t is False  # Acrobot-v1 ends where our reward passes 1
    assert abs(sim.snapshot()[0]) <= np.pi  # angles wrapped


def test_acrobot_torque_is_continuous() -> None:
    sim = AcrobotSim(seed=0)
    s0 = sim.snapshot()
    half = sim.rollout(s0, np.full((1, 10, 1), 0.5))
    ends = sim.rollout(s0, np.stack([np.full((10, 1), v) for v in (0.0, 1.0)]))
    assert ends[0] != half[0] != ends[1]
