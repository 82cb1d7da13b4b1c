"""MiniGrid tasks with the LaP³ modifications: rewards, lengths, actions, snapshot/restore exactness."""

from __future__ import annotations

import time

import numpy as np
import pytest

pytest.importorskip("minigrid")

from minigrid.core.constants import OBJECT_TO_IDX  # noqa: E402
from minigrid.core.world_object import Ball, Goal  # noqa: E402

from lap3.envs import minigrid_tasks as mt  # noqa: E402


def _run(env, actions):
    out = []
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        out.append((obs["image"].copy(), obs["direction"], r, term, trunc, info["success"]))
        if term or trunc:
            break
    return out


def _assert_same(a, b):
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x[0], y[0])
        assert x[1:] == y[1:]


def _face(env, target):
    """Put the agent on a free cell (or open door) next to ``target``, facing it."""
    tx, ty = target
    for d, (dx, dy) in enumerate([(1, 0), (0, 1), (-1, 0), (0, -1)]):
        x, y = tx - dx, ty - dy
        cell = env.grid.get(x, y)
        if cell is None or cell.can_overlap():
            env.agent_pos, env.agent_dir = (x, y), d
            return
    raise AssertionError("no free neighbour")


def test_registry_and_episode_lengths():
    expected = {
        "DoorKey-6x6": 180,
        "DoorKey-8x8": 320,
        "KeyCorridorS3R3": 180,
        "KeyCorridorS3R4": 180,
        "MultiRoom-N4-S5": 80,
        "MultiRoom-N6": 120,
    }
    assert set(mt.TASKS) == set(expected)
    for name, length in expected.items():
        env = mt.make_env(name)
        obs, _ = env.reset(seed=1)
        assert env.max_steps == length == mt.TASKS[name].max_steps
        assert obs["image"].shape == (env.width, env.height, 3)
    env = mt.make_env("KeyCorridorS3R4")
    env.reset(seed=0)
    assert env.num_rows == 4 and env.room_size == 3


def test_full_grid_observation_marks_agent():
    env = mt.make_env("DoorKey-6x6")
    obs, _ = env.reset(seed=3)
    x, y = env.agent_pos
    assert obs["image"][x, y, 0] == OBJECT_TO_IDX["agent"]
    assert obs["image"][x, y, 2] == env.agent_dir
    assert (obs["image"][..., 0] == OBJECT_TO_IDX["agent"]).sum() == 1
    for name in mt.TASKS:
        env = mt.make_env(name)
        env.reset(seed=4)
        img = env.full_grid()
        ref = env.grid.encode()
        x, y = env.agent_pos
        ref[x, y] = img[x, y]
        np.testing.assert_array_equal(img, ref)
        assert img.dtype == np.uint8 and img.shape == (env.width, env.height, 3)
    gx, gy = env.target_pos
    assert isinstance(env.grid.get(gx, gy), Goal)


def test_goal_reward_is_exactly_one_without_decay():
    env = mt.make_env("DoorKey-6x6")
    env.reset(seed=0)
    for _ in range(50):  # late in the episode: the package would decay the reward
        env.step(mt.LEFT)
    _face(env, env.target_pos)
    _, r, term, trunc, info = env.step(mt.FORWARD)
    assert r == 1.0 and term and not trunc and info["success"]


def test_timeout_reward_is_minus_squared_distance():
    for name in ("DoorKey-6x6", "KeyCorridorS3R3", "MultiRoom-N4-S5"):
        env = mt.make_env(name)
        env.reset(seed=2)
        rewards = []
        for t in range(env.max_steps):
            _, r, term, trunc, info = env.step(mt.LEFT)
            rewards.append(r)
            assert not term
            assert trunc == (t == env.max_steps - 1)
        (ax, ay), (gx, gy) = env.agent_pos, env.target_pos
        assert rewards[-1] == -float((ax - gx) ** 2 + (ay - gy) ** 2) < 0
        assert all(r == 0 for r in rewards[:-1])
        assert not info["success"]


def test_ball_cannot_be_picked_up_and_success_is_ending_next_to_it():
    env = mt.make_env("KeyCorridorS3R3")
    env.reset(seed=4)
    assert isinstance(env.obj, Ball)
    bx, by = env.target_pos
    # room size 3: the ball's room is one cell, reachable through its (locked) door only
    for dx, dy in ((1, 0), (-1, 0), (0, 1), (0, -1)):
        cell = env.grid.get(bx + dx, by + dy)
        if cell is not None and cell.type == "door":
            cell.is_locked, cell.is_open = False, True
    _face(env, (bx, by))
    _, r, term, _, info = env.step(mt.PICKUP)
    assert env.carrying is None
    assert isinstance(env.grid.get(bx, by), Ball)
    assert r == 0.0 and not term and not info["success"]
    env.step_count = env.max_steps - 1  # time out next to the ball
    _, r, term, trunc, info = env.step(mt.PICKUP)
    assert trunc and not term and r == -1.0 and info["success"]


