"""Vectorised NumPy simulation of the navigation tasks (appendix H.1; docs/tasks.md §1-§5).

Rules (docs/tasks.md §1): an action (a0, a1) proposes (dx, dz) = s * (tanh(a1), tanh(a0)); if the agent
disc (radius 0.4) at the proposed position would intersect a wall rectangle or a box disc, the whole
step is rejected and the agent stays. Heading is only drawn: after a step it is
``atan2(a0, a1)``, the angle of (a1, a0) measured from +x towards +z, updated even when the move is
rejected; it starts at 0 (facing +x).

Time convention: ``t`` counts the steps taken. The step that takes the episode from t - 1 to t is
scored with that t, so reaching the goal on the first step earns 1 - 0.2 / T and on the last step
0.8 (appendix H.1: "down to a minimum of 0.8").

Rewards (all zero except the last, so the return equals the final reward):
    * MazeS3 / FourRooms: on reaching the goal (centre distance < r_box + r_agent + 1.1 s),
      1 - 0.2 t / T and the episode ends (terminated); else at t = T, -(centre distance to the goal)
      (truncated, as MiniWorld's time limit).
    * SelectObj: no early end; at t = T, -(distance to the closest box) + 1 if the agent is within 1
      unit of the far box (centre distances); success means this reward is positive.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from lap3.envs.nav.layouts import (
    AGENT_RADIUS,
    FloatArray,
    NavLayout,
    disc_hits,
    make_layout,
    wall_between,
)

BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int64]

# Rollouts of at most this many sequences step each one in Python floats (:meth:`NavSim._rollout_scalar`),
# bit-identical to the vectorised loop but free of NumPy's per-call overhead, which dominates at small B.
# Measured (MazeS3, H = 200, one core): 0.5-1 ms per sequence, against 15-30 ms per vectorised call for
# any B up to about 30. At B = 20 (the planners' usual batch) the scalar loop was 1.2-4.5x faster
# (39 vs 65 ms MazeS3, 14 vs 62 ms FourRooms), so batches up to 32 take it.
SCALAR_MAX_BATCH = 32


@dataclass(frozen=True, eq=False)
class NavState:
    """Immutable snapshot of an episode: restoring it is just reusing it.

    Attributes:
        pos: Agent centre (x, z), shape (2,), read-only.
        heading: Drawing orientation in radians (see the module docstring).
        t: Steps taken so far.
        done: Whether the episode has ended.
        success: Whether the goal was reached (SelectObj: decided at the end).
    """

    pos: FloatArray
    heading: float = 0.0
    t: int = 0
    done: bool = False
    success: bool = False

    def __post_init__(self) -> None:
        pos = np.array(self.pos, dtype=np.float64).reshape(2)
        pos.setflags(write=False)
        object.__setattr__(self, "pos", pos)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, NavState):
            return NotImplemented
        return (bool(np.array_equal(self.pos, other.pos)) and self.heading == other.heading
                and self.t == other.t and self.done == other.done and self.success == other.success)

    __hash__ = None  # type: ignore[assignment]


@dataclass(frozen=True, eq=False)
class Rollout:
    """Result of :meth:`NavSim.rollout` for B action sequences of H steps.

    Attributes:
        returns: Sum of rewards, shape (B,).
        success: Whether the goal was reached, (B,).
        done: Whether the episode ended within the rollout, (B,).
        end_t: Episode step count t after the last simulated step (the success step, T at a
            timeout, or start t + steps simulated), (B,).
        positions: Agent centre before the first action and after each action, (B, H+1, 2); held
            constant once the episode has ended.
        headings: Headings at the same instants, (B, H+1).
        alive: True where the entry is a state of the episode, the ending state included; False
            after an early end and for actions beyond the episode's remaining steps, (B, H+1).
        frame_steps: Indices into axis 1 at which frames are taken: 0, r, 2r, ... <= H, where r is
            ``record_every`` (docs/tasks.md §6: frames every 20 steps).
    """

    returns: FloatArray
    success: BoolArray
    done: BoolArray
    end_t: IntArray
    positions: FloatArray
    headings: FloatArray
    alive: BoolArray
    frame_steps: IntArray = field(default_factory=lambda: np.zeros(1, dtype=np.int64))

    @property
    def frame_positions(self) -> FloatArray:
        """Positions at :attr:`frame_steps`, (B, F, 2)."""
        return self.positions[:, self.frame_steps]

    def final_state(self, i: int) -> NavState:
        """The :class:`NavState` after rollout ``i``'s last simulated step."""
        last = int(np.flatnonzero(self.alive[i])[-1]) if self.alive[i].any() else 0
        return NavState(self.positions[i, last], float(self.headings[i, last]), int(self.end_t[i]),
                        bool(self.done[i]), bool(self.success[i]))


