"""Trials on Dask (issue 5): a 64-trial synthetic experiment on 1 vs 2 local Dask workers.

    python benchmarks/bench_dask.py [--trials 32]

``synthetic`` narrowed to LaP3 on Ackley-20D and Levy-20D (1000 evaluations each, about 1 s a
trial), seeds 0..trials-1 per cell, run on a ``LocalCluster`` of 1 and then 2 worker processes (one thread
each), each into a fresh results database; prints wall times, the speed-up, and checks that both
runs stored the same values.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_v] = "1"


def main() -> None:
    from distributed import Client, LocalCluster

    from lap3.runner import ResultStore, get_experiment, run_experiment

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--trials", type=int, default=32, help="trials per cell (2 cells)")
    args = ap.parse_args()
    exp = get_experiment("synthetic").select(methods=["lap3"], tasks=["Ackley-20D", "Levy-20D"])
    walls, values = {}, {}
    with tempfile.TemporaryDirectory() as tmp:
        for n in (1, 2):
            with LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                              dashboard_address=None, silence_logs=40) as cluster, \
                    Client(cluster) as client, ResultStore(Path(tmp) / f"w{n}.sqlite") as st:
                client.run(lambda: __import__("lap3.runner"))  # warm imports, untimed
                t = time.perf_counter()
                s = run_experiment(exp, st, trials=args.trials, client=client)
                walls[n] = time.perf_counter() - t
                assert s.ok, s.failures
                values[n] = {(r.setting_key, r.seed): r.value for r in st.records(exp.name)}
    total = 2 * args.trials
    print(f"{total} LaP3 trials (Ackley-20D, Levy-20D; 1000 evaluations each) on a Dask LocalCluster")
    print(f"  1 worker   {walls[1]:6.1f} s")
    print(f"  2 workers  {walls[2]:6.1f} s   speed-up {walls[1] / walls[2]:.2f}x")
    print(f"  same stored values: {values[1] == values[2]}")


if __name__ == "__main__":
    main()
