"""Compiler phase ordering (issue 13; appendix H.2, tables 8, 14, 18): executed instructions per program.

    python benchmarks/bench_compiler.py --seeds 8 --workers 2          # table 8 (and peers)
    python benchmarks/bench_compiler.py --table 14 --seeds 8           # max vs mean UCB
    python benchmarks/bench_compiler.py --table 18 --seeds 8           # with vs without the latent
    python benchmarks/bench_compiler.py --tune --seeds 8               # Cp on the held-out program
    python benchmarks/bench_compiler.py --speed                        # time per evaluation / run

Every trial runs 50 pass sequences of 45 passes on one program with one method (seed = the
method's seed: the environment is deterministic) and keeps the best; its executed instruction
count under callgrind (docs/tasks.md §10) is the trial's result. -O0, -O3 and -O3 without its
vectorisers (``o3nv``) are one row each.
Records are appended to a JSON-lines file as they finish, so an interrupted run resumes;
evaluations are cached on disk by sequence (``LAP3_COMPILER_CACHE``), which changes no result.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path
from typing import Any

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_v] = "1"

import numpy as np  # noqa: E402

from _trials import load_rows, run_missing  # noqa: E402
from lap3.envs.compiler.environment import HELD_OUT, PROGRAMS  # noqa: E402

BUDGET = 50
TABLES = {
    "8": ("o0", "o3", "o3nv", "random", "cmaes", "opentuner", "nevergrad", "lap3", "lap3-rec"),
    "14": ("lap3", "lap3-mean"),
    "18": ("lap3", "lap3-nolatent"),
}
"""Rows of each table. ``opentuner`` is the paper's OpenTuner baseline (its default ensemble over
45 categorical variables); ``nevergrad`` is NGOpt over the same variables (the peer a user would
pick today; ``-1p1``: its DiscreteOnePlusOne, the worst on the held-out crc32); ``lap3-rec``
is lap3's recommended preset (values normalised, Cp 0.5, 2 candidates per ask). More LaP3
modifiers: ``-cat`` the categorical inner sampler, ``-leng`` its Lengler schedule, ``-mr<x>`` its
mutation rate, ``-xo<p>`` its crossover probability, ``-sh<p>`` its shift probability, ``-ni<n>``
n_init, ``-cp<c>``, ``-smin<x>`` (sigma_min), ``-mean``, ``-nolatent``, ``-batch2``."""
CPS = (0.5, 1.0, 2.0, 4.0)
"""Cp values tried on the held-out program (appendix H.2 leaves Cp open)."""
PAPER_TABLE8 = {
    "o0": (41260, 12633, 199345, 9258, 8130, 42085, 10489, 58400, 269653),
    "o3": (16844, 9937, 188237, 5936, 7137, 33244, 8266, 52256, 226235),
    "cmaes": (10451, 10093, 180198, 5996, 6294, 9644, 8280, 50869, 209142),
    "lap3": (10451, 9753, 180179, 5702, 6178, 9644, 8282, 47745, 209142),
}
"""The paper's HLS cycle counts (table 8), for their ratios to -O3 only: lap3 counts executed
instructions of its own programs, so only ratios can be set side by side."""


def method_options(label: str) -> tuple[str, dict[str, Any], str, int]:
    """(registered method, options, task latent, candidates per ask) of a label."""
    from lap3.optimizers.presets import preset

    base, *mods = label.split("-")
    p = preset("paper", base, "compiler")
    opts = dict(p.method)
    latent = str(p.task.get("latent", "features"))
    batch = int(p.planner.get("batch_size", 2))
    for m in mods:
        if base == "lap3" and m == "mean":
            opts["node_value"] = "mean"
        elif base == "lap3" and m == "nolatent":
            opts["latent"], latent = "x", "none"
        elif base == "lap3" and m == "rec":  # lap3's recommended preset, with its batch
            rec = preset("recommended", "lap3", "compiler")
            opts, batch = dict(rec.method), int(rec.planner.get("batch_size", 2))
        elif base == "lap3" and m.startswith("cp") and m[2:].replace(".", "").isdigit():
            opts["cp"] = float(m[2:])
        elif base in ("lap3", "cmaes") and m.startswith("smin") and m[4:].replace(".", "").isdigit():
            opts["sigma_min" if base == "lap3" else "sigma"] = float(m[4:])
        elif base == "lap3" and m == "cat":  # the categorical inner sampler
            opts.update(sampler="categorical", categories=46)
        elif base == "lap3" and m == "leng":
            opts["mutation_schedule"] = "lengler"
        elif base == "lap3" and m.startswith("mr") and m[2:].replace(".", "").isdigit():
            opts["mutation_rate"] = float(m[2:])
        elif base == "lap3" and m.startswith("xo") and m[2:].replace(".", "").isdigit():
            opts["crossover"] = float(m[2:])
        elif base == "lap3" and m.startswith("sh") and m[2:].replace(".", "").isdigit():
            opts["shift"] = float(m[2:])
        elif base == "lap3" and m.startswith("ni") and m[2:].isdigit():
            opts["n_init"] = int(m[2:])
        elif base == "lap3" and m == "batch2":
            batch = 2
        elif base == "nevergrad" and m == "1p1":
            opts["optimizer"] = "DiscreteOnePlusOne"
        else:
            raise ValueError(f"label {label!r}: unknown modifier {m!r}")
    return base, opts, latent, batch


def one(program: str, label: str, seed: int, budget: int = BUDGET) -> dict[str, Any]:
    """One trial (or the -O0/-O3 row) as a JSON-lines record."""
    from lap3.envs.compiler.passes import flags
    from lap3.planning.episode import run_episode
    from lap3.tasks.compiler import CompilerObjective

    t0 = time.perf_counter()
    if label in ("o0", "o3", "o3nv"):
        task = CompilerObjective(program)
        ev = {"o0": task.env.o0, "o3": task.env.o3}.get(label) or task.env.o3_novec
        return {"program": program, "method": label, "seed": seed, "budget": 0,
                "instructions": ev.cost, "ir_instructions": ev.ir_instructions,
                "ratio_o3": ev.cost / task.env.o3.cost, "ok": ev.ok, "wall": time.perf_counter() - t0,
                "passes": label}
    method, opts, latent, batch = method_options(label)
    ep = run_episode(f"compiler-{program}", method, preset=None, budget=budget, seed=seed,
                     options=opts, task_options={"latent": latent}, batch_size=batch)
    task = ep.task_object
    seq = task.actions(ep.x[None])[0].tolist()
    m = ep.metrics
    return {"program": program, "method": label, "seed": seed, "budget": budget,
            "instructions": m["instructions"], "ir_instructions": m["ir_instructions"],
            "ratio_o3": m["ratio_o3"], "ok": bool(m["ok"]), "wall": ep.wall_s,
            "passes": " ".join(flags(seq))}


def table(rows: list[dict[str, Any]], methods: list[str], programs: list[str]) -> None:
    """Mean executed instructions ± s.e. per program, each method's ratio to -O3."""
    print("\nexecuted instructions (mean ± s.e. over seeds; -O0/-O3 deterministic); "
          f"{BUDGET} sequences of 45 passes per trial")
    print(f"{'method':16s}" + "".join(f"{p:>20s}" for p in programs)
          + f"{'mean x O3':>11s}{'<= O3':>7s}{'<= O3nv':>9s}{'s/trial':>9s}")

    def ref(label: str) -> dict[str, float | None]:
        return {p: next((r["instructions"] for r in rows if r["program"] == p and r["method"] == label),
                        None) for p in programs}

    o3, o3nv = ref("o3"), ref("o3nv")
    for m in methods:
        cells, ratios, wins, wins_nv, walls = [], [], 0, 0, []
        for p in programs:
            rs = [r for r in rows if r["program"] == p and r["method"] == m]
            if not rs:
                cells.append(f"{'—':>20s}")
                continue
            v = np.array([r["instructions"] for r in rs], dtype=float)
            walls += [r["wall"] for r in rs]
            se = v.std(ddof=1) / np.sqrt(len(v)) if len(v) > 1 else 0.0
            cells.append(f"{v.mean():11,.0f}±{se:7,.0f}".rjust(20))
            if o3[p]:
                ratios.append(v.mean() / o3[p])
                wins += v.mean() <= o3[p]
            nv = o3nv[p]
            wins_nv += nv is not None and v.mean() <= nv
        n_ok, n_nv = len(ratios), sum(o3nv[p] is not None for p in programs)
        print(f"{m:16s}" + "".join(cells)
              + (f"{np.mean(ratios):11.4f}{wins:4d}/{n_ok}" if ratios else f"{'—':>11s}{'':7s}")
              + (f"{wins_nv:6d}/{n_nv}" if n_nv else f"{'—':>9s}")
              + f"{np.median(walls):9.1f}")
    print("n = " + ", ".join(f"{m}: {sum(r['method'] == m for r in rows)}" for m in methods))
    paper = {m: np.mean([a / b for a, b in zip(v, PAPER_TABLE8["o3"], strict=True)])
             for m, v in PAPER_TABLE8.items()}
    print("paper (HLS cycles), mean ratio to -O3: "
          + ", ".join(f"{m} {r:.4f}" for m, r in paper.items()))


