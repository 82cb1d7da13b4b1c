"""Top-down RGB frames of the navigation tasks and a path plot for people (docs/tasks.md §6).

Frames are 80 wide x 60 high: the floor plan +-1 unit, widened to 4:3 around its centre. Column j
maps to world x and row i to world z, both increasing (row 0 is the smallest z, as in MiniWorld's
top view). Pixel (i, j) samples the world at its centre.

Everything static (void, floor, walls, goal boxes) is drawn once per layout into a cached
background; a frame is that background plus the agent, an oriented triangle (tip one agent radius
ahead along the heading, back corners at 0.75 * (-dir +- right), like MiniWorld's agent marker),
rasterised for all frames at once by half-plane tests on a small pixel patch around each agent.
Boxes and walls thinner than a pixel still cover the pixel holding their centre, so SelectObj's
0.1-unit boxes stay visible. Frames with ``alive=False`` (after an early end) are all zeros.

Headings follow :mod:`lap3.envs.nav.sim`: radians from +x towards +z.
"""

from __future__ import annotations

import math
import weakref
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from lap3.envs.nav.layouts import AGENT_RADIUS, NavLayout

FRAME_HEIGHT = 60
FRAME_WIDTH = 80
FRAME_EVERY = 20  # docs/tasks.md §6: frames every 20 steps
VOID_COLOUR = (40, 40, 40)
FLOOR_COLOUR = (170, 170, 170)
WALL_COLOUR = (110, 70, 40)
GOAL_COLOUR = (220, 30, 30)
AGENT_COLOUR = (30, 90, 240)

UInt8Array = NDArray[np.uint8]
FloatArray = NDArray[np.float64]
_BACKGROUNDS: weakref.WeakKeyDictionary[NavLayout, UInt8Array] = weakref.WeakKeyDictionary()


def view_box(layout: NavLayout) -> tuple[float, float, float]:
    """The frame's world window: ``(x_left, z_top, pixels_per_unit)`` (docs/tasks.md §6: floor +-1, 4:3)."""
    x0, z0, x1, z1 = (float(v) for v in layout.floor)
    w, h = x1 - x0 + 2.0, z1 - z0 + 2.0
    aspect = FRAME_WIDTH / FRAME_HEIGHT
    if w < aspect * h:
        w = aspect * h
    else:
        h = w / aspect
    cx, cz = (x0 + x1) / 2.0, (z0 + z1) / 2.0
    return cx - w / 2.0, cz - h / 2.0, FRAME_WIDTH / w


def _rect_slices(rect: FloatArray, x_left: float, z_top: float, ppu: float) -> tuple[slice, slice] | None:
    """Rows and columns whose pixel centres lie in ``rect``; at least the pixel holding its centre."""
    c0, r0, c1, r1 = ((rect[0] - x_left) * ppu, (rect[1] - z_top) * ppu,
                      (rect[2] - x_left) * ppu, (rect[3] - z_top) * ppu)
    spans = []
    for lo, hi, n in ((r0, r1, FRAME_HEIGHT), (c0, c1, FRAME_WIDTH)):
        a, b = math.ceil(lo - 0.5), math.floor(hi - 0.5)
        if b < a:  # thinner than a pixel
            a = b = math.floor((lo + hi) / 2.0)
        a, b = max(a, 0), min(b, n - 1)
        if b < a:
            return None  # outside the view
        spans.append(slice(a, b + 1))
    return spans[0], spans[1]


def _draw_background(layout: NavLayout) -> UInt8Array:
    x_left, z_top, ppu = view_box(layout)
    img = np.empty((FRAME_HEIGHT, FRAME_WIDTH, 3), dtype=np.uint8)
    img[:] = VOID_COLOUR
    half = layout.goal_size / 2.0
    layers = [(np.asarray(layout.floor, dtype=np.float64)[None, :], FLOOR_COLOUR),
              (np.asarray(layout.walls, dtype=np.float64).reshape(-1, 4), WALL_COLOUR),
              (np.concatenate([np.asarray(layout.goals) - half, np.asarray(layout.goals) + half], axis=1)
               .reshape(-1, 4), GOAL_COLOUR)]
    for rects, colour in layers:
        for rect in rects:
            sl = _rect_slices(rect, x_left, z_top, ppu)
            if sl is not None:
                img[sl[0], sl[1]] = colour
    return img


