"""The navigation benchmark's paired report (benchmarks/bench_nav.py): the per-seed differences."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import bench_nav  # noqa: E402


def _row(method: str, seed: int, success: float, task: str = "MazeS3") -> dict[str, object]:
    return {"task": task, "method": method, "seed": seed, "budget": bench_nav.BUDGET,
            "success": success, "return": 0.0, "wall": 1.0}


def test_paired_difference_uses_only_shared_seeds(capsys: pytest.CaptureFixture[str]) -> None:
    rows = [_row("base", s, v) for s, v in enumerate([1, 0, 1, 1])]
    rows += [_row("abl", s, v) for s, v in enumerate([1, 1, 0, 1, 0])]  # seed 4: no base row
    rows += [_row("abl", 0, 1, task="FourRooms")]  # no base on FourRooms
    bench_nav.paired(rows, ["base", "abl"], ["MazeS3", "FourRooms"], "base")
    line = next(x for x in capsys.readouterr().out.splitlines() if x.startswith("abl"))
    # differences 0, +100, -100, 0 (%): mean 0, s.e. sqrt(20000 / 3) / 2 = 40.8
    assert "+0.0 ±" in line and "40.8 n=4" in line
    assert line.rstrip().endswith("—")


def test_paired_difference_sign(capsys: pytest.CaptureFixture[str]) -> None:
    rows = [_row("base", s, 0) for s in range(3)] + [_row("abl", s, 1) for s in range(3)]
    bench_nav.paired(rows, ["abl"], ["MazeS3"], "base")
    line = next(x for x in capsys.readouterr().out.splitlines() if x.startswith("abl"))
    assert "+100.0 ±  0.0 n=3" in line


def test_best_label_averages_success_over_tasks_then_return() -> None:
    rows = []
    for task, vals in (("MazeS3", {"icem-b1": [1, 1], "icem-b2": [1, 0], "mppi-s4": [0, 0]}),
                       ("MazeS4", {"icem-b1": [0, 0], "icem-b2": [1, 0], "mppi-s4": [0, 0]})):
        for m, v in vals.items():
            rows += [_row(m, s, x, task=task) for s, x in enumerate(v)]
    rows += [_row("icem-b3", 0, 1)]  # MazeS3 only: not eligible
    # icem-b1 and -b2 both average 50 %: the mean return breaks the tie
    for r in rows:
        r["return"] = 1.0 if r["method"] == "icem-b2" else 0.0
    best = bench_nav.best_labels(rows, ["icem-b1", "icem-b2", "icem-b3", "mppi-s4"],
                                 ["MazeS3", "MazeS4"])
    assert best == {"icem": "icem-b2", "mppi": "mppi-s4"}
    rows = [_row("icem-b1", s, 1) for s in range(2)] + [_row("icem-b1", s, 0, "MazeS4") for s in range(2)]
    rows += [{**_row("icem-b2", s, x, t), "return": 9.0}
             for t, v in (("MazeS3", [0, 0]), ("MazeS4", [0, 1])) for s, x in enumerate(v)]
    best = bench_nav.best_labels(rows, ["icem-b1", "icem-b2"], ["MazeS3", "MazeS4"])
    assert best == {"icem": "icem-b1"}  # 50 % against 25 %, whatever the returns


def test_equal_success_rates_tie_whatever_the_rounding() -> None:
    # 3 saturated tasks and 7 + 4 against 5 + 6 successes of 12: both 47 of 60, but the means
    # of the per-task rates differ in the last bit; the mean return must decide
    tasks = ["t0", "t1", "t2", "t3", "t4"]
    rows = []
    for label, wins, ret in (("icem-x", [12, 12, 12, 7, 4], 0.0), ("icem-y", [12, 12, 12, 5, 6], 1.0)):
        rows += [{**_row(label, s, float(s < w), t), "return": ret}
                 for t, w in zip(tasks, wins, strict=True) for s in range(12)]
    assert bench_nav.best_labels(rows, ["icem-x", "icem-y"], tasks) == {"icem": "icem-y"}


@pytest.mark.parametrize("label", ["lap3-ar-stict", "icem-b1-q4", "mppi-turbo"])
def test_a_mistyped_label_is_refused_not_run_under_a_new_name(label: str) -> None:
    with pytest.raises(ValueError, match="unknown modifier"):
        bench_nav.method_options(label, "MazeS4")


@pytest.mark.parametrize(("label", "budget", "task"), [
    ("lap3-ar-strict-nov4-suffix=0.5", 2000, "MazeS4"), ("lap3-ar-strict-nov4-suffix=0.5", 500, "MazeS4"),
    ("lap3-ar-i20-r20-strict-nov2-suffix=0.5", 200, "MazeS4"),
    ("lap3-ar-strict-nov4-suffix=0.5", 500, "FourRooms"),
    ("lap3-ar95-i20-r20-strict-nov2-suffix=0.5", 200, "FourRooms")])
def test_the_navigation_label_with_the_novelty_bonus_is_the_recommended_preset(
        label: str, budget: int, task: str) -> None:
    """The §1 rows' labels run what preset='recommended' runs on navigation at their budget
    (on FourRooms below 500 rollouts with rho 0.95); ``lap3-ar-strict`` keeps measuring the
    preset before its novelty bonus (the older records)."""
    from lap3.optimizers.presets import preset

    rec = preset("recommended", "lap3", "nav", task, budget)
    method, opts, latent, rho, batch, task_opts = bench_nav.method_options(label, task)
    assert (method, opts, rho, task_opts) == ("lap3", rec.method, rec.planner["action_corr"], rec.task)
    assert latent == "cnn" and rec.method["novelty"] == (4.0 if budget >= 500 else 2.0)
    assert rec.method["suffix"] == 0.5
    # the label without -suffix= keeps measuring the preset before continuations (2026-12-25)
    earlier = bench_nav.method_options(label.removesuffix("-suffix=0.5"), task)[1]
    assert earlier == {**rec.method, "suffix": 0.0}
    before = bench_nav.method_options("lap3-ar-strict", "MazeS4")[1]
    assert before == {**preset("recommended", "lap3", "nav", "MazeS4").method, "novelty": 0.0,
                      "suffix": 0.0}
    assert before["n_init"] == before["repartition_every"] == 50
    learned = preset("recommended", "lap3", "pets-nav", "pets-MazeS4").method
    assert learned.get("novelty", 0) == learned.get("suffix", 0) == 0


def test_every_label_of_the_new_tables_parses() -> None:
    for label in ("lap3-ar-strict", "lap3-ar95-i20-r20-cp0.25-strict", "lap3-ar-turbo-strict",
                  "icem-b1-s8-p100-strict", "mppi-ar-s4-p50-strict", "lap3-paper-cp4", "random-s8"):
        bench_nav.method_options(label, "MazeS4")
    assert bench_nav.method_options("lap3-ar95-strict", "MazeS4")[3] == 0.95
    assert bench_nav.method_options("lap3-ar-strict-end", "MazeS4")[2] == "end"
    assert bench_nav.method_options("lap3-ar-strict-pos", "MazeS4")[2] == "positions"
    _, opts, _, _, batch, _ = bench_nav.method_options("lap3-ar-strict-k10-top_k=10-polish=0.25",
                                                        "MazeS4")
    assert (batch, opts["top_k"], opts["polish"]) == (10, 10, 0.25)
    with pytest.raises(ValueError, match="not a LaP3Config field"):
        bench_nav.method_options("lap3-ar-strict-topk=10", "MazeS4")
    with pytest.raises(ValueError, match="not JSON"):
        bench_nav.method_options("lap3-ar-strict-top_k=ten", "MazeS4")
    old = bench_nav.method_options(
        "lap3-ar-strict-polish=0.25-polish_after=mark-polish_covariance=full", "MazeS4")[1]
    assert (old["polish_after"], old["polish_covariance"]) == ("mark", "full")
    warm = bench_nav.method_options("lap3-ar-turbowarm-strict", "MazeS4")
    assert {"sampler": "turbo", "turbo_fit": "warm", "turbo_restart_design": 0}.items() <= \
        warm[1].items()
    method, opts, *_ = bench_nav.method_options("lamcts-turbo", "MazeS3")  # table 21's LaMCTS-TuRBO
    assert method == "lamcts" and opts == {**bench_nav.method_options("lamcts", "MazeS3")[1],
                                           "sampler": "turbo"}
    assert bench_nav.method_options("lap3-paper-turbo", "MazeS3")[1]["sampler"] == "turbo"


def _mg(method: str, seed: int, ret: float, task: str = "MultiRoom-N6") -> dict[str, object]:
    return {"task": task, "method": method, "seed": seed, "budget": 2000, "success": 0.0,
            "return": ret, "wall": 1.0}


def test_minigrid_target_takes_each_peer_at_its_best_label_and_the_closest_peer() -> None:
    import bench_minigrid

    rows = [_mg("lap3-x", s, v) for s, v in enumerate([3.0, 5.0, 4.0, 6.0])]
    rows += [_mg("cem", s, v) for s, v in enumerate([0.0, 0.0, 0.0, 0.0])]
    rows += [_mg("icem-b0", s, v) for s, v in enumerate([-9.0, -9.0, -9.0, -9.0])]
    rows += [_mg("icem-b1", s, v) for s, v in enumerate([2.0, 2.0, 3.0, 3.0])]  # iCEM's best
    rows += [_mg("lap3-x", 9, 100.0), _mg("cem", 8, 100.0)]  # unpaired seeds count for nobody
    (task, lab, m, se, z), = bench_minigrid.target_margins(rows, "lap3-x", ["cem", "icem-b0", "icem-b1"],
                                                           ["MultiRoom-N6"])
    # against icem-b1: differences 1, 3, 1, 3 -> mean 2, s.e. sqrt(4/3)/2 = 0.577, z = 3.46
    assert (task, lab) == ("MultiRoom-N6", "icem-b1")
    assert m == pytest.approx(2.0) and se == pytest.approx((4 / 3) ** 0.5 / 2)
    assert z == pytest.approx(2.0 / ((4 / 3) ** 0.5 / 2))


def test_minigrid_target_counts_a_tie_without_spread_as_no_lead() -> None:
    import bench_minigrid

    rows = [_mg(m, s, 1.0, "DoorKey-6x6") for m in ("lap3-x", "cem") for s in range(5)]
    (*_, z), = bench_minigrid.target_margins(rows, "lap3-x", ["cem"], ["DoorKey-6x6"])
    assert z == 0.0


def test_the_minigrid_table_label_is_the_recommended_preset() -> None:
    """The §2 rows (label lap3-cat-state-suf25-batch20-norm-nov2) measure what preset='recommended'
    runs (README, "Measured: MiniGrid"); equal trials were also checked by re-running four of them."""
    import bench_minigrid
    from lap3.optimizers.presets import preset
    from lap3.planning.episode import PLAN_BATCH

    method, opts, latent, rho, batch = bench_minigrid.method_options("lap3-cat-state-suf25-batch20-norm-nov2")
    rec = preset("recommended", "lap3", "minigrid", "KeyCorridorS3R4")
    assert (method, opts, rho) == ("lap3", rec.method, 0.0)
    assert {"latent": latent} == rec.task and batch == PLAN_BATCH and "batch_size" not in rec.planner


def test_synthetic_labels_are_valid_and_differ_from_the_default_as_documented() -> None:
    """Each extra LaP3 label of bench_synthetic is a valid configuration other than the default
    (a label that lost its options would measure the default under another name), and the
    labels of earlier defaults keep how those ran: pycma's box transform, the polish run at its
    mark, a full covariance (the docstring)."""
    import bench_synthetic
    from lap3.optimizers.lap3 import LaP3Config

    configs = {label: LaP3Config(**opts) for label, (method, opts) in bench_synthetic.LABELS.items()
               if method == "lap3"}
    assert all(c != LaP3Config() for c in configs.values())
    assert configs["lap3-polfull"] == LaP3Config(polish_covariance="full")
    for label in ("lap3-nopolish", "lap3-pol35", "lap3-pol50", "lap3-elitist"):
        c = configs[label]
        assert (c.boundary, c.polish_after, c.polish_covariance) == ("transform", "mark", "full")
