"""One road through the core: registries by name in a fresh process, presets in one place, one
task factory, one episode function used by the CLI, the runner and the benchmarks, and the
strict navigation success rule."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import lap3
from lap3.envs.nav.layouts import make_layout, wall_between
from lap3.envs.nav.sim import NavSim, NavState
from lap3.optimizers.lap3 import LaP3Config
from lap3.optimizers.presets import PAPER_CP, preset
from lap3.planning.episode import run_episode
from lap3.planning.planner import Planner
from lap3.registry import _BUILTIN, get_optimizer_class
from lap3.tasks import available_tasks, make_task

ROOT = Path(__file__).resolve().parents[1]


def _fresh(code: str) -> str:
    # A bare environment, but the BLAS library's own settings (e.g. OPENBLAS_CORETYPE) kept: they
    # pick its kernels, hence the last bits of a product, and a checkpoint resumes bit for bit
    # only with the same kernels.
    env = {k: v for k, v in os.environ.items() if k.startswith(("OPENBLAS_", "MKL_", "OMP_"))}
    env.update({"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
                "PATH": "/usr/bin:/bin"})
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                         env=env)
    assert out.returncode == 0, out.stderr
    return out.stdout


def test_cnn_latent_by_name_and_checkpoint_in_a_fresh_process(tmp_path: Path) -> None:
    """"cnn" works without importing the CNN module first, and a checkpoint saved with it loads
    in another fresh process and continues exactly."""
    ck = tmp_path / "ck.npz"
    code = f"""
import numpy as np, lap3, sys
assert "lap3.latents.nav_cnn" not in sys.modules
opt = lap3.make_optimizer("lap3", lap3.Space.gaussian(0.0, 1.0, dim=4), seed=3, latent="cnn",
                          n_init=8, leaf_size=4, repartition_every=8)
X = opt.ask(8); opt.tell(X, (X**2).sum(1), np.abs(X[:, :3]))
lap3.save_checkpoint(opt, {str(ck)!r})
print(opt.config.latent)
"""
    assert _fresh(code).strip() == "cnn"
    again = _fresh(f"""
