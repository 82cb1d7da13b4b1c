"""Gymnasium MuJoCo tasks as planning simulators: exact snapshots and batched rollouts
(issue 15; appendix C, table 3).

:class:`MujocoSim` holds one Gymnasium MuJoCo v5 environment's model and data. A snapshot is
MuJoCo's integration state (``mj_getState`` with ``mjSTATE_INTEGRATION``: time, positions,
velocities, actuator states, controls and the constraint solver's warm start) copied into a
preallocated array, so restoring it and stepping again reproduces a trajectory bit for bit.
:meth:`MujocoSim.rollout` runs B action sequences from one snapshot in MuJoCo's C rollout
(``mujoco.rollout``), each action held for the environment's ``frame_skip`` physics steps as
``env.step`` holds it, and scores them with the task's reward.

Rewards are Gymnasium v5's for the tasks in :data:`REWARDS` (forward velocity minus a control
cost); the other tasks of table 3 are not here yet.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

from lap3.space import FloatArray


@dataclass(frozen=True)
class VelocityReward:
    """Gymnasium v5's reward of a locomotion task without a health term:
    ``forward_weight * dx / dt - ctrl_weight * |a|^2``, with dx the change of ``qpos[0]`` over one
    environment step of ``dt = frame_skip * timestep``."""

    forward_weight: float
    ctrl_weight: float


REWARDS: dict[str, VelocityReward] = {
    "HalfCheetah-v5": VelocityReward(forward_weight=1.0, ctrl_weight=0.1),
    "Swimmer-v5": VelocityReward(forward_weight=1.0, ctrl_weight=1e-4),
}
"""Tasks whose reward :class:`MujocoSim` computes from rollout states (Gymnasium's defaults)."""


def make_env(env_id: str) -> Any:
    """``gymnasium.make(env_id)`` with MuJoCo's own warnings as Python warnings. Gymnasium's
    models use a deprecated attribute, and MuJoCo would otherwise write each warning to
    MUJOCO_LOG.TXT in the working directory."""
    import gymnasium as gym
    import mujoco

    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(lambda msg: warnings.warn(f"MuJoCo: {msg}", stacklevel=2))
    try:
        return gym.make(env_id)
    finally:
        mujoco.set_mju_user_warning(previous)


class MujocoSim:
    """One Gymnasium MuJoCo v5 task with exact snapshot/restore and batched rollouts.

    Args:
        env_id: A Gymnasium id from :data:`REWARDS`.
        seed: Seed of the environment's reset (its initial-state noise).
    """

    def __init__(self, env_id: str, seed: int = 0) -> None:
        if env_id not in REWARDS:
            raise ValueError(f"env_id: expected one of {', '.join(REWARDS)}, got {env_id!r}")
        try:
            import gymnasium  # noqa: F401  (make_env needs it)
            import mujoco
            from mujoco import rollout
        except ImportError as e:  # pragma: no cover - the extra is installed in CI
            raise ImportError("MuJoCo tasks need the 'mujoco' extra: "
                              "pip install 'lap3[mujoco]'") from e
        self._mj, self._rollout = mujoco, rollout
        self.env_id = env_id
        env: Any = make_env(env_id).unwrapped
        env.reset(seed=seed)
        self.env = env
        self.model, self.data = env.model, env.data
        self.frame_skip = int(env.frame_skip)
        self.dt = self.frame_skip * float(self.model.opt.timestep)
        self.action_dim = int(self.model.nu)
        self.reward = REWARDS[env_id]
        self._spec = mujoco.mjtState.mjSTATE_INTEGRATION
        self._full = mujoco.mjtState.mjSTATE_FULLPHYSICS
        self.state_size = int(mujoco.mj_stateSize(self.model, self._spec))
        self._buf = np.empty(self.state_size)
        self._fbuf = np.empty(int(mujoco.mj_stateSize(self.model, self._full)))
        self._x_index = 1  # FULLPHYSICS = [time, qpos, qvel, act, ...]: qpos[0] follows time
        self._thread_data = [mujoco.MjData(self.model)]  # the rollout's own (one thread)

    def snapshot(self) -> FloatArray:
        """The current integration state (a new array)."""
        self._mj.mj_getState(self.model, self.data, self._buf, self._spec)
        return self._buf.copy()

    def restore(self, state: FloatArray) -> None:
        """Set the simulator to ``state`` from :meth:`snapshot`."""
        state = np.asarray(state, dtype=float)
        if state.shape != (self.state_size,):
            raise ValueError(f"state: expected shape ({self.state_size},), got {state.shape}")
        self._mj.mj_setState(self.model, self.data, state, self._spec)
        self._mj.mj_forward(self.model, self.data)

    def step(self, action: FloatArray) -> float:
        """One environment step from the current state, as ``env.step`` takes it; its reward."""
        x0 = float(self.data.qpos[0])
        a = np.asarray(action, dtype=float)
        self.data.ctrl[:] = a
        self._mj.mj_step(self.model, self.data, nstep=self.frame_skip)
        self._mj.mj_rnePostConstraint(self.model, self.data)
        dx = float(self.data.qpos[0]) - x0
        r = self.reward
        return r.forward_weight * dx / self.dt - r.ctrl_weight * float(a @ a)

    def rollout(self, state: FloatArray, actions: FloatArray) -> FloatArray:
        """Returns (B,) of the B action sequences ``actions`` (B, H, action_dim) from ``state``.

        Leaves the simulator at ``state``.
        """
        A = np.asarray(actions, dtype=float)
        if A.ndim != 3 or A.shape[2] != self.action_dim:
            raise ValueError(f"actions: expected shape (B, H, {self.action_dim}), got {A.shape}")
        self.restore(state)
        self._mj.mj_getState(self.model, self.data, self._fbuf, self._full)
        B, H, _ = A.shape
        ctrl = np.repeat(A, self.frame_skip, axis=1)  # each action held for frame_skip steps
        states, _ = self._rollout.rollout(  # a leading 1 is tiled over the batch
            self.model, self._thread_data, self._fbuf[None], ctrl,
            initial_warmstart=self.data.qacc_warmstart[None])
        x = np.concatenate([np.full((B, 1), self._fbuf[self._x_index]),
                            states[:, self.frame_skip - 1 :: self.frame_skip, self._x_index]],
                           axis=1)  # qpos[0] before each step and after the last
        r = self.reward
        step_rewards = r.forward_weight * np.diff(x, axis=1) / self.dt \
            - r.ctrl_weight * np.einsum("bha,bha->bh", A, A)
        return np.asarray(step_rewards.sum(axis=1), dtype=float)