def background(layout: NavLayout) -> UInt8Array:
    """The static part of every frame of ``layout`` (floor, walls, goals), (60, 80, 3) uint8, cached.

    The returned array is read-only and shared; copy it before drawing on it.
    """
    img = _BACKGROUNDS.get(layout)
    if img is None:
        img = _draw_background(layout)
        img.setflags(write=False)
        _BACKGROUNDS[layout] = img
    return img


def _agent_pixels(layout: NavLayout, positions: FloatArray, headings: FloatArray,
                  frame_ids: NDArray[np.intp]) -> NDArray[np.intp]:
    """Flat pixel indices (frame * H * W + row * W + col) covered by each agent triangle."""
    x_left, z_top, ppu = view_box(layout)
    r = AGENT_RADIUS * ppu
    p = min(int(math.ceil(2.2 * r)) + 3, FRAME_HEIGHT)
    cx = (positions[:, 0] - x_left) * ppu  # pixel coordinates (column, row) of the centre
    cz = (positions[:, 1] - z_top) * ppu
    dx, dz = np.cos(headings) * r, np.sin(headings) * r
    vx = np.stack([cx + dx, cx + 0.75 * (-dx - dz), cx + 0.75 * (-dx + dz)], axis=1)  # (M, 3)
    vz = np.stack([cz + dz, cz + 0.75 * (-dz + dx), cz + 0.75 * (-dz - dx)], axis=1)
    j0 = np.clip(np.floor(cx).astype(np.intp) - p // 2, 0, FRAME_WIDTH - p)
    i0 = np.clip(np.floor(cz).astype(np.intp) - p // 2, 0, FRAME_HEIGHT - p)
    off = np.arange(p)
    qx = (j0[:, None] + off + 0.5)[:, None, :]  # (M, 1, P) pixel-centre columns
    qz = (i0[:, None] + off + 0.5)[:, :, None]  # (M, P, 1) pixel-centre rows
    pos = np.ones((len(cx), p, p), dtype=bool)
    neg = np.ones((len(cx), p, p), dtype=bool)
    for a in range(3):  # half-plane test against each edge, either winding
        b = (a + 1) % 3
        ex, ez = (vx[:, b] - vx[:, a])[:, None, None], (vz[:, b] - vz[:, a])[:, None, None]
        e = ex * (qz - vz[:, a, None, None]) - ez * (qx - vx[:, a, None, None])
        pos &= e >= 0.0
        neg &= e <= 0.0
    mask = pos | neg
    ci, cj = np.floor(cz).astype(np.intp) - i0, np.floor(cx).astype(np.intp) - j0
    ok = (ci >= 0) & (ci < p) & (cj >= 0) & (cj < p)
    mask[np.flatnonzero(ok), ci[ok], cj[ok]] = True  # the centre pixel is always the agent's
    m, ii, jj = np.nonzero(mask)
    return (frame_ids[m] * (FRAME_HEIGHT * FRAME_WIDTH) + (i0[m] + ii) * FRAME_WIDTH + j0[m] + jj)


def render_frames(layout: NavLayout, positions: FloatArray, headings: FloatArray,
                  alive: NDArray[np.bool_] | None = None) -> UInt8Array:
    """Render N top-down frames at once (docs/tasks.md §6).

    Args:
        layout: The episode geometry.
        positions: Agent centres (x, z), shape (N, 2).
        headings: Agent headings in radians (from +x towards +z), shape (N,).
        alive: Optional (N,) booleans; frames where it is False are all zeros.

    Returns:
        uint8 array (N, 60, 80, 3).

    Raises:
        ValueError: On inconsistent shapes.
    """
    pos = np.asarray(positions, dtype=np.float64)
    head = np.asarray(headings, dtype=np.float64)
    if pos.ndim != 2 or pos.shape[1] != 2:
        raise ValueError(f"positions: expected shape (N, 2), got {pos.shape}")
    n = pos.shape[0]
    if head.shape != (n,):
        raise ValueError(f"headings: expected shape ({n},), got {head.shape}")
    bg = background(layout)
    if alive is None:
        live = np.arange(n)
        out = np.empty((n, FRAME_HEIGHT, FRAME_WIDTH, 3), dtype=np.uint8)
        out[:] = bg
    else:
        al = np.asarray(alive, dtype=bool)
        if al.shape != (n,):
            raise ValueError(f"alive: expected shape ({n},), got {al.shape}")
        live = np.flatnonzero(al)
        if len(live) == n:
            out = np.empty((n, FRAME_HEIGHT, FRAME_WIDTH, 3), dtype=np.uint8)
            out[:] = bg
        else:
            out = np.zeros((n, FRAME_HEIGHT, FRAME_WIDTH, 3), dtype=np.uint8)
            out[live] = bg
    if len(live):
        idx = _agent_pixels(layout, pos[live], head[live], live)
        out.reshape(-1, 3)[idx] = AGENT_COLOUR
    return out


def frame_times(horizon: int, every: int = FRAME_EVERY) -> NDArray[np.intp]:
    """Step indices at which frames are taken: 0, every, 2 * every, ... <= horizon (docs/tasks.md §6)."""
    if horizon < 0 or every < 1:
        raise ValueError(f"frame_times: expected horizon >= 0 and every >= 1, got {horizon}, {every}")
    return np.arange(0, horizon + 1, every, dtype=np.intp)


def _frame_poses(positions: FloatArray, headings: FloatArray, alive: NDArray[np.bool_] | None,
                 every: int) -> tuple[FloatArray, FloatArray, NDArray[np.bool_] | None, int]:
    """Checked poses of B rollouts at :func:`frame_times`: positions (B F, 2), headings (B F,),
    liveness (B, F) or None, and F."""
    pos = np.asarray(positions, dtype=np.float64)
    if pos.ndim != 3 or pos.shape[2] != 2:
        raise ValueError(f"positions: expected shape (B, H+1, 2), got {pos.shape}")
    b, t1 = pos.shape[:2]
    head = np.asarray(headings, dtype=np.float64)
    if head.shape != (b, t1):
        raise ValueError(f"headings: expected shape ({b}, {t1}), got {head.shape}")
    ft = frame_times(t1 - 1, every)
    al = None
    if alive is not None:
        al_full = np.asarray(alive, dtype=bool)
        if al_full.shape != (b, t1):
            raise ValueError(f"alive: expected shape ({b}, {t1}), got {al_full.shape}")
        al = al_full[:, ft]
    return pos[:, ft].reshape(-1, 2), head[:, ft].reshape(-1), al, len(ft)


def rollout_frames(layout: NavLayout, positions: FloatArray, headings: FloatArray,
                   alive: NDArray[np.bool_] | None = None, every: int = FRAME_EVERY) -> UInt8Array:
    """Frames of B rollouts at :func:`frame_times` (docs/tasks.md §6: every 20 steps, zeros after an end).

    Args:
        layout: The episode geometry.
        positions: (B, H+1, 2) agent centres, as in the simulator's rollouts.
        headings: (B, H+1) headings.
        alive: Optional (B, H+1) liveness.
        every: Frame spacing in steps.

    Returns:
        uint8 array (B, F, 60, 80, 3) with F = len(frame_times(H, every)).
    """
    pos, head, al, f = _frame_poses(positions, headings, alive, every)
    frames = render_frames(layout, pos, head, None if al is None else al.reshape(-1))
    return frames.reshape(-1, f, FRAME_HEIGHT, FRAME_WIDTH, 3)


def rollout_agent_pixels(layout: NavLayout, positions: FloatArray, headings: FloatArray,
                         alive: NDArray[np.bool_] | None = None,
                         every: int = FRAME_EVERY) -> tuple[NDArray[np.bool_], NDArray[np.intp]]:
    """What :func:`rollout_frames` draws, without drawing it: the live frames (B, F) and the flat
    indices into (B, F, 60, 80) of the pixels it paints :data:`AGENT_COLOUR`, ascending. Every other
    pixel of a live frame is the :func:`background`'s; dead frames are all zeros.
    """
    pos, head, al, f = _frame_poses(positions, headings, alive, every)
    live = np.ones((len(pos) // f, f), dtype=bool) if al is None else al
    ids = np.flatnonzero(live)
    return live, _agent_pixels(layout, pos[ids], head[ids], ids)


def pose_features(positions: FloatArray, headings: FloatArray, alive: NDArray[np.bool_] | None = None,
                  every: int = FRAME_EVERY) -> FloatArray:
    """What the frames of B rollouts are rendered from, compactly: (B, 4 F) as (x, z, heading, alive).

    Storing these as a sample's features instead of 14,400 bytes per frame lets a latent map
    re-render the frames (:func:`render_poses`) exactly.
    """
    pos = np.asarray(positions, dtype=np.float64)
    b, t1 = pos.shape[:2]
    ft = frame_times(t1 - 1, every)
    al = np.ones((b, t1), bool) if alive is None else np.asarray(alive, dtype=bool)
    parts = [pos[:, ft], np.asarray(headings, dtype=np.float64)[:, ft, None], al[:, ft, None]]
    return np.concatenate(parts, axis=2).reshape(b, -1)


def render_poses(layout: NavLayout, poses: FloatArray) -> UInt8Array:
    """Frames (B, F, 60, 80, 3) from :func:`pose_features` rows (B, 4 F)."""
    p = np.asarray(poses, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] % 4:
        raise ValueError(f"poses: expected shape (B, 4 F), got {p.shape}")
    p = p.reshape(len(p), -1, 4)
    frames = render_frames(layout, p[..., :2].reshape(-1, 2), p[..., 2].ravel(), p[..., 3].ravel() > 0.5)
    return frames.reshape(p.shape[0], p.shape[1], FRAME_HEIGHT, FRAME_WIDTH, 3)


def plot_path(layout: NavLayout, positions: FloatArray, out_png: str | Path, title: str | None = None,
              alive: NDArray[np.bool_] | None = None) -> Path:
    """Draw a planned path over the layout for people and write a PNG.

    Args:
        layout: The episode geometry.
        positions: (T+1, 2) agent centres along the path (the start first).
        out_png: Output file.
        title: Optional figure title.
        alive: Optional (T+1,) liveness; the path is cut after the last live state.

    Returns:
        The written path.

    Raises:
        ImportError: If matplotlib is missing.
    """
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
        from matplotlib.patches import Circle, Rectangle
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError("plot_path needs matplotlib: pip install lap3[plots]") from exc
    pos = np.asarray(positions, dtype=np.float64)
    if pos.ndim != 2 or pos.shape[1] != 2 or len(pos) == 0:
        raise ValueError(f"positions: expected shape (T+1, 2), got {pos.shape}")
    if alive is not None:
        live = np.flatnonzero(np.asarray(alive, dtype=bool))
        pos = pos[: (int(live[-1]) + 1 if len(live) else 1)]
    fig = Figure(figsize=(7, 7), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    f = layout.floor
    ax.add_patch(Rectangle((f[0], f[1]), f[2] - f[0], f[3] - f[1], color=np.array(FLOOR_COLOUR) / 255))
    for w in np.asarray(layout.walls).reshape(-1, 4):
        ax.add_patch(Rectangle((w[0], w[1]), w[2] - w[0], w[3] - w[1], color=np.array(WALL_COLOUR) / 255))
    g = layout.goal_size
    for k, c in enumerate(np.asarray(layout.goals).reshape(-1, 2)):
        ax.add_patch(Rectangle((c[0] - g / 2, c[1] - g / 2), g, g, color=np.array(GOAL_COLOUR) / 255,
                               label="goal" if k == 0 else None))
        ax.add_patch(Circle((c[0], c[1]), layout.success_radius, fill=False, ls="--", color="tab:red"))
    ax.plot(pos[:, 0], pos[:, 1], "-", color="tab:blue", lw=1.5, label="path")
    ax.plot(pos[0, 0], pos[0, 1], "o", color="tab:green", ms=9, label="start")
    ax.plot(pos[-1, 0], pos[-1, 1], "X", color="k", ms=10, label="end")
    ax.add_patch(Circle((pos[-1, 0], pos[-1, 1]), AGENT_RADIUS, fill=False, color="k"))
    ax.set_xlim(f[0] - 1, f[2] + 1)
    ax.set_ylim(f[3] + 1, f[1] - 1)  # z grows downwards, as in the frames
    ax.set_aspect("equal")
    ax.set_xlabel("x")
    ax.set_ylabel("z")
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title(title or f"{layout.task} seed {layout.seed}")
    out = Path(out_png)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    return out
