"""Planning experiments through the runner, on an analytic point-mass task (no simulator)."""

from __future__ import annotations

import json
import sqlite3
from pathlib import Path

import numpy as np
import pytest

from lap3.runner import (
    Experiment,
    Reference,
    ResultStore,
    Setting,
    format_table,
    register_experiment,
    register_task_family,
    run_experiment,
    summarize,
    write_csv,
    write_plots,
)
from lap3.runner.execute import Job, run_trial
from lap3.space import Space
from lap3.tasks import make_task
from lap3.tasks.base import PlanningTask


class PointMassTask:
    """Reach a seed-dependent target with a 2-D point mass in H steps (success: within 0.1)."""

    action_dim = 2

    def __init__(self, name: str, seed: int = 0, horizon: int = 8) -> None:
        self.name, self.seed, self.horizon = name, seed, horizon
        self.target = np.random.default_rng(seed).uniform(-0.5, 0.5, size=2)

    @property
    def space(self) -> Space:
        return Space.gaussian(0.0, 1.0, dim=self.horizon * 2)

    def initial_state(self) -> np.ndarray:
        return np.zeros(2)

    def final(self, state: np.ndarray, action_seqs: np.ndarray) -> np.ndarray:
        return state + 0.1 * np.tanh(np.asarray(action_seqs)).sum(axis=1)

    def evaluate(self, state: np.ndarray, action_seqs: np.ndarray) -> np.ndarray:
        return -np.linalg.norm(self.final(state, action_seqs) - self.target, axis=1)

    def outcome(self, plan: np.ndarray) -> dict[str, float]:
        ret = float(self.evaluate(self.initial_state(), np.asarray(plan)[None])[0])
        return {"success": float(ret > -0.1), "return": ret}


def point_names() -> list[str]:
    return ["pointmass"]


def make_point(name: str, seed: int = 0, horizon: int = 8) -> PointMassTask:
    return PointMassTask(name, seed, horizon)


register_task_family("test-point", point_names, make_point, seeded=True)

POINT = register_experiment(Experiment(
    name="test-point",
    description="point mass planning",
    settings=(Setting("pointmass", (), "cem", (("popsize", 10),), 40, "CEM", "Point"),
              Setting("pointmass", (), "random", (), 5, "RS", "Point")),
    trials=3,
    reference=(Reference("CEM", "Point", 90.0, 2.0), Reference("Oracle", "Point", 100.0)),
    source="made up",
    kind="plan",
), replace=True)


def test_seeded_family_and_protocol() -> None:
    a, b = make_task("pointmass", seed=1), make_task("pointmass", seed=2)
    assert isinstance(a, PlanningTask) and not np.array_equal(a.target, b.target)  # type: ignore[attr-defined]
    assert make_task("pointmass").seed == 0  # type: ignore[attr-defined]


def test_planning_trial_metrics() -> None:
    setting = POINT.settings[0]
    out = run_trial(Job(setting, 1))
    assert set(out.metrics) == {"success", "return"} and out.regret is None
    assert out.nfev == 40 and out.trace.shape == (40,) and np.all(np.diff(out.trace) >= 0)
    assert np.isclose(out.metrics["return"], out.value)  # the executed plan is the best one
    again = run_trial(Job(setting, 1))
    assert again.value == out.value and np.array_equal(again.trace, out.trace)


