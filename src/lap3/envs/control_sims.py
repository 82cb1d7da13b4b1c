"""Table 3's ten control tasks behind one interface (appendix C; docs/tasks.md §12).

``make_sim(name)`` gives a :class:`ControlSim`: a Gymnasium MuJoCo v5 task
(:class:`lap3.envs.mujoco_sim.MujocoSim`, the ``mujoco`` extra) or a numpy classic-control task
(:mod:`lap3.envs.classic_control`).
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from lap3.space import FloatArray

CONTROL_TASKS = ("swimmer", "acrobot", "hopper", "pendulum", "halfcheetah", "reacher", "pusher",
                 "ant", "inverted_pendulum", "walker2d")
"""Table 3's tasks in its order."""

FEATURE_EVERY = 10
"""Steps between the states a rollout returns as features (``rollout(..., features=True)``)."""


def feature_steps(horizon: int) -> list[int]:
    """Indices of the steps whose resulting states are a rollout's features: every
    :data:`FEATURE_EVERY`-th step and the last."""
    return sorted({*range(FEATURE_EVERY - 1, horizon, FEATURE_EVERY), horizon - 1})


CLASSIC_TASKS = ("acrobot", "pendulum")
"""The tasks simulated in numpy (the others are MuJoCo's)."""


class ControlSim(Protocol):
    """What every control simulator provides."""

    name: str
    action_dim: int
    obs_dim: int
    action_low: FloatArray
    action_high: FloatArray
    episode_steps: int
    state_size: int

    def reset(self, seed: int) -> None:
        """Put the simulator at the state Gymnasium's ``env.reset(seed=seed)`` gives."""

    def snapshot(self) -> FloatArray:
        """The current state (a new array)."""

    def restore(self, state: FloatArray) -> None:
        """Set the simulator to a snapshot, exactly."""

    def observation(self) -> FloatArray:
        """Gymnasium's observation of the current state, (obs_dim,)."""

    def step(self, action: FloatArray) -> tuple[float, bool]:
        """One step with the action clipped to the bounds: (reward, terminated)."""

    def rollout(self, state: FloatArray, actions: FloatArray, features: bool = False) -> Any:
        """Returns (B,) of action sequences (B, H, action_dim) from ``state``, up to and
        including the step where the task terminates; leaves the simulator at ``state``. With
        ``features``: ``(returns, feats)``, feats (B, k) the physical states after the steps of
        :func:`feature_steps`, concatenated."""

    def obs_termination(self, obs: FloatArray) -> np.ndarray:
        """The termination rule on observations (N, obs_dim), a bool array (N,)."""


def make_sim(name: str, seed: int = 0, threads: int = 1) -> ControlSim:
    """The simulator of task ``name`` (one of :data:`CONTROL_TASKS`), reset with ``seed``;
    ``threads`` threads for MuJoCo's batched rollout."""
    if name == "pendulum" or name == "acrobot":
        from lap3.envs.classic_control import AcrobotSim, PendulumSim

        return (PendulumSim if name == "pendulum" else AcrobotSim)(seed=seed, threads=threads)
    if name in CONTROL_TASKS:
        from lap3.envs.mujoco_sim import MujocoSim

        return MujocoSim(name, seed=seed, threads=threads)
    raise ValueError(f"name: expected one of {', '.join(CONTROL_TASKS)}, got {name!r}")
