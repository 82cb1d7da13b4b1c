"""MiniGrid planning tasks (docs/tasks.md §8) on Farama's ``minigrid`` package, with the LaP³ authors'
changes.

The environments are the package's own classes (``DoorKeyEnv``, ``KeyCorridorEnv``, ``MultiRoomEnv``);
the modifications are applied by a subclass built on top of each of them (:func:`make_env`), never by a
fork:

* **observation**: the full grid, symbolic, ``(W, H, 3)`` uint8 as in ``Grid.encode`` with the agent's
  cell set to ``(OBJECT_TO_IDX["agent"], COLOR_TO_IDX["red"], agent_dir)`` (like ``FullyObsWrapper``);
* **goal reward** exactly 1 (no ``1 - 0.9 t / T`` time decay);
* **timeout reward** ``-(squared grid distance from the agent to the target)``, the target being the
  goal square (DoorKey, MultiRoom) or the ball (KeyCorridor), given on the step that reaches the
  episode length when the task was not completed on that step;
* **balls cannot be picked up**: a ``pickup`` facing a ball leaves the ball where it is (docs/tasks.md §8).
  This is the modification that changes what "success" means: KeyCorridor's mission ("pick up the
  ball") can no longer be completed, every episode runs to the timeout and its return is the
  shaped ``-d^2`` (at best -1, next to the ball; table 13's KeyCorridor values are negative for that
  reason).  Success is therefore reported as "ended next to the ball" (``d^2 <= 1``, where a
  pickup would have completed the package's task).  In DoorKey and MultiRoom success = "stepped onto
  the goal", as in the package;
* **episode lengths**: DoorKey 5·size² (6×6: 180, 8×8: 320), KeyCorridor 20·room_size² (180),
  MultiRoom 20·rooms (N4-S5: 80, N6: 120).

Success is reported separately from return: a successful episode's return is exactly 1, a failed
one's is ``-d²`` with ``d`` the agent's final distance to the target.

Actions are continuous: each step's action is ``argmax`` over 6 real logits, in the package's order
(left, right, forward, pickup, drop, toggle); ``done`` (6) is never produced.

:func:`snapshot` / :func:`restore` copy exactly the mutable episode state (the grid's cell list, every
non-wall object's attributes — door open/locked, key positions, box contents —, the carried object,
agent position/direction, step count and the RNG state), so that a rollout from a restored snapshot is
identical to a fresh run of the same actions, at any time step (re-seeding and resetting, as the
authors did, is only right at t = 0).  Objects keep their identity, so references such as
``KeyCorridorEnv.obj`` stay valid.

``minigrid`` is an optional dependency (extra ``lap3[minigrid]``); it is imported only when a task is
built, so ``import lap3`` works without it.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any, cast

import numpy as np

N_LOGITS = 6
#: action indices of ``minigrid.core.actions.Actions``
LEFT, RIGHT, FORWARD, PICKUP, DROP, TOGGLE, DONE = range(7)
FRAME_EVERY = 10


@dataclass(frozen=True)
class TaskSpec:
    """One planning task: the ``minigrid`` class, its constructor arguments and the episode length."""

    name: str
    env_id: str | None  # the registered gymnasium id this corresponds to (None: not registered)
    cls_name: str  # class in ``minigrid.envs``
    kwargs: tuple[tuple[str, Any], ...]
    max_steps: int
    target: str  # "goal" or "ball"


TASKS: dict[str, TaskSpec] = {
    t.name: t
    for t in (
        TaskSpec("DoorKey-6x6", "MiniGrid-DoorKey-6x6-v0", "DoorKeyEnv", (("size", 6),), 5 * 6**2, "goal"),
        TaskSpec("DoorKey-8x8", "MiniGrid-DoorKey-8x8-v0", "DoorKeyEnv", (("size", 8),), 5 * 8**2, "goal"),
        TaskSpec(
            "KeyCorridorS3R3",
            "MiniGrid-KeyCorridorS3R3-v0",
            "KeyCorridorEnv",
            (("room_size", 3), ("num_rows", 3)),
            20 * 3**2,
            "ball",
        ),
        # no registered id: constructed from KeyCorridorEnv(num_rows=4, room_size=3)
        TaskSpec(
            "KeyCorridorS3R4", None, "KeyCorridorEnv", (("room_size", 3), ("num_rows", 4)), 20 * 3**2, "ball"
        ),
        # v1 is the four-room configuration (the package keeps v0 misconfigured with 6 rooms)
        TaskSpec(
            "MultiRoom-N4-S5",
            "MiniGrid-MultiRoom-N4-S5-v1",
            "MultiRoomEnv",
            (("minNumRooms", 4), ("maxNumRooms", 4), ("maxRoomSize", 5)),
            20 * 4,
            "goal",
        ),
        TaskSpec(
            "MultiRoom-N6",
            "MiniGrid-MultiRoom-N6-v0",
            "MultiRoomEnv",
            (("minNumRooms", 6), ("maxNumRooms", 6)),
            20 * 6,
            "goal",
        ),
    )
}


def _require_minigrid() -> Any:
    try:
        import minigrid.envs
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError("MiniGrid tasks need the 'minigrid' package: pip install 'lap3[minigrid]'") from exc
    return minigrid.envs


@functools.cache
def _modified_class(base: Any) -> Any:
    """Subclass of a ``minigrid`` environment class applying the LaP³ modifications."""
    from gymnasium import spaces
    from minigrid.core.constants import COLOR_TO_IDX, OBJECT_TO_IDX

    agent_idx = OBJECT_TO_IDX["agent"]
    red_idx = COLOR_TO_IDX["red"]
    empty = (OBJECT_TO_IDX["empty"], 0, 0)

    class Modified(base):
        target_kind: str = "goal"

        def __init__(self, *args: Any, target: str = "goal", **kwargs: Any) -> None:
            super().__init__(*args, **kwargs)
            self.target_kind = target
            self.fast_obs = False  # when True, step/reset return None instead of the observation
            self.target_pos: tuple[int, int] = (-1, -1)
            mission_space = cast(Any, self).observation_space["mission"]
            self.observation_space = spaces.Dict(
                {
                    "image": spaces.Box(0, 255, (self.width, self.height, 3), dtype=np.uint8),
                    "direction": spaces.Discrete(4),
                    "mission": mission_space,
                }
            )

        def _reward(self) -> float:
            return 1.0

        def full_grid(self) -> np.ndarray:
            """Full-grid symbolic observation (W, H, 3) with the agent's cell marked."""
            # same as ``self.grid.encode()`` (asserted in the tests), without its per-cell numpy writes
            codes = [empty if c is None else c.encode() for c in self.grid.grid]
            img = np.array(codes, dtype=np.uint8).reshape(self.height, self.width, 3)
            img = np.ascontiguousarray(img.transpose(1, 0, 2))
            x, y = self.agent_pos
            img[x, y] = (agent_idx, red_idx, self.agent_dir)
            return img

        def gen_obs(self) -> Any:
            if self.fast_obs:
                return None
            return {"image": self.full_grid(), "direction": self.agent_dir, "mission": self.mission}

        def _find_target(self) -> tuple[int, int]:
            if self.target_kind == "ball":
                pos = self.obj.cur_pos
                return int(pos[0]), int(pos[1])
            for i, cell in enumerate(self.grid.grid):
                if cell is not None and cell.type == "goal":
                    return i % self.width, i // self.width
            raise RuntimeError("no goal square in the grid")

        def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> Any:
            obs, info = super().reset(seed=seed, options=options)
            self.target_pos = self._find_target()
            return obs, info

        def sq_dist_to_target(self) -> int:
            x, y = self.agent_pos
            return int((int(x) - self.target_pos[0]) ** 2 + (int(y) - self.target_pos[1]) ** 2)

        def step(self, action: Any) -> Any:
            a = int(action)
            if a == PICKUP:
                fx, fy = self.front_pos
                fwd = self.grid.get(int(fx), int(fy))
                if fwd is not None and fwd.type == "ball":
                    a = DONE  # balls cannot be picked up: the step is a no-op for the world
            obs, reward, terminated, truncated, info = super().step(a)
            if self.target_kind == "ball":  # the episode always runs to the timeout
                success = bool(truncated and self.sq_dist_to_target() <= 1)
            else:
                success = bool(terminated and reward == 1.0)
            if truncated and not (terminated and reward == 1.0):
                reward = -float(self.sq_dist_to_target())
            info["success"] = success
            return obs, float(reward), terminated, truncated, info

    Modified.__name__ = Modified.__qualname__ = f"LaP3{base.__name__}"
    return Modified


