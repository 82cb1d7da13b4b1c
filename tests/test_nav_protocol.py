"""Start distributions of FourRooms and SelectObj follow the authors' MiniWorld fork (docs/tasks.md §3-§4).

The geometry below is written out here, independently of ``lap3.envs.nav.layouts``, so that the
expected probabilities do not come from the code under test.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from lap3.envs.nav.layouts import make_layout

R = 0.4  # agent radius
HALF = 7.0  # FourRooms floor is [-7, 7]^2
# Regions as x_min, z_min, x_max, z_max: four 6x6 rooms, then four 2x2 corridor squares.
ROOMS = np.array([[-7, 1, -1, 7], [1, 1, 7, 7], [-7, -7, -1, -1], [1, -7, 7, -1]], dtype=float)
CORRIDORS = np.array([[-1, 5, 1, 7], [-1, -7, 1, -5], [-7, -1, -5, 1], [5, -1, 7, 1]], dtype=float)
REGIONS = np.concatenate([ROOMS, CORRIDORS])
CROSS = np.array([[-1, -5, 1, 5], [-5, -1, 5, 1]], dtype=float)  # the central obstacle

N_FOUR = 2000
N_SELECT = 500


def _wall_clearance(p: np.ndarray) -> np.ndarray:
    """Distance from each centre (B, 2) to the nearest obstacle (outer walls or the cross)."""
    outer = HALF - np.abs(p).max(axis=1)
    dx = np.maximum(np.maximum(CROSS[:, 0] - p[:, :1], p[:, :1] - CROSS[:, 2]), 0.0)
    dz = np.maximum(np.maximum(CROSS[:, 1] - p[:, 1:], p[:, 1:] - CROSS[:, 3]), 0.0)
    return np.minimum(outer, np.sqrt(dx * dx + dz * dz).min(axis=1))


def _region_of(p: np.ndarray) -> np.ndarray:
    """Index into REGIONS of the shrunk box [min + R, max - R] holding each start, -1 if none."""
    inside = ((p[:, None, :] >= REGIONS[None, :, :2] + R - 1e-12)
              & (p[:, None, :] <= REGIONS[None, :, 2:] - R + 1e-12)).all(axis=2)
    assert (inside.sum(axis=1) <= 1).all()  # the shrunk boxes are disjoint
    return np.where(inside.any(axis=1), inside.argmax(axis=1), -1)


def _expected_region_probs() -> np.ndarray:
    """P(region | accepted): area x (Monte-Carlo acceptance of a uniform draw in the shrunk box)."""
    rng = np.random.default_rng(12345)
    acc = np.empty(len(REGIONS))
    for i, (x0, z0, x1, z1) in enumerate(REGIONS):
        pts = rng.uniform([x0 + R, z0 + R], [x1 - R, z1 - R], size=(20_000, 2))
        acc[i] = np.mean(_wall_clearance(pts) >= R - 1e-9)
    w = (REGIONS[:, 2] - REGIONS[:, 0]) * (REGIONS[:, 3] - REGIONS[:, 1]) * acc
    return w / w.sum()


@pytest.fixture(scope="module")
def four_starts() -> np.ndarray:
    return np.array([make_layout("FourRooms", s).start for s in range(N_FOUR)])


@pytest.fixture(scope="module")
def select_layouts() -> list:
    return [make_layout("SelectObj", s) for s in range(N_SELECT)]


def test_four_rooms_start_in_shrunk_region_and_clear_of_walls(four_starts: np.ndarray) -> None:
    assert (_region_of(four_starts) >= 0).all()
    assert _wall_clearance(four_starts).min() >= R - 1e-9


def test_four_rooms_goal_is_point_symmetric(four_starts: np.ndarray) -> None:
    for s in range(50):
        lay = make_layout("FourRooms", s)
        np.testing.assert_array_equal(lay.goals, -lay.start[None, :])
        assert _wall_clearance(lay.goals)[0] >= R - 1e-9


def test_four_rooms_region_frequencies_are_area_weighted(four_starts: np.ndarray) -> None:
    p = _expected_region_probs()
    assert p[4:].sum() == pytest.approx(16 / 160, abs=1e-3)  # no draw is rejected here
    counts = np.bincount(_region_of(four_starts), minlength=len(REGIONS))
    p_corr = p[4:].sum()
    se = math.sqrt(N_FOUR * p_corr * (1 - p_corr))
    assert abs(counts[4:].sum() - N_FOUR * p_corr) < 4 * se
    for c, pi in zip(counts, p, strict=True):  # and each region on its own
        assert abs(c - N_FOUR * pi) < 4 * math.sqrt(N_FOUR * pi * (1 - pi))


@pytest.mark.parametrize("which", ["rooms", "corridors"])
def test_four_rooms_starts_reach_the_shrunk_box_edges(four_starts: np.ndarray, which: str) -> None:
    reg = _region_of(four_starts)
    sel = reg < 4 if which == "rooms" else reg >= 4
    p, boxes = four_starts[sel], REGIONS[reg[sel]]
    gaps = np.stack([p[:, 0] - (boxes[:, 0] + R), p[:, 1] - (boxes[:, 1] + R),
                     (boxes[:, 2] - R) - p[:, 0], (boxes[:, 3] - R) - p[:, 1]], axis=1)
    assert (gaps.min(axis=0) < 0.05).all(), gaps.min(axis=0)  # all four sides are reached


def test_select_obj_start_spread(select_layouts: list) -> None:
    starts = np.array([lay.start for lay in select_layouts])
    assert (np.abs(starts) <= 0.3).all()
    assert np.abs(starts).max() > 0.25
    for ax in range(2):
        assert np.abs(starts[:, ax]).max() > 0.25
        assert abs(starts[:, ax].mean()) < 0.04
    assert starts.std() == pytest.approx(0.6 / math.sqrt(12.0), abs=0.012)


def test_select_obj_box_rules(select_layouts: list) -> None:
    for lay in select_layouts:
        near, far = np.linalg.norm(lay.goals - lay.start, axis=1)
        assert 4.0 <= near <= 4.5
        assert 5.0 <= far <= 5.5
        assert 3.0 <= np.linalg.norm(lay.goals[0] - lay.goals[1]) <= 4.0
        assert (np.abs(lay.goals) <= 6.0 - 0.1 * math.sqrt(2.0) / 2.0).all()


@pytest.mark.parametrize("task", ["MazeS3", "FourRooms", "SelectObj"])
def test_layouts_deterministic_by_seed(task: str) -> None:
    for s in range(20):
        a, b = make_layout(task, s), make_layout(task, s)
        for name in ("walls", "floor", "start", "goals"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    starts = np.array([make_layout(task, s).start for s in range(20)])
    assert len(np.unique(starts, axis=0)) == 20