def test_ball_not_pickable_in_goal_task():
    env = mt.make_env("DoorKey-6x6")
    env.reset(seed=0)
    x, y = env.agent_pos
    fx, fy = env.front_pos
    if env.grid.get(fx, fy) is not None:
        env.step(mt.LEFT)
        fx, fy = env.front_pos
    if env.grid.get(fx, fy) is None:
        env.grid.set(fx, fy, Ball("blue"))
        _, r, term, _, info = env.step(mt.PICKUP)
        assert env.carrying is None and isinstance(env.grid.get(fx, fy), Ball)
        assert r == 0 and not term and not info["success"]


def test_argmax_action_mapping():
    logits = np.full((2, 6, 6), -1.0)
    for a in range(6):
        logits[0, a, a] = 3.0
        logits[1, a, 5 - a] = 0.5
    np.testing.assert_array_equal(mt.logits_to_actions(logits), [list(range(6)), list(range(5, -1, -1))])
    assert (mt.LEFT, mt.RIGHT, mt.FORWARD, mt.PICKUP, mt.DROP, mt.TOGGLE) == tuple(range(6))
    with pytest.raises(ValueError):
        mt.logits_to_actions(np.zeros((3, 7)))


def _check_snapshot_replay(env, name, seed, prefix, tail):
    """Snapshot after ``prefix``: replaying ``tail`` after a restore (twice) and on a fresh env
    that ran ``prefix`` gives the same steps as the first run."""
    env.reset(seed=seed)
    _run(env, prefix)
    snap = mt.snapshot(env)
    first = _run(env, tail)
    mt.restore(env, snap)
    _assert_same(first, _run(env, tail))
    mt.restore(env, snap)  # restoring twice from one snapshot still works
    _assert_same(first, _run(env, tail))
    fresh = mt.make_env(name)
    fresh.reset(seed=seed)
    _run(fresh, prefix)
    _assert_same(first, _run(fresh, tail))


@pytest.mark.parametrize("name", sorted(mt.TASKS))
def test_snapshot_restore_exact_mid_episode(name):
    rng = np.random.default_rng(7)
    env = mt.make_env(name)
    seed = 11
    # a scripted prefix that picks up / toggles a lot, then random actions
    prefix = rng.choice(6, size=25, p=[0.2, 0.2, 0.3, 0.1, 0.1, 0.1]).tolist()
    tail = rng.integers(0, 6, size=60).tolist()
    _check_snapshot_replay(env, name, seed, prefix, tail)


def test_snapshot_restores_doors_keys_and_carrying():
    env = mt.make_env("DoorKey-6x6")
    env.reset(seed=0)
    snap = mt.snapshot(env)
    key = next(o for o in env.grid.grid if o is not None and o.type == "key")
    door = next(o for o in env.grid.grid if o is not None and o.type == "door")
    before = env.grid.encode().copy()
    # mutate the world directly
    env.grid.set(*key.cur_pos, None)
    env.carrying = key
    door.is_locked, door.is_open = False, True
    env.step_count = 99
    mt.restore(env, snap)
    np.testing.assert_array_equal(env.grid.encode(), before)
    assert env.carrying is None and door.is_locked and not door.is_open and env.step_count == 0


def test_snapshot_restore_is_cheap():
    env = mt.make_env("DoorKey-6x6")
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    for a in rng.integers(0, 6, 30):
        env.step(a)
    n = 2000
    t0 = time.perf_counter()
    for _ in range(n):
        mt.restore(env, mt.snapshot(env))
    per = (time.perf_counter() - t0) / n
    assert per < 2e-4  # well under a millisecond (about 10 µs measured)


