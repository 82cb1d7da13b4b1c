"""Embedded SQLite store of finished trials (stdlib :mod:`sqlite3`).

One row per finished trial, keyed by (experiment, setting key, seed) with a UNIQUE constraint.
Each trial is committed as soon as it finishes (WAL journal), so an interrupted run loses at
most the trials in flight and a rerun skips everything already stored; inserting a trial twice
is a no-op. Traces (best-so-far regret after each evaluation) are stored as zlib-compressed
little-endian float32 bytes: about 4 bytes per evaluation before compression, far less after,
since a best-so-far curve is mostly flat. Named per-trial metrics (planning: success, executed
return) are a JSON object per trial.
"""

from __future__ import annotations

import json
import sqlite3
import zlib
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from datetime import UTC, datetime
from functools import cache
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from lap3.space import FloatArray

DEFAULT_DB = "lap3_results.sqlite"
TRACE_FORMAT = "f4-zlib"
SCHEMA_VERSION = 2
"""2 added ``trials.metrics``; version-1 files are upgraded in place when opened."""

_SCHEMA = """
CREATE TABLE IF NOT EXISTS trials (
    id INTEGER PRIMARY KEY,
    experiment TEXT NOT NULL,
    setting_key TEXT NOT NULL,
    seed INTEGER NOT NULL,
    row_label TEXT NOT NULL,
    column_label TEXT NOT NULL,
    config TEXT NOT NULL,
    value REAL,
    regret REAL,
    nfev INTEGER NOT NULL,
    trace BLOB NOT NULL,
    trace_format TEXT NOT NULL,
    wall_s REAL NOT NULL,
    versions TEXT NOT NULL,
    created TEXT NOT NULL,
    metrics TEXT NOT NULL DEFAULT '{}',
    UNIQUE (experiment, setting_key, seed)
);
CREATE TABLE IF NOT EXISTS failures (
    experiment TEXT NOT NULL,
    setting_key TEXT NOT NULL,
    seed INTEGER NOT NULL,
    error TEXT NOT NULL,
    created TEXT NOT NULL,
    PRIMARY KEY (experiment, setting_key, seed)
);
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
"""


@cache
def package_versions() -> dict[str, str | None]:
    """Versions of lap3 and the packages its numbers depend on (None if not installed)."""
    out: dict[str, str | None] = {}
    for name, dist in (("lap3", "lap3"), ("numpy", "numpy"), ("scipy", "scipy"),
                       ("sklearn", "scikit-learn"), ("cma", "cma")):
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


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")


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

    @property
    def score(self) -> float | None:
        """What the tables report: the regret when known, else the value."""
        return self.regret if self.regret is not None else self.value