import lap3, sys
opt = lap3.load_checkpoint({str(ck)!r})
assert opt.config.latent == "cnn" and opt.n_told == 8
print(opt.ask(2).tobytes().hex())
""")
    opt = lap3.load_checkpoint(ck)
    assert opt.ask(2).tobytes().hex() == again.strip()


def test_base_does_not_import_the_optimisers() -> None:
    """No import cycle: base.py never imports lap3.optimizers, and `import lap3` (base, registry,
    minimize, planner, tasks, episodes) loads no optimiser until one is asked for by name."""
    assert "lap3.optimizers" not in (ROOT / "src/lap3/base.py").read_text()
    out = _fresh("import sys, lap3; print(any(m.startswith('lap3.optimizers') for m in sys.modules))")
    assert out.strip() == "False"


def test_builtin_registry_names_match_the_classes() -> None:
    for name in _BUILTIN:
        assert get_optimizer_class(name).name == name
    assert sorted(_BUILTIN) == lap3.available_methods()


def test_presets_in_one_place() -> None:
    paper = preset("paper", "lap3", "nav", "SelectObj").method
    assert paper["cp"] == PAPER_CP["SelectObj"] == 4.0 and paper["ucb"] == "sqrt"
    assert paper["persist"] is False and paper["normalize"] is False
    assert LaP3Config.preset("paper", "nav", "SelectObj") == LaP3Config(**paper)
    opt = lap3.make_optimizer("lap3", lap3.Space.box(0, 1, dim=2), preset="paper", family="nav",
                              task="MazeS3", cp=3.0)
    assert opt.config.cp == 3.0 and opt.config.ucb == "sqrt" and opt.config.sigma_min == 1.0
    rec = preset("recommended", "cem", "nav", "MazeS3")
    assert rec.method == {"sigma": 8.0} and rec.planner == {"action_corr": 0.9}
    assert rec.task == {"latent": "none", "success": "strict"}
    assert preset("paper", "cmaes", "minigrid").method == {"sigma": 1.0}
    with pytest.raises(ValueError, match="preset"):
        preset("best", "lap3")


@pytest.mark.parametrize(("budget", "first", "weight"), [
    (None, 50, 4.0), (2000, 50, 4.0), (500, 50, 4.0), (499, 49, 2.0), (300, 30, 2.0),
    (200, 20, 2.0), (100, 20, 2.0), (1, 20, 2.0)])
def test_the_recommended_navigation_preset_rebuilds_sooner_below_500_rollouts(
        budget: int | None, first: int, weight: float) -> None:
    """Initial samples and rebuild interval: a tenth of the budget within [20, 50], by hand, and
    the novelty weight 2 below 500 rollouts, 4 from 500; the same through run_episode,
    make_optimizer and LaP3Config; not on PETS navigation or MiniGrid."""
    from lap3.optimizers.presets import nav_schedule

    assert nav_schedule(budget) == {"n_init": first, "repartition_every": first, "novelty": weight}
    rec = preset("recommended", "lap3", "nav", "MazeS3", budget).method
    assert (rec["n_init"], rec["repartition_every"], rec["novelty"]) == (first, first, weight)
    cfg = LaP3Config.preset("recommended", "nav", "MazeS3", budget)
    assert (cfg.n_init, cfg.novelty) == (first, weight)
    opt = lap3.make_optimizer("lap3", lap3.Space.box(0, 1, dim=2), preset="recommended",
                              family="nav", budget=budget)
    assert opt.config.repartition_every == first  # type: ignore[attr-defined]
    assert opt.config.novelty == weight  # type: ignore[attr-defined]
    for family in ("pets-nav", "minigrid"):
        assert preset("recommended", "lap3", family, None, 200).method["n_init"] == 50
    assert preset("paper", "lap3", "nav", "MazeS3", 200).method["n_init"] == 50


@pytest.mark.parametrize(("task", "budget", "rho"), [
    ("FourRooms", 200, 0.95), ("FourRooms", 499, 0.95), ("FourRooms", 500, 0.9),
    ("FourRooms", None, 0.9), ("MazeS3", 200, 0.9), ("SelectObj", 100, 0.9)])
def test_the_recommended_navigation_preset_correlates_fourrooms_more_below_500(
        task: str, budget: int | None, rho: float) -> None:
    """LaP3's action correlation: 0.95 on FourRooms below 500 rollouts, 0.9 elsewhere; the
    peers and PETS navigation keep 0.9."""
    assert preset("recommended", "lap3", "nav", task, budget).planner == {"action_corr": rho}
    assert preset("recommended", "mppi", "nav", task, budget).planner == {"action_corr": 0.9}
    assert preset("recommended", "lap3", "pets-nav", f"pets-{task}", budget).planner == {
        "action_corr": 0.9}


def test_run_episode_plans_fourrooms_with_the_presets_correlation() -> None:
    """The preset's run is the run with its options written out (rho 0.95 at 40 rollouts), and
    not the one with rho 0.9."""
    ep = run_episode("FourRooms", "lap3", preset="recommended", budget=40, seed=3)
    p = preset("recommended", "lap3", "nav", "FourRooms", 40)
    runs = {rho: run_episode("FourRooms", "lap3", preset=None, budget=40, seed=3,
                             options={**p.method, "action_corr": rho}, task_options=p.task)
            for rho in (0.95, 0.9)}
    assert ep.metrics["return"] == runs[0.95].metrics["return"]
    assert ep.metrics["return"] != runs[0.9].metrics["return"]


def test_run_episode_gives_the_recommended_navigation_preset_its_budget() -> None:
    ep = run_episode("MazeS3", "lap3", preset="recommended", budget=40, seed=1)
    assert (ep.options["n_init"], ep.options["repartition_every"], ep.nfev) == (20, 20, 40)


def test_run_episode_gives_the_preset_no_budget_for_the_default(monkeypatch: pytest.MonkeyPatch) -> None:
    """budget=0 or None plans with the task's default budget, so the preset is told none (its
    default schedule), not 0 (the smallest)."""
    from lap3.optimizers import presets

    seen: list[object] = []

    def spy(*args: object) -> None:
        seen.append(args[-1])
        raise KeyboardInterrupt  # stop before planning

    monkeypatch.setattr(presets, "preset", spy)
    for budget in (0, None, 200):
        with pytest.raises(KeyboardInterrupt):
            run_episode("MazeS3", "lap3", preset="recommended", budget=budget)
    assert seen == [None, None, 200]


@pytest.mark.parametrize("family", ["nav", "minigrid", "compiler", "molecules", "control",
                                    "nav-policy", "synthetic"])
def test_paper_presets_keep_the_papers_cma_es_not_the_black_box_defaults(family: str) -> None:
    """The black-box defaults (2026-12-24: 20 initial samples, Cp 0, the first run at the prior
    with 0.67x its step, retirement after 10 D) must not leak into the paper's presets: they
    warm-start with the unscaled step, never start at the prior and never retire a run; and the
    recommended planning presets keep the paper's step too."""
    paper = LaP3Config.preset("paper", family)
    assert (paper.sigma_mult, paper.first_from_prior, paper.stall) == (1.0, False, 0)
    assert paper.n_init == (5 if family == "compiler" else 50)
    default = LaP3Config()
    assert (default.n_init, default.cp, default.sigma_mult, default.first_from_prior,
            default.stall) == (20, 0.0, 0.67, True, None)
    if family in ("nav", "control", "compiler", "nav-policy"):
        assert LaP3Config.preset("recommended", family).sigma_mult == 1.0


