"""PETS on the navigation tasks (issue 15; appendix E, table 6): fraction of environment seeds solved.

    python benchmarks/bench_pets_nav.py --trials 2 --seeds 24 --budget 500      # the table
    python benchmarks/bench_pets_nav.py --report

A trial (:class:`lap3.tasks.pets_nav.PETSNavTask`) sweeps environment seeds 0 .. ``--seeds``-1 in
turn: the method plans each episode open-loop in a learned 5-member ensemble with ``--budget``
model rollouts, the true simulator executes the plan once, and the trajectory joins the training
data before the next seed. Trials differ in the model's and the planner's seeds. The paper runs
256 seeds x 5 trials with 2000 rollouts; we report the scale used next to its numbers. Every
method gets its recommended preset (AR(1)-correlated action coordinates, the strict success
rule; ``-paper`` for the paper preset). Records are appended to a JSON-lines file as trials
finish, so an interrupted run resumes.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import Any

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_v] = "1"

import numpy as np  # noqa: E402

from _trials import load_rows, run_missing  # noqa: E402

TASKS = ("FourRooms", "SelectObj")
METHODS = ("random", "cem", "lap3")
PAPER = {"random": (0.0, 0.0, 0.0, 0.0), "cem": (66.9, 6.3, 7.2, 1.9), "lap3": (83.1, 2.3, 19.4, 1.8)}
"""Table 6: success % ± s.e. on FourRooms, then SelectObj (PETS-RS, PETS-CEM, PETS-LaP3)."""


def one(task: str, label: str, trial: int, seeds: int, budget: int) -> dict[str, Any]:
    """One trial (a sweep over ``seeds`` environment seeds) as a JSON-lines record."""
    import torch

    from lap3.planning.episode import run_episode

    torch.set_num_threads(1)
    base, *mods = label.split("-")
    preset = "paper" if "paper" in mods else "recommended"
    ep = run_episode(f"pets-{task}", base, preset=preset, budget=budget, seed=trial,
                     task_options={"episodes": seeds})
    solved = [bool(v > 0) for v in ep.trace]
    return {"task": task, "method": label, "trial": trial, "seeds": seeds, "budget": budget,
            "solved": solved, "success": float(np.mean(solved)), "wall": ep.wall_s}


def table(rows: list[dict[str, Any]], methods: list[str], tasks: list[str], against: str) -> None:
    """Success % ± s.e. over (trial, environment seed) pairs, paired differences from
    ``against`` on the same pairs, median wall seconds per trial, and the paper's table 6."""
    by = {(r["task"], r["method"], r["trial"]): r for r in rows}

    def cell(v: np.ndarray) -> str:
        se = v.std(ddof=1) / np.sqrt(len(v)) if len(v) > 1 else 0.0
        return f"{100 * v.mean():7.1f}±{100 * se:4.1f} ({len(v)})".rjust(20)

    print("\nsuccess % over environment seeds (mean ± s.e. over trial x seed pairs; n in brackets)")
    print(f"{'method':16s}" + "".join(f"{t:>20s}" for t in tasks) + f"{'s/trial':>9s}")
    for m in methods:
        cells, walls = [], []
        for t in tasks:
            rs = [r for (tt, mm, _), r in by.items() if tt == t and mm == m]
            walls += [r["wall"] for r in rs]
            v = np.array([s for r in rs for s in r["solved"]], dtype=float)
            cells.append(f"{'—':>20s}" if len(v) == 0 else cell(v))
        print(f"{m:16s}" + "".join(cells) + (f"{np.median(walls):9.1f}" if walls else ""))
    if against in methods:
        print(f"\npaired difference from {against} (same trials and seeds; percentage points)")
        for m in methods:
            if m == against:
                continue
            cells = []
            for t in tasks:
                d = np.array([a - b for (tt, mm, k), r in by.items() if tt == t and mm == m
                              and (t, against, k) in by
                              for a, b in zip(r["solved"], by[(t, against, k)]["solved"], strict=False)],
                             dtype=float)
                cells.append(f"{'—':>20s}" if len(d) == 0 else
                             (f"{100 * d.mean():+7.1f}±{100 * d.std(ddof=1) / np.sqrt(len(d)):4.1f}"
                              if len(d) > 1 else f"{100 * d.mean():+7.1f}").rjust(20))
            print(f"{m:16s}" + "".join(cells))
    print("\nthe paper's table 6 (256 seeds x 5 trials, 2000 rollouts; PETS-RS, PETS-CEM, PETS-LaP3)")
    for m, v in PAPER.items():
        print(f"{m:16s}" + "".join(f"{v[2 * i]:7.1f}±{v[2 * i + 1]:4.1f}".rjust(20)
                                   for i, t in enumerate(TASKS) if t in tasks))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--tasks", default=",".join(TASKS))
    ap.add_argument("--methods", default=",".join(METHODS))
    ap.add_argument("--against", default="lap3")
    ap.add_argument("--trials", type=int, default=2)
    ap.add_argument("--seeds", type=int, default=24, help="environment seeds per trial")
    ap.add_argument("--budget", type=int, default=500, help="model rollouts per seed")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default="benchmarks/results/pets_nav.jsonl")
    ap.add_argument("--report", action="store_true")
    args = ap.parse_args()
    tasks, methods = args.tasks.split(","), args.methods.split(",")
    for t in tasks:
        if t not in TASKS + ("MazeS3",):
            raise SystemExit(f"--tasks: unknown {t!r}; choose from FourRooms, SelectObj, MazeS3")
    out = Path(args.out)
    rows = [r for r in load_rows(out) if r["seeds"] == args.seeds and r["budget"] == args.budget]
    have = {(r["task"], r["method"], r["trial"]) for r in rows}
    jobs = [(t, m, k) for k in range(args.trials) for t in tasks for m in methods
            if (t, m, k) not in have]
    if not args.report:
        rows += run_missing(one, jobs, out, args.workers, extra=(args.seeds, args.budget))
    rows = [r for r in rows if r["trial"] < args.trials]
    print(f"{args.seeds} environment seeds per trial, {args.budget} model rollouts per seed")
    table(rows, methods, tasks, args.against)


if __name__ == "__main__":
    main()
