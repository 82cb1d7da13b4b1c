"""Where a MiniGrid planning trial's time goes (issue 4), run by ``bench_minigrid.py --speed``.

Times, in one process on the same 2000 candidate action sequences of DoorKey-6x6 (seed 0):

1. the plain loop a user would write: ``gymnasium.make("MiniGrid-DoorKey-6x6-v0")``, then per
   candidate ``env.reset(seed=0)`` and ``env.step(a)`` until the episode ends;
2. the same loop on lap3's modified environment (full-grid observation at every step), the
   authors' re-seed-and-reset scheme;
3. :func:`lap3.envs.minigrid_tasks.rollout_logits`: one reset, a snapshot restored per
   candidate, no observation except the frames every 10 steps the latent needs, built
   incrementally (:class:`~lap3.envs.minigrid_tasks.FrameEncoder`);

and checks that 2 and 3 give the same returns. Then one full LaP3 trial (2000 rollouts) split by
part, and a CMA-ES trial on the same budget.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from _trials import part_timer

TASK, SEED, N = "DoorKey-6x6", 0, 2000


def _loop(env: Any, actions: list[list[int]], seed: int) -> tuple[np.ndarray, int]:
    rets, steps = np.zeros(len(actions)), 0
    for b, seq in enumerate(actions):
        env.reset(seed=seed)
        for a in seq:
            _, r, term, trunc, _ = env.step(a)
            rets[b] += r
            steps += 1
            if term or trunc:
                break
    return rets, steps


def speed() -> None:
    import gymnasium as gym
    import minigrid  # noqa: F401  (registers the ids)

    import lap3.optimizers.lap3 as lap3_mod
    from lap3.envs import minigrid_tasks as mt
    from lap3.planning.episode import run_episode
    from lap3.tasks.minigrid import MiniGridObjective

    spec = mt.TASKS[TASK]
    logits = np.random.default_rng(0).normal(size=(N, spec.max_steps, 6))
    actions = mt.logits_to_actions(logits).tolist()

    plain = gym.make(spec.env_id, max_steps=spec.max_steps)
    t = time.perf_counter()
    _, steps_plain = _loop(plain, actions, SEED)
    t_plain = time.perf_counter() - t

    mod = mt.make_env(TASK)
    t = time.perf_counter()
    rets_mod, steps_mod = _loop(mod, actions, SEED)
    t_mod = time.perf_counter() - t
    t = time.perf_counter()
    ro = mt.rollout_logits(TASK, SEED, logits, env=mt.make_env(TASK))
    t_snap = time.perf_counter() - t
    same = bool(np.array_equal(ro.returns, rets_mod))
    print(f"{TASK}, {N} rollouts of {spec.max_steps} steps (random logits, seed {SEED}):")
    print(f"  1. gym.make + reset()/step() loop     {t_plain:7.2f} s  {steps_plain / t_plain:9.0f} steps/s")
    print(f"  2. modified env reset()/step() loop   {t_mod:7.2f} s  {steps_mod / t_mod:9.0f} steps/s")
    print(f"  3. rollout_logits (snapshot, frames)  {t_snap:7.2f} s  {ro.steps / t_snap:9.0f} steps/s"
          f"   ({t_plain / t_snap:.1f}x faster than 1, {t_mod / t_snap:.1f}x than 2)")
    print(f"  returns of 2 and 3 equal: {same} (same steps: {steps_mod == ro.steps})")

    parts: dict[str, float] = {}

    timed = part_timer(parts)

    # Both trials by run_episode (the paper preset); parts timed by patching the classes.
    patches = [(MiniGridObjective, "rollout", "rollouts"), (MiniGridObjective, "features", "latent (CNN)"),
               (lap3_mod.LaP3, "rebuild", "rebuild (latent, root)"),
               (lap3_mod.LaP3, "_walk", "tree splits + selection"),  # nodes split lazily on the walk
               (lap3_mod.CMAESSampler, "propose", "sampler"), (lap3_mod.CMAESSampler, "observe", "sampler")]
    saved = [(cls, name, getattr(cls, name)) for cls, name, _ in patches]
    for cls, name, label in patches:
        setattr(cls, name, timed(label, getattr(cls, name)))
    try:
        ep = run_episode(TASK, "lap3", preset="paper", budget=N, seed=SEED, batch_size=20)
    finally:
        for cls, name, orig in saved:
            setattr(cls, name, orig)
    total = ep.wall_s
    print(f"\nLaP3 {TASK} seed {SEED}, {N} rollouts: {total:.2f} s, return {ep.metrics['return']:g}")
    for k, v in parts.items():
        print(f"  {k:24s} {v:6.2f} s ({100 * v / total:4.1f}%)")
    print(f"  {'other (ask/tell, glue)':24s} {total - sum(parts.values()):6.2f} s")
    cma = run_episode(TASK, "cmaes", preset="paper", budget=N, seed=SEED, batch_size=20).wall_s
    print(f"CMA-ES, same budget and batch, no latent: {cma:.2f} s; LaP3/CMA-ES {total / cma:.2f}x")
