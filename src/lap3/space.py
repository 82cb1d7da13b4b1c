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

from lap3._checks import as_numbers, check_int, check_positive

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

    def __post_init__(self) -> None:
        # Every way of making a Space (box, gaussian, from_dict of an edited checkpoint) ends
        # here, so an invalid one never reaches an optimiser (NaN asks, pycma crashes).
        x0 = np.asarray(self.x0)
        if x0.ndim != 1 or x0.size == 0 or x0.dtype.kind not in "iuf":
            raise ValueError(f"x0: expected a float vector of shape (D,), got {x0!r}")
        if not np.all(np.isfinite(x0)):
            raise ValueError(f"x0: must be finite, got {x0.tolist()}")
        check_positive("sigma0", self.sigma0)
        if (self.lower is None) != (self.upper is None):
            raise ValueError("bounds: give both lower and upper, or neither")
        if self.lower is not None and self.upper is not None:
            lo, hi = np.asarray(self.lower), np.asarray(self.upper)
            if lo.shape != x0.shape or hi.shape != x0.shape:
                raise ValueError(f"bounds: lower {lo.shape} and upper {hi.shape} must have the "
                                 f"shape of x0 {x0.shape}")
            if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(lo < hi)):
                raise ValueError("bounds: lower and upper must be finite with lower < upper")
            with np.errstate(over="ignore"):
                if not np.all(np.isfinite(hi - lo)):
                    raise ValueError("bounds: upper - lower overflows a float (|bounds| up to "
                                     "about 1e308 on both sides); rescale the problem")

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
        lo = as_numbers(lower, "bounds: lower")
        hi = as_numbers(upper, "bounds: upper")
        if dim is not None:
            dim = check_int("dim", dim, 1)
            try:
                lo = np.broadcast_to(lo, (dim,)).astype(float)
                hi = np.broadcast_to(hi, (dim,)).astype(float)
            except ValueError as exc:
                raise ValueError(f"bounds: lower {lo.shape} and upper {hi.shape} do not fit "
                                 f"dim={dim}") from exc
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
        with np.errstate(over="ignore"):
            centre = (lo + hi) / 2.0
            if not np.all(np.isfinite(centre)):  # |bounds| near the float limit
                centre = lo / 2.0 + hi / 2.0
            width = hi - lo
        if not np.all(np.isfinite(width)):
            raise ValueError("bounds: upper - lower overflows a float (|bounds| up to about 1e308 "
                             "on both sides); rescale the problem")
        return cls(lo.copy(), hi.copy(), centre, float(0.25 * np.mean(width)))

    @classmethod
    def gaussian(cls, x0: ArrayLike, sigma0: float = 1.0, dim: int | None = None) -> Space:
        """An unbounded space with prior N(x0, sigma0^2 I)."""
        c = as_numbers(x0, "x0")
        if dim is not None:
            dim = check_int("dim", dim, 1)
            try:
                c = np.broadcast_to(c, (dim,)).astype(float)
            except ValueError as exc:
                raise ValueError(f"x0: shape {c.shape} does not fit dim={dim}") from exc
        if c.ndim != 1 or c.size == 0:
            raise ValueError(f"x0: expected shape (D,), got {c.shape}; pass dim= with scalar x0")
        if not np.all(np.isfinite(c)):
            raise ValueError("x0: must be finite")
        return cls(None, None, c.copy(), check_positive("sigma0", sigma0))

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
    def from_dict(cls, d: Any) -> Space:
        """Inverse of :meth:`to_dict`.

        Raises:
            ValueError: if ``d`` is not a valid space (missing or extra keys, non-finite
                x0, sigma0 not finite and > 0, bad bounds); checkpoints are untrusted input.
        """
        keys = {"lower", "upper", "x0", "sigma0"}
        if not isinstance(d, dict) or set(d) != keys:
            got = sorted(d) if isinstance(d, dict) else type(d).__name__
            raise ValueError(f"space: expected a dict with keys {sorted(keys)}, got {got}")
        try:
            if d["lower"] is None:
                return cls.gaussian(d["x0"], d["sigma0"])
            sp = cls.box(d["lower"], d["upper"])
            return cls(sp.lower, sp.upper, as_numbers(d["x0"], "x0"),
                       check_positive("sigma0", d["sigma0"]))
        except (TypeError, ValueError) as exc:
            raise ValueError(f"space: {exc}") from exc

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
    (low, high) pairs per dimension (scipy's form); a ``(lower, upper)`` pair of length-D
    vectors (pycma's and nevergrad's form; a scalar on one side is broadcast); a (low, high)
    pair of scalars with ``dim``; or ``None`` with ``x0`` (and optional ``sigma0``, default 1)
    for an unbounded space with a Gaussian prior.

    A 2 x 2 array is ambiguous for D = 2; it is read as pairs per dimension,
    ``[[lo0, hi0], [lo1, hi1]]`` (scipy's form, and what lap3 always did). Pass
    ``scipy.optimize.Bounds(lower, upper)`` or ``Space.box(lower, upper)`` for two-dimensional
    lower/upper vectors.

    Raises:
        ValueError: naming the argument, when the bounds are malformed.
        TypeError: when ``dim`` is not an integer or ``sigma0`` not a number.
    """
    if isinstance(bounds, Space):
        return bounds
    if dim is not None:
        dim = check_int("dim", dim, 1)
    if bounds is None:
        if x0 is None:
            raise ValueError("bounds: give bounds=(low, high) with dim=, or x0= for an unbounded space")
        return Space.gaussian(x0, 1.0 if sigma0 is None else sigma0, dim=dim)
    if hasattr(bounds, "lb") and hasattr(bounds, "ub"):  # scipy.optimize.Bounds
        sp = Space.box(bounds.lb, bounds.ub, dim=dim)
    else:
        try:
            arr = as_numbers(bounds, "bounds")
        except ValueError:
            arr = None  # ragged: maybe (lower vector, upper scalar)
        if arr is None:
            if not (isinstance(bounds, Sequence) and len(bounds) == 2):
                raise ValueError(f"bounds: could not read {bounds!r} as numbers; expected "
                                 "(low, high), (lower, upper) vectors or a (D, 2) array")
            lo, hi = as_numbers(bounds[0], "bounds: lower"), as_numbers(bounds[1], "bounds: upper")
            if lo.ndim > 1 or hi.ndim > 1:
                raise ValueError(f"bounds: expected (lower, upper) vectors, got shapes {lo.shape} "
                                 f"and {hi.shape}")
            sp = Space.box(lo, hi, dim=max(lo.size, hi.size) if dim is None else dim)
        elif arr.ndim == 1 and arr.shape[0] == 2:
            if dim is None:
                raise ValueError("bounds: a single (low, high) pair needs dim=")
            sp = Space.box(arr[0], arr[1], dim=dim)
        elif arr.ndim == 2 and arr.shape[1] == 2:
            # (D, 2) pairs per dimension; also the reading of a 2 x 2 array (see above).
            if dim is not None and dim != arr.shape[0]:
                raise ValueError(f"bounds: {arr.shape[0]} (low, high) pairs given but dim={dim}")
            if arr.shape[0] == 2 and np.any(arr[:, 0] >= arr[:, 1]) and np.all(arr[0] < arr[1]):
                raise ValueError(
                    f"bounds: a 2 x 2 array is read as (low, high) pairs per dimension "
                    f"[[lo0, hi0], [lo1, hi1]], and {arr.tolist()} has low >= high; for "
                    "(lower, upper) vectors in 2-D pass scipy.optimize.Bounds(lower, upper) "
                    "or lap3.Space.box(lower, upper)")
            sp = Space.box(arr[:, 0], arr[:, 1])
        elif arr.ndim == 2 and arr.shape[0] == 2:
            # (lower, upper) vectors of length D != 2 (pycma's and nevergrad's form).
            if dim is not None and dim != arr.shape[1]:
                raise ValueError(f"bounds: (lower, upper) vectors of length {arr.shape[1]} "
                                 f"given but dim={dim}")
            sp = Space.box(arr[0], arr[1])
        else:
            raise ValueError(
                f"bounds: expected (low, high) scalars with dim=, (lower, upper) vectors of "
                f"length D, a (D, 2) array of (low, high) pairs or scipy Bounds, got shape "
                f"{arr.shape}")
    if x0 is not None or sigma0 is not None:
        c = sp.x0
        if x0 is not None:
            c0 = as_numbers(x0, "x0")
            try:
                c = np.broadcast_to(c0, (sp.dim,)).copy()
            except ValueError as exc:
                raise ValueError(f"x0: expected shape ({sp.dim},), got {c0.shape}") from exc
        s = sp.sigma0 if sigma0 is None else check_positive("sigma0", sigma0)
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
    """Validate a batch of points: shape (n, D) (a single (D,) point is promoted; an empty
    sequence is the empty batch (0, D)), real and finite."""
    arr = as_numbers(X, name)
    if arr.ndim == 1 and arr.shape[0] == dim:
        arr = arr[None, :]
    elif arr.ndim == 1 and arr.size == 0:
        arr = arr.reshape(0, dim)
    if arr.ndim != 2 or arr.shape[1] != dim:
        raise ValueError(f"{name}: expected shape (n, {dim}), got {np.shape(X)}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: contains NaN or inf coordinates")
    return arr


Bounds = Space | Sequence[Any] | None
