"""The ask/tell protocol shared by every optimiser, and exact checkpoints.

Sign convention (stated once for the whole package): **optimisers minimise** the values they are
told. Planning code that maximises rewards negates them at the planning edge
(:func:`lap3.maximize`, the planner), never inside an optimiser.

Checkpoints are event logs. ``state_dict()`` records the seed, the configuration and every
``ask(n)``/``tell`` call with the told arrays; ``load_state_dict`` rebuilds a fresh optimiser and
replays the log without calling any objective. Every optimiser is deterministic given its seed
and the told values, so the replayed optimiser is bit-for-bit the one that was saved, including
the state of third-party parts (pycma, scikit-learn) that have no safe serialisation of their own.
The log holds only numbers and strings (JSON/NPZ-safe): loading never unpickles anything.
"""

from __future__ import annotations

import dataclasses
from abc import ABC, abstractmethod
from collections import defaultdict, deque
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from lap3.registry import get_optimizer_class
from lap3.space import FloatArray, Space, check_points
from lap3.store import SampleStore

STATE_VERSION = 1

IntArray = NDArray[np.intp]


@dataclasses.dataclass(frozen=True)
class NoConfig:
    """Configuration of an optimiser without options."""


class Optimizer(ABC):
    """Base class: batch-first ask/tell over a :class:`~lap3.space.Space` (minimisation).

    Subclasses set ``name`` and ``Config`` (a frozen dataclass) and implement :meth:`_setup`,
    :meth:`_ask` and :meth:`_tell`. All randomness must come from :meth:`child_rng`.

    Args:
        space: The search space.
        seed: Seed of the optimiser's random streams (None draws fresh entropy, recorded in
            the checkpoint so even an unseeded run can be resumed exactly).
        config: A ``Config`` instance; alternatively pass its fields as keyword options.
    """

    name: ClassVar[str] = ""
    Config: ClassVar[type] = NoConfig

    def __init__(self, space: Space, seed: int | None = None, config: Any = None, **options: Any):
        if not isinstance(space, Space):
            raise TypeError(f"space: expected a lap3.Space, got {type(space).__name__}")
        self.space = space
        self.dim = space.dim
        if config is None:
            config = make_config(type(self), options)
        elif options:
            raise TypeError("pass either config= or keyword options, not both")
        elif not isinstance(config, self.Config):
            raise TypeError(f"config: expected {self.Config.__name__}, got {type(config).__name__}")
        self.config = config
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int | np.integer)
                                 or seed < 0):
            raise ValueError(f"seed: expected a non-negative integer or None, got {seed!r}")
        self._entropy = int(np.random.SeedSequence(seed).entropy)  # type: ignore[arg-type]
        self._reset()

    # -- lifecycle -------------------------------------------------------------------------
    def _reset(self) -> None:
        self.store = SampleStore(self.dim)
        self.rng = self.child_rng(0)
        self._n_asked = 0
        self._pending: dict[bytes, deque[int]] = defaultdict(deque)
        self._log_events: list[list[Any]] = []
        self._log_X: list[FloatArray] = []
        self._log_v: list[FloatArray] = []
        self._log_F: list[FloatArray | None] = []
        self._setup()

    def child_rng(self, key: int) -> np.random.Generator:
        """Independent random stream number ``key`` derived from the optimiser's seed.

        Key 0 is the optimiser's own generator; subclasses use other keys for inner parts
        (CMA-ES, k-means, SVM), so adding draws in one part never shifts another.
        """
        return np.random.default_rng(np.random.SeedSequence(self._entropy, spawn_key=(key,)))

    @abstractmethod
    def _setup(self) -> None:
        """Initialise algorithm state (called at construction and before a replay)."""

    @abstractmethod
    def _ask(self, n: int, tickets: IntArray) -> FloatArray:
        """Propose ``n`` points, shape (n, D); ``tickets`` are the ids they will be told with."""

    @abstractmethod
    def _tell(
        self, X: FloatArray, values: FloatArray, features: FloatArray | None,
        tickets: IntArray, indices: IntArray,
    ) -> None:
        """Take results. ``tickets[i]`` is the id from :meth:`_ask` (-1 for a point that was not
        asked), ``indices[i]`` its row in :attr:`store`; ``values`` are already rank-safe."""

    # -- public protocol -------------------------------------------------------------------
    def ask(self, n: int = 1) -> FloatArray:
        """Propose a batch of ``n`` candidates, shape (n, D)."""
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
            raise ValueError(f"n: expected a positive integer, got {n!r}")
        n = int(n)
        tickets = np.arange(self._n_asked, self._n_asked + n)
        X = np.asarray(self._ask(n, tickets), dtype=float)
        if X.shape != (n, self.dim):  # pragma: no cover - a subclass bug
            raise RuntimeError(f"{self.name}: _ask returned shape {X.shape}, expected {(n, self.dim)}")
        self._n_asked += n
        for row, t in zip(X, tickets, strict=True):
            self._pending[row.tobytes()].append(int(t))
        self._log_events.append(["a", n])
        return X.copy()

    def tell(self, X: ArrayLike, values: ArrayLike, features: ArrayLike | None = None) -> None:
        """Report the values (to be minimised) of a batch of points.

        Args:
            X: Points, shape (m, D) (or (D,) for one point). Usually rows returned by
                :meth:`ask`; other points are accepted and stored as extra data.
            values: Shape (m,). NaN and +inf rank worst, -inf best.
            features: Optional per-sample features, shape (m, ...), consumed by latent maps.

        Raises:
            ValueError: on wrong shapes or NaN features.
        """
        Xa = check_points(X, self.dim)
        m = Xa.shape[0]
        v = np.asarray(values, dtype=float)
        if v.ndim == 0 and m == 1:
            v = v.reshape(1)
        if v.shape != (m,):
            raise ValueError(f"values: expected shape ({m},) for {m} points, got {np.shape(values)}")
        F: FloatArray | None = None
        if features is not None:
            F = np.asarray(features, dtype=float)
            if F.ndim == 0 or F.shape[0] != m:
                raise ValueError(f"features: expected a leading dimension of {m}, got {F.shape}")
            F = F.reshape(m, -1)
            if not np.all(np.isfinite(F)):
                raise ValueError("features: contains NaN or inf")
        tickets = np.empty(m, dtype=np.intp)
        for i, row in enumerate(Xa):
            q = self._pending.get(row.tobytes())
            if q:
                tickets[i] = q.popleft()
                if not q:
                    del self._pending[row.tobytes()]
            else:
                tickets[i] = -1
        indices = self.store.add(Xa, v, F)
        self._log_events.append(["t", m])
        self._log_X.append(Xa.copy())
        self._log_v.append(v.copy())
        self._log_F.append(None if F is None else F.copy())
        self._tell(Xa, self.store.rank_safe_batch(v), F, tickets, indices)

    @property
    def batch_hint(self) -> int:
        """Preferred number of candidates per :meth:`ask` (e.g. a population size)."""
        return 1

    # -- results ---------------------------------------------------------------------------
    @property
    def n_told(self) -> int:
        """Number of samples told so far (the evaluations spent)."""
        return self.store.n

    @property
    def n_pending(self) -> int:
        """Number of asked points not yet told."""
        return sum(len(q) for q in self._pending.values())

    @property
    def best_x(self) -> FloatArray | None:
        """Best point told so far (None before the first tell)."""
        i = self.store.best_index()
        return None if i < 0 else self.store.X[i].copy()

    @property
    def best_value(self) -> float:
        """Best (lowest) value told so far (+inf before the first tell)."""
        i = self.store.best_index()
        return float("inf") if i < 0 else float(self.store.values[i])

    # -- checkpoints -----------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        """A JSON/NPZ-safe checkpoint (see the module docstring for how it resumes exactly)."""
        has_f = any(f is not None for f in self._log_F)
        cat = np.concatenate
        return {
            "version": STATE_VERSION,
            "method": self.name,
            "config": config_to_dict(self.config),
            "space": self.space.to_dict(),
            "entropy": str(self._entropy),
            "events": [list(e) for e in self._log_events],
            "X": cat(self._log_X) if self._log_X else np.empty((0, self.dim)),
            "values": cat(self._log_v) if self._log_v else np.empty(0),
            "features": cat([f for f in self._log_F if f is not None]) if has_f else None,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore a checkpoint from :meth:`state_dict` into this optimiser.

        Raises:
            ValueError: if the checkpoint is of another version, method, space or configuration.
        """
        if int(state.get("version", -1)) != STATE_VERSION:
            raise ValueError(f"state: unsupported checkpoint version {state.get('version')!r}")
        if state.get("method") != self.name:
            raise ValueError(f"state: checkpoint is for method {state.get('method')!r}, not {self.name!r}")
        if Space.from_dict(state["space"]) != self.space:
            raise ValueError("state: checkpoint was made for another search space")
        # Fields added after a checkpoint was written take their defaults (the old behaviour).
        unknown = set(state["config"]) - {f.name for f in dataclasses.fields(self.Config)}
        if unknown:
            raise ValueError(f"state: checkpoint has unknown option(s) {', '.join(sorted(unknown))}")
        if config_to_dict(config_from_dict(type(self), state["config"])) != config_to_dict(self.config):
            raise ValueError("state: checkpoint was made with another configuration")
        self._entropy = int(state["entropy"])
        self._reset()
        X = np.asarray(state["X"], dtype=float).reshape(-1, self.dim)
        v = np.asarray(state["values"], dtype=float)
        F = None if state.get("features") is None else np.asarray(state["features"], dtype=float)
        pos = 0
        fpos = 0
        for kind, k in state["events"]:
            if kind == "a":
                self.ask(int(k))
            elif kind == "t":
                k = int(k)
                f = None
                if F is not None:
                    f = F[fpos : fpos + k]
                    fpos += k
                self.tell(X[pos : pos + k], v[pos : pos + k], f)
                pos += k
            else:
                raise ValueError(f"state: unknown event {kind!r}")

    @classmethod
    def from_state_dict(cls, state: dict[str, Any]) -> Optimizer:
        """Build the optimiser a checkpoint describes (any registered method)."""
        klass = get_optimizer_class(state["method"])
        opt = klass(Space.from_dict(state["space"]), config=config_from_dict(klass, state["config"]))
        opt.load_state_dict(state)
        return opt

    def __repr__(self) -> str:
        return f"{type(self).__name__}(dim={self.dim}, n_told={self.n_told}, config={self.config})"


# -- configuration helpers -------------------------------------------------------------------
def make_config(klass: type[Optimizer], options: dict[str, Any]) -> Any:
    """Build ``klass.Config`` from keyword options, naming any unknown option."""
    fields = {f.name for f in dataclasses.fields(klass.Config)}
    unknown = sorted(set(options) - fields)
    if unknown:
        valid = ", ".join(sorted(fields)) or "(none)"
        raise ValueError(f"method {klass.name}: unknown option(s) {', '.join(unknown)}; valid: {valid}")
    try:
        return klass.Config(**options)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"method {klass.name}: {exc}") from exc


def config_to_dict(config: Any) -> dict[str, Any]:
    """JSON-safe dict of a config dataclass (tuples become lists)."""
    def conv(x: Any) -> Any:
        if isinstance(x, tuple | list):
            return [conv(y) for y in x]
        if isinstance(x, np.generic):
            return x.item()
        return x
    return {k: conv(v) for k, v in dataclasses.asdict(config).items()}


def config_from_dict(klass: type[Optimizer], d: dict[str, Any]) -> Any:
    """Inverse of :func:`config_to_dict` (lists become tuples where the field default is one)."""
    out = {}
    for f in dataclasses.fields(klass.Config):
        if f.name in d:
            val = d[f.name]
            out[f.name] = tuple(val) if isinstance(val, list) else val
    return klass.Config(**out)
