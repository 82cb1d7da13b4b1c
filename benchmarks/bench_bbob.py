"""Black-box optimisation on the BBOB suite (issue 16 §3): lap3 against pycma with IPOP and BIPOP
restarts, nevergrad's NGOpt, optuna's CMA-ES sampler and LaP3 with its TuRBO inner solver.

    python benchmarks/bench_bbob.py --dims 10,20 --methods lap3,cma-ipop,cma-bipop,ngopt
    python benchmarks/bench_bbob.py --dims 40 --functions 15-24 --instances 1-3
    python benchmarks/bench_bbob.py --report --dims 10,20,40

The 24 noiseless BBOB functions (Hansen et al., "Real-parameter black-box optimization
benchmarking 2009: noiseless functions definitions"), through the ``ioh`` package: every
instance shifts the optimum off the box centre and rotates the non-separable functions, so a
method cannot win by moving all coordinates alike (table 4's functions have their optimum on
the diagonal). One run per (function, dimension, instance, method), seeded by the instance,
with a budget of ``--budget-factor`` x D evaluations in [-5, 5]^D. Regret is the best value
minus the instance's optimum.

The report gives, per dimension and function group, each method's median rank over the group's
(function, instance) problems (rank 1 is best; ties share the mean rank), its mean rank and the
number of problems where it is first alone, the geometric mean of its regret over the best pycma
variant's (regrets floored at 1e-8), and the median seconds per run; and with ``--report`` or
``--png`` it draws the aggregated ECDF picture: the fraction of (problem, target) pairs reached
against evaluations / D, for 51 targets 10^2 .. 10^-8 above the optimum, as COCO draws it. Records
are appended to a JSON-lines file as runs finish, so an interrupted run resumes.

Methods: ``lap3`` (``lap3.minimize``'s default method and options; since 2026-12-25 with the final
polish run, from that day's afternoon with resampling at the box's faces and the polish run on the
last 65 % once a CMA-ES run has retired, from that evening with a diagonal covariance in the polish
run), ``lap3-before`` (its defaults until 2026-12-24, written out: 50 initial samples, Cp 0.001,
the first CMA-ES run warm-started in the best leaf with step multiplier 1, no retirement, no
polish, pycma's box transform), ``lap3-turbo`` (its TuRBO inner solver, no polish), ``cma-ipop`` /
``cma-bipop`` (pycma's ``fmin2`` with 9 restarts, start uniform in [-4, 4]^D, sigma0 2,
box-bounded), ``ngopt`` (nevergrad's NGOpt, one ask at a time), ``optuna-cma`` (optuna's
``CmaEsSampler`` with IPOP restarts), ``cmaes-lra`` (LRA-CMA-ES, the ``cmaes`` package's
learning-rate adaptation for multimodal problems, IPOP restarts). ``--variant NAME=JSON`` adds a
LaP3 label with its options, stored in each record, so a file's variants are reported and resumed
by name. In ``bbob.jsonl``: ``lap3-polfull`` (the default of 2026-12-25's afternoon, whose polish
run had a full covariance, ``{"polish_covariance": "full"}``; its records carried the label
``lap3`` until that evening), ``lap3-pol50`` (the default of 2026-12-25 until that afternoon:
pycma's box transform, the polish run on the last half from its mark), ``lap3-nopolish``
(``{"polish": 0}``: the default of 2026-12-24, whose records carried the label ``lap3`` until
2026-12-25), ``lap3-pol35`` (``{"polish": 0.35}``: a shorter polish run), ``lap3-elitist``
(``{"elitist": true}``), ``lap3-st5D`` (``{"stall_per_dim": 5}``), ``lap3-turbo-sk`` and
``lap3-turbo-warm-sk`` (TuRBO with scikit-learn's GP; ``-warm``: as it was until 2026-12-24). The
variants measured before 2026-12-25 ran without the polish run, and their stored options say so
(``"polish": 0.0``); those measured before resampling became the default say ``"boundary":
"transform"`` (and ``"polish_after": "mark"`` where they polish); every variant that polishes says
``"polish_covariance": "full"`` if it ran before the diagonal polish run.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
import warnings
from pathlib import Path
from typing import Any

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_v] = "1"

import numpy as np  # noqa: E402

from _trials import LAP3_BEFORE, load_rows, run_missing  # noqa: E402

METHODS = ("lap3", "cma-ipop", "cma-bipop", "ngopt", "optuna-cma", "lap3-turbo", "lap3-before",
           "cmaes-lra")
GROUPS = {  # BBOB's five function groups
    "separable f1-5": range(1, 6),
    "low/moderate conditioning f6-9": range(6, 10),
    "high conditioning, unimodal f10-14": range(10, 15),
    "multimodal, adequate structure f15-19": range(15, 20),
    "multimodal, weak structure f20-24": range(20, 25),
}
UNIMODAL, MULTIMODAL = tuple(GROUPS)[:3], tuple(GROUPS)[3:]
TARGETS = 10.0 ** np.linspace(2, -8, 51)
"""COCO's 51 targets, as regrets."""
CHECKPOINTS = 40
"""Best-so-far regret stored at this many log-spaced evaluation counts per run."""
LO, HI = -5.0, 5.0


