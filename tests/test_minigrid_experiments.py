"""MiniGrid in the runner (tables 13, 17, 19), the CLI and the objective's path picture."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from lap3.cli import main
from lap3.runner import ResultStore, format_table, get_experiment, run_experiment

pytest.importorskip("minigrid")


def test_minigrid_tables_are_registered_with_the_papers_returns() -> None:
    cols = ["DoorKey-6x6", "DoorKey-8x8", "KeyCorridorS3R3", "KeyCorridorS3R4", "MultiRoom-N4-S5",
            "MultiRoom-N6"]
    for name, rows in (("table13", ["LaP3-mean", "LaP3"]), ("table17", ["LaP3-nolatent", "LaP3"]),
                       ("table19", ["LaP3-latent Φh", "LaP3"]),
                       ("minigrid", ["LaP3", "CEM", "CMA-ES", "RS"])):
        exp = get_experiment(name)
        assert exp.kind == "plan" and exp.primary == "return" and exp.columns == cols
        assert exp.rows == rows
        assert all(s.budget == 2000 for s in exp.settings)
    t13 = get_experiment("table13")
    ref = t13.reference_for("LaP3", "MultiRoom-N6")
    assert ref is not None and ref.mean == -113.53
    lap3_opts = dict(next(s for s in t13.settings if s.row == "LaP3").options)
    assert lap3_opts["cp"] == 2.0 and lap3_opts["node_value"] == "max"
    assert lap3_opts["batch_size"] == 1 and lap3_opts["grow_leaves"] is True  # the authors' code
    for name in ("table13", "table17", "table19"):  # every LaP3 row, ablations included
        assert all(dict(s.options)["batch_size"] == 1 for s in get_experiment(name).settings)
    assert dict(next(s for s in t13.settings if s.row == "LaP3-mean").options)["node_value"] == "mean"


def test_minigrid_small_runs_and_reports_return_first(tmp_path: Path) -> None:
    exp = get_experiment("minigrid-small").select(methods=["LaP3", "RS"], tasks=["DoorKey-6x6"])
    with ResultStore(tmp_path / "r.sqlite") as st:
        s = run_experiment(exp, st, workers=1)
        assert s.ok and s.completed == 4
        recs = st.records(exp.name)
        assert all(r.metrics["success"] in (0.0, 1.0) and r.nfev == 100 for r in recs)
        assert all(np.isclose(r.metrics["return"], r.value) for r in recs)
        text = format_table(exp, st)
    assert text.index("Mean return") < text.index("Success %")


def test_plan_cli_on_a_minigrid_task(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    png = tmp_path / "dk.png"
    code = main(["plan", "DoorKey-6x6", "--seed", "1", "--budget", "60", "--out", str(png),
                 "--no-progress", "-o", "n_init=20"])
    out, err = capsys.readouterr()
    assert code == 0, err
    assert "1080-D, latent cnn" in out and "rollouts    60" in out
    assert png.read_bytes().startswith(b"\x89PNG")
    assert main(["plan", "DoorKey-6x6", "--latent", "positions", "--no-progress"]) == 2
    assert "latent: expected one of cnn, frames, state, progress, none" in capsys.readouterr().err


def test_path_follows_the_executed_plan() -> None:
    from lap3.tasks.minigrid import MiniGridObjective

    obj = MiniGridObjective("DoorKey-6x6", seed=0, latent="none")
    plan = np.full((obj.horizon, 6), -1.0)
    plan[:, 2] = 1.0  # always "forward"
    cells = obj.path(plan.ravel())
    assert cells.shape[1] == 2 and len(cells) == obj.horizon + 1
    steps = np.abs(np.diff(cells, axis=0)).sum(axis=1)
    assert set(steps.tolist()) <= {0, 1}
    assert obj.outcome(plan.ravel())["end_t"] == obj.horizon


def test_phih_ablation_runs_on_a_minigrid_task_and_repeats() -> None:
    """Table 19's LaP3 -latent Φh: CMA-ES in a RealNVP latent over the 1080 logits."""
    import lap3
    from lap3.optimizers.presets import preset
    from lap3.tasks.minigrid import ABLATIONS, MiniGridObjective

    obj = MiniGridObjective("DoorKey-6x6", seed=2)
    opts = {**preset("paper", "lap3", "minigrid").method, **ABLATIONS["phih"], "n_init": 20,
            "repartition_every": 20}
    runs = [lap3.maximize(obj, obj.space, 120, method="lap3", seed=0, vectorized=True,
                          batch_size=20, **opts) for _ in range(2)]
    assert runs[0].nfev == 120 and np.array_equal(runs[0].x, runs[1].x)
    assert np.isfinite(runs[0].history.values).all()
