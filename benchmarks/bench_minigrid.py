"""MiniGrid benchmark (issue 4): mean return ± s.e. and success % over environment seeds, and speed.

    python benchmarks/bench_minigrid.py --seeds 64 --workers 2      # the table
    python benchmarks/bench_minigrid.py --speed                     # DoorKey-6x6 rollouts, timed

Trial i plans environment seed i open-loop with 2000 rollouts (the paper's budget) over the
logits of every step (SPEC 2.2) and executes the best plan. Every finished trial is appended to a
JSON-lines file at once, so an interrupted run resumes (``--out``).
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

TASKS = ("DoorKey-6x6", "DoorKey-8x8", "KeyCorridorS3R3", "KeyCorridorS3R4", "MultiRoom-N4-S5",
         "MultiRoom-N6")
PAPER = {  # appendix tables 13, 17, 19 (mean return, 256 trials)
    "lap3": (0.95, 0.46, -2.27, -4.37, -11.68, -113.53),
    "lap3-mean": (0.98, 0.25, -2.36, -4.36, -11.78, -114.63),
    "lap3-nolatent": (0.98, 0.25, -2.36, -4.36, -11.78, -114.63),  # the paper prints table 13's row
    "lap3-phih": (0.97, 0.48, -2.19, -4.22, -10.68, -112.72),
}
METHODS = ("lap3", "cem", "cmaes", "random")
"""Labels: a registered method with its MiniGrid preset (:func:`lap3.tasks.minigrid.method_preset`).
LaP3 suffixes: ``-mean``, ``-nolatent``, ``-phih`` (tables 13, 17, 19), ``-frames`` (partition on the
raw frames instead of the CNN), ``-norm`` (values normalised by their range, Cp 0.5), ``-cp<c>``
(Cp); ``-s<sigma>`` sets CEM/CMA-ES's sigma; ``-ar`` (any method) searches AR(1)-correlated logit
coordinates (rho = AR_RHO, :class:`lap3.action_noise.AR1Actions`)."""
BUDGET = 2000
BATCH = 20  # candidates per ask: rollouts are simulated in batches


AR_RHO = 0.9


def method_options(label: str) -> tuple[str, dict[str, Any], str, float]:
    """(registered method, options, latent of the objective, action correlation) of a label."""
    from lap3.tasks.minigrid import ABLATIONS, method_preset

    base, *mods = label.split("-")
    opts = method_preset(base)
    latent = "cnn" if base == "lap3" else "none"
    rho = 0.0
    for m in mods:
        if m == "ar":
            rho = AR_RHO
        elif base == "lap3" and m == "norm":
            opts.update(normalize=True, cp=0.5)
        elif base == "lap3" and m == "persist":
            opts["persist"] = True
        elif base == "lap3" and m.startswith("smin") and m[4:].replace(".", "").isdigit():
            opts["sigma_min"] = float(m[4:])
        elif base == "lap3" and m in ABLATIONS:
            opts.update(ABLATIONS[m])
            latent = "none" if m == "nolatent" else latent
        elif base == "lap3" and m == "frames":
            latent = "frames"
        elif m.startswith("cp") and m[2:].replace(".", "").isdigit():
            opts["cp"] = float(m[2:])
        elif m.startswith("s") and m[1:].replace(".", "").isdigit():
            opts["sigma"] = float(m[1:])
        else:
            raise ValueError(f"label {label!r}: unknown modifier {m!r}")
    return base, opts, latent, rho


def one(task: str, label: str, seed: int, budget: int = BUDGET) -> dict[str, Any]:
    import lap3
    from lap3.action_noise import AR1Actions
    from lap3.tasks.minigrid import MiniGridObjective

    method, opts, latent, rho = method_options(label)
    obj = MiniGridObjective(task, seed, latent)
    basis = AR1Actions(obj.horizon, obj.action_dim, rho)  # identity for rho = 0

    def f(U: Any) -> Any:
        return obj(basis.to_actions(U))

    t0 = time.perf_counter()
    res = lap3.maximize(f, obj.space, budget, method=method, seed=seed, vectorized=True,
                        batch_size=BATCH, **opts)
    wall = time.perf_counter() - t0
    out = obj.outcome(basis.to_actions(res.x[None]))
    return {"task": task, "method": label, "seed": seed, "budget": budget, "success": out["success"],
            "return": out["return"], "wall": wall}


def table(rows: list[dict[str, Any]], methods: list[str], tasks: list[str], budget: int = BUDGET) -> None:
    print(f"\nmean return ± s.e. / success % over environment seeds; budget {budget}; "
          "[paper, tables 13/17/19]")
    print(f"{'method':16s}" + "".join(f"{t:>30s}" for t in tasks) + f"{'median s/trial':>16s}")
    for m in methods:
        cells, walls = [], []
        for t in tasks:
            rs = [r for r in rows if r["task"] == t and r["method"] == m]
            walls += [r["wall"] for r in rs]
            if not rs:
                cells.append(f"{'—':>30s}")
                continue
            ret = np.array([r["return"] for r in rs])
            se = ret.std(ddof=1) / np.sqrt(len(ret)) if len(ret) > 1 else 0.0
            succ = 100 * np.mean([r["success"] for r in rs])
            paper = PAPER.get(m, (None,) * len(TASKS))[TASKS.index(t)] if t in TASKS else None
            ptxt = f" [{paper}]" if paper is not None else ""
            cells.append(f"{ret.mean():7.2f}±{se:5.2f} /{succ:5.1f}%{ptxt}".rjust(30))
        print(f"{m:16s}" + "".join(cells) + f"{np.median(walls) if walls else float('nan'):16.2f}")
    print("n = " + ", ".join(f"{m}: {sum(r['method'] == m for r in rows)}" for m in methods))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--seeds", type=int, default=64)
    ap.add_argument("--tasks", default=",".join(TASKS))
    ap.add_argument("--methods", default=",".join(METHODS))
    ap.add_argument("--seed-offset", type=int, default=0,
                    help="first environment seed (tuning runs use seeds apart from the table's)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default="benchmarks/results/minigrid.jsonl")
    ap.add_argument("--budget", type=int, default=BUDGET, help="rollouts per trial (use its own --out)")
    ap.add_argument("--speed", action="store_true", help="time DoorKey-6x6 rollouts instead")
    ap.add_argument("--table", action="store_true", help="print the table of the stored trials only")
    args = ap.parse_args()
    if args.speed:
        from bench_minigrid_speed import speed

        speed()
        return
    tasks, methods = args.tasks.split(","), args.methods.split(",")
    for m in methods:
        method_options(m)  # fail early on a bad label
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    rows = [json.loads(x) for x in out.read_text().splitlines() if x.strip()] if out.exists() else []
    have = {(r["task"], r["method"], r["seed"]) for r in rows}
    seeds = range(args.seed_offset, args.seed_offset + args.seeds)
    jobs = [(t, m, s) for s in seeds for t in tasks for m in methods if (t, m, s) not in have]
    if not args.table and jobs:
        from tqdm import tqdm

        with out.open("a") as fh, tqdm(total=len(jobs), desc="trials") as bar, \
                ProcessPoolExecutor(max(1, args.workers)) as ex:
            futs = [ex.submit(one, *j, args.budget) for j in jobs]
            for f in futs:
                r = f.result()
                fh.write(json.dumps(r) + "\n")
                fh.flush()
                rows.append(r)
                bar.update(1)
    table([r for r in rows if r["seed"] in seeds and r["budget"] == args.budget], methods, tasks,
          args.budget)


if __name__ == "__main__":
    main()
