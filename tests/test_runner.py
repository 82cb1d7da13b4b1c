"""The experiment runner: registry, SQLite store, resume, parallel determinism, report, plots."""

from __future__ import annotations

import dataclasses
import math
import sqlite3
import sys
from pathlib import Path

import numpy as np
import pytest

from lap3.runner import (
    Experiment,
    Reference,
    ResultStore,
    Setting,
    available_experiments,
    format_table,
    get_experiment,
    register_experiment,
    register_task_family,
    run_experiment,
    summarize,
    write_csv,
    write_plots,
)
from lap3.runner.execute import Failure, Job, pending_jobs, run_trial
from lap3.runner.experiments import grid
from lap3.runner.report import MissingDependencyError
from lap3.runner.store import decode_trace, encode_trace
from lap3.space import Space
from lap3.tasks import make_task


# -- a tiny task family and experiment (module level: spawned workers re-import this module) --
@dataclasses.dataclass(frozen=True)
class ToyTask:
    """(x - 0.5)^2 summed, on [-1, 2]^d; "boom" raises on every evaluation."""

    name: str
    dim: int
    optimum: float = 0.0

    @property
    def space(self) -> Space:
        return Space.box(-1.0, 2.0, dim=self.dim)

    def __call__(self, X: np.ndarray) -> np.ndarray:
        if self.name == "boom":
            raise RuntimeError("boom: this task always fails")
        return ((np.asarray(X) - 0.5) ** 2).sum(axis=1)


def toy_names() -> list[str]:
    return ["toy", "boom"]


def make_toy(name: str, dim: int = 2) -> ToyTask:
    return ToyTask(name, dim)


register_task_family("toy", toy_names, make_toy)

TOY = register_experiment(Experiment(
    name="test-toy",
    description="toy quadratic, two sizes",
    settings=grid([("RS", "random", {}), ("CMA-ES", "cmaes", {})],
                  [("Toy-2D", "toy", {"dim": 2}, 30), ("Toy-4D", "toy", {"dim": 4}, 40)]),
    trials=3,
    reference=(Reference("RS", "Toy-2D", 1.23, 0.45),),
    source="made up",
), replace=True)

BOOM = register_experiment(Experiment(
    name="test-boom",
    description="one cell that always fails",
    settings=grid([("RS", "random", {})],
                  [("Toy-2D", "toy", {"dim": 2}, 20), ("Boom", "boom", {"dim": 2}, 20)]),
    trials=2,
), replace=True)


def _rows(store: ResultStore, name: str) -> dict[tuple[str, int], tuple[float, list[float]]]:
    return {(r.setting_key, r.seed): (r.value, r.trace.tolist()) for r in store.records(name)}


# -- registry ---------------------------------------------------------------------------------
def test_synthetic_experiment_layout() -> None:
    exp = get_experiment("synthetic")
    assert exp.rows == ["LaP3", "LaMCTS", "CMA-ES", "CEM", "RS", "VOO"]
    assert exp.columns == ["Ackley-20D", "Levy-20D", "Ackley-100D", "Levy-100D",
                           "Rastrigin-20D", "Rosenbrock-20D"]
    assert exp.trials == 10
    assert {s.method for s in exp.settings} == {"lap3", "lamcts", "cmaes", "cem", "random", "voo"}
    lev = exp.setting("LaP3", "Levy-100D")
    assert lev is not None and lev.budget == 10000 and dict(lev.task_kwargs) == {"dim": 100}
    assert exp.setting("RS", "Ackley-20D").budget == 1000  # type: ignore[union-attr]
    ref = exp.reference_for("LaP3", "Levy-100D")
    assert ref is not None and (ref.mean, ref.se) == (11.95, 3.56)
    assert exp.reference_for("LaMCTS", "Ackley-20D") == Reference("LaMCTS", "Ackley-20D",
                                                                  0.48, 0.03)
    assert len(exp.reference) == 8
    small = get_experiment("synthetic-small")
    assert small.trials == 3 and all(s.budget == 300 for s in small.settings)
    assert {"synthetic", "synthetic-small", "test-toy"} <= set(available_experiments())


def test_unknown_names_raise_with_choices() -> None:
    with pytest.raises(ValueError, match="unknown experiment 'nope'.*synthetic"):
        get_experiment("nope")
    with pytest.raises(ValueError, match="unknown task 'nope'.*ackley"):
        make_task("nope", dim=2)
    with pytest.raises(ValueError, match="unknown task 'zzz'; choose from"):
        make_task("zzz", dim=2)
    # a near miss, or the right name in the wrong case, is named first
    with pytest.raises(ValueError, match=r"unknown task 'mazes3' \(did you mean 'MazeS3'\?\)"):
        make_task("mazes3")
    with pytest.raises(ValueError, match=r"'HALFCHEETAH' \(did you mean 'halfcheetah'\?\)"):
        make_task("HALFCHEETAH")
    with pytest.raises(ValueError, match=r"'levi' \(did you mean 'levy'\?\); choose from"):
        make_task("levi", dim=2)
    with pytest.raises(ValueError, match="methods: 'nope' not in experiment"):
        TOY.select(methods=["nope"])


