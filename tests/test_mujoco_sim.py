"""MuJoCo simulators (issue 15; docs/tasks.md §12) against Gymnasium's own env.step: rewards,
terminations and observations of all eight MuJoCo tasks of table 3. The interface tests common
to all ten tasks (snapshots, batched rollouts, threads, bad inputs) are in
tests/test_classic_control.py."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

pytest.importorskip("mujoco")

import mujoco  # noqa: E402

from lap3.envs.mujoco_sim import TASKS, MujocoSim, make_env  # noqa: E402

pytestmark = pytest.mark.filterwarnings("ignore:MuJoCo:UserWarning")


@pytest.fixture(scope="module", params=list(TASKS))
def pair(request: pytest.FixtureRequest) -> tuple[MujocoSim, Any]:
    """The simulator and Gymnasium's env (Ant's without the contact cost lap3 leaves out)."""
    name = request.param
    kwargs = {"contact_cost_weight": 0.0} if name == "ant" else {}
    return MujocoSim(name, seed=3), make_env(TASKS[name].env_id, **kwargs)


def _oracle(sim: MujocoSim, env: Any, r: float, a: np.ndarray, x0: float) -> float:
    """Gymnasium's reward as lap3 defines it: for the RK4 tasks whose reward reads body positions
    (ant, reacher) Gymnasium's formula on the state after the step (see mujoco_rewards)."""
    u = env.unwrapped
    if sim.name == "ant":
        return float(u._get_rew((u.data.qpos[0] - x0) / u.dt, a)[0])
    if sim.name == "reacher":
        mujoco.mj_kinematics(u.model, u.data)  # positions of the state after the step
        return float(u._get_rew(a)[0])
    return r


def test_rewards_terminations_observations_are_gymnasiums(pair: tuple[MujocoSim, Any]) -> None:
    sim, env = pair
    obs, _ = env.reset(seed=5)
    sim.reset(5)
    np.testing.assert_array_equal(sim.observation(), obs)
    assert sim.obs_dim == env.observation_space.shape[0] and sim.action_dim == env.action_space.shape[0]
    np.testing.assert_array_equal(sim.action_low, env.action_space.low)
    np.testing.assert_array_equal(sim.action_high, env.action_space.high)
    rng = np.random.default_rng(0)
    lo, hi = sim.action_low, sim.action_high
    raw_gap = 0.0
    for t in range(60):
        a = rng.uniform(1.3 * lo, 1.3 * hi)  # beyond the bounds too: the simulator clips
        ac = np.clip(a, lo, hi)  # Gymnasium's control cost takes the action as given
        x0 = float(env.unwrapped.data.qpos[0])
        obs, r, term, _, _ = env.step(ac)
        want = _oracle(sim, env, float(r), ac, x0)
        raw_gap = max(raw_gap, abs(want - r))
        got, got_term = sim.step(a)
        assert got == pytest.approx(want, rel=0, abs=1e-10), t
        assert got_term == term, t
        np.testing.assert_array_equal(sim.observation(), obs)
        assert sim.obs_termination(obs[None]).tolist() == [term]
        if term:
            break
    # the documented deviations stay small: ~1e-3 (reacher), ~1e-2 (ant's forward reward)
    assert raw_gap < {"reacher": 1e-2, "ant": 0.1}.get(sim.name, 1e-12)


@pytest.mark.parametrize("name", ["hopper", "walker2d", "inverted_pendulum"])
def test_termination_stops_the_return(name: str) -> None:
    sim = MujocoSim(name, seed=1)
    s0 = sim.snapshot()
    rng = np.random.default_rng(1)
    A = rng.uniform(sim.action_low, sim.action_high, (1, 120, sim.action_dim))
    A[0, :, 0] = sim.action_high[0]  # push one way: it falls
    rewards, terms = zip(*(sim.step(a) for a in A[0]), strict=True)
    T = terms.index(True)  # the step where it falls
    assert 0 < T < 100
    ret = sim.rollout(s0, A)
    assert ret[0] == pytest.approx(sum(rewards[: T + 1]), abs=1e-10)
    B = A.copy()
    B[0, T + 1 :] = rng.uniform(sim.action_low, sim.action_high, B[0, T + 1 :].shape)
    assert sim.rollout(s0, B) == pytest.approx(ret, abs=0)  # nothing after it counts
    assert sim.rollout(s0, A[:, : T + 1]) == pytest.approx(ret, abs=1e-12)
    if name == "inverted_pendulum":  # Gymnasium: 1 per step while upright, 0 when it falls
        assert rewards[: T + 1] == (1.0,) * T + (0.0,)
    else:
        assert sim.rollout(s0, A[:, :T])[0] != ret[0]  # the falling step counts
        assert sum(rewards) != pytest.approx(ret[0])  # what would have come after it