class ResultStore:
    """The results database; use as a context manager or call :meth:`close`.

    Args:
        path: Database file (created with its folder when missing); ``":memory:"`` for tests.

    Only one process should write at a time (the runner writes from its main process only).
    """

    def __init__(self, path: str | Path = DEFAULT_DB) -> None:
        self.path = str(path)
        if self.path != ":memory:":
            Path(self.path).parent.mkdir(parents=True, exist_ok=True)
        self._con = sqlite3.connect(self.path, timeout=30.0)
        self._con.execute("PRAGMA journal_mode=WAL")
        self._con.execute("PRAGMA synchronous=NORMAL")
        with self._con:
            self._con.executescript(_SCHEMA)
            self._con.execute("INSERT OR IGNORE INTO meta VALUES ('schema_version', ?)",
                              (str(SCHEMA_VERSION),))
        row = self._con.execute("SELECT value FROM meta WHERE key='schema_version'").fetchone()
        if int(row[0]) == 1:
            self._upgrade_from_1()
            row = (SCHEMA_VERSION,)
        if int(row[0]) != SCHEMA_VERSION:
            self.close()
            raise ValueError(f"{self.path}: results schema version {row[0]}, this lap3 reads "
                             f"{SCHEMA_VERSION}; use another --db")

    def _upgrade_from_1(self) -> None:
        with self._tx() as con:
            cols = {r[1] for r in con.execute("PRAGMA table_info(trials)")}
            if "metrics" not in cols:
                con.execute("ALTER TABLE trials ADD COLUMN metrics TEXT NOT NULL DEFAULT '{}'")
            con.execute("UPDATE meta SET value=? WHERE key='schema_version'", (str(SCHEMA_VERSION),))

    # -- lifecycle ---------------------------------------------------------------------------
    def close(self) -> None:
        """Close the connection (idempotent)."""
        self._con.close()

    def __enter__(self) -> ResultStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @contextmanager
    def _tx(self) -> Iterator[sqlite3.Connection]:
        with self._con:
            yield self._con

    # -- writing -----------------------------------------------------------------------------
    def add_trial(self, experiment: str, setting_key: str, seed: int, *, row: str, column: str,
                  config: dict[str, Any], value: float | None, regret: float | None, nfev: int,
                  trace: FloatArray, wall_s: float, versions: dict[str, Any] | None = None,
                  metrics: dict[str, float] | None = None) -> bool:
        """Store one finished trial and commit; clears a failure recorded for it.

        Returns:
            True if inserted, False if this (experiment, setting, seed) was already stored.
        """
        def num(x: float | None) -> float | None:
            return None if x is None or np.isnan(x) else float(x)  # inf is a valid REAL

        with self._tx() as con:
            cur = con.execute(
                "INSERT OR IGNORE INTO trials (experiment, setting_key, seed, row_label, "
                "column_label, config, value, regret, nfev, trace, trace_format, wall_s, "
                "versions, created, metrics) VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?,?,?)",
                (experiment, setting_key, int(seed), row, column,
                 json.dumps(config, sort_keys=True), num(value), num(regret), int(nfev),
                 encode_trace(trace), TRACE_FORMAT, float(wall_s),
                 json.dumps(versions if versions is not None else package_versions()),
                 _now(), json.dumps({k: float(v) for k, v in (metrics or {}).items()},
                                    sort_keys=True)))
            con.execute("DELETE FROM failures WHERE experiment=? AND setting_key=? AND seed=?",
                        (experiment, setting_key, int(seed)))
            return cur.rowcount == 1

    def add_failure(self, experiment: str, setting_key: str, seed: int, error: str) -> None:
        """Record (or overwrite) why a trial failed; a later success removes it."""
        with self._tx() as con:
            con.execute("INSERT OR REPLACE INTO failures VALUES (?,?,?,?,?)",
                        (experiment, setting_key, int(seed), error, _now()))

    # -- queries -----------------------------------------------------------------------------
    def finished(self, experiment: str) -> set[tuple[str, int]]:
        """(setting key, seed) of every stored trial of an experiment."""
        cur = self._con.execute("SELECT setting_key, seed FROM trials WHERE experiment=?",
                                (experiment,))
        return {(k, int(s)) for k, s in cur}

    def count(self, experiment: str | None = None) -> int:
        """Number of stored trials (of one experiment, or in all)."""
        if experiment is None:
            return int(self._con.execute("SELECT COUNT(*) FROM trials").fetchone()[0])
        return int(self._con.execute("SELECT COUNT(*) FROM trials WHERE experiment=?",
                                     (experiment,)).fetchone()[0])

    def experiments(self) -> list[str]:
        """Names of the experiments with stored trials."""
        return [r[0] for r in self._con.execute(
            "SELECT DISTINCT experiment FROM trials ORDER BY experiment")]

    def records(self, experiment: str, setting_key: str | None = None,
                with_trace: bool = True) -> list[TrialRecord]:
        """Stored trials of an experiment (optionally one setting), ordered by setting, seed.

        Args:
            experiment: Experiment name.
            setting_key: Restrict to one :attr:`Setting.key`.
            with_trace: Decode the traces (False leaves empty arrays, for speed).
        """
        sql = ("SELECT experiment, setting_key, seed, row_label, column_label, config, value, "
               "regret, nfev, trace, trace_format, wall_s, versions, created, metrics FROM trials "
               "WHERE experiment=?")
        args: tuple[Any, ...] = (experiment,)
        if setting_key is not None:
            sql += " AND setting_key=?"
            args += (setting_key,)
        out = []
        for r in self._con.execute(sql + " ORDER BY setting_key, seed", args):
            out.append(TrialRecord(
                experiment=r[0], setting_key=r[1], seed=int(r[2]), row=r[3], column=r[4],
                config=json.loads(r[5]), value=r[6], regret=r[7], nfev=int(r[8]),
                trace=decode_trace(r[9], r[10]) if with_trace else np.empty(0),
                wall_s=float(r[11]), versions=json.loads(r[12]), created=r[13],
                metrics=json.loads(r[14])))
        return out

    def failures(self, experiment: str) -> list[tuple[str, int, str]]:
        """(setting key, seed, error) of recorded failures not since repaired."""
        cur = self._con.execute("SELECT setting_key, seed, error FROM failures "
                                "WHERE experiment=? ORDER BY setting_key, seed", (experiment,))
        return [(k, int(s), e) for k, s, e in cur]
