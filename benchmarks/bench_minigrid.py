"""MiniGrid benchmark (issue 4): mean return ± s.e. and success % over environment seeds, and speed.

    python benchmarks/bench_minigrid.py --seeds 64 --workers 2      # the table
    python benchmarks/bench_minigrid.py --speed                     # DoorKey-6x6 rollouts, timed

Trial i plans environment seed i open-loop with 2000 rollouts (the paper's budget) over the
logits of every step (docs/tasks.md §8) and executes the best plan. Every finished trial is appended to a
JSON-lines file at once, so an interrupted run resumes (``--out``).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import Any

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_v] = "1"

import numpy as np  # noqa: E402

from _trials import episode_row, load_rows, paired_diffs, reuse_verified, run_missing  # noqa: E402
from lap3.envs.minigrid_tasks import TASKS as _GRID_TASKS  # noqa: E402
from lap3.runner.tables_minigrid import PAPER_RETURNS  # noqa: E402

TASKS = tuple(_GRID_TASKS)
PAPER = {label: tuple(m for m, _ in PAPER_RETURNS[row]) for label, row in (
    ("lap3", "LaP3"), ("lap3-mean", "LaP3-mean"), ("lap3-nolatent", "LaP3-nolatent"),
    ("lap3-phih", "LaP3-latent Φh"))}
"""The paper's mean returns per label (appendix tables 13, 17, 19)."""
METHODS = ("lap3", "cem", "cmaes", "random")
"""Labels: a registered method with its MiniGrid preset (:mod:`lap3.optimizers.presets`).
``lap3`` is the paper preset: the authors' code, one candidate per selection (``-batch20``: 20
per ask; ``-code0``: none of the authors' code-level choices, lap3's earlier paper preset).
LaP3 suffixes: ``-mean``, ``-nolatent``, ``-phih`` (tables 13, 17, 19), ``-frames`` (partition on
the raw frames instead of the CNN), ``-state`` (on the state latent,
:mod:`lap3.latents.grid_state`), ``-norm`` (values normalised by their range, Cp 0.5), ``-cp<c>``
(Cp), ``-cat`` the categorical inner sampler (mutation and crossover of the leaf's best argmax
plans, docs/algorithm.md §6), ``-leng`` its Lengler schedule and ``-suf<percent>`` its suffix
redraws, ``-i<n>`` the initial prior samples,
``-std`` lap3's standardised split (the authors' is raw) and ``-vw<w>`` its value weight;
``-nov<w>`` a novelty bonus of weight w in the tree's utilities and ``-novk<k>`` its neighbours
(:mod:`lap3.partition.novelty`);
``-s<sigma>`` sets CEM/CMA-ES's sigma, ``-b<beta>`` iCEM's noise colour; ``-ar`` (any
method) searches AR(1)-correlated logit
coordinates (rho = AR_RHO, :class:`lap3.planning.action_noise.AR1Actions`)."""
BUDGET = 2000
BATCH = 20  # candidates per ask: rollouts are simulated in batches


AR_RHO = 0.9


