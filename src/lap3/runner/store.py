"""Embedded SQLite store of finished trials (stdlib :mod:`sqlite3`).

One row per finished trial, keyed by (experiment, setting key, seed) with a UNIQUE constraint.
Each trial is committed as soon as it finishes (WAL journal), so an interrupted run loses at
most the trials in flight and a rerun skips everything already stored; inserting a trial twice
is a no-op. Traces (best-so-far regret after each evaluation) are stored as zlib-compressed
little-endian float32 bytes: about 4 bytes per evaluation before compression, far less after,
since a best-so-far curve is mostly flat. Named per-trial metrics (planning: success, executed
return) are a JSON object per trial, and so are a task's artifacts (small JSON data such as a
molecule run's best SMILES, drawn by ``lap3 report``).

Several runners may share one file (two ``lap3 bench`` on one ``--db``): each claims a trial
(:meth:`ResultStore.claim`, table ``claims``: trial key, owner id, pid, host, time) in a
``BEGIN IMMEDIATE`` transaction before running it, so they split the work instead of both doing
all of it. A claim whose runner died (same host: its pid is gone) or stopped refreshing it for
:data:`CLAIM_TIMEOUT_S` is stale and may be claimed again, so a killed runner loses nothing.

A file that is not a results database (random bytes, another program's SQLite file, an empty
file) raises :class:`NotAResultsDatabaseError` naming it; nothing in it is changed.
"""

from __future__ import annotations

import contextlib
import json
import os
import socket
import sqlite3
import threading
import time
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from lap3.runner.records import (  # noqa: F401 - re-exported: the store's row type and codec
    TRACE_FORMAT,
    TrialRecord,
    decode_trace,
    encode_trace,
    package_versions,
)
from lap3.space import FloatArray