def test_planning_experiment_report(tmp_path: Path) -> None:
    with ResultStore(tmp_path / "r.sqlite") as st:
        s = run_experiment(POINT, st, workers=1)
        assert s.completed == 6 and s.ok
        recs = st.records(POINT.name)
        assert all(set(r.metrics) == {"success", "return"} for r in recs)
        succ = summarize(POINT, st, "success")[("CEM", "Point")]
        expect = [100 * r.metrics["success"] for r in recs if r.row == "CEM"]
        assert succ.n == 3 and np.isclose(succ.mean, np.mean(expect))
        text = format_table(POINT, st)
        assert "Success %, mean ± s.e. over 3 trials" in text
        assert "Mean return of the executed plan" in text and "Median wall seconds" in text
        lines = text.splitlines()
        assert any(line.startswith("  (paper)") and "90 ± 2" in line for line in lines)
        assert any(line.startswith("Oracle (paper only)") and "100" in line for line in lines)
        paths = write_plots(POINT, st, tmp_path / "plots")
        assert sorted(p.name for p in paths) == ["point.png", "success.png"]
        assert write_csv(POINT, st, tmp_path / "t.csv") == 6
        header, first = (tmp_path / "t.csv").read_text().splitlines()[:2]
        assert header.endswith(",metrics,artifacts") and "success" in first


def test_store_upgrades_version_1(tmp_path: Path) -> None:
    path = tmp_path / "old.sqlite"
    with ResultStore(path) as st:
        st.add_trial("e", "k", 0, row="r", column="c", config={}, value=1.0, regret=None,
                     nfev=1, trace=np.zeros(1), wall_s=0.1)
    con = sqlite3.connect(path)  # make it look like a file written by schema version 1
    con.execute("ALTER TABLE trials DROP COLUMN metrics")
    con.execute("UPDATE meta SET value='1' WHERE key='schema_version'")
    con.commit()
    con.close()
    with ResultStore(path) as st:
        assert st.records("e")[0].metrics == {}
        st.add_trial("e", "k", 1, row="r", column="c", config={}, value=1.0, regret=None,
                     nfev=1, trace=np.zeros(1), wall_s=0.1, metrics={"success": 1})
        assert st.records("e")[1].metrics == {"success": 1.0}
    con = sqlite3.connect(path)
    assert con.execute("SELECT value FROM meta WHERE key='schema_version'").fetchone()[0] == "3"
    assert json.loads(con.execute("SELECT metrics FROM trials WHERE seed=1").fetchone()[0])
    con.close()


def test_store_upgrades_version_2_and_keeps_artifacts(tmp_path: Path) -> None:
    path = tmp_path / "v2.sqlite"
    with ResultStore(path) as st:
        st.add_trial("e", "k", 0, row="r", column="c", config={}, value=1.0, regret=None,
                     nfev=1, trace=np.zeros(1), wall_s=0.1, metrics={"success": 1})
    con = sqlite3.connect(path)  # a file written by schema version 2: no artifacts column
    con.execute("ALTER TABLE trials DROP COLUMN artifacts")
    con.execute("UPDATE meta SET value='2' WHERE key='schema_version'")
    con.commit()
    con.close()
    top = [["CCO", 0.41], ["c1ccccc1", 0.44]]
    with ResultStore(path) as st:
        old = st.records("e")[0]
        assert old.artifacts == {} and old.metrics == {"success": 1.0}
        st.add_trial("e", "k", 1, row="r", column="c", config={}, value=1.0, regret=None,
                     nfev=1, trace=np.zeros(1), wall_s=0.1, artifacts={"top": top})
    with ResultStore(path) as st:  # reopened: the artifacts come back as stored
        assert st.records("e")[1].artifacts == {"top": top}
    con = sqlite3.connect(path)
    assert con.execute("SELECT value FROM meta WHERE key='schema_version'").fetchone()[0] == "3"
    con.close()


def test_unavailable_family_is_named() -> None:
    def names() -> list[str]:  # a family whose third-party extra is missing
        raise ModuleNotFoundError("No module named 'minigrid'", name="minigrid")

    register_task_family("test-missing", names, make_point)
    try:
        with pytest.raises(ValueError, match=r"unavailable task families: test-missing"):
            make_task("nope-task")
    finally:
        from lap3.tasks.registry import TASK_FAMILIES

        del TASK_FAMILIES["test-missing"]


