"""LaP3 tree and batch policies (issue 5): "split the most diluted region first" (appendix B.5)
against Algorithm 2's breadth-first order under the same leaf budget, and batches spread over the
top-UCB leaves against the authors' one-leaf batches.

The tree only matters when the walk leaves the best leaf and the sampler restarts from the chosen
leaf's samples, so every row except ``default`` uses lap3's defaults with ``persist=False`` (a
fresh warm-started CMA-ES draw per selection, as the authors) and ``cp=0.5`` (values normalised),
the setting recommended for the navigation tasks. Rows:

* ``default``        lap3's defaults (persistent CMA-ES runs, Cp 0.001), for reference
* ``full``           Algorithm 2: every node with >= N_thres samples split (no leaf budget)
* ``breadth-L``      leaf budget L, shallowest leaves split first (Algorithm 2's queue, truncated)
* ``diluted-L``      leaf budget L, the leaf with the largest c_k (z_k = 0.5) split first
* ``q8-leaf``        synchronous batches of 8, all from the selected leaf (``batch="leaf"``)
* ``q8-ucb``         batches of 8, one walk per candidate with pending visits (``batch="ucb"``)

Prints the median and mean +- s.e. of the final regret per case and row, and the paired
difference of each policy against its baseline (diluted-L vs breadth-L, q8-ucb vs q8-leaf) on the
same seeds. Records are appended to a JSON-lines file as they finish, so an interrupted run
resumes (``--out``).

    python benchmarks/bench_policies.py --seeds 32 --workers 2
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

CASES = {"ackley-20": ("ackley", 20, 1000), "levy-20": ("levy", 20, 1000),
         "rastrigin-10": ("rastrigin", 10, 1000)}
FRESH: dict[str, Any] = {"persist": False, "cp": 0.5}
ROWS: dict[str, tuple[dict[str, Any], int]] = {  # row: (LaP3 options, batch size)
    "default": ({}, 1),
    "full": (FRESH, 1),
    "breadth-4": ({**FRESH, "max_leaves": 4}, 1),
    "diluted-4": ({**FRESH, "max_leaves": 4, "split_policy": "diluted"}, 1),
    "breadth-16": ({**FRESH, "max_leaves": 16}, 1),
    "diluted-16": ({**FRESH, "max_leaves": 16, "split_policy": "diluted"}, 1),
    "q8-leaf": ({**FRESH, "batch": "leaf"}, 8),
    "q8-ucb": ({**FRESH, "batch": "ucb"}, 8),
}
PAIRS = [("diluted-4", "breadth-4"), ("diluted-16", "breadth-16"), ("q8-ucb", "q8-leaf")]


def one(case: str, row: str, seed: int) -> dict[str, Any]:
    import lap3
    from lap3.tasks import make_task

    fn, dim, budget = CASES[case]
    task = make_task(fn, dim=dim)
    opts, q = ROWS[row]
    t = time.perf_counter()
    res = lap3.minimize(task, task.space, budget, method="lap3", seed=seed, vectorized=True,
                        batch_size=q, **opts)
    return {"case": case, "row": row, "seed": seed, "regret": float(res.fun - task.optimum),
            "wall_s": time.perf_counter() - t}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--seeds", type=int, default=32)
    ap.add_argument("--cases", default=",".join(CASES))
    ap.add_argument("--rows", default=",".join(ROWS))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default="benchmarks/results/policies.jsonl")
    args = ap.parse_args()
    cases, rows = args.cases.split(","), args.rows.split(",")
    for name in [*cases, *rows]:
        if name not in CASES and name not in ROWS:
            ap.error(f"unknown case or row {name!r}")
    out = Path(args.out)
    done = {(r["case"], r["row"], r["seed"]) for r in load_rows(out)}
    jobs = [(c, r, s) for c in cases for r in rows for s in range(args.seeds)
            if (c, r, s) not in done]
    run_missing(one, jobs, out, args.workers)
    got: dict[tuple[str, str], dict[int, float]] = {}
    for r in load_rows(out):
        if r["case"] in cases and r["row"] in rows and r["seed"] < args.seeds:
            got.setdefault((r["case"], r["row"]), {})[r["seed"]] = r["regret"]
    print(f"final regret, {args.seeds} seeds: median | mean +- s.e.")
    print(f"{'row':12s}" + "".join(f"{c:>28s}" for c in cases))
    for row in rows:
        cells = []
        for c in cases:
            v = np.array(list(got.get((c, row), {}).values()))
            cells.append(f"{np.median(v):8.3f} | {v.mean():7.3f} +- {v.std(ddof=1) / np.sqrt(v.size):5.3f}"
                         if v.size > 1 else "-")
        print(f"{row:12s}" + "".join(f"{x:>28s}" for x in cells))
    print("paired difference (policy - baseline), mean +- s.e. (negative: policy better)")
    for a, b in PAIRS:
        if a not in rows or b not in rows:
            continue
        cells = []
        for c in cases:
            ga, gb = got.get((c, a), {}), got.get((c, b), {})
            seeds = sorted(set(ga) & set(gb))
            d = np.array([ga[s] - gb[s] for s in seeds])
            cells.append(f"{d.mean():+8.3f} +- {d.std(ddof=1) / np.sqrt(d.size):5.3f}"
                         if d.size > 1 else "-")
        print(f"{a + ' - ' + b:24s}" + "".join(f"{x:>22s}" for x in cells))


if __name__ == "__main__":
    main()
