"""Navigation tasks: layouts, simulation rules, batched rollouts, Gymnasium API (docs/tasks.md §1-§5)."""

from __future__ import annotations

import math
from collections import deque

import numpy as np
import pytest

from lap3.envs.nav.layouts import (
    AGENT_RADIUS,
    FOUR_ROOMS_FREE,
    MAZE_GAP,
    MAZE_PITCH,
    MAZE_ROOM,
    TASKS,
    NavLayout,
    carve_maze,
    disc_hits,
    make_layout,
    maze_room_box,
)
from lap3.envs.nav.sim import NavSim, NavState

SEEDS = range(12)


def _clear(layout: NavLayout, p: np.ndarray) -> bool:
    return not disc_hits(np.atleast_2d(p), layout.walls, layout.goals, layout.object_radius)[0]


def _in_wall(layout: NavLayout, p: tuple[float, float]) -> bool:
    w = layout.walls
    return bool(((w[:, 0] <= p[0]) & (p[0] <= w[:, 2]) & (w[:, 1] <= p[1]) & (p[1] <= w[:, 3])).any())


def _approach(lay: NavLayout, dist: float) -> tuple[np.ndarray, np.ndarray]:
    """A clear point ``dist`` from the goal along an axis and the action that heads for the goal."""
    step = lay.step_size * np.tanh(1.0)
    for u in (np.array([1.0, 0.0]), np.array([-1.0, 0.0]), np.array([0.0, 1.0]), np.array([0.0, -1.0])):
        if all(_clear(lay, lay.goals[0] + u * d) for d in np.arange(dist, lay.success_radius - step, -step)):
            return lay.goals[0] + u * dist, np.array([-u[1], -u[0]])  # moves along (tanh a1, tanh a0)
    pytest.fail("no clear approach to the goal")


# ----------------------------------------------------------------------------------------- layouts
@pytest.mark.parametrize("task", TASKS)
def test_layout_deterministic_and_seed_dependent(task: str) -> None:
    a, b, c = make_layout(task, 3), make_layout(task, 3), make_layout(task, 4)
    for f in ("walls", "start", "goals"):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f))
    assert not np.array_equal(a.start, c.start)
    assert not np.array_equal(a.goals, c.goals)
    assert a.walls.shape[1] == 4 and not a.walls.flags.writeable
    assert _clear(a, a.start)


def test_layout_bad_input() -> None:
    with pytest.raises(ValueError, match="unknown navigation task"):
        make_layout("Maze", 0)
    with pytest.raises(ValueError, match="seed"):
        make_layout("MazeS3", -1)
    with pytest.raises(TypeError, match="seed"):
        make_layout("MazeS3", 1.5)  # type: ignore[arg-type]


def test_task_constants() -> None:
    m, f, s = make_layout("MazeS3", 0), make_layout("FourRooms", 0), make_layout("SelectObj", 0)
    assert (m.step_size, m.horizon, m.goal_size, m.early_end) == (0.3, 216, 0.8, True)
    assert (f.step_size, f.horizon, f.goal_size, f.early_end) == (0.2, 250, 0.8, True)
    assert (s.step_size, s.horizon, s.goal_size, s.early_end) == (0.05, 200, 0.1, False)
    assert m.success_radius == pytest.approx(0.8 * math.sqrt(2) / 2 + 0.4 + 0.33)
    # MiniWorld's Maze: rows x cols x 24 steps; the larger mazes share MazeS3's rooms and steps.
    for task, n in (("MazeS4", 4), ("MazeS5", 5)):
        lay = make_layout(task, 0)
        assert (lay.task, lay.step_size, lay.horizon, lay.goal_size) == (task, 0.3, 24 * n * n, 0.8)


