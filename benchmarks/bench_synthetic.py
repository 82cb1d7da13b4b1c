"""Synthetic benchmark (issue 2): lap3 vs pycma, CEM, VOO, random, LaMCTS and nevergrad NGOpt.

For Ackley/Levy 20-D at 1000 evaluations and 100-D at 10000, prints per method the median
regret and median wall seconds per run over the seeds, and lap3's own overhead per evaluation
(wall time minus the time spent inside the objective, divided by the evaluations), with ratios
against pycma's CMA-ES and NGOpt measured in the same run.

Every finished run is appended to a JSON-lines file at once, so an interrupted benchmark resumes
where it stopped (``--out``). Time it on an otherwise idle machine.

    python benchmarks/bench_synthetic.py --seeds 10 --workers 1
    python benchmarks/bench_synthetic.py --cases ackley-20 --methods lap3,cmaes --seeds 3

Labels beyond the registered methods: ``lap3-turbo`` (the TuRBO inner solver on the tree settings
it was measured with; ``-warm``: TuRBO as it was until 2026-12-24, ``-fit``: its fresh GP fit
without the restart designs), ``lap3-before`` (the black-box defaults until 2026-12-24) and
``lap3-elitist`` (the default of before 2026-12-25 with ``elitist=True``) and ``lap3-nopolish``
(the default without its final polish run, ``polish=0``: the default until 2026-12-25),
``lap3-pol35`` (a shorter polish run, the last 35 % of the budget) and ``lap3-pol50`` (the
default of 2026-12-25 until resampling at the box and the polish run after a retirement); these
four keep pycma's box transform and start the polish run at its mark. ``lap3-polfull`` is the
default of that afternoon, whose polish run had a full covariance.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_v] = "1"

import numpy as np  # noqa: E402

from _trials import LAP3_BEFORE, TURBO_BEFORE  # noqa: E402

CASES = {  # name: (function, dim, budget, paper LaP3 value from table 4)
    "ackley-20": ("ackley", 20, 1000, 0.49),
    "levy-20": ("levy", 20, 1000, 0.34),
    "ackley-100": ("ackley", 100, 10000, 0.46),
    "levy-100": ("levy", 100, 10000, 11.95),
}
TRANSFORM: dict[str, Any] = {"boundary": "transform", "polish_after": "mark",
                             "polish_covariance": "full"}
"""How the defaults before 2026-12-25's afternoon kept to the box and started the polish run
(with a full covariance, as every default until that evening)."""
METHODS = ["lap3", "lamcts", "cmaes", "cem", "voo", "random", "ngopt"]
LABELS: dict[str, tuple[str, dict[str, Any]]] = {  # extra labels: (method, options)
    # the paper's inner solver in 20-D (table 4), on the tree settings it was measured with
    "lap3-turbo": ("lap3", {**LAP3_BEFORE, "sampler": "turbo"}),
    # TuRBO as it was until 2026-12-24: warm GP refits every 20 points, restarts at the best point
    "lap3-turbo-warm": ("lap3", {**LAP3_BEFORE, **TURBO_BEFORE}),
    "lap3-turbo-fit": ("lap3", {**LAP3_BEFORE, "sampler": "turbo", "turbo_restart_design": 0}),
    "lap3-before": ("lap3", LAP3_BEFORE),
    "lap3-elitist": ("lap3", {**TRANSFORM, "elitist": True, "polish": 0.0}),
    "lap3-nopolish": ("lap3", {**TRANSFORM, "polish": 0.0}),
    "lap3-pol35": ("lap3", {**TRANSFORM, "polish": 0.35}),
    "lap3-pol50": ("lap3", {**TRANSFORM, "polish": 0.5}),
    # the default of 2026-12-25's afternoon: the polish run with a full covariance
    "lap3-polfull": ("lap3", {"polish_covariance": "full"}),
}


class Timed:
    """Wraps an objective and accumulates the seconds spent inside it."""

    def __init__(self, f: Any) -> None:
        self.f = f
        self.seconds = 0.0

    def __call__(self, X: np.ndarray) -> np.ndarray:
        t = time.perf_counter()
        out = self.f(X)
        self.seconds += time.perf_counter() - t
        return out


def run_ngopt(task: Any, budget: int, seed: int, f: Timed) -> float:
    import nevergrad as ng

    param = ng.p.Array(shape=(task.dim,), lower=task.lower, upper=task.upper)
    param.random_state = np.random.RandomState(seed)
    opt = ng.optimizers.NGOpt(parametrization=param, budget=budget, num_workers=1)
    best = np.inf
    for _ in range(budget):
        cand = opt.ask()
        v = float(f(np.asarray(cand.value)[None])[0])
        opt.tell(cand, v)
        best = min(best, v)
    return best


def one(case: str, method: str, seed: int) -> dict[str, Any]:
    import lap3
    import lap3.optimizers  # noqa: F401  (imports outside the timed region)
    from lap3.tasks import make_task

    if method == "ngopt":
        import nevergrad  # noqa: F401
    name, dim, budget, _ = CASES[case]
    task = make_task(name, dim=dim)
    f = Timed(task)
    t0 = time.perf_counter()
    if method == "ngopt":
        best = run_ngopt(task, budget, seed, f)
    else:
        # One candidate per ask for every method: the per-evaluation overhead is then
        # comparable with NGOpt's one-at-a-time loop.
        name_opts = LABELS.get(method, (method, {}))
        best = float(lap3.minimize(f, task.space, budget, method=name_opts[0], seed=seed,
                                   vectorized=True, batch_size=1, **name_opts[1]).fun)
    wall = time.perf_counter() - t0
    return {"case": case, "method": method, "seed": seed, "regret": best - task.optimum,
            "wall": wall, "overhead_per_eval": (wall - f.seconds) / budget}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--cases", default=",".join(CASES))
    ap.add_argument("--methods", default=",".join(METHODS))
    ap.add_argument("--workers", type=int, default=1, help="parallel runs (1 for clean timings)")
    ap.add_argument("--out", default="benchmarks/results/synthetic.jsonl")
    args = ap.parse_args()
    cases = args.cases.split(",")
    methods = args.methods.split(",")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    done: list[dict[str, Any]] = []
    if out.exists():
        done = [json.loads(line) for line in out.read_text().splitlines() if line.strip()]
    have = {(r["case"], r["method"], r["seed"]) for r in done}
    jobs = [(c, m, s) for c in cases for m in methods for s in range(args.seeds)
            if (c, m, s) not in have]
    from tqdm import tqdm

    with out.open("a") as fh, tqdm(total=len(jobs), desc="runs") as bar:
        def store(r: dict[str, Any]) -> None:
            fh.write(json.dumps(r) + "\n")
            fh.flush()
            done.append(r)
            bar.update(1)

        if args.workers <= 1:
            for job in jobs:
                store(one(*job))
        else:
            with ProcessPoolExecutor(args.workers) as ex:
                for r in ex.map(one, *zip(*jobs, strict=True)) if jobs else []:
                    store(r)
    report(done, cases, methods, args.seeds)


def report(rows: list[dict[str, Any]], cases: list[str], methods: list[str], seeds: int) -> None:
    import platform

    print(f"\nmachine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores; "
          f"seeds 0..{seeds - 1}; regret = best - optimum (lower is better)")
    w = max(8, *map(len, methods))  # the method column
    for case in cases:
        paper = CASES[case][3]
        print(f"\n{case} (budget {CASES[case][2]}; paper LaP3 {paper})")
        print(f"  {'method':{w}s} {'median regret':>14s} {'mean':>9s} {'median s/run':>13s} "
              f"{'overhead ms/eval':>17s}")
        stats: dict[str, tuple[float, float]] = {}
        for m in methods:
            rs = [r for r in rows if r["case"] == case and r["method"] == m and r["seed"] < seeds]
            if not rs:
                continue
            reg = np.array([r["regret"] for r in rs])
            wall = np.median([r["wall"] for r in rs])
            ovh = 1e3 * np.median([r["overhead_per_eval"] for r in rs])
            stats[m] = (float(np.median(reg)), float(ovh))
            print(f"  {m:{w}s} {np.median(reg):14.4g} {reg.mean():9.4g} {wall:13.2f} {ovh:17.3f}"
                  f"   (n={len(rs)})")
        if "lap3" in stats:
            reg, ovh = stats["lap3"]
            line = [f"lap3 vs paper {reg / paper:.2f}x"]
            for peer in ("cmaes", "ngopt"):
                if peer in stats:
                    line.append(f"regret vs {peer} {reg / max(stats[peer][0], 1e-300):.2f}x")
            if "ngopt" in stats:
                line.append(f"overhead vs ngopt {ovh / stats['ngopt'][1]:.2f}x")
            print("  " + "; ".join(line))


if __name__ == "__main__":
    main()
