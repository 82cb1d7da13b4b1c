"""Parallel evaluation inside one optimisation (issue 5): a 50 ms objective at q = 2.

    python benchmarks/bench_parallel.py [--budget 100] [--delay 0.05]

One ``lap3.minimize`` run on 10-D Ackley made expensive by a fixed delay per evaluation,
sequential vs a 2-worker thread pool vs a 2-worker process pool, all with q = 2 candidates per
ask (so the three runs are the same run: identical evaluations and result, checked), the
asynchronous mode (2 in flight, a new ask as each result is told), and q = 1 sequential for the
quality at equal evaluations. Prints wall times and speed-ups.

Then one ``lap3.Planner`` plan (LaP3, 200 rollouts of a 12-step point mass, batches of 10) whose
batched simulator costs 10 ms per rollout, sequential vs 2 processes with ``chunk_size=5`` (each
worker rolls out a block of 5).
"""

from __future__ import annotations

import argparse
import os
import time
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor
from typing import Any

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_v] = "1"

import numpy as np  # noqa: E402

DELAY = 0.05


def slow_ackley(x: Any) -> float:
    """Ackley in any dimension after a fixed delay (a stand-in for a simulator run)."""
    time.sleep(DELAY)
    x = np.asarray(x, dtype=float)
    return float(-20 * np.exp(-0.2 * np.sqrt((x**2).mean())) - np.exp(np.cos(2 * np.pi * x).mean())
                 + 20 + np.e)


def slow_rollouts(state: Any, actions: Any) -> Any:
    """A batched point-mass simulator costing DELAY / 5 per rollout; returns minus the summed
    distance to a target."""
    time.sleep(DELAY / 5 * actions.shape[0])
    pos = np.asarray(state)[None, None, :] + np.cumsum(0.1 * np.tanh(actions), axis=1)
    return -np.linalg.norm(pos - np.array([0.8, -0.5]), axis=2).sum(axis=1)


def bench_planner() -> None:
    import lap3

    kw: dict[str, Any] = dict(horizon=12, action_dim=2, evaluate=slow_rollouts, budget=200,
                              sigma0=1.0, seed=0, batch_size=10, n_init=20, leaf_size=10,
                              repartition_every=20)
    start = np.zeros(2)
    t = time.perf_counter()
    seq = lap3.Planner("lap3", **kw).plan(start)
    wall_seq = time.perf_counter() - t
    with ProcessPoolExecutor(2) as ex:
        ex.submit(int, 0).result()
        t = time.perf_counter()
        par = lap3.Planner("lap3", executor=ex, chunk_size=5, **kw).plan(start)
        wall_par = time.perf_counter() - t
    ret = float(slow_rollouts(start, seq[None])[0])
    print(f"lap3.Planner, 200 rollouts of {1000 * DELAY / 5:.0f} ms, batches of 10")
    print(f"  sequential            {wall_seq:6.2f} s  return {ret:.4f}")
    print(f"  2 processes, chunk 5  {wall_par:6.2f} s  speed-up {wall_seq / wall_par:4.2f}x"
          + ("  (identical plan)" if np.array_equal(seq, par) else "  (DIFFERENT plan)"))


def main() -> None:
    import lap3

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--budget", type=int, default=100)
    args = ap.parse_args()
    kw: dict[str, Any] = dict(bounds=(-5, 10), dim=10, budget=args.budget, method="lap3", seed=0,
                              n_init=20, repartition_every=20)
    lap3.minimize(slow_ackley, batch_size=2, **{**kw, "budget": 24})  # imports and warm-up, untimed
    runs = {}
    t = time.perf_counter()
    runs["sequential, q=2"] = (lap3.minimize(slow_ackley, batch_size=2, **kw), time.perf_counter() - t)
    with ThreadPoolExecutor(2) as ex:
        t = time.perf_counter()
        runs["2 threads, q=2"] = (lap3.minimize(slow_ackley, batch_size=2, executor=ex, **kw),
                                  time.perf_counter() - t)
    with ThreadPoolExecutor(2) as ex:
        t = time.perf_counter()
        runs["2 threads, async"] = (lap3.minimize(slow_ackley, batch_size=2, executor=ex,
                                                  asynchronous=True, **kw), time.perf_counter() - t)
    with ProcessPoolExecutor(2) as ex:
        ex.submit(int, 0).result()  # start the workers before timing
        t = time.perf_counter()
        runs["2 processes, q=2"] = (lap3.minimize(slow_ackley, batch_size=2, executor=ex, **kw),
                                    time.perf_counter() - t)
    t = time.perf_counter()
    runs["sequential, q=1"] = (lap3.minimize(slow_ackley, batch_size=1, **kw), time.perf_counter() - t)
    base = runs["sequential, q=2"][1]
    ref = runs["sequential, q=2"][0]
    print(f"lap3 on 10-D Ackley, {args.budget} evaluations of {1000 * DELAY:.0f} ms each")
    for name, (res, wall) in runs.items():
        same = np.array_equal(res.history.X, ref.history.X)
        print(f"  {name:18s} {wall:6.2f} s  speed-up {base / wall:4.2f}x  best {res.fun:.4f}"
              + ("  (identical to sequential q=2)" if same and name != "sequential, q=2" else ""))
    bench_planner()


if __name__ == "__main__":
    main()
