"""Model-predictive control (issue 15; appendix C): the receding-horizon loop on hand-made systems."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from lap3 import Planner, run_episode
from lap3.planning.mpc import ClosedLoopTask, run_mpc
from lap3.space import Space


class Integrator:
    """x' = x + a on the line, reward -|x' - goal| per step; terminates past ``wall`` (if set).

    Records every state it is asked to plan from, so the tests can see where plans start."""

    family = "synthetic"

    def __init__(self, goal: float = 3.0, steps: int = 23, horizon: int = 8, every: int = 5,
                 wall: float | None = None) -> None:
        self.goal, self.episode_steps, self.horizon, self.replan_every = goal, steps, horizon, every
        self.action_dim, self.wall = 1, wall
        self.planned_from: list[float] = []
        self.x = 0.0

    @property
    def space(self) -> Space:
        return Space.gaussian(0.0, 0.5, dim=self.horizon)

    def initial_state(self) -> float:
        return 0.0

    def evaluate(self, state: float, seqs: np.ndarray) -> np.ndarray:
        self.planned_from.append(float(state))
        x = state + np.cumsum(np.clip(seqs[..., 0], -1, 1), axis=1)
        return -np.abs(x - self.goal).sum(axis=1)

    def outcome(self, plan: Any) -> dict[str, float]:
        return {"return": float(self.evaluate(0.0, np.asarray(plan).reshape(1, -1, 1))[0]),
                "success": 1.0}

    def start(self) -> float:
        self.x = 0.0
        self.planned_from.clear()
        return self.x

    def execute(self, a: np.ndarray) -> tuple[float, bool, float]:
        self.x += float(np.clip(a[0], -1, 1))
        return -abs(self.x - self.goal), self.wall is not None and self.x > self.wall, self.x


def test_the_integrator_is_a_closed_loop_task() -> None:
    assert isinstance(Integrator(), ClosedLoopTask)


def test_mpc_replans_every_k_steps_from_the_true_state_and_counts_its_rollouts() -> None:
    task = Integrator(steps=23, every=5)
    planner = Planner("cem", horizon=8, action_dim=1, evaluate=task.evaluate, budget=40,
                      batch_size=10, sigma0=0.5, replan_every=5, seed=1)
    run = run_mpc(task, planner)
    assert len(run.rewards) == 23 and run.actions.shape == (23, 1) and not run.terminated
    assert run.n_plans == 5  # steps 0, 5, 10, 15, 20
    assert run.nfev == 5 * 40  # the budget of each replan counts its warm start's evaluation
    # the true trajectory, rebuilt from the executed actions
    xs = np.cumsum(np.clip(run.actions[:, 0], -1, 1))
    np.testing.assert_allclose(run.rewards, -np.abs(xs - 3.0))
    starts = sorted(set(task.planned_from))
    np.testing.assert_allclose(starts, sorted({0.0, *xs[[4, 9, 14, 19]]}))
    assert run.metrics()["return"] == pytest.approx(run.rewards.sum())
    assert abs(xs[-1] - 3.0) < 0.3  # it reached the goal and stayed there


def test_mpc_stops_when_the_true_system_terminates() -> None:
    task = Integrator(goal=10.0, steps=40, wall=2.5)
    planner = Planner("cem", horizon=8, action_dim=1, evaluate=task.evaluate, budget=30,
                      batch_size=10, sigma0=0.5, replan_every=5, seed=0)
    run = run_mpc(task, planner)
    assert run.terminated and run.metrics()["success"] == 0.0
    xs = np.cumsum(np.clip(run.actions[:, 0], -1, 1))
    assert xs[-1] > 2.5 and np.all(xs[:-1] <= 2.5)  # the episode ends at the first step past it
    assert len(run.rewards) < 40


def test_mpc_rejects_a_planner_that_does_not_fit_the_task() -> None:
    task = Integrator(horizon=8, every=5)
    for kw in ({"horizon": 9, "replan_every": 5}, {"horizon": 8, "replan_every": 4},
               {"horizon": 8, "replan_every": None}):
        planner = Planner("random", action_dim=1, evaluate=task.evaluate, budget=5, **kw)
        with pytest.raises(ValueError, match="planner"):
            run_mpc(task, planner)


def test_run_episode_runs_a_closed_loop_task_by_mpc() -> None:
    task = Integrator(steps=12, every=4)
    ep = run_episode(task, "cem", preset=None, budget=30, batch_size=10, seed=2)
    assert ep.planning and ep.planner_options["replan_every"] == 4
    assert ep.x.shape == (12, 1) and ep.nfev == 3 * 30
    assert ep.metrics["return"] == pytest.approx(ep.value) and ep.metrics["steps"] == 12
    xs = np.cumsum(np.clip(ep.x[:, 0], -1, 1))
    np.testing.assert_allclose(ep.trace, np.cumsum(-np.abs(xs - 3.0)))  # reward after each step
    again = run_episode(Integrator(steps=12, every=4), "cem", preset=None, budget=30,
                        batch_size=10, seed=2)
    np.testing.assert_array_equal(again.x, ep.x)  # same seed, same episode


def _random_actions_return(seed: int, steps: int) -> float:
    from lap3.envs.control_sims import make_sim

    sim = make_sim("pendulum", seed=seed)
    sim.reset(seed)
    rng = np.random.default_rng(seed)
    return sum(sim.step(rng.uniform(sim.action_low, sim.action_high))[0] for _ in range(steps))


@pytest.mark.parametrize("method", ["cem", "lap3"])
def test_mpc_on_the_pendulum_beats_random_actions(method: str) -> None:
    """Swing-up from Gymnasium's random start: uniformly random torques lose about 6 per step;
    MPC with 100 rollouts per replan swings up and balances within the 100 steps."""
    seeds, steps = (0, 1, 2), 100
    mpc = [run_episode("pendulum", method, preset="recommended", budget=100, seed=s,
                       task_options={"episode_steps": steps}) for s in seeds]
    for ep in mpc:
        assert ep.metrics["steps"] == steps and ep.planner_options["replan_every"] == 5
        assert ep.nfev == 100 * (steps // 5)
    rand = [_random_actions_return(s, steps) for s in seeds]
    assert all(ep.value > r + 200 for ep, r in zip(mpc, rand, strict=True)), (
        [ep.value for ep in mpc], rand)


def test_control_task_options_are_checked() -> None:
    from lap3 import make_task

    for kw, match in (({"replan_every": 0}, "replan_every"), ({"horizon": 4, "replan_every": 5},
                      "replan_every"), ({"episode_steps": 0}, "episode_steps"),
                      ({"sigma0": -1.0}, "sigma0")):
        with pytest.raises(ValueError, match=match):
            make_task("pendulum", **kw)
    with pytest.raises(ValueError, match="unknown task"):
        make_task("pendulumm")


def test_control_task_executes_from_the_true_state_whatever_the_planner_rolled_out() -> None:
    from lap3 import make_task
    from lap3.envs.control_sims import make_sim

    task = make_task("halfcheetah", seed=4)
    s0 = task.start()
    a = np.full(task.action_dim, 0.3)
    task.execute(a)
    elsewhere = s0.copy()
    elsewhere[1:4] += 0.2  # the planner may roll out from any state, e.g. a stale one
    task.evaluate(elsewhere, np.zeros((2, 5, task.action_dim)))
    r, term, s2 = task.execute(a)
    truth = make_sim("halfcheetah", seed=4)
    truth.reset(4)
    rewards = [truth.step(a)[0] for _ in range(2)]
    assert r == rewards[1] and not term
    np.testing.assert_array_equal(s2, truth.snapshot())


def test_control_presets_and_the_table3_experiment() -> None:
    from lap3.optimizers.presets import preset
    from lap3.runner import Job, get_experiment, run_trial

    rec = preset("recommended", "lap3", "control")
    assert rec.method["sigma_min"] == 0.0 and rec.method["persist"] is True
    assert rec.task == {"latent": "none"}  # partitions the plans
    assert preset("recommended", "cem", "control").task == {"latent": "none"}
    exp = get_experiment("table3-small")
    assert exp.kind == "plan" and exp.primary == "return" and exp.columns == [
        "pendulum", "inverted_pendulum"]
    assert {r.row for r in get_experiment("table3").reference} == {"RS", "CEM", "LaP3"}
    s = exp.setting("LaP3", "pendulum")
    assert s is not None
    out = run_trial(Job(s, 1))
    ep = run_episode("pendulum", "lap3", preset=None, budget=s.budget, seed=1,
                     options=dict(s.options), task_options=dict(s.task_kwargs))
    assert out.metrics["return"] == ep.value and out.nfev == 100 * (100 // 5)


def test_the_tables_know_each_tasks_episode_length() -> None:
    from lap3.envs.control_sims import CONTROL_TASKS, make_sim
    from lap3.runner.tables_control import CONTROL_COLUMNS, episode_steps

    assert CONTROL_COLUMNS == CONTROL_TASKS
    for t in CONTROL_TASKS:
        assert episode_steps(t, 10_000) == make_sim(t).episode_steps