@pytest.mark.parametrize("task, n", [("MazeS3", 3), ("MazeS4", 4), ("MazeS5", 5)])
@pytest.mark.parametrize("seed", SEEDS)
def test_maze_connected_tree_goal_in_last_room(task: str, n: int, seed: int) -> None:
    lay = make_layout(task, seed)
    order, carved = carve_maze(np.random.default_rng(seed), n)
    assert len(order) == n * n and len(carved) == n * n - 1 and order[0] == (0, 0)
    # Connectivity read off the geometry: the middle of each gap is open iff it was carved.
    adj: dict[tuple[int, int], list[tuple[int, int]]] = {(i, j): [] for i in range(n) for j in range(n)}
    n_open = 0
    for i in range(n):
        for j in range(n):
            x0, z0, x1, z1 = maze_room_box((i, j))
            for nb, mid in (((i + 1, j), (x1 + MAZE_GAP / 2, z0 + 1.5)),
                            ((i, j + 1), (x0 + 1.5, z1 + MAZE_GAP / 2))):
                if nb[0] > n - 1 or nb[1] > n - 1:
                    continue
                is_open = not _in_wall(lay, mid)
                assert is_open == (frozenset(((i, j), nb)) in carved)
                if is_open:
                    n_open += 1
                    adj[(i, j)].append(nb)
                    adj[nb].append((i, j))
    assert n_open == n * n - 1
    seen, queue = {(0, 0)}, deque([(0, 0)])
    while queue:
        for nb in adj[queue.popleft()]:
            if nb not in seen:
                seen.add(nb)
                queue.append(nb)
    assert len(seen) == n * n
    x0, z0, x1, z1 = maze_room_box(order[-1])
    g, r = lay.goals[0], lay.object_radius
    assert x0 + r <= g[0] <= x1 - r and z0 + r <= g[1] <= z1 - r
    assert np.all((lay.start >= 0.4) & (lay.start <= 2.6))
    # Junction pieces always remain, and the outer walls close the n x n floor.
    for gi in range(n - 1):
        assert _in_wall(lay, (gi * MAZE_PITCH + MAZE_ROOM + MAZE_GAP / 2, MAZE_ROOM + MAZE_GAP / 2))
    side = n * MAZE_PITCH - MAZE_GAP
    np.testing.assert_array_equal(lay.floor, [0.0, 0.0, side, side])
    assert _in_wall(lay, (side + 0.1, 1.5)) and _in_wall(lay, (1.5, side + 0.1))


@pytest.mark.parametrize("seed", SEEDS)
def test_four_rooms_symmetry_and_free_start(seed: int) -> None:
    lay = make_layout("FourRooms", seed)
    np.testing.assert_array_equal(lay.goals[0], -lay.start)
    x, z = lay.start
    inside = ((FOUR_ROOMS_FREE[:, 0] <= x) & (x <= FOUR_ROOMS_FREE[:, 2])
              & (FOUR_ROOMS_FREE[:, 1] <= z) & (z <= FOUR_ROOMS_FREE[:, 3]))
    assert inside.any()
    assert not disc_hits(lay.start[None], lay.walls, np.zeros((0, 2)), 0.0)[0]
    assert not disc_hits(-lay.start[None], lay.walls, np.zeros((0, 2)), 0.0)[0]
    assert _in_wall(lay, (0.0, 0.0)) and _in_wall(lay, (0.0, 4.0)) and not _in_wall(lay, (0.0, 6.0))


@pytest.mark.parametrize("seed", SEEDS)
def test_select_obj_distances(seed: int) -> None:
    lay = make_layout("SelectObj", seed)
    assert np.all(np.abs(lay.start) <= 0.3)  # the authors' start box, docs/tasks.md §4
    near, far = np.linalg.norm(lay.goals - lay.start, axis=1)
    assert 4.0 <= near <= 4.5 and 5.0 <= far <= 5.5
    assert 3.0 <= np.linalg.norm(lay.goals[0] - lay.goals[1]) <= 4.0
    assert np.all(np.abs(lay.goals) <= 6.0 - lay.object_radius)


# ------------------------------------------------------------------------------------------ rules
def test_step_moves_by_tanh_in_world_axes() -> None:
    sim = NavSim.from_task("SelectObj", 0)
    st = sim.initial_state()
    nxt, r, term, trunc, info = sim.step(st, np.array([0.5, -1.0]))
    np.testing.assert_allclose(nxt.pos - st.pos, 0.05 * np.array([np.tanh(-1.0), np.tanh(0.5)]))
    assert nxt.heading == pytest.approx(math.atan2(0.5, -1.0))
    assert (nxt.t, r, term, trunc, info["moved"]) == (1, 0.0, False, False, True)


def test_wall_blocks_whole_step() -> None:
    sim = NavSim.from_task("MazeS3", 0)
    st = NavState(np.array([0.5, 1.5]))  # 0.5 from the outer wall at x = 0
    nxt, *_, info = sim.step(st, np.array([0.0, -5.0]))  # dx = -0.3: disc would cross x = 0
    np.testing.assert_array_equal(nxt.pos, st.pos)
    assert not info["moved"] and nxt.t == 1
    nxt, *_ = sim.step(st, np.array([0.0, -0.2]))  # a short move is allowed
    assert nxt.pos[0] < st.pos[0] and nxt.pos[0] - AGENT_RADIUS > 0


