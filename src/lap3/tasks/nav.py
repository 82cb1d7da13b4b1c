"""Navigation planning tasks as objectives (appendix H.1; docs/tasks.md) and the paper's presets.

:class:`NavObjective` turns a task name and an environment seed into a batched objective over
flattened action sequences x in R^(H*2): ``objective(X (B, H*2)) -> (returns (B,), features)``.
Each candidate is rolled out from the episode's initial state by the vectorised simulator
(:mod:`lap3.envs.nav.sim`); the features feeding LaP3's partition latent are

* ``"cnn"``: top-down frames every 20 steps (:func:`lap3.envs.nav.render.rollout_frames`)
  through the paper's untrained random CNN, seeded by the environment seed
  (:class:`lap3.latents.nav_cnn.CNNFeaturizer`, 960 values; encoded once per rollout, docs/pitfalls.md §6);
* ``"cnn-authors"``: the poses the same frames are drawn from
  (:func:`lap3.envs.nav.render.pose_features`), for the authors' latent CNN(|frames - batch
  mean|), which re-renders and re-encodes every sample at each rebuild (the paper's exact
  latent, for the ablation; see :attr:`NavObjective.partition_latent`);
* ``"positions"``: the agent's positions at the same frames (a cheap, rendering-free latent);
* ``"end"``: where each rollout ends, (x, z): novelty search's behaviour descriptor (Lehman &
  Stanley); measured worse than the CNN on navigation (README, "Measured: navigation against
  tuned iCEM and MPPI");
* ``"none"``: no features (partition on x).

The simulator, renderer and CNN are imported on first use, so this module (and the runner that
registers its task family) imports without them.

The search space is unbounded with prior N(0, 8^2 I): the authors' sigma_init = 8 for MiniWorld.
The methods' settings for these tasks are the presets of :mod:`lap3.optimizers.presets`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from lap3.envs.nav import layouts  # plain NumPy geometry: no simulator, renderer or CNN
from lap3.space import FloatArray, as_sequences
from lap3.tasks.base import GaussianPlan

NAV_TASKS = layouts.TASKS
"""The paper's navigation tasks (the columns of its tables)."""
ALL_NAV_TASKS = layouts.ALL_TASKS
"""With MiniWorld's larger mazes MazeS4 and MazeS5 (issue 16; docs/tasks.md §2)."""
SIGMA_INIT = 8.0
"""Prior standard deviation of every action coordinate (authors: sigma_init 8 on MiniWorld)."""
FRAME_EVERY = 20
"""Steps between frames for the latent (docs/tasks.md §6)."""
LATENTS = ("cnn", "cnn-authors", "positions", "end", "none")

SUCCESS_RULES = ("paper", "strict")
"""``"paper"``: the goal counts when the centre distance is below r_box + r_agent + 1.1 step
(appendix H.1, as MiniWorld), even through a wall; ``"strict"``: only with no wall between the
agent's and the goal's centres."""


def _check_task(task: str) -> str:
    if task not in ALL_NAV_TASKS:
        raise ValueError(f"task: unknown navigation task {task!r}; choose from {', '.join(ALL_NAV_TASKS)}")
    return task


