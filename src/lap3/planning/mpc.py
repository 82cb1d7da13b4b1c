"""Model-predictive control: plan H steps, execute k, replan (appendix C: k = 5).

A :class:`ClosedLoopTask` is a planning task that also runs on a *true system*: :meth:`start`
resets that system to the episode's start and :meth:`execute` applies one action to it. The
planner's model is the task's ``evaluate`` (the true simulator itself, or a learned model such
as PETS's ensemble, appendix C and E). :func:`run_mpc` runs one episode with any
:class:`~lap3.planning.planner.Planner`: the planner replans every ``replan_every`` steps from
the current state, warm-started from its previous plan shifted by the executed steps (the
shifted plan is the prior's centre and is evaluated first), with ``planner.budget`` rollouts per
replanning step. :func:`lap3.planning.episode.run_episode` calls it for such tasks.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from lap3.planning.planner import Planner
from lap3.space import FloatArray


@runtime_checkable
class ClosedLoopTask(Protocol):
    """A planning task executed closed-loop (MPC), e.g. :class:`lap3.tasks.control.ControlTask`.

    Besides the :class:`~lap3.tasks.base.PlanningTask` members (``evaluate(state, seqs)`` is the
    planner's model), it has ``replan_every`` (k), ``episode_steps`` (T) and the true system.
    """

    horizon: int
    action_dim: int
    replan_every: int
    episode_steps: int

    def start(self) -> Any:
        """Reset the true system to the episode's start; the state the planner plans from."""

    def execute(self, action: FloatArray) -> tuple[float, bool, Any]:
        """Apply one action to the true system: ``(reward, terminated, new state)``."""


@dataclass
class MPCRun:
    """One closed-loop episode.

    Attributes:
        rewards: Reward of each executed step, shape (T,) (T < episode_steps if terminated).
        actions: The executed actions, shape (T, A).
        terminated: Whether the true system terminated (fell) before ``episode_steps``.
        nfev: Model rollouts spent over all replanning steps.
        n_plans: Replanning steps.
        wall_s: Wall time of the episode.
    """

    rewards: FloatArray
    actions: FloatArray
    terminated: bool
    nfev: int
    n_plans: int
    wall_s: float

    @property
    def episode_return(self) -> float:
        """Sum of the executed rewards."""
        return float(self.rewards.sum())

    def metrics(self) -> dict[str, float]:
        """``return``, ``success`` (1 when the episode ran to its end without terminating),
        ``steps`` and ``rollouts`` (model rollouts spent)."""
        return {"return": self.episode_return, "success": float(not self.terminated),
                "steps": float(len(self.rewards)), "rollouts": float(self.nfev)}


def run_mpc(task: ClosedLoopTask, planner: Planner, progress: bool = False) -> MPCRun:
    """Run one closed-loop episode of ``task`` with ``planner`` (see the module docstring).

    The planner is reset (its seed kept) and must replan every ``task.replan_every`` steps.

    Raises:
        ValueError: when the planner's horizon, action size or replanning interval do not match
            the task's.
    """
    if (planner.horizon, planner.action_dim) != (task.horizon, task.action_dim):
        raise ValueError(f"planner: plans ({planner.horizon}, {planner.action_dim}) steps x actions, "
                         f"the task needs ({task.horizon}, {task.action_dim})")
    if planner.replan_every != task.replan_every:
        raise ValueError(f"planner: replan_every={planner.replan_every}, the task replans every "
                         f"{task.replan_every} steps")
    t0 = time.perf_counter()
    planner.reset()
    state = task.start()
    rewards: list[float] = []
    actions: list[FloatArray] = []
    nfev, terminated = 0, False
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=task.episode_steps, desc="MPC steps", leave=False)
    try:
        for _ in range(task.episode_steps):
            n_before = planner.n_plans
            a = planner.act(state)
            if planner.n_plans != n_before and planner.last_result is not None:
                nfev += int(planner.last_result.nfev)
            r, terminated, state = task.execute(a)
            rewards.append(float(r))
            actions.append(np.asarray(a, dtype=float))
            if bar is not None:
                bar.update(1)
                bar.set_postfix(ret=f"{sum(rewards):.1f}")
            if terminated:
                break
    finally:
        if bar is not None:
            bar.close()
    return MPCRun(np.asarray(rewards, dtype=float),
                  np.asarray(actions, dtype=float).reshape(-1, task.action_dim), bool(terminated),
                  nfev, planner.n_plans, time.perf_counter() - t0)


@runtime_checkable
class LearningTask(ClosedLoopTask, Protocol):
    """A closed-loop task whose planning model learns from the episodes it runs (PETS, appendix
    C and E): :meth:`learn` refits the model on every transition executed so far (and collects
    the task's seed data the first time), before each of its ``episodes`` MPC episodes."""

    episodes: int

    def learn(self) -> dict[str, Any]:
        """Refit the model on the data so far; what the fit reports (e.g. validation NLL)."""


def run_learning(task: LearningTask, planner: Planner, progress: bool = False) -> list[MPCRun]:
    """``task.episodes`` MPC episodes, the model refitted before each (:class:`LearningTask`).

    Episode e plans with seed ``SeedSequence(planner.seed, spawn_key=(e,))`` (plan seeds differ
    between episodes).
    """
    base = planner.seed
    runs = []
    for e in range(int(task.episodes)):
        task.learn()
        ss = np.random.SeedSequence(base, spawn_key=(e,))
        planner.reset(seed=int(ss.generate_state(1, dtype=np.uint32)[0]) if e else base)
        runs.append(run_mpc(task, planner, progress=progress))
    planner.reset(seed=base)
    return runs
