"""PETS on the navigation tasks (appendix E, table 6; docs/tasks.md §12).

:class:`PETSNavTask` (task names ``pets-MazeS3``, ``pets-FourRooms``, ``pets-SelectObj``) is a
:class:`~lap3.planning.mpc.LearningTask` over a sweep of environment seeds, as the paper's table
6: for environment seed j = 0, 1, ..., ``episodes - 1`` in turn the planner plans the whole
episode open-loop in a learned model (``budget`` model rollouts), the true simulator executes
the plan once (the only use of the oracle), and the executed trajectory joins the training data;
the model is refitted before the next seed. No data exists before the first seed, so its plan
comes from the untrained model. The metric is the fraction of seeds solved (``success``).

The model (:class:`lap3.models.DynamicsModel`, 5 members) learns the agent's position change
from its position and the squashed move ``tanh(a)`` (the simulator's own squashing, docs/tasks.md
§1); walls are learned from the collisions seen. A candidate is scored by TS-inf trajectory
sampling with the task's known reward rule applied to each particle's predicted path (reaching
the goal: 1 - 0.2 t / T; else minus the final distance; SelectObj: the far-box rule), averaged
over particles. LaP3 partitions on the particles' mean predicted positions every 20 steps.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from lap3.space import FloatArray
from lap3.tasks.base import GaussianPlan
from lap3.tasks.nav import FRAME_EVERY, NAV_TASKS, SIGMA_INIT
from lap3.tasks.pets import LearnedModel, _child_seed, check_sizes

PREFIX = "pets-"


@dataclass(eq=False)
class PETSNavTask(LearnedModel, GaussianPlan):
    """A PETS sweep over navigation seeds (see the module docstring).

    Attributes:
        task: ``pets-`` and one of :data:`lap3.tasks.nav.NAV_TASKS`.
        seed: Seed of the trial: the model's weights and fits (the plans follow the planner's).
        episodes: Environment seeds planned in turn, ``first_env_seed`` onwards.
        first_env_seed: The first environment seed.
        particles, hidden, layers, epochs, fit_batch: The ensemble and its fits (see
            :class:`lap3.tasks.pets.PETSTask`).
        success: The success rule, ``"paper"`` or ``"strict"`` (:data:`lap3.tasks.nav.SUCCESS_RULES`),
            in the true simulator and in the model's scoring alike.
    """

    family: ClassVar[str] = "pets-nav"

    task: str
    seed: int = 0
    episodes: int = 32
    first_env_seed: int = 0
    particles: int = 5
    hidden: int = 64
    layers: int = 3
    epochs: int = 30
    fit_batch: int = 32
    sigma0: float = SIGMA_INIT
    success: str = "paper"
    action_dim: int = field(init=False, default=2)
    partition_latent: str = field(init=False, default="features")
    default_budget: int = field(init=False, default=2000)
    default_batch: int = field(init=False, default=20)
    fits: list[dict[str, Any]] = field(init=False, repr=False, default_factory=list)
    _nav: Any = field(init=False, repr=False, default=None)
    _model: Any = field(init=False, repr=False, default=None)
    _data: list[tuple[Any, ...]] = field(
        init=False, repr=False, default_factory=list)
    _state: Any = field(init=False, repr=False, default=None)
    _n_started: int = field(init=False, repr=False, default=0)
    _n_calls: int = field(init=False, repr=False, default=0)

    def __post_init__(self) -> None:
        name = self.task[len(PREFIX):] if self.task.startswith(PREFIX) else ""
        if name not in NAV_TASKS:
            raise ValueError(f"task: expected {PREFIX}<task> with a task of {', '.join(NAV_TASKS)}, "
                             f"got {self.task!r}")
        check_sizes(self, ("episodes", "particles", "hidden", "layers", "epochs", "fit_batch"))
        from lap3.models import DynamicsModel
        from lap3.tasks.nav import NavObjective

        self.nav_task = name
        self._nav = NavObjective(name, seed=self.first_env_seed, latent="none", success=self.success)
        self._model = DynamicsModel(2, 2, hidden=self.hidden, layers=self.layers,
                                    learn_reward=False, seed=_child_seed(self.seed, 1))

    @property
    def horizon(self) -> int:
        """The episode length T (the whole episode is one plan)."""
        return int(self._nav.horizon)

    @property
    def replan_every(self) -> int:
        """T: plans are executed open-loop to the end."""
        return self.horizon

    @property
    def episode_steps(self) -> int:
        """T."""
        return self.horizon

    # -- the true system --------------------------------------------------------------------
    def start(self) -> FloatArray:
        """Switch the true simulator to the next environment seed; the agent's position."""
        from lap3.tasks.nav import NavObjective

        env_seed = self.first_env_seed + self._n_started
        self._n_started += 1
        if env_seed != self._nav.seed:
            self._nav = NavObjective(self.nav_task, seed=env_seed, latent="none",
                                     success=self.success)
        self._state = self._nav.initial_state()
        return np.array(self._state.pos, dtype=float)

    def execute(self, action: FloatArray) -> tuple[float, bool, FloatArray]:
        """One true step, recorded as training data: (reward, terminated, position)."""
        if self._state is None:
            raise RuntimeError("execute: call start() first")
        a = np.asarray(action, dtype=float)
        before = np.array(self._state.pos, dtype=float)
        self._state, r, term, trunc, _ = self._nav.sim.step(self._state, a)
        after = np.array(self._state.pos, dtype=float)
        self._data.append((before, np.tanh(a), after))
        return float(r), bool(term or trunc), after

    def initial_state(self) -> FloatArray:
        """The first environment seed's start position (the true system is switched to it)."""
        return self.start()

    # -- the model --------------------------------------------------------------------------
    def learn(self) -> dict[str, Any]:
        """Refit the ensemble on every executed transition (nothing before the first seed)."""
        if len(self._data) < 10:
            return {"transitions": len(self._data), "fitted": False}
        return self._refit()

    def _returns(self, paths: FloatArray) -> FloatArray:
        """The task's reward rule on predicted paths (N, T, 2): returns (N,)."""
        sim, lay = self._nav.sim, self._nav.layout
        N, T, _ = paths.shape
        if not lay.early_end:
            return np.asarray(sim.final_reward(paths[:, -1]), dtype=float)
        d = np.linalg.norm(paths - lay.goals[0], axis=2)  # (N, T) after each step
        reached = d < float(lay.success_radius)
        if self.success == "strict" and reached.any():
            from lap3.envs.nav.layouts import wall_between

            reached[reached] = ~wall_between(paths[reached], lay.goals[0], lay.walls)
        first = np.where(reached.any(axis=1), reached.argmax(axis=1), -1)
        return np.where(first >= 0, 1.0 - 0.2 * (first + 1) / T, -d[:, -1])

    def evaluate(self, state: Any, action_seqs: Any) -> tuple[FloatArray, FloatArray]:
        """Expected returns (B,) of plans (B, T, 2) from position ``state`` in the model, and the
        particles' mean predicted positions every 20 steps (B, k) as features."""
        seqs = np.asarray(action_seqs, dtype=float)
        B, T, _ = seqs.shape
        self._n_calls += 1
        _, states = self._model.propagate(
            np.asarray(state, dtype=float), np.tanh(seqs), self.particles,
            reward_fn=lambda o, a, n: np.zeros(len(o)), return_states=True,
            seed=_child_seed(self.seed, 5, self._n_calls))
        P = states.shape[1]
        returns = self._returns(states.reshape(B * P, T, 2)).reshape(B, P).mean(axis=1)
        frames = states.mean(axis=1)[:, FRAME_EVERY - 1 :: FRAME_EVERY]
        return returns, frames.reshape(B, -1)

    def outcome(self, plan: Any) -> dict[str, float]:
        """Execute one plan in the current environment seed (the true simulator)."""
        return self._nav.outcome(plan)

    def summarize(self, runs: list[Any]) -> dict[str, float]:
        """Metrics of the sweep: ``success`` (fraction of seeds solved, by each episode's last
        reward: positive means solved), ``return`` (mean over seeds), ``last_success``."""
        solved = [float(len(r.rewards) > 0 and r.rewards[-1] > 0) for r in runs]
        return {"success": float(np.mean(solved)),
                "return": float(np.mean([r.episode_return for r in runs])),
                "last_success": solved[-1], "seeds": float(len(runs))}


def pets_nav_task_names() -> list[str]:
    """``pets-<navigation task>`` (ImportError without torch)."""
    import torch  # noqa: F401

    return [PREFIX + t for t in NAV_TASKS]