def test_one_task_factory_over_all_families() -> None:
    names = available_tasks()
    assert {"synthetic", "nav", "nav-policy", "minigrid"} <= set(names)
    assert make_task("ackley", dim=3).space.dim == 3
    nav = make_task("MazeS3", seed=2, latent="none")
    assert nav.seed == 2 and nav.partition_latent == "x"  # type: ignore[union-attr]
    with pytest.raises(ValueError, match="unknown task"):
        make_task("NoSuchTask")


def test_run_episode_objective_and_planning() -> None:
    ep = run_episode("ackley", "random", preset=None, budget=30, seed=1, task_options={"dim": 3})
    assert not ep.planning and ep.nfev == 30 and ep.regret == pytest.approx(ep.value)
    assert ep.value == pytest.approx(float(ep.trace[-1]))
    ep = run_episode("MazeS3", "cem", preset="recommended", budget=40, seed=1)
    assert ep.planning and ep.nfev == 40 and ep.x.shape == (216, 2)
    assert ep.task_options == {"latent": "none", "success": "strict"}
    assert ep.planner_options == {"action_corr": 0.9, "batch_size": 20}
    assert set(ep.metrics) >= {"success", "return"}
    again = run_episode("MazeS3", "cem", preset="recommended", budget=40, seed=1)
    assert np.array_equal(ep.x, again.x)


def test_icem_in_a_planner_gets_the_plan_horizon() -> None:
    def evaluate(state: object, seqs: np.ndarray) -> np.ndarray:
        return -(seqs**2).sum(axis=(1, 2))

    p = Planner("icem", horizon=12, action_dim=2, evaluate=evaluate, budget=40)
    assert p.new_optimizer().config.horizon == 12  # type: ignore[attr-defined]
    # `lap3 plan MazeS3 --method icem -o horizon=216` (the plan's horizon, given again) works
    ep = run_episode("MazeS3", "icem", budget=20, options={"horizon": 216})
    assert ep.optimizer.config.horizon == 216  # type: ignore[union-attr]
    with pytest.raises(ValueError, match="horizon"):
        run_episode("MazeS3", "icem", budget=20, options={"horizon": 10})


