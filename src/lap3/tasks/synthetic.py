"""Synthetic test functions for minimisation (appendix D, table 4), vectorised over a batch.

All have optimum value 0: Ackley on [-5, 10]^d and Levy on [-10, 10]^d (as in LA-MCTS and the
appendix), Rastrigin on [-5.12, 5.12]^d and Rosenbrock on [-5, 10]^d. Definitions follow the
Virtual Library of Simulation Experiments (Surjanovic & Bingham).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike

from lap3.space import FloatArray, Space

_Fn = Callable[[FloatArray], FloatArray]


def ackley(X: FloatArray, a: float = 20.0, b: float = 0.2, c: float = 2.0 * np.pi) -> FloatArray:
    """Ackley function of each row of X (n, d); minimum 0 at the origin."""
    r = np.sqrt(np.mean(X**2, axis=1))
    s = np.mean(np.cos(c * X), axis=1)
    return np.asarray(-a * np.exp(-b * r) - np.exp(s) + a + np.e, dtype=float)


def levy(X: FloatArray) -> FloatArray:
    """Levy function of each row of X (n, d); minimum 0 at (1, ..., 1).

    With w_i = 1 + (x_i - 1) / 4: sin^2(pi w_1) + sum_{i<d} (w_i - 1)^2 (1 + 10 sin^2(pi w_i + 1))
    + (w_d - 1)^2 (1 + sin^2(2 pi w_d)).
    """
    w = 1.0 + (X - 1.0) / 4.0
    head = np.sin(np.pi * w[:, 0]) ** 2
    wm = w[:, :-1]
    mid = np.sum((wm - 1.0) ** 2 * (1.0 + 10.0 * np.sin(np.pi * wm + 1.0) ** 2), axis=1)
    wd = w[:, -1]
    tail = (wd - 1.0) ** 2 * (1.0 + np.sin(2.0 * np.pi * wd) ** 2)
    return np.asarray(head + mid + tail, dtype=float)


def rastrigin(X: FloatArray) -> FloatArray:
    """Rastrigin function of each row of X (n, d); minimum 0 at the origin."""
    return np.asarray(10.0 * X.shape[1] + np.sum(X**2 - 10.0 * np.cos(2.0 * np.pi * X), axis=1),
                      dtype=float)


def rosenbrock(X: FloatArray) -> FloatArray:
    """Rosenbrock function of each row of X (n, d >= 2); minimum 0 at (1, ..., 1)."""
    x, y = X[:, :-1], X[:, 1:]
    return np.asarray(np.sum(100.0 * (y - x**2) ** 2 + (x - 1.0) ** 2, axis=1), dtype=float)


@dataclass(frozen=True)
class _Spec:
    fn: _Fn
    lower: float
    upper: float
    x_opt: float  # every coordinate of the minimiser
    min_dim: int


_TASKS: dict[str, _Spec] = {
    "ackley": _Spec(ackley, -5.0, 10.0, 0.0, 1),
    "levy": _Spec(levy, -10.0, 10.0, 1.0, 1),
    "rastrigin": _Spec(rastrigin, -5.12, 5.12, 0.0, 1),
    "rosenbrock": _Spec(rosenbrock, -5.0, 10.0, 1.0, 2),
}


def available_tasks() -> list[str]:
    """Names of the synthetic functions."""
    return sorted(_TASKS)


def _spec(name: str) -> _Spec:
    if name not in _TASKS:
        raise ValueError(f"name: unknown synthetic task {name!r}; choose from "
                         f"{', '.join(available_tasks())}")
    return _TASKS[name]


@dataclass(frozen=True)
class SyntheticTask:
    """A synthetic function to minimise on the box [lower, upper]^dim.

    Attributes:
        name: One of :func:`available_tasks`.
        dim: Number of dimensions d.
        lower: Lower bound of every coordinate.
        upper: Upper bound of every coordinate.
        optimum: The minimum value (0 for all built-in functions), for regret f - f*.
    """

    family: ClassVar[str] = "synthetic"

    name: str
    dim: int
    lower: float
    upper: float
    optimum: float = 0.0

    def __post_init__(self) -> None:
        spec = _spec(self.name)
        if isinstance(self.dim, bool) or not isinstance(self.dim, int | np.integer):
            raise ValueError(f"dim: expected an integer, got {self.dim!r}")
        if self.dim < spec.min_dim:
            raise ValueError(f"dim: {self.name} needs dim >= {spec.min_dim}, got {self.dim}")
        if not float(self.lower) < float(self.upper):
            raise ValueError(f"bounds: expected lower < upper, got {self.lower} and {self.upper}")

    @classmethod
    def named(cls, name: str, dim: int, seed: int | None = None) -> SyntheticTask:
        """The synthetic task ``name`` (see :func:`available_tasks`) in ``dim`` dimensions on
        its standard box (``seed`` is ignored: the function is fixed).

        Raises:
            ValueError: for an unknown name or a dimension the function does not support.
        """
        if not isinstance(name, str):
            raise ValueError(f"name: expected a string, got {name!r}")
        spec = _spec(name.lower())
        return cls(name.lower(), dim, spec.lower, spec.upper)

    @property
    def vectorized(self) -> bool:
        """The function takes a batch."""
        return True

    def __call__(self, X: ArrayLike) -> FloatArray:
        """Values of a batch X of shape (n, dim) as shape (n,); a point (dim,) gives a 0-d array."""
        try:
            arr = np.asarray(X, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"X: could not read the points as numbers: {exc}") from exc
        single = arr.ndim == 1
        if single:
            arr = arr[None, :]
        if arr.ndim != 2 or arr.shape[1] != self.dim:
            raise ValueError(f"X: expected shape (n, {self.dim}) or ({self.dim},), "
                             f"got {np.shape(X)}")
        out = _spec(self.name).fn(arr)
        return out.reshape(()) if single else out

    @property
    def space(self) -> Space:
        """The search box as a :class:`~lap3.space.Space`."""
        return Space.box(self.lower, self.upper, dim=self.dim)

    @property
    def optimum_x(self) -> FloatArray:
        """A minimiser, shape (dim,)."""
        return np.full(self.dim, _spec(self.name).x_opt)

    def regret(self, values: ArrayLike) -> FloatArray:
        """f - f* for values of this task."""
        return np.asarray(values, dtype=float) - self.optimum

