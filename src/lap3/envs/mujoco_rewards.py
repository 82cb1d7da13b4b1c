"""Table 3's MuJoCo tasks as data: Gymnasium v5's rewards, health rules and observations
(appendix C; docs/tasks.md §12).

A :class:`TaskSpec` says how one task scores a step from the state after it, so that the
simulator's single step (:meth:`lap3.envs.mujoco_sim.MujocoSim.step`) and its batched rollout
share :func:`step_rewards`. Every term is Gymnasium v5's (default arguments), with two documented
deviations, both from MuJoCo's RK4 integrator leaving body positions and contact forces of its
last intermediate stage in ``mjData`` after ``mj_step``:

* ``ant``: the forward reward uses ``qpos[0]`` (the torso's x after the step) where Gymnasium reads
  the torso's ``xpos`` (that stage's: up to ~0.05 per step with random actions, cancelling over
  an episode); the contact cost ``5e-4 * sum(clip(cfrc_ext, -1, 1)^2)`` is left out (it cannot
  be had from rollout states).
* ``reacher``: the fingertip and target positions are those of the state after the step, not
  the stage's (~1e-3 per step with random actions).

So every reward is a function of the state and action, and restoring a snapshot then stepping
scores as stepping on does.

Pusher (Euler) reads body positions exactly as Gymnasium does: those of the last physics
substep's start, which MuJoCo's rollout returns as sensor data.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from lap3.space import FloatArray


@dataclass(frozen=True)
class Range:
    """Healthy while ``low < z[start:stop] < high`` elementwise (``<=`` if ``closed``), with
    ``z = concat(qpos, qvel)`` of the state after the step."""

    start: int
    stop: int | None
    low: float
    high: float
    closed: bool = False


@dataclass(frozen=True)
class TaskSpec:
    """One Gymnasium MuJoCo v5 task: its reward, health rule and observation.

    The reward of a step is ``forward_weight * dx/dt + healthy_reward * healthy - ctrl_weight *
    |a|^2 - sum(w * |xpos[a] - xpos[b]| for a, b, w in distances)``, with ``dx`` the change of
    ``qpos[0]`` over the step. A task with a health rule (``ranges`` or ``finite``) terminates at
    the first unhealthy state. The observation is ``qpos[obs_skip:]``, ``qvel`` (clipped to
    ``+-qvel_clip``) and, with ``contact_forces``, ``clip(cfrc_ext[1:], -1, 1)``; or ``obs_fn``.
    """

    name: str
    env_id: str
    forward_weight: float = 0.0
    ctrl_weight: float = 0.0
    healthy_reward: float = 0.0
    ranges: tuple[Range, ...] = ()
    finite: bool = False
    distances: tuple[tuple[str, str, float], ...] = ()
    obs_skip: int = 0
    qvel_clip: float | None = None
    contact_forces: bool = False
    obs_fn: Callable[[Any, dict[str, int]], FloatArray] | None = None

    @property
    def terminates(self) -> bool:
        """Whether the task ends when unhealthy (Gymnasium's ``terminate_when_unhealthy``)."""
        return bool(self.ranges) or self.finite

    @property
    def bodies(self) -> tuple[str, ...]:
        """The bodies whose positions the reward reads, in first-use order."""
        return tuple(dict.fromkeys(b for a, c, _ in self.distances for b in (a, c)))


def _reacher_obs(data: Any, body: dict[str, int]) -> FloatArray:
    theta = data.qpos[:2]
    tip = data.xpos[body["fingertip"]] - data.xpos[body["target"]]
    return np.concatenate([np.cos(theta), np.sin(theta), data.qpos[2:], data.qvel[:2], tip[:2]])


def _pusher_obs(data: Any, body: dict[str, int]) -> FloatArray:
    return np.concatenate([data.qpos[:7], data.qvel[:7], data.xpos[body["tips_arm"]],
                           data.xpos[body["object"]], data.xpos[body["goal"]]])


TASKS: dict[str, TaskSpec] = {s.name: s for s in (
    TaskSpec("swimmer", "Swimmer-v5", forward_weight=1.0, ctrl_weight=1e-4, obs_skip=2),
    TaskSpec("hopper", "Hopper-v5", forward_weight=1.0, ctrl_weight=1e-3, healthy_reward=1.0,
             ranges=(Range(2, None, -100.0, 100.0), Range(1, 2, 0.7, np.inf),
                     Range(2, 3, -0.2, 0.2)), obs_skip=1, qvel_clip=10.0),
    TaskSpec("halfcheetah", "HalfCheetah-v5", forward_weight=1.0, ctrl_weight=0.1, obs_skip=1),
    TaskSpec("reacher", "Reacher-v5", ctrl_weight=1.0, distances=(("fingertip", "target", 1.0),),
             obs_fn=_reacher_obs),
    TaskSpec("pusher", "Pusher-v5", ctrl_weight=0.1,
             distances=(("object", "tips_arm", 0.5), ("object", "goal", 1.0)), obs_fn=_pusher_obs),
    TaskSpec("ant", "Ant-v5", forward_weight=1.0, ctrl_weight=0.5, healthy_reward=1.0,
             ranges=(Range(2, 3, 0.2, 1.0, closed=True),), finite=True, obs_skip=2,
             contact_forces=True),
    TaskSpec("inverted_pendulum", "InvertedPendulum-v5", healthy_reward=1.0,
             ranges=(Range(1, 2, -0.2, 0.2, closed=True),), finite=True),
    TaskSpec("walker2d", "Walker2d-v5", forward_weight=1.0, ctrl_weight=1e-3, healthy_reward=1.0,
             ranges=(Range(1, 2, 0.8, 2.0), Range(2, 3, -1.0, 1.0)), obs_skip=1, qvel_clip=10.0),
)}
"""The MuJoCo tasks of table 3 by short name (Gymnasium v5's default arguments)."""


def healthy(spec: TaskSpec, z: FloatArray) -> np.ndarray:
    """Whether each state ``z`` (..., nq + nv) = ``concat(qpos, qvel)`` is healthy."""
    ok = np.ones(z.shape[:-1], dtype=bool)
    if spec.finite:
        ok &= np.isfinite(z).all(axis=-1)
    for g in spec.ranges:
        v = z[..., g.start:g.stop]
        inside = (g.low <= v) & (v <= g.high) if g.closed else (g.low < v) & (v < g.high)
        ok &= inside.all(axis=-1)
    return ok


def step_rewards(spec: TaskSpec, z: FloatArray, velocity: FloatArray | float,
                 positions: FloatArray | None, actions: FloatArray
                 ) -> tuple[FloatArray, np.ndarray]:
    """Rewards and terminations (...) of steps, from the states after them ``z`` (..., nq + nv),
    the forward velocities ``velocity`` (...), the positions (..., len(spec.bodies), 3) of the
    bodies the reward reads and the (clipped) actions (..., A)."""
    r = np.zeros(z.shape[:-1])
    if spec.forward_weight:
        r = r + spec.forward_weight * velocity
    ok = healthy(spec, z)
    if spec.healthy_reward:
        r = r + spec.healthy_reward * ok
    if spec.ctrl_weight:
        r = r - spec.ctrl_weight * np.sum(np.square(actions), axis=-1)
    if spec.distances:
        assert positions is not None
        index = {b: i for i, b in enumerate(spec.bodies)}
        for a, b, w in spec.distances:
            gap = positions[..., index[a], :] - positions[..., index[b], :]
            r = r - w * np.linalg.norm(gap, axis=-1)
    terminated = ~ok if spec.terminates else np.zeros(ok.shape, dtype=bool)
    return r, terminated


def observation(spec: TaskSpec, data: Any, body: dict[str, int]) -> FloatArray:
    """Gymnasium's ``_get_obs`` of ``data`` (an ``mjData`` as ``env.step`` leaves it)."""
    if spec.obs_fn is not None:
        return np.asarray(spec.obs_fn(data, body), dtype=float)
    qvel = data.qvel if spec.qvel_clip is None else np.clip(data.qvel, -spec.qvel_clip,
                                                            spec.qvel_clip)
    parts = [data.qpos[spec.obs_skip:], qvel]
    if spec.contact_forces:
        parts.append(np.clip(data.cfrc_ext[1:], -1.0, 1.0).ravel())
    return np.concatenate(parts).astype(float)


def obs_termination(spec: TaskSpec, obs: FloatArray, nz: int) -> np.ndarray:
    """Gymnasium's termination rule on observations (N, obs_dim) of states with ``nz = nq + nv``.

    Exact for hopper, walker2d and the inverted pendulum except that hopper's observation clips
    velocities to +-10, so its ``|qvel| < 100`` rule cannot fail on it; for ant the finiteness of
    the torso's x, y (not observed) is not checked.
    """
    if not spec.terminates:
        return np.zeros(len(obs), dtype=bool)
    z = np.zeros((len(obs), nz))
    z[:, spec.obs_skip:] = obs[:, :nz - spec.obs_skip]  # the rules skip what obs leaves out
    return np.asarray(~healthy(spec, z))
