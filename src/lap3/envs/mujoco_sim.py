"""Gymnasium MuJoCo tasks as planning simulators: exact snapshots and batched rollouts
(issue 15; appendix C, table 3; docs/tasks.md §12).

:class:`MujocoSim` holds one Gymnasium MuJoCo v5 task's model and data. A snapshot is MuJoCo's
integration state (``mj_getState`` with ``mjSTATE_INTEGRATION``: time, positions, velocities,
actuator states, controls and the constraint solver's warm start) copied into a preallocated
array, so restoring it and stepping again reproduces a trajectory bit for bit.
:meth:`MujocoSim.rollout` runs B action sequences from one snapshot in MuJoCo's C rollout
(``mujoco.rollout``, over ``threads`` threads), each action held for the environment's
``frame_skip`` physics steps as ``env.step`` holds it, and scores them with the task's reward
(:mod:`lap3.envs.mujoco_rewards`: Gymnasium v5's, with the deviations documented there).

Rewards that read body positions (reacher, pusher) get them from ``framepos`` sensors added to a
copy of Gymnasium's model (sensors do not change the physics), which the rollout returns.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np

from lap3.envs.control_sims import feature_steps
from lap3.envs.mujoco_rewards import TASKS, TaskSpec, obs_termination, observation, step_rewards
from lap3.space import FloatArray

__all__ = ["TASKS", "MujocoSim", "make_env"]


KNOWN_MODEL_WARNING = "'settotalmass' is deprecated"
"""The one warning every Gymnasium v5 model raises when it compiles (an attribute of its XML that
MuJoCo has deprecated); dropped, as it says nothing about the user's run."""


@contextmanager
def _mujoco_warnings() -> Iterator[None]:
    """MuJoCo's own warnings as Python warnings while inside (instead of MUJOCO_LOG.TXT)."""
    import mujoco

    def warn(msg: str) -> None:
        if KNOWN_MODEL_WARNING not in msg:
            warnings.warn(f"MuJoCo: {msg}", stacklevel=2)

    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(warn)
    try:
        yield
    finally:
        mujoco.set_mju_user_warning(previous)


def make_env(env_id: str, **kwargs: Any) -> Any:
    """``gymnasium.make(env_id, **kwargs)`` with MuJoCo's own warnings as Python warnings.
    Gymnasium's models use a deprecated attribute, and MuJoCo would otherwise write each warning
    to MUJOCO_LOG.TXT in the working directory."""
    import gymnasium as gym

    with _mujoco_warnings():
        return gym.make(env_id, **kwargs)


def _spec_of(task: str) -> TaskSpec:
    for spec in TASKS.values():
        if task in (spec.name, spec.env_id):
            return spec
    raise ValueError(f"task: expected one of {', '.join(TASKS)} (or their Gymnasium ids), "
                     f"got {task!r}")


