"""PETS: plan in a learned probabilistic ensemble, act in the true system (appendix C, table 3;
Chua et al., 2018; docs/tasks.md §12).

:class:`PETSTask` (task names ``pets-<control task>``, e.g. ``pets-halfcheetah``) is a
:class:`~lap3.planning.mpc.LearningTask`. A trial first runs ``seed_episodes`` episodes of
uniformly random actions in the true simulator, then ``episodes`` MPC episodes; before each,
the ensemble (:class:`lap3.models.DynamicsModel`, 5 members, learned rewards) is refitted on every
transition so far, warm-started from its last weights. The planner plans from the true
system's observation inside the model, scoring a candidate by TS-inf trajectory sampling with
``particles`` particles; the task's termination rule (hopper, walker2d, ant, the inverted
pendulum) is applied to the predicted observations. Any registered method plans: PETS-RS,
PETS-CEM, PETS-LaP3 and PETS-iCEM are ``random``, ``cem``, ``lap3`` and ``icem``.

The trial's metric ``return`` is the last episode's return; ``first_return`` and
``mean_return`` are over the MPC episodes; the trace holds every episode's return.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from lap3.space import FloatArray, as_sequences
from lap3.tasks.base import GaussianPlan
from lap3.tasks.control import CONTROL_HORIZON, REPLAN_EVERY

PREFIX = "pets-"
TERMINATING = ("hopper", "walker2d", "ant", "inverted_pendulum")
"""Control tasks whose episodes end when the system falls."""


def _child_seed(*key: int) -> int:
    return int(np.random.SeedSequence(list(key)).generate_state(1, dtype=np.uint32)[0])


def check_sizes(task: Any, names: tuple[str, ...]) -> None:
    """ValueError unless each named attribute of ``task`` is a positive integer, and its
    ``particles`` a multiple of the 5 ensemble members."""
    for k in names:
        v = getattr(task, k)
        if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 1:
            raise ValueError(f"{k}: expected a positive integer, got {v!r}")
    if task.particles % 5:
        raise ValueError(f"particles: expected a multiple of the 5 ensemble members, got "
                         f"{task.particles}")


class LearnedModel:
    """What the PETS tasks share (a mixin): the ensemble ``_model``, the executed transitions
    ``_data`` (tuples of arrays, the model's ``fit`` arguments in order), the fit histories
    ``fits``, the trial's ``seed``, the ``epochs`` per refit and their minibatch size."""

    _model: Any
    _data: list[tuple[Any, ...]]
    fits: list[dict[str, Any]]
    seed: int
    epochs: int
    fit_batch: int

    @property
    def model(self) -> Any:
        """The :class:`lap3.models.DynamicsModel`."""
        return self._model

    @property
    def n_transitions(self) -> int:
        """Transitions collected so far."""
        return len(self._data)

    def _refit(self) -> dict[str, Any]:
        """Fit the model (warm) on all the data; the history, also kept in ``fits``."""
        columns = (np.asarray(c, dtype=float) for c in zip(*self._data, strict=True))
        hist: dict[str, Any] = self._model.fit(*columns, epochs=self.epochs, patience=5,
                                               batch_size=self.fit_batch,
                                               seed=_child_seed(self.seed, 4, len(self.fits)))
        hist["transitions"] = len(self._data)
        self.fits.append(hist)
        return hist


@dataclass(eq=False)
class PETSTask(LearnedModel, GaussianPlan):
    """A PETS trial on a control task (see the module docstring).

    Attributes:
        task: ``pets-`` and one of :data:`lap3.envs.control_sims.CONTROL_TASKS`.
        seed: Seed of the trial: the resets, the random seed episodes and the model.
        episodes: MPC episodes after the seed episodes.
        seed_episodes: Episodes of random actions collected before the first fit.
        episode_steps: Steps per episode; None: the task's own.
        horizon, replan_every: As :class:`lap3.tasks.control.ControlTask`.
        particles: TS-inf particles per candidate (a multiple of 5).
        hidden, layers: Width and depth of each member (PETS: 200 and 4).
        epochs: Training epochs per refit (early stopping after 5 without improvement).
        fit_batch: Minibatch size of the fits (PETS's 32).
        sigma0: Prior standard deviation of each action; None: a quarter of the action range.
    """

    family: ClassVar[str] = "pets"

    task: str
    seed: int = 0
    episodes: int = 5
    seed_episodes: int = 1
    episode_steps: int | None = None  # set in __post_init__
    horizon: int = CONTROL_HORIZON
    replan_every: int = REPLAN_EVERY
    particles: int = 20
    hidden: int = 200
    layers: int = 4
    epochs: int = 50
    fit_batch: int = 32
    sigma0: float | None = None  # type: ignore[assignment]
    partition_latent: str = field(init=False, default="x")
    default_budget: int = field(init=False, default=200)
    default_batch: int = field(init=False, default=50)
    _sim: Any = field(init=False, repr=False, default=None)
    _model: Any = field(init=False, repr=False, default=None)
    _data: list[tuple[FloatArray, FloatArray, FloatArray, float]] = field(
        init=False, repr=False, default_factory=list)
    _obs: Any = field(init=False, repr=False, default=None)
    _n_started: int = field(init=False, repr=False, default=0)
    _n_plans: int = field(init=False, repr=False, default=0)
    fits: list[dict[str, Any]] = field(init=False, repr=False, default_factory=list)

    def __post_init__(self) -> None:
        from lap3.envs.control_sims import CONTROL_TASKS, make_sim

        name = self.task[len(PREFIX):] if self.task.startswith(PREFIX) else ""
        if name not in CONTROL_TASKS:
            raise ValueError(f"task: expected {PREFIX}<task> with a task of "
                             f"{', '.join(CONTROL_TASKS)}, got {self.task!r}")
        check_sizes(self, ("episodes", "horizon", "replan_every", "particles", "hidden", "layers",
                           "epochs", "fit_batch"))
        if isinstance(self.seed_episodes, bool) or not isinstance(self.seed_episodes, int) \
                or self.seed_episodes < 0:
            raise ValueError(f"seed_episodes: expected an integer >= 0, got {self.seed_episodes!r}")
        if self.replan_every > self.horizon:
            raise ValueError(f"replan_every: expected at most the horizon {self.horizon}, "
                             f"got {self.replan_every}")
        self.control = name
        self._sim = make_sim(name, seed=self.seed)
        if self.episode_steps is None:
            self.episode_steps = int(self._sim.episode_steps)
        elif isinstance(self.episode_steps, bool) or not isinstance(self.episode_steps, int) \
                or self.episode_steps < 1:
            raise ValueError(f"episode_steps: expected a positive integer, got {self.episode_steps!r}")
        if self.sigma0 is None:
            self.sigma0 = float(np.mean(self._sim.action_high - self._sim.action_low) / 4.0)
        elif not (np.isfinite(self.sigma0) and self.sigma0 > 0):
            raise ValueError(f"sigma0: expected a positive number, got {self.sigma0!r}")
        from lap3.models import DynamicsModel

        self._model = DynamicsModel(int(self._sim.obs_dim), int(self._sim.action_dim),
                                    hidden=self.hidden, layers=self.layers,
                                    seed=_child_seed(self.seed, 1))

    @property
    def action_dim(self) -> int:
        """Size of one action."""
        return int(self._sim.action_dim)

    # -- the true system --------------------------------------------------------------------
    def _clip(self, a: Any) -> FloatArray:
        return np.clip(np.asarray(a, dtype=float), self._sim.action_low, self._sim.action_high)

    def start(self) -> FloatArray:
        """Reset the true system (a new reset seed per episode); its observation."""
        self._sim.reset(_child_seed(self.seed, 2, self._n_started))
        self._n_started += 1
        self._obs = np.asarray(self._sim.observation(), dtype=float).copy()
        return self._obs.copy()

    def execute(self, action: FloatArray) -> tuple[float, bool, FloatArray]:
        """One true step, recorded as training data: (reward, terminated, observation)."""
        if self._obs is None:
            raise RuntimeError("execute: call start() first")
        a = self._clip(action)
        r, term = self._sim.step(a)
        nxt = np.asarray(self._sim.observation(), dtype=float).copy()
        self._data.append((self._obs, a, nxt, float(r)))
        self._obs = nxt
        return float(r), bool(term), nxt.copy()

    def initial_state(self) -> FloatArray:
        """The first episode's start observation (the true system is reset)."""
        return self.start()

    def _random_episode(self, rng: np.random.Generator) -> None:
        self.start()
        lo, hi = self._sim.action_low, self._sim.action_high
        for _ in range(int(self.episode_steps or 0)):
            if self.execute(rng.uniform(lo, hi))[1]:
                break

    # -- the model --------------------------------------------------------------------------
    def learn(self) -> dict[str, Any]:
        """Collect the seed episodes (first call), then refit the ensemble on all the data."""
        if not self.fits:
            rng = np.random.default_rng(_child_seed(self.seed, 3))
            for _ in range(self.seed_episodes):
                self._random_episode(rng)
        if len(self._data) < 10:
            raise ValueError(f"learn: {len(self._data)} transitions are too few to fit the model; "
                             "use seed_episodes >= 1 or longer episodes")
        return self._refit()

    def evaluate(self, state: Any, action_seqs: Any) -> FloatArray:
        """Expected returns (B,) of sequences (B, H, A) from observation ``state`` in the model."""
        self._n_plans += 1
        term = self._sim.obs_termination if self.control in TERMINATING else None
        return np.asarray(self._model.propagate(
            np.asarray(state, dtype=float), self._clip(action_seqs), self.particles,
            termination=term, seed=_child_seed(self.seed, 5, self._n_plans)), dtype=float)

    def outcome(self, plan: Any) -> dict[str, float]:
        """Execute one plan (H, A) open-loop from a fresh start in the true system."""
        self.start()
        total, steps, term = 0.0, 0, False
        for a in as_sequences(plan, self.horizon, self.action_dim)[0]:
            r, term, _ = self.execute(a)
            total, steps = total + r, steps + 1
            if term:
                break
        return {"return": total, "success": float(not term), "steps": float(steps)}


    def describe(self, actions: Any) -> str:
        """What ``lap3 plan`` prints about a trial (the last episode's actions (T, A))."""
        last = self.fits[-1] if self.fits else {}
        nll = last.get("val_nll") or [last.get("val_nll_init", float("nan"))]
        return (f"episodes    {self.seed_episodes} of random actions, then {self.episodes} by MPC in "
                f"the learned model (plan {self.horizon} steps, execute {self.replan_every}, "
                f"replan; {self.particles} TS-inf particles); the last ran {len(actions)} of "
                f"{self.episode_steps} steps\nmodel       fitted on {self.n_transitions} "
                f"transitions, validation NLL {min(nll):.3g} (normalised units)")


def pets_task_names() -> list[str]:
    """``pets-<task>`` for each control task (ImportError without mujoco or torch)."""
    import mujoco  # noqa: F401
    import torch  # noqa: F401

    from lap3.envs.control_sims import CONTROL_TASKS

    return [PREFIX + t for t in CONTROL_TASKS]
