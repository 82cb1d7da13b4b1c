"""The BBOB benchmark's bookkeeping (benchmarks/bench_bbob.py): the evaluation budget is exact
for every method, the stored curve is the best-so-far regret, and the report ranks correctly."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import bench_bbob  # noqa: E402


class _Opt:
    y = 3.0


class FakeProblem:
    """A sphere plus 3 that logs every point it is asked."""

    optimum = _Opt()

    def __init__(self) -> None:
        self.seen: list[np.ndarray] = []

    def __call__(self, X: np.ndarray) -> list[float]:
        X = np.atleast_2d(X)
        self.seen += list(X)
        return [float(v) for v in (X**2).sum(1) + 3.0]


def test_counted_caps_the_budget_and_keeps_the_best_so_far() -> None:
    p = FakeProblem()
    f = bench_bbob.Counted(p, budget=50)
    rng = np.random.default_rng(0)
    vals = list(f.batch(rng.normal(size=(30, 3))))
    vals += list(f.batch(rng.normal(size=(30, 3))))  # only 20 of these are evaluated
    assert f.n == 50 and len(p.seen) == 50 and len(vals) == 50
    with pytest.raises(bench_bbob.BudgetReached):
        f.one(np.zeros(3))
    regrets = np.minimum.accumulate(np.array(vals) - 3.0)  # brute force
    assert f.best == pytest.approx(regrets[-1])
    assert len(f.curve) == len(f.at) and f.at[-1] == 50
    np.testing.assert_allclose(f.curve, regrets[f.at - 1])


@pytest.mark.parametrize("method", ["lap3", "cma-ipop", "cma-bipop", "ngopt", "optuna-cma",
                                    "cmaes-lra"])
def test_every_method_spends_exactly_the_budget(method: str) -> None:
    pytest.importorskip("ioh")
    pytest.importorskip("optuna")
    r = bench_bbob.one(15, 3, 1, method, 20)  # Rastrigin, D = 3, 60 evaluations
    assert r["budget"] == 60 and r["evals"] == 60
    assert r["regret"] >= 0 and r["curve"][-1] == r["regret"]
    assert np.all(np.diff(r["curve"]) <= 0)


def _row(fid: int, inst: int, method: str, regret: float) -> dict[str, Any]:
    return {"fid": fid, "dim": 10, "instance": inst, "method": method, "budget": 1000,
            "regret": regret, "wall": 1.0, "at": [1, 1000], "curve": [regret, regret]}


def test_report_ranks_and_ratios(capsys: pytest.CaptureFixture[str]) -> None:
    rows = []
    for fid in (15, 16):
        for inst in (1, 2, 3):
            rows += [_row(fid, inst, "a", 1.0), _row(fid, inst, "cma-ipop", 4.0),
                     _row(fid, inst, "b", 16.0)]
    for inst in (1, 2):  # f20: a and pycma tie for first, so neither is first alone there
        rows += [_row(20, inst, "a", 1.0), _row(20, inst, "cma-ipop", 1.0),
                 _row(20, inst, "b", 16.0)]
    rows += [_row(20, 3, "a", 16.0), _row(20, 3, "cma-ipop", 1.0), _row(20, 3, "b", 4.0)]
    bench_bbob.table(rows, ["a", "cma-ipop", "b"], [10])
    text = capsys.readouterr().out
    rank_line, mean_line, ratio_line = [x for x in text.splitlines()
                                        if x.startswith("multimodal, adequate")]
    assert [float(v) for v in rank_line.split()[-4:-1]] == [1.0, 2.0, 3.0]  # then 6 problems
    assert mean_line.split()[-9:] == ["1.00", "/", "6", "2.00", "/", "0", "3.00", "/", "0"]
    tie_line = [x for x in text.splitlines() if x.startswith("multimodal, weak")][1]
    # ranks a 1.5, 1.5, 3; pycma 1.5, 1.5, 1; b 3, 3, 2: means, not medians (1.5, 1.5, 3)
    assert tie_line.split()[-9:] == ["2.00", "/", "0", "1.33", "/", "1", "2.67", "/", "0"]
    assert rank_line.split()[-1] == "6"
    assert [float(v) for v in ratio_line.split()[-3:]] == pytest.approx([0.25, 1.0, 4.0])


def test_variant_runs_lap3_with_its_options_and_records_them() -> None:
    """A --variant label is LaP3 with exactly its options (here the pre-2026-12-24 defaults,
    which the lap3-before label also replays), and its record carries them."""
    pytest.importorskip("ioh")
    import ioh

    import lap3

    opts = dict(bench_bbob.LAP3_BEFORE)
    r = bench_bbob.one(15, 3, 1, "lap3-old", 60, {"lap3-old": opts})
    assert r["options"] == opts and r["evals"] == 180
    assert bench_bbob.one(15, 3, 1, "lap3-before", 60)["regret"] == r["regret"]
    p = ioh.get_problem(15, instance=1, dimension=3, problem_class=ioh.ProblemClass.BBOB)
    res = lap3.minimize(lambda X: np.asarray(p(X), dtype=float), (np.full(3, -5.0), np.full(3, 5.0)),
                        180, method="lap3", seed=1, vectorized=True, **opts)
    assert r["regret"] == pytest.approx(float(res.fun) - p.optimum.y, rel=1e-12)
    assert r["regret"] != bench_bbob.one(15, 3, 1, "lap3", 60)["regret"]  # the defaults moved
    assert bench_bbob.variant_options({"stall_per_dim": 10, "cp": 0.0}, 20) == {"stall": 200,
                                                                               "cp": 0.0}
    # pycma's default population 4 + floor(3 ln D): 10 at D = 10, 15 at D = 40
    assert bench_bbob.variant_options({"popsize_mult": 2}, 10) == {"popsize": 20}
    assert bench_bbob.variant_options({"popsize_mult": 2, "elitist": True}, 40) == {
        "popsize": 30, "elitist": True}


def test_ecdf_prints_the_fraction_of_targets_reached_at_the_full_budget(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Targets 10^2 .. 10^-8 in 51 steps of 0.2 decades: a final regret of 50 reaches 10^2 and
    10^1.8 (2 of 51), one of 1e-9 all 51; the two runs of a method average to 53 / 102."""
    at = [1, 10]
    rows = [{"dim": 2, "method": "a", "at": at, "curve": [1e3, 50.0]},
            {"dim": 2, "method": "a", "at": at, "curve": [1e3, 1e-9]},
            # a rising curve (impossible for a best-so-far) tells the last checkpoint from the best
            {"dim": 2, "method": "b", "at": at, "curve": [50.0, 1e3]}]
    bench_bbob.ecdf(rows, ["a", "b"], [2], tmp_path / "e.png")
    out = capsys.readouterr().out
    line = next(x for x in out.splitlines() if x.split() and x.split()[0] == "2")
    a, b = map(float, line.split()[1:])
    assert a == pytest.approx(53 / 102, abs=1e-3)
    assert b == pytest.approx(0.0)
    assert (tmp_path / "e.png").stat().st_size > 0


