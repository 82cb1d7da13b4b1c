"""Search spaces: a bounded box or an unbounded space with a Gaussian prior.

Every optimiser works on a :class:`Space`. A box space samples its initial points uniformly
(Latin hypercube) and keeps candidates inside the box; an unbounded space draws its initial
points from N(x0, sigma0^2 I), as the authors do for the planning tasks (appendix G; docs/algorithm.md §2).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class Space:
    """A D-dimensional search space.

    Attributes:
        lower: Lower bounds, shape (D,), or None for an unbounded space.
        upper: Upper bounds, shape (D,), or None for an unbounded space.
        x0: Centre of the Gaussian prior, shape (D,). For a box it defaults to the centre.
        sigma0: Prior standard deviation (scalar). For a box it defaults to 0.25 of the
            mean width, which is also the initial step size of CMA-style samplers.
    """

    lower: FloatArray | None
    upper: FloatArray | None
    x0: FloatArray
    sigma0: float

    @property
    def dim(self) -> int:
        """Number of dimensions D."""
        return int(self.x0.shape[0])

    @property
    def bounded(self) -> bool:
        """Whether the space is a finite box."""
        return self.lower is not None

    @property
    def width(self) -> FloatArray:
        """Box widths (upper - lower); for an unbounded space 4 * sigma0 per coordinate."""
        if self.lower is None or self.upper is None:
            return np.full(self.dim, 4.0 * self.sigma0)
        return self.upper - self.lower

    @classmethod
    def box(cls, lower: ArrayLike, upper: ArrayLike, dim: int | None = None) -> Space:
        """A box [lower, upper]; scalars are broadcast to ``dim`` coordinates."""
        lo = np.asarray(lower, dtype=float)
        hi = np.asarray(upper, dtype=float)
        if dim is not None:
            lo = np.broadcast_to(lo, (dim,)).astype(float)
            hi = np.broadcast_to(hi, (dim,)).astype(float)
        if lo.ndim != 1 or hi.shape != lo.shape or lo.size == 0:
            raise ValueError(
                f"bounds: expected lower and upper of equal shape (D,), got {lo.shape} and "
                f"{hi.shape}; pass dim= with scalar bounds"
            )
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
            raise ValueError("bounds: lower and upper must be finite (use x0/sigma0 instead)")
        if np.any(lo >= hi):
            bad = int(np.argmax(lo >= hi))
            raise ValueError(
                f"bounds: lower must be < upper in every coordinate; coordinate {bad} has "
                f"lower={lo[bad]} >= upper={hi[bad]}"
            )
        return cls(lo.copy(), hi.copy(), (lo + hi) / 2.0, float(0.25 * np.mean(hi - lo)))

    @classmethod
    def gaussian(cls, x0: ArrayLike, sigma0: float = 1.0, dim: int | None = None) -> Space:
        """An unbounded space with prior N(x0, sigma0^2 I)."""
        c = np.asarray(x0, dtype=float)
        if dim is not None:
            c = np.broadcast_to(c, (dim,)).astype(float)
        if c.ndim != 1 or c.size == 0:
            raise ValueError(f"x0: expected shape (D,), got {c.shape}; pass dim= with scalar x0")
        if not np.all(np.isfinite(c)):
            raise ValueError("x0: must be finite")
        s = float(sigma0)
        if not (np.isfinite(s) and s > 0):
            raise ValueError(f"sigma0: must be a finite positive number, got {sigma0!r}")
        return cls(None, None, c.copy(), s)

    def sample_init(self, rng: np.random.Generator, n: int) -> FloatArray:
        """Initial design: Latin hypercube in a box, Gaussian prior otherwise."""
        if self.lower is None or self.upper is None:
            return self.x0 + self.sigma0 * rng.standard_normal((n, self.dim))
        # Latin hypercube: one point per stratum and coordinate.
        u = (rng.permuted(np.tile(np.arange(n), (self.dim, 1)), axis=1).T + rng.random(
            (n, self.dim))) / n
        return self.lower + u * (self.upper - self.lower)

    def sample_uniform(self, rng: np.random.Generator, n: int) -> FloatArray:
        """Independent uniform samples (box) or prior samples (unbounded)."""
        if self.lower is None or self.upper is None:
            return self.x0 + self.sigma0 * rng.standard_normal((n, self.dim))
        return self.lower + rng.random((n, self.dim)) * (self.upper - self.lower)

    def clip(self, X: FloatArray) -> FloatArray:
        """Project points into the box (identity for an unbounded space)."""
        if self.lower is None or self.upper is None:
            return X
        return np.clip(X, self.lower, self.upper)

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe description (used in checkpoints and run records)."""
        return {
            "lower": None if self.lower is None else self.lower.tolist(),
            "upper": None if self.upper is None else self.upper.tolist(),
            "x0": self.x0.tolist(),
            "sigma0": self.sigma0,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Space:
        """Inverse of :meth:`to_dict`."""
        if d["lower"] is None:
            return cls.gaussian(d["x0"], d["sigma0"])
        sp = cls.box(d["lower"], d["upper"])
        return cls(sp.lower, sp.upper, np.asarray(d["x0"], float), float(d["sigma0"]))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Space):
            return NotImplemented
        return self.to_dict() == other.to_dict()

    __hash__ = None  # type: ignore[assignment]