def make_env(task: str | TaskSpec) -> Any:
    """A modified ``minigrid`` environment for ``task`` (call ``reset(seed=...)`` before use)."""
    spec = TASKS[task] if isinstance(task, str) else task
    envs = _require_minigrid()
    cls = _modified_class(getattr(envs, spec.cls_name))
    return cls(**dict(spec.kwargs), max_steps=spec.max_steps, target=spec.target)


def logits_to_actions(logits: np.ndarray) -> np.ndarray:
    """``(..., 6)`` real logits -> integer actions in 0..5 (argmax; ties go to the lowest index)."""
    logits = np.asarray(logits)
    if logits.shape[-1] != N_LOGITS:
        raise ValueError(f"last axis must have {N_LOGITS} logits, got shape {logits.shape}")
    return np.argmax(logits, axis=-1)


# --------------------------------------------------------------------------- snapshot / restore


@dataclass(frozen=True)
class MiniGridState:
    cells: list[Any]  # the grid's cell list (object references)
    objects: list[tuple[Any, dict[str, Any]]]  # (object, copy of its attributes), walls excluded
    carrying: Any
    agent_pos: Any
    agent_dir: int
    step_count: int
    rng_state: dict[str, Any] | None


def snapshot(env: Any) -> MiniGridState:
    """Exact copy of the mutable episode state of a (reset) MiniGrid environment."""
    e = env.unwrapped
    cells = list(e.grid.grid)
    objs = [(o, o.__dict__.copy()) for o in cells if o is not None and o.type != "wall"]
    carrying = e.carrying
    if carrying is not None:
        objs.append((carrying, carrying.__dict__.copy()))
    pos = e.agent_pos
    if isinstance(pos, np.ndarray):
        pos = pos.copy()
    rng = e._np_random
    return MiniGridState(
        cells=cells,
        objects=objs,
        carrying=carrying,
        agent_pos=pos,
        agent_dir=e.agent_dir,
        step_count=e.step_count,
        rng_state=None if rng is None else rng.bit_generator.state,
    )