def test_a_run_leaves_the_stored_picture_alone_and_a_report_draws_it(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    """Running one method (here pycma on f1 at D = 2) stores its record but must not redraw the
    ECDF picture with that method alone; ``--report`` draws it under --out's name."""
    pytest.importorskip("ioh")
    out = tmp_path / "b.jsonl"
    png = tmp_path / "b_ecdf.png"
    args = ["bench_bbob.py", "--functions", "1", "--dims", "2", "--instances", "1",
            "--methods", "cma-ipop", "--budget-factor", "5", "--workers", "1", "--out", str(out)]
    monkeypatch.setattr(sys, "argv", args)
    bench_bbob.main()
    assert len(out.read_text().splitlines()) == 1 and not png.exists()
    assert "not drawn" in capsys.readouterr().out
    monkeypatch.setattr(sys, "argv", args + ["--report"])
    bench_bbob.main()
    assert png.stat().st_size > 0


def test_lra_peer_adapts_its_learning_rates_and_restarts_with_twice_the_population(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """``cmaes-lra`` is the ``cmaes`` package's CMA with ``lr_adapt=True`` from the centre with a
    sixth of the box as its step; when the package's stopping tests fire (forced here after two
    generations) it restarts at a uniform point of the box with twice the population."""
    pytest.importorskip("ioh")
    cmaes = pytest.importorskip("cmaes")
    made: list[dict[str, Any]] = []

    class Recorded(cmaes.CMA):  # type: ignore[misc]
        def __init__(self, **kw: Any) -> None:
            made.append(kw)
            super().__init__(**kw)
            self.gens = 0

        def tell(self, solutions: Any) -> None:
            super().tell(solutions)
            self.gens += 1

        def should_stop(self) -> bool:
            return self.gens >= 2

    monkeypatch.setattr(cmaes, "CMA", Recorded)
    r = bench_bbob.one(15, 3, 1, "cmaes-lra", 40)  # 120 evaluations; pycma's default population 7
    assert r["evals"] == 120
    assert len(made) >= 3 and all(kw["lr_adapt"] is True for kw in made)
    assert all(kw["sigma"] == pytest.approx(10 / 6) for kw in made)
    np.testing.assert_array_equal(made[0]["mean"], np.zeros(3))
    assert made[0]["population_size"] is None
    assert [kw["population_size"] for kw in made[1:3]] == [14, 28]
    assert all(np.all(np.abs(kw["mean"]) <= 5) and np.any(kw["mean"] != 0) for kw in made[1:])


def test_picture_titles_name_the_functions_and_instances_run() -> None:
    """The ECDF panels say which functions and instances they aggregate (a check on f15-f24 of
    instances 16-20 was titled f1-f24): a range when consecutive, else a list."""
    assert bench_bbob._span([20, 15, 16, 17, 18, 19, 21, 22, 23, 24, 15], "f") == "f15-f24"
    assert bench_bbob._span([20, 15], "f") == "f15,f20"
    assert bench_bbob._span([15, 20]) == "15,20"
    assert bench_bbob._span([16, 18, 17]) == "16-18"
    assert bench_bbob._span([1, 3, 4]) == "1,3,4"
