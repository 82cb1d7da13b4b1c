"""Navigation benchmark (issue 3): success % over environment seeds, and the speed breakdown.

    python benchmarks/bench_nav.py --seeds 64 --workers 2           # success table
    python benchmarks/bench_nav.py --speed                          # one MazeS3 trial, timed
    python benchmarks/bench_nav.py --report --seeds 32 --methods lap3-paper,lap3-paper-code0 \
        --against lap3-paper                                        # stored rows, paired deltas

Trial i plans environment seed i open-loop with 2000 rollouts (the paper's budget) and executes
the best plan; success % is reported with its standard error. Every finished trial is appended
to a JSON-lines file at once, so an interrupted run resumes (``--out``).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import Any

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_v] = "1"

import numpy as np  # noqa: E402

from _trials import TURBO_BEFORE, episode_row, load_rows, part_timer, run_missing  # noqa: E402

PAPER = {  # table 5 (success %, 256 trials)
    "lap3-paper": (57.0, 89.1, 45.3), "cem": (25.0, 69.9, 0.4), "cmaes": (23.8, 79.7, 1.2),
    "random": (0.4, 0.0, 3.1), "lamcts": (23.4, 20.3, 0.8), "voot": (26.2, 0.0, 0.0),
    "randdoot": (25.0, 0.0, 0.0), "lap3-paper-mean": (43.4, 83.6, 16.0),
    "lap3-paper-nolatent": (26.6, 54.3, 2.3), "lap3-paper-notree": (24.6, 0.0, 2.7),
    "lap3-paper-noucb": (28.1, 76.6, 1.6), "lap3-paper-cp1": (52.7, 89.5, 6.6),
    "lap3-paper-cp2": (57.0, 89.1, 23.1), "lap3-paper-cp4": (53.5, 87.1, 45.3),
}
TASKS = ("MazeS3", "FourRooms", "SelectObj")
METHODS = ("lap3", "lap3-paper", "cem", "cmaes", "random", "random-s8", "lamcts", "voot", "randdoot")
"""Labels: a registered method with its navigation preset; ``lap3`` is the recommended preset's
optimiser options without the novelty bonus and the continuations, and with 50 initial samples
and rebuilds every 50 evaluations (the preset until 2026-12-24, which the older records
measured; the recommended preset now is ``lap3-ar-strict-nov4-suffix=0.5`` from 500 rollouts on
and ``lap3-ar-i20-r20-strict-nov2-suffix=0.5`` at 200, :func:`lap3.optimizers.presets.nav_schedule`
and :data:`lap3.optimizers.presets.NAV_SUFFIX`, with ``-ar95`` on FourRooms below 500,
:func:`lap3.optimizers.presets.nav_action_corr`), ``lap3-paper`` the authors'.
Suffixes: ``-ar`` searches AR(1)-correlated action coordinates
(rho = AR_RHO, :class:`lap3.planning.action_noise.AR1Actions`), ``-s<sigma>`` sets CEM/CMA-ES's sigma,
``-pos`` partitions on the agent's positions instead of the CNN, ``-end`` on where each rollout
ends; ``-mean``, ``-nolatent``,
``-notree``, ``-noucb`` are LaP3's ablations of table 7, ``-cp<c>`` sets Cp (table 11),
``-L<n>`` caps the tree at n leaves and ``-dil`` splits the most diluted leaf first (appendix
B.5; with ``-L<n>``); ``-nogrow``, ``-recomb``, ``-stdsplit``, ``-ge20``, ``-batch20`` and
``-cnnbg`` revert one of the authors' code choices in ``lap3-paper`` (:data:`CODE_ABLATIONS`),
``-code0`` all of them (lap3's earlier paper preset); ``-grow``, ``-cmaws``, ``-rawsplit``, ``-gt20``,
``-batch1`` and ``-cnnmean`` turn one of them on in the recommended ``lap3`` (:data:`CODE_ON`);
``-strict`` counts a goal only with no wall between agent and goal (any method); ``-b<beta>``
sets the noise colour of iCEM's samples and of LaP3's initial design and warm starts, ``-p<n>``
the population of CEM, iCEM and MPPI, ``-ar<digits>`` the correlation (``-ar95``: rho 0.95), and
``-i<n>`` and ``-r<n>`` LaP3's initial samples and evaluations between rebuilds, ``-nov<w>`` its
novelty bonus (:mod:`lap3.partition.novelty`), ``-k<n>`` LaP3's candidates per ask,
``-<field>=<JSON>`` any other :class:`lap3.optimizers.lap3.LaP3Config` field (``-top_k=10``),
``-turbo`` its
TuRBO inner solver (table 21, also ``lamcts-turbo``; ``-turbowarm``: TuRBO as it was until
2026-12-24, warm GP refits and restarts at the leaf's best point). ``random`` is
the authors' random shooting (actions from N(0, 1)), ``random-s8`` the same from N(0, 8^2)."""
AR_RHO = 0.9
LATENT_MODS = {"pos": "positions", "end": "end"}
"""Label modifiers that set the navigation task's latent (the first listed wins)."""
ABLATIONS: dict[str, dict[str, Any]] = {
    "mean": {"node_value": "mean"}, "nolatent": {"latent": "x"}, "notree": {"descend": False},
    "noucb": {"cp": 0.0},
}
CODE_ABLATIONS: dict[str, tuple[str, ...]] = {
    "nogrow": ("grow_leaves",), "recomb": ("warm_start",),
    "stdsplit": ("standardize", "kmeans_restarts", "svm_max_samples"), "ge20": ("leaf_size",),
}
"""The paper preset with one of the authors' code-level choices reverted to lap3's (issue 12's
ablation rows; ``-batch20`` and ``-cnnbg`` revert the other two: 20 candidates per selection,
and the cached CNN(frames - background) latent)."""
CODE_ON: dict[str, tuple[str, ...]] = {
    on: CODE_ABLATIONS[off] for on, off in (("grow", "nogrow"), ("cmaws", "recomb"), ("rawsplit", "stdsplit"),
                                            ("gt20", "ge20"))
}
"""The recommended preset with one of the authors' code choices turned on (the same items as
:data:`CODE_ABLATIONS`; ``-batch1`` and ``-cnnmean`` the other two): which behaviour of each item
the recommended preset should keep."""
PAPER_BATCH = 1  # the authors' LaP3: one candidate per selection
BUDGET = 2000
BATCH = 20  # candidates per ask: rollouts are simulated in batches
SPEED_PAIRS = 7  # seeds of the alternating LaP3/CMA-ES pairs timed by --speed


def method_options(label: str, task: str) -> tuple[str, dict[str, Any], str, float, int, dict[str, Any]]:
    """(registered method, options, latent of the objective, action correlation, candidates per
    ask, other task options) of a label."""
    from lap3.optimizers.presets import AUTHORS_CODE, CODE_CHOICES_OFF, preset

    parts = label.split("-")
    base, mods = parts[0], parts[1:]
    rho = AR_RHO if "ar" in mods else 0.0
    for m in mods:  # -ar95: rho 0.95
        if m.startswith("ar") and m[2:].isdigit():
            rho = float("0." + m[2:])
    task_opts: dict[str, Any] = {"success": "strict"} if "strict" in mods else {}
    if base == "lap3":
        paper = "paper" in mods
        p = preset("paper" if paper else "recommended", "lap3", "nav", task)
        # the preset until 2026-12-24 (no budget: 50 initial; no novelty, no continuations)
        opts = {**p.method, "novelty": 0.0, "suffix": 0.0}
        latent = next((v for k, v in LATENT_MODS.items() if k in mods), p.task.get("latent", "cnn"))
        batch = int(p.planner.get("batch_size", BATCH))
        for m in mods:  # table 7's ablations, table 11's Cp, the authors' code choices
            if m in ABLATIONS:
                opts.update(ABLATIONS[m])
            elif m in CODE_ABLATIONS:  # back to lap3's own value of those options
                opts.update({k: CODE_CHOICES_OFF[k] for k in CODE_ABLATIONS[m]})
            elif m in CODE_ON and not paper:  # the authors' value of those options
                opts.update({k: AUTHORS_CODE[k] for k in CODE_ON[m]})
            elif m == "batch20":
                batch = BATCH
            elif m == "batch1" and not paper:
                batch = PAPER_BATCH
            elif m == "cnnmean" and not paper:
                latent = "cnn-authors"
            elif m == "cnnbg":
                latent = "cnn"
            elif m == "code0":  # lap3's earlier paper preset: none of the authors' code choices
                opts.update(CODE_CHOICES_OFF)
                batch, latent = BATCH, "cnn"
            elif m.startswith("cp") and m[2:].replace(".", "").isdigit():
                opts["cp"] = float(m[2:])
            elif m.startswith("L") and m[1:].isdigit():
                opts["max_leaves"] = int(m[1:])
            elif m == "dil":
                opts["split_policy"] = "diluted"
            elif m.startswith("b") and m[1:].replace(".", "").isdigit():
                opts["noise_beta"] = float(m[1:])  # iCEM's coloured noise in the leaf
            elif m == "turbo":  # table 21: TuRBO as the inner solver
                opts["sampler"] = "turbo"
            elif m == "turbowarm":  # TuRBO as it was until 2026-12-24
                opts.update(TURBO_BEFORE)
            elif m.startswith("i") and m[1:].isdigit():
                opts["n_init"] = int(m[1:])
            elif m.startswith("nov") and m[3:].replace(".", "").isdigit():
                opts["novelty"] = float(m[3:])  # the novelty bonus (lap3.partition.novelty)
            elif m.startswith("r") and m[1:].isdigit():
                opts["repartition_every"] = int(m[1:])
            elif m.startswith("k") and m[1:].isdigit():
                batch = int(m[1:])  # candidates per ask
            elif "=" in m:
                opts.update(_field(label, m))
            elif not _generic(m):
                raise ValueError(f"label {label!r}: unknown modifier {m!r} for lap3")
        if "nolatent" in mods:
            latent = "none"
        return "lap3", opts, latent, rho, batch, task_opts
    opts = preset("paper", base, "nav", task).method
    for m in mods:
        if m.startswith("s") and m[1:].replace(".", "").isdigit():
            opts["sigma"] = float(m[1:])
        elif base == "icem" and m.startswith("b") and m[1:].replace(".", "").isdigit():
            opts["noise_beta"] = float(m[1:])
        elif m.startswith("p") and m[1:].isdigit():
            opts["popsize"] = int(m[1:])
        elif base == "lamcts" and m == "turbo":  # table 21's LaMCTS-TuRBO
            opts["sampler"] = "turbo"
        elif not _generic(m):
            raise ValueError(f"label {label!r}: unknown modifier {m!r} for {base}")
    return base, opts, "none", rho, BATCH, task_opts


def _field(label: str, mod: str) -> dict[str, Any]:
    """A ``<LaP3Config field>=<JSON value>`` modifier (``top_k=10``, ``sigma_mult=0.67``); a
    field whose default is a string also takes a bare word (``polish_after=mark``)."""
    import dataclasses
    import json

    from lap3.optimizers.lap3 import LaP3Config

    key, _, raw = mod.partition("=")
    fields = {f.name: f for f in dataclasses.fields(LaP3Config)}
    if key not in fields:
        raise ValueError(f"label {label!r}: {key!r} is not a LaP3Config field")
    try:
        return {key: json.loads(raw)}
    except json.JSONDecodeError:
        if isinstance(fields[key].default, str):
            return {key: raw}
        raise ValueError(f"label {label!r}: the value of {key!r} is not JSON: {raw!r}") from None


def _generic(mod: str) -> bool:
    """Whether a label modifier applies to any method (read before the method's own)."""
    return (mod in ("ar", "strict", "paper") or mod in LATENT_MODS
            or (mod.startswith("ar") and mod[2:].isdigit()))


def one(task: str, label: str, seed: int, budget: int = BUDGET) -> dict[str, Any]:
    """One trial: :func:`lap3.planning.episode.run_episode` with the label's options."""
    method, opts, latent, rho, batch, task_opts = method_options(label, task)
    return episode_row(task, label, seed, budget, method, opts, latent, rho, batch, task_opts)


def reuse_identical(rows: list[dict[str, Any]], out: Path, methods: list[str], tasks: list[str],
                    seeds: range, budget: int) -> list[dict[str, Any]]:
    """Records of labels that run exactly another stored label's trial (e.g. ``lap3-paper-cp2`` on
    MazeS3, where the paper preset's Cp is 2): copied from it, with ``same_as`` naming it, and
    appended to ``out``. Trials are deterministic per seed, so rerunning would give the same row."""
    import json

    def key(label: str, task: str) -> str:
        return json.dumps(method_options(label, task), sort_keys=True, default=str)

    stored = {(r["task"], r["method"], r["seed"]): r for r in rows if r["budget"] == budget}
    labels = sorted({r["method"] for r in stored.values()})
    new = []
    for t in tasks:
        for m in methods:
            twins = [x for x in labels if x != m and key(x, t) == key(m, t)]
            for s in seeds:
                src = next((stored[t, x, s] for x in twins if (t, x, s) in stored), None)
                if (t, m, s) not in stored and src is not None:
                    new.append({**src, "method": m, "same_as": src.get("same_as", src["method"])})
                    stored[t, m, s] = new[-1]
    if new:
        with out.open("a") as fh:
            fh.writelines(json.dumps(r) + "\n" for r in new)
    return new


def table(rows: list[dict[str, Any]], methods: list[str], tasks: list[str], budget: int = BUDGET) -> None:
    print(f"\nsuccess % ± s.e. (mean return) over environment seeds; budget {budget}; paper = table 5")
    print(f"{'method':22s}" + "".join(f"{t:>30s}" for t in tasks) + f"{'median s/trial':>16s}")
    for m in methods:
        cells = []
        walls = []
        for t in tasks:
            rs = [r for r in rows if r["task"] == t and r["method"] == m]
            walls += [r["wall"] for r in rs]
            if not rs:
                cells.append(f"{'—':>30s}")
                continue
            s = 100 * np.array([r["success"] for r in rs])
            se = s.std(ddof=1) / np.sqrt(len(s)) if len(s) > 1 else 0.0
            ret = np.mean([r["return"] for r in rs])
            paper = PAPER.get(m, (None,) * 3)[TASKS.index(t)] if t in TASKS else None  # MazeS4/S5
            ptxt = f" [{paper}]" if paper is not None else ""
            cells.append(f"{s.mean():5.1f} ± {se:4.1f} ({ret:6.2f}) n={len(s)}{ptxt}".rjust(30))
        print(f"{m:22s}" + "".join(cells) + f"{np.median(walls) if walls else float('nan'):16.2f}")


def paired(rows: list[dict[str, Any]], methods: list[str], tasks: list[str], base: str,
           budget: int = BUDGET) -> None:
    """Each label's success % minus ``base``'s on the seeds both ran (paired: the same layouts),
    mean ± s.e. of the per-seed differences: how much one change moves the success rate."""
    print(f"\npaired difference in success % (label - {base}) over the seeds both ran, mean ± s.e.")
    print(f"{'method':22s}" + "".join(f"{t:>24s}" for t in tasks))
    got = {(r["task"], r["method"], r["seed"]): r["success"] for r in rows if r["budget"] == budget}
    for m in methods:
        if m == base:
            continue
        cells = []
        for t in tasks:
            seeds = sorted(s for (tt, mm, s) in got if tt == t and mm == m and (t, base, s) in got)
            if not seeds:
                cells.append(f"{'—':>24s}")
                continue
            d = 100 * np.array([got[t, m, s] - got[t, base, s] for s in seeds], float)
            se = d.std(ddof=1) / np.sqrt(len(d)) if len(d) > 1 else 0.0
            cells.append(f"{d.mean():+6.1f} ± {se:4.1f} n={len(d)}".rjust(24))
        print(f"{m:22s}" + "".join(cells))


def best_labels(rows: list[dict[str, Any]], methods: list[str], tasks: list[str],
                budget: int = BUDGET) -> dict[str, str]:
    """The tuned label of each method: among the labels of ``methods`` sharing the base method
    (the part before the first ``-``), the one with the highest success rate averaged over
    ``tasks`` (each task weighs the same), ties broken by the mean return, then by the label.
    Labels missing a task are not eligible."""
    score: dict[str, tuple[float, float]] = {}
    for m in methods:
        per = [[r for r in rows if r["task"] == t and r["method"] == m and r["budget"] == budget]
               for t in tasks]
        if all(per):
            # rounded: equal rates from different seeds must tie, not differ in the last bit
            score[m] = (round(float(np.mean([np.mean([r["success"] for r in rs]) for rs in per])), 9),
                        float(np.mean([np.mean([r["return"] for r in rs]) for rs in per])))
    best: dict[str, str] = {}
    for m in sorted(score):
        base = m.split("-")[0]
        if base not in best or score[m] > score[best[base]]:
            best[base] = m
    return best


def speed() -> None:
    """MazeS3 seed 0 by run_episode with the time split by part: LaP3's recommended preset (CNN
    latent, then the positions latent), the paper preset (the authors' algorithm: one candidate
    per selection, CNN(|frames - batch mean|) re-encoded at every rebuild), and CMA-ES; then
    alternating recommended-LaP3 / CMA-ES pairs (same preset, budget and batch) on seeds 0-6."""
    from lap3.envs.nav.sim import NavSim
    from lap3.optimizers import lap3 as lap3_mod
    from lap3.planning.episode import run_episode
    from lap3.tasks.nav import NavObjective

    parts: dict[str, float] = {}
    totals: dict[str, float] = {}
    timed = part_timer(parts)
    patches = [(NavSim, "rollout", "rollouts"), (lap3_mod.LaP3, "rebuild", "tree rebuild (+ latent fit)"),
               (lap3_mod.LaP3, "_walk", "tree selection"),
               (lap3_mod.CMAESSampler, "propose", "sampler"), (lap3_mod.CMAESSampler, "observe", "sampler")]
    saved = [(cls, name, getattr(cls, name)) for cls, name, _ in patches]
    runs = [("recommended", "cnn", None), ("recommended", "positions", None), ("paper", None, None)]
    for name, latent, batch in runs:
        parts.clear()
        for cls, attr, label in patches:
            setattr(cls, attr, timed(label, getattr(cls, attr)))
        feat = NavObjective.features
        NavObjective.features = timed("latent features (render, CNN)", feat)  # type: ignore[method-assign]
        ep = run_episode("MazeS3", "lap3", preset=name, budget=BUDGET, seed=0,
                         task_options={"latent": latent} if latent else None, batch_size=batch)
        NavObjective.features = feat  # type: ignore[method-assign]
        for cls, attr, orig in saved:
            setattr(cls, attr, orig)
        total = ep.wall_s
        used = ep.task_options.get("latent", "cnn")
        key = f"{name}, latent {used}, {ep.planner_options['batch_size']} per ask"
        print(f"\nLaP3 ({key}) MazeS3 seed 0: {total:.2f} s, success {ep.metrics['success']:.0f}")
        for k, v in parts.items():
            print(f"  {k:30s} {v:6.2f} s ({100 * v / total:4.1f}%)")
        print(f"  {'other (ask/tell, glue)':30s} {total - sum(parts.values()):6.2f} s")
        totals[key] = total
    ep = run_episode("MazeS3", "cmaes", preset="recommended", budget=BUDGET, seed=0)
    cma = ep.wall_s
    print(f"\nCMA-ES (recommended preset) MazeS3 seed 0, same budget and batch: {cma:.2f} s")
    for key, total in totals.items():
        print(f"  ratio LaP3 ({key}) / CMA-ES: {total / cma:.2f}x")
    # Single trials vary by +-20 % on a shared machine, and LaP3's split cost by seed (the tree
    # path's node sizes): alternate the two methods on seeds 0 .. SPEED_PAIRS - 1 and report the
    # median of the per-seed ratios (no part timers, so no timing overhead).
    ratios = []
    for seed in range(SPEED_PAIRS):
        a = run_episode("MazeS3", "lap3", preset="recommended", budget=BUDGET, seed=seed).wall_s
        b = run_episode("MazeS3", "cmaes", preset="recommended", budget=BUDGET, seed=seed).wall_s
        ratios.append(a / b)
        print(f"  seed {seed}: LaP3 {a:.2f} s, CMA-ES {b:.2f} s, ratio {a / b:.2f}", flush=True)
    print(f"alternating pairs on seeds 0-{SPEED_PAIRS - 1} (recommended, cnn latent): median ratio "
          f"{float(np.median(ratios)):.2f}x (range {min(ratios):.2f}-{max(ratios):.2f})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--seeds", type=int, default=64, help="environment seeds per task")
    ap.add_argument("--first-seed", type=int, default=0,
                    help="first environment seed (tuning runs use seeds apart from the table's)")
    ap.add_argument("--tasks", default=",".join(TASKS),
                    help="navigation tasks (also MazeS4, MazeS5, which the paper does not have)")
    ap.add_argument("--methods", default=",".join(METHODS))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default="benchmarks/results/nav_authors.jsonl",
                    help="records (nav.jsonl: the protocol before the authors' start regions, RS sigma "
                         "and paper preset)")
    ap.add_argument("--budget", type=int, default=BUDGET, help="rollouts per trial (use its own --out)")
    ap.add_argument("--speed", action="store_true", help="time one trial by part instead")
    ap.add_argument("--report", action="store_true",
                    help="print the table of the trials stored so far, running none")
    ap.add_argument("--tuned", action="store_true",
                    help="also print each base method's best label over the tasks (tuning seeds)")
    ap.add_argument("--against", default=None, metavar="LABEL",
                    help="also print each label's paired difference in success %% against LABEL "
                         "(e.g. lap3-paper for the ablation rows)")
    args = ap.parse_args()
    if args.speed:
        speed()
        return
    tasks, methods = args.tasks.split(","), args.methods.split(",")
    for m in methods:
        try:
            method_options(m, tasks[0])
        except ValueError as e:  # a typo in a label would otherwise run under a new name
            ap.error(str(e))
    out = Path(args.out)
    rows = load_rows(out)
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    if not args.report:
        rows += reuse_identical(rows, out, methods, tasks, seeds, args.budget)
        have = {(r["task"], r["method"], r["seed"]) for r in rows if r["budget"] == args.budget}
        jobs = [(t, m, s) for s in seeds for t in tasks for m in methods if (t, m, s) not in have]
        rows += run_missing(one, jobs, out, args.workers, (args.budget,))
    kept = [r for r in rows if r["seed"] in seeds and r["budget"] == args.budget]
    table(kept, methods, tasks, args.budget)
    if args.against:
        paired(kept, methods, tasks, args.against, args.budget)
    if args.tuned:
        print(f"\nbest label per method over {', '.join(tasks)} (mean success, then mean return):")
        for base, label in best_labels(kept, methods, tasks, args.budget).items():
            print(f"  {base:8s} {label}")


if __name__ == "__main__":
    main()
