"""PPO baseline through stable-baselines3 (appendix G; the ``rl`` extra)."""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from lap3.envs.nav.layouts import NavLayout, make_layout  # noqa: E402
from lap3.envs.nav.sim import NavSim  # noqa: E402
from lap3.planning import ppo as baselines_rl  # noqa: E402
from lap3.planning.ppo import NavBatch, make_vec_env, policy_plan, ppo_plan  # noqa: E402


def _open_room(early_end: bool = True) -> NavLayout:
    """A 6x6 room with the goal 2 units right of the start and a 30-step horizon."""
    w = 0.25
    walls = np.array([[-3 - w, -3 - w, -3, 3 + w], [3, -3 - w, 3 + w, 3 + w],
                      [-3, -3 - w, 3, -3], [-3, 3, 3, 3 + w]])
    goals = np.array([[2.0, 0.0]]) if early_end else np.array([[2.0, 0.0], [0.0, 2.5]])
    return NavLayout("custom", 0, walls, np.array([-3.0, -3.0, 3.0, 3.0]), np.array([-0.5, 0.0]),
                     goals, 0.8 if early_end else 0.1, 0.3 if early_end else 0.1, 30, early_end)


def _run_vec(env: object, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Step copy b with actions[b] until each copy's first episode ends: (returns, success, length)."""
    B, H, _ = actions.shape
    rets, succ, length = np.zeros(B), np.zeros(B, dtype=bool), np.zeros(B, dtype=np.int64)
    first = np.ones(B, dtype=bool)
    obs = env.reset()  # type: ignore[attr-defined]
    assert obs.shape == (B, env.observation_space.shape[0])  # type: ignore[attr-defined]
    for k in range(H):
        obs, rew, done, infos = env.step(actions[:, k].astype(np.float32))  # type: ignore[attr-defined]
        assert obs.dtype == np.float32 and rew.shape == (B,) and done.shape == (B,)
        rets[first] += rew[first]
        for b in np.flatnonzero(done & first):
            assert infos[b]["episode"]["r"] == pytest.approx(rets[b], abs=1e-6)
            assert infos[b]["TimeLimit.truncated"] is False
            succ[b], length[b] = infos[b]["is_success"], k + 1
            assert infos[b]["terminal_observation"].shape == obs.shape[1:]
        # A restarted copy observes the start again at t = 0.
        assert np.all(obs[done, -1] == 0.0)
        first &= ~done
    assert not first.any()
    return rets, succ, length


@pytest.mark.parametrize("task", ["MazeS3", "FourRooms", "SelectObj"])
def test_vec_env_matches_rollout_random(task: str) -> None:
    lay = make_layout(task, 3)
    T = lay.horizon
    acts = np.clip(np.random.default_rng(0).normal(0.0, 2.0, size=(6, T, 2)), -3, 3).astype(np.float32)
    env = make_vec_env(task, 3, n_envs=6)
    rets, succ, length = _run_vec(env, acts)
    sim = NavSim(lay)
    ro = sim.rollout(sim.initial_state(), acts.astype(np.float64))
    np.testing.assert_allclose(rets, ro.returns, rtol=0, atol=1e-6)  # rewards are float32
    np.testing.assert_array_equal(succ, ro.success)
    np.testing.assert_array_equal(length, ro.end_t)
    assert env.env_steps == 6 * T
    np.testing.assert_allclose(env.episode_returns, ro.returns, atol=1e-12)


@pytest.mark.parametrize("early_end", [True, False])
def test_batch_matches_rollout_with_successes(early_end: bool) -> None:
    lay = _open_room(early_end)
    T = lay.horizon
    # Constant moves towards the (first) goal at several speeds, some reaching it, plus noise.
    target = lay.goals[0] if early_end else lay.goals[1]
    u = (target - lay.start) / np.linalg.norm(target - lay.start)
    speeds = np.array([0.1, 0.3, 0.5, 0.7, 0.9, 0.99])
    frac = speeds[:, None, None] * np.broadcast_to(u[::-1], (len(speeds), T, 2))  # (a0, a1) ~ (dz, dx)
    acts = np.arctanh(frac) + np.random.default_rng(1).normal(0.0, 0.05, size=frac.shape)
    acts = np.clip(acts, -3, 3).astype(np.float32).astype(np.float64)
    env = make_vec_env(lay, n_envs=len(speeds))
    rets, succ, length = _run_vec(env, acts)
    sim = NavSim(lay)
    ro = sim.rollout(sim.initial_state(), acts)
    assert ro.success.any() and not ro.success.all()
    np.testing.assert_allclose(rets, ro.returns, rtol=0, atol=1e-6)
    np.testing.assert_array_equal(succ, ro.success)
    np.testing.assert_array_equal(length, ro.end_t)
    # The numpy batch itself agrees exactly on positions (no float32 rewards in between).
    batch = NavBatch(lay, len(speeds))
    alive = np.ones(len(speeds), dtype=bool)
    for k in range(T):
        r, done, _ = batch.step(acts[:, k])
        np.testing.assert_array_equal(batch.pos[alive], ro.positions[alive, k + 1])
        alive &= ~done
        if not alive.any():
            break


def test_observation_layout() -> None:
    for task, dim in (("MazeS3", 7), ("FourRooms", 7), ("SelectObj", 9)):
        env = make_vec_env(task, 0, n_envs=3)
        lay = env.layout
        obs = env.reset()
        assert obs.shape == (3, dim) and env.observation_space.shape == (dim,)
        assert env.action_space.shape == (2,)
        assert env.observation_space.contains(obs[0])
        fl = lay.floor
        np.testing.assert_allclose(obs[0, :2], 2 * (lay.start - fl[:2]) / (fl[2:] - fl[:2]) - 1, atol=1e-6)
        np.testing.assert_allclose(obs[0, 2:-3].reshape(-1, 2),
                                   2 * (lay.goals - fl[:2]) / (fl[2:] - fl[:2]) - 1, atol=1e-6)
        np.testing.assert_array_equal(obs[:, -3:], [[0.0, 1.0, 0.0]] * 3)  # sin, cos heading; t / T
        obs, *_ = env.step(np.array([[1.0, 0.0]] * 3, dtype=np.float32))
        np.testing.assert_allclose(obs[0, -3:], [math.sin(math.pi / 2), 0.0, 1 / lay.horizon], atol=1e-6)
        assert np.all(np.abs(obs) <= 1.0)
        assert isinstance(env, baselines_rl.NavVecEnv)


def test_tiny_ppo_deterministic() -> None:
    # 3 episodes on 2 copies: training runs two rounds of T steps (4 episodes end).
    kw = dict(episodes=3, n_envs=2, n_steps=64, batch_size=64, n_epochs=2)
    plan, info = ppo_plan("SelectObj", 1, **kw)
    lay = make_layout("SelectObj", 1)
    assert plan.shape == (lay.horizon, 2) and np.all(np.isfinite(plan))
    assert np.all(np.abs(plan) <= baselines_rl.ACTION_BOUND)
    assert info["episodes"] == 4 and info["env_steps"] == 4 * lay.horizon
    for key in ("success", "return", "wall", "env_steps", "best_return", "best_success"):
        assert key in info
    sim = NavSim(lay)
    assert sim.rollout(sim.initial_state(), plan[None]).returns[0] == info["return"]
    plan2, info2 = ppo_plan("SelectObj", 1, **kw)
    np.testing.assert_array_equal(plan, plan2)
    assert info2["return"] == info["return"] and info2["best_return"] == info["best_return"]
    plan3, _ = ppo_plan("SelectObj", 2, **kw)
    assert not np.array_equal(plan[:10], plan3[:10])


def test_ppo_leaves_no_log_folder_in_the_temp_directory(tmp_path, monkeypatch) -> None:
    """SB3's default logger creates tempdir/SB3-<time> at every learn(); lap3's PPO must not."""
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    monkeypatch.delenv("SB3_LOGDIR", raising=False)
    ppo_plan("SelectObj", 1, episodes=2, n_envs=2, n_steps=64, batch_size=64, n_epochs=1)
    assert list(tmp_path.iterdir()) == []


def test_policy_plan_pads_after_early_end() -> None:
    lay = _open_room(True)

    class Right:  # always full speed towards +x, where the goal is
        def predict(self, obs: np.ndarray, deterministic: bool = True) -> tuple[np.ndarray, None]:
            return np.array([[0.0, 3.0]], dtype=np.float32), None

    plan = policy_plan(Right(), lay)
    sim = NavSim(lay)
    ro = sim.rollout(sim.initial_state(), plan[None])
    assert ro.success[0] and ro.end_t[0] < lay.horizon
    assert np.all(plan[ro.end_t[0]:] == 0.0) and np.all(plan[: ro.end_t[0], 1] == 3.0)


def test_bad_input_and_missing_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    with pytest.raises(ValueError, match="episodes"):
        ppo_plan("MazeS3", 0, episodes=0)
    with pytest.raises(ValueError, match="n must be"):
        NavBatch(make_layout("MazeS3", 0), 0)
    with pytest.raises(ValueError, match="shape"):
        NavBatch(make_layout("MazeS3", 0), 2).step(np.zeros((3, 2)))
    monkeypatch.setitem(sys.modules, "stable_baselines3", None)
    with pytest.raises(ImportError, match=r"pip install 'lap3\[rl\]'"):
        ppo_plan("MazeS3", 0)
    with pytest.raises(ImportError, match="lap3"):
        make_vec_env("MazeS3", 0)
