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

    import lap3
    import lap3.optimizers.lap3 as lap3_mod
    from lap3.envs import minigrid_tasks as mt
    from lap3.optimizers.presets import preset
    from lap3.registry import make_optimizer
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

    obj = MiniGridObjective(TASK, SEED, "cnn")
    obj.rollout = timed("rollouts", obj.rollout)  # type: ignore[method-assign]
    obj.features = timed("latent (CNN)", obj.features)  # type: ignore[method-assign]
    opt = make_optimizer("lap3", obj.space, seed=SEED, **preset("paper", "lap3", "minigrid").method)
    opt.rebuild = timed("rebuild (latent, root)", opt.rebuild)  # type: ignore[method-assign]
    sel = lap3_mod.select_leaf
    lap3_mod.select_leaf = timed("tree splits + selection", sel)  # nodes split lazily on the walk
    opt.sampler.propose = timed("sampler", opt.sampler.propose)  # type: ignore[method-assign]
    opt.sampler.observe = timed("sampler", opt.sampler.observe)  # type: ignore[method-assign]
    t = time.perf_counter()
    res = lap3.maximize(obj, budget=N, method=opt, vectorized=True, batch_size=20)
    total = time.perf_counter() - t
    lap3_mod.select_leaf = sel
    print(f"\nLaP3 {TASK} seed {SEED}, {N} rollouts: {total:.2f} s, return {obj.outcome(res.x)['return']:g}")
    for k, v in parts.items():
        print(f"  {k:24s} {v:6.2f} s ({100 * v / total:4.1f}%)")
    print(f"  {'other (ask/tell, glue)':24s} {total - sum(parts.values()):6.2f} s")
    obj0 = MiniGridObjective(TASK, SEED, "none")
    t = time.perf_counter()
    lap3.maximize(obj0, obj0.space, N, method="cmaes", seed=SEED, vectorized=True, batch_size=20,
                  **preset("paper", "cmaes", "minigrid").method)
    cma = time.perf_counter() - t
    print(f"CMA-ES, same budget and batch, no latent: {cma:.2f} s; LaP3/CMA-ES {total / cma:.2f}x")
