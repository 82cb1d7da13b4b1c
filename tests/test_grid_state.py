"""The MiniGrid progress latent (lap3.latents.grid_state): hand-built frames, a brute-force loop over
real rollouts, and what a solved DoorKey episode must show (key taken, door open)."""

from __future__ import annotations

import numpy as np
import pytest

from lap3.latents.grid_state import AGENT, DOOR, KEY, grid_progress_features, grid_state_features

pytest.importorskip("minigrid")


def _frame(agent: tuple[int, int], key: bool, door_state: int) -> np.ndarray:
    f = np.zeros((4, 5, 3), dtype=np.uint8)
    f[..., 0] = 1  # empty
    f[agent[0], agent[1]] = (AGENT, 0, 0)
    if key:
        f[2, 2] = (KEY, 4, 0)
    f[3, 1] = (DOOR, 4, door_state)
    f[0, 4] = (DOOR, 2, 0)  # a door open from the start: neither opened nor to be opened
    return f


def test_hand_built_frames_give_the_hand_computed_numbers() -> None:
    start = _frame((1, 2), key=True, door_state=2)  # locked
    frames = np.zeros((1, 4, 4, 5, 3), dtype=np.uint8)
    frames[0, 0] = _frame((2, 1), key=True, door_state=2)
    frames[0, 1] = _frame((1, 1), key=False, door_state=0)  # key taken, door open
    frames[0, 2] = _frame((1, 1), key=False, door_state=0)
    frames[0, 2, 3, 1] = (AGENT, 0, 0)  # the agent stands in the open door, hiding it
    frames[0, 2, 1, 1] = (1, 0, 0)
    # frame 3: the episode ended (all zeros) -> repeat frame 2
    got = grid_state_features(frames, start).reshape(4, 4)
    want = np.array([[2 / 4, 1 / 5, 0, 0], [1 / 4, 1 / 5, 1, 1], [3 / 4, 1 / 5, 1, 1], [3 / 4, 1 / 5, 1, 1]])
    np.testing.assert_allclose(got, want)


def test_an_episode_ended_before_its_first_frame_repeats_the_start() -> None:
    start = _frame((1, 2), key=True, door_state=1)
    got = grid_state_features(np.zeros((2, 3, 4, 5, 3), dtype=np.uint8), start).reshape(2, 3, 4)
    np.testing.assert_allclose(got, np.broadcast_to([1 / 4, 2 / 5, 0, 0], (2, 3, 4)))


def _brute_force(frames: np.ndarray, start: np.ndarray) -> np.ndarray:
    keys0 = int((start[..., 0] == KEY).sum())
    open0 = int(((start[..., 0] == DOOR) & (start[..., 2] == 0)).sum())
    doors0 = int(((start[..., 0] == DOOR) & (start[..., 2] != 0)).sum())
    w, h = start.shape[:2]
    rows = []
    for ep in frames:
        last = start
        feats = []
        for f in ep:
            if (f[..., 0] == AGENT).any():
                last = f
            (x, y), = np.argwhere(last[..., 0] == AGENT)
            keys = int((last[..., 0] == KEY).sum())
            opened = int(((last[..., 0] == DOOR) & (last[..., 2] == 0)).sum()) + int(start[x, y, 0] == DOOR)
            feats += [x / w, y / h, (keys0 - keys) / max(keys0, 1), (opened - open0) / max(doors0, 1)]
        rows.append(feats)
    return np.asarray(rows)


@pytest.mark.parametrize("task", ["DoorKey-6x6", "KeyCorridorS3R3", "MultiRoom-N4-S5"])
def test_real_rollouts_match_a_brute_force_loop(task: str) -> None:
    from lap3.tasks.minigrid import MiniGridObjective

    obj = MiniGridObjective(task, seed=3, latent="state")
    X = np.random.default_rng(0).normal(size=(60, obj.horizon * 6))
    ro = obj.rollout(X)
    _, feats = obj(X)
    assert feats is not None and feats.shape == (60, obj.n_features)
    np.testing.assert_allclose(feats, _brute_force(ro.frames, ro.start_frame))


def test_ending_next_to_the_ball_shows_the_locked_door_open() -> None:
    """KeyCorridor never ends early, so the last frame is the final state: the ball is behind the
    locked door, and ending next to it means having opened that door."""
    from lap3.tasks.minigrid import MiniGridObjective

    obj = MiniGridObjective("KeyCorridorS3R3", seed=0, latent="state")
    X = np.random.default_rng(1).normal(size=(400, obj.horizon * 6))
    ro = obj.rollout(X)
    _, feats = obj(X)
    assert feats is not None
    doors = feats.reshape(len(X), -1, 4)[:, -1, 3]
    assert ro.success.sum() >= 3
    assert (doors[ro.success] > 0).all()
    assert (doors[~ro.success] == 0).any()  # and the feature is not constant


def test_frames_of_the_wrong_shape_are_refused() -> None:
    with pytest.raises(ValueError, match="frames must be"):
        grid_state_features(np.zeros((3, 4, 5, 3), dtype=np.uint8), np.zeros((4, 5, 3), dtype=np.uint8))


def test_progress_features_are_the_last_and_the_largest_progress() -> None:
    start = _frame((1, 2), key=True, door_state=2)
    frames = np.zeros((2, 3, 4, 5, 3), dtype=np.uint8)
    frames[0, 0] = _frame((2, 1), key=False, door_state=2)  # key taken ...
    frames[0, 1] = _frame((2, 1), key=False, door_state=0)  # ... door opened ...
    frames[0, 2] = _frame((2, 1), key=True, door_state=1)  # ... key dropped, door closed again
    frames[1] = start  # nothing done
    got = grid_progress_features(frames, start)
    np.testing.assert_allclose(got, [[0, 0, 1, 1], [0, 0, 0, 0]])


def test_the_progress_latent_through_the_objective() -> None:
    from lap3.tasks.minigrid import MiniGridObjective

    obj = MiniGridObjective("KeyCorridorS3R3", seed=0, latent="progress")
    X = np.random.default_rng(1).normal(size=(50, obj.horizon * 6))
    ro = obj.rollout(X)
    _, feats = obj(X)
    assert feats is not None and feats.shape == (50, obj.n_features) == (50, 4)
    full = grid_state_features(ro.frames, ro.start_frame).reshape(50, -1, 4)[:, :, 2:]
    np.testing.assert_allclose(feats, np.concatenate([full[:, -1], full.max(axis=1)], axis=1))
