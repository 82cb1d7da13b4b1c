"""Navigation planning end to end: the objective, nav-small through the runner, ``lap3 plan``."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import lap3.envs.nav.render  # noqa: F401  (lap3's own modules: an import error fails, never skips)
import lap3.envs.nav.sim  # noqa: F401
import lap3.latents.nav_cnn  # noqa: F401
from lap3.cli import main
from lap3.optimizers.presets import preset
from lap3.runner import ResultStore, format_table, get_experiment, run_experiment
from lap3.tasks import make_task
from lap3.tasks.nav import NavObjective


@pytest.mark.parametrize(("task", "horizon"), [("MazeS3", 216), ("FourRooms", 250),
                                               ("SelectObj", 200)])
def test_objective_shapes_and_latents(task: str, horizon: int) -> None:
    obj = make_task(task, 3)
    assert obj.horizon == horizon and obj.dim == 2 * horizon
    assert obj.space.sigma0 == 8.0 and not obj.space.bounded
    X = np.random.default_rng(0).normal(0.0, 8.0, size=(5, 2 * horizon))
    returns, feats = obj(X)
    assert returns.shape == (5,) and feats is not None and feats.shape == (5, 960)
    again, feats2 = make_task(task, 3)(X)
    assert np.array_equal(returns, again) and np.array_equal(feats, feats2)
    one, f1 = obj(X[2:3])  # per-sample features: independent of the batch
    assert np.isclose(one[0], returns[2]) and np.allclose(f1[0], feats[2], atol=1e-4)
    pos_ret, pos_f = make_task(task, 3, latent="positions")(X)
    assert np.array_equal(pos_ret, returns) and pos_f is not None and pos_f.shape[0] == 5
    end_ret, end_f = make_task(task, 3, latent="end")(X)  # where each rollout ends
    assert np.array_equal(end_ret, returns) and end_f is not None and end_f.shape == (5, 2)
    for i in (0, 3):
        assert np.allclose(end_f[i], obj.path(X[i])[-1])
    none_ret, none_f = make_task(task, 3, latent="none")(X)
    assert np.array_equal(none_ret, returns) and none_f is None
    out = obj.outcome(X[0])
    assert out["success"] in (0.0, 1.0) and np.isclose(out["return"], returns[0])
    path = obj.path(X[0])
    assert path.shape[1] == 2 and len(path) == int(out["end_t"]) + 1


def test_bad_task_and_latent() -> None:
    with pytest.raises(ValueError, match="unknown navigation task"):
        NavObjective("Nope", 0)
    with pytest.raises(ValueError, match="latent"):
        NavObjective("MazeS3", 0, latent="pixels")
    assert preset("paper", "lap3", "nav", "SelectObj").method["cp"] == 4.0
    rec = preset("recommended", "lap3", "nav", "MazeS3")
    assert rec.method["persist"] is False and rec.method["normalize"] is True
    assert rec.planner == {"action_corr": 0.9} and rec.task == {"success": "strict"}
    assert preset("paper", "cem", "nav", "MazeS3").method == {"sigma": 8.0}


def test_nav_small_through_the_runner(tmp_path: Path) -> None:
    exp = get_experiment("nav-small").select(methods=["lap3", "cem"], tasks=["MazeS3"])
    with ResultStore(tmp_path / "r.sqlite") as st:
        s = run_experiment(exp, st, workers=1)
        assert s.ok and s.completed == 4
        recs = st.records(exp.name)
        assert all(r.metrics["success"] in (0.0, 1.0) and r.nfev == 200 for r in recs)
        assert all(np.isclose(r.metrics["return"], r.value) for r in recs)
        text = format_table(exp, st)
        assert "Success %" in text and "LaP3" in text and "CEM" in text
        again = run_experiment(exp, st, workers=1)
        assert again.skipped == 4 and again.completed == 0


def test_lap3_plan_cli(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    png = tmp_path / "path.png"
    code = main(["plan", "MazeS3", "--seed", "0", "--budget", "60", "--out", str(png),
                 "--no-progress", "-o", "n_init=20"])
    out, err = capsys.readouterr()
    assert code == 0, err
    assert "success" in out and "return" in out and "rollouts    60" in out
    assert png.read_bytes().startswith(b"\x89PNG")
    code = main(["plan", "SelectObj", "--method", "cem", "--budget", "50", "--no-progress"])
    out, err = capsys.readouterr()
    assert code == 0, err
    assert "latent none" in out
    assert main(["plan", "Nope"]) == 2


def test_bench_table5_subset(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    code = main(["bench", "table5", "--methods", "cem", "--tasks", "FourRooms", "--trials", "2",
                 "--workers", "1", "--db", str(tmp_path / "r.sqlite"), "--no-progress"])
    out, err = capsys.readouterr()
    assert code == 0, err
    assert "CEM" in out and "69.9 ± 2.9" in out and "PPO (paper only)" in out
