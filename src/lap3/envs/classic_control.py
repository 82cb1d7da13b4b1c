"""Gymnasium's classic-control pendulum and a continuous acrobot as planning simulators, in numpy,
vectorised over a batch of rollouts (appendix C, table 3; docs/tasks.md §12).

Both have the interface of :class:`lap3.envs.mujoco_sim.MujocoSim` (see
:class:`lap3.envs.control_sims.ControlSim`). A state is a small float array, so snapshots are
exact copies; rollouts step all B sequences at once (a Python loop over the H steps only).

* :class:`PendulumSim`: Gymnasium's Pendulum-v1 (g = 10): its dynamics, its reward
  ``-(angle^2 + 0.1 thdot^2 + 0.001 u^2)`` (at most 0; the paper's pendulum returns are positive,
  so its reward is not this one) and its 200-step episodes.
* :class:`AcrobotSim`: Gymnasium's Acrobot-v1 dynamics (book equations, RK4 over dt = 0.2, the
  same constants, angle wrapping and velocity bounds) with a continuous torque in [-1, 1]
  instead of the three torques -1, 0, +1; reward per step the height of the tip after it,
  ``-cos(theta1) - cos(theta1 + theta2)`` in [-2, 2]; no termination; 200-step episodes; reset
  like Acrobot-v1 (the state uniform in [-0.1, 0.1]).

Observations are Gymnasium's formulas in float64 (Gymnasium rounds them to float32).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from lap3.envs.control_sims import feature_steps
from lap3.space import FloatArray


class _NumpySim:
    """Shared machinery: states are (state_size,) arrays, batches (state_size, B)."""

    name: str
    state_size: int
    obs_dim: int
    episode_steps: int
    action_dim = 1
    action_low: FloatArray
    action_high: FloatArray

    def __init__(self, seed: int = 0, threads: int = 1) -> None:
        if isinstance(threads, bool) or not isinstance(threads, int | np.integer) or threads < 1:
            raise ValueError(f"threads: expected a positive integer, got {threads!r}")
        self.threads = int(threads)  # accepted for the common interface; numpy needs none
        self._s = np.zeros(self.state_size)
        self.reset(seed)

    # the task: initial state, one vectorised step, observation
    def _initial(self, rng: np.random.Generator) -> FloatArray:
        raise NotImplementedError

    def _step(self, s: FloatArray, u: FloatArray) -> tuple[FloatArray, FloatArray]:
        """States (state_size, B) and clipped torques (B,) -> next states, rewards (B,)."""
        raise NotImplementedError

    def _obs(self, s: FloatArray) -> FloatArray:
        raise NotImplementedError

    def reset(self, seed: int) -> None:
        """Put the simulator at the state Gymnasium's ``env.reset(seed=seed)`` gives."""
        self._s = np.asarray(self._initial(np.random.default_rng(int(seed))), dtype=float)

    def snapshot(self) -> FloatArray:
        """The current state (a new array)."""
        return self._s.copy()

    def restore(self, state: FloatArray) -> None:
        """Set the simulator to ``state`` from :meth:`snapshot`."""
        state = np.asarray(state, dtype=float)
        if state.shape != (self.state_size,):
            raise ValueError(f"state: expected shape ({self.state_size},), got {state.shape}")
        self._s = state.copy()

    def observation(self) -> FloatArray:
        """Gymnasium's observation of the current state (float64), (obs_dim,)."""
        return self._obs(self._s)

    def _clip(self, a: Any, name: str, ndim: int) -> FloatArray:
        a = np.asarray(a, dtype=float)
        if a.ndim != ndim or a.shape[-1] != self.action_dim:
            want = "(B, H, 1)" if ndim == 3 else "(1,)"
            raise ValueError(f"{name}: expected shape {want}, got {a.shape}")
        if not np.isfinite(a).all():
            raise ValueError(f"{name}: expected finite values")
        return np.clip(a, self.action_low, self.action_high)

    def step(self, action: FloatArray) -> tuple[float, bool]:
        """One step with ``action`` (1,) clipped to the bounds: (reward, terminated=False)."""
        u = self._clip(action, "action", 1)
        s, r = self._step(self._s[:, None], u)
        self._s = s[:, 0]
        return float(r[0]), False

    def rollout(self, state: FloatArray, actions: FloatArray, features: bool = False) -> Any:
        """Returns (B,) of the B action sequences ``actions`` (B, H, 1) from ``state``, actions
        clipped. The simulator stays at ``state``. With ``features``: ``(returns, feats)``,
        feats (B, k) the states after the steps of
        :func:`lap3.envs.control_sims.feature_steps`, concatenated."""
        A = self._clip(actions, "actions", 3)
        self.restore(state)
        s = np.repeat(self._s[:, None], A.shape[0], axis=1)
        total = np.zeros(A.shape[0])
        keep = set(feature_steps(A.shape[1])) if features and A.shape[1] else set()
        feats = []
        for t in range(A.shape[1]):
            s, r = self._step(s, A[:, t, 0])
            total += r
            if t in keep:
                feats.append(s.T.copy())
        if not features:
            return total
        return total, (np.concatenate(feats, axis=1) if feats else np.zeros((A.shape[0], 0)))

    def obs_termination(self, obs: FloatArray) -> np.ndarray:
        """All False: the task never terminates."""
        obs = np.asarray(obs, dtype=float)
        if obs.ndim != 2 or obs.shape[1] != self.obs_dim:
            raise ValueError(f"obs: expected shape (N, {self.obs_dim}), got {obs.shape}")
        return np.zeros(len(obs), dtype=bool)


