"""Geometry of the navigation tasks, generated deterministically per seed (appendix H.1; docs/tasks.md §2-§4).

Coordinates are world (x, z), as in MiniWorld's floor plan. Actions move the agent by
(dx, dz) = s * (tanh(a1), tanh(a0)) (docs/tasks.md §1: dz = s tanh(a0), dx = s tanh(a1)).

Walls are axis-aligned rectangles, outer boundary included. Goal boxes are obstacles too; as in
MiniWorld (whose entities collide as discs of radius = half their horizontal diagonal), a box of
side ``a`` collides as a disc of radius ``a * sqrt(2) / 2`` (:attr:`NavLayout.object_radius`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

AGENT_RADIUS = 0.4
TASKS = ("MazeS3", "FourRooms", "SelectObj")
"""The paper's three tasks (its tables' columns)."""
MAZE_SIZES = {"MazeS3": 3, "MazeS4": 4, "MazeS5": 5}
"""Rooms per side of each maze task; MazeS4 and MazeS5 are MiniWorld's larger mazes, harder than
the paper's tasks (issue 16)."""
ALL_TASKS = TASKS + tuple(t for t in MAZE_SIZES if t not in TASKS)
MAZE_STEPS_PER_ROOM = 24
"""MiniWorld's Maze: an episode lasts rows x cols x 24 steps (MazeS3: 216)."""
WALL_THICKNESS = 0.25  # outer boundary walls lie just outside the floor

# MazeS3 geometry (appendix H.1): 3x3 rooms of 3x3 units, 0.25 gaps (MazeS4, MazeS5: 4x4, 5x5).
MAZE_ROOMS = 3
MAZE_ROOM = 3.0
MAZE_GAP = 0.25
MAZE_PITCH = MAZE_ROOM + MAZE_GAP


@dataclass(frozen=True, eq=False)
class NavLayout:
    """One episode's geometry.

    Attributes:
        task: Task name (one of :data:`ALL_TASKS`).
        seed: Environment seed the layout was generated from.
        walls: Axis-aligned obstacle rectangles, shape (K, 4): x_min, z_min, x_max, z_max
            (outer walls included, so the agent can never leave the floor).
        floor: The floor plan's extent: x_min, z_min, x_max, z_max.
        start: Agent start position (x, z), shape (2,).
        goals: Goal box centres, shape (G, 2) (SelectObj: row 0 near box, row 1 far box).
        goal_size: Side length of the goal boxes.
        step_size: s, the per-step move length scale.
        horizon: Episode length T.
        early_end: Whether reaching the goal ends the episode (not for SelectObj).
    """

    task: str
    seed: int
    walls: FloatArray
    floor: FloatArray
    start: FloatArray
    goals: FloatArray
    goal_size: float
    step_size: float
    horizon: int
    early_end: bool

    @property
    def object_radius(self) -> float:
        """Collision (and success) radius of a goal box: half its diagonal, MiniWorld-style."""
        return self.goal_size * math.sqrt(2.0) / 2.0

    @property
    def success_radius(self) -> float:
        """Centre distance below which the goal counts as reached: r_box + r_agent + 1.1 s.

        The paper's centre-distance rule (appendix H.1; docs/tasks.md §5)."""
        return self.object_radius + AGENT_RADIUS + 1.1 * self.step_size


def disc_hits(points: FloatArray, walls: FloatArray, objects: FloatArray, r_obj: float,
              radius: float = AGENT_RADIUS) -> BoolArray:
    """Whether discs of ``radius`` centred at ``points`` (B, 2) intersect any wall or object disc.

    Uses the clamped distance from each centre to each rectangle; touching (distance equal to the
    radius) is not an intersection, so a start 0.4 from a wall is valid.

    Args:
        points: Disc centres, shape (B, 2).
        walls: Rectangles (K, 4) as x_min, z_min, x_max, z_max.
        objects: Object disc centres (G, 2).
        r_obj: Object disc radius.
        radius: Agent disc radius.

    Returns:
        Boolean array (B,).
    """
    x = points[:, 0:1]
    z = points[:, 1:2]
    dx = np.maximum(np.maximum(walls[:, 0] - x, x - walls[:, 2]), 0.0)
    dz = np.maximum(np.maximum(walls[:, 1] - z, z - walls[:, 3]), 0.0)
    hit: BoolArray = (dx * dx + dz * dz < radius * radius).any(axis=1)
    if len(objects):
        ox = x - objects[:, 0]
        oz = z - objects[:, 1]
        hit |= (ox * ox + oz * oz < (radius + r_obj) ** 2).any(axis=1)
    return hit


