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

from lap3._checks import as_numbers, did_you_mean, is_int
from lap3.registry import get_optimizer_class
from lap3.space import FloatArray, Space, check_points
from lap3.store import SampleStore

STATE_VERSION = 1

MAX_REPLAY_PENDING = 1_000_000
"""Most asked-but-untold points a checkpoint may leave at any point of its event log (the
replay would otherwise let an edited log ask for terabytes)."""

_STATE_KEYS = frozenset({"version", "method", "config", "space", "entropy", "events", "X",
                         "values", "features"})

_MATCH_RTOL = 1e-6
"""Relative tolerance of matching a told row to a pending asked point (float32 rounds at 6e-8)."""
_MATCH_ATOL = 1e-9
"""Absolute part of that tolerance, as a fraction of the space's width per coordinate."""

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

    def check_tell(self, X: ArrayLike, values: ArrayLike, features: ArrayLike | None = None,
                   ) -> tuple[FloatArray, FloatArray, FloatArray | None]:
        """Validate what :meth:`tell` would take, changing nothing; returns (X, values, features)
        as float arrays of shapes (m, D), (m,), (m, F) or None.

        Raises:
            ValueError: on wrong shapes, NaN/inf coordinates or features, or features that do
                not match earlier batches (present in some and not others, another width).
            TypeError: on values or features that are not real numbers (None, complex, text).
        """
        Xa = check_points(X, self.dim)
        m = Xa.shape[0]
        v = as_numbers(values, "values")
        if v.ndim == 0 and m == 1:
            v = v.reshape(1)
        if v.shape != (m,):
            raise ValueError(f"values: expected shape ({m},) for {m} points, got {np.shape(values)}")
        F: FloatArray | None = None
        if features is not None:
            F = as_numbers(features, "features")
            if F.ndim == 0 or F.shape[0] != m:
                raise ValueError(f"features: expected a leading dimension of {m}, got {F.shape}")
            F = F.reshape(m, -1)
            if not np.all(np.isfinite(F)):
                raise ValueError("features: contains NaN or inf")
        if m:
            self.store.check_features(F)
        return Xa, v, F

    def tell(self, X: ArrayLike, values: ArrayLike, features: ArrayLike | None = None) -> None:
        """Report the values (to be minimised) of a batch of points.

        A told row is matched to a pending asked point by its exact bytes, or else to the
        nearest pending point within a float32-rounding tolerance (per coordinate
        ``1e-6 * |x| + 1e-9 * width``), so that points sent through float32 (a GPU simulator,
        a JSON or CSV round trip) still count as asked and the optimiser keeps learning.

        Args:
            X: Points, shape (m, D) (or (D,) for one point). Usually rows returned by
                :meth:`ask`; other points are accepted and stored as extra data.
            values: Shape (m,), real numbers. NaN and +inf rank worst, -inf best.
            features: Optional per-sample features, shape (m, ...), consumed by latent maps.

        An empty batch (m = 0) is a no-op (and is not logged in the checkpoint).

        Raises:
            ValueError: on wrong shapes, NaN features or features inconsistent with earlier
                batches (see :meth:`check_tell`).
            TypeError: on values that are not real numbers (None, complex, text).
        """
        Xa, v, F = self.check_tell(X, values, features)
        m = Xa.shape[0]
        if m == 0:
            return
        indices = self.store.add(Xa, v, F)  # validated: cannot fail half-way
        tickets = self._match_tickets(Xa)
        self._log_events.append(["t", m])
        self._log_X.append(Xa.copy())
        self._log_v.append(v.copy())
        self._log_F.append(None if F is None else F.copy())
        self._tell(Xa, self.store.rank_safe_batch(v), F, tickets, indices)

    def _match_tickets(self, Xa: FloatArray) -> IntArray:
        """Ticket of each told row (-1: not asked); pending asks are consumed.

        Exact matches first (every row), then each remaining row, in order, takes the nearest
        pending point within tolerance (ties: the earliest pending key). Both passes depend
        only on the pending asks and the told rows, so a replayed log matches identically.
        """
        m = Xa.shape[0]
        tickets = np.full(m, -1, dtype=np.intp)
        rest: list[int] = []
        for i, row in enumerate(Xa):
            key = row.tobytes()
            q = self._pending.get(key)
            if q:
                tickets[i] = q.popleft()
                if not q:
                    del self._pending[key]
            else:
                rest.append(i)
        if not rest or not self._pending:
            return tickets
        keys = list(self._pending)
        K = np.frombuffer(b"".join(keys), dtype=np.float64).reshape(len(keys), self.dim)
        left = np.array([len(self._pending[k]) for k in keys])
        atol = _MATCH_ATOL * self.space.width
        for i in rest:
            row = Xa[i]
            tol = _MATCH_RTOL * np.maximum(np.abs(K), np.abs(row)) + atol
            d = np.max(np.abs(K - row) / tol, axis=1)
            d[left == 0] = np.inf
            j = int(np.argmin(d))
            if not d[j] <= 1.0:
                continue
            q = self._pending[keys[j]]
            tickets[i] = q.popleft()
            left[j] -= 1
            if not q:
                del self._pending[keys[j]]
        return tickets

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

        A checkpoint is untrusted input: everything is checked before the replay starts (keys,
        version, method, space, configuration, entropy, that the events are ``["a", k]`` /
        ``["t", k]`` with positive integer counts whose tells add up to the logged rows, that
        the outstanding asks never exceed :data:`MAX_REPLAY_PENDING` points, finite points and
        features). If the replay still fails, the optimiser is left as it was.

        Raises:
            ValueError: if the checkpoint is malformed, or of another version, method, space or
                configuration.
        """
        X, v, F, events, entropy = self._check_state(state)
        saved = dict(self.__dict__)
        self._entropy = entropy
        i = -1
        try:
            self._reset()
            pos = 0
            for i, (kind, k) in enumerate(events):  # noqa: B007 (i names the failing event)
                if kind == "a":
                    self.ask(k)
                else:
                    self.tell(X[pos : pos + k], v[pos : pos + k],
                              None if F is None else F[pos : pos + k])
                    pos += k
        except Exception as exc:
            self.__dict__.clear()
            self.__dict__.update(saved)
            where = f"event {i} {list(events[i])}" if i >= 0 else "the reset"
            raise ValueError(f"state: replaying {where} failed: {exc}") from exc

    def _check_state(self, state: Any) -> tuple[FloatArray, FloatArray, FloatArray | None,
                                                 list[tuple[str, int]], int]:
        """Validate a checkpoint for :meth:`load_state_dict`; returns its parsed parts."""
        if not isinstance(state, dict):
            raise ValueError(f"state: expected a dict from state_dict(), got {type(state).__name__}")
        missing = sorted(_STATE_KEYS - {"features"} - set(state))
        extra = sorted(str(k) for k in set(state) - _STATE_KEYS)
        if missing or extra:
            raise ValueError(f"state: not a lap3 checkpoint (missing keys {missing}, unknown keys "
                             f"{extra})")
        version = state["version"]
        if not is_int(version) or version != STATE_VERSION:
            raise ValueError(f"state: unsupported checkpoint version {version!r} (this lap3 reads "
                             f"version {STATE_VERSION})")
        if state["method"] != self.name:
            raise ValueError(f"state: checkpoint is for method {state['method']!r}, not {self.name!r}")
        if Space.from_dict(state["space"]) != self.space:
            raise ValueError("state: checkpoint was made for another search space")
        cfg = state["config"]
        if not isinstance(cfg, dict):
            raise ValueError(f"state: config must be a dict, got {type(cfg).__name__}")
        # Fields added after a checkpoint was written take their defaults (the old behaviour).
        unknown = set(cfg) - {f.name for f in dataclasses.fields(self.Config)}
        if unknown:
            names = ", ".join(sorted(map(str, unknown)))
            raise ValueError(f"state: checkpoint has unknown option(s) {names}")
        try:
            loaded = config_to_dict(config_from_dict(type(self), cfg))
        except (TypeError, ValueError) as exc:
            raise ValueError(f"state: config: {exc}") from exc
        if loaded != config_to_dict(self.config):
            raise ValueError("state: checkpoint was made with another configuration")
        bad_entropy = f"state: entropy must be a non-negative integer, got {state['entropy']!r}"
        try:
            entropy = int(state["entropy"]) if isinstance(state["entropy"], str) else state["entropy"]
        except ValueError as exc:
            raise ValueError(bad_entropy) from exc
        if not is_int(entropy) or entropy < 0:
            raise ValueError(bad_entropy)
        events = state["events"]
        if not isinstance(events, list | tuple):
            raise ValueError(f"state: events must be a list, got {type(events).__name__}")
        parsed: list[tuple[str, int]] = []
        asked = told = 0
        for i, e in enumerate(events):
            if (not isinstance(e, list | tuple) or len(e) != 2 or e[0] not in ("a", "t")
                    or not is_int(e[1]) or e[1] < 1):
                raise ValueError(f"state: event {i} must be ['a', k] or ['t', k] with an integer "
                                 f"k >= 1, got {e!r}")
            kind, k = str(e[0]), int(e[1])
            if kind == "a":
                asked += k
                if asked - told > MAX_REPLAY_PENDING or (asked - told) * self.dim > 100 * MAX_REPLAY_PENDING:
                    raise ValueError(f"state: event {i} asks for {k} points, leaving {asked - told} "
                                     f"asked points untold; a checkpoint may hold at most "
                                     f"{MAX_REPLAY_PENDING} (and {100 * MAX_REPLAY_PENDING} coordinates)")
            else:
                told += k
            parsed.append((kind, k))
        try:
            X = as_numbers(state["X"], "X")
            v = as_numbers(state["values"], "values")
            F = None if state.get("features") is None else as_numbers(state["features"], "features")
        except (TypeError, ValueError) as exc:
            raise ValueError(f"state: {exc}") from exc
        if X.size == 0 and X.ndim <= 2:
            X = X.reshape(0, self.dim)
        if X.shape != (told, self.dim):
            raise ValueError(f"state: X must have shape ({told}, {self.dim}) (the told rows of the "
                             f"events), got {X.shape}")
        if v.shape != (told,):
            raise ValueError(f"state: values must have shape ({told},), got {v.shape}")
        if not np.all(np.isfinite(X)):
            raise ValueError("state: X contains NaN or inf (tell never stores such points)")
        if F is not None:
            if F.ndim != 2 or F.shape[0] != told:
                raise ValueError(f"state: features must have shape ({told}, F), got {F.shape}")
            if not np.all(np.isfinite(F)):
                raise ValueError("state: features contain NaN or inf (tell refuses them)")
        return X, v, F, parsed, int(entropy)

    @classmethod
    def from_state_dict(cls, state: dict[str, Any]) -> Optimizer:
        """Build the optimiser a checkpoint describes (any registered method).

        Raises:
            ValueError: if the checkpoint is malformed (see :meth:`load_state_dict`).
        """
        if not isinstance(state, dict) or not isinstance(state.get("method"), str):
            raise ValueError("state: not a lap3 checkpoint (expected a dict with a 'method' name)")
        if not isinstance(state.get("config"), dict):
            raise ValueError("state: config must be a dict")
        klass = get_optimizer_class(state["method"])
        try:
            config = config_from_dict(klass, state["config"])
        except (TypeError, ValueError) as exc:
            raise ValueError(f"state: config: {exc}") from exc
        opt = klass(Space.from_dict(state.get("space")), config=config)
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
        hints = did_you_mean(unknown[0], fields) if len(unknown) == 1 else ""
        raise ValueError(f"method {klass.name}: unknown option(s) {', '.join(unknown)}{hints}; "
                         f"valid: {valid}")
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
