"""PETS trials (issue 15; appendix C): seed data, refits, planning in the model, acting in the truth."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lap3 import make_task, run_episode
from lap3.envs.control_sims import make_sim
from lap3.planning.mpc import LearningTask
from lap3.tasks.pets import PETSTask, _child_seed

torch.set_num_threads(1)
SMALL = dict(hidden=16, layers=2, particles=5, epochs=3)


def test_a_pets_trial_collects_seed_data_refits_and_plans_in_the_model() -> None:
    task = make_task("pets-pendulum", seed=3, episodes=2, episode_steps=20, horizon=6, **SMALL)
    assert isinstance(task, PETSTask) and isinstance(task, LearningTask)
    calls: list[tuple[np.ndarray, np.ndarray]] = []
    model_propagate = task.model.propagate

    def spy(obs: np.ndarray, seqs: np.ndarray, *a: object, **k: object) -> np.ndarray:
        calls.append((np.asarray(obs).copy(), np.asarray(seqs).copy()))
        return model_propagate(obs, seqs, *a, **k)

    task.model.propagate = spy  # type: ignore[method-assign]
    ep = run_episode(task, "cem", preset=None, budget=20, batch_size=10, seed=0)
    # one random seed episode, then two MPC episodes of 20 steps, all recorded
    assert task.n_transitions == 3 * 20
    assert len(task.fits) == 2 and task.fits[1]["transitions"] == 40
    assert ep.trace.shape == (2,) and ep.metrics["return"] == pytest.approx(ep.trace[-1])
    assert ep.metrics["first_return"] == pytest.approx(ep.trace[0])
    assert ep.nfev == 2 * 20 * (20 // 5)
    # every rollout the planner asked for went to the model, from the true system's observation
    assert sum(len(s) for _, s in calls) == ep.nfev
    assert all(o.shape == (3,) for o, _ in calls)  # Pendulum-v1's (cos, sin, thetadot)
    # the last episode replays in the true simulator to the recorded return, and its first plan
    # started from the true system's observation there
    sim = make_sim("pendulum")
    sim.reset(_child_seed(3, 2, 2))  # starts: 0 the seed episode, 1 and 2 the MPC episodes
    np.testing.assert_allclose(calls[len(calls) // 2][0], sim.observation())  # episodes alike
    replay = sum(sim.step(a)[0] for a in ep.x)
    assert ep.x.shape == (20, 1) and replay == pytest.approx(ep.value, abs=1e-9)


def test_pets_trials_repeat_per_seed() -> None:
    kw = dict(episodes=1, episode_steps=15, horizon=5, **SMALL)
    a = run_episode("pets-pendulum", "random", preset=None, budget=10, batch_size=10, seed=1,
                    task_options=kw)
    b = run_episode("pets-pendulum", "random", preset=None, budget=10, batch_size=10, seed=1,
                    task_options=kw)
    np.testing.assert_array_equal(a.x, b.x)
    assert a.value == b.value


def test_pets_task_options_are_checked() -> None:
    for kw, match in (({"particles": 7}, "particles"), ({"episodes": 0}, "episodes"),
                      ({"seed_episodes": -1}, "seed_episodes"), ({"horizon": 3}, "replan_every")):
        with pytest.raises(ValueError, match=match):
            make_task("pets-pendulum", **kw)
    with pytest.raises(ValueError, match="unknown task"):
        make_task("pets-pendulumm")
    task = make_task("pets-pendulum", seed_episodes=0, episode_steps=5)
    with pytest.raises(ValueError, match="too few to fit"):
        task.learn()


@pytest.mark.parametrize("nav", ["FourRooms", "SelectObj", "MazeS3"])
@pytest.mark.parametrize("rule", ["paper", "strict"])
def test_the_model_scores_paths_by_the_simulators_own_reward_rule(nav: str, rule: str) -> None:
    """Fed the true simulator's own paths, the model-side scoring gives the simulator's returns."""
    task = make_task(f"pets-{nav}", seed=0, success=rule, **SMALL)
    sim, T = task._nav.sim, task.horizon
    from lap3.envs.nav.sim import NavState

    rng = np.random.default_rng(1)
    lay = task._nav.layout
    # random walks from the start and from 1.5 units off the goal (so that some reach it)
    from lap3.envs.nav.layouts import AGENT_RADIUS, disc_hits, wall_between

    near = next(p for p in lay.goals[0] + 1.5 * np.array([[1, 0], [-1, 0], [0, 1], [0, -1.0]])
                if not disc_hits(p[None], lay.walls, lay.goals, lay.object_radius,
                                 radius=AGENT_RADIUS)[0]
                and not wall_between(p[None], lay.goals[0], lay.walls)[0])
    A = rng.normal(0, 2.0, (40, T, 2))
    ro = sim.rollout(task._nav.initial_state(), A)
    ro_near = sim.rollout(NavState(near), A)
    paths = np.concatenate([ro.positions[:, 1:], ro_near.positions[:, 1:]])
    np.testing.assert_allclose(task._returns(paths), np.concatenate([ro.returns, ro_near.returns]),
                               atol=1e-12)
    ro = ro_near
    if nav != "SelectObj":
        assert ro.success.any() and not ro.success.all()


def test_a_pets_navigation_sweep_moves_through_environment_seeds() -> None:
    task = make_task("pets-FourRooms", seed=0, episodes=3, **SMALL)
    ep = run_episode(task, "cem", preset=None, budget=20, batch_size=10, seed=0)
    assert ep.trace.shape == (3,) and 3 <= task.n_transitions <= 3 * task.horizon
    assert task.fits[-1]["transitions"] < task.n_transitions  # the last seed's data came after
    starts = [make_task("FourRooms", seed=j).initial_state().pos for j in range(3)]
    assert task._nav.seed == 2 and np.allclose(task._nav.initial_state().pos, starts[2])
    # one plan per seed, executed to its end (250 steps, or fewer when the goal is reached)
    assert ep.nfev == 3 * 20 and len(task.fits) == 2  # nothing to fit before the first seed
    assert ep.metrics["seeds"] == 3
    assert ep.metrics["success"] == pytest.approx(np.mean(ep.trace > 0))


def test_the_fits_use_the_tasks_minibatch_size() -> None:
    kw = dict(episode_steps=40, **SMALL)
    a, b = make_task("pets-pendulum", **kw), make_task("pets-pendulum", fit_batch=8, **kw)
    ha, hb = a.learn(), b.learn()
    assert ha["transitions"] == hb["transitions"] == 40  # the same seed episode
    assert ha["train_loss"] != hb["train_loss"]  # 2 minibatches per epoch against 5
    with pytest.raises(ValueError, match="fit_batch"):
        make_task("pets-pendulum", fit_batch=0)
