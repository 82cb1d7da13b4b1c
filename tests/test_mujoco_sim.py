"""MuJoCo simulators (issue 15): exact snapshots and batched rollouts against Gymnasium itself."""

from __future__ import annotations

import numpy as np
import pytest

from lap3.envs.mujoco_sim import REWARDS, MujocoSim, make_env


@pytest.fixture(scope="module", params=sorted(REWARDS))
def sim(request: pytest.FixtureRequest) -> MujocoSim:
    return MujocoSim(request.param, seed=3)


def _actions(sim: MujocoSim, b: int, h: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1, 1, (b, h, sim.action_dim))


def test_restoring_a_snapshot_reproduces_a_rollout_bit_for_bit(sim: MujocoSim) -> None:
    s0, t0 = sim.snapshot(), float(sim.data.time)
    A = _actions(sim, 1, 25)[0]
    first = [sim.step(a) for a in A]
    end = sim.snapshot()
    assert not np.array_equal(end, s0)  # the steps moved it
    sim.restore(s0)
    assert np.array_equal(sim.snapshot(), s0) and sim.data.time == t0  # the clock too
    assert [sim.step(a) for a in A] == first
    assert np.array_equal(sim.snapshot(), end)
    sim.restore(s0)


def test_batched_rollout_equals_sequential_steps_and_gymnasiums_rewards(sim: MujocoSim) -> None:
    reset = sim.snapshot()
    lead = _actions(sim, 1, 30, seed=2)[0]
    for a in lead:  # start mid-run, in contact, where the solver's warm start matters
        sim.step(a)
    s0 = sim.snapshot()
    A = _actions(sim, 5, 12, seed=1)
    batched = sim.rollout(s0, A)
    assert np.array_equal(sim.snapshot(), s0)  # the rollout leaves the simulator where it was
    sequential = []
    for seq in A:
        sim.restore(s0)
        sequential.append(sum(sim.step(a) for a in seq))
    sim.restore(reset)
    # to rounding: without the solver's warm start HalfCheetah's returns move by ~1e-13
    np.testing.assert_allclose(batched, sequential, rtol=0, atol=1e-14)
    env = make_env(sim.env_id)  # the oracle: Gymnasium's own env.step from the same reset
    for b in (0, 3):
        env.reset(seed=3)  # the state MujocoSim(seed=3) was reset to
        for a in lead:
            env.step(a)
        total = sum(float(env.step(a)[1]) for a in A[b])
        assert batched[b] == pytest.approx(total, abs=1e-9)
    assert len(set(np.round(batched, 6))) == len(batched)  # different plans, different returns


def test_restore_recomputes_what_gymnasiums_set_state_computes(sim: MujocoSim) -> None:
    """Body positions and other derived quantities follow a restored state at once (as after
    Gymnasium's ``set_state``, which runs ``mj_forward``), not only after the next step."""
    s0 = sim.snapshot()
    qpos, qvel = sim.data.qpos.copy(), sim.data.qvel.copy()
    for a in _actions(sim, 1, 10, seed=4)[0]:
        sim.step(a)
    sim.restore(s0)
    env = make_env(sim.env_id).unwrapped
    env.reset(seed=0)
    env.set_state(qpos, qvel)
    np.testing.assert_array_equal(sim.data.xpos, env.data.xpos)


def test_mujoco_warnings_are_python_warnings_not_a_log_file(
        tmp_path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    with pytest.warns(UserWarning, match="MuJoCo: .*settotalmass"):
        MujocoSim("HalfCheetah-v5")
    assert list(tmp_path.iterdir()) == []  # no MUJOCO_LOG.TXT where the user works


def test_bad_inputs_name_the_problem(sim: MujocoSim) -> None:
    with pytest.raises(ValueError, match="actions: expected shape"):
        sim.rollout(sim.snapshot(), np.zeros((2, 3, sim.action_dim + 1)))
    with pytest.raises(ValueError, match="actions: expected shape"):
        sim.rollout(sim.snapshot(), np.zeros((3, sim.action_dim)))
    with pytest.raises(ValueError, match="state: expected shape"):
        sim.restore(np.zeros(3))
    with pytest.raises(ValueError, match="env_id: expected one of"):
        MujocoSim("Hopper-v0")
