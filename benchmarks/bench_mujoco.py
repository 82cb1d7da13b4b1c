"""MuJoCo rollout speed (issue 15): environment steps per second of B action sequences of H steps
from one snapshot, three ways in the same process.

    python benchmarks/bench_mujoco.py                       # the eight MuJoCo tasks of table 3
    python benchmarks/bench_mujoco.py --tasks hopper,ant --batch 500 --horizon 30 --repeats 5
    python benchmarks/bench_mujoco.py --threads 2           # the rollout over two threads

* ``rollout``: :meth:`lap3.envs.mujoco_sim.MujocoSim.rollout` (MuJoCo's C rollout, ``--threads``);
* ``step loop``: restore the snapshot, then :meth:`MujocoSim.step` per step in Python;
* ``gymnasium``: ``env.step`` per step, reset by ``set_state`` (what a user would write).

The best of ``--repeats`` timings of each is reported, with the ratio to the gymnasium loop.
"""

from __future__ import annotations

import argparse
import os
import time
import warnings
from collections.abc import Callable
from typing import Any

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_v] = "1"

import numpy as np  # noqa: E402

from lap3.envs.mujoco_sim import TASKS, MujocoSim, make_env  # noqa: E402


def _best(fn: Callable[[], Any], repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--tasks", default=",".join(TASKS), help="short names, comma-separated")
    ap.add_argument("--batch", type=int, default=200)
    ap.add_argument("--horizon", type=int, default=30)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", type=int, default=1, help="threads of the batched rollout")
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    print(f"{'task':18s}{'method':>12s}{'steps/s':>12s}{'vs gymnasium':>14s}")
    for task in args.tasks.split(","):
        rates = measure(task, args.batch, args.horizon, args.repeats, args.threads)
        for name, rate in rates.items():
            print(f"{task:18s}{name:>12s}{rate:12.0f}{rate / rates['gymnasium']:13.2f}x")


def measure(task: str, batch: int, horizon: int, repeats: int,
            threads: int = 1) -> dict[str, float]:
    """Steps per second of the three ways on one task (none stops where the task terminates:
    every sequence runs its H steps)."""
    sim = MujocoSim(task, seed=0, threads=threads)
    A = np.random.default_rng(0).uniform(sim.action_low, sim.action_high,
                                         (batch, horizon, sim.action_dim))
    s0 = sim.snapshot()
    env = make_env(sim.env_id).unwrapped
    env.reset(seed=0)
    qpos, qvel = env.data.qpos.copy(), env.data.qvel.copy()

    def loop() -> None:
        for seq in A:
            sim.restore(s0)
            for a in seq:
                sim.step(a)

    def gym_loop() -> None:
        for seq in A:
            env.set_state(qpos, qvel)
            for a in seq:
                env.step(a)

    steps = batch * horizon
    return {"gymnasium": steps / _best(gym_loop, repeats),
            "step loop": steps / _best(loop, repeats),
            "rollout": steps / _best(lambda: sim.rollout(s0, A), repeats)}


if __name__ == "__main__":
    main()