def test_object_blocks() -> None:
    sim = NavSim.from_task("SelectObj", 0)
    g = sim.layout.goals[0]
    r = AGENT_RADIUS + sim.layout.object_radius
    st = NavState(g + np.array([r + 0.01, 0.0]))
    nxt, *_ = sim.step(st, np.array([0.0, -10.0]))
    np.testing.assert_array_equal(nxt.pos, st.pos)


@pytest.mark.parametrize("task", TASKS)
def test_never_overlaps_walls_over_random_rollouts(task: str) -> None:
    sim = NavSim.from_task(task, 1)
    acts = np.random.default_rng(0).normal(0.0, 3.0, (300, sim.layout.horizon, 2))
    ro = sim.rollout(sim.initial_state(), acts)
    pts = ro.positions.reshape(-1, 2)
    assert not disc_hits(pts, sim.layout.walls, sim.layout.goals, sim.layout.object_radius).any()
    moved = np.linalg.norm(np.diff(ro.positions, axis=1), axis=2)
    assert moved.max() <= sim.layout.step_size * math.sqrt(2) + 1e-12


@pytest.mark.parametrize("seed", range(4))
def test_success_radius_and_reward(seed: int) -> None:
    sim = NavSim.from_task("MazeS3", seed)
    lay = sim.layout
    g, rs = lay.goals[0], lay.success_radius
    step = 0.3 * np.tanh(1.0)
    p, act = _approach(lay, rs + 0.1)  # from rs + 0.1 one step ends inside rs
    u = (p - g) / (rs + 0.1)
    st = NavState(g + u * (rs + 0.1), t=9)
    nxt, r, term, trunc, info = sim.step(st, act)
    assert np.linalg.norm(nxt.pos - g) < rs
    assert (term, trunc, info["success"], nxt.done, nxt.t) == (True, False, True, True, 10)
    assert r == pytest.approx(1.0 - 0.2 * 10 / 216)
    # Success on the last step earns the minimum 0.8, not the timeout reward.
    nxt, r, term, trunc, _ = sim.step(NavState(st.pos, t=215), act)
    assert (r, term, trunc) == (pytest.approx(0.8), True, False)
    # Ending just outside the radius is not a success.
    st = NavState(g + u * (rs + 0.01 + step), t=9)
    nxt, r, term, *_ = sim.step(st, act)
    assert np.linalg.norm(nxt.pos - g) > rs and not term and r == 0.0 and not nxt.done
    with pytest.raises(ValueError, match="ended"):
        sim.step(NavState(g, done=True), np.zeros(2))


@pytest.mark.parametrize("task", ["MazeS3", "FourRooms"])
def test_timeout_reward(task: str) -> None:
    sim = NavSim.from_task(task, 2)
    T = sim.layout.horizon
    st = NavState(sim.layout.start, t=T - 1)
    nxt, r, term, trunc, info = sim.step(st, np.zeros(2))
    assert (term, trunc, nxt.done, nxt.success, nxt.t) == (False, True, True, False, T)
    assert r == pytest.approx(-np.linalg.norm(sim.layout.start - sim.layout.goals[0]))


def test_select_obj_final_reward() -> None:
    sim = NavSim.from_task("SelectObj", 5)
    lay = sim.layout
    T = lay.horizon
    near, far = lay.goals
    # Beside the far box: within 1 of it -> -(closest distance) + 1 > 0, success.
    p = far + np.array([0.6, 0.0]) if _clear(lay, far + [0.6, 0.0]) else far - np.array([0.6, 0.0])
    nxt, r, term, trunc, _ = sim.step(NavState(p, t=T - 1), np.zeros(2))
    d = np.linalg.norm(lay.goals - p, axis=1)
    assert r == pytest.approx(-d.min() + 1.0) and r > 0 and nxt.success and trunc and not term
    p = near + np.array([0.6, 0.0]) if _clear(lay, near + [0.6, 0.0]) else near - np.array([0.6, 0.0])
    nxt, r, *_ = sim.step(NavState(p, t=T - 1), np.zeros(2))
    assert r == pytest.approx(-0.6) and not nxt.success
    # No early end when passing a box mid-episode.
    nxt, r, term, trunc, _ = sim.step(NavState(p, t=3), np.zeros(2))
    assert (r, term, trunc, nxt.done) == (0.0, False, False, False)