def as_space(
    bounds: Any = None,
    *,
    dim: int | None = None,
    x0: ArrayLike | None = None,
    sigma0: float | None = None,
) -> Space:
    """Build a :class:`Space` from the usual ways users write bounds.

    Accepted: a :class:`Space`; ``scipy.optimize.Bounds``; a (D, 2) array or sequence of
    (low, high) pairs; a (low, high) pair of scalars with ``dim``; or ``None`` with ``x0`` (and
    optional ``sigma0``, default 1) for an unbounded space with a Gaussian prior.

    Raises:
        ValueError: naming the argument, when the bounds are malformed.
    """
    if isinstance(bounds, Space):
        return bounds
    if bounds is None:
        if x0 is None:
            raise ValueError("bounds: give bounds=(low, high) with dim=, or x0= for an unbounded space")
        return Space.gaussian(x0, 1.0 if sigma0 is None else sigma0, dim=dim)
    if hasattr(bounds, "lb") and hasattr(bounds, "ub"):  # scipy.optimize.Bounds
        sp = Space.box(bounds.lb, bounds.ub, dim=dim)
    else:
        try:
            arr = np.asarray(bounds, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"bounds: could not read {bounds!r} as numbers") from exc
        if arr.ndim == 1 and arr.shape[0] == 2:
            if dim is None:
                raise ValueError("bounds: a single (low, high) pair needs dim=")
            sp = Space.box(arr[0], arr[1], dim=dim)
        elif arr.ndim == 2 and arr.shape[1] == 2:
            if dim is not None and dim != arr.shape[0]:
                raise ValueError(f"bounds: {arr.shape[0]} pairs given but dim={dim}")
            sp = Space.box(arr[:, 0], arr[:, 1])
        else:
            raise ValueError(
                f"bounds: expected (low, high), a (D, 2) array or scipy Bounds, got shape {arr.shape}"
            )
    if x0 is not None or sigma0 is not None:
        c = sp.x0 if x0 is None else np.broadcast_to(np.asarray(x0, float), (sp.dim,)).copy()
        s = sp.sigma0 if sigma0 is None else float(sigma0)
        if not (np.isfinite(s) and s > 0):
            raise ValueError(f"sigma0: must be a finite positive number, got {sigma0!r}")
        sp = Space(sp.lower, sp.upper, c, s)
    return sp


def as_sequences(X: ArrayLike, horizon: int, action_dim: int, name: str = "X") -> FloatArray:
    """Plans as a batch of action sequences (B, H, A).

    Accepts flattened plans (B, H*A) or (H*A,) and sequences (B, H, A) or (H, A); anything else
    raises a ValueError naming ``name`` and the expected shapes.
    """
    a = np.asarray(X, dtype=float)
    dim = horizon * action_dim
    flat = a.ndim in (1, 2) and a.shape[-1] == dim
    if flat or (a.ndim in (2, 3) and a.shape[-2:] == (horizon, action_dim)):
        return a.reshape(-1, horizon, action_dim)
    raise ValueError(f"{name}: expected shape (B, {dim}) or (B, {horizon}, {action_dim}), got {a.shape}")


def check_points(X: ArrayLike, dim: int, name: str = "X") -> FloatArray:
    """Validate a batch of points: shape (n, D) (a single (D,) point is promoted), finite."""
    arr = np.asarray(X, dtype=float)
    if arr.ndim == 1 and arr.shape[0] == dim:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != dim:
        raise ValueError(f"{name}: expected shape (n, {dim}), got {np.shape(X)}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: contains NaN or inf coordinates")
    return arr


Bounds = Space | Sequence[Any] | None