def restore(env: Any, state: MiniGridState) -> None:
    """Put ``env`` back into ``state`` (taken by :func:`snapshot` on the same environment episode)."""
    e = env.unwrapped
    e.grid.grid[:] = state.cells
    for obj, attrs in state.objects:
        obj.__dict__.update(attrs)
    e.carrying = state.carrying
    pos = state.agent_pos
    e.agent_pos = pos.copy() if isinstance(pos, np.ndarray) else pos
    e.agent_dir = state.agent_dir
    e.step_count = state.step_count
    if state.rng_state is not None:
        e._np_random.bit_generator.state = state.rng_state


# --------------------------------------------------------------------------- frames


class FrameEncoder:
    """Full-grid frames of one episode, re-encoding only the cells that can change.

    ``full_grid()`` encodes every cell in Python (most of a MultiRoom rollout's time: 625 cells per
    frame). Walls never change, so the encoder keeps the episode start's frame without its
    non-wall objects and, per frame, writes back those few objects (doors, keys, balls, goals) at
    their current cells and marks the agent. Objects that can be picked up are placed by their
    ``cur_pos`` (which ``minigrid`` keeps: (-1, -1) while carried, the cell after a drop); the others
    never move. Boxes (which replace themselves when toggled) fall back to ``full_grid()``. Build it
    right after a reset or restore to the state whose frames it encodes; the tests check it equals
    ``full_grid()`` along random rollouts of every task.
    """

    def __init__(self, env: Any) -> None:
        from minigrid.core.constants import COLOR_TO_IDX, OBJECT_TO_IDX

        e = self.env = env.unwrapped
        self._agent = (OBJECT_TO_IDX["agent"], COLOR_TO_IDX["red"])
        empty = (OBJECT_TO_IDX["empty"], 0, 0)
        self.fallback = False
        base = e.full_grid()
        ax, ay = e.agent_pos
        base[ax, ay] = empty  # what is under the agent is a non-wall object (written back) or empty
        self.items: list[tuple[Any, tuple[int, int] | None]] = []
        for i, c in enumerate(e.grid.grid):
            if c is None or c.type == "wall":
                continue
            x, y = i % e.width, i // e.width
            base[x, y] = empty
            movable = bool(c.can_pickup())
            if c.type == "box" or (movable and (c.cur_pos is None or tuple(c.cur_pos) != (x, y))):
                self.fallback = True
            self.items.append((c, None if movable else (x, y)))
        if e.carrying is not None:
            self.fallback |= e.carrying.type == "box"
            self.items.append((e.carrying, None))
        self.base = base

    def frame(self) -> np.ndarray:
        """The environment's current full-grid frame (W, H, 3), equal to ``full_grid()``."""
        e = self.env
        if self.fallback:
            return np.asarray(e.full_grid())
        img = self.base.copy()
        carrying = e.carrying
        for obj, pos in self.items:
            if pos is None:
                if obj is carrying:
                    continue
                x, y = int(obj.cur_pos[0]), int(obj.cur_pos[1])
            else:
                x, y = pos
            img[x, y] = obj.encode()
        x, y = e.agent_pos
        img[x, y] = (*self._agent, e.agent_dir)
        return img


