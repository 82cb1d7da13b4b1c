"""Parallel evaluation inside one optimisation (issue 5): a 50 ms objective at q = 2.

    python benchmarks/bench_parallel.py [--budget 100] [--delay 0.05]

One ``lap3.minimize`` run on 10-D Ackley made expensive by a fixed delay per evaluation,
sequential vs a 2-worker thread pool vs a 2-worker process pool, all with q = 2 candidates per
ask (so the three runs are the same run: identical evaluations and result, checked), the
asynchronous mode (2 in flight, a new ask as each result is told), and q = 1 sequential for the
quality at equal evaluations. Prints wall times and speed-ups.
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


if __name__ == "__main__":
    main()
