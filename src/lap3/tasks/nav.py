"""Navigation planning tasks as objectives (SPEC 2.1; appendix H.1) and the paper's presets.

:func:`nav_objective` turns a task name and an environment seed into a batched objective over
flattened action sequences x in R^(H*2): ``objective(X (B, H*2)) -> (returns (B,), features)``.
Each candidate is rolled out from the episode's initial state by the vectorised simulator
(:mod:`lap3.envs.nav.sim`); the features feeding LaP3's partition latent are

* ``"cnn"``: top-down frames every 20 steps (:func:`lap3.envs.nav.render.rollout_frames`)
  through the paper's untrained random CNN, seeded by the environment seed
  (:class:`lap3.latents.nav_cnn.CNNFeaturizer`, 960 values; encoded once per rollout, SPEC 5);
* ``"cnn-authors"``: the poses the same frames are drawn from
  (:func:`lap3.envs.nav.render.pose_features`), for the authors' latent CNN(|frames - batch
  mean|), which re-renders and re-encodes every sample at each rebuild (the paper's exact
  latent, for the ablation; see :attr:`NavObjective.partition_latent`);
* ``"positions"``: the agent's positions at the same frames (a cheap, rendering-free latent);
* ``"none"``: no features (partition on x).

The simulator, renderer and CNN are imported on first use, so this module (and the runner that
registers its task family) imports without them.

The search space is unbounded with prior N(0, 8^2 I): the authors' sigma_init = 8 for MiniWorld
(SPEC 1, step 1). The presets below give each method's options for these tasks.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from lap3.space import FloatArray, Space, as_sequences

NAV_TASKS = ("MazeS3", "FourRooms", "SelectObj")
SIGMA_INIT = 8.0
"""Prior standard deviation of every action coordinate (authors: sigma_init 8 on MiniWorld)."""
FRAME_EVERY = 20
"""Steps between frames for the latent (SPEC 2.1)."""
LATENTS = ("cnn", "cnn-authors", "positions", "none")

PAPER_CP = {"MazeS3": 2.0, "FourRooms": 2.0, "SelectObj": 4.0}
"""The authors' Cp per task (appendix F.5: 2, and 4 for SelectObj)."""

PAPER_LAP3: dict[str, Any] = dict(
    n_init=50, leaf_size=20, repartition_every=50, repartition_growth=0.0, cp=2.0, ucb="sqrt",
    normalize=False, node_value="max", latent="features", sigma_min=1.0, persist=False)
"""LaP3 as the authors ran it on MiniWorld (cp: use :func:`paper_lap3` for SelectObj's 4)."""

RECOMMENDED_LAP3: dict[str, Any] = {**PAPER_LAP3, "persist": False, "normalize": True, "cp": 0.5}
"""lap3's setting for these tasks: the authors' fresh warm-started CMA-ES draw per selection, values
normalised by their observed range so one Cp serves every task (Cp 0.5, from a 4-seed check).
Persistent CMA-ES runs (``persist=True``) were measured worse here: in 432-500 dimensions with
2000 rollouts a run's step size hardly shrinks, while the warm start from a leaf's best samples
refines around them (16 seeds, CNN latent: FourRooms 0 % with persist vs 62.5 % without)."""

ACTION_CORR = 0.9
"""Correlation of consecutive actions in the search coordinates of the ``"recommended"`` planning
preset (:class:`lap3.planning.action_noise.AR1Actions`, a Planner option). With white-noise coordinates
(the paper's) a random plan is a random walk that rarely leaves the start's neighbourhood; with
rho = 0.9 every method measured (LaP3, CEM, CMA-ES; 8 seeds each) solved all three tasks."""

BASELINE_SIGMAS = (1.0, 2.0, 4.0, 8.0)
"""The sigma grid of appendix G for CEM and CMA-ES."""


def paper_lap3(task: str) -> dict[str, Any]:
    """:data:`PAPER_LAP3` with the authors' Cp for ``task``."""
    return {**PAPER_LAP3, "cp": PAPER_CP[_check_task(task)]}


def lamcts_preset(task: str) -> dict[str, Any]:
    """LaMCTS "tuned similarly to" LaP3 (appendix G): the authors' tree settings and Cp, on top
    of LaMCTS's own mean UCB, partition on x and region-restricted CMA-ES."""
    return dict(n_init=50, leaf_size=20, cp=PAPER_CP[_check_task(task)], ucb="sqrt",
                normalize=False, sigma_min=1.0)