# --------------------------------------------------------------------------------------- rollouts
def _step_by_step(sim: NavSim, st: NavState, acts: np.ndarray) -> tuple[float, list[NavState]]:
    total, states = 0.0, [st]
    for a in acts:
        if st.done:
            break
        st, r, *_ = sim.step(st, a)
        total += r
        states.append(st)
    return total, states


@pytest.mark.parametrize("task", TASKS)
def test_rollout_equals_steps(task: str) -> None:
    sim = NavSim.from_task(task, 7)
    T = sim.layout.horizon
    rng = np.random.default_rng(1)
    acts = rng.normal(0.0, 2.0, (6, T + 5, 2))  # extra actions are ignored
    acts[0, :, 1] = 3.0 * np.sign(sim.layout.goals[0, 0] - sim.layout.start[0])  # head for the goal
    acts[1, :, :] = np.inf * np.sign(rng.normal(size=(T + 5, 2)))
    starts = [sim.initial_state()]
    if sim.layout.early_end:  # also from near the goal, so that some rows end early at various steps
        p, act = _approach(sim.layout, sim.layout.success_radius + 0.5)
        starts.append(NavState(p, t=17))
        acts[2:4, :3] = 5.0 * act
        acts[4, :8] = 5.0 * act
    for st in starts:
        ro = sim.rollout(st, acts, record_every=20)
        if st.t > 0:
            assert ro.success[2:5].all() and ro.done.all()
        for b in range(len(acts)):
            total, states = _step_by_step(sim, st, acts[b])
            n = len(states) - 1
            assert ro.returns[b] == total and ro.end_t[b] == states[-1].t
            assert ro.success[b] == states[-1].success and ro.done[b]
            np.testing.assert_array_equal(ro.positions[b, : n + 1], np.array([s.pos for s in states]))
            np.testing.assert_array_equal(ro.headings[b, : n + 1], np.array([s.heading for s in states]))
            assert ro.alive[b, : n + 1].all() and not ro.alive[b, n + 1:].any()
            held = np.broadcast_to(states[-1].pos, (T + 6 - n, 2))
            np.testing.assert_array_equal(ro.positions[b, n:], held)
            assert ro.final_state(b) == states[-1]
    np.testing.assert_array_equal(ro.frame_steps, np.arange(0, T + 6, 20))
    assert ro.frame_positions.shape == (6, len(ro.frame_steps), 2)


def test_snapshot_restore_mid_episode() -> None:
    sim = NavSim.from_task("FourRooms", 3)
    acts = np.random.default_rng(2).normal(0.0, 2.0, (sim.layout.horizon, 2))
    st = sim.initial_state()
    for a in acts[:100]:
        st, *_ = sim.step(st, a)
    snap = sim.snapshot(st)
    total, states = _step_by_step(sim, st, acts[100:])
    again, states2 = _step_by_step(sim, sim.restore(snap), acts[100:])
    assert total == again and states[-1] == states2[-1]
    # A short rollout from the mid-episode state, then continuing, matches one long rollout.
    ro = sim.rollout(snap, acts[None, 100:150])
    assert not ro.done[0] and ro.end_t[0] == 150 and ro.returns[0] == 0.0
    mid = ro.final_state(0)
    ro2 = sim.rollout(mid, acts[None, 150:])
    full = sim.rollout(snap, acts[None, 100:])
    assert ro2.returns[0] == full.returns[0] == total
    np.testing.assert_array_equal(ro2.positions[0], full.positions[0, 50:])
    # terminal_at_horizon scores unfinished rollouts with the timeout reward.
    ro3 = sim.rollout(snap, acts[None, 100:150], terminal_at_horizon=True)
    assert ro3.returns[0] == pytest.approx(-np.linalg.norm(mid.pos - sim.layout.goals[0]))


