"""Bad output paths, bad ``-o`` values and corrupt databases are one-line errors before any work;
runners sharing a database split the trials between them; a killed runner loses nothing."""

from __future__ import annotations

import dataclasses
import os
import signal
import sqlite3
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from lap3.cli_args import MAX_SIZE, UsageError, check_output, typed_options
from lap3.runner import Experiment, ResultStore, register_experiment, run_experiment
from lap3.runner.experiments import grid
from lap3.runner.store import ClaimOwner, NotAResultsDatabaseError
from lap3.space import Space
from lap3.tasks.registry import register_task_family
from tests.test_cli import assert_user_error, run
from tests.test_runner import TOY  # noqa: F401  (registers the toy tasks/experiments)

ROOT = Path(__file__).resolve().parents[1]
LOG_VAR = "LAP3_TEST_TRIAL_LOG"


# -- a slow toy family: each trial sleeps once and logs that it ran ---------------------------
@dataclasses.dataclass
class SlowTask:
    """(x - 0.5)^2 summed; the first evaluation sleeps and appends "pid dim seed" to the file
    named by $LAP3_TEST_TRIAL_LOG (one line per trial run)."""

    name: str
    dim: int
    seed: int
    optimum: float = 0.0
    started: bool = dataclasses.field(default=False, compare=False)

    @property
    def space(self) -> Space:
        return Space.box(-1.0, 2.0, dim=self.dim)

    def __call__(self, X: np.ndarray) -> np.ndarray:
        if not self.started:
            self.started = True
            log = os.environ.get(LOG_VAR)
            if log:
                with open(log, "a") as fh:
                    fh.write(f"{os.getpid()} {self.dim} {self.seed}\n")
            time.sleep(float(os.environ.get("LAP3_TEST_SLEEP", "0.3")))
        return ((np.asarray(X) - 0.5) ** 2).sum(axis=1)


def slow_names() -> list[str]:
    return ["slowtoy"]


def make_slow(name: str, dim: int = 2, seed: int = 0) -> SlowTask:
    return SlowTask(name, dim, seed)


register_task_family("slowtoy", slow_names, make_slow, seeded=True)

SLOW = register_experiment(Experiment(
    name="test-slow",
    description="slow toy quadratic (each trial sleeps), two sizes",
    settings=grid([("RS", "random", {})],
                  [("Slow-2D", "slowtoy", {"dim": 2}, 5), ("Slow-3D", "slowtoy", {"dim": 3}, 5)]),
    trials=5,
), replace=True)
N_SLOW = len(SLOW.settings) * SLOW.trials


def _runs(log: Path) -> Counter[tuple[str, str]]:
    """(dim, seed) -> how many times that trial ran."""
    lines = log.read_text().split("\n") if log.exists() else []
    return Counter((d, s) for _, d, s in (ln.split() for ln in lines if ln.strip()))


def barrier() -> None:
    """In a :func:`_bench` process: say "ready", then wait for "go" (both in $LAP3_TEST_BARRIER),
    so that runners start their work together however long their imports take."""
    folder = os.environ.get("LAP3_TEST_BARRIER")
    if folder:
        (Path(folder) / f"ready-{os.getpid()}").touch()
        deadline = time.time() + 300
        while not (Path(folder) / "go").exists() and time.time() < deadline:
            time.sleep(0.05)


