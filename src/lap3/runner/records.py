"""A stored trial (:class:`TrialRecord`), its trace codec and the package versions it records
(the rows of :class:`lap3.runner.store.ResultStore`)."""

from __future__ import annotations

import zlib
from dataclasses import dataclass, field
from functools import cache
from importlib import metadata
from typing import Any

import numpy as np

from lap3.space import FloatArray

TRACE_FORMAT = "f4-zlib"


@cache
def package_versions() -> dict[str, str | None]:
    """Versions of lap3 and the packages its numbers depend on (None if not installed)."""
    out: dict[str, str | None] = {}
    for name, dist in (("lap3", "lap3"), ("numpy", "numpy"), ("scipy", "scipy"),
                       ("sklearn", "scikit-learn"), ("cma", "cma"), ("rdkit", "rdkit")):
        try:
            out[name] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def encode_trace(trace: FloatArray) -> bytes:
    """Compress a trace: float32 little-endian, zlib."""
    return zlib.compress(np.asarray(trace, dtype="<f4").tobytes(), 6)


def decode_trace(blob: bytes, fmt: str = TRACE_FORMAT) -> FloatArray:
    """Inverse of :func:`encode_trace` (as float64)."""
    if fmt != TRACE_FORMAT:
        raise ValueError(f"trace: unknown storage format {fmt!r}")
    return np.frombuffer(zlib.decompress(blob), dtype="<f4").astype(np.float64)


@dataclass(frozen=True)
class TrialRecord:
    """One finished trial as stored.

    Attributes:
        experiment, setting_key, seed: The trial's identity.
        row, column: Table labels of its setting when it ran.
        config: Task, task kwargs, method, options, budget and seed.
        value: Best objective value found.
        regret: ``value - optimum`` (None when the task has no known optimum).
        nfev: Evaluations spent.
        trace: Best-so-far regret (or value, without an optimum) after each evaluation.
        wall_s: Wall-clock seconds of the trial.
        versions: Package versions it ran with.
        created: UTC timestamp (ISO 8601).
        metrics: Named per-trial numbers (planning: ``success`` 0/1, ``return``).
        artifacts: The task's JSON data about the trial (molecules: ``top``, the best distinct
            molecules as ``[smiles, score]`` pairs).
    """

    experiment: str
    setting_key: str
    seed: int
    row: str
    column: str
    config: dict[str, Any]
    value: float | None
    regret: float | None
    nfev: int
    trace: FloatArray
    wall_s: float
    versions: dict[str, Any]
    created: str
    metrics: dict[str, float] = field(default_factory=dict)
    artifacts: dict[str, Any] = field(default_factory=dict)

    @property
    def score(self) -> float | None:
        """What the tables report: the regret when known, else the value."""
        return self.regret if self.regret is not None else self.value
