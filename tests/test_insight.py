"""Re-running stored trials (``lap3.runner.rerun``) and the ``lap3 report --insight`` pictures:
the re-run reproduces the stored value exactly, the PNGs are real pictures, a tampered record
warns instead of crashing, slow trials are skipped."""

from __future__ import annotations

import dataclasses
import sqlite3
import sys
from pathlib import Path

import numpy as np
import pytest

from lap3.cli import main
from lap3.runner import Experiment, ResultStore, register_experiment, run_experiment
from lap3.runner.experiments import grid
from lap3.runner.insight import insight_records, subsample, write_insight
from lap3.runner.report import MissingDependencyError
from lap3.runner.rerun import (
    RerunMismatchWarning,
    is_partition_method,
    job_from_record,
    rerun_trial,
)

pytest.importorskip("matplotlib")

_SMALL = {"n_init": 20, "leaf_size": 8, "repartition_every": 20}
INSIGHT = register_experiment(Experiment(
    name="test-insight",
    description="2-D Ackley, LaP3 and random search, tiny budgets",
    settings=grid([("RS", "random", {}), ("LaP3", "lap3", _SMALL)],
                  [("Ackley-2D", "ackley", {"dim": 2}, 80)]),
    trials=2,
), replace=True)

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def db(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("insight") / "r.sqlite"
    with ResultStore(path) as st:
        summary = run_experiment(INSIGHT, st, workers=1)
    assert summary.ok and summary.completed == 4
    return path


def _lap3_records(store: ResultStore) -> list:
    key = INSIGHT.setting("LaP3", "Ackley-2D").key  # type: ignore[union-attr]
    return store.records(INSIGHT.name, key)


def assert_picture(path: Path) -> None:
    from matplotlib.image import imread

    data = path.read_bytes()
    assert data.startswith(PNG) and len(data) > 5000, path
    img = imread(path)
    assert img.ndim == 3 and float(np.std(img[..., :3])) > 0.01, path  # not one colour


def test_rerun_reproduces_the_stored_trial(db: Path) -> None:
    with ResultStore(db) as st:
        recs = _lap3_records(st)
    assert [r.seed for r in recs] == [0, 1]
    for rec in recs:
        job = job_from_record(rec)
        assert job.seed == rec.seed and job.setting.key == rec.setting_key
        rerun = rerun_trial(rec)
        assert rerun.reproduced and rerun.mismatch() == ""
        assert rerun.value == rec.value and rerun.outcome.nfev == rec.nfev == 80
        np.testing.assert_array_equal(rerun.outcome.trace.astype(np.float32),
                                      rec.trace.astype(np.float32))
        opt = rerun.optimizer
        assert opt is not None and opt.tree is not None and opt.n_told == 80
        assert opt.best_value == rec.value


def test_partition_methods() -> None:
    assert is_partition_method("lap3") and is_partition_method("lamcts")
    assert not is_partition_method("random") and not is_partition_method("no-such-method")


def test_write_insight_pictures(db: Path, tmp_path: Path) -> None:
    notes: list[str] = []
    with ResultStore(db) as st:
        picked = insight_records(INSIGHT, st)
        assert picked["Ackley-2D"].row == "LaP3" and picked["Ackley-2D"].seed == 0
        assert insight_records(INSIGHT, st, seed=1)["Ackley-2D"].seed == 1
        assert insight_records(INSIGHT, st, seed=7) == {}
        paths = write_insight(INSIGHT, st, tmp_path / "out", note=notes.append)
    assert [p.name for p in paths] == ["ackley-2d-partition.png", "ackley-2d-tsne.png"]
    for p in paths:
        assert_picture(p)
    assert notes == []


def test_subsample_is_deterministic_and_spread() -> None:
    assert np.array_equal(subsample(10, 1000), np.arange(10))
    idx = subsample(5000, 1000)
    assert len(idx) == 1000 and idx[0] == 0 and idx[-1] == 4999
    assert np.all(np.diff(idx) > 0) and np.array_equal(idx, subsample(5000, 1000))


def test_tampered_record_warns_and_still_draws(db: Path, tmp_path: Path) -> None:
    copy = tmp_path / "tampered.sqlite"
    with ResultStore(db) as st, ResultStore(copy) as dst:
        for r in st.records(INSIGHT.name):
            dst.add_trial(r.experiment, r.setting_key, r.seed, row=r.row, column=r.column,
                          config=r.config, value=r.value, regret=r.regret, nfev=r.nfev,
                          trace=r.trace, wall_s=r.wall_s, versions=r.versions,
                          metrics=r.metrics)
    con = sqlite3.connect(copy)
    with con:
        con.execute("UPDATE trials SET value = value + 1.0 WHERE seed = 0")
    con.close()
    with ResultStore(copy) as st:
        rec = next(r for r in _lap3_records(st) if r.seed == 0)
        rerun = rerun_trial(rec)
        assert not rerun.reproduced and "re-run found value" in rerun.mismatch()
        with pytest.warns(RerunMismatchWarning, match="not reproduced: LaP3 on Ackley-2D, seed 0"):
            paths = write_insight(INSIGHT, st, tmp_path / "out", note=lambda _: None)
    assert len(paths) == 2 and all(p.exists() for p in paths)


def test_slow_trials_are_skipped_with_a_note(db: Path, tmp_path: Path) -> None:
    notes: list[str] = []
    with ResultStore(db) as st:
        paths = write_insight(INSIGHT, st, tmp_path, max_wall_s=0.0, note=notes.append)
    assert paths == [] and len(notes) == 1
    assert "skipped LaP3 on Ackley-2D, seed 0" in notes[0] and "limit of 0 s" in notes[0]


def test_bad_config_is_a_clear_error(db: Path) -> None:
    with ResultStore(db) as st:
        rec = _lap3_records(st)[0]
    with pytest.raises(ValueError, match="missing task"):
        job_from_record(dataclasses.replace(rec, config={"method": "lap3", "budget": 5}))
    notes: list[str] = []
    exp = dataclasses.replace(INSIGHT, name="test-insight-none")
    with ResultStore(":memory:") as st:
        assert write_insight(exp, st, "unused", note=notes.append) == []
    assert "no stored trial of a LaP3-family method" in notes[0]


def test_insight_needs_matplotlib(db: Path, tmp_path: Path,
                                  monkeypatch: pytest.MonkeyPatch) -> None:
    for mod in ("matplotlib", "matplotlib.figure", "matplotlib.backends.backend_agg"):
        monkeypatch.setitem(sys.modules, mod, None)
    with ResultStore(db) as st, pytest.raises(MissingDependencyError, match=r"lap3\[plots\]"):
        write_insight(INSIGHT, st, tmp_path)


def test_cli_report_insight(db: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "plots"
    code = main(["report", INSIGHT.name, "--db", str(db), "--out", str(out), "--insight"])
    stdout, err = capsys.readouterr()
    assert code == 0, err
    assert "Traceback" not in err and "warning" not in err
    for name in ("ackley-2d.png", "ackley-2d-partition.png", "ackley-2d-tsne.png"):
        assert (out / name).exists() and f"wrote {out / name}" in stdout
    assert_picture(out / "ackley-2d-tsne.png")
    # off by default, and --no-plots keeps the insight pictures only
    other = tmp_path / "other"
    assert main(["report", INSIGHT.name, "--db", str(db), "--out", str(other)]) == 0
    assert sorted(p.name for p in other.iterdir()) == ["ackley-2d.png"]
    only = tmp_path / "only"
    assert main(["report", INSIGHT.name, "--db", str(db), "--out", str(only), "--no-plots",
                 "--insight", "--insight-seed", "1"]) == 0
    assert sorted(p.name for p in only.iterdir()) == ["ackley-2d-partition.png",
                                                      "ackley-2d-tsne.png"]
    capsys.readouterr()
    code = main(["report", "--help"])
    assert code == 0 and "--insight" in capsys.readouterr().out


def test_cli_insight_without_matplotlib(db: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                        monkeypatch: pytest.MonkeyPatch) -> None:
    for mod in ("matplotlib", "matplotlib.figure", "matplotlib.backends.backend_agg"):
        monkeypatch.setitem(sys.modules, mod, None)
    code = main(["report", INSIGHT.name, "--db", str(db), "--out", str(tmp_path), "--no-plots",
                 "--insight"])
    err = capsys.readouterr().err
    assert code == 1 and "Traceback" not in err
    assert err.strip().splitlines() == [
        "lap3: error: plots need matplotlib, which is not installed: pip install lap3[plots]"]


def test_planning_trial_rerun_and_tsne(tmp_path: Path) -> None:
    from tests.test_plan_runner import POINT  # noqa: F401  (registers the point-mass tasks)

    exp = register_experiment(Experiment(
        name="test-insight-plan", description="point mass planning with LaP3",
        settings=grid([("LaP3", "lap3", _SMALL)], [("Point", "pointmass", {}, 60)]),
        trials=1, kind="plan"), replace=True)
    notes: list[str] = []
    with ResultStore(tmp_path / "p.sqlite") as st:
        assert run_experiment(exp, st, workers=1).ok
        rec = st.records(exp.name)[0]
        rerun = rerun_trial(rec)
        assert rerun.reproduced and rerun.outcome.metrics == rec.metrics
        assert rerun.optimizer is not None and rerun.optimizer.dim == 16
        paths = write_insight(exp, st, tmp_path / "out", note=notes.append)
    assert [p.name for p in paths] == ["point-tsne.png"] and notes == []  # 16-D: no partition
    assert_picture(paths[0])
