"""MiniGrid planning tasks as objectives over action logits (docs/tasks.md §8; appendix tables 13, 17, 19).

:class:`MiniGridObjective` turns a task and an environment seed into a batched objective over
flattened logits x in R^(H*6): each step's action is the argmax of its 6 logits
(:func:`lap3.envs.minigrid_tasks.logits_to_actions`), and every candidate is rolled out from a
snapshot of the episode's start (:func:`lap3.envs.minigrid_tasks.rollout_logits`). The features
returned with the returns (LaP3 partitions on them, ``latent="features"``; see
:attr:`MiniGridObjective.partition_latent`):

* ``"cnn"`` (default): the random 3-D CNN with average pooling over the full-grid symbolic frames
  every 10 steps (docs/tasks.md §8; :class:`lap3.latents.grid_cnn.GridCNN`, weights seeded by the
  episode seed);
* ``"frames"``: those frames themselves, flattened (zero after an early end);
* ``"state"``: four progress numbers per frame, the agent's cell, keys picked up and doors opened
  (:func:`lap3.latents.grid_state.grid_state_features`; a lap3 option, not in the paper);
* ``"progress"``: keys taken and doors opened alone, at the end and at most
  (:func:`lap3.latents.grid_state.grid_progress_features`; a lap3 option);
* ``"none"``: no features (partition on x: the "-nolatent" ablation of table 17).

The search space is unbounded with prior N(0, 1): the authors' sigma_init = 1 off MiniWorld.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from lap3.space import FloatArray, as_sequences
from lap3.tasks.base import GaussianPlan

SIGMA_INIT = 1.0
"""Prior standard deviation of every logit (the authors' sigma_init off MiniWorld)."""
LATENTS = ("cnn", "frames", "state", "progress", "none")

ABLATIONS: dict[str, dict[str, Any]] = {
    "mean": {"node_value": "mean"},  # table 13
    "nolatent": {"latent": "x"},  # table 17 (with the objective's latent="none")
    # table 19: CMA-ES in a RealNVP flow's latent; 10 Adam steps per rebuild (400 over a trial,
    # warm-started) keep the refits at ~0.3 s in 1080-1920 dimensions
    "phih": {"sampling_latent": "realnvp", "flow_steps": 10},
}
"""LaP3's MiniGrid ablations (appendix tables 13, 17, 19), as option overrides."""


@dataclass(eq=False)
class MiniGridObjective(GaussianPlan):
    """A MiniGrid episode as a batched objective over logits and as a planning task.

    Attributes:
        task: One of :data:`lap3.envs.minigrid_tasks.TASKS`.
        seed: Environment seed (trial i uses seed i).
        latent: ``"cnn"``, ``"frames"``, ``"state"``, ``"progress"`` or ``"none"`` (see the module).
        horizon: The episode length H; x has H * 6 coordinates.
    """

    family: ClassVar[str] = "minigrid"

    task: str
    seed: int = 0
    latent: str = "cnn"
    sigma0: float = SIGMA_INIT
    action_dim: int = field(init=False, default=6)
    vectorized: bool = field(init=False, default=True)
    optimum: float | None = field(init=False, default=None)
    _env: Any = field(init=False, repr=False, default=None)
    _cnn: Any = field(init=False, repr=False, default=None)

    def __post_init__(self) -> None:
        from lap3.envs import minigrid_tasks as mt

        if self.task not in mt.TASKS:
            raise ValueError(f"task: unknown MiniGrid task {self.task!r}; choose from {', '.join(mt.TASKS)}")
        if self.latent not in LATENTS:
            raise ValueError(f"latent: expected one of {', '.join(LATENTS)}, got {self.latent!r}")
        self._env = mt.make_env(self.task)
        if self.latent == "cnn":
            from lap3.latents.grid_cnn import GridCNN

            self._cnn = GridCNN(seed=self.seed)

    @property
    def horizon(self) -> int:
        """Episode length H."""
        from lap3.envs import minigrid_tasks as mt

        return int(mt.TASKS[self.task].max_steps)

    def initial_state(self) -> None:
        """Rollouts always start from the episode's start (a snapshot taken after the reset)."""
        return None

    def rollout(self, X: Any) -> Any:
        """The :class:`~lap3.envs.minigrid_tasks.RolloutResult` of candidates X."""
        from lap3.envs.minigrid_tasks import rollout_logits

        logits = as_sequences(X, self.horizon, self.action_dim)
        return rollout_logits(self.task, self.seed, logits, env=self._env)

    @property
    def partition_latent(self) -> str:
        """The LaP3 ``latent`` option for this objective: ``"features"``, or ``"x"`` without."""
        return "x" if self.latent == "none" else "features"

    @property
    def n_features(self) -> int:
        """Length of a sample's feature vector (0 for ``latent="none"``)."""
        from lap3.envs.minigrid_tasks import FRAME_EVERY

        e = self._env.unwrapped
        n_frames = self.horizon // FRAME_EVERY
        if self.latent == "none":
            return 0
        if self.latent == "frames":
            return n_frames * e.width * e.height * 3
        from lap3.latents.grid_state import N_PER_FRAME, N_PROGRESS

        if self.latent == "state":
            return n_frames * N_PER_FRAME
        if self.latent == "progress":
            return N_PROGRESS
        return int(self._cnn.n_features(n_frames, e.width, e.height))

    def features(self, ro: Any) -> FloatArray | None:
        """Features (B, k) of a rollout result, or None for ``latent="none"``."""
        if self.latent == "none":
            return None
        if self.latent == "frames":
            return ro.frames.reshape(len(ro.frames), -1).astype(float)
        if self.latent == "state":
            from lap3.latents.grid_state import grid_state_features

            return grid_state_features(ro.frames, ro.start_frame)
        if self.latent == "progress":
            from lap3.latents.grid_state import grid_progress_features

            return grid_progress_features(ro.frames, ro.start_frame)
        return np.asarray(self._cnn.encode(ro.frames, ro.start_frame), dtype=float)

    def evaluate(self, state: Any, action_seqs: Any) -> tuple[FloatArray, FloatArray | None]:
        """Returns (B,) and the features (B, k) (None for ``latent="none"``)."""
        ro = self.rollout(action_seqs)
        return np.asarray(ro.returns, dtype=float), self.features(ro)

    def __call__(self, X: Any) -> tuple[FloatArray, FloatArray | None]:
        """Returns (and features) of candidates X (B, H*6)."""
        return self.evaluate(None, X)

    def outcome(self, plan: Any) -> dict[str, float]:
        """Execute one plan: ``{"success": 0/1, "return": ..., "end_t": steps taken}``."""
        ro = self.rollout(as_sequences(plan, self.horizon, self.action_dim)[:1])
        return {"success": float(bool(ro.success[0])), "return": float(ro.returns[0]),
                "end_t": float(ro.lengths[0])}


    def path(self, plan: Any) -> np.ndarray:
        """Agent cells (T+1, 2) of one executed plan, from the start to the episode's end."""
        from lap3.envs.minigrid_tasks import logits_to_actions

        e = self._env.unwrapped
        e.reset(seed=self.seed)
        cells = [tuple(int(v) for v in e.agent_pos)]
        for a in logits_to_actions(as_sequences(plan, self.horizon, self.action_dim)[0]).tolist():
            _, _, term, trunc, _ = e.step(a)
            cells.append(tuple(int(v) for v in e.agent_pos))
            if term or trunc:
                break
        return np.asarray(cells, dtype=int)

    def plot(self, plan: Any, path: str | Path, title: str = "") -> Path:
        """Draw the episode's start (``minigrid``'s own rendering) with the plan's path as a PNG.

        Raises:
            ImportError: without matplotlib (the ``plots`` extra).
        """
        from lap3.pictures import new_figure, save_figure

        cells = self.path(plan)
        e = self._env.unwrapped
        e.reset(seed=self.seed)
        tile = 32
        img = e.get_frame(highlight=False, tile_size=tile)
        fig = new_figure((6, 6 * img.shape[0] / img.shape[1]))
        ax = fig.add_subplot()
        ax.imshow(img)
        xy = (cells + 0.5) * tile
        jitter = np.linspace(-0.15, 0.15, len(xy))[:, None] * tile  # overlapping visits stay visible
        ax.plot(xy[:, 0] + jitter[:, 0], xy[:, 1] + jitter[:, 0], "-", color="#00c0ff", lw=2, alpha=0.8)
        ax.plot(*xy[0], "o", color="white", ms=8)
        ax.plot(*xy[-1], "*", color="yellow", ms=14)
        ax.set_axis_off()
        ax.set_title(title or f"{self.task} seed {self.seed}")
        return save_figure(fig, path)


def minigrid_task_names() -> list[str]:
    """The MiniGrid tasks, when ``minigrid`` is installed (else ImportError)."""
    import minigrid  # noqa: F401

    from lap3.envs.minigrid_tasks import TASKS

    return list(TASKS)

