"""Top-down frames of the navigation tasks (docs/tasks.md §6)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lap3.envs.nav.layouts import NavLayout
from lap3.envs.nav.render import (
    AGENT_COLOUR,
    FLOOR_COLOUR,
    GOAL_COLOUR,
    WALL_COLOUR,
    _draw_background,
    background,
    frame_times,
    plot_path,
    pose_features,
    render_frames,
    render_poses,
    rollout_agent_pixels,
    rollout_frames,
    view_box,
)


def make_test_layout(goal_size: float = 0.8, horizon: int = 40) -> NavLayout:
    """A 6 x 4 room (view 8 x 6 units, exactly 4:3: 10 pixels per unit) with one inner wall."""
    w = 0.25
    walls = np.array([[-w, -w, 0.0, 4.0 + w], [6.0, -w, 6.0 + w, 4.0 + w], [0.0, -w, 6.0, 0.0],
                      [0.0, 4.0, 6.0, 4.0 + w], [3.0, 0.0, 3.25, 2.5]])
    return NavLayout("Test", 0, walls, np.array([0.0, 0.0, 6.0, 4.0]), np.array([1.0, 1.0]),
                     np.array([[4.5, 1.0]]), goal_size, 0.3, horizon, True)


def pixel_of(layout: NavLayout, x: float, z: float) -> tuple[int, int]:
    x0, z0, ppu = view_box(layout)
    return int(math.floor((z - z0) * ppu)), int(math.floor((x - x0) * ppu))


def agent_mask(frame: np.ndarray) -> np.ndarray:
    return np.all(frame == np.array(AGENT_COLOUR, np.uint8), axis=-1)


def test_view_box_is_floor_plus_margin_at_4_3() -> None:
    x0, z0, ppu = view_box(make_test_layout())
    assert (x0, z0, ppu) == pytest.approx((-1.0, -1.0, 10.0))
    wide = NavLayout("Wide", 0, np.zeros((0, 4)), np.array([0.0, 0.0, 18.0, 2.0]), np.zeros(2),
                     np.zeros((0, 2)), 0.8, 0.3, 10, True)
    x0, z0, ppu = view_box(wide)  # 20 x 4 widened to 20 x 15, centred
    assert (x0, z0, ppu) == pytest.approx((-1.0, 1.0 - 7.5, 4.0))


def test_frame_shape_dtype_and_static_content() -> None:
    lay = make_test_layout()
    frames = render_frames(lay, np.array([[1.0, 1.0], [2.0, 3.0]]), np.array([0.0, 1.0]))
    assert frames.shape == (2, 60, 80, 3) and frames.dtype == np.uint8
    bg = background(lay)
    assert tuple(bg[pixel_of(lay, 4.5, 1.0)]) == GOAL_COLOUR
    assert tuple(bg[pixel_of(lay, 3.1, 1.0)]) == WALL_COLOUR
    assert tuple(bg[pixel_of(lay, 1.5, 3.5)]) == FLOOR_COLOUR
    # Off the agent, a frame is the background.
    for f in frames:
        assert np.array_equal(f[~agent_mask(f)], bg[~agent_mask(f)])


def test_dead_frames_are_zero() -> None:
    lay = make_test_layout()
    alive = np.array([True, False, True])
    frames = render_frames(lay, np.ones((3, 2)), np.zeros(3), alive)
    assert not frames[1].any()
    assert frames[0].any() and frames[2].any()
    assert not render_frames(lay, np.ones((2, 2)), np.zeros(2), np.zeros(2, bool)).any()


def test_agent_colour_at_agent_pixel() -> None:
    lay = make_test_layout()
    rng = np.random.default_rng(0)
    pos = rng.uniform([0.5, 0.5], [2.5, 3.5], size=(20, 2))
    frames = render_frames(lay, pos, rng.uniform(-np.pi, np.pi, 20))
    for f, (x, z) in zip(frames, pos, strict=True):
        assert tuple(f[pixel_of(lay, x, z)]) == AGENT_COLOUR


@pytest.mark.parametrize("heading", [0.0, math.pi / 2, math.pi, -math.pi / 2, 0.7, -2.5])
def test_triangle_points_along_heading(heading: float) -> None:
    # A 2 x 1 floor: a 4 x 3 view, 20 pixels per unit, so the agent spans about 16 pixels.
    lay = NavLayout("Small", 0, np.zeros((0, 4)), np.array([0.0, 0.0, 2.0, 1.0]), np.zeros(2),
                    np.zeros((0, 2)), 0.8, 0.3, 10, True)
    x, z = 1.03, 0.52
    f = render_frames(lay, np.array([[x, z]]), np.array([heading]))[0]
    rows, cols = np.nonzero(agent_mask(f))
    x0, z0, ppu = view_box(lay)
    dx, dz = (cols + 0.5) / ppu + x0 - x, (rows + 0.5) / ppu + z0 - z
    along = dx * math.cos(heading) + dz * math.sin(heading)
    across = -dx * math.sin(heading) + dz * math.cos(heading)
    # Tip one radius (0.4) ahead; back edge 0.3 behind and 0.6 wide, so the centroid lies behind.
    assert along.max() > 0.3 and along.min() > -0.36
    assert along.mean() < -0.03 and abs(across.mean()) < 0.03
    assert np.ptp(across[along < -0.2]) > 0.4 and np.ptp(across[along > 0.25]) < 0.2
    other = render_frames(lay, np.array([[x, z]]), np.array([heading + math.pi]))[0]
    assert not np.array_equal(agent_mask(f), agent_mask(other))


def test_background_cached_equals_uncached() -> None:
    lay = make_test_layout()
    bg = background(lay)
    assert bg is background(lay)
    assert not bg.flags.writeable
    assert np.array_equal(bg, _draw_background(lay))
    assert np.array_equal(background(make_test_layout()), bg)  # a new layout object: same picture


def test_tiny_goal_still_visible() -> None:
    lay = make_test_layout(goal_size=0.01)
    assert (background(lay) == np.array(GOAL_COLOUR, np.uint8)).all(axis=-1).sum() >= 1


def test_frame_times_and_rollout_frames() -> None:
    assert len(frame_times(216)) == 11 and len(frame_times(250)) == 13 and len(frame_times(200)) == 11
    assert list(frame_times(45)) == [0, 20, 40]
    lay = make_test_layout(horizon=40)
    rng = np.random.default_rng(1)
    b, h = 4, 40
    pos = np.clip(1.0 + np.cumsum(rng.normal(0, 0.05, (b, h + 1, 2)), axis=1), 0.5, 2.5)
    head = rng.uniform(-np.pi, np.pi, (b, h + 1))
    alive = np.ones((b, h + 1), bool)
    alive[1, 25:] = False  # ended early at step 24
    fr = rollout_frames(lay, pos, head, alive)
    assert fr.shape == (b, 3, 60, 80, 3)
    assert not fr[1, 2].any() and fr[1, 1].any()
    assert np.array_equal(fr[0, 1], render_frames(lay, pos[0, 20:21], head[0, 20:21])[0])
    assert np.array_equal(render_poses(lay, pose_features(pos, head, alive)), fr)
    with pytest.raises(ValueError, match="headings"):
        rollout_frames(lay, pos, head[:, :-1], alive)
    for al in (alive, None):  # the agent pixels alone rebuild the frames
        live, px = rollout_agent_pixels(lay, pos, head, al)
        assert live.shape == (b, 3) and np.all(np.diff(px) > 0)
        rebuilt = np.zeros((b, 3, 60, 80, 3), np.uint8)
        rebuilt[live] = background(lay)
        rebuilt.reshape(-1, 3)[px] = AGENT_COLOUR
        assert np.array_equal(rebuilt, rollout_frames(lay, pos, head, al))
    with pytest.raises(ValueError, match="alive"):
        rollout_agent_pixels(lay, pos, head, alive[:, :-1])


def test_bad_shapes_raise() -> None:
    lay = make_test_layout()
    with pytest.raises(ValueError, match="positions"):
        render_frames(lay, np.zeros((3, 3)), np.zeros(3))
    with pytest.raises(ValueError, match="alive"):
        render_frames(lay, np.zeros((3, 2)), np.zeros(3), np.ones(2, bool))


def test_plot_path_writes_png(tmp_path) -> None:  # type: ignore[no-untyped-def]
    pytest.importorskip("matplotlib")
    lay = make_test_layout()
    path = np.stack([np.linspace(1.0, 4.0, 30), np.linspace(1.0, 3.0, 30)], axis=1)
    out = plot_path(lay, path, tmp_path / "sub" / "path.png", title="test")
    data = out.read_bytes()
    assert len(data) > 1000 and data[:8] == b"\x89PNG\r\n\x1a\n"
