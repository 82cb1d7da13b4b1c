"""NavSim's scalar small-B rollout path equals the vectorised path bit for bit (docs/tasks.md §1)."""

from __future__ import annotations

import math
from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np
import pytest

from lap3.envs.nav import sim as sim_mod
from lap3.envs.nav.layouts import AGENT_RADIUS, TASKS, disc_hits, make_layout, wall_between
from lap3.envs.nav.sim import NavSim, NavState, Rollout

FIELDS = ("returns", "success", "done", "end_t", "positions", "headings", "alive", "frame_steps")


@contextmanager
def _path(max_batch: int) -> Iterator[None]:
    """Force the path: ``SCALAR_MAX_BATCH`` 0 is always vectorised, a huge one always scalar."""
    old = sim_mod.SCALAR_MAX_BATCH
    sim_mod.SCALAR_MAX_BATCH = max_batch
    try:
        yield
    finally:
        sim_mod.SCALAR_MAX_BATCH = old


def _both(sim: NavSim, state: NavState, actions: np.ndarray, **kw: object) -> tuple[Rollout, Rollout]:
    with _path(10**9):
        fast = sim.rollout(state, actions, **kw)  # type: ignore[arg-type]
    with _path(0):
        vec = sim.rollout(state, actions, **kw)  # type: ignore[arg-type]
    return fast, vec


def _assert_same(fast: Rollout, vec: Rollout) -> None:
    for f in FIELDS:
        a, b = getattr(fast, f), getattr(vec, f)
        assert a.dtype == b.dtype and a.shape == b.shape, f
        assert np.array_equal(a, b), f
        assert a.tobytes() == b.tobytes(), f  # same bits, signed zeros included
    assert all(x == y for x, y in zip(fast.returns.tolist(), vec.returns.tolist(), strict=True))


def _actions(rng: np.random.Generator, H: int) -> np.ndarray:
    """Six sequences: sigma 1 and 8 (two each) and two sigma-1 ones with +-inf entries."""
    a = np.concatenate([rng.normal(0.0, 1.0, (2, H, 2)), rng.normal(0.0, 8.0, (2, H, 2)),
                        rng.normal(0.0, 1.0, (2, H, 2))])
    mask = rng.random((2, H, 2)) < 0.1
    a[4:][mask] = np.where(rng.random(int(mask.sum())) < 0.5, np.inf, -np.inf)
    return a


def _mid_state(sim: NavSim, rng: np.random.Generator, k: int) -> NavState:
    st = sim.initial_state()
    for _ in range(k):
        st, *_ = sim.step(st, rng.normal(0.0, 1.0, 2))
        if st.done:  # pragma: no cover - a random walk does not reach the goal in a few steps
            break
    return st


@pytest.mark.parametrize("strict", [False, True])
@pytest.mark.parametrize("seed", [0, 1, 5])
@pytest.mark.parametrize("task", TASKS)
def test_scalar_matches_vectorised_random(task: str, seed: int, strict: bool) -> None:
    sim = NavSim(make_layout(task, seed), strict=strict)
    T = sim.layout.horizon
    rng = np.random.default_rng(1000 * seed + len(task) + strict)
    for st in (sim.initial_state(), _mid_state(sim, rng, 7)):
        rem = T - st.t
        for H in (23, rem, rem + 4):  # below, equal to and beyond the remaining steps
            acts = _actions(rng, H)
            for tah in (False, True):
                fast, vec = _both(sim, st, acts, record_every=20, terminal_at_horizon=tah)
                _assert_same(fast, vec)
                i = int(rng.integers(len(acts)))  # a single sequence (the LaP3 case) too
                _assert_same(*_both(sim, st, acts[i : i + 1], record_every=7, terminal_at_horizon=tah))


def test_scalar_single_rows_match_vectorised_batch() -> None:
    """B = 1 rollouts reproduce the rows of a vectorised batch larger than the threshold."""
    sim = NavSim(make_layout("MazeS3", 2))
    rng = np.random.default_rng(3)
    acts = rng.normal(0.0, 2.0, (40, 150, 2))
    assert 1 <= sim_mod.SCALAR_MAX_BATCH < 40
    batch = sim.rollout(sim.initial_state(), acts)
    for i in range(40):
        one = sim.rollout(sim.initial_state(), acts[i : i + 1])
        for f in FIELDS[:-1]:
            assert getattr(one, f)[0].tobytes() == getattr(batch, f)[i].tobytes(), (i, f)


