"""Continuous-control tasks planned by model-predictive control (appendix C, table 3; docs/tasks.md §12).

:class:`ControlTask` is one episode of a Gymnasium MuJoCo v5 task (swimmer, hopper, halfcheetah,
walker2d, ant, reacher, pusher, inverted pendulum), Gymnasium's Pendulum-v1 or lap3's continuous
acrobot (:mod:`lap3.envs.control_sims`), planned closed-loop: plan ``horizon`` steps, execute
``replan_every`` (the paper's 5), replan from the new state warm-started from the shifted plan,
for ``episode_steps`` steps or until the task terminates (hopper, walker2d, ant and the inverted
pendulum fall). The planner's model is the simulator itself (the oracle setting); the planning
budget is the number of rollouts per replanning step. The metric is the episode's return.

Plans are ``horizon * action_dim`` coordinates under an N(0, sigma0^2 I) prior, sigma0 a quarter
of the action range (PETS's initial CEM spread); the simulator clips actions to their bounds.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from lap3.space import FloatArray, as_sequences
from lap3.tasks.base import GaussianPlan

CONTROL_HORIZON = 30
"""Planning horizon H (PETS's, for most of its tasks; the paper does not give its own)."""
REPLAN_EVERY = 5
"""Executed steps between replans (appendix C, table 3)."""
CONTROL_BUDGET = 500
"""Default rollouts per replanning step."""
LATENTS = ("states", "none")
CONTROL_BATCH = 50
"""Default candidates per ask (CEM's population)."""


@dataclass(eq=False)
class ControlTask(GaussianPlan):
    """One MPC episode of a control task; a :class:`~lap3.planning.mpc.ClosedLoopTask`.

    Attributes:
        task: One of :data:`lap3.envs.control_sims.CONTROL_TASKS`.
        seed: Seed of the environment's reset (trial i uses seed i).
        horizon: Planning horizon H.
        replan_every: Steps executed between replans.
        episode_steps: Episode length; None: the task's own (Gymnasium's ``max_episode_steps``).
        sigma0: Prior standard deviation of each action; None: a quarter of the action range.
        threads: Threads of the batched MuJoCo rollout.
        latent: ``"states"``: rollouts return the simulator's positions and velocities every 10
            steps and at the end as features, LaP3's partition latent; ``"none"``: no features
            (LaP3 partitions the plans themselves).
    """

    family: ClassVar[str] = "control"

    task: str
    seed: int = 0
    horizon: int = CONTROL_HORIZON
    replan_every: int = REPLAN_EVERY
    episode_steps: int | None = None  # set in __post_init__
    sigma0: float | None = None  # type: ignore[assignment]
    threads: int = 1
    latent: str = "states"
    default_budget: int = field(init=False, default=CONTROL_BUDGET)
    default_batch: int = field(init=False, default=CONTROL_BATCH)
    _sim: Any = field(init=False, repr=False, default=None)
    _state: Any = field(init=False, repr=False, default=None)

    def __post_init__(self) -> None:
        from lap3.envs.control_sims import make_sim

        for name in ("horizon", "replan_every", "threads"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 1:
                raise ValueError(f"{name}: expected a positive integer, got {v!r}")
        if self.replan_every > self.horizon:
            raise ValueError(f"replan_every: expected at most the horizon {self.horizon}, "
                             f"got {self.replan_every}")
        if self.latent not in LATENTS:
            raise ValueError(f"latent: expected one of {', '.join(LATENTS)}, got {self.latent!r}")
        self._sim = make_sim(self.task, seed=self.seed, threads=self.threads)
        if self.episode_steps is None:
            self.episode_steps = int(self._sim.episode_steps)
        elif (isinstance(self.episode_steps, bool) or not isinstance(self.episode_steps, int | np.integer)
              or self.episode_steps < 1):
            raise ValueError(f"episode_steps: expected a positive integer, got {self.episode_steps!r}")
        if self.sigma0 is None:
            span = np.asarray(self._sim.action_high, float) - np.asarray(self._sim.action_low, float)
            self.sigma0 = float(np.mean(span) / 4.0)
        elif not (np.isfinite(self.sigma0) and self.sigma0 > 0):
            raise ValueError(f"sigma0: expected a positive number, got {self.sigma0!r}")

    @property
    def action_dim(self) -> int:
        """Size of one action."""
        return int(self._sim.action_dim)

    @property
    def partition_latent(self) -> str:
        """The LaP3 ``latent`` option: ``"features"``, or ``"x"`` without features."""
        return "x" if self.latent == "none" else "features"

    @property
    def sim(self) -> Any:
        """The simulator (snapshot/restore, step, batched rollout)."""
        return self._sim

    def initial_state(self) -> FloatArray:
        """The snapshot of the episode's start (the environment reset with ``seed``)."""
        self._sim.reset(self.seed)
        return np.asarray(self._sim.snapshot())

    def evaluate(self, state: Any, action_seqs: Any) -> Any:
        """Returns (B,) of action sequences (B, H, A) from ``state``, in the simulator, and with
        ``latent="states"`` their features (B, k)."""
        seqs = np.asarray(action_seqs, dtype=float)
        if self.latent == "none":
            return np.asarray(self._sim.rollout(state, seqs), dtype=float)
        returns, feats = self._sim.rollout(state, seqs, features=True)
        return np.asarray(returns, dtype=float), np.asarray(feats, dtype=float)

    def start(self) -> FloatArray:
        """Reset the true system to the episode's start; its snapshot."""
        self._state = self.initial_state()
        return np.array(self._state)

    def execute(self, action: FloatArray) -> tuple[float, bool, FloatArray]:
        """One step of the true system from the current state: (reward, terminated, state)."""
        if self._state is None:
            raise RuntimeError("execute: call start() first")
        self._sim.restore(self._state)
        r, term = self._sim.step(np.asarray(action, dtype=float))
        self._state = np.asarray(self._sim.snapshot())
        return float(r), bool(term), np.array(self._state)

    def outcome(self, plan: Any) -> dict[str, float]:
        """Execute one plan (H, A) open-loop from the start: ``return``, ``success`` (1 unless
        it terminated) and ``steps``."""
        seq = as_sequences(plan, self.horizon, self.action_dim)[0]
        self.start()
        total, steps, term = 0.0, 0, False
        for a in seq:
            r, term, _ = self.execute(a)
            total += r
            steps += 1
            if term:
                break
        return {"return": total, "success": float(not term), "steps": float(steps)}


    def describe(self, actions: Any) -> str:
        """What ``lap3 plan`` prints about an executed episode (actions (T, A))."""
        return (f"episode     {len(actions)} of {self.episode_steps} steps by MPC in the simulator "
                f"(plan {self.horizon} steps, execute {self.replan_every}, replan; success: the "
                "episode ran to its end)")


def control_task_names() -> list[str]:
    """The control tasks (ImportError without the ``mujoco`` extra)."""
    import mujoco  # noqa: F401

    from lap3.envs.control_sims import CONTROL_TASKS

    return list(CONTROL_TASKS)