class BudgetReached(Exception):
    """Raised by :class:`Counted` at the budget (stops peers that cannot be told to stop)."""


class Counted:
    """The objective with an evaluation count, the best-so-far regret at checkpoints, and a hard
    budget: evaluations past it are refused (raise :class:`BudgetReached`)."""

    def __init__(self, problem: Any, budget: int) -> None:
        self.problem, self.budget = problem, budget
        self.fopt = float(problem.optimum.y)
        self.n, self.best = 0, math.inf
        self.at = np.unique(np.round(np.logspace(0, math.log10(budget), CHECKPOINTS)).astype(int))
        self.curve: list[float] = []

    def batch(self, X: np.ndarray) -> np.ndarray:
        X = np.atleast_2d(np.asarray(X, dtype=float))
        if self.n >= self.budget:
            raise BudgetReached
        X = X[: self.budget - self.n]
        vals = np.asarray(self.problem(X), dtype=float).reshape(-1)
        for v in vals:
            self.n += 1
            self.best = min(self.best, float(v) - self.fopt)
            if len(self.curve) < len(self.at) and self.n == self.at[len(self.curve)]:
                self.curve.append(self.best)
        return vals

    def one(self, x: Any) -> float:
        return float(self.batch(np.asarray(x, dtype=float)[None])[0])


def run_lap3(f: Counted, dim: int, seed: int, options: dict[str, Any]) -> None:
    import lap3

    lap3.minimize(f.batch, (np.full(dim, LO), np.full(dim, HI)), f.budget, method="lap3",
                  seed=seed, vectorized=True, **options)


def run_cma(f: Counted, dim: int, seed: int, bipop: bool) -> None:
    import cma

    x0 = np.random.default_rng(seed).uniform(-4.0, 4.0, dim)
    opts = {"bounds": [LO, HI], "maxfevals": f.budget, "seed": seed + 1, "verbose": -9,
            "verb_log": 0, "verb_disp": 0}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            cma.fmin2(f.one, x0, 2.0, opts, restarts=9, bipop=bipop)
        except BudgetReached:
            pass