def _bench(db: Path, log: Path, sleep: float, barrier: Path | None = None
           ) -> subprocess.Popen[str]:
    """``lap3 bench test-slow --workers 1`` in a fresh process."""
    env = {**os.environ, LOG_VAR: str(log), "LAP3_TEST_SLEEP": str(sleep),
           "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    if barrier is not None:
        env["LAP3_TEST_BARRIER"] = str(barrier)
    code = ("import sys, tests.test_cli_robustness as t; t.barrier(); from lap3.cli import main; "
            "sys.exit(main(sys.argv[1:]))")
    return subprocess.Popen([sys.executable, "-c", code, "bench", "test-slow", "--workers", "1",
                             "--db", str(db), "--no-progress"], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


# -- 1. output paths are checked before any work ----------------------------------------------
def _unwritable_dir(tmp_path: Path) -> Path:
    """A directory nobody may create files in (root ignores mode bits: use /proc then)."""
    if os.geteuid() != 0:
        d = tmp_path / "ro"
        d.mkdir()
        d.chmod(0o500)
        return d
    if not Path("/proc/self").is_dir():
        pytest.skip("running as root without /proc: no unwritable directory to try")
    return Path("/proc")


def test_check_output_refuses_what_cannot_be_written(tmp_path: Path) -> None:
    (tmp_path / "file.txt").write_text("x")
    ro = _unwritable_dir(tmp_path)
    cases = [
        (dict(path=tmp_path), "it is a directory"),
        (dict(path=tmp_path / "file.txt", directory=True), "not a directory"),
        (dict(path=tmp_path / "file.txt" / "x.png"), "file.txt is not a directory"),
        (dict(path=ro / "sub" / "x.csv"), "not writable"),
        (dict(path=ro / "plots", directory=True), "not writable"),
        (dict(path=tmp_path / "maze.xyz", picture=True), "unknown picture type .xyz"),
        (dict(path=""), "empty path"),
    ]
    for kw, needle in cases:
        with pytest.raises(UsageError, match="--out: ") as info:
            check_output("--out", **kw)  # type: ignore[arg-type]
        assert needle in str(info.value), (kw, info.value)
    check_output("--out", None)
    check_output("--out", tmp_path / "new" / "deeper" / "x.png", picture=True)  # made on write
    check_output("--out", tmp_path / "plots", directory=True)
    check_output("--out", tmp_path / "file.txt")
    assert not (tmp_path / "new").exists()  # checking writes nothing


def test_bench_bad_db_path_fails_before_running(capsys: pytest.CaptureFixture[str],
                                                tmp_path: Path,
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    ran: list[object] = []
    monkeypatch.setattr("lap3.cli.run_experiment", lambda *a, **k: ran.append(a))
    (tmp_path / "file.txt").write_text("x")
    for db, needle in [(tmp_path, "it is a directory"),
                       (tmp_path / "file.txt" / "r.sqlite", "is not a directory"),
                       (_unwritable_dir(tmp_path) / "r.sqlite", "not writable")]:
        code, out, err = run(capsys, "bench", "test-toy", "--db", str(db), "--no-progress")
        assert_user_error(code, err, "--db: cannot write", str(db), needle)
        assert out == ""
    assert ran == []


def test_report_bad_outputs_fail_before_the_table(capsys: pytest.CaptureFixture[str],
                                                  tmp_path: Path) -> None:
    db = tmp_path / "r.sqlite"
    with ResultStore(db) as st:
        run_experiment(TOY.select(methods=["random"]), st, trials=1, workers=1)
    (tmp_path / "file.txt").write_text("x")
    for argv, needle in [(["--csv", str(tmp_path)], "--csv: cannot write"),
                         (["--csv", str(db)], "--csv: " + str(db) + " is the results database"),
                         (["--out", str(tmp_path / "file.txt")], "--out: cannot write"),
                         (["--no-plots", "--csv", str(tmp_path / "file.txt" / "t.csv")],
                          "is not a directory")]:
        code, out, err = run(capsys, "report", "test-toy", "--db", str(db), *argv)
        assert_user_error(code, err, needle)
        assert out == ""  # not even the table: nothing ran
    with ResultStore(db) as st:
        assert st.count(TOY.name) == 2  # the database is untouched


@pytest.mark.parametrize(("out", "needle"), [(".", "it is a directory"),
                                             ("maze.xyz", "unknown picture type .xyz")])
def test_plan_bad_out_fails_before_planning(capsys: pytest.CaptureFixture[str], tmp_path: Path,
                                            monkeypatch: pytest.MonkeyPatch, out: str,
                                            needle: str) -> None:
    import lap3.planning.episode as episode

    def no_planning(*args: object, **kwargs: object) -> None:
        raise AssertionError("planned although --out is bad")

    monkeypatch.setattr(episode, "run_episode", no_planning)
    monkeypatch.chdir(tmp_path)
    code, stdout, err = run(capsys, "plan", "MazeS3", "--budget", "20", "--out", out)
    assert_user_error(code, err, "--out: cannot write", needle)
    assert stdout == ""


# -- 2. -o values are checked against the method's Config field types -------------------------
@pytest.mark.parametrize(("argv", "needles"), [
    (["--method", "lap3", "-o", "latent_dim=abc"],
     ["-o latent_dim=abc", "method lap3", "an integer or null", "latent_dim"]),
    (["--method", "lap3", "-o", "n_init=2.5"], ["n_init=2.5", "an integer"]),
    (["--method", "lap3", "-o", "popsize=1e30"], ["popsize=1e+30", f"at most {MAX_SIZE}"]),
    (["--method", "cmaes", "-o", f"popsize={10**30}"], ["popsize", f"at most {MAX_SIZE}"]),
    (["--method", "cem", "-o", "popsize=500"], ["popsize=500", "budget (100 evaluations"]),
    (["--method", "lap3", "-o", "cp=abc"], ["cp=abc", "method lap3 expects a number"]),
    (["--method", "lap3", "-o", "normalize=1"], ["normalize=1", "true or false"]),
    (["--method", "cem", "-o", "popsize=null"], ["popsize=null", "an integer for popsize"]),
    (["--dim", str(10 * MAX_SIZE)], ["--dim", f"at most {MAX_SIZE}"]),
])
def test_bad_option_values_are_one_line(capsys: pytest.CaptureFixture[str], argv: list[str],
                                        needles: list[str]) -> None:
    code, out, err = run(capsys, "minimize", "ackley", "--dim", "2", "--budget", "100", *argv)
    assert_user_error(code, err, *needles)
    assert out == ""


def test_typed_options_convert_to_the_field_types() -> None:
    got = typed_options("lap3", [("popsize", 1e3), ("cp", 1), ("latent_dim", None),
                                 ("latent", 5), ("normalize", False), ("action_corr", "x")],
                        budget=2000)
    assert got == [("popsize", 1000), ("cp", 1.0), ("latent_dim", None), ("latent", "5"),
                   ("normalize", False), ("action_corr", "x")]  # not a Config field: as given
    assert isinstance(got[0][1], int) and isinstance(got[1][1], float)
    assert typed_options("lap3", None) == []


def test_plan_bad_option_fails_before_planning(capsys: pytest.CaptureFixture[str],
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    import lap3.planning.episode as episode

    monkeypatch.setattr(episode, "run_episode", lambda *a, **k: pytest.fail("planned"))
    code, out, err = run(capsys, "plan", "MazeS3", "--budget", "20", "-o", "latent_dim=abc")
    assert_user_error(code, err, "latent_dim=abc", "method lap3", "an integer")
    code, out, err = run(capsys, "plan", "MazeS3", "--budget", "20", "--batch-size",
                         str(MAX_SIZE + 1))
    assert_user_error(code, err, "--batch-size", f"at most {MAX_SIZE}")


# -- 3. a file that is not a results database --------------------------------------------------
def _not_databases(tmp_path: Path) -> dict[str, tuple[Path, str]]:
    junk = tmp_path / "junk.sqlite"
    junk.write_bytes(np.random.default_rng(0).bytes(20000))
    empty = tmp_path / "empty.sqlite"
    empty.touch()
    foreign = tmp_path / "foreign.sqlite"
    con = sqlite3.connect(foreign)
    con.execute("CREATE TABLE notes (a TEXT)")
    con.commit()
    con.close()
    torn = tmp_path / "torn.sqlite"
    with ResultStore(torn) as st:
        for seed in range(100):
            st.add_trial("e", "k", seed, row="r", column="c", config={}, value=1.0, regret=None,
                         nfev=50, trace=np.random.default_rng(seed).random(50), wall_s=0.1)
    data = bytearray(torn.read_bytes())
    data[4096:] = np.random.default_rng(1).bytes(len(data) - 4096)  # keep the header page
    torn.write_bytes(bytes(data))
    return {"junk": (junk, "file is not a database"), "empty": (empty, "the file is empty"),
            "foreign": (foreign, "not lap3's"), "torn": (torn, "malformed")}


def test_store_refuses_what_is_not_a_results_database(tmp_path: Path) -> None:
    for name, (path, why) in _not_databases(tmp_path).items():
        before = path.read_bytes()
        with pytest.raises(NotAResultsDatabaseError) as info:
            with ResultStore(path) as st:
                st.records("e")  # a torn file fails on the pages it reads
        msg = str(info.value)
        assert isinstance(info.value, ValueError) and str(path) in msg, name
        assert "not a lap3 results database" in msg and why in msg, msg
        assert path.read_bytes() == before, name  # left as it was
    assert "delete it" in str(pytest.raises(ValueError, ResultStore, tmp_path / "empty.sqlite")
                               .value)


def test_cli_refuses_what_is_not_a_results_database(capsys: pytest.CaptureFixture[str],
                                                    tmp_path: Path) -> None:
    for path, why in _not_databases(tmp_path).values():
        for argv in (["bench", "test-toy", "--methods", "random", "--trials", "1",
                      "--workers", "1", "--no-progress"], ["report", "test-toy", "--no-plots"]):
            code, out, err = run(capsys, *argv, "--db", str(path))
            assert_user_error(code, err, str(path), "not a lap3 results database", why)


def test_new_database_appears_complete(tmp_path: Path) -> None:
    """A new file is made under another name and linked into place: never seen empty."""
    path = tmp_path / "sub" / "new.sqlite"
    with ResultStore(path) as st:
        assert st.count() == 0
    assert sorted(p.name for p in path.parent.iterdir()) == ["new.sqlite"]
    with ResultStore(path) as st:
        assert st.count() == 0


# -- 4. runners sharing a database claim trials ------------------------------------------------
def test_claims(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import lap3.runner.store as store_mod

    me, other = ClaimOwner.new(), ClaimOwner.new()
    elsewhere = ClaimOwner("remote", 12345, "another-host")
    t0 = time.time()
    with ResultStore(tmp_path / "r.sqlite") as st:
        assert st.claim("e", "k", 0, me, since=t0) == "claimed"
        assert st.claim("e", "k", 0, me, since=t0) == "claimed"  # ours already
        assert st.claim("e", "k", 0, other, since=t0) == "running"
        st.add_trial("e", "k", 0, row="r", column="c", config={}, value=1.0, regret=None,
                     nfev=1, trace=np.zeros(1), wall_s=0.1)
        st.release("e", "k", 0, me)
        assert st.claim("e", "k", 0, other, since=t0) == "done"
        # failed elsewhere during this run: reported, not retried; failed before it: retried
        assert st.claim("e", "k", 1, me, since=t0) == "claimed"
        st.release("e", "k", 1, me, failed=True)
        assert st.claim("e", "k", 1, other, since=t0) == "failed"
        assert st.claim("e", "k", 1, other, since=time.time() + 1) == "claimed"
        # a claim of a dead process on this host is stale at once
        dead = subprocess.Popen([sys.executable, "-c", "pass"])
        dead.wait()
        ghost = ClaimOwner("ghost", dead.pid, me.host)
        assert st.claim("e", "k", 2, ghost, since=t0) == "claimed"
        assert st.claim("e", "k", 2, me, since=t0) == "claimed"
        # another host's claim: live until its heartbeat is CLAIM_TIMEOUT_S old
        assert st.claim("e", "k", 3, elsewhere, since=t0) == "claimed"
        assert st.claim("e", "k", 3, me, since=t0) == "running"
        monkeypatch.setattr(store_mod, "CLAIM_TIMEOUT_S", 0.0)
        time.sleep(0.01)
        assert st.claim("e", "k", 3, me, since=t0) == "claimed"
        monkeypatch.setattr(store_mod, "CLAIM_TIMEOUT_S", 600.0)
        # the heartbeat keeps claims fresh; leaving the block drops the running ones
        assert st.claim("e", "k", 4, other, since=t0) == "claimed"
        with st.keep_claims(other, every=0.05):
            stamp = st._query("SELECT updated FROM claims WHERE seed=4")[0][0]
            time.sleep(0.3)
            assert st._query("SELECT updated FROM claims WHERE seed=4")[0][0] > stamp
        assert set(st.claimed("e")) == {("k", 2), ("k", 3)}  # ours; other's running ones gone


def test_two_runners_in_threads_split_the_work(tmp_path: Path,
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    import threading

    log = tmp_path / "runs.log"
    monkeypatch.setenv(LOG_VAR, str(log))
    monkeypatch.setenv("LAP3_TEST_SLEEP", "0.1")
    db = tmp_path / "r.sqlite"
    summaries = []

    def runner() -> None:
        with ResultStore(db) as st:  # one connection each
            summaries.append(run_experiment(SLOW, st, workers=1))

    threads = [threading.Thread(target=runner) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    runs = _runs(log)
    assert sum(runs.values()) == len(runs) == N_SLOW  # every trial ran once
    assert sorted(s.completed for s in summaries) != [0, N_SLOW]  # both did some
    for s in summaries:
        assert s.ok and s.completed + s.shared + s.skipped == N_SLOW
    with ResultStore(db) as st:
        assert st.count(SLOW.name) == N_SLOW and st.claimed(SLOW.name) == {}


def test_two_bench_processes_share_one_database(tmp_path: Path) -> None:
    db, log, gate = tmp_path / "r.sqlite", tmp_path / "runs.log", tmp_path / "gate"
    gate.mkdir()
    procs = [_bench(db, log, sleep=0.5, barrier=gate) for _ in range(2)]
    deadline = time.time() + 300
    while len(list(gate.glob("ready-*"))) < 2 and time.time() < deadline:
        assert all(p.poll() is None for p in procs), [p.communicate() for p in procs]
        time.sleep(0.1)
    (gate / "go").touch()
    outs = [p.communicate(timeout=300) for p in procs]
    for p, (out, err) in zip(procs, outs, strict=True):
        assert p.returncode == 0, err
        assert f"{N_SLOW} trials stored" in out  # each prints the whole table
    runs = _runs(log)
    assert sum(runs.values()) == len(runs) == N_SLOW, runs  # none twice, none left out
    assert len({ln.split()[0] for ln in log.read_text().splitlines()}) == 2  # both worked
    assert all("run by another lap3" in err for _, err in outs)
    with ResultStore(db) as st:
        keys = [(r.setting_key, r.seed) for r in st.records(SLOW.name)]
        assert len(keys) == len(set(keys)) == N_SLOW


def test_killed_bench_loses_and_duplicates_nothing(tmp_path: Path,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    db, log = tmp_path / "r.sqlite", tmp_path / "runs.log"
    proc = _bench(db, log, sleep=1.0)
    deadline = time.time() + 120
    while time.time() < deadline and proc.poll() is None:
        if db.exists():
            with ResultStore(db) as st:
                if st.count(SLOW.name) >= 2:
                    break
        time.sleep(0.2)
    assert proc.poll() is None, proc.communicate()
    proc.send_signal(signal.SIGKILL)
    proc.communicate()  # reaped: its pid is gone, so its claim is stale at once
    ran_before = sum(_runs(log).values())
    with ResultStore(db) as st:
        stored = st.count(SLOW.name)
        in_flight = ran_before - stored  # started, not stored (0 if killed between trials)
        assert in_flight in (0, 1) and len(st.claimed(SLOW.name)) <= 1
        monkeypatch.setenv(LOG_VAR, str(log))
        monkeypatch.setenv("LAP3_TEST_SLEEP", "0")
        s = run_experiment(SLOW, st, workers=1)
        assert s.ok and (s.skipped, s.completed) == (stored, N_SLOW - stored)
        keys = [(r.setting_key, r.seed) for r in st.records(SLOW.name)]
        assert len(keys) == len(set(keys)) == N_SLOW and st.claimed(SLOW.name) == {}
    runs = _runs(log)
    assert len(runs) == N_SLOW and sum(runs.values()) == N_SLOW + in_flight  # killed one twice


# -- 5. ------------------------------------------------------------------------------------------
def test_report_has_no_print_table() -> None:
    """The unused ``print_table`` wrapper is gone: callers print :func:`format_table`."""
    import lap3.runner.report as report

    assert not hasattr(report, "print_table") and callable(report.format_table)