@pytest.mark.parametrize(("name", "index", "value", "terminated"), [
    ("hopper", 0, 0.69, True), ("hopper", 0, 0.71, False), ("hopper", 1, 0.21, True),
    ("hopper", 1, -0.19, False), ("hopper", 3, 100.0, True), ("walker2d", 0, 2.01, True),
    ("walker2d", 0, 0.79, True), ("walker2d", 1, -1.01, True), ("walker2d", 1, 0.99, False),
    ("ant", 0, 1.0, False), ("ant", 0, 1.01, True), ("ant", 0, 0.19, True),
    ("ant", 5, np.nan, True), ("inverted_pendulum", 1, 0.2, False),
    ("inverted_pendulum", 1, -0.201, True), ("inverted_pendulum", 3, np.inf, True),
    ("swimmer", 0, 1e9, False), ("reacher", 0, np.nan, False),
])
def test_obs_termination_is_the_rule_on_observations(name: str, index: int, value: float,
                                                     terminated: bool) -> None:
    sim = MujocoSim(name, seed=0)
    obs = np.stack([sim.observation()] * 2)
    obs[1, index] = value
    assert sim.obs_termination(obs).tolist() == [False, terminated]


def test_sensors_are_added_only_where_the_reward_reads_positions() -> None:
    for name, n in (("reacher", 6), ("pusher", 9), ("hopper", 0)):
        assert MujocoSim(name).model.nsensordata == n


def test_restore_recomputes_what_gymnasiums_set_state_computes(
        pair: tuple[MujocoSim, Any]) -> None:
    """Body positions and other derived quantities follow a restored state at once (as after
    Gymnasium's ``set_state``, which runs ``mj_forward``), not only after the next step."""
    sim, _ = pair
    sim.reset(3)
    s0 = sim.snapshot()
    qpos, qvel = sim.data.qpos.copy(), sim.data.qvel.copy()
    for a in np.random.default_rng(4).uniform(sim.action_low, sim.action_high, (10, sim.action_dim)):
        sim.step(a)
    sim.restore(s0)
    env = make_env(sim.env_id).unwrapped
    env.reset(seed=0)
    env.set_state(qpos, qvel)
    np.testing.assert_array_equal(sim.data.xpos, env.data.xpos)
    np.testing.assert_array_equal(sim.observation()[: sim.model.nq - sim.spec.obs_skip],
                                  env._get_obs()[: sim.model.nq - sim.spec.obs_skip])


def test_observation_of_any_state_is_gymnasiums(pair: tuple[MujocoSim, Any]) -> None:
    """Far from the reset too: fast (hopper and walker2d clip velocities) and bent."""
    sim, env = pair
    u = env.unwrapped
    rng = np.random.default_rng(2)
    u.reset(seed=1)
    qpos = u.data.qpos + rng.uniform(-0.5, 0.5, u.model.nq)
    qvel = rng.uniform(-30, 30, u.model.nv)
    u.set_state(qpos, qvel)
    mujoco.mj_rnePostConstraint(u.model, u.data)  # ant's contact forces, as after a step
    sim.data.qpos[:], sim.data.qvel[:] = qpos, qvel
    sim.restore(sim.snapshot())
    np.testing.assert_array_equal(sim.observation(), u._get_obs())


@pytest.mark.filterwarnings("default")
def test_mujoco_warnings_are_python_warnings_not_a_log_file(
        tmp_path: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    import warnings

    import mujoco

    from lap3.envs.mujoco_sim import _mujoco_warnings

    monkeypatch.chdir(tmp_path)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # Gymnasium's deprecated 'settotalmass' is dropped
        MujocoSim("HalfCheetah-v5")
        MujocoSim("reacher")  # its own compiled copy of the model
    assert list(tmp_path.iterdir()) == []  # no MUJOCO_LOG.TXT where the user works
    with _mujoco_warnings():  # any other MuJoCo warning reaches the user as a Python warning
        handler = mujoco.get_mju_user_warning()
        with pytest.warns(UserWarning, match="MuJoCo: Inertia matrix"):
            handler("Inertia matrix is too close to singular")
    assert mujoco.get_mju_user_warning() is not handler  # and the handler is put back


def test_unknown_tasks_and_threads_are_refused() -> None:
    with pytest.raises(ValueError, match="task: expected one of swimmer, hopper"):
        MujocoSim("Hopper-v0")
    with pytest.raises(ValueError, match="threads: expected a positive integer"):
        MujocoSim("hopper", threads=True)