def test_scalar_grazing_a_wall() -> None:
    """Moves that keep the disc tangent to a wall (distance exactly 0.4) are allowed; a move a hair
    into the wall is rejected; states a few ulps either side of tangency agree too."""
    sim = NavSim(make_layout("MazeS3", 0))
    st = NavState(np.array([AGENT_RADIUS, 1.5]), 0.3, 10)  # tangent to the outer wall x <= 0
    slide = np.zeros((1, 12, 2))
    slide[0, :, 0] = [1.0, 1.0, -2.0, 0.5, 3.0, -1.0, 1.0, 1.0, -0.2, 2.0, 2.0, 2.0]  # dz; dx = 0
    fast, vec = _both(sim, st, slide)
    _assert_same(fast, vec)
    assert np.all(fast.positions[0, :, 0] == AGENT_RADIUS)  # slid along the wall
    assert len(np.unique(fast.positions[0, :, 1])) > 6
    into = slide.copy()
    into[0, ::2, 1] = -1e-9  # every other move pushes a hair into the wall: rejected
    fast, vec = _both(sim, st, into)
    _assert_same(fast, vec)
    assert np.array_equal(fast.positions[0, 1], st.pos)
    # Corner of the room and near-tangent positions around the walls of the layout.
    rng = np.random.default_rng(0)
    starts = [np.array([AGENT_RADIUS, AGENT_RADIUS])]
    for w in sim.layout.walls:
        for x, z in ((w[0] - AGENT_RADIUS, (w[1] + w[3]) / 2), (w[2] + AGENT_RADIUS, (w[1] + w[3]) / 2),
                     ((w[0] + w[2]) / 2, w[1] - AGENT_RADIUS), ((w[0] + w[2]) / 2, w[3] + AGENT_RADIUS)):
            for ulps in (-2, 0, 2):
                p = np.array([x, z])
                p = p + ulps * np.spacing(p)
                if 0.0 < p[0] < 9.5 and 0.0 < p[1] < 9.5:
                    starts.append(p)
    n_blocked = 0
    for p in starts:
        acts = np.zeros((3, 8, 2))
        acts[0, :, 0] = rng.choice([-1.0, 1.0])  # along a horizontal wall: dx = 0
        acts[1, :, 1] = rng.choice([-1.0, 1.0])  # along a vertical wall: dz = 0
        acts[2] = rng.normal(0.0, 0.01, (8, 2))  # tiny moves
        fast, vec = _both(sim, NavState(p), acts)
        _assert_same(fast, vec)
        for i in range(3):
            _assert_same(*_both(sim, NavState(p), acts[i : i + 1]))
        n_blocked += int(np.sum(np.all(fast.positions[:, 1:] == fast.positions[:, :-1], axis=2)))
    assert n_blocked > 0  # some of these moves were rejected


def _on_circle(cx: float, cz: float, r2: float, ex0: float) -> tuple[float, float]:
    """A point (px, pz), px near cx + ex0 and pz > cz, whose float squared distance
    (px - cx)**2 + (pz - cz)**2, computed as the simulator does, equals ``r2`` exactly."""
    for k in range(100_000):
        px = cx + ex0 + k * 1e-9
        dx = px - cx
        pz0 = cz + math.sqrt(r2 - dx * dx)
        for j in range(-3, 4):
            pz = pz0 + j * float(np.spacing(pz0))
            dz = pz - cz
            if dx * dx + dz * dz == r2:
                return px, pz
    raise AssertionError("no exact point found")  # pragma: no cover


def test_scalar_exact_touch() -> None:
    """Moves ending exactly at touching distance (squared distance == the bound, both axes
    nonzero) of a wall corner and of a box are allowed, and exactly at the success radius do not
    succeed; a ``<=`` in any of the three tests fails here. Also the success reward at every t."""
    lay = make_layout("FourRooms", 3)  # the goal box is far from the cross's corner (1, 5)
    sim = NavSim(lay)
    s = lay.step_size
    a0 = -0.5
    mz = float(s * np.tanh(np.float64(a0)))  # the z move of action (a0, 0); its x move is 0
    gx, gz = lay.goals[0].tolist()
    rad2 = AGENT_RADIUS * AGENT_RADIUS
    cases = [((1.0, 5.0), rad2, 0.25, "wall"),
             ((gx, gz), (AGENT_RADIUS + lay.object_radius) ** 2, 0.6, "box"),
             ((gx, gz), lay.success_radius**2, 0.7, "goal")]
    for (cx, cz), r2, ex0, kind in cases:
        px, pz = _on_circle(cx, cz, r2, ex0)
        qz = pz - mz
        while qz + mz != pz:  # a start one move further out that lands on (px, pz) exactly
            qz = float(np.nextafter(qz, math.inf if qz + mz < pz else -math.inf))
        q = np.array([px, qz])
        assert not disc_hits(q[None], lay.walls, lay.goals, lay.object_radius)[0]
        acts = np.array([[[a0, 0.0], [a0, 0.0]]])
        fast, vec = _both(sim, NavState(q, 0.0, 5), acts)
        _assert_same(fast, vec)
        assert fast.positions[0, 1].tolist() == [px, pz], kind  # touching is no collision
        if kind == "wall":
            assert fast.positions[0, 2].tolist() == [px, pz]  # the next move would overlap
        # Touching the box is within the success radius; on its circle the goal is reached a step later.
        assert fast.success[0] == (kind != "wall") and fast.end_t[0] == (6 if kind == "box" else 7), kind
    # The success reward 1 - 0.2 t / T at every t: a start one move from the goal's radius.
    q = np.array([gx - lay.success_radius - 0.5 * s, gz])
    acts = np.array([[[0.0, 2.0]]])
    for t0 in range(lay.horizon):
        fast, vec = _both(sim, NavState(q, 0.0, t0), acts)
        _assert_same(fast, vec)
        assert fast.success[0] and fast.returns[0] == 1.0 - 0.2 * (t0 + 1) / lay.horizon


