"""Control by MPC (issue 15; appendix C, table 3): episode return per trial, oracle and PETS.

    python benchmarks/bench_control.py --tasks halfcheetah,walker2d --seeds 8      # oracle
    python benchmarks/bench_control.py --setting pets --tasks pendulum --seeds 4  # PETS
    python benchmarks/bench_control.py --report                                  # stored trials

Trial i is one episode of environment seed i: plan ``--horizon`` steps, execute 5, replan from
the new state warm-started from the shifted plan, with ``--budget`` rollouts per replan
(:class:`lap3.tasks.control.ControlTask`), for ``--steps`` steps or until the task terminates.
``--setting oracle`` plans in the true simulator; ``--setting pets`` plans in a learned
5-member ensemble (:class:`lap3.tasks.pets.PETSTask`: one episode of random actions, then
``--episodes`` MPC episodes, the model refitted before each; the trial's return is the last
episode's). Records are appended to a JSON-lines file as they finish, so an interrupted run
resumes. The paper's table 3 is printed beside ours: its rows are PETS(RS), PETS(CEM) and LaP3,
and it gives no episode lengths or budgets, so it compares in kind only.

Labels: a registered method with its recommended preset (``random``, ``cem``, ``icem``,
``lap3``), and modifiers ``-x`` (LaP3 partitions the plans, as its recommended preset does),
``-states`` (LaP3 partitions the rollouts' positions and velocities every 10 steps) and
``-<option>=<value>`` for any method option. Until 2026-12-23 23:00 ``lap3`` partitioned the states
(the records were relabelled ``lap3-states``), and before that it ran a fresh CMA-ES per
selection (``lap3-persist=false-states``).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import Any

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_v] = "1"

import numpy as np  # noqa: E402

from _trials import load_rows, paired_diffs, run_missing  # noqa: E402
from lap3.runner.tables_control import CONTROL_COLUMNS, PAPER_TABLE3, episode_steps  # noqa: E402

METHODS = ("random", "cem", "icem", "lap3")
PAPER_ROW = {"random": "RS", "cem": "CEM", "lap3": "LaP3"}
"""Our label -> the paper's table 3 row (PETS(RS), PETS(CEM), LaP3)."""
PETS_SCALE: dict[str, Any] = {"hidden": 64, "layers": 3, "particles": 10, "epochs": 30}
"""The ensemble at 2-CPU scale (PETS: 200 wide, 4 layers, 20 particles; ``--hidden`` and
``--layers`` override the width and depth, and records from before they were stored ran with
these); fits in minibatches of 32, the task's default (before 2026-12-23 23:40: 256, records in
control_pets_fitbatch256.jsonl)."""


def method_options(label: str) -> tuple[str, dict[str, Any], dict[str, Any]]:
    """(registered method, options, task options) of a label."""
    from lap3.cli import parse_option
    from lap3.optimizers.presets import preset

    base, *mods = label.split("-")
    p = preset("recommended", base, "control")
    opts, task_opts = {**p.method, **p.planner}, dict(p.task)
    for m in mods:
        if m == "x" and base == "lap3":
            task_opts["latent"] = "none"
        elif m == "states" and base == "lap3":
            task_opts["latent"] = "states"
        elif "=" in m:
            try:
                key, value = parse_option(m)
            except argparse.ArgumentTypeError as e:
                raise ValueError(f"label {label!r}: {e}") from None
            opts[key] = value
        else:
            raise ValueError(f"label {label!r}: unknown modifier {m!r}")
    return base, opts, task_opts


def one(task: str, label: str, seed: int, setting: str, budget: int, steps: int, horizon: int,
        episodes: int, hidden: int = PETS_SCALE["hidden"],
        layers: int = PETS_SCALE["layers"]) -> dict[str, Any]:
    """One trial as a JSON-lines record."""
    import warnings

    from lap3.planning.episode import run_episode

    warnings.filterwarnings("ignore", message="MuJoCo: compiler attribute")
    method, opts, task_opts = method_options(label)
    task_opts = {**task_opts, "episode_steps": episode_steps(task, steps), "horizon": horizon}
    name = task
    if setting == "pets":
        import torch

        torch.set_num_threads(1)
        name = f"pets-{task}"
        task_opts.pop("latent", None)
        task_opts.update(PETS_SCALE, episodes=episodes, hidden=hidden, layers=layers)
    ep = run_episode(name, method, preset=None, budget=budget, seed=seed, options=opts,
                     task_options=task_opts)
    row = {"task": task, "method": label, "seed": seed, "setting": setting, "budget": budget,
           "steps": steps, "horizon": horizon, "return": ep.metrics["return"],
           "ran": ep.metrics["steps"], "wall": ep.wall_s}
    if setting == "pets":
        row.update(episodes=episodes, hidden=hidden, layers=layers,
                   returns=[float(v) for v in ep.trace])
    return row


def _mean_se(v: np.ndarray) -> tuple[float, float]:
    return float(v.mean()), float(v.std(ddof=1) / np.sqrt(len(v))) if len(v) > 1 else 0.0