def test_select_and_setting_keys() -> None:
    rs = TOY.select(methods=["random"])
    assert rs.rows == ["RS"] and len(rs.settings) == 2
    assert TOY.select(methods=["rs"], tasks=["Toy-4D"]).settings == (TOY.setting("RS", "Toy-4D"),)
    s = Setting("toy", {"dim": 2}, "random", {"b": [1, 2], "a": 1.5}, 10, "r", "c")  # type: ignore[arg-type]
    assert s.options == (("a", 1.5), ("b", (1, 2)))
    assert s.key == Setting("toy", (("dim", 2),), "random", (("b", [1, 2]), ("a", 1.5)), 10,
                            "other", "labels").key
    hash(s)
    with pytest.raises(TypeError, match="JSON"):
        Setting("toy", (), "random", (("f", object()),), 10, "r", "c")
    with pytest.raises(ValueError, match="budget"):
        Setting("toy", (), "random", (), 0, "r", "c")


def test_make_task_synthetic() -> None:
    task = make_task("ackley", dim=5)
    assert task.space.dim == 5 and task.optimum == 0.0
    assert task(np.zeros((3, 5))).shape == (3,)


# -- store ------------------------------------------------------------------------------------
def test_store_unique_and_trace_roundtrip(tmp_path: Path) -> None:
    trace = np.array([3.0, 2.5, 2.5, 1e-7, 1e-7])
    assert np.allclose(decode_trace(encode_trace(trace)), trace, rtol=1e-6)
    path = tmp_path / "sub" / "r.sqlite"
    kw = dict(row="RS", column="C", config={"seed": 0}, value=1.0, regret=1.0, nfev=5,
              trace=trace, wall_s=0.1)
    with ResultStore(path) as st:
        assert st.add_trial("e", "k", 0, **kw) is True  # type: ignore[arg-type]
        assert st.add_trial("e", "k", 0, **kw) is False  # type: ignore[arg-type]
        assert st.add_trial("e", "k", 1, **kw) is True  # type: ignore[arg-type]
        assert st.count("e") == 2 and st.finished("e") == {("k", 0), ("k", 1)}
        st.add_failure("e", "k", 2, "RuntimeError: x")
        assert st.failures("e") == [("k", 2, "RuntimeError: x")]
        st.add_trial("e", "k", 2, **kw)  # type: ignore[arg-type]
        assert st.failures("e") == []
        rec = st.records("e")[0]
        assert set(rec.versions) == {"lap3", "numpy", "scipy", "sklearn", "cma", "rdkit"}
        assert rec.config == {"seed": 0} and rec.nfev == 5
    con = sqlite3.connect(path)
    assert con.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    with pytest.raises(sqlite3.IntegrityError):
        con.execute("INSERT INTO trials (experiment, setting_key, seed, row_label, column_label,"
                    " config, nfev, trace, trace_format, wall_s, versions, created) "
                    "SELECT experiment, setting_key, seed, row_label, column_label, config, "
                    "nfev, trace, trace_format, wall_s, versions, created FROM trials LIMIT 1")
    con.close()


# -- execution --------------------------------------------------------------------------------
def test_run_trial_regret_and_trace() -> None:
    out = run_trial(Job(TOY.setting("RS", "Toy-2D"), 0))  # type: ignore[arg-type]
    assert out.nfev == 30 and out.trace.shape == (30,)
    assert out.regret == out.value == out.trace[-1] and np.all(np.diff(out.trace) <= 0)


def test_resume_after_interrupt_and_parallel_equals_serial(tmp_path: Path) -> None:
    n_total = len(TOY.settings) * TOY.trials
    with ResultStore(tmp_path / "serial.sqlite") as st:
        s = run_experiment(TOY, st, workers=1)
        assert (s.completed, s.skipped, s.failures) == (n_total, 0, [])
        serial = _rows(st, TOY.name)

    class Stop(KeyboardInterrupt):
        pass

    seen = []

    def stop_after_two(out: object) -> None:
        seen.append(out)
        if len(seen) == 2:
            raise Stop

    with ResultStore(tmp_path / "par.sqlite") as st:
        with pytest.raises(Stop):
            run_experiment(TOY, st, workers=2, on_result=stop_after_two)
        assert st.count(TOY.name) == 2  # what finished is committed, nothing else
        s = run_experiment(TOY, st, workers=2)
        assert (s.skipped, s.completed, s.total) == (2, n_total - 2, n_total)
        again = run_experiment(TOY, st, workers=2)
        assert (again.skipped, again.completed) == (n_total, 0)
        assert st.count(TOY.name) == n_total == len(st.finished(TOY.name))
        parallel = _rows(st, TOY.name)
    assert parallel == serial


