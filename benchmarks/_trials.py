"""Shared by the benchmark scripts: resumable JSON-lines trial runs and a per-part timer."""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

LAP3_BEFORE: dict[str, Any] = {"n_init": 50, "cp": 0.001, "first_from_prior": False,
                               "sigma_mult": 1.0, "stall": 0, "polish": 0.0,
                               "boundary": "transform"}
"""lap3.minimize's LaP3 defaults until 2026-12-24, written out: the ``lap3-before`` label of the
black-box benchmarks (their ``lap3`` records before then carry that label)."""

TURBO_BEFORE: dict[str, Any] = {"sampler": "turbo", "turbo_fit": "warm", "turbo_restart_design": 0}
"""LaP3's TuRBO inner solver as it was until 2026-12-24 (warm GP refits, restarts at the leaf's
best point): the ``lap3-turbo-warm`` / ``-turbowarm`` labels and their records."""


def load_rows(out: Path) -> list[dict[str, Any]]:
    """The trial records already stored in ``out`` (none if it does not exist)."""
    return [json.loads(x) for x in out.read_text().splitlines() if x.strip()] if out.exists() else []


def run_missing(one: Callable[..., dict[str, Any]], jobs: Sequence[tuple[Any, ...]], out: Path,
                workers: int, extra: Iterable[Any] = ()) -> list[dict[str, Any]]:
    """Run ``one(*job, *extra)`` for every job on a process pool, appending each record to
    ``out`` as soon as it is back, in the order they finish (so an interrupted run loses only the
trials still running); returns the new records."""
    from tqdm import tqdm

    out.parent.mkdir(parents=True, exist_ok=True)
    new: list[dict[str, Any]] = []
    if not jobs:
        return new
    with out.open("a") as fh, tqdm(total=len(jobs), desc="trials") as bar, \
            ProcessPoolExecutor(max(1, workers)) as ex:
        for f in as_completed([ex.submit(one, *j, *extra) for j in jobs]):
            r = f.result()
            fh.write(json.dumps(r) + "\n")
            fh.flush()
            new.append(r)
            bar.update(1)
    return new


def episode_row(task: str, label: str, seed: int, budget: int, method: str, opts: dict[str, Any],
                latent: str, rho: float, batch: int,
                task_options: dict[str, Any] | None = None) -> dict[str, Any]:
    """One labelled planning trial by :func:`lap3.planning.episode.run_episode` (``rho > 0``:
    AR(1)-correlated action coordinates), as a JSON-lines record."""
    from lap3.planning.episode import run_episode

    if rho > 0:
        opts = {**opts, "action_corr": rho}
    ep = run_episode(task, method, preset=None, budget=budget, seed=seed, options=opts,
                     task_options={"latent": latent, **(task_options or {})}, batch_size=batch)
    return {"task": task, "method": label, "seed": seed, "budget": budget,
            "success": ep.metrics["success"], "return": ep.metrics["return"], "wall": ep.wall_s}


def paired_diffs(by: dict[tuple[str, str, int], dict[str, Any]], task: str, method: str,
                 against: str, key: str) -> list[float]:
    """``method``'s ``key`` minus ``against``'s on the seeds both ran on ``task`` (``by`` maps
    (task, method, seed) to a record)."""
    return [r[key] - by[(task, against, s)][key] for (t, m, s), r in by.items()
            if t == task and m == method and (task, against, s) in by]


def part_timer(parts: dict[str, float]) -> Callable[[str, Callable[..., Any]], Callable[..., Any]]:
    """``timed(name, fn)`` wraps ``fn`` so that its wall time adds up in ``parts[name]``."""
    def timed(name: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        def wrapper(*a: Any, **k: Any) -> Any:
            t = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                parts[name] = parts.get(name, 0.0) + time.perf_counter() - t
        return wrapper
    return timed


def reuse_verified(one: Callable[..., dict[str, Any]], source: Path, out: Path, labels: Sequence[str],
                   tasks: Sequence[str], seeds: Iterable[int], budget: int,
                   verify: int = 3) -> list[dict[str, Any]]:
    """Copy the trials of ``labels`` stored in an older ``source`` file into ``out``, after
    re-running ``verify`` of them per label (spread over tasks) and finding the same success and
    return: trials are deterministic per seed, so matching re-runs show that the code has not
    changed them since. Copied records name their file in ``same_as``. Raises SystemExit,
    naming the trial, when a re-run differs."""
    import json

    have = {(r["task"], r["method"], r["seed"]) for r in load_rows(out)}
    wanted = set(seeds)
    stored = [r for r in load_rows(source) if r["method"] in labels and r["task"] in tasks
              and r["seed"] in wanted and r.get("budget") == budget
              and (r["task"], r["method"], r["seed"]) not in have]
    new: list[dict[str, Any]] = []
    for label in labels:
        rows = sorted((r for r in stored if r["method"] == label), key=lambda r: (r["seed"], r["task"]))
        if not rows:
            continue
        checks = rows[:: max(1, len(rows) // max(1, verify))][:verify]
        for r in checks:
            again = one(r["task"], label, r["seed"], budget)
            if (again["success"], again["return"]) != (r["success"], r["return"]):
                raise SystemExit(f"{source}: {label} on {r['task']} seed {r['seed']} re-runs to "
                                 f"return {again['return']!r}, not the stored {r['return']!r}: "
                                 "the code changed these trials; run them instead of reusing them")
            new.append(again)
        checked = {(r["task"], r["seed"]) for r in checks}
        new += [{**r, "same_as": source.name} for r in rows if (r["task"], r["seed"]) not in checked]
    with out.open("a") as fh:
        fh.writelines(json.dumps(r) + "\n" for r in new)
    return new