def wall_between(points: FloatArray, target: FloatArray, walls: FloatArray) -> BoolArray:
    """Whether the segment from each of ``points`` (B, 2) to ``target`` (2,) crosses the
    interior of a wall rectangle (K, 4) (slab clipping, Liang-Barsky); grazing a wall's edge or
    corner does not count. The strict success rule: no wall between agent and goal.
    """
    p = np.asarray(points, dtype=np.float64)
    d = np.asarray(target, dtype=np.float64)[None, :] - p  # (B, 2)
    t_in = np.zeros((len(p), len(walls)))
    t_out = np.ones((len(p), len(walls)))
    inside: BoolArray = np.ones((len(p), len(walls)), dtype=bool)
    for ax, (lo, hi) in enumerate(((0, 2), (1, 3))):
        da = d[:, ax : ax + 1]
        pa = p[:, ax : ax + 1]
        par = da == 0.0
        with np.errstate(divide="ignore", invalid="ignore"):
            a = (walls[:, lo] - pa) / da
            b = (walls[:, hi] - pa) / da
        t_in = np.where(par, t_in, np.maximum(t_in, np.minimum(a, b)))
        t_out = np.where(par, t_out, np.minimum(t_out, np.maximum(a, b)))
        inside = inside & (~par | ((pa > walls[:, lo]) & (pa < walls[:, hi])))
    return np.asarray((inside & (t_out > t_in)).any(axis=1), dtype=bool)


def _outer_walls(x0: float, z0: float, x1: float, z1: float) -> list[list[float]]:
    w = WALL_THICKNESS
    return [[x0 - w, z0 - w, x0, z1 + w], [x1, z0 - w, x1 + w, z1 + w],
            [x0, z0 - w, x1, z0], [x0, z1, x1, z1 + w]]


def carve_maze(rng: np.random.Generator, rooms: int = MAZE_ROOMS
               ) -> tuple[list[tuple[int, int]], set[frozenset[tuple[int, int]]]]:
    """Recursive-backtracker maze over rooms x rooms rooms, from the top-left room (0, 0)
    (appendix H.1; the paper's MazeS3 has 3 x 3).

    Rooms are (i, j) = (column along x, row along z). Neighbours are tried in a random order
    (MiniWorld's ``visit``), consuming one ``rng.permutation(4)`` per visited room.

    Args:
        rng: Generator consumed by the maze.
        rooms: Rooms per side.

    Returns:
        The rooms in first-visit order (the goal goes in the last one) and the carved connections.
    """
    moves = ((0, 1), (0, -1), (-1, 0), (1, 0))
    order: list[tuple[int, int]] = []
    carved: set[frozenset[tuple[int, int]]] = set()

    def visit(room: tuple[int, int]) -> None:
        order.append(room)
        for k in rng.permutation(4):
            di, dj = moves[int(k)]
            nxt = (room[0] + di, room[1] + dj)
            if not (0 <= nxt[0] < rooms and 0 <= nxt[1] < rooms) or nxt in order:
                continue
            carved.add(frozenset((room, nxt)))
            visit(nxt)

    visit((0, 0))
    return order, carved


def maze_room_box(room: tuple[int, int]) -> tuple[float, float, float, float]:
    """Extent x_min, z_min, x_max, z_max of maze room (i, j): [i*3.25, i*3.25+3] per axis."""
    x0, z0 = room[0] * MAZE_PITCH, room[1] * MAZE_PITCH
    return x0, z0, x0 + MAZE_ROOM, z0 + MAZE_ROOM


