"""Molecular design (issue 14; appendix H.3, tables 9, 15, 20): best score per run.

    python benchmarks/bench_molecules.py --seeds 16 --workers 2            # table 9 (and NGOpt)
    python benchmarks/bench_molecules.py --table 15 --seeds 16             # max vs mean UCB
    python benchmarks/bench_molecules.py --table 20 --seeds 16             # with vs without the latent
    python benchmarks/bench_molecules.py --report --pictures lap3_out/mols # table + best-molecule PNGs

Every trial runs one method for the objective's budget (1000 queries for QED, 4000 for the
others; appendix H.3) in the 32-d latent of lap3's shipped SELFIES VAE, or, with ``-strings``,
over strings of 50 SELFIES symbols (table 20), and records the best score and the run's five
best distinct molecules (SMILES). Records are appended to a JSON-lines file as they finish, so
an interrupted run resumes. Every method gets its paper preset (LaP3: Cp 0.5, one candidate per
selection, the authors' code choices; docs/protocol.md §5).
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
from lap3.molecules.objectives import OBJECTIVES  # noqa: E402  (qed, plogp, then the 7 MPOs)

TABLES = {
    "9": ("random", "cem", "cmaes", "lamcts", "nevergrad", "lap3", "lap3-rec"),
    "15": ("lap3", "lap3-mean"),
    "20": ("lap3", "lap3-strings", "random-strings", "cmaes-strings"),
}
"""Rows of each table. ``nevergrad`` is NGOpt in the latent (the peer a user would pick);
``lap3-rec`` is lap3's recommended preset (one persistent CMA-ES run, restarts placed by the
tree, 20 candidates per ask). Modifiers:
``-mean`` (UCB on the node's mean), ``-fp`` (partition on the molecule's Morgan fingerprint),
``-strings`` (the string space), ``-cp<c>``, ``-batch<n>``, and ``-<option>=<value>`` for any
option of the method (e.g. ``lap3-rec-sigma_min=0``, ``cmaes-popsize=14``)."""
OLD_REC = "lap3-rec-persist=false-first_from_prior=false-cp0.02-stall=0"
"""The recommended preset before 2026-12-23 (Cp 0.02, a fresh warm start per selection)."""
NAMES = {"lap3-rec": "LaP³, recommended", "lap3": "LaP³, paper preset", "nevergrad": "NGOpt",
         "cem": "CEM", "cmaes": "CMA-ES", "random": "RS", "lamcts": "LaMCTS",
         OLD_REC: "LaP³, recommended until 2026-12-23", "lap3-rec-stall=0": "LaP³, no restarts",
         "lap3-rec-restart=prior": "LaP³, restarts from the prior"}
"""Column names of ``--markdown`` (other labels are printed as they are)."""
PAPER_QED = {"lap3": 0.916}
"""The paper's best QED of LaP3 at 1000 queries (table 9; hgraph2graph's latent)."""


def method_options(label: str) -> tuple[str, dict[str, Any], dict[str, Any], int | None, str]:
    """(registered method, options, task options, candidates per ask, space suffix) of a label."""
    from lap3.cli import parse_option
    from lap3.optimizers.presets import preset

    base, *mods = label.split("-")
    p = preset("paper", base, "molecules")
    opts, task_opts = dict(p.method), dict(p.task)
    batch = p.planner.get("batch_size")
    if base == "lap3" and "rec" in mods:  # the other modifiers ride on it, in any order
        rec = preset("recommended", "lap3", "molecules")
        opts, batch = dict(rec.method), rec.planner.get("batch_size")
    suffix = ""
    for m in mods:
        if m == "strings":
            suffix = "-strings"
        elif base == "lap3" and m == "mean":
            opts["node_value"] = "mean"
        elif base == "lap3" and m == "fp":
            task_opts["latent"] = "fingerprint"
        elif base == "lap3" and m == "rec":
            pass  # applied before the loop
        elif base == "lap3" and m.startswith("cp") and m[2:].replace(".", "").isdigit():
            opts["cp"] = float(m[2:])
        elif m.startswith("batch") and m[5:].isdigit():
            batch = int(m[5:])
        elif "=" in m:
            try:
                key, value = parse_option(m)  # as ``lap3 plan -o key=value`` reads it
            except argparse.ArgumentTypeError as e:
                raise ValueError(f"label {label!r}: {e}") from None
            opts[key] = value
        else:
            raise ValueError(f"label {label!r}: unknown modifier {m!r}")
    return base, opts, task_opts, (None if batch is None else int(batch)), suffix


def one(objective: str, label: str, seed: int, weights: str | None = None) -> dict[str, Any]:
    """One trial as a JSON-lines record."""
    from lap3.molecules.objectives import WORST
    from lap3.planning.episode import run_episode

    method, opts, task_opts, batch, suffix = method_options(label)
    if weights:
        task_opts["weights"] = weights
    ep = run_episode(f"mol-{objective}{suffix}", method, preset=None, seed=seed, options=opts,
                     task_options=task_opts, batch_size=batch)
    top = ep.task_object.trial_artifacts(ep)["top"]  # what the runner stores with a trial
    vals = np.asarray(ep.result.history.values, dtype=float)
    return {"objective": objective, "method": label, "seed": seed, "budget": int(len(vals)),
            "best": float(np.max(vals)), "top": top, "wall": ep.wall_s,
            "scored": float(np.mean(vals > WORST[objective]))}


def _mean_se(v: np.ndarray) -> tuple[float, float]:
    return float(v.mean()), float(v.std(ddof=1) / np.sqrt(len(v))) if len(v) > 1 else 0.0


def table(rows: list[dict[str, Any]], methods: list[str], objectives: list[str],
          against: str = "lap3") -> None:
    """Best score per run, mean ± s.e. over seeds, and each method's paired difference from
    ``against`` (same seeds); the last column is the median wall time of a trial."""
    print("\nbest score per run (mean ± s.e. over seeds; higher is better); "
          "budget 1000 queries for QED, 4000 for the others")
    print(f"{'method':16s}" + "".join(f"{o:>17s}" for o in objectives) + f"{'s/trial':>9s}")
    by = {(r["objective"], r["method"], r["seed"]): r for r in rows}
    for m in methods:
        cells, walls = [], []
        for o in objectives:
            rs = [r for (oo, mm, _), r in by.items() if oo == o and mm == m]
            if not rs:
                cells.append(f"{'—':>17s}")
                continue
            mu, se = _mean_se(np.array([r["best"] for r in rs]))
            walls += [r["wall"] for r in rs]
            cells.append(f"{mu:9.4f}±{se:6.4f}".rjust(17))
        print(f"{m:16s}" + "".join(cells) + (f"{np.median(walls):9.1f}" if walls else ""))
    print("trials (" + ", ".join(objectives) + "): "
          + ", ".join(f"{m}: {sum(k[1] == m and k[0] in objectives for k in by)}" for m in methods))
    if against in methods:
        print(f"\npaired difference from {against} (method − {against}, same seeds; mean ± s.e.)")
        for m in methods:
            if m == against:
                continue
            cells = []
            for o in objectives:
                d = np.array(paired_diffs(by, o, m, against, "best"))
                cells.append(f"{'—':>17s}" if len(d) == 0 else
                             "{:+9.4f}±{:6.4f}".format(*_mean_se(d)).rjust(17))
            print(f"{m:16s}" + "".join(cells))
    for o in objectives:
        best = max((r for r in rows if r["objective"] == o and r["top"]), default=None,
                   key=lambda r: r["best"])
        if best is not None:
            print(f"best {o}: {best['best']:.4f} ({best['method']}, seed {best['seed']}): "
                  f"{best['top'][0][0]}")
    if "qed" in objectives and "lap3" in methods:
        q = [r["best"] for r in rows if r["objective"] == "qed" and r["method"] == "lap3"]
        if q:
            print(f"QED, lap3: best over runs {max(q):.4f}, mean {np.mean(q):.4f}; "
                  f"paper's LaP3 {PAPER_QED['lap3']}")


def markdown(rows: list[dict[str, Any]], methods: list[str], objectives: list[str],
             names: dict[str, str] | None = None) -> str:
    """The table as Markdown, one row per objective and one column per method: the best score
    per run, mean ± s.e. over the stored seeds (n in brackets where it differs from the most
    common count), the highest mean in bold."""
    names = names or {}
    best = {(r["objective"], r["method"], r["seed"]): r["best"] for r in rows}  # one per seed
    scores: dict[tuple[str, str], list[float]] = {}
    for (o, m, _), b in best.items():
        scores.setdefault((o, m), []).append(b)
    lines = ["| objective | " + " | ".join(names.get(m, m) for m in methods) + " |",
             "|---|" + "---|" * len(methods)]
    counts = [len(scores.get((o, m), ())) for o in objectives for m in methods]
    usual = max(set(counts), key=counts.count) if counts else 0
    for o in objectives:
        stats = {m: (*_mean_se(np.array(scores[(o, m)])), len(scores[(o, m)]))
                 for m in methods if (o, m) in scores}
        top = max(stats, key=lambda m: stats[m][0]) if stats else None
        cells = []
        for m in methods:
            if m not in stats:
                cells.append("—")
                continue
            mu, se, n = stats[m]
            digits = 2 if abs(mu) >= 2 else 4
            cell = f"{mu:.{digits}f} ± {se:.{digits}f}" + (f" (n={n})" if n != usual else "")
            cells.append(f"**{cell}**" if m == top else cell)
        lines.append(f"| {o} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def pictures(rows: list[dict[str, Any]], methods: list[str], objectives: list[str], folder: Path) -> None:
    """One PNG per objective and method: the best distinct molecules over all its runs."""
    from lap3.molecules.pictures import draw_best

    folder.mkdir(parents=True, exist_ok=True)
    for o in objectives:
        for m in methods:
            pairs = [p for r in rows if r["objective"] == o and r["method"] == m for p in r["top"]]
            path = draw_best(pairs, folder / f"{o}_{m}.png", title=f"{o}, {m}")
            if path is not None:
                print(f"wrote {path}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--seeds", type=int, default=16)
    ap.add_argument("--first-seed", type=int, default=0,
                    help="seeds first-seed .. first-seed + seeds - 1 (e.g. held-out tuning seeds)")
    ap.add_argument("--objectives", default=",".join(OBJECTIVES))
    ap.add_argument("--table", default="9", choices=sorted(TABLES), help="which table's rows")
    ap.add_argument("--methods", default=None, help="labels (default: the table's rows)")
    ap.add_argument("--against", default="lap3", help="label the paired differences are taken from")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--weights", default=None, help="another VAE's .npz (default: the shipped one)")
    ap.add_argument("--out", default="benchmarks/results/molecules.jsonl")
    ap.add_argument("--report", action="store_true", help="print the stored trials' table only")
    ap.add_argument("--pictures", default=None, help="folder for the best molecules' PNG grids")
    ap.add_argument("--markdown", action="store_true",
                    help="also print the table as Markdown (objectives by methods)")
    args = ap.parse_args()
    objectives = args.objectives.split(",")
    methods = args.methods.split(",") if args.methods else list(TABLES[args.table])
    for o in objectives:
        if o not in OBJECTIVES:
            raise SystemExit(f"--objectives: unknown {o!r}; choose from {', '.join(OBJECTIVES)}")
    for m in methods:
        try:
            method_options(m)  # fail early on a bad label
        except ValueError as e:
            raise SystemExit(f"--methods: {e}") from None
    out = Path(args.out)
    rows = load_rows(out)
    have = {(r["objective"], r["method"], r["seed"]) for r in rows}
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    jobs = [(o, m, s) for s in seeds for o in objectives for m in methods
            if (o, m, s) not in have]
    if not args.report:
        rows += run_missing(one, jobs, out, args.workers, extra=(args.weights,))
    rows = [r for r in rows if r["seed"] in seeds]
    table(rows, methods, objectives, args.against)
    if args.markdown:
        print("\n" + markdown(rows, methods, objectives, NAMES))
    if args.pictures:
        pictures(rows, methods, objectives, Path(args.pictures))


if __name__ == "__main__":
    main()
