"""The authors' latent from poses without drawing frames (lap3.latents.nav_pixels) gives the bits of
rendering them: the batch mean, the encodings of fit and of a later transform."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

import lap3.envs.nav.render as render
import lap3.latents.nav_cnn as lc
import lap3.latents.nav_cnn_authors as lca
from lap3.envs.nav.layouts import NavLayout, make_layout
from lap3.envs.nav.sim import NavSim


def old_fit(cnn: lc.RandomCNN3D, layout: NavLayout, poses: np.ndarray,
            chunk: int = 32) -> tuple[np.ndarray, np.ndarray, Callable[[np.ndarray], np.ndarray]]:
    """The former AuthorsCNNLatent.fit on a layout: render every frame, mean by an int64 sum, changed
    pixels by comparing frames with the background; (mean, encodings, encoder of new poses)."""
    fr = render.render_poses(layout, poses)
    mean = (fr.sum(axis=0, dtype=np.int64) / len(fr)).astype(np.float32)
    ref = render.background(layout)
    ref_d = np.abs(ref.astype(np.float32) - mean)
    tables = lc.PatternTables(cnn, lambda d: np.where(d[:, None, None, None], mean, ref_d))

    def delta(v: np.ndarray, t: np.ndarray, i: np.ndarray, j: np.ndarray) -> np.ndarray:
        return np.abs(v.astype(np.float32) - mean[t, i, j]) - ref_d[t, i, j]

    def enc(frames: np.ndarray) -> np.ndarray:
        return lc._encode_sparse(cnn, frames, ref, delta, tables, chunk, {})

    return mean, enc(fr), lambda p: enc(render.render_poses(layout, p))


def nav_poses(layout: NavLayout, n: int, sigma: float, seed: int) -> np.ndarray:
    """Pose features of n random-action rollouts; every third ends early (dead frames after)."""
    rng = np.random.default_rng(seed)
    sim = NavSim(layout)
    ro = sim.rollout(sim.initial_state(), rng.normal(0.0, sigma, (n, layout.horizon, 2)))
    alive = ro.alive.copy()
    for i in range(0, n, 3):
        alive[i, rng.integers(1, layout.horizon + 1) :] = False
    assert not alive[:, -1].all()
    return render.pose_features(ro.positions, ro.headings, alive)


def check_same_as_old(layout: NavLayout, poses: np.ndarray, new_poses: np.ndarray, seed: int, chunk: int,
                      monkeypatch: pytest.MonkeyPatch) -> None:
    mean, z, enc = old_fit(lc.RandomCNN3D(seed), layout, poses)
    z_new = enc(new_poses)
    lat = lca.AuthorsCNNLatent(seed=seed, layout=layout, chunk=chunk)
    with monkeypatch.context() as m:  # neither fit nor transform draws a frame
        m.setattr(render, "render_frames", _refuse)
        m.setattr(render, "render_poses", _refuse)
        lat.fit(np.zeros((len(poses), 1)), poses)
        got = lat.transform(np.zeros((len(poses), 1)), poses)
        got_new = lat.transform(np.zeros((len(new_poses), 1)), new_poses)
    assert lat.mean is not None and lat.mean.dtype == np.float32 and np.array_equal(lat.mean, mean)
    assert np.array_equal(got, z) and np.array_equal(np.signbit(got), np.signbit(z))
    assert np.array_equal(got_new, z_new) and np.array_equal(np.signbit(got_new), np.signbit(z_new))
    assert lat.frames is not None and np.array_equal(lat.frames, render.render_poses(layout, poses))


def _refuse(*args: object, **kw: object) -> None:
    raise AssertionError("frames were drawn")


@pytest.mark.parametrize("task", ["MazeS3", "FourRooms", "SelectObj"])
@pytest.mark.parametrize("sigma", [1.0, 8.0])
def test_fit_and_transform_equal_rendering_path(task: str, sigma: float,
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    layout = make_layout(task, 2)
    poses = nav_poses(layout, 45, sigma, seed=int(sigma))
    new = nav_poses(layout, 12, sigma, seed=100 + int(sigma))
    new[0, 3::4] = 0.0  # a sample dead from its first frame: no changed pixel at all
    check_same_as_old(layout, poses, new, seed=5, chunk=7 if sigma == 1.0 else 32, monkeypatch=monkeypatch)


@pytest.mark.parametrize("kind", ["agent-coloured patch", "all zeros"])
def test_backgrounds_the_agent_does_not_change(kind: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """Pixels where the background already has the agent's colour are not changed pixels; on an
    all-zero background a live frame still differs from a dead one by its agent."""
    layout = make_layout("SelectObj", 4)
    bg = render.background(layout).copy()
    if kind == "all zeros":
        bg[:] = 0
    else:  # around the start, where the agents are in the first frames
        x_left, z_top, ppu = render.view_box(layout)
        j, i = int((layout.start[0] - x_left) * ppu), int((layout.start[1] - z_top) * ppu)
        bg[i - 4 : i + 5, j - 6 : j + 3] = render.AGENT_COLOUR
    bg.setflags(write=False)
    monkeypatch.setitem(render._BACKGROUNDS, layout, bg)
    poses = nav_poses(layout, 30, 1.0, seed=3)
    poses[1:6, 4 * 2] = 1e3  # frame 2 live with its agent out of view: on zeros it reads as dead
    new = nav_poses(layout, 9, 8.0, seed=4)
    check_same_as_old(layout, poses, new, seed=1, chunk=8, monkeypatch=monkeypatch)
    # The sparse inputs themselves: what comparing the rendered frames with the background finds.
    from lap3.latents.nav_pixels import changed_pixels, pose_pixels

    dead, px = changed_pixels(bg, *pose_pixels(layout, poses))
    old_dead, (bb, tt, ii, jj) = lc._changed_pixels(render.render_poses(layout, poses), bg)
    if kind == "all zeros":  # the out-of-view frames, all zeros, read as dead there: the same volume
        assert old_dead[1:6, 2].all() and not dead[1:6, 2].any()
        old_dead[1:6, 2] = False
    assert np.array_equal(dead, old_dead)
    assert np.array_equal(px, ((bb * dead.shape[1] + tt) * bg.shape[0] + ii) * bg.shape[1] + jj)


def test_batch_mean_from_poses_equals_frame_sum() -> None:
    from lap3.latents.nav_pixels import frame_sums, pose_pixels

    layout = make_layout("MazeS3", 1)
    poses = nav_poses(layout, 25, 8.0, seed=0)
    live, px = pose_pixels(layout, poses)
    frames = render.render_poses(layout, poses)
    assert np.array_equal(live, frames.reshape(*live.shape, -1).any(axis=2))
    assert np.array_equal(frame_sums(render.background(layout), live, px), frames.sum(axis=0, dtype=np.int64))
    assert np.all(np.diff(px) > 0)  # ascending (sample, frame, pixel), each once