def test_navigation_tables_are_registered() -> None:
    from lap3.runner import get_experiment

    t5 = get_experiment("table5")
    assert t5.kind == "plan" and t5.trials == 256 and t5.columns == ["MazeS3", "FourRooms", "SelectObj"]
    assert t5.rows == ["LaP3", "LaMCTS", "CMA-ES", "CEM", "RS", "VOOT", "RandDOOT"]
    assert t5.display_rows[7:] == ["iLQR", "PPO"]
    assert all(s.budget == 2000 for s in t5.settings)
    lap3 = {s.column: dict(s.options) for s in t5.settings if s.row == "LaP3"}
    assert lap3["SelectObj"]["cp"] == 4.0 and lap3["MazeS3"]["cp"] == 2.0
    assert lap3["MazeS3"]["latent"] == "features" and lap3["MazeS3"]["persist"] is False
    # the paper preset in full: one candidate per selection, the authors' latent, RS from N(0, 1)
    assert all(o["batch_size"] == 1 for o in lap3.values())
    kw = {s.row: dict(s.task_kwargs) for s in t5.settings if s.column == "MazeS3"}
    assert kw["LaP3"] == {"latent": "cnn-authors"} and kw["RS"] == {"latent": "none"}
    assert {dict(s.options)["sigma"] for s in t5.settings if s.row == "RS"} == {1.0}
    ref = t5.reference_for("LaP3", "SelectObj")
    assert ref is not None and (ref.mean, ref.se) == (45.3, 3.1)
    assert t5.reference_for("PPO", "SelectObj") == Reference("PPO", "SelectObj", 31.3, 8.2)
    t7 = get_experiment("table7")
    opts = {s.row: dict(s.options) for s in t7.settings if s.column == "MazeS3"}
    assert opts["LaP3-mean"]["node_value"] == "mean" and opts["LaP3-nolatent"]["latent"] == "x"
    assert opts["LaP3-notree"]["descend"] is False and opts["LaP3-noUCB"]["cp"] == 0.0
    kw = {s.row: dict(s.task_kwargs) for s in t7.settings if s.column == "MazeS3"}
    assert kw["LaP3-noUCB"] == {"latent": "cnn-authors"} and kw["LaP3-nolatent"] == {"latent": "none"}
    t11 = get_experiment("table11")
    assert t11.rows == ["CEM", "LaP3 Cp=1", "LaP3 Cp=2", "LaP3 Cp=4"]
    assert t11.reference_for("LaP3 Cp=2", "SelectObj").mean == 23.1  # type: ignore[union-attr]
    assert get_experiment("table16").reference_for("LaP3-nolatent", "MazeS3").mean == 26.6  # type: ignore[union-attr]
    assert get_experiment("table12").reference_for("LaP3-mean", "SelectObj").mean == 16.0  # type: ignore[union-attr]
    corr = get_experiment("nav-correlated")
    assert all(dict(s.options)["action_corr"] == 0.9 for s in corr.settings)
    small = get_experiment("nav-small")
    assert small.trials == 2 and all(s.budget == 200 for s in small.settings)


def test_select_keeps_paper_only_rows() -> None:
    from lap3.runner import get_experiment

    sub = get_experiment("table5").select(methods=["cem"], tasks=["MazeS3"])
    assert sub.rows == ["CEM"] and sub.columns == ["MazeS3"]
    assert sub.display_rows == ["CEM", "iLQR", "PPO"]


def test_task_latent_resolved_per_trial() -> None:
    """latent="task" becomes the trial's own "nav-cnn-authors:TASK:SEED" latent."""
    from lap3.runner.execute import Job, run_trial
    from lap3.runner.experiments import Setting

    opts = (("latent", "task"), ("n_init", 20), ("leaf_size", 8), ("repartition_every", 20))
    s = Setting("MazeS3", (("latent", "cnn-authors"),), "lap3", opts, 60, "LaP3 (authors' latent)", "MazeS3")
    out = run_trial(Job(s, 2))
    assert out.nfev == 60 and set(out.metrics) >= {"success", "return"}