def speed(program: str = "sha", workers: int = 2) -> None:
    """Time one evaluation and one 50-sequence run with ``workers`` parallel evaluations, on a
    fresh cache (nothing served from disk)."""
    from lap3.envs.compiler.environment import CompilerEnv
    from lap3.planning.episode import run_episode

    with tempfile.TemporaryDirectory() as d:
        t = time.perf_counter()
        env = CompilerEnv(program, cache_dir=d)
        t_init = time.perf_counter() - t
        rng = np.random.default_rng(0)
        times = []
        for _ in range(10):
            s = rng.integers(0, 46, 45).tolist()
            t = time.perf_counter()
            env.evaluate(s)
            times.append(time.perf_counter() - t)
        print(f"{program}: set-up (IR, -O0, -O3) {t_init:.2f} s; one evaluation: median "
              f"{np.median(times):.3f} s (min {min(times):.3f}, max {max(times):.3f}) over 10 sequences")
    for method in ("random", "lap3"):
        with tempfile.TemporaryDirectory() as d:
            t = time.perf_counter()
            ep = run_episode(f"compiler-{program}", method, preset="paper", seed=0,
                             task_options={"cache_dir": d, "workers": workers}, batch_size=workers)
            print(f"{method:8s} 50-sequence run, {workers} parallel evaluations, batches of {workers}: "
                  f"{time.perf_counter() - t:.1f} s (search {ep.wall_s:.1f} s), "
                  f"{ep.metrics['ratio_o3']:.4f} x -O3")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--programs", default=",".join(PROGRAMS))
    ap.add_argument("--table", default="8", choices=sorted(TABLES), help="which table's rows")
    ap.add_argument("--methods", default=None, help="labels (default: the table's rows)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default="benchmarks/results/compiler.jsonl")
    ap.add_argument("--tune", action="store_true", help=f"Cp {CPS} on {', '.join(HELD_OUT)}")
    ap.add_argument("--speed", action="store_true", help="time evaluations and one run")
    ap.add_argument("--report", action="store_true", help="print the stored trials' table only")
    args = ap.parse_args()
    if args.speed:
        speed(workers=args.workers)
        return
    if args.tune:
        programs, methods = list(HELD_OUT), ["o0", "o3"] + [f"lap3-cp{c:g}" for c in CPS]
    else:
        programs = args.programs.split(",")
        methods = args.methods.split(",") if args.methods else list(TABLES[args.table])
    refs = ("o0", "o3", "o3nv")  # deterministic reference rows: one each (seed 0)
    for m in methods:
        if m not in refs:
            method_options(m)  # fail early on a bad label
    out = Path(args.out)
    rows = load_rows(out)
    have = {(r["program"], r["method"], r["seed"]) for r in rows}
    jobs = [(p, m, s) for s in range(args.seeds) for p in programs for m in methods
            if (p, m, s if m not in refs else 0) not in have and (m not in refs or s == 0)]
    if not args.report:
        rows += run_missing(one, jobs, out, args.workers)
    table([r for r in rows if r["seed"] < args.seeds], methods, programs)


if __name__ == "__main__":
    main()