class NavSim:
    """Batched simulator of one navigation layout.

    Args:
        layout: The episode geometry from :func:`~lap3.envs.nav.layouts.make_layout`.
        strict: The strict success rule: reaching the goal's radius counts (and ends the
            episode) only with no wall between the agent's and the goal's centres
            (:func:`~lap3.envs.nav.layouts.wall_between`). False is the paper's rule (appendix
            H.1, and MiniWorld's), which also counts a goal seen through a wall.
    """

    def __init__(self, layout: NavLayout, strict: bool = False) -> None:
        self.strict = bool(strict)
        self._set_layout(layout)

    def _set_layout(self, layout: NavLayout) -> None:
        self.layout = layout
        self._walls = np.ascontiguousarray(layout.walls, dtype=np.float64)
        self._objects = np.ascontiguousarray(layout.goals, dtype=np.float64)
        # Python-float copies for the scalar stepper.
        self._wall_tuples: tuple[tuple[float, ...], ...] = tuple(map(tuple, self._walls.tolist()))
        self._object_tuples: tuple[tuple[float, ...], ...] = tuple(map(tuple, self._objects.tolist()))
        self._r_obj = layout.object_radius
        self._r_success = layout.success_radius

    @classmethod
    def from_task(cls, task: str, seed: int) -> NavSim:
        """Simulator of ``make_layout(task, seed)``."""
        return cls(make_layout(task, seed))

    def initial_state(self) -> NavState:
        """State at t = 0: the layout's start, heading 0."""
        return NavState(self.layout.start.copy())

    def reset(self, seed: int) -> NavState:
        """Switch to the layout of ``seed`` (same task) and return its initial state."""
        if seed != self.layout.seed:
            self._set_layout(make_layout(self.layout.task, seed))
        return self.initial_state()

    def snapshot(self, state: NavState) -> NavState:
        """Return a restorable snapshot (the state itself: it is immutable)."""
        return state

    def restore(self, snapshot: NavState) -> NavState:
        """Return the state to continue from (the snapshot itself)."""
        return snapshot

    def step(self, state: NavState, action: Any) -> tuple[NavState, float, bool, bool, dict[str, Any]]:
        """Advance one step (docs/tasks.md §1).

        Implemented as a rollout of one sequence of one action, so it agrees with :meth:`rollout`
        bit for bit.

        Args:
            state: Current state (not ended).
            action: Array-like of shape (2,): (a0, a1).

        Returns:
            (next state, reward, terminated, truncated, info); info holds "success" and "moved"
            (False when the step was rejected or the move was zero).

        Raises:
            ValueError: If the episode has ended or the action is malformed.
        """
        if state.done:
            raise ValueError("step called on an ended episode; reset first")
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (2,):
            raise ValueError(f"action must have shape (2,), got {a.shape}")
        ro = self.rollout(state, a.reshape(1, 1, 2), record_every=1)
        nxt = ro.final_state(0)
        reward = float(ro.returns[0])
        terminated = bool(nxt.success and self.layout.early_end)
        truncated = bool(nxt.done and not terminated)
        moved = not bool(np.array_equal(nxt.pos, state.pos))
        return nxt, reward, terminated, truncated, {"success": nxt.success, "moved": moved}

    def final_reward(self, pos: FloatArray) -> FloatArray:
        """Reward at the timeout for agent centres ``pos`` (B, 2) (appendix H.1; docs/tasks.md §2-§4)."""
        d = self._dists(pos)
        if self.layout.early_end:
            return -d[:, 0]
        far = np.where(d[:, 1] < 1.0, 1.0, 0.0)
        return -d.min(axis=1) + far

    def _dists(self, pos: FloatArray) -> FloatArray:
        dx = pos[:, 0:1] - self._objects[:, 0]
        dz = pos[:, 1:2] - self._objects[:, 1]
        out: FloatArray = np.sqrt(dx * dx + dz * dz)
        return out

    def rollout(self, state: NavState, actions: Any, record_every: int = 20,
                terminal_at_horizon: bool = False) -> Rollout:
        """Simulate B open-loop action sequences from ``state`` (docs/tasks.md §1), vectorised over B.

        Batches of at most :data:`SCALAR_MAX_BATCH` sequences run the same loop in Python floats
        (:meth:`_rollout_scalar`), with bit-identical results.

        At most ``T - state.t`` actions are used (the episode's remaining steps); extra ones are
        ignored. With fewer actions than that, the episode is still running at the end and no
        timeout reward is paid, so the result equals repeated :meth:`step` calls; set
        ``terminal_at_horizon`` to pay the timeout reward there instead (a receding-horizon
        surrogate).

        Args:
            state: Start state.
            actions: Array (B, H, 2) of raw actions (a0, a1); +-inf allowed, NaN is not.
            record_every: Frame spacing r for :attr:`Rollout.frame_steps`.
            terminal_at_horizon: Score unfinished rollouts with the timeout reward.

        Returns:
            The :class:`Rollout`.

        Raises:
            ValueError: For a wrong shape, NaN actions or ``record_every < 1``.
        """
        a = np.asarray(actions, dtype=np.float64)
        if a.ndim != 3 or a.shape[2] != 2:
            raise ValueError(f"actions must have shape (B, H, 2), got {a.shape}")
        if np.isnan(a).any():
            raise ValueError("actions contain NaN")
        if isinstance(record_every, bool) or not isinstance(record_every, int | np.integer) \
                or record_every < 1:
            raise ValueError(f"record_every must be a positive int, got {record_every!r}")
        B, H, _ = a.shape
        T = self.layout.horizon
        n = 0 if state.done else max(0, min(H, T - state.t))
        s = self.layout.step_size

        # Precompute moves and headings for all steps at once.
        th = np.tanh(a[:, :n])
        move = np.empty((B, n, 2))
        move[..., 0] = s * th[..., 1]  # dx = s tanh(a1)
        move[..., 1] = s * th[..., 0]  # dz = s tanh(a0)
        head = np.arctan2(a[:, :n, 0], a[:, :n, 1])
        frame_steps = np.arange(0, H + 1, int(record_every), dtype=np.int64)
        if B <= SCALAR_MAX_BATCH:
            return self._rollout_scalar(state, move, head, H, terminal_at_horizon, frame_steps)

        positions = np.empty((B, H + 1, 2))
        headings = np.empty((B, H + 1))
        alive = np.zeros((B, H + 1), dtype=bool)
        pos = np.broadcast_to(state.pos, (B, 2)).copy()
        hd = np.full(B, float(state.heading))
        positions[:, 0] = pos
        headings[:, 0] = hd
        alive[:, 0] = not state.done
        running = np.full(B, not state.done)
        success = np.full(B, bool(state.success))
        returns = np.zeros(B)
        end_t = np.full(B, state.t, dtype=np.int64)
        r2 = self._r_success * self._r_success
        for k in range(n):
            t = state.t + k + 1
            prop = pos + move[:, k]
            ok = running & ~disc_hits(prop, self._walls, self._objects, self._r_obj)
            pos = np.where(ok[:, None], prop, pos)
            hd = np.where(running, head[:, k], hd)
            positions[:, k + 1] = pos
            headings[:, k + 1] = hd
            alive[:, k + 1] = running
            end_t[running] = t
            if self.layout.early_end:
                dx = pos[:, 0] - self._objects[0, 0]
                dz = pos[:, 1] - self._objects[0, 1]
                hit = running & (dx * dx + dz * dz < r2)
                if self.strict and hit.any():
                    hit[hit] = ~wall_between(pos[hit], self._objects[0], self._walls)
                if hit.any():
                    returns[hit] += 1.0 - 0.2 * t / T
                    success |= hit
                    running &= ~hit
            if t == T and running.any():
                fr = self.final_reward(pos)
                returns[running] += fr[running]
                if not self.layout.early_end:
                    success[running] = fr[running] > 0.0
                running[:] = False
        if terminal_at_horizon and running.any():
            fr = self.final_reward(pos)
            returns[running] += fr[running]
        done = ~running
        if n < H:
            positions[:, n + 1:] = positions[:, n: n + 1]
            headings[:, n + 1:] = headings[:, n: n + 1]
        return Rollout(returns, success, done, end_t, positions, headings, alive, frame_steps)

    def _rollout_scalar(self, state: NavState, move: FloatArray, head: FloatArray, H: int,
                        terminal_at_horizon: bool, frame_steps: IntArray) -> Rollout:
        """The loop of :meth:`rollout` in Python floats, one sequence at a time (small B).

        Bit-identical to the vectorised loop: every float expression keeps its NumPy counterpart's
        operations and order (IEEE-754 double arithmetic either way); ``tanh`` and ``arctan2`` come
        precomputed from NumPy (``move``, ``head``: (B, n, 2), (B, n)); the strict rule and the
        timeout reward call the same NumPy functions, on the rare steps that need them.
        """
        B, n = head.shape
        T = self.layout.horizon
        early_end, strict = self.layout.early_end, self.strict
        walls, objects = self._wall_tuples, self._object_tuples
        radius = AGENT_RADIUS
        rad2 = radius * radius  # as disc_hits
        obj2 = (radius + self._r_obj) ** 2
        r2 = self._r_success * self._r_success
        gx, gz = objects[0] if early_end and objects else (0.0, 0.0)
        x0, z0 = state.pos.tolist()
        h0 = float(state.heading)
        positions = np.empty((B, H + 1, 2))
        headings = np.empty((B, H + 1))
        alive = np.zeros((B, H + 1), dtype=bool)
        returns = np.zeros(B)
        success = np.full(B, bool(state.success))
        done = np.full(B, bool(state.done))
        end_t = np.full(B, state.t, dtype=np.int64)
        for b, (mv, hb) in enumerate(zip(move.tolist(), head.tolist(), strict=True)):
            x, z, hd = x0, z0, h0
            xs, zs, hs = [x], [z], [hd]
            running, succ, ret, t = not state.done, bool(state.success), 0.0, state.t
            for (mx, mz), hk in zip(mv, hb, strict=True):
                if not running:
                    break
                t += 1
                px = x + mx
                pz = z + mz
                hit = False
                for w0, w1, w2, w3 in walls:
                    # disc_hits: dx = max(max(w0 - px, px - w2), 0), dz alike, hit if dx*dx + dz*dz
                    # < rad2. A term >= radius makes dx (dz) >= radius, so the (monotonically
                    # rounded) sum is >= rad2: skipping such walls early changes no result.
                    ax = w0 - px
                    if ax >= radius:
                        continue
                    bx = px - w2
                    if bx >= radius:
                        continue
                    az = w1 - pz
                    if az >= radius:
                        continue
                    bz = pz - w3
                    if bz >= radius:
                        continue
                    dx = ax if ax >= bx else bx
                    dx = dx if dx >= 0.0 else 0.0
                    dz = az if az >= bz else bz
                    dz = dz if dz >= 0.0 else 0.0
                    if dx * dx + dz * dz < rad2:
                        hit = True
                        break
                if not hit:
                    for ox0, oz0 in objects:
                        ox = px - ox0
                        oz = pz - oz0
                        if ox * ox + oz * oz < obj2:
                            hit = True
                            break
                if not hit:
                    x, z = px, pz
                hd = hk
                xs.append(x)
                zs.append(z)
                hs.append(hd)
                if early_end:
                    dx = x - gx
                    dz = z - gz
                    if dx * dx + dz * dz < r2 and not (
                            strict and wall_between(np.array([[x, z]]), self._objects[0], self._walls)[0]):
                        ret += 1.0 - 0.2 * t / T
                        succ, running = True, False
                if t == T and running:
                    fr = float(self.final_reward(np.array([[x, z]]))[0])
                    ret += fr
                    if not early_end:
                        succ = fr > 0.0
                    running = False
            if terminal_at_horizon and running:
                ret += float(self.final_reward(np.array([[x, z]]))[0])
            m = len(xs)  # states of the episode: the start (if running) and one per step taken
            positions[b, :m, 0] = xs
            positions[b, :m, 1] = zs
            positions[b, m:] = (x, z)
            headings[b, :m] = hs
            headings[b, m:] = hd
            alive[b, :m] = not state.done
            returns[b] = ret
            success[b] = succ
            done[b] = not running
            end_t[b] = t
        return Rollout(returns, success, done, end_t, positions, headings, alive, frame_steps)