def test_more_trials_extends_and_subset_resumes(tmp_path: Path) -> None:
    exp = TOY.select(methods=["random"])
    with ResultStore(tmp_path / "r.sqlite") as st:
        run_experiment(exp, st, trials=1, workers=1)
        assert st.count(exp.name) == 2
        jobs, total = pending_jobs(exp, st, trials=3)
        assert total == 6 and sorted(j.seed for j in jobs) == [1, 1, 2, 2]
        assert jobs[0].setting.budget == 40  # largest budget first
        s = run_experiment(exp, st, trials=3, workers=1)
        assert (s.skipped, s.completed) == (2, 4)
        assert sorted(st.finished(exp.name)) == sorted((x.key, i) for x in exp.settings
                                                       for i in range(3))


def test_failures_are_recorded_and_others_kept(tmp_path: Path) -> None:
    with ResultStore(tmp_path / "r.sqlite") as st:
        s = run_experiment(BOOM, st, workers=1)
        assert s.completed == 2 and len(s.failures) == 2 and not s.ok
        f = s.failures[0]
        assert isinstance(f, Failure) and "boom: this task always fails" in f.error
        assert "Traceback" in f.detail and "Boom, seed" in f.describe()
        assert st.count(BOOM.name) == 2 and len(st.failures(BOOM.name)) == 2
        assert "2 trial(s) failed" in format_table(BOOM, st)
        s = run_experiment(BOOM, st, workers=1)  # failures are retried, successes are not
        assert (s.skipped, len(s.failures)) == (2, 2)


def test_validation_before_running(tmp_path: Path) -> None:
    bad = Experiment("test-bad", "unknown method", grid(
        [("X", "no-such-method", {})], [("Toy-2D", "toy", {"dim": 2}, 10)]), trials=1)
    opt = Experiment("test-badopt", "bad option", grid(
        [("RS", "random", {"cp": 1.0})], [("Toy-2D", "toy", {"dim": 2}, 10)]), trials=1)
    with ResultStore(tmp_path / "r.sqlite") as st:
        with pytest.raises(ValueError, match="no-such-method not registered"):
            run_experiment(bad, st, workers=1)
        with pytest.raises(ValueError, match="RS on Toy-2D: method random: unknown option"):
            run_experiment(opt, st, workers=1)
        with pytest.raises(ValueError, match="workers"):
            run_experiment(TOY, st, workers=0)
        assert st.count() == 0


# -- report -----------------------------------------------------------------------------------
@pytest.fixture
def toy_store(tmp_path: Path) -> ResultStore:
    st = ResultStore(tmp_path / "toy.sqlite")
    run_experiment(TOY.select(tasks=["Toy-2D"]), st, workers=1)
    run_experiment(TOY.select(methods=["random"], tasks=["Toy-4D"]), st, trials=2, workers=1)
    yield st  # type: ignore[misc]
    st.close()


def test_report_table(toy_store: ResultStore) -> None:
    text = format_table(TOY, toy_store)
    stats = summarize(TOY, toy_store)
    scores = [r.regret for r in toy_store.records(TOY.name)
              if r.setting_key == TOY.setting("RS", "Toy-2D").key]  # type: ignore[union-attr]
    st = stats[("RS", "Toy-2D")]
    assert st.n == 3 and math.isclose(st.mean, float(np.mean(scores)))
    assert math.isclose(st.se, float(np.std(scores, ddof=1) / math.sqrt(3)))
    lines = text.splitlines()
    rs = next(line for line in lines if line.startswith("RS"))
    assert f"{st.mean:.3g} ± {st.se:.2g}" in rs and "[n=2]" in rs  # Toy-4D has 2 of 3 trials
    assert any(line.startswith("  (paper)") and "1.23 ± 0.45" in line for line in lines)
    cma = next(line for line in lines if line.startswith("CMA-ES"))
    assert cma.rstrip().endswith("—")  # CMA-ES on Toy-4D not run yet
    for heading in ("Final regret, mean ± s.e.", "Median final regret",
                    "Median wall seconds per trial", "Toy-2D", "Toy-4D"):
        assert heading in text
    assert "8 trials stored" in text


def test_plots_and_csv(toy_store: ResultStore, tmp_path: Path) -> None:
    paths = write_plots(TOY, toy_store, tmp_path / "plots")
    assert [p.name for p in paths] == ["toy-2d.png", "toy-4d.png"]
    for p in paths:
        data = p.read_bytes()
        assert data.startswith(b"\x89PNG") and len(data) > 5000
    n = write_csv(TOY, toy_store, tmp_path / "out" / "t.csv")
    lines = (tmp_path / "out" / "t.csv").read_text().splitlines()
    assert n == 8 and len(lines) == 9 and lines[0].startswith("experiment,row,column,task")


def test_plots_need_matplotlib(toy_store: ResultStore, tmp_path: Path,
                               monkeypatch: pytest.MonkeyPatch) -> None:
    for mod in ("matplotlib", "matplotlib.figure", "matplotlib.backends.backend_agg"):
        monkeypatch.setitem(sys.modules, mod, None)
    with pytest.raises(MissingDependencyError, match=r"pip install lap3\[plots\]"):
        write_plots(TOY, toy_store, tmp_path)