# --------------------------------------------------------------------------- batched rollouts


@dataclass
class RolloutResult:
    returns: np.ndarray  # (B,) float: sum of rewards
    success: np.ndarray  # (B,) bool: goal reached / ended next to the ball (module docstring)
    frames: np.ndarray  # (B, H // 10, W, H_grid, 3) uint8: full grid after steps 10, 20, ...; 0 after the end
    start_frame: np.ndarray  # (W, H_grid, 3) uint8: the full grid at t = 0 (a reference for the CNN)
    lengths: np.ndarray  # (B,) int: steps actually taken
    steps: int  # total environment steps simulated


def rollout_logits(
    task: str | TaskSpec,
    seed: int,
    logits: np.ndarray,
    *,
    env: Any = None,
    frame_every: int = FRAME_EVERY,
) -> RolloutResult:
    """Run ``B`` candidate action sequences ``(B, H, 6)`` (logits) from the episode ``seed``'s start.

    The environment is reset once; each candidate starts from a restored snapshot of that initial
    state.  ``H`` may be shorter than the episode length; the end of the actions then counts as the
    timeout (reward ``-d²`` unless the task was completed).  Pass ``env`` (from :func:`make_env`, for
    the same task) to reuse an environment across calls.
    """
    spec = TASKS[task] if isinstance(task, str) else task
    logits = np.asarray(logits, dtype=float)
    if logits.ndim != 3:
        raise ValueError(f"logits must be (B, H, 6), got {logits.shape}")
    n_cand, horizon, _ = logits.shape
    if horizon > spec.max_steps:
        raise ValueError(f"horizon {horizon} exceeds the episode length {spec.max_steps} of {spec.name}")
    actions = logits_to_actions(logits).tolist()
    if env is None:
        env = make_env(spec)
    e = env.unwrapped
    e.fast_obs = True
    try:
        e.reset(seed=seed)
        s0 = snapshot(e)
        enc = FrameEncoder(e)
        start_frame = enc.frame()
        n_frames = horizon // frame_every
        frames = np.zeros((n_cand, n_frames, e.width, e.height, 3), dtype=np.uint8)
        returns = np.zeros(n_cand)
        success = np.zeros(n_cand, dtype=bool)
        lengths = np.zeros(n_cand, dtype=np.int64)
        total = 0
        for b in range(n_cand):
            restore(e, s0)
            ret = 0.0
            t = 0
            done = False
            for t, a in enumerate(actions[b], start=1):
                _, r, term, trunc, info = e.step(a)
                ret += r
                if t % frame_every == 0:
                    frames[b, t // frame_every - 1] = enc.frame()
                if term or trunc:
                    success[b] = info["success"]
                    done = True
                    break
            if not done:
                d2 = e.sq_dist_to_target()
                ret -= d2
                success[b] = e.target_kind == "ball" and d2 <= 1
            returns[b] = ret
            lengths[b] = t
            total += t
    finally:
        e.fast_obs = False
    return RolloutResult(returns=returns, success=success, frames=frames, start_frame=start_frame,
                         lengths=lengths, steps=total)
