"""Compact state latents for MiniGrid episodes: where the agent went and what it changed.

Next to the random 3-D CNN of the paper (:mod:`lap3.latents.grid_cnn`, docs/tasks.md §8), which
compresses whole frames, this latent keeps only what a MiniGrid task's progress consists of. For
each of a rollout's frames (every 10 steps, as :func:`lap3.envs.minigrid_tasks.rollout_logits`
records them) it takes four numbers:

* the agent's column and row, divided by the grid's width and height;
* the fraction of the start's keys no longer on the grid (picked up);
* the fraction of the start's closed or locked doors that are open (a door the agent stands in
  is open: the frame shows the agent there, not the door).

A frame after the episode's end (all zeros) repeats the last live frame's numbers, or the start's
when the episode ended before its first frame. The result is a plain function of the frames, so
the partition (Algorithm 2) separates rollouts that fetched the key or opened a door from those
that did not, even where the return (the negative squared distance to the target) ranks them the
other way. Not part of the paper: a lap3 option (``latent="state"`` of
:class:`lap3.tasks.minigrid.MiniGridObjective`), measured in README's MiniGrid section.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

AGENT, DOOR, KEY = 10, 4, 5
"""``minigrid.core.constants.OBJECT_TO_IDX`` of the agent, a door and a key."""
DOOR_OPEN = 0
"""``minigrid.core.constants.STATE_TO_IDX["open"]``."""
N_PER_FRAME = 4
N_PROGRESS = 4
"""Columns of :func:`grid_progress_features`."""


def _frame_numbers(frames: NDArray[np.uint8], start_kind: NDArray[np.uint8]
                   ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """(..., 4) raw numbers (column, row, keys on grid, open doors) and whether each frame is live.

    The agent's cell hides what is under it; the agent can stand only in an open door, so a cell
    that was a door at the start counts as an open door while the agent is in it."""
    kind, state = frames[..., 0], frames[..., 2]
    w, h = kind.shape[-2:]
    agent = (kind == AGENT).reshape(*kind.shape[:-2], w * h)
    live = agent.any(axis=-1)
    cell = agent.argmax(axis=-1)
    keys = (kind == KEY).sum(axis=(-2, -1))
    in_door = live & (start_kind.reshape(-1)[cell] == DOOR)
    open_doors = ((kind == DOOR) & (state == DOOR_OPEN)).sum(axis=(-2, -1)) + in_door
    nums = np.stack([cell // h, cell % h, keys, open_doors], axis=-1).astype(float)
    return nums, live


def grid_state_features(frames: NDArray[np.uint8], start_frame: NDArray[np.uint8]) -> NDArray[np.float64]:
    """Progress features (B, F * 4) of frames (B, F, W, H, 3) with the episode's start (W, H, 3).

    Raises:
        ValueError: for frames or a start frame of the wrong shape.
    """
    frames, start_frame = np.asarray(frames), np.asarray(start_frame)
    if frames.ndim != 5 or frames.shape[-1] != 3 or start_frame.shape != frames.shape[2:]:
        raise ValueError(f"frames must be (B, F, W, H, 3) with a start frame (W, H, 3); "
                         f"got {frames.shape} and {start_frame.shape}")
    n, n_frames, w, h, _ = frames.shape
    nums, live = _frame_numbers(frames, start_frame[..., 0])
    start, start_live = _frame_numbers(start_frame, start_frame[..., 0])
    if not start_live:
        raise ValueError("start_frame has no agent cell")
    # forward-fill dead frames: index of the last live frame at or before each frame (-1: none)
    idx = np.where(live, np.arange(n_frames), -1)
    idx = np.maximum.accumulate(idx, axis=1)
    filled = np.where((idx >= 0)[..., None], np.take_along_axis(nums, np.maximum(idx, 0)[..., None], 1),
                      start)
    doors0 = ((start_frame[..., 0] == DOOR) & (start_frame[..., 2] != DOOR_OPEN)).sum()
    out = np.empty((n, n_frames, N_PER_FRAME))
    out[..., 0] = filled[..., 0] / w
    out[..., 1] = filled[..., 1] / h
    out[..., 2] = (start[2] - filled[..., 2]) / max(start[2], 1.0)
    out[..., 3] = (filled[..., 3] - start[3]) / max(float(doors0), 1.0)
    return out.reshape(n, n_frames * N_PER_FRAME)


def grid_progress_features(frames: NDArray[np.uint8], start_frame: NDArray[np.uint8]) -> NDArray[np.float64]:
    """The progress alone (B, 4): keys taken and doors opened at the end and at most over the
    episode, without the agent's cells (:func:`grid_state_features`' last two columns)."""
    f = grid_state_features(frames, start_frame)
    f = f.reshape(len(f), -1, N_PER_FRAME)[:, :, 2:]
    return np.concatenate([f[:, -1], f.max(axis=1)], axis=1)
