"""The ``lap3`` command line: ``minimize``, ``plan``, ``bench``, ``report`` and ``list``.

User errors (unknown names, bad values) print one line ``lap3: error: ...`` and exit with 2;
failed benchmark trials exit with 1; an interrupted run exits with 130 (its finished trials are
stored, so rerunning the command resumes it).
"""

from __future__ import annotations

import argparse
import os
import sys
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

import lap3
from lap3.cli_args import (
    Parser,
    UsageError,
    check_output,
    name_list,
    nonnegative_int,
    options_dict,
    parse_option,
    positive_int,
    size_arg,
    typed_options,
)
from lap3.minimize import ObjectiveError, minimize
from lap3.registry import available_methods, make_optimizer
from lap3.runner.execute import run_experiment
from lap3.runner.experiments import available_experiments, get_experiment
from lap3.runner.insight import MAX_WALL_S, write_insight
from lap3.runner.report import MissingDependencyError, format_table, write_csv, write_plots
from lap3.runner.rerun import RerunMismatchWarning
from lap3.runner.store import DEFAULT_DB, NotAResultsDatabaseError, ResultStore
from lap3.tasks.registry import available_tasks, make_task

EPILOG = f"""\
examples:
  lap3 list                                     what methods, tasks and experiments exist
  lap3 minimize ackley --dim 20 --budget 1000 --method random --seed 0
  lap3 minimize levy --method lap3 -o cp=1.5 -o leaf_size=20
  lap3 plan MazeS3 --seed 0 --budget 2000 --out maze.png   plan one navigation episode
  lap3 plan DoorKey-8x8 --seed 0 --out dk.png   plan one MiniGrid episode over action logits
  lap3 bench synthetic-small --methods random --workers 2
  lap3 bench synthetic --trials 10              the appendix table 4 grid (long)
  lap3 report synthetic --csv trials.csv        table + PNG plots in lap3_out/synthetic/
  lap3 report synthetic-small --insight         + partition and t-SNE pictures (re-runs LaP3)

Results are stored per trial in an SQLite file (default ./{DEFAULT_DB}); an interrupted
`lap3 bench` resumes where it stopped when run again with the same --db.
"""