def method_options(label: str) -> tuple[str, dict[str, Any], str, float, int]:
    """(registered method, options, latent of the objective, action correlation, candidates per
    ask) of a label."""
    from lap3.optimizers.presets import CODE_CHOICES_OFF, preset
    from lap3.tasks.minigrid import ABLATIONS

    base, *mods = label.split("-")
    p = preset("paper", base, "minigrid")
    opts = p.method
    batch = int(p.planner.get("batch_size", BATCH))
    latent = "cnn" if base == "lap3" else "none"
    rho = 0.0
    for m in mods:
        if base == "lap3" and m == "batch20":
            batch = BATCH
        elif base == "lap3" and m == "code0":  # lap3's earlier paper preset: no code-level choice
            opts.update(CODE_CHOICES_OFF)
            batch = BATCH
        elif m == "ar":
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
        elif base == "lap3" and m in ("frames", "state", "progress"):
            latent = m
        elif base == "lap3" and m == "cat":  # breed argmax plans instead of moving logits
            opts["sampler"] = "categorical"
        elif base == "lap3" and m.startswith("suf") and m[3:].isdigit():  # -suf50: suffix 0.5
            opts["suffix"] = int(m[3:]) / 100
        elif base == "lap3" and m == "std":  # z-score the latent (lap3's split) instead of raw
            opts["standardize"] = True
        elif base == "lap3" and m.startswith("vw") and m[2:].replace(".", "").isdigit():
            opts["value_weight"] = float(m[2:])
        elif base == "lap3" and m.startswith("novk") and m[4:].isdigit():  # -novk10: neighbours
            opts["novelty_k"] = int(m[4:])
        elif base == "lap3" and m.startswith("nov") and m[3:].replace(".", "").isdigit():
            opts["novelty"] = float(m[3:])  # -nov0.3: novelty bonus weight
        elif base == "lap3" and m.startswith("i") and m[1:].isdigit():  # -i200: n_init 200
            opts["n_init"] = int(m[1:])
        elif base == "lap3" and m == "leng":
            opts["mutation_schedule"] = "lengler"
        elif m.startswith("cp") and m[2:].replace(".", "").isdigit():
            opts["cp"] = float(m[2:])
        elif m.startswith("s") and m[1:].replace(".", "").isdigit():
            opts["sigma"] = float(m[1:])
        elif base == "icem" and m.startswith("b") and m[1:].replace(".", "").isdigit():
            opts["noise_beta"] = float(m[1:])
        else:
            raise ValueError(f"label {label!r}: unknown modifier {m!r}")
    return base, opts, latent, rho, batch


def one(task: str, label: str, seed: int, budget: int = BUDGET) -> dict[str, Any]:
    """One trial: :func:`lap3.planning.episode.run_episode` with the label's options."""
    method, opts, latent, rho, batch = method_options(label)
    return episode_row(task, label, seed, budget, method, opts, latent, rho, batch)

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


def paired(rows: list[dict[str, Any]], methods: list[str], tasks: list[str], against: str) -> None:
    """Each method's paired difference of return from ``against`` (same tasks and seeds)."""
    by = {(r["task"], r["method"], r["seed"]): r["return"] for r in rows}
    print(f"\npaired difference of return from {against} (mean ± s.e. over shared seeds)")
    for m in methods:
        if m == against:
            continue
        cells = []
        for t in tasks:
            d = np.array([v - by[(t, against, s)] for (tt, mm, s), v in by.items()
                          if tt == t and mm == m and (t, against, s) in by])
            se = d.std(ddof=1) / np.sqrt(len(d)) if len(d) > 1 else 0.0
            cells.append(f"{'—':>18s}" if not len(d) else f"{d.mean():+8.2f}±{se:5.2f}".rjust(18))
        print(f"{m:16s}" + "".join(cells))


def target_margins(rows: list[dict[str, Any]], method: str, peers: list[str], tasks: list[str],
                   key: str = "return") -> list[tuple[str, str, float, float, float]]:
    """Issue 16 §2's test: per task, ``method``'s smallest lead over the peers.

    Peers are grouped by their base name (``icem-b0`` and ``icem-b1`` are one peer, iCEM); each
    group is represented on each task by its label with the highest mean ``key`` there (its best
    β, chosen after the fact, which favours the peer). Returns, per task, (task, the closest
    peer's label, mean paired difference, its s.e., their ratio z), z = ±inf for a difference
    with no spread.
    """
    by = {(r["task"], r["method"], r["seed"]): r for r in rows}
    groups: dict[str, list[str]] = {}
    for p in peers:
        groups.setdefault(p.split("-")[0], []).append(p)
    out = []
    for t in tasks:
        worst: tuple[str, str, float, float, float] | None = None
        mine = [s for (tt, m, s) in by if tt == t and m == method]
        for labels in groups.values():
            means = {lab: [by[(t, lab, s)][key] for s in mine if (t, lab, s) in by]
                     for lab in labels}
            best = max(labels, key=lambda lab: float(np.mean(means[lab])) if means[lab] else -np.inf)
            d = np.array(paired_diffs(by, t, method, best, key))
            if len(d) < 2:
                continue
            se = float(d.std(ddof=1) / np.sqrt(len(d)))
            m = float(d.mean())
            z = m / se if se > 0 else (np.inf if m > 0 else -np.inf if m < 0 else 0.0)
            if worst is None or z < worst[4]:
                worst = (t, best, m, se, z)
        if worst is not None:
            out.append(worst)
    return out