@pytest.mark.parametrize("strict", [False, True])
@pytest.mark.parametrize(("task", "seed"), [("MazeS3", 17), ("FourRooms", 4)])
def test_scalar_reaching_the_goal(task: str, seed: int, strict: bool) -> None:
    """Sequences that reach the goal (early end) agree, and so do small moves within the success
    radius but behind a wall, which the strict rule rejects (MazeS3 seed 17 has such points; in
    FourRooms no clear point within the radius is behind a wall)."""
    lay = make_layout(task, seed)
    sim = NavSim(lay, strict=strict)
    g = lay.goals[0]
    rng = np.random.default_rng(7)
    n_success = n_behind_wall = 0
    for k in range(40):
        reach = 2.5 if k % 2 else lay.success_radius
        while True:  # a clear start near the goal (every other one within the success radius)
            p = g + rng.uniform(-reach, reach, 2)
            if not disc_hits(p[None], lay.walls, lay.goals, lay.object_radius)[0] and (
                    reach > lay.success_radius or k % 4 == 2 or wall_between(p[None], g, lay.walls)[0]
                    or task == "FourRooms"):
                break
        t0 = int(rng.integers(0, lay.horizon - 30))
        d = g - p
        toward = np.tile([d[1], d[0]], (1, 30, 1)) * 5.0  # (a0, a1) heading for the goal
        acts = np.concatenate([toward, toward + rng.normal(0.0, 1.0, (2, 30, 2)),
                               rng.normal(0.0, 0.02, (2, 30, 2))])
        for tah in (False, True):
            fast, vec = _both(sim, NavState(p, 0.0, t0), acts, terminal_at_horizon=tah)
            _assert_same(fast, vec)
            for i in (0, 1, 3):
                _assert_same(*_both(sim, NavState(p, 0.0, t0), acts[i : i + 1], terminal_at_horizon=tah))
        n_success += int(fast.success.sum())
        within = np.sum((fast.positions - g) ** 2, axis=2) < lay.success_radius**2
        n_behind_wall += int(np.sum(within[:, 1:] & fast.alive[:, 1:] & wall_between(
            fast.positions[:, 1:].reshape(-1, 2), g, lay.walls).reshape(len(acts), -1)))
    assert n_success > 20
    if strict and task == "MazeS3":
        assert n_behind_wall > 20  # the strict rule kept these episodes running


def test_scalar_select_obj_timeout_success_and_ended_state() -> None:
    """SelectObj's timeout reward and success, and a rollout from an ended state."""
    lay = make_layout("SelectObj", 3)
    sim = NavSim(lay)
    T = lay.horizon
    rng = np.random.default_rng(11)
    for k in range(20):
        p = lay.goals[1] + rng.uniform(-1.2, 1.2, 2)
        acts = rng.normal(0.0, 1.0, (2, 10, 2))
        st = NavState(p, 0.1, T - 5 - (k % 3))
        for tah in (False, True):
            _assert_same(*_both(sim, st, acts, terminal_at_horizon=tah))
            _assert_same(*_both(sim, st, acts[:1], terminal_at_horizon=tah))
    ro = sim.rollout(NavState(lay.goals[1] + 0.3, 0.0, T - 2), np.zeros((1, 5, 2)))
    assert ro.success[0] and ro.done[0] and ro.end_t[0] == T
    ended = NavState(lay.start, 0.5, T, done=True, success=True)
    _assert_same(*_both(sim, ended, rng.normal(0.0, 1.0, (2, 6, 2))))
    _assert_same(*_both(sim, sim.initial_state(), np.zeros((1, 0, 2))))
    _assert_same(*_both(sim, sim.initial_state(), np.zeros((0, 5, 2))))


def test_dispatch_threshold() -> None:
    """Batches up to the threshold take the scalar path, larger ones the vectorised one."""
    sim = NavSim(make_layout("MazeS3", 0))
    calls: list[int] = []
    orig = NavSim._rollout_scalar

    def spy(self: NavSim, *args: object, **kw: object) -> Rollout:
        calls.append(1)
        return orig(self, *args, **kw)  # type: ignore[arg-type]

    acts = np.zeros((2 * sim_mod.SCALAR_MAX_BATCH, 3, 2))
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(NavSim, "_rollout_scalar", spy)
        sim.rollout(sim.initial_state(), acts[:1])
        assert calls == [1]
        sim.rollout(sim.initial_state(), acts[: sim_mod.SCALAR_MAX_BATCH])
        assert calls == [1, 1]
        sim.rollout(sim.initial_state(), acts[: sim_mod.SCALAR_MAX_BATCH + 1])
        sim.rollout(sim.initial_state(), acts)
        assert calls == [1, 1]