def _progress_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="show a progress bar (default: when stderr is a terminal)")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``lap3`` command."""
    fmt = argparse.RawDescriptionHelpFormatter
    parser = Parser(
        prog="lap3", formatter_class=fmt, epilog=EPILOG,
        description="LaP3 (latent space partitions for path planning) and baselines: run one "
                    "optimisation, or the paper's benchmark tables.")
    parser.add_argument("--version", action="version", version=f"lap3 {lap3.__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    p = sub.add_parser("minimize", formatter_class=fmt, help="minimise one task with one method",
                       description="Minimise a task with a fixed budget of evaluations and "
                                   "print the best value, its regret, nfev and wall time.",
                       epilog="example:\n  lap3 minimize ackley --dim 20 --budget 1000 "
                              "--method random --seed 0")
    p.add_argument("task", metavar="TASK", help="task name (see `lap3 list`), e.g. ackley")
    p.add_argument("--dim", type=size_arg, default=20, help="dimension (default 20)")
    p.add_argument("--budget", type=positive_int, default=1000,
                   help="number of evaluations (default 1000)")
    p.add_argument("--method", default="lap3", help="optimiser name (default lap3)")
    p.add_argument("--seed", type=nonnegative_int, default=0, help="random seed (default 0)")
    p.add_argument("-o", "--option", type=parse_option, action="append", metavar="KEY=VALUE",
                   help="method option, repeatable; values are JSON literals or strings")
    _progress_arg(p)
    p.set_defaults(func=cmd_minimize)

    p = sub.add_parser("plan", formatter_class=fmt,
                       help="plan one navigation, MiniGrid, compiler or control episode",
                       description="Plan one episode of a navigation (appendix H.1), MiniGrid "
                                   "(appendix table 13; over action logits) or compiler task "
                                   "(appendix H.2: a 45-pass LLVM sequence for one program) open "
                                   "loop with the paper's options for the method, print success, "
                                   "return and time, and optionally draw the path (navigation, "
                                   "MiniGrid) or write the pass sequence (compiler). Control "
                                   "tasks (halfcheetah, walker2d, ...; appendix C) and their "
                                   "PETS versions (pets-halfcheetah, ...) run closed loop by MPC "
                                   "instead: plan 30 steps, execute 5, replan; the budget counts "
                                   "rollouts per replan and the return is the episode's.",
                       epilog="examples:\n  lap3 plan MazeS3 --seed 0 --method lap3 --budget 2000 "
                              "--out maze.png\n  lap3 plan compiler-sha --out sha_passes.txt")
    p.add_argument("task", metavar="TASK", help="MazeS3, FourRooms, SelectObj, a MiniGrid task "
                   "(DoorKey-6x6, DoorKey-8x8, KeyCorridorS3R3, KeyCorridorS3R4, MultiRoom-N4-S5, "
                   "MultiRoom-N6), a compiler task (compiler-adpcm ... compiler-sha), a control "
                   "task (halfcheetah, walker2d, ...) or pets-<control task>; lap3 list")
    p.add_argument("--seed", type=nonnegative_int, default=0,
                   help="environment seed, also the planner's (default 0)")
    p.add_argument("--method", default="lap3", help="optimiser name (default lap3)")
    p.add_argument("--budget", type=positive_int, default=None,
                   help="rollouts (default 2000; 50 pass sequences on a compiler task; per "
                        "replanning step on a control task, default 500)")
    p.add_argument("--batch-size", type=size_arg, default=None, metavar="Q",
                   help="candidate plans simulated per optimiser ask (default: 20; 2 on a "
                        "compiler task; the paper's LaP3: 1)")
    p.add_argument("--workers", type=positive_int, default=None,
                   help="compiler tasks: sequences compiled and run at a time (default 1)")
    p.add_argument("--episode-steps", type=positive_int, default=None, metavar="T",
                   help="control and PETS tasks: steps of each MPC episode (default: the "
                        "task's own, e.g. 1000 on halfcheetah)")
    p.add_argument("--preset", choices=("paper", "recommended"), default="paper",
                   help="the authors' options (default) or lap3's recommended ones (LaP3's "
                        "normalised UCB; for every method, AR(1)-correlated action coordinates)")
    p.add_argument("--latent", choices=("cnn", "positions", "end", "frames", "features", "none"),
                   default=None,
                   help="rollout features (default: cnn for lap3, none for the others; positions "
                        "and end (where a rollout ends): navigation only, frames: MiniGrid only, "
                        "features: compiler tasks' IR counts)")
    p.add_argument("-o", "--option", type=parse_option, action="append", metavar="KEY=VALUE",
                   help="method option overriding the preset, repeatable")
    p.add_argument("--out", default=None, metavar="FILE",
                   help="draw the executed path here (PNG), write a compiler task's pass "
                        "sequence (text), or a molecule task's best molecules (PNG grid, or "
                        "SMILES text)")
    _progress_arg(p)
    p.set_defaults(func=cmd_plan)

    p = sub.add_parser("bench", formatter_class=fmt, help="run a registered experiment",
                       description="Run every trial of an experiment not yet in the results "
                                   "database, in parallel, then print its table.",
                       epilog="example:\n  lap3 bench synthetic-small --methods random "
                              "--trials 3 --workers 2")
    p.add_argument("experiment", metavar="EXPERIMENT", help="experiment name (see `lap3 list`)")
    p.add_argument("--trials", type=positive_int, default=None,
                   help="seeded trials per cell (default: the experiment's own)")
    p.add_argument("--workers", type=positive_int, default=None,
                   help="worker processes (default: the number of CPUs; 1 runs in-process)")
    p.add_argument("--db", default=DEFAULT_DB, help=f"results database (default ./{DEFAULT_DB})")
    p.add_argument("--scheduler", default=None, metavar="ADDR",
                   help="run the trials on a Dask cluster, e.g. tcp://host:8786 (pip install "
                        "lap3[dask]); default: a local process pool")
    p.add_argument("--methods", type=name_list, default=None, metavar="A,B",
                   help="run only these methods (names or row labels)")
    p.add_argument("--tasks", type=name_list, default=None, metavar="A,B",
                   help="run only these tasks (names like ackley, or columns like Ackley-20D)")
    _progress_arg(p)
    p.set_defaults(func=cmd_bench)

    p = sub.add_parser("report", formatter_class=fmt, help="print an experiment's table, plot",
                       description="Print the paper-style table of stored results and write "
                                   "best-so-far plots (PNG) and optionally a CSV of trials. "
                                   "Molecule experiments also draw each cell's best molecules "
                                   "(COLUMN-ROW-molecules.png).",
                       epilog="examples:\n  lap3 report synthetic --csv synthetic.csv\n"
                              "  lap3 report table9 --out lap3_out/table9")
    p.add_argument("experiment", metavar="EXPERIMENT", help="experiment name (see `lap3 list`)")
    p.add_argument("--db", default=DEFAULT_DB, help=f"results database (default ./{DEFAULT_DB})")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="folder for the plots (default lap3_out/EXPERIMENT/)")
    p.add_argument("--no-plots", action="store_true", help="do not write plots")
    p.add_argument("--csv", default=None, metavar="FILE", help="also export one line per trial")
    p.add_argument("--insight", action=argparse.BooleanOptionalAction, default=False,
                   help="also re-run one LaP3/LaMCTS trial per task (the lowest seed) and draw "
                        "COLUMN-partition.png (2-D tasks: regions, samples, selected leaf) and "
                        "COLUMN-tsne.png (t-SNE of the sample latents by sampling time) in the "
                        "plots folder; the re-run is checked against the stored value. Off by "
                        "default: each re-run takes as long as the trial did")
    p.add_argument("--insight-seed", type=nonnegative_int, default=None, metavar="SEED",
                   help="with --insight: re-run this seed (default: the lowest stored)")
    p.add_argument("--insight-max-wall", type=float, default=MAX_WALL_S, metavar="S",
                   help="with --insight: skip trials that took longer than S seconds "
                        f"(default {MAX_WALL_S:g})")
    p.set_defaults(func=cmd_report)

    p = sub.add_parser("list", help="list methods, tasks and experiments",
                       description="List the registered methods, tasks and experiments.")
    p.set_defaults(func=cmd_list)
    return parser


def _show_progress(flag: bool | None) -> bool:
    return sys.stderr.isatty() if flag is None else flag


def cmd_minimize(args: argparse.Namespace) -> int:
    """``lap3 minimize``."""
    options = options_dict(args.option)
    try:
        task: Any = make_task(args.task, dim=args.dim)
        opt = make_optimizer(args.method, task.space, seed=args.seed, **options)
    except ValueError as exc:
        raise UsageError(str(exc)) from exc
    try:
        res = minimize(task, task.space, args.budget, method=opt,
                       vectorized=bool(getattr(task, "vectorized", True)),
                       progress=_show_progress(args.progress))
    except ObjectiveError as exc:
        print(f"lap3: error: {exc}", file=sys.stderr)
        return 1
    optimum = getattr(task, "optimum", None)
    print(f"task        {args.task} (dim {task.space.dim})")
    print(f"method      {opt.name}, seed {args.seed}" + (f", options {options}" if options else ""))
    print(f"best value  {res.fun:.6g}")
    if optimum is not None:
        print(f"regret      {res.fun - optimum:.6g}")
    print(f"nfev        {res.nfev}")
    print(f"wall time   {res.wall_time:.3f} s")
    if res.x is not None:
        x = np.array2string(np.asarray(res.x), precision=4, threshold=12, separator=", ")
        print(f"best x      {x}")
    return 0


def cmd_plan(args: argparse.Namespace) -> int:
    """``lap3 plan``: one :func:`~lap3.planning.episode.run_episode` of a planning task."""
    from lap3.envs.compiler.toolchain import ToolchainError
    from lap3.planning.episode import run_episode
    from lap3.tasks.base import DrawsPath, PlanningTask
    from lap3.tasks.registry import missing_extra, task_family_name

    try:
        family = task_family_name(args.task)
    except ValueError as exc:
        raise UsageError(str(exc)) from exc
    check_output("--out", args.out, picture=family not in ("compiler", "molecules"))
    try:
        if family == "synthetic":
            raise ValueError(f"{args.task} is not a planning task; use `lap3 minimize {args.task}`")
        if args.workers is not None and family != "compiler":
            raise ValueError("--workers: only for compiler tasks")
        task_options: dict[str, Any] = {"latent": args.latent} if args.latent else {}
        if args.workers is not None:
            task_options["workers"] = args.workers
        if args.episode_steps is not None:
            if family not in ("control", "pets"):
                raise ValueError("--episode-steps: only for control and PETS tasks")
            task_options["episode_steps"] = args.episode_steps
        ep = run_episode(args.task, args.method, preset=args.preset, budget=args.budget,
                         seed=args.seed, options=options_dict(args.option), task_options=task_options,
                         batch_size=args.batch_size, progress=_show_progress(args.progress))
    except ImportError as exc:
        extra = missing_extra(exc)
        if extra is None:
            raise  # a broken lap3 import is a bug, never a usage error
        raise UsageError(f"{args.task}: needs `pip install lap3[{extra}]` ({exc})") from exc
    except ValueError as exc:
        raise UsageError(str(exc)) from exc
    except (ObjectiveError, ToolchainError) as exc:
        print(f"lap3: error: {exc}", file=sys.stderr)
        return 1
    task = ep.task_object
    assert isinstance(task, PlanningTask)
    out = ep.metrics
    latent = getattr(task, "latent", None)
    rule = getattr(task, "success", None)
    print(f"task        {args.task} (seed {args.seed}, horizon {task.horizon}, "
          f"{task.horizon * task.action_dim}-D" + (f", latent {latent}" if latent else "")
          + (f", success rule {rule}" if rule else "") + ")")
    print(f"method      {ep.method}, preset {args.preset}, options {ep.options}"
          + (f", planner {ep.planner_options}" if ep.planner_options else ""))
    if ep.note:
        print(f"note        {ep.note}")
    rate = float(out["success"])  # a fraction for a sweep of episodes (PETS on navigation)
    said = ("yes" if rate else "no") if rate in (0.0, 1.0) else f"{100 * rate:.1f} % of the episodes"
    print(f"success     {said}")
    length = f" (episode length {int(out['end_t'])})" if "end_t" in out else ""
    print(f"return      {out['return']:.6g}{length}")
    print(f"rollouts    {ep.nfev}")
    print(f"wall time   {ep.wall_s:.3f} s")
    describe = getattr(task, "describe", None)
    if describe is not None:
        print(describe(ep.x))
    if args.out and hasattr(task, "save_episode"):  # e.g. molecules: the run's best ones
        print(f"wrote {task.save_episode(ep, args.out)}")
    elif args.out and hasattr(task, "save_plan"):
        print(f"wrote {task.save_plan(ep.x, args.out)}")
    elif args.out:
        ok = "success" if out["success"] else "failure"
        title = f"{args.task} seed {args.seed}: {ep.method}, {ok}, return {out['return']:.3g}"
        if not isinstance(task, DrawsPath):
            print(f"lap3: error: {args.task}: no path picture for this task", file=sys.stderr)
            return 1
        try:
            task.plot(ep.x, args.out, title=title)
        except ImportError as exc:
            print(f"lap3: error: cannot draw the path ({exc})", file=sys.stderr)
            return 1
        print(f"wrote {args.out}")
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    """``lap3 bench``."""
    if args.db != ":memory:":
        check_output("--db", args.db, beside=True)
    try:
        exp = get_experiment(args.experiment).select(args.methods, args.tasks)
        store = ResultStore(args.db)
    except ValueError as exc:
        raise UsageError(str(exc)) from exc
    with store:
        n = args.trials or exp.trials
        workers = args.workers or os.cpu_count() or 1
        where = f"Dask scheduler {args.scheduler}" if args.scheduler else f"{workers} worker(s)"
        print(f"lap3: {exp.name}: {len(exp.settings)} cells x {n} trials, {where}, "
              f"results in {args.db}", file=sys.stderr)
        try:
            summary = run_experiment(exp, store, trials=args.trials, workers=workers,
                                     progress=_show_progress(args.progress), client=args.scheduler)
        except ValueError as exc:  # validation happens before any trial runs
            raise UsageError(str(exc)) from exc
        except (ImportError, OSError) as exc:  # no dask, or the scheduler cannot be reached
            raise UsageError(f"--scheduler: {exc}") from exc
        except KeyboardInterrupt:
            print(f"lap3: interrupted; finished trials are stored in {args.db}, run the same "
                  "command again to resume", file=sys.stderr)
            return 130
        if summary.skipped:
            print(f"lap3: {summary.skipped} of {summary.total} trials were already stored",
                  file=sys.stderr)
        if summary.shared:
            print(f"lap3: {summary.shared} of {summary.total} trials were run by another lap3 "
                  f"sharing {args.db}", file=sys.stderr)
        print(format_table(exp, store))
    if summary.failures:
        print(f"lap3: error: {len(summary.failures)} of {summary.total} trials failed (the "
              "others are stored; run the same command again to retry them):", file=sys.stderr)
        for f in summary.failures:
            print(f"  {f.describe()}", file=sys.stderr)
        return 1
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    """``lap3 report``."""
    try:
        exp = get_experiment(args.experiment)
    except ValueError as exc:
        raise UsageError(str(exc)) from exc
    if not Path(args.db).exists():
        raise UsageError(f"no results database at {args.db}; run `lap3 bench {exp.name}` "
                         "first or pass --db")
    if args.csv:
        check_output("--csv", args.csv)
        if Path(args.csv).resolve() == Path(args.db).resolve():
            raise UsageError(f"--csv: {args.csv} is the results database (--db); pick another file")
    if not args.no_plots or args.insight:
        check_output("--out", Path(args.out) if args.out else Path("lap3_out") / exp.name,
                     directory=True)
    try:
        store = ResultStore(args.db)
    except ValueError as exc:
        raise UsageError(str(exc)) from exc
    with store:
        print(format_table(exp, store))
        if args.csv:
            k = write_csv(exp, store, args.csv)
            print(f"wrote {k} trials to {args.csv}")
        if not args.no_plots:
            out = Path(args.out) if args.out else Path("lap3_out") / exp.name
            try:
                paths = write_plots(exp, store, out)
            except MissingDependencyError as exc:
                print(f"lap3: error: {exc}", file=sys.stderr)
                return 1
            for path in paths:
                print(f"wrote {path}")
        if args.insight:
            return _report_insight(exp, store, args)
    return 0


def _report_insight(exp: Any, store: ResultStore, args: argparse.Namespace) -> int:
    """The ``--insight`` pictures of ``lap3 report``; a re-run that does not reproduce its
    stored value is printed as one ``lap3: warning:`` line."""
    out = Path(args.out) if args.out else Path("lap3_out") / exp.name
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", RerunMismatchWarning)
        try:
            paths = write_insight(exp, store, out, seed=args.insight_seed,
                                  max_wall_s=args.insight_max_wall)
        except MissingDependencyError as exc:
            print(f"lap3: error: {exc}", file=sys.stderr)
            return 1
    for w in caught:
        if issubclass(w.category, RerunMismatchWarning):
            print(f"lap3: warning: {_one_line(str(w.message))}", file=sys.stderr)
        else:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    for path in paths:
        print(f"wrote {path}")
    return 0


def cmd_list(args: argparse.Namespace) -> int:
    """``lap3 list``."""
    methods = available_methods()
    print("methods:")
    print(f"  {', '.join(methods)}")
    print("tasks:")
    for fam, names in available_tasks().items():
        print(f"  {fam}: {', '.join(names) or '(unavailable: missing dependencies)'}")
    print("experiments:")
    names = available_experiments()
    width = max(map(len, names), default=0)
    for name in names:
        exp = get_experiment(name)
        missing = sorted({s.method for s in exp.settings} - set(methods))
        note = f" [not yet registered: {', '.join(missing)}]" if missing else ""
        print(f"  {name.ljust(width)}  {exp.description}; {len(exp.rows)} methods x "
              f"{len(exp.columns)} tasks{note}")
    return 0


def _one_line(msg: str) -> str:
    return " ".join(msg.split())


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``lap3`` command line; returns the exit status."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        if args.command is None:
            parser.print_help()
            return 2
        if getattr(args, "option", None) and getattr(args, "method", None):
            args.option = typed_options(args.method, args.option, getattr(args, "budget", None))
        code: int = args.func(args)
        return code
    except (UsageError, NotAResultsDatabaseError) as exc:  # the latter: also mid-command
        print(f"lap3: error: {_one_line(str(exc))}", file=sys.stderr)
        return 2
    except SystemExit as exc:  # --help, --version
        return exc.code if isinstance(exc.code, int) else 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
