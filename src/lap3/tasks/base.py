"""The task protocol: what every task family gives the optimisers, the planner and the runner.

Two kinds of task share one protocol:

* an **objective** task (the synthetic functions, appendix D) is minimised: ``task(X)`` returns
  the values of a batch ``X`` (n, D) in its :attr:`Task.space`, and ``optimum`` (if known) makes
  regret reportable;
* a **planning** task (navigation, appendix H.1; MiniGrid; a policy's weights, appendix F.4) is
  an episode planned open-loop: ``evaluate(state, action_seqs (B, H, A))`` returns the rollouts'
  returns (maximised) and optionally per-rollout features for the partition latent, and
  ``outcome(plan)`` executes one plan and reports its metrics (at least ``success`` and
  ``return``).

A task family is one module with its task class(es) plus one line in
:mod:`lap3.tasks.registry`; :func:`lap3.tasks.make_task` builds any task by name and
:func:`lap3.planning.episode.run_episode` runs any task with any method.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

from lap3.space import Space


@runtime_checkable
class Task(Protocol):
    """An objective task, minimised: ``task(X (n, D)) -> values (n,)`` or ``(values, features)``."""

    @property
    def space(self) -> Space:
        """The search space (a box, or a Gaussian prior for unbounded tasks)."""

    @property
    def optimum(self) -> float | None:
        """The minimum value (for regret), or None when unknown."""

    def __call__(self, X: Any) -> Any:
        """Values of a batch ``X`` (n, D)."""


@runtime_checkable
class PlanningTask(Protocol):
    """A planning episode (returns are maximised), e.g. :class:`lap3.tasks.nav.NavObjective`.

    ``space`` is the prior over the flattened plan (H * A coordinates). Optionally, a
    ``partition_latent`` attribute names the LaP3 ``latent`` option that partitions on the
    task's features (``"features"``, ``"x"`` when it returns none, or a latent map name such as
    ``"nav-cnn-authors:MazeS3:0"``); without it, ``latent="features"`` is used as given.
    """

    horizon: int
    action_dim: int

    @property
    def space(self) -> Space:
        """Prior N(0, sigma0^2 I) over the H * A plan coordinates."""

    def initial_state(self) -> Any:
        """The episode's start state."""

    def evaluate(self, state: Any, action_seqs: Any) -> Any:
        """Batched rollouts (B, H, A) from ``state``: returns (B,), or (returns, features)."""

    def outcome(self, plan: Any) -> dict[str, float]:
        """Execute one plan (H, A) from the start: at least ``success`` (0/1) and ``return``."""


@runtime_checkable
class DrawsPath(Protocol):
    """A planning task that can draw an executed plan as a PNG picture."""

    def plot(self, plan: Any, path: str | Path, title: str = "") -> Path:
        """Draw ``plan``'s executed path into ``path``; returns the path written."""


class GaussianPlan:
    """``dim`` and ``space`` of a planning task whose plans are ``horizon * action_dim``
    coordinates under an N(0, sigma0^2 I) prior (a mixin: the class provides ``sigma0`` and
    ``horizon`` and ``action_dim``, as fields or properties)."""

    sigma0: float
    if TYPE_CHECKING:
        @property
        def horizon(self) -> int: ...

        @property
        def action_dim(self) -> int: ...

    @property
    def dim(self) -> int:
        """Coordinates of a plan: horizon * action_dim."""
        return self.horizon * self.action_dim

    @property
    def space(self) -> Space:
        """Unbounded, prior N(0, sigma0^2 I)."""
        return Space.gaussian(0.0, self.sigma0, dim=self.dim)