def test_one_construction_path() -> None:
    """No planning trial is built outside lap3.planning.episode (CLI, runner, benchmarks)."""
    pattern = re.compile(r"\bPlanner\(")
    offenders = []
    for sub in ("src/lap3/cli.py", "src/lap3/runner", "benchmarks"):
        path = ROOT / sub
        for f in [path] if path.is_file() else sorted(path.rglob("*.py")):
            if f.name == "bench_parallel.py":
                continue  # times the Planner API itself on a toy evaluate, not a task's episode
            if pattern.search(f.read_text()):
                offenders.append(str(f.relative_to(ROOT)))
    assert offenders == []


def _through_the_wall() -> tuple[NavSim, NavSim, NavState]:
    layout = make_layout("MazeS3", 0)
    goal = np.asarray(layout.goals)[0]
    walls = np.asarray(layout.walls, dtype=float)
    r = layout.success_radius
    for dz in np.linspace(0.05, r, 200):  # straight up from the goal, first spot behind a wall
        pos = goal - np.array([0.0, dz])
        from lap3.envs.nav.layouts import disc_hits

        if wall_between(pos[None], goal, walls)[0] and not disc_hits(
                pos[None], walls, np.asarray(layout.goals), layout.object_radius)[0]:
            return NavSim(layout), NavSim(layout, strict=True), NavState(pos)
    raise AssertionError("no spot behind a wall within the success radius")


def test_strict_success_rule_needs_a_clear_line_to_the_goal() -> None:
    paper, strict, state = _through_the_wall()
    still = np.zeros((1, 3, 2))  # tanh(0) = 0: the agent stays where it is
    assert bool(paper.rollout(state, still).success[0])  # the paper's rule counts it
    assert not bool(strict.rollout(state, still).success[0])


def test_wall_between_hand_cases() -> None:
    wall = np.array([[1.0, -1.0, 1.2, 1.0]])
    pts = np.array([[0.0, 0.0], [0.0, 2.0], [2.0, 0.0], [1.1, 3.0], [0.0, 1.0]])
    assert wall_between(pts, np.array([3.0, 0.0]), wall).tolist() == [True, False, False, False, True]
    # grazing: a segment that only touches the wall's corner does not cross it
    assert not wall_between(np.array([[0.0, 2.0]]), np.array([1.0, 1.0]), wall)[0]
    assert wall_between(np.array([[0.0, 2.0]]), np.array([1.1, 0.9]), wall)[0]


def test_cli_plan_honours_the_preset(capsys: pytest.CaptureFixture[str]) -> None:
    from lap3.cli import main

    assert main(["plan", "MazeS3", "--budget", "40", "--preset", "recommended"]) == 0
    rec = capsys.readouterr().out
    assert "'cp': 0.5" in rec and "'normalize': True" in rec and "action_corr" in rec
    assert "success rule strict" in rec
    assert main(["plan", "MazeS3", "--budget", "40", "--preset", "paper"]) == 0
    paper = capsys.readouterr().out
    assert "'cp': 2.0" in paper and "action_corr" not in paper and "success rule paper" in paper
    assert main(["plan", "DoorKey-6x6", "--budget", "40", "--preset", "recommended"]) == 0
    mg = capsys.readouterr().out
    assert "'sampler': 'categorical'" in mg and "'suffix': 0.25" in mg and "'cp': 0.5" in mg


def test_partition_view_is_read_only_and_matches_the_walk() -> None:
    opt = lap3.make_optimizer("lap3", lap3.Space.box(-1, 1, dim=2), seed=0, n_init=20, leaf_size=5,
                              repartition_every=10, cp=1.0)
    assert opt.partition is None  # type: ignore[attr-defined]
    for _ in range(6):
        X = opt.ask(5)
        opt.tell(X, (X**2).sum(1))
    view = opt.partition  # type: ignore[attr-defined]
    assert view is not None and view.tree is opt.tree and view.epoch >= 1  # type: ignore[attr-defined]
    assert sorted(np.concatenate([view.leaf_rows(n) for n in view.leaves()]).tolist()) == \
        sorted(view.rows.tolist())
    assert view.last_path and view.last_path[0] is view.tree.root
    with pytest.raises(ValueError):
        view.rows[0] = 5