DEFAULT_DB = "lap3_results.sqlite"
SCHEMA_VERSION = 3
"""2 added ``trials.metrics``, 3 ``trials.artifacts``; older files are upgraded in place when
opened."""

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
    artifacts TEXT NOT NULL DEFAULT '{}',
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
CREATE TABLE IF NOT EXISTS claims (
    experiment TEXT NOT NULL,
    setting_key TEXT NOT NULL,
    seed INTEGER NOT NULL,
    owner TEXT NOT NULL,
    pid INTEGER NOT NULL,
    host TEXT NOT NULL,
    state TEXT NOT NULL,
    updated REAL NOT NULL,
    PRIMARY KEY (experiment, setting_key, seed)
);
"""

CLAIM_TIMEOUT_S = 600.0
"""A running claim not refreshed for this long is stale (its runner is presumed dead); on the
claimer's own host a claim is stale at once when its runner's process is gone."""

HEARTBEAT_S = 15.0
"""How often a runner refreshes its claims (:meth:`ResultStore.keep_claims`)."""

_HOST = socket.gethostname()


class NotAResultsDatabaseError(ValueError):
    """The file exists but is not a lap3 results database (corrupt, foreign or empty)."""

    def __init__(self, path: str, reason: str,
                 hint: str = "pass another --db, or delete the file if nothing in it is needed"
                 ) -> None:
        self.path = path
        super().__init__(f"{path}: not a lap3 results database ({reason}); {hint}")


@dataclass(frozen=True)
class ClaimOwner:
    """Who holds a claim: one per run (:func:`lap3.runner.execute.run_experiment` call)."""

    id: str
    pid: int
    host: str

    @classmethod
    def new(cls) -> ClaimOwner:
        """A fresh owner for this process."""
        return cls(uuid.uuid4().hex, os.getpid(), _HOST)


def _pid_alive(pid: int) -> bool:
    """Whether process ``pid`` of this host is running (a zombie is not)."""
    if os.name == "nt":  # pragma: no cover - no signal 0 there; the heartbeat timeout decides
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # e.g. another user's process
        return True
    try:
        with open(f"/proc/{pid}/stat", "rb") as fh:
            state = fh.read().rsplit(b")", 1)[1].split()[0]
    except (OSError, IndexError):
        return True
    return state not in (b"Z", b"X")


def _claim_is_live(pid: int, host: str, updated: float, now: float) -> bool:
    if now - updated > CLAIM_TIMEOUT_S:
        return False
    return host != _HOST or _pid_alive(pid)


def _create_database(path: Path) -> None:
    """Make a new, initialised database at ``path`` as one complete file: built under a
    temporary name and hard-linked into place, so that a runner opening ``path`` at the same
    moment never sees a half-made (e.g. empty) file. If another runner made it first, theirs
    is kept."""
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex}.tmp")
    try:
        con = sqlite3.connect(tmp)
        try:
            con.execute("PRAGMA journal_mode=WAL")
            with con:
                con.executescript(_SCHEMA)
                con.execute("INSERT OR IGNORE INTO meta VALUES ('schema_version', ?)",
                            (str(SCHEMA_VERSION),))
        finally:
            con.close()
        # FileExistsError: another runner made it first, and theirs is used. Any other OSError:
        # no hard links on this file system, and sqlite creates the file on connect instead.
        with contextlib.suppress(OSError):
            os.link(tmp, path)
    finally:
        for suffix in ("", "-wal", "-shm"):
            with contextlib.suppress(OSError):
                os.unlink(f"{tmp}{suffix}")


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")


class ResultStore:
    """The results database; use as a context manager or call :meth:`close`.

    Args:
        path: Database file (created with its folder when missing); ``":memory:"`` for tests.

    Several processes may share a file: each trial is committed in its own transaction, and
    runners split the work by claiming trials (:meth:`claim`).

    Raises:
        NotAResultsDatabaseError: (a ValueError) when ``path`` is a directory, an empty file,
            or a file that is not a lap3 results database; the file is left as it is.
        ValueError: for a results file of another schema version.
    """

    def __init__(self, path: str | Path = DEFAULT_DB) -> None:
        self.path = str(path)
        if self.path != ":memory:":
            file = Path(self.path)
            if file.is_dir():
                raise NotAResultsDatabaseError(self.path, "it is a directory",
                                               "pass a file name as --db")
            if not file.exists():
                file.parent.mkdir(parents=True, exist_ok=True)
                _create_database(file)
            elif file.stat().st_size == 0:
                raise NotAResultsDatabaseError(  # never written by lap3 (see _create_database)
                    self.path, "the file is empty",
                    "delete it to start a new database there, or pass another --db")
        self._con = sqlite3.connect(self.path, timeout=30.0)
        try:
            with self._guard():
                self._open()
        except BaseException:
            self._con.close()
            raise

    def _open(self) -> None:
        con = self._con
        # The first read, which fails on a non-database; nothing is written before the checks.
        tables = {r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type='table'")}
        if tables and not {"meta", "trials"} <= tables:
            raise NotAResultsDatabaseError(
                self.path, f"its tables are {', '.join(sorted(tables))}, not lap3's")
        con.execute("PRAGMA journal_mode=WAL")
        con.execute("PRAGMA synchronous=NORMAL")
        with con:
            con.executescript(_SCHEMA)
            if not tables:  # a new, empty database
                con.execute("INSERT OR IGNORE INTO meta VALUES ('schema_version', ?)",
                            (str(SCHEMA_VERSION),))
        row = con.execute("SELECT value FROM meta WHERE key='schema_version'").fetchone()
        if row is None or not str(row[0]).isdigit():
            raise NotAResultsDatabaseError(self.path, "no lap3 schema version in it")
        if int(row[0]) in (1, 2):
            self._upgrade()
            row = (SCHEMA_VERSION,)
        if int(row[0]) != SCHEMA_VERSION:
            raise ValueError(f"{self.path}: results schema version {row[0]}, this lap3 reads "
                             f"{SCHEMA_VERSION}; use another --db")

    @contextmanager
    def _guard(self) -> Iterator[None]:
        """Turn SQLite's "file is not a database" / "malformed" errors into
        :class:`NotAResultsDatabaseError` (others, e.g. a locked file, pass through)."""
        try:
            yield
        except sqlite3.DatabaseError as exc:
            if type(exc) is not sqlite3.DatabaseError:
                raise
            raise NotAResultsDatabaseError(self.path, str(exc)) from exc

    def _upgrade(self) -> None:
        with self._tx() as con:
            cols = {r[1] for r in con.execute("PRAGMA table_info(trials)")}
            for col in ("metrics", "artifacts"):
                if col not in cols:
                    con.execute(f"ALTER TABLE trials ADD COLUMN {col} TEXT NOT NULL DEFAULT '{{}}'")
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
        with self._guard(), self._con:
            yield self._con

    def _query(self, sql: str, args: tuple[Any, ...] = ()) -> list[Any]:
        with self._guard():
            return self._con.execute(sql, args).fetchall()

    # -- writing -----------------------------------------------------------------------------
    def add_trial(self, experiment: str, setting_key: str, seed: int, *, row: str, column: str,
                  config: dict[str, Any], value: float | None, regret: float | None, nfev: int,
                  trace: FloatArray, wall_s: float, versions: dict[str, Any] | None = None,
                  metrics: dict[str, float] | None = None,
                  artifacts: dict[str, Any] | None = None) -> bool:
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
                "versions, created, metrics, artifacts) VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?)",
                (experiment, setting_key, int(seed), row, column,
                 json.dumps(config, sort_keys=True), num(value), num(regret), int(nfev),
                 encode_trace(trace), TRACE_FORMAT, float(wall_s),
                 json.dumps(versions if versions is not None else package_versions()),
                 _now(), json.dumps({k: float(v) for k, v in (metrics or {}).items()},
                                    sort_keys=True), json.dumps(artifacts or {}, sort_keys=True)))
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
        cur = self._query("SELECT setting_key, seed FROM trials WHERE experiment=?",
                          (experiment,))
        return {(k, int(s)) for k, s in cur}

    def count(self, experiment: str | None = None) -> int:
        """Number of stored trials (of one experiment, or in all)."""
        if experiment is None:
            return int(self._query("SELECT COUNT(*) FROM trials")[0][0])
        return int(self._query("SELECT COUNT(*) FROM trials WHERE experiment=?",
                               (experiment,))[0][0])

    def experiments(self) -> list[str]:
        """Names of the experiments with stored trials."""
        return [r[0] for r in self._query(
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
               "regret, nfev, trace, trace_format, wall_s, versions, created, metrics, artifacts "
               "FROM trials "
               "WHERE experiment=?")
        args: tuple[Any, ...] = (experiment,)
        if setting_key is not None:
            sql += " AND setting_key=?"
            args += (setting_key,)
        out = []
        for r in self._query(sql + " ORDER BY setting_key, seed", args):
            out.append(TrialRecord(
                experiment=r[0], setting_key=r[1], seed=int(r[2]), row=r[3], column=r[4],
                config=json.loads(r[5]), value=r[6], regret=r[7], nfev=int(r[8]),
                trace=decode_trace(r[9], r[10]) if with_trace else np.empty(0),
                wall_s=float(r[11]), versions=json.loads(r[12]), created=r[13],
                metrics=json.loads(r[14]), artifacts=json.loads(r[15])))
        return out

    def failures(self, experiment: str) -> list[tuple[str, int, str]]:
        """(setting key, seed, error) of recorded failures not since repaired."""
        cur = self._query("SELECT setting_key, seed, error FROM failures "
                          "WHERE experiment=? ORDER BY setting_key, seed", (experiment,))
        return [(k, int(s), e) for k, s, e in cur]

    # -- claims: runners sharing the file split the work -------------------------------------
    def claim(self, experiment: str, setting_key: str, seed: int, owner: ClaimOwner, *,
              since: float) -> str:
        """Claim one trial for ``owner`` (one ``BEGIN IMMEDIATE`` transaction).

        Args:
            experiment, setting_key, seed: The trial.
            owner: The claiming run.
            since: When that run started (``time.time()``): another runner's failure of the
                trial recorded since then is reported, not retried; an older one is retried.

        Returns:
            ``"claimed"``: ``owner`` may run it (it was unclaimed, already ``owner``'s, or its
            claim was stale); ``"done"``: it is stored; ``"running"``: a live other runner has
            it; ``"failed"``: another runner recorded its failure at or after ``since``.
        """
        key = (experiment, setting_key, int(seed))
        now = time.time()
        with self._tx() as con:
            con.execute("BEGIN IMMEDIATE")
            if con.execute("SELECT 1 FROM trials WHERE experiment=? AND setting_key=? AND seed=?",
                           key).fetchone():
                return "done"
            row = con.execute("SELECT owner, pid, host, state, updated FROM claims WHERE "
                              "experiment=? AND setting_key=? AND seed=?", key).fetchone()
            if row is not None and row[0] != owner.id:
                if row[3] == "failed" and float(row[4]) >= since:
                    return "failed"
                if row[3] == "running" and _claim_is_live(int(row[1]), row[2], float(row[4]), now):
                    return "running"
            con.execute("INSERT OR REPLACE INTO claims VALUES (?,?,?,?,?,?,'running',?)",
                        (*key, owner.id, owner.pid, owner.host, now))
            return "claimed"

    def release(self, experiment: str, setting_key: str, seed: int, owner: ClaimOwner, *,
                failed: bool = False) -> None:
        """Drop ``owner``'s claim of a trial it stored, or (``failed=True``) mark it failed,
        so that runners waiting on it report the failure instead of retrying it."""
        key = (experiment, setting_key, int(seed), owner.id)
        where = "experiment=? AND setting_key=? AND seed=? AND owner=?"
        with self._tx() as con:
            if failed:
                con.execute(f"UPDATE claims SET state='failed', updated=? WHERE {where}",
                            (time.time(), *key))
            else:
                con.execute(f"DELETE FROM claims WHERE {where}", key)

    def claimed(self, experiment: str) -> dict[tuple[str, int], tuple[str, str]]:
        """(setting key, seed) -> (owner id, state) of the claims of an experiment."""
        return {(k, int(s)): (o, st) for k, s, o, st in self._query(
            "SELECT setting_key, seed, owner, state FROM claims WHERE experiment=?",
            (experiment,))}

    @contextmanager
    def keep_claims(self, owner: ClaimOwner, every: float = HEARTBEAT_S) -> Iterator[None]:
        """While the block runs, refresh ``owner``'s running claims every ``every`` seconds
        (from a thread with its own connection, so a long trial keeps its claim); when it ends,
        normally or not, drop them: what was left unfinished is claimable again at once."""
        stop = threading.Event()

        def beat() -> None:
            con = sqlite3.connect(self.path, timeout=30.0)
            try:
                while not stop.wait(every):
                    with contextlib.suppress(sqlite3.Error), con:
                        con.execute("UPDATE claims SET updated=? WHERE owner=? AND "
                                    "state='running'", (time.time(), owner.id))
            finally:
                con.close()

        thread = None
        if self.path != ":memory:":
            thread = threading.Thread(target=beat, name="lap3-claims", daemon=True)
            thread.start()
        try:
            yield
        finally:
            stop.set()
            if thread is not None:
                thread.join()
            with contextlib.suppress(sqlite3.Error, ValueError):  # else they go stale
                with self._tx() as con:
                    con.execute("DELETE FROM claims WHERE owner=? AND state='running'",
                                (owner.id,))