def run_ngopt(f: Counted, dim: int, seed: int) -> None:
    import nevergrad as ng

    param = ng.p.Array(shape=(dim,), lower=LO, upper=HI)
    param.random_state = np.random.RandomState(seed)
    opt = ng.optimizers.NGOpt(parametrization=param, budget=f.budget, num_workers=1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # scipy's COBYLA notes on its own settings
        for _ in range(f.budget):
            cand = opt.ask()
            opt.tell(cand, f.one(cand.value))


def run_optuna(f: Counted, dim: int, seed: int) -> None:
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # restart_strategy's experimental-feature warning
        sampler = optuna.samplers.CmaEsSampler(seed=seed, restart_strategy="ipop")
        study = optuna.create_study(sampler=sampler)
        dists = {f"x{i}": optuna.distributions.FloatDistribution(LO, HI) for i in range(dim)}
        for _ in range(f.budget):
            trial = study.ask(dists)
            study.tell(trial, f.one([trial.params[f"x{i}"] for i in range(dim)]))


def run_cmaes_lra(f: Counted, dim: int, seed: int) -> None:
    """LRA-CMA-ES (Nomura et al., GECCO 2023: the learning rates adapted to keep a constant
    signal-to-noise ratio of the updates, proposed for multimodal and noisy problems), the
    ``cmaes`` package's ``lr_adapt=True``, from the box centre with a sixth of the box as its
    step (as optuna's sampler starts) and IPOP restarts from a uniform point at twice the
    population whenever the package's stopping tests fire."""
    from cmaes import CMA

    rng = np.random.default_rng(seed)
    bounds = np.tile([LO, HI], (dim, 1))
    mean, popsize = np.zeros(dim), None
    while True:
        es = CMA(mean=mean, sigma=(HI - LO) / 6, bounds=bounds, seed=int(rng.integers(2**31)),
                 population_size=popsize, lr_adapt=True)
        while not es.should_stop():
            es.tell([(x, f.one(x)) for x in (es.ask() for _ in range(es.population_size))])
        mean, popsize = rng.uniform(LO, HI, dim), 2 * es.population_size


def variant_options(options: dict[str, Any], dim: int) -> dict[str, Any]:
    """A ``--variant``'s LaP3 options at dimension ``dim`` (``stall_per_dim``: stall = k D;
    ``popsize_mult``: CMA-ES population k (4 + floor(3 ln D)), pycma's default times k)."""
    from lap3.samplers.cmaes import batch_popsize

    out = dict(options)
    if "stall_per_dim" in out:
        out["stall"] = int(out.pop("stall_per_dim") * dim)
    if "popsize_mult" in out:  # one candidate per ask: batch_popsize is pycma's default
        out["popsize"] = int(round(out.pop("popsize_mult") * batch_popsize(dim, 1)))
    return out


def one(fid: int, dim: int, instance: int, method: str, budget_factor: int,
        variants: dict[str, dict[str, Any]] | None = None) -> dict[str, Any]:
    """One run as a JSON-lines record (``variants``: extra LaP3 labels -> options)."""
    import ioh

    problem = ioh.get_problem(fid, instance=instance, dimension=dim,
                              problem_class=ioh.ProblemClass.BBOB)
    f = Counted(problem, budget_factor * dim)
    seed = instance
    variant = (variants or {}).get(method)
    t0 = time.perf_counter()
    try:
        if variant is not None:
            run_lap3(f, dim, seed, variant_options(variant, dim))
        elif method == "lap3":
            run_lap3(f, dim, seed, {})
        elif method == "lap3-before":
            run_lap3(f, dim, seed, LAP3_BEFORE)
        elif method == "lap3-turbo":
            run_lap3(f, dim, seed, {"sampler": "turbo", "polish": 0.0})
        elif method in ("cma-ipop", "cma-bipop"):
            run_cma(f, dim, seed, bipop=method == "cma-bipop")
        elif method == "ngopt":
            run_ngopt(f, dim, seed)
        elif method == "optuna-cma":
            run_optuna(f, dim, seed)
        elif method == "cmaes-lra":
            run_cmaes_lra(f, dim, seed)
        else:
            raise ValueError(f"unknown method {method!r}")
    except BudgetReached:
        pass
    wall = time.perf_counter() - t0
    curve = f.curve + [f.best] * (len(f.at) - len(f.curve))  # a run that stopped early
    row = {"fid": fid, "dim": dim, "instance": instance, "method": method,
           "budget": f.budget, "evals": f.n, "regret": f.best, "at": f.at.tolist(),
           "curve": curve, "wall": wall}
    if variant is not None:
        row["options"] = variant
    return row


def _ranks(values: np.ndarray) -> np.ndarray:
    """Ranks (1 = smallest) of each column's entries per row, ties sharing the mean rank."""
    from scipy.stats import rankdata

    return np.asarray(rankdata(values, axis=1), dtype=float)


def _width(methods: list[str]) -> int:
    """A report column's width: 13, or more for a long label."""
    return max(13, 2 + max(map(len, methods), default=0))


def table(rows: list[dict[str, Any]], methods: list[str], dims: list[int]) -> None:
    """Median rank, mean rank and first places, regret ratio to pycma and seconds per run, per
    dimension and group."""
    by = {(r["fid"], r["dim"], r["instance"], r["method"]): r for r in rows}
    W = _width(methods)
    cma_methods = [m for m in ("cma-ipop", "cma-bipop") if m in methods]
    for dim in dims:
        print(f"\nD = {dim} (budget {rows[0]['budget'] // rows[0]['dim'] if rows else '?'} x D)")
        head = f"{'group':40s}" + "".join(f"{m:>{W}s}" for m in methods)
        print("median rank over the group's problems (1 is best); problems")
        print(head + f"{'problems':>9s}")
        group_ranks: dict[str, np.ndarray] = {}
        for name, fids in GROUPS.items():
            probs = sorted({(f, i) for (f, d, i, _) in by if d == dim and f in fids
                            and all((f, d, i, m) in by for m in methods)})
            if not probs:
                continue
            R = np.array([[by[(f, dim, i, m)]["regret"] for m in methods] for f, i in probs])
            group_ranks[name] = ranks = _ranks(np.maximum(R, 1e-8))
            med = np.median(ranks, axis=0)
            print(f"{name:40s}" + "".join(f"{v:{W}.1f}" for v in med) + f"{len(probs):9d}")
        print("mean rank / problems where the method is first alone")
        print(head)
        for name, ranks in group_ranks.items():
            cells = [f"{mu:.2f} / {int(k)}" for mu, k in zip(ranks.mean(axis=0),
                                                         (ranks == 1).sum(axis=0), strict=True)]
            print(f"{name:40s}" + "".join(f"{c:>{W}s}" for c in cells))
        if cma_methods:
            print(f"geometric mean of regret / best of {' and '.join(cma_methods)} (floored at 1e-8)")
            print(head)
            for name, fids in GROUPS.items():
                cells = []
                for m in methods:
                    ratios = []
                    for (f, d, i, mm), r in by.items():
                        if d != dim or mm != m or f not in fids:
                            continue
                        ref = [by[(f, d, i, c)]["regret"] for c in cma_methods if (f, d, i, c) in by]
                        if ref:
                            ratios.append(math.log(max(r["regret"], 1e-8) / max(min(ref), 1e-8)))
                    cells.append(f"{math.exp(np.mean(ratios)):{W}.3g}" if ratios else f"{'—':>{W}s}")
                print(f"{name:40s}" + "".join(cells))
        walls = [np.median([r["wall"] for (f, d, i, m), r in by.items() if d == dim and m == mm] or [np.nan])
                 for mm in methods]
        print(f"{'median seconds per run':40s}" + "".join(f"{w:{W}.2f}" for w in walls))


def _span(ids: list[int], prefix: str = "") -> str:
    """Sorted distinct ids as a range ("f15-f24" with prefix "f") when they are consecutive,
    else a list ("f15,f20")."""
    u = sorted({int(i) for i in ids})
    if not u:
        return "?"
    if len(u) > 2 and u[-1] - u[0] + 1 == len(u):
        return f"{prefix}{u[0]}-{prefix}{u[-1]}"
    return ",".join(f"{prefix}{i}" for i in u)


def ecdf(rows: list[dict[str, Any]], methods: list[str], dims: list[int], png: Path) -> None:
    """The aggregated ECDF picture: per dimension, the fraction of (problem, target) pairs
    reached by each method against evaluations / D."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(dims), figsize=(5 * len(dims), 4), squeeze=False)
    title = (f"{_span([r['fid'] for r in rows if 'fid' in r], 'f')}, instances "
             f"{_span([r['instance'] for r in rows if 'instance' in r])}")
    final: dict[int, dict[str, float]] = {}
    W = _width(methods)
    for ax, dim in zip(axes[0], dims, strict=True):
        for m in methods:
            runs = [r for r in rows if r["dim"] == dim and r["method"] == m and "curve" in r]
            if not runs:
                continue
            at = np.asarray(runs[0]["at"], dtype=float) / dim
            C = np.array([r["curve"] for r in runs])  # (runs, checkpoints)
            hit = (C[:, :, None] <= TARGETS[None, None, :]).mean(axis=(0, 2))
            main = m == "lap3"  # the default, drawn on top
            ax.step(at, hit, where="post", label=f"{m} ({len(runs)})", lw=2.2 if main else 1.2,
                    zorder=3 if main else 2)
            final.setdefault(dim, {})[m] = float(hit[-1])
        ax.set_xscale("log")
        top = max(final.get(dim, {}).values(), default=1.0)
        ax.set_ylim(0, min(1.0, 1.15 * top + 0.02))  # the curves end far below 1 at 100 D
        ax.set_xlabel("evaluations / D")
        ax.set_ylabel("fraction of (problem, target) pairs")
        ax.set_title(f"BBOB {title}, D = {dim}")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=110)
    print("\nfraction of (problem, target) pairs reached at the full budget")
    print(f"{'D':>4s}" + "".join(f"{m:>{W}s}" for m in methods))
    for dim, by in final.items():
        print(f"{dim:4d}" + "".join(f"{by[m]:{W}.3f}" if m in by else f"{'':{W}s}" for m in methods))
    print(f"\nECDF picture: {png}")


def _int_list(text: str) -> list[int]:
    out: list[int] = []
    for part in text.split(","):
        a, _, b = part.partition("-")
        out += list(range(int(a), int(b) + 1)) if b else [int(a)]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--functions", default="1-24", help="BBOB function ids, e.g. 1-24 or 15,20")
    ap.add_argument("--dims", default="10,20,40")
    ap.add_argument("--instances", default="1-5")
    ap.add_argument("--methods", default=",".join(METHODS[:5]))
    ap.add_argument("--budget-factor", type=int, default=100, help="evaluations per dimension")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default="benchmarks/results/bbob.jsonl")
    ap.add_argument("--png", default=None,
                    help="the ECDF picture (drawn with --report or --png; default: --out's "
                         "name with _ecdf.png, so a tuning file's report does not overwrite "
                         "benchmarks/results/bbob_ecdf.png)")
    ap.add_argument("--report", action="store_true", help="report the stored runs only")
    ap.add_argument("--variant", action="append", default=[], metavar="NAME=JSON",
                    help="an extra LaP3 label and its options, e.g. 'lap3-cp0={\"cp\": 0}' "
                         "(repeatable; \"stall_per_dim\": k sets stall = k D, "
                         "\"popsize_mult\": k the CMA-ES population to k times pycma's)")
    args = ap.parse_args()
    try:
        fids, dims, insts = (_int_list(args.functions), _int_list(args.dims),
                             _int_list(args.instances))
    except ValueError:
        raise SystemExit("--functions, --dims, --instances: expected numbers and ranges such "
                         "as 1-24 or 10,20") from None
    if any(not 1 <= f <= 24 for f in fids):
        raise SystemExit("--functions: BBOB has functions 1 to 24")
    if any(d < 2 for d in dims) or any(i < 1 for i in insts):
        raise SystemExit("--dims: at least 2; --instances: from 1")
    out = Path(args.out)
    rows = [r for r in load_rows(out) if r["budget"] == args.budget_factor * r["dim"]]
    # variants stored with their options (a tuning file) can be reported and resumed by name
    variants: dict[str, dict[str, Any]] = {r["method"]: r["options"] for r in rows
                                           if "options" in r and r["method"] not in METHODS}
    for text in args.variant:
        name, _, spec = text.partition("=")
        try:
            opts = json.loads(spec)
        except json.JSONDecodeError:
            opts = None
        if not name.startswith("lap3-") or name in METHODS or not isinstance(opts, dict):
            raise SystemExit(f"--variant {text!r}: expected NAME=JSON with a new name starting "
                             "'lap3-' and a JSON object of LaP3 options")
        if variants.get(name, opts) != opts:
            raise SystemExit(f"--variant {name}: {args.out} holds runs of it with other options, "
                             f"{json.dumps(variants[name])}")
        variants[name] = opts
    methods = args.methods.split(",")
    bad = [m for m in methods if m not in METHODS and m not in variants]
    if bad:
        raise SystemExit(f"--methods: unknown {', '.join(bad)}; choose from {', '.join(METHODS)} "
                         "or name a --variant")
    have = {(r["fid"], r["dim"], r["instance"], r["method"]) for r in rows}
    jobs = [(f, d, i, m) for d in dims for f in fids for i in insts for m in methods
            if (f, d, i, m) not in have]
    jobs.sort(key=lambda j: (j[3] == "lap3-turbo", j[1]))  # cheap first, TuRBO last
    if not args.report:
        rows += run_missing(one, jobs, out, args.workers, extra=(args.budget_factor, variants))
    rows = [r for r in rows if r["fid"] in fids and r["dim"] in dims and r["instance"] in insts
            and r["method"] in methods]
    print(f"BBOB f{min(fids)}-f{max(fids)}, instances {min(insts)}-{max(insts)}, budget "
          f"{args.budget_factor} x D; regret = best - optimum")
    table(rows, methods, dims)
    if any("curve" in r for r in rows):
        if args.png or args.report:
            png = Path(args.png) if args.png else out.with_name(f"{out.stem}_ecdf.png")
            ecdf(rows, methods, dims, png)
        else:  # a run of some methods must not redraw the stored picture without them
            print("ECDF picture: not drawn (--report or --png FILE draws it)")


if __name__ == "__main__":
    main()