def method_preset(method: str, task: str, preset: str = "paper") -> dict[str, Any]:
    """Options of ``method`` on a navigation task.

    Args:
        method: ``"lap3"``, ``"lamcts"``, ``"cem"``, ``"cmaes"``, ``"random"`` or any other
            registered name (which gets no options).
        task: One of :data:`NAV_TASKS`.
        preset: For LaP3: ``"paper"`` (:func:`paper_lap3`) or ``"recommended"``
            (:data:`RECOMMENDED_LAP3`).

    Raises:
        ValueError: for an unknown task or preset.
    """
    _check_task(task)
    if preset not in ("paper", "recommended"):
        raise ValueError(f"preset: expected 'paper' or 'recommended', got {preset!r}")
    if method == "lap3":
        return dict(RECOMMENDED_LAP3) if preset == "recommended" else paper_lap3(task)
    if method == "lamcts":
        return lamcts_preset(task)
    if method in ("cem", "cmaes", "icem", "mppi"):
        return {"sigma": SIGMA_INIT}
    return {}


def planner_options(preset: str = "paper") -> dict[str, Any]:
    """Options of the :class:`~lap3.planning.planner.Planner` itself for a preset (any method).

    ``"paper"``: none (the actions are searched directly); ``"recommended"``: search
    AR(1)-correlated coordinates, ``action_corr`` = :data:`ACTION_CORR`.
    """
    if preset not in ("paper", "recommended"):
        raise ValueError(f"preset: expected 'paper' or 'recommended', got {preset!r}")
    return {"action_corr": ACTION_CORR} if preset == "recommended" else {}


def _check_task(task: str) -> str:
    if task not in NAV_TASKS:
        raise ValueError(f"task: unknown navigation task {task!r}; choose from {', '.join(NAV_TASKS)}")
    return task


@dataclass(eq=False)
class NavObjective:
    """A navigation episode as a batched objective and as a planning task.

    Use :func:`nav_objective` to build one. Calling it maximises nothing by itself: values are
    returns (higher is better), for :func:`lap3.maximize` or :class:`lap3.planning.planner.Planner`.

    Attributes:
        task: Task name.
        seed: Environment seed (trial i uses seed i).
        latent: ``"cnn"``, ``"positions"`` or ``"none"``.
        layout: The episode's :class:`~lap3.envs.nav.layouts.NavLayout`.
        sim: Its :class:`~lap3.envs.nav.sim.NavSim`.
        horizon: Episode length H (the plan's number of steps).
        action_dim: 2.
        space: Unbounded, prior N(0, sigma0^2 I) over the H*2 action coordinates.
    """

    task: str
    seed: int
    latent: str = "cnn"
    sigma0: float = SIGMA_INIT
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
        from lap3.envs.nav.layouts import make_layout
        from lap3.envs.nav.sim import NavSim

        self.layout = make_layout(self.task, self.seed)
        self.sim = NavSim(self.layout)
        if self.latent == "cnn":
            from lap3.latents.nav_cnn import CNNFeaturizer

            self.featurizer = CNNFeaturizer.from_layout(self.layout, seed=self.seed)

    @property
    def horizon(self) -> int:
        """Episode length H."""
        return int(self.layout.horizon)

    @property
    def dim(self) -> int:
        """Size of x: H * 2."""
        return self.horizon * self.action_dim

    @property
    def space(self) -> Space:
        """The search space (unbounded, Gaussian prior)."""
        return Space.gaussian(0.0, self.sigma0, dim=self.dim)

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

        ``"features"`` for the cached CNN and the positions; for ``"cnn-authors"`` the latent map
        ``"nav-cnn-authors:TASK:SEED"`` that re-renders this episode's frames; ``"x"`` without
        features.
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


def nav_objective(task: str, seed: int, latent: str = "cnn",
                  sigma0: float = SIGMA_INIT) -> tuple[NavObjective, dict[str, Any]]:
    """A navigation task's objective for environment ``seed``.

    Args:
        task: ``"MazeS3"`` (H 216), ``"FourRooms"`` (250) or ``"SelectObj"`` (200).
        seed: Environment seed.
        latent: Features returned with the returns: ``"cnn"``, ``"positions"`` or ``"none"``.
        sigma0: Prior standard deviation of the space.

    Returns:
        ``(objective, space_info)``: ``objective(X (B, H*2)) -> (returns (B,), features)``, and
        a dict with ``space``, ``dim``, ``horizon``, ``action_dim``, ``sigma0`` and ``layout``.

    Raises:
        ValueError: for an unknown task or latent.
        ImportError: when the navigation simulator (or, for ``"cnn"``, the renderer) is missing.
    """
    obj = NavObjective(task, seed, latent, sigma0)
    info = {"space": obj.space, "dim": obj.dim, "horizon": obj.horizon,
            "action_dim": obj.action_dim, "sigma0": obj.sigma0, "layout": obj.layout}
    return obj, info


# -- the runner's task family (see lap3.runner.experiments.register_task_family) --------------
def nav_task_names() -> list[str]:
    """The navigation tasks, when the simulator is importable (else ImportError)."""
    import lap3.envs.nav.sim  # noqa: F401

    return list(NAV_TASKS)


def make_nav_task(name: str, seed: int = 0, latent: str = "cnn") -> NavObjective:
    """Task factory for the runner: the episode of environment ``seed``."""
    return NavObjective(name, seed, latent)