def table(rows: list[dict[str, Any]], methods: list[str], tasks: list[str], against: str) -> None:
    """Mean return ± s.e. per task and method, the paired difference from ``against`` (same
    seeds), median wall seconds per trial, and the paper's table 3."""
    by = {(r["task"], r["method"], r["seed"]): r for r in rows}
    w = 19
    print("\nepisode return (mean ± s.e. over seeds; higher is better)")
    print(f"{'method':22s}" + "".join(f"{t:>{w}s}" for t in tasks) + f"{'s/trial':>9s}")
    for m in methods:
        cells, walls = [], []
        for t in tasks:
            v = np.array([r["return"] for (tt, mm, _), r in by.items() if tt == t and mm == m])
            walls += [r["wall"] for (tt, mm, _), r in by.items() if tt == t and mm == m]
            cells.append(f"{'—':>{w}s}" if len(v) == 0 else
                         "{:9.1f}±{:6.1f} ({:d})".format(*_mean_se(v), len(v)).rjust(w))
        print(f"{m:22s}" + "".join(cells) + (f"{np.median(walls):9.1f}" if walls else ""))
    if against in methods:
        print(f"\npaired difference from {against} (method − {against}, same seeds; mean ± s.e.)")
        for m in methods:
            if m == against:
                continue
            cells = []
            for t in tasks:
                d = np.array(paired_diffs(by, t, m, against, "return"))
                cells.append(f"{'—':>{w}s}" if len(d) == 0 else
                             "{:+9.1f}±{:6.1f}".format(*_mean_se(d)).rjust(w))
            print(f"{m:22s}" + "".join(cells))
    print("\nthe paper's table 3 (mean ± s.e.; its rows PETS(RS), PETS(CEM), LaP3)")
    for row, vals in PAPER_TABLE3.items():
        cells = [vals[CONTROL_COLUMNS.index(t)] for t in tasks]
        print(f"{row:22s}" + "".join(f"{m:9.1f}±{s:6.1f}".rjust(w) for m, s in cells))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--setting", choices=("oracle", "pets"), default="oracle")
    ap.add_argument("--tasks", default=",".join(CONTROL_COLUMNS))
    ap.add_argument("--methods", default=",".join(METHODS))
    ap.add_argument("--against", default="lap3", help="label the paired differences are taken from")
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--budget", type=int, default=200, help="rollouts per replanning step")
    ap.add_argument("--steps", type=int, default=300,
                    help="steps per episode, at most the task's own (reacher 50, pusher 100, "
                         "pendulum and acrobot 200)")
    ap.add_argument("--horizon", type=int, default=30, help="planning horizon")
    ap.add_argument("--episodes", type=int, default=5, help="PETS: MPC episodes per trial")
    ap.add_argument("--hidden", type=int, default=PETS_SCALE["hidden"],
                    help="PETS: width of each ensemble member (PETS: 200)")
    ap.add_argument("--layers", type=int, default=PETS_SCALE["layers"],
                    help="PETS: hidden layers of each member (PETS: 4)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default=None,
                    help="JSON lines (default benchmarks/results/control_<setting>.jsonl)")
    ap.add_argument("--report", action="store_true", help="print the stored trials' table only")
    args = ap.parse_args()
    tasks, methods = args.tasks.split(","), args.methods.split(",")
    for t in tasks:
        if t not in CONTROL_COLUMNS:
            raise SystemExit(f"--tasks: unknown {t!r}; choose from {', '.join(CONTROL_COLUMNS)}")
    for m in methods:
        try:
            method_options(m)
        except ValueError as e:
            raise SystemExit(f"--methods: {e}") from None
    out = Path(args.out or f"benchmarks/results/control_{args.setting}.jsonl")
    scale = {"setting": args.setting, "budget": args.budget, "steps": args.steps,
             "horizon": args.horizon}
    if args.setting == "pets":
        scale.update(episodes=args.episodes, hidden=args.hidden, layers=args.layers)
    rows = [r for r in load_rows(out)  # records without hidden/layers ran with PETS_SCALE's
            if all(r.get(k, PETS_SCALE.get(k)) == v for k, v in scale.items())]
    have = {(r["task"], r["method"], r["seed"]) for r in rows}
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    jobs = [(t, m, s) for s in seeds for t in tasks for m in methods if (t, m, s) not in have]
    if not args.report:
        rows += run_missing(one, jobs, out, args.workers,
                            extra=(args.setting, args.budget, args.steps, args.horizon, args.episodes,
                                   args.hidden, args.layers))
    rows = [r for r in rows if r["seed"] in seeds]
    print(f"setting {args.setting}; {args.budget} rollouts per replan, horizon {args.horizon}, "
          f"replan every 5, episodes of at most {args.steps} steps"
          + (f", {args.episodes} PETS episodes after 1 random, ensemble {args.hidden}x{args.layers}"
             if args.setting == "pets" else ""))
    table(rows, methods, tasks, args.against)


if __name__ == "__main__":
    main()