def test_rollout_logits_matches_fresh_runs_and_is_deterministic():
    rng = np.random.default_rng(3)
    logits = rng.normal(size=(5, 40, 6))
    res = mt.rollout_logits("DoorKey-6x6", 5, logits)
    assert res.returns.shape == res.success.shape == (5,)
    assert res.frames.shape == (5, 4, 6, 6, 3)
    again = mt.rollout_logits("DoorKey-6x6", 5, logits)
    np.testing.assert_array_equal(res.returns, again.returns)
    np.testing.assert_array_equal(res.frames, again.frames)
    actions = mt.logits_to_actions(logits)
    for b in range(5):
        env = mt.make_env("DoorKey-6x6")
        env.reset(seed=5)
        steps = _run(env, actions[b])
        ret = sum(s[2] for s in steps)
        if not (steps[-1][3] or steps[-1][4]):  # horizon end counts as timeout
            ret -= env.sq_dist_to_target()
        assert res.returns[b] == ret
        assert res.success[b] == steps[-1][5]
        assert res.lengths[b] == len(steps)
        for k in range(len(steps) // 10):
            np.testing.assert_array_equal(res.frames[b, k], steps[10 * k + 9][0])
        for k in range(len(steps) // 10, 4):
            assert not res.frames[b, k].any()


def test_rollout_success_and_return_reported_separately():
    # a hand-made optimal-ish plan is hard in general; check a goal-reaching candidate on a seed
    env = mt.make_env("DoorKey-6x6")
    found = False
    for seed in range(20):
        res = mt.rollout_logits("DoorKey-6x6", seed, np.random.default_rng(seed).normal(size=(50, 180, 6)))
        assert np.all(res.returns[res.success] == 1.0)
        assert np.all(res.returns[~res.success] < 0)
        found |= bool(res.success.any())
        if found:
            break
    assert found
    del env


def test_different_seeds_differ_and_same_seed_repeats():
    a, b, c = (mt.make_env("MultiRoom-N4-S5") for _ in range(3))
    oa, _ = a.reset(seed=0)
    ob, _ = b.reset(seed=0)
    oc, _ = c.reset(seed=1)
    np.testing.assert_array_equal(oa["image"], ob["image"])
    assert not np.array_equal(oa["image"], oc["image"])


def _prefix_reaching(name, seed, cond, length, tries=3000):
    rng = np.random.default_rng(0)
    env = mt.make_env(name)
    for _ in range(tries):
        env.reset(seed=seed)
        prefix = rng.choice(6, size=length, p=[0.2, 0.2, 0.35, 0.1, 0.05, 0.1]).tolist()
        steps = _run(env, prefix)
        if len(steps) == length and cond(env):
            return prefix
    pytest.skip("no random prefix reached the condition")


@pytest.mark.parametrize(
    "cond",
    [
        lambda e: e.carrying is not None,
        lambda e: any(o is not None and o.type == "door" and o.is_open for o in e.grid.grid),
    ],
    ids=["carrying-key", "door-open"],
)
def test_snapshot_exact_after_key_pickup_or_door_opening(cond):
    name, seed = "DoorKey-6x6", 0
    prefix = _prefix_reaching(name, seed, cond, 40)
    tail = np.random.default_rng(1).integers(0, 6, size=80).tolist()
    _check_snapshot_replay(mt.make_env(name), name, seed, prefix, tail)


def test_snapshot_restores_rng_state():
    env = mt.make_env("DoorKey-8x8")
    env.reset(seed=9)
    snap = mt.snapshot(env)
    a = env.np_random.integers(0, 1 << 30, size=5)
    mt.restore(env, snap)
    np.testing.assert_array_equal(a, env.np_random.integers(0, 1 << 30, size=5))


def test_minigrid_objective_over_logits():
    """The objective rolls out flattened logits; features are the CNN's or the raw frames."""
    import lap3
    from lap3.tasks.minigrid import MiniGridObjective

    obj = MiniGridObjective("DoorKey-6x6", seed=1)
    assert obj.dim == 180 * 6 and obj.space.sigma0 == 1.0
    X = np.random.default_rng(0).normal(size=(3, obj.dim))
    ret, feats = obj(X)
    ro = mt.rollout_logits("DoorKey-6x6", 1, X.reshape(3, 180, 6))
    assert np.array_equal(ret, ro.returns)
    assert feats is not None and feats.shape == (3, obj.n_features) == (3, 6 * 3 * 3 * 3)
    _, raw = MiniGridObjective("DoorKey-6x6", seed=1, latent="frames")(X)
    assert raw is not None and raw.shape == (3, 18 * 6 * 6 * 3)
    assert MiniGridObjective("DoorKey-6x6", seed=1, latent="none")(X)[1] is None
    assert obj.outcome(X[0])["return"] == ret[0]
    res = lap3.maximize(obj, obj.space, 40, method="cem", seed=0, vectorized=True, batch_size=20)
    assert res.nfev == 40
    with pytest.raises(ValueError, match="unknown MiniGrid task"):
        MiniGridObjective("Nope")
    with pytest.raises(ValueError, match="X: expected shape"):
        obj(np.zeros((2, 7)))