class MujocoSim:
    """One Gymnasium MuJoCo v5 task with exact snapshot/restore and batched rollouts.

    Args:
        task: A short name from :data:`TASKS` (``"hopper"``) or its Gymnasium id
            (``"Hopper-v5"``).
        seed: Seed of the first reset (the environment's initial-state noise).
        threads: Threads of the batched rollout (one ``mjData`` each).
    """

    def __init__(self, task: str, seed: int = 0, threads: int = 1) -> None:
        spec = _spec_of(task)
        if isinstance(threads, bool) or not isinstance(threads, int | np.integer) or threads < 1:
            raise ValueError(f"threads: expected a positive integer, got {threads!r}")
        try:
            import gymnasium
            import mujoco
            from mujoco import rollout
        except ImportError as e:  # pragma: no cover - the extra is installed in CI
            raise ImportError("MuJoCo tasks need the 'mujoco' extra: "
                              "pip install 'lap3[mujoco]'") from e
        self._mj, self._rollout = mujoco, rollout
        self.spec, self.name, self.env_id = spec, spec.name, spec.env_id
        self.env: Any = make_env(spec.env_id).unwrapped  # Gymnasium's own, for its resets
        self.episode_steps = int(gymnasium.spec(spec.env_id).max_episode_steps or 0)
        self.model = self._compile() if spec.bodies else self.env.model
        self.data = mujoco.MjData(self.model)
        self.frame_skip = int(self.env.frame_skip)
        self.dt = self.frame_skip * float(self.model.opt.timestep)
        self.action_dim = int(self.model.nu)
        self.action_low = np.array(self.model.actuator_ctrlrange[:, 0], dtype=float)
        self.action_high = np.array(self.model.actuator_ctrlrange[:, 1], dtype=float)
        self._body = {b: int(self.model.body(b).id) for b in spec.bodies}  # reward's and obs's
        self._ids = list(self._body.values())
        # RK4 leaves the positions of its last stage in mjData: read the state after the step's
        # (the next substep's sensors in a rollout), Euler those of the last substep's start
        self._after = spec.bodies != () and \
            self.model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
        self._scratch = mujoco.MjData(self.model)  # kinematics of the state after a step
        self._spec = mujoco.mjtState.mjSTATE_INTEGRATION
        self._full = mujoco.mjtState.mjSTATE_FULLPHYSICS
        self.state_size = int(mujoco.mj_stateSize(self.model, self._spec))
        self._buf = np.empty(self.state_size)
        self._fbuf = np.empty(int(mujoco.mj_stateSize(self.model, self._full)))
        self._q0 = int(mujoco.mj_stateSize(self.model, mujoco.mjtState.mjSTATE_TIME))
        self._nz = int(self.model.nq + self.model.nv)  # FULLPHYSICS = [time, qpos, qvel, ...]
        self.threads = int(threads)
        self._thread_data = [mujoco.MjData(self.model) for _ in range(self.threads)]
        self.reset(seed)
        self.obs_dim = int(self.observation().shape[0])

    def _compile(self) -> Any:
        """Gymnasium's model with a ``framepos`` sensor (world frame) per body the reward reads."""
        mj = self._mj
        mjspec = mj.MjSpec.from_file(self.env.fullpath)
        for b in self.spec.bodies:
            mjspec.add_sensor(type=mj.mjtSensor.mjSENS_FRAMEPOS, objtype=mj.mjtObj.mjOBJ_XBODY,
                              objname=b)
        with _mujoco_warnings():
            return mjspec.compile()

    def reset(self, seed: int) -> None:
        """Put the simulator at the state Gymnasium's ``env.reset(seed=seed)`` gives."""
        mj = self._mj
        self.env.reset(seed=int(seed))
        mj.mj_getState(self.env.model, self.env.data, self._buf, self._spec)
        mj.mj_resetData(self.model, self.data)
        mj.mj_setState(self.model, self.data, self._buf, self._spec)
        mj.mj_forward(self.model, self.data)

    def snapshot(self) -> FloatArray:
        """The current integration state (a new array)."""
        self._mj.mj_getState(self.model, self.data, self._buf, self._spec)
        return self._buf.copy()

    def restore(self, state: FloatArray) -> None:
        """Set the simulator to ``state`` from :meth:`snapshot`, its derived quantities (body
        positions, contact forces) recomputed from it as Gymnasium's ``set_state`` does."""
        state = np.asarray(state, dtype=float)
        if state.shape != (self.state_size,):
            raise ValueError(f"state: expected shape ({self.state_size},), got {state.shape}")
        self._mj.mj_setState(self.model, self.data, state, self._spec)
        self._mj.mj_forward(self.model, self.data)
        self._mj.mj_rnePostConstraint(self.model, self.data)

    def observation(self) -> FloatArray:
        """Gymnasium's observation of the current state, (obs_dim,)."""
        return observation(self.spec, self.data, self._body)

    def _clip(self, a: Any, name: str, shape: str) -> FloatArray:
        a = np.asarray(a, dtype=float)
        if a.ndim != shape.count(",") + 1 or a.shape[-1] != self.action_dim:
            want = f"({shape}{self.action_dim})" if shape else f"({self.action_dim},)"
            raise ValueError(f"{name}: expected shape {want}, got {a.shape}")
        if not np.isfinite(a).all():
            raise ValueError(f"{name}: expected finite values")
        return np.clip(a, self.action_low, self.action_high)

    def step(self, action: FloatArray) -> tuple[float, bool]:
        """One environment step from the current state with ``action`` clipped to the bounds,
        as ``env.step`` takes it: (reward, terminated)."""
        a = self._clip(action, "action", "")
        x0 = float(self.data.qpos[0])
        self.data.ctrl[:] = a
        self._mj.mj_step(self.model, self.data, nstep=self.frame_skip)
        self._mj.mj_rnePostConstraint(self.model, self.data)
        z = np.concatenate([self.data.qpos, self.data.qvel])
        pos = None
        if self._ids:
            source = self.data
            if self._after:
                source = self._scratch
                source.qpos[:] = self.data.qpos
                self._mj.mj_kinematics(self.model, source)
            pos = source.xpos[self._ids]
        r, term = step_rewards(self.spec, z, (float(self.data.qpos[0]) - x0) / self.dt, pos, a)
        return float(r), bool(term)

    def rollout(self, state: FloatArray, actions: FloatArray, features: bool = False) -> Any:
        """Returns (B,) of the B action sequences ``actions`` (B, H, action_dim) from ``state``,
        actions clipped; a sequence's return stops at the step where the task terminates. With
        ``features``: ``(returns, feats)``, feats (B, k) the positions and velocities after the
        steps of :func:`lap3.envs.control_sims.feature_steps`, concatenated.

        Leaves the simulator at ``state``.
        """
        A = self._clip(actions, "actions", "B, H, ")
        self.restore(state)
        B, H, _ = A.shape
        if B == 0 or H == 0:
            return (np.zeros(B), np.zeros((B, 0))) if features else np.zeros(B)
        self._mj.mj_getState(self.model, self.data, self._fbuf, self._full)
        fs, q0 = self.frame_skip, self._q0
        ctrl = np.repeat(A, fs, axis=1)  # each action held for frame_skip steps
        if self._after:  # one more substep: its sensors see the state after the last step
            ctrl = np.concatenate([ctrl, ctrl[:, -1:]], axis=1)
        states, sensors = self._rollout.rollout(  # a leading 1 is tiled over the batch
            self.model, self._thread_data, self._fbuf[None], ctrl,
            initial_warmstart=self.data.qacc_warmstart[None])
        after = states[:, fs - 1 :: fs][:, :H]  # the state after each step
        x = np.concatenate([np.full((B, 1), self._fbuf[q0]), after[..., q0]], axis=1)
        pos = None
        if self._ids:
            first = fs if self._after else fs - 1
            pos = sensors[:, first::fs][:, :H].reshape(B, H, len(self._ids), 3)
        r, term = step_rewards(self.spec, after[..., q0:q0 + self._nz], np.diff(x, axis=1) / self.dt,
                               pos, A)
        alive = np.concatenate([np.ones((B, 1), bool),
                                ~np.logical_or.accumulate(term, axis=1)[:, :-1]], axis=1)
        returns = np.asarray(np.where(alive, r, 0.0).sum(axis=1), dtype=float)
        if not features:
            return returns
        return returns, after[:, feature_steps(H), q0:q0 + self._nz].reshape(B, -1).copy()

    def obs_termination(self, obs: FloatArray) -> np.ndarray:
        """Gymnasium's termination rule on observations (N, obs_dim); see
        :func:`lap3.envs.mujoco_rewards.obs_termination` for where it is not exact."""
        obs = np.asarray(obs, dtype=float)
        if obs.ndim != 2 or obs.shape[1] != self.obs_dim:
            raise ValueError(f"obs: expected shape (N, {self.obs_dim}), got {obs.shape}")
        return obs_termination(self.spec, obs, self._nz)