@dataclass(eq=False)
class NavObjective(GaussianPlan):
    """A navigation episode as a batched objective and as a planning task.

    Use :func:`nav_objective` to build one. Calling it maximises nothing by itself: values are
    returns (higher is better), for :func:`lap3.maximize` or :class:`lap3.planning.planner.Planner`.

    Attributes:
        task: Task name.
        seed: Environment seed (trial i uses seed i).
        latent: ``"cnn"``, ``"cnn-authors"``, ``"positions"``, ``"end"`` or ``"none"``.
        sigma0: Prior standard deviation of every action coordinate.
        success: The success rule, ``"paper"`` or ``"strict"`` (see :data:`SUCCESS_RULES`); the
            strict rule also decides when a rollout ends and is rewarded.
        layout: The episode's :class:`~lap3.envs.nav.layouts.NavLayout`.
        sim: Its :class:`~lap3.envs.nav.sim.NavSim`.
        horizon: Episode length H (the plan's number of steps).
        action_dim: 2.
        space: Unbounded, prior N(0, sigma0^2 I) over the H*2 action coordinates.
    """

    family: ClassVar[str] = "nav"

    task: str
    seed: int = 0
    latent: str = "cnn"
    sigma0: float = SIGMA_INIT
    success: str = "paper"
    layout: Any = field(init=False)
    sim: Any = field(init=False)
    featurizer: Any = field(init=False, default=None)
    action_dim: int = field(init=False, default=2)
    vectorized: bool = field(init=False, default=True)
    optimum: float | None = field(init=False, default=None)

    def __post_init__(self) -> None:
        _check_task(self.task)
        if self.latent not in LATENTS:
            raise ValueError(f"latent: expected one of {', '.join(LATENTS)}, got {self.latent!r}")
        if self.success not in SUCCESS_RULES:
            raise ValueError(f"success: expected one of {', '.join(SUCCESS_RULES)}, got {self.success!r}")
        from lap3.envs.nav.layouts import make_layout
        from lap3.envs.nav.sim import NavSim

        self.layout = make_layout(self.task, self.seed)
        self.sim = NavSim(self.layout, strict=self.success == "strict")
        if self.latent == "cnn":
            from lap3.latents.nav_cnn import CNNFeaturizer

            self.featurizer = CNNFeaturizer.from_layout(self.layout, seed=self.seed)

    @property
    def horizon(self) -> int:
        """Episode length H."""
        return int(self.layout.horizon)

    def initial_state(self) -> Any:
        """The episode's state at t = 0."""
        return self.sim.initial_state()

    def actions(self, X: Any) -> FloatArray:
        """Candidates (B, H*2), (H*2,), (B, H, 2) or (H, 2) as action sequences (B, H, 2)."""
        return as_sequences(X, self.horizon, self.action_dim)

    def rollout(self, X: Any, state: Any = None) -> Any:
        """The simulator's :class:`~lap3.envs.nav.sim.Rollout` of candidates ``X``."""
        st = self.initial_state() if state is None else state
        return self.sim.rollout(st, self.actions(X), record_every=FRAME_EVERY)

    @property
    def partition_latent(self) -> str:
        """The LaP3 ``latent`` option that partitions on this objective's features.

        ``"features"`` for the cached CNN, the positions and the end points; for
        ``"cnn-authors"`` the latent map ``"nav-cnn-authors:TASK:SEED"`` that re-renders this
        episode's frames; ``"x"`` without features.
        """
        if self.latent == "cnn-authors":
            return f"nav-cnn-authors:{self.task}:{self.seed}"
        return "x" if self.latent == "none" else "features"

    def features(self, ro: Any) -> FloatArray | None:
        """Latent features of a rollout, (B, k), or None for ``latent="none"``."""
        if self.latent == "none":
            return None
        if self.latent == "cnn-authors":
            from lap3.envs.nav.render import pose_features

            return np.asarray(pose_features(ro.positions, ro.headings, ro.alive, every=FRAME_EVERY), float)
        if self.latent == "positions":
            from lap3.latents.nav_cnn import positions_features

            return np.asarray(positions_features(ro.positions, ro.alive, every=FRAME_EVERY), float)
        if self.latent == "end":  # where each rollout ends: novelty search's behaviour
            return np.asarray(ro.positions, dtype=float)[:, -1, :].copy()
        feats = self.featurizer.encode_rollouts(ro.positions, ro.headings, ro.alive, every=FRAME_EVERY)
        return np.asarray(feats, dtype=float)

    def evaluate(self, state: Any, action_seqs: Any) -> tuple[FloatArray, FloatArray | None]:
        """Batched rollout from ``state``: (returns (B,), features (B, k) or None)."""
        ro = self.rollout(action_seqs, state)
        return np.asarray(ro.returns, dtype=float), self.features(ro)

    def __call__(self, X: Any) -> tuple[FloatArray, FloatArray | None]:
        """Returns (and features) of candidates X, (B, H*2), rolled out from the start."""
        return self.evaluate(self.initial_state(), X)

    def outcome(self, plan: Any) -> dict[str, float]:
        """Execute one plan open-loop: ``{"success": 0/1, "return": ..., "end_t": ...}``."""
        ro = self.rollout(self.actions(plan)[:1])
        return {"success": float(bool(ro.success[0])), "return": float(ro.returns[0]),
                "end_t": float(ro.end_t[0])}

    def path(self, plan: Any) -> FloatArray:
        """Agent positions of one executed plan, up to the episode's end, (T+1, 2)."""
        ro = self.rollout(self.actions(plan)[:1])
        return np.asarray(ro.positions[0][ro.alive[0]], dtype=float)

    def plot(self, plan: Any, path: str | Path, title: str = "") -> Path:
        """Draw the executed plan over the layout as a PNG (needs matplotlib)."""
        from lap3.envs.nav.render import plot_path

        return plot_path(self.layout, self.path(plan), path, title=title or None)


# -- the task family (see lap3.tasks.registry) -------------------------------------------------
def nav_task_names() -> list[str]:
    """The navigation tasks, when the simulator is importable (else ImportError)."""
    import lap3.envs.nav.sim  # noqa: F401

    return list(ALL_NAV_TASKS)