def test_rollout_bad_input_and_ended_state() -> None:
    sim = NavSim.from_task("MazeS3", 0)
    st = sim.initial_state()
    with pytest.raises(ValueError, match="shape"):
        sim.rollout(st, np.zeros((3, 2)))
    with pytest.raises(ValueError, match="NaN"):
        sim.rollout(st, np.full((1, 2, 2), np.nan))
    with pytest.raises(ValueError, match="record_every"):
        sim.rollout(st, np.zeros((1, 2, 2)), record_every=0)
    ro = sim.rollout(NavState(st.pos, t=216, done=True), np.zeros((2, 5, 2)))
    assert not ro.alive.any() and (ro.returns == 0).all() and ro.done.all()


def test_state_is_immutable() -> None:
    st = NavState(np.array([1.0, 2.0]))
    with pytest.raises(ValueError):
        st.pos[0] = 5.0
    assert st == NavState((1.0, 2.0)) and st != NavState((1.0, 2.5))


# ------------------------------------------------------------------------------------------ gym
# gymnasium is an optional extra (``nav``): only the gym tests skip without it, not the module.
def test_gym_env_api() -> None:
    pytest.importorskip("gymnasium")
    from lap3.envs.nav.gym_env import NavEnv

    env = NavEnv("MazeS3")
    obs, info = env.reset(seed=4)
    assert env.observation_space.contains(obs) and info["layout_seed"] == 4
    np.testing.assert_array_equal(obs[:2], make_layout("MazeS3", 4).start)
    saved = env.get_state()
    seq = np.random.default_rng(0).normal(0.0, 2.0, (216, 2))
    rewards, ended = [], None
    for k, a in enumerate(seq):
        obs, r, term, trunc, info = env.step(a)
        assert env.observation_space.contains(obs)
        rewards.append(r)
        if term or trunc:
            ended = (k, term, trunc)
            break
    assert ended is not None and ended[1] != ended[2]
    end_state = env.get_state()
    env.set_state(saved)
    for a in seq[: ended[0] + 1]:
        env.step(a)
    assert env.get_state() == end_state
    obs2, _ = env.reset(seed=4)
    np.testing.assert_array_equal(obs2, env.reset(seed=4)[0])
    env.reset(seed=123)
    env.reset()  # a fresh layout seed from np_random
    with pytest.raises(TypeError):
        env.set_state("x")  # type: ignore[arg-type]
    assert env.render() is None


def test_gym_make_registered() -> None:
    gymnasium = pytest.importorskip("gymnasium")
    import lap3.envs.nav.gym_env  # noqa: F401

    for task in (*TASKS, "MazeS4", "MazeS5"):
        env = gymnasium.make(f"lap3/{task}-v0")
        obs, _ = env.reset(seed=3)
        np.testing.assert_array_equal(obs[:2], make_layout(task, 3).start)
        assert env.spec is not None and env.unwrapped.sim.layout.horizon == make_layout(task, 3).horizon
        obs, r, term, trunc, _ = env.step(env.action_space.sample())
        assert obs.shape == (4,) and isinstance(r, float)
        env.close()


def test_gym_render() -> None:
    pytest.importorskip("gymnasium")
    from lap3.envs.nav.gym_env import NavEnv

    env = NavEnv("FourRooms", render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame is not None and frame.shape == (60, 80, 3) and frame.dtype == np.uint8


def test_task_lists_agree() -> None:
    """The task family's names (kept free of the simulator's imports) match the layouts'."""
    from lap3.envs.nav import layouts
    from lap3.tasks import nav

    assert nav.NAV_TASKS == layouts.TASKS and nav.ALL_NAV_TASKS == layouts.ALL_TASKS
    assert set(nav.nav_task_names()) == set(layouts.ALL_TASKS) == set(layouts.MAZE_SIZES) | {
        "FourRooms", "SelectObj"}


def test_larger_mazes_are_planning_tasks() -> None:
    """make_task builds MazeS4 and MazeS5 like MazeS3: the whole episode is one plan, and its
    returns are the simulator's."""
    from lap3.tasks import make_task

    for task, n in (("MazeS4", 4), ("MazeS5", 5)):
        obj = make_task(task, seed=2, latent="none")
        assert obj.horizon == 24 * n * n
        plans = np.random.default_rng(0).normal(size=(3, obj.horizon, 2))
        out = obj.evaluate(obj.initial_state(), plans)
        got = np.asarray(out[0] if isinstance(out, tuple) else out)
        want = [obj.outcome(p)["return"] for p in plans]
        np.testing.assert_allclose(got, want)
        assert obj.layout.task == task and obj.layout.horizon == NavSim.from_task(task, 2).layout.horizon