class PendulumSim(_NumpySim):
    """Gymnasium's Pendulum-v1; state ``(theta, thetadot)``, torque in [-2, 2]."""

    name, state_size, obs_dim, episode_steps = "pendulum", 2, 3, 200
    action_low, action_high = np.array([-2.0]), np.array([2.0])
    g, m, length, dt, max_speed = 10.0, 1.0, 1.0, 0.05, 8.0

    def _initial(self, rng: np.random.Generator) -> FloatArray:
        high = np.array([np.pi, 1.0])
        return rng.uniform(low=-high, high=high)

    def _step(self, s: FloatArray, u: FloatArray) -> tuple[FloatArray, FloatArray]:
        th, thdot = s
        g, m, l, dt = self.g, self.m, self.length, self.dt  # noqa: E741 (Gymnasium's names)
        angle = ((th + np.pi) % (2 * np.pi)) - np.pi
        costs = angle**2 + 0.1 * thdot**2 + 0.001 * (u**2)
        newthdot = thdot + (3 * g / (2 * l) * np.sin(th) + 3.0 / (m * l**2) * u) * dt
        newthdot = np.clip(newthdot, -self.max_speed, self.max_speed)
        newth = th + newthdot * dt
        return np.stack([newth, newthdot]), -costs

    def _obs(self, s: FloatArray) -> FloatArray:
        return np.array([np.cos(s[0]), np.sin(s[0]), s[1]])


class AcrobotSim(_NumpySim):
    """Acrobot-v1's dynamics with a continuous torque in [-1, 1]; state
    ``(theta1, theta2, dtheta1, dtheta2)``; reward the tip's height after the step."""

    name, state_size, obs_dim, episode_steps = "acrobot", 4, 6, 200
    action_low, action_high = np.array([-1.0]), np.array([1.0])
    dt = 0.2
    m1 = m2 = l1 = 1.0
    lc1 = lc2 = 0.5
    I1 = I2 = 1.0
    max_vel1, max_vel2 = 4 * np.pi, 9 * np.pi

    def _initial(self, rng: np.random.Generator) -> FloatArray:
        return rng.uniform(low=-0.1, high=0.1, size=(4,)).astype(np.float32)

    def _dsdt(self, y: FloatArray, a: FloatArray) -> FloatArray:
        """Acrobot-v1's ``_dsdt`` (the book's equations) for states (4, B) and torques (B,)."""
        m1, m2, l1, lc1, lc2, I1, I2, g = (self.m1, self.m2, self.l1, self.lc1, self.lc2,
                                           self.I1, self.I2, 9.8)
        theta1, theta2, dtheta1, dtheta2 = y
        d1 = m1 * lc1**2 + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2 * np.cos(theta2)) + I1 + I2
        d2 = m2 * (lc2**2 + l1 * lc2 * np.cos(theta2)) + I2
        phi2 = m2 * lc2 * g * np.cos(theta1 + theta2 - np.pi / 2.0)
        phi1 = (-m2 * l1 * lc2 * dtheta2**2 * np.sin(theta2)
                - 2 * m2 * l1 * lc2 * dtheta2 * dtheta1 * np.sin(theta2)
                + (m1 * lc1 + m2 * l1) * g * np.cos(theta1 - np.pi / 2) + phi2)
        ddtheta2 = ((a + d2 / d1 * phi1 - m2 * l1 * lc2 * dtheta1**2 * np.sin(theta2) - phi2)
                    / (m2 * lc2**2 + I2 - d2**2 / d1))
        ddtheta1 = -(d2 * ddtheta2 + phi1) / d1
        return np.stack([dtheta1, dtheta2, ddtheta1, ddtheta2])

    def _step(self, s: FloatArray, u: FloatArray) -> tuple[FloatArray, FloatArray]:
        dt = self.dt
        dt2 = dt / 2.0
        k1 = self._dsdt(s, u)  # Acrobot-v1's rk4 over [0, dt], one step
        k2 = self._dsdt(s + dt2 * k1, u)
        k3 = self._dsdt(s + dt2 * k2, u)
        k4 = self._dsdt(s + dt * k3, u)
        ns = s + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        for i in (0, 1):  # wrap to [-pi, pi] by whole turns, as Acrobot-v1's wrap
            for over, turn in ((lambda x: x > np.pi, -2 * np.pi), (lambda x: x < -np.pi, 2 * np.pi)):
                while (mask := over(ns[i])).any():
                    ns[i] = np.where(mask, ns[i] + turn, ns[i])
        ns[2] = np.minimum(np.maximum(ns[2], -self.max_vel1), self.max_vel1)
        ns[3] = np.minimum(np.maximum(ns[3], -self.max_vel2), self.max_vel2)
        return ns, -np.cos(ns[0]) - np.cos(ns[1] + ns[0])

    def _obs(self, s: FloatArray) -> FloatArray:
        return np.array([np.cos(s[0]), np.sin(s[0]), np.cos(s[1]), np.sin(s[1]), s[2], s[3]])