def _maze(seed: int, rng: np.random.Generator, rooms: int = MAZE_ROOMS) -> NavLayout:
    """A maze of rooms x rooms rooms; MiniWorld's Maze gives it rows x cols x 24 steps."""
    order, carved = carve_maze(rng, rooms)
    size = rooms * MAZE_PITCH - MAZE_GAP  # 9.5 for MazeS3
    walls = _outer_walls(0.0, 0.0, size, size)
    for gi in range(rooms - 1):  # junction pieces between four rooms always remain
        for gj in range(rooms - 1):
            gx, gz = gi * MAZE_PITCH + MAZE_ROOM, gj * MAZE_PITCH + MAZE_ROOM
            walls.append([gx, gz, gx + MAZE_GAP, gz + MAZE_GAP])
    for i in range(rooms):
        for j in range(rooms):
            x0, z0, x1, z1 = maze_room_box((i, j))
            if i + 1 < rooms and frozenset(((i, j), (i + 1, j))) not in carved:
                walls.append([x1, z0, x1 + MAZE_GAP, z1])
            if j + 1 < rooms and frozenset(((i, j), (i, j + 1))) not in carved:
                walls.append([x0, z1, x1, z1 + MAZE_GAP])
    start = rng.uniform(AGENT_RADIUS, MAZE_ROOM - AGENT_RADIUS, size=2)
    goal_size = 0.8
    r_obj = goal_size * math.sqrt(2.0) / 2.0
    x0, z0, _, _ = maze_room_box(order[-1])
    # The box's collision disc fits inside the last-visited room.
    goal = np.array([x0, z0]) + rng.uniform(r_obj, MAZE_ROOM - r_obj, size=2)
    return NavLayout(f"MazeS{rooms}", seed, np.array(walls, dtype=np.float64),
                     np.array([0.0, 0.0, size, size]), start, goal[None, :], goal_size, 0.3,
                     rooms * rooms * MAZE_STEPS_PER_ROOM, True)


# FourRooms free floor: four 6x6 corner rooms and four 2x2 corridors along the outer edge, each as
# x_min, z_min, x_max, z_max. These are the 8 regions the start is drawn from (docs/tasks.md §3).
FOUR_ROOMS_FREE = np.array([
    [-7.0, 1.0, -1.0, 7.0], [1.0, 1.0, 7.0, 7.0], [-7.0, -7.0, -1.0, -1.0], [1.0, -7.0, 7.0, -1.0],
    [-1.0, 5.0, 1.0, 7.0], [-1.0, -7.0, 1.0, -5.0], [-7.0, -1.0, -5.0, 1.0], [5.0, -1.0, 7.0, 1.0],
])
# The cross-shaped central obstacle: everything in [-7, 7]^2 that is not free floor.
FOUR_ROOMS_CROSS = [[-1.0, -5.0, 1.0, 5.0], [-5.0, -1.0, 5.0, 1.0]]