def print_target(rows: list[dict[str, Any]], method: str, peers: list[str], tasks: list[str]) -> None:
    """Print :func:`target_margins` and how many tasks clear 2 s.e. (issue 16 §2 asks for 4 of 6)."""
    print(f"\n{method} against every peer (each at its best label per task): smallest paired lead in return")
    margins = target_margins(rows, method, peers, tasks)
    for t, lab, m, se, z in margins:
        print(f"  {t:18s} closest {lab:22s} {m:+8.2f} ± {se:5.2f}  ({z:+.1f} s.e.)")
    n_ahead = sum(z > 2 for *_, z in margins)
    print(f"  ahead of every peer by more than 2 s.e. on {n_ahead} of {len(margins)} tasks")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--seeds", type=int, default=64)
    ap.add_argument("--tasks", default=",".join(TASKS))
    ap.add_argument("--methods", default=",".join(METHODS))
    ap.add_argument("--first-seed", "--seed-offset", dest="seed_offset", type=int, default=0,
                    help="first environment seed (tuning runs use seeds apart from the table's)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default="benchmarks/results/minigrid_authors.jsonl",
                    help="records (minigrid.jsonl: lap3's earlier paper preset, before the authors' code)")
    ap.add_argument("--budget", type=int, default=BUDGET, help="rollouts per trial (use its own --out)")
    ap.add_argument("--speed", action="store_true", help="time DoorKey-6x6 rollouts instead")
    ap.add_argument("--table", action="store_true", help="print the table of the stored trials only")
    ap.add_argument("--reuse", default=None, metavar="FILE",
                    help="copy these labels' trials from an older records file, after re-running "
                         "--verify of each and finding them unchanged (e.g. the peers' rows)")
    ap.add_argument("--verify", type=int, default=3, help="trials re-run per label with --reuse")
    ap.add_argument("--against", default="lap3", help="label of the paired differences")
    ap.add_argument("--target", default=None, metavar="LABEL",
                    help="issue 16 §2: LABEL's smallest lead over the other methods per task")
    args = ap.parse_args()
    if args.speed:
        from bench_minigrid_speed import speed

        speed()
        return
    tasks, methods = args.tasks.split(","), args.methods.split(",")
    for m in methods:
        method_options(m)  # fail early on a bad label
    out = Path(args.out)
    rows = load_rows(out)
    have = {(r["task"], r["method"], r["seed"]) for r in rows}
    seeds = range(args.seed_offset, args.seed_offset + args.seeds)
    if args.reuse and not args.table:
        rows += reuse_verified(one, Path(args.reuse), out, methods, tasks, seeds, args.budget, args.verify)
        have = {(r["task"], r["method"], r["seed"]) for r in rows}
    jobs = [(t, m, s) for s in seeds for t in tasks for m in methods if (t, m, s) not in have]
    if not args.table:
        rows += run_missing(one, jobs, out, args.workers, (args.budget,))
    rows = [r for r in rows if r["seed"] in seeds and r["budget"] == args.budget]
    table(rows, methods, tasks, args.budget)
    if args.against in methods:
        paired(rows, methods, tasks, args.against)
    if args.target:
        print_target(rows, args.target, [m for m in methods if m != args.target], tasks)


if __name__ == "__main__":
    main()
