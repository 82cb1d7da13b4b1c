"""MiniGrid planning tasks as objectives over action logits (SPEC 2.2; appendix tables 13, 17, 19).

:class:`MiniGridObjective` turns a task and an environment seed into a batched objective over
flattened logits x in R^(H*6): each step's action is the argmax of its 6 logits
(:func:`lap3.envs.minigrid_tasks.logits_to_actions`), and every candidate is rolled out from a
snapshot of the episode's start (:func:`lap3.envs.minigrid_tasks.rollout_logits`). The features
returned with the returns are the full-grid symbolic frames every 10 steps, flattened (zero after
an early end): LaP3 partitions on them (``latent="features"``). The random 3-D CNN over these
frames (SPEC 2.2) is still to come.

The search space is unbounded with prior N(0, 1): the authors' sigma_init = 1 off MiniWorld.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from lap3.space import FloatArray, Space, as_sequences

SIGMA_INIT = 1.0
LATENTS = ("frames", "none")


@dataclass(eq=False)
class MiniGridObjective:
    """A MiniGrid episode as a batched objective over logits and as a planning task.

    Attributes:
        task: One of :data:`lap3.envs.minigrid_tasks.TASKS`.
        seed: Environment seed (trial i uses seed i).
        latent: ``"frames"`` (return the frames as features) or ``"none"``.
        horizon: The episode length H; x has H * 6 coordinates.
    """

    task: str
    seed: int = 0
    latent: str = "frames"
    sigma0: float = SIGMA_INIT
    action_dim: int = field(init=False, default=6)
    vectorized: bool = field(init=False, default=True)
    optimum: float | None = field(init=False, default=None)
    _env: Any = field(init=False, repr=False, default=None)

    def __post_init__(self) -> None:
        from lap3.envs import minigrid_tasks as mt

        if self.task not in mt.TASKS:
            raise ValueError(f"task: unknown MiniGrid task {self.task!r}; choose from {', '.join(mt.TASKS)}")
        if self.latent not in LATENTS:
            raise ValueError(f"latent: expected one of {', '.join(LATENTS)}, got {self.latent!r}")
        self._env = mt.make_env(self.task)

    @property
    def horizon(self) -> int:
        """Episode length H."""
        from lap3.envs import minigrid_tasks as mt

        return int(mt.TASKS[self.task].max_steps)

    @property
    def dim(self) -> int:
        """Size of x: H * 6."""
        return self.horizon * self.action_dim

    @property
    def space(self) -> Space:
        """Unbounded, prior N(0, sigma0^2 I)."""
        return Space.gaussian(0.0, self.sigma0, dim=self.dim)

    def initial_state(self) -> None:
        """Rollouts always start from the episode's start (a snapshot taken after the reset)."""
        return None

    def rollout(self, X: Any) -> Any:
        """The :class:`~lap3.envs.minigrid_tasks.RolloutResult` of candidates X."""
        from lap3.envs.minigrid_tasks import rollout_logits

        logits = as_sequences(X, self.horizon, self.action_dim)
        return rollout_logits(self.task, self.seed, logits, env=self._env)

    def evaluate(self, state: Any, action_seqs: Any) -> tuple[FloatArray, FloatArray | None]:
        """Returns (B,) and, for ``latent="frames"``, the flattened frames (B, k)."""
        ro = self.rollout(action_seqs)
        feats = None if self.latent == "none" else ro.frames.reshape(len(ro.frames), -1).astype(float)
        return np.asarray(ro.returns, dtype=float), feats

    def __call__(self, X: Any) -> tuple[FloatArray, FloatArray | None]:
        """Returns (and features) of candidates X (B, H*6)."""
        return self.evaluate(None, X)

    def outcome(self, plan: Any) -> dict[str, float]:
        """Execute one plan: ``{"success": 0/1, "return": ...}``."""
        ro = self.rollout(as_sequences(plan, self.horizon, self.action_dim)[:1])
        return {"success": float(bool(ro.success[0])), "return": float(ro.returns[0])}


def minigrid_task_names() -> list[str]:
    """The MiniGrid tasks, when ``minigrid`` is installed (else ImportError)."""
    import minigrid  # noqa: F401

    from lap3.envs.minigrid_tasks import TASKS

    return list(TASKS)


def make_minigrid_task(name: str, seed: int = 0, latent: str = "frames") -> MiniGridObjective:
    """Task factory for the runner: the episode of environment ``seed``."""
    return MiniGridObjective(name, seed, latent)