def _four_rooms(seed: int, rng: np.random.Generator) -> NavLayout:
    """FourRooms layout; the start follows the authors' MiniWorld fork (docs/tasks.md §3).

    A region of :data:`FOUR_ROOMS_FREE` (rooms and corridor squares) is chosen with probability
    proportional to its area, the agent's centre is drawn uniformly in [min + r, max - r] per axis
    of that region (r = :data:`AGENT_RADIUS`), and the draw (region and point) is repeated while
    the agent's disc overlaps a wall. In this geometry the shrunk boxes keep the disc clear of
    every wall (at most tangent), so no draw is rejected: a corridor square is picked with
    probability 16/160. The goal is at -start.
    """
    walls = np.array(_outer_walls(-7.0, -7.0, 7.0, 7.0) + FOUR_ROOMS_CROSS, dtype=np.float64)
    areas = (FOUR_ROOMS_FREE[:, 2] - FOUR_ROOMS_FREE[:, 0]) * (FOUR_ROOMS_FREE[:, 3] - FOUR_ROOMS_FREE[:, 1])
    no_objects = np.zeros((0, 2))
    for _ in range(10_000):  # region by area, uniform in the box shrunk by r, reject wall contact
        box = FOUR_ROOMS_FREE[rng.choice(len(areas), p=areas / areas.sum())]
        start = rng.uniform(box[:2] + AGENT_RADIUS, box[2:] - AGENT_RADIUS)
        if not disc_hits(start[None, :], walls, no_objects, 0.0, radius=AGENT_RADIUS)[0]:
            break
    else:  # pragma: no cover - every draw is accepted in this geometry
        raise RuntimeError("FourRooms: could not place the agent")
    # Point symmetry: -start is free too, and an 0.8 box fits where a 0.4-radius disc does.
    return NavLayout("FourRooms", seed, walls, np.array([-7.0, -7.0, 7.0, 7.0]), start, -start[None, :],
                     0.8, 0.2, 250, True)


def _select_obj(seed: int, rng: np.random.Generator) -> NavLayout:
    """SelectObj layout (docs/tasks.md §4).

    The start is uniform in [-0.3, 0.3]² around the room's centre, as in the authors' MiniWorld
    fork (their ``uniform(5.7, 6.3)`` per axis in coordinates centred at 6; lap3's centre is 0).
    The near box is 4-4.5 and the far box 5-5.5 from the start, the two 3-4 apart and inside the
    room, all by rejection sampling.
    """
    half = 6.0
    walls = np.array(_outer_walls(-half, -half, half, half), dtype=np.float64)
    goal_size = 0.1
    r_obj = goal_size * math.sqrt(2.0) / 2.0
    start = rng.uniform(-0.3, 0.3, size=2)
    for _ in range(100_000):  # rejection sample (acceptance is about 8 %)
        ang = rng.uniform(0.0, 2.0 * math.pi, size=2)
        dist = np.array([rng.uniform(4.0, 4.5), rng.uniform(5.0, 5.5)])
        boxes = start + dist[:, None] * np.stack([np.cos(ang), np.sin(ang)], axis=1)
        sep = float(np.linalg.norm(boxes[0] - boxes[1]))
        if 3.0 <= sep <= 4.0 and bool(np.all(np.abs(boxes) <= half - r_obj)):
            break
    else:  # pragma: no cover
        raise RuntimeError("SelectObj: could not place the boxes")
    return NavLayout("SelectObj", seed, walls, np.array([-half, -half, half, half]), start, boxes,
                     goal_size, 0.05, 200, False)


def make_layout(task: str, seed: int) -> NavLayout:
    """Generate the layout of ``task`` for environment ``seed`` (appendix H.1; docs/tasks.md §2-§4).

    Deterministic: all randomness comes from ``numpy.random.default_rng(seed)``.

    Args:
        task: One of "MazeS3", "FourRooms", "SelectObj" (the paper's), or the larger mazes
            "MazeS4", "MazeS5".
        seed: Non-negative integer environment seed (trial i uses seed i).

    Returns:
        The episode's :class:`NavLayout`.

    Raises:
        ValueError: If ``task`` is unknown or ``seed`` is negative.
        TypeError: If ``seed`` is not an integer.
    """
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer):
        raise TypeError(f"seed must be an int, got {type(seed).__name__}")
    if seed < 0:
        raise ValueError(f"seed must be non-negative, got {seed}")
    builders: dict[str, Callable[[int, np.random.Generator], NavLayout]] = {
        "FourRooms": _four_rooms, "SelectObj": _select_obj,
        **{name: partial(_maze, rooms=n) for name, n in MAZE_SIZES.items()}}
    if task not in builders:
        raise ValueError(f"unknown navigation task {task!r}; expected one of {ALL_TASKS}")
    seed = int(seed)
    layout = builders[task](seed, np.random.default_rng(seed))
    for arr in (layout.walls, layout.floor, layout.start, layout.goals):
        arr.setflags(write=False)
    return layout
