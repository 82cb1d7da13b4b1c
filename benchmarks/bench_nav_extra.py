"""Navigation baselines that are not ask/tell optimisers over the plan (issue 3, appendix G).

    python benchmarks/bench_nav_extra.py --methods ilqr --seeds 64
    python benchmarks/bench_nav_extra.py --methods lamcts-param-state,lamcts-param-cnn --seeds 8
    python benchmarks/bench_nav_extra.py --methods ppo --seeds 4          # needs lap3[rl]

* ``ilqr``: :func:`lap3.planning.ilqr.ilqr_plan`, run to convergence (its rollout count is recorded);
* ``lamcts-param-state`` / ``lamcts-param-cnn``: LaMCTS over a linear policy's weights on state
  or random-CNN features (:class:`lap3.tasks.nav_policy.NavPolicyObjective`, appendix F.4),
  2000 rollouts;
* ``ppo``: stable-baselines3 PPO on 2000 episodes of the one layout (:func:`lap3.planning.ppo.ppo_plan`),
  the deterministic policy's rollout counted.

Trial i is environment seed i; every finished trial is appended to the JSON-lines file at once.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path
from typing import Any

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_v] = "1"

import numpy as np  # noqa: E402

from _trials import load_rows, run_missing  # noqa: E402

TASKS = ("MazeS3", "FourRooms", "SelectObj")
PAPER = {"ilqr": (3.1, 0.8, 1.6), "ppo": (0.0, 0.0, 31.3), "lamcts-param-cnn": (10.9, 9.4, 100.0)}
BUDGET = 2000


def one(task: str, method: str, seed: int) -> dict[str, Any]:
    t0 = time.perf_counter()
    extra: dict[str, Any] = {}
    if method == "ilqr":
        from lap3.planning.ilqr import ilqr_plan

        _, info = ilqr_plan(task, seed)
        out = {"success": float(info["success"]), "return": float(info["return"])}
        extra = {"rollouts": float(info["rollouts"]), "converged": bool(info["converged"])}
    elif method.startswith("lamcts-param-"):
        from lap3.planning.episode import run_episode

        ep = run_episode(f"{task}-policy", "lamcts", preset="paper", budget=BUDGET, seed=seed,
                         task_options={"features": method.rsplit("-", 1)[1]}, batch_size=20)
        out = {"success": ep.metrics["success"], "return": ep.metrics["return"]}
    elif method == "ppo":
        import torch

        torch.set_num_threads(1)
        from lap3.planning.ppo import ppo_plan

        _, info = ppo_plan(task, seed, episodes=BUDGET)
        out = {"success": float(info["success"]), "return": float(info["return"])}
        extra = {"best_success": float(info["best_success"]), "env_steps": int(info["env_steps"])}
    else:
        raise ValueError(f"unknown method {method!r}")
    return {"task": task, "method": method, "seed": seed, **out, "wall": time.perf_counter() - t0,
            **extra}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--seeds", type=int, default=16)
    ap.add_argument("--methods", default="ilqr")
    ap.add_argument("--tasks", default=",".join(TASKS))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default="benchmarks/results/nav_extra.jsonl")
    args = ap.parse_args()
    methods, tasks = args.methods.split(","), args.tasks.split(",")
    out = Path(args.out)
    rows = load_rows(out)
    have = {(r["task"], r["method"], r["seed"]) for r in rows}
    jobs = [(t, m, s) for s in range(args.seeds) for m in methods for t in tasks if (t, m, s) not in have]
    rows += run_missing(one, jobs, out, args.workers)
    print("\nsuccess % ± s.e. over environment seeds [paper, table 5/10]")
    for m in methods:
        cells = []
        for t in tasks:
            rs = [r for r in rows if r["task"] == t and r["method"] == m and r["seed"] < args.seeds]
            if not rs:
                cells.append(f"{'—':>28s}")
                continue
            s = 100 * np.array([r["success"] for r in rs])
            se = s.std(ddof=1) / np.sqrt(len(s)) if len(s) > 1 else 0.0
            p = PAPER.get(m)
            ptxt = f" [{p[TASKS.index(t)]}]" if p else ""
            cells.append(f"{s.mean():5.1f} ± {se:4.1f} n={len(s)}{ptxt}".rjust(28))
        walls = [r["wall"] for r in rows if r["method"] == m]
        print(f"{m:20s}" + "".join(cells) + f"  median {np.median(walls):.1f} s/trial")


if __name__ == "__main__":
    main()
