"""Gymnasium interface to the navigation tasks (appendix H.1; needs the ``nav`` extra).

The paper's agent observes top-down images; planners here use :class:`~lap3.envs.nav.sim.NavSim`
directly, so the observation is the compact vector (x, z, heading, t / T). ``render()`` gives the
80x60 top-down image of docs/tasks.md §6. Importing this module registers "lap3/MazeS3-v0",
"lap3/FourRooms-v0" and "lap3/SelectObj-v0".

Episode ends: reaching the goal (MazeS3, FourRooms) sets ``terminated``; the time limit T sets
``truncated`` (MiniWorld's convention), with the timeout reward paid on that step.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from lap3.envs.nav.layouts import ALL_TASKS, FloatArray, NavLayout, make_layout
from lap3.envs.nav.sim import NavSim, NavState

_SEED_RANGE = 2**31 - 1


class NavEnv(gymnasium.Env[FloatArray, FloatArray]):
    """One navigation task as a Gymnasium environment.

    Each ``reset(seed=i)`` builds the layout of environment seed i (trial i of the paper); a reset
    without a seed draws a new layout seed from the env's ``np_random``.

    Args:
        task: "MazeS3", "FourRooms" or "SelectObj".
        render_mode: None or "rgb_array".
        seed: Layout used before the first reset (default 0).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, task: str = "MazeS3", render_mode: str | None = None, seed: int = 0) -> None:
        if task not in ALL_TASKS:
            raise ValueError(f"unknown navigation task {task!r}; expected one of {ALL_TASKS}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.task = task
        self.render_mode = render_mode
        self.sim = NavSim(make_layout(task, seed))
        self._state = self.sim.initial_state()
        fl = self.sim.layout.floor
        self.observation_space = spaces.Box(
            low=np.array([fl[0], fl[1], -math.pi, 0.0]), high=np.array([fl[2], fl[3], math.pi, 1.0]),
            dtype=np.float64)
        self.action_space = spaces.Box(-np.inf, np.inf, shape=(2,), dtype=np.float64)

    @property
    def layout(self) -> NavLayout:
        """The current episode's geometry."""
        return self.sim.layout

    def _obs(self) -> FloatArray:
        s = self._state
        return np.array([s.pos[0], s.pos[1], s.heading, s.t / self.layout.horizon], dtype=np.float64)

    def _info(self) -> dict[str, Any]:
        return {"t": self._state.t, "success": self._state.success, "layout_seed": self.layout.seed}

    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[FloatArray, dict[str, Any]]:
        """Start an episode on the layout of ``seed`` (or a fresh seed drawn from ``np_random``)."""
        super().reset(seed=seed)
        layout_seed = seed if seed is not None else int(self.np_random.integers(_SEED_RANGE))
        self._state = self.sim.reset(layout_seed)
        return self._obs(), self._info()

    def step(self, action: Any) -> tuple[FloatArray, float, bool, bool, dict[str, Any]]:
        """Apply one action (a0, a1) (docs/tasks.md §1)."""
        self._state, reward, terminated, truncated, extra = self.sim.step(self._state, action)
        info = self._info()
        info["moved"] = extra["moved"]
        return self._obs(), reward, terminated, truncated, info

    def get_state(self) -> NavState:
        """Snapshot of the episode (immutable, so it can be kept and restored any number of times)."""
        return self._state

    def set_state(self, state: NavState) -> None:
        """Restore a snapshot taken with :meth:`get_state` on the same layout."""
        if not isinstance(state, NavState):
            raise TypeError(f"state must be a NavState, got {type(state).__name__}")
        self._state = state

    def render(self) -> np.ndarray | None:
        """The 80x60 top-down RGB frame (uint8, shape (60, 80, 3)) in "rgb_array" mode, else None."""
        if self.render_mode != "rgb_array":
            return None
        from lap3.envs.nav.render import render_frames  # written separately; imported lazily

        frames = render_frames(self.layout, self._state.pos[None, :], np.array([self._state.heading]))
        return np.asarray(frames[0])


def register_envs() -> None:
    """Register "lap3/<task>-v0" for each navigation task (idempotent)."""
    for task in ALL_TASKS:
        env_id = f"lap3/{task}-v0"
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point="lap3.envs.nav.gym_env:NavEnv", kwargs={"task": task})


register_envs()
