"""The MiniGrid CNN latent (docs/tasks.md §8) and the incremental frame encoder."""

from __future__ import annotations

import numpy as np
import pytest

from lap3.latents.grid_cnn import GridCNN, avg_pool_axis, grid_cnn_output_shape

pytest.importorskip("minigrid")

from lap3.envs import minigrid_tasks as mt  # noqa: E402
from lap3.tasks.minigrid import MiniGridObjective  # noqa: E402


def test_output_shape_follows_grid_and_episode():
    assert grid_cnn_output_shape(18, 6, 6) == (6, 3, 3, 3)  # DoorKey-6x6: 180 steps
    assert grid_cnn_output_shape(32, 8, 8) == (6, 4, 4, 4)  # DoorKey-8x8: 320 steps
    assert grid_cnn_output_shape(12, 25, 25) == (6, 3, 4, 4)  # MultiRoom-N6: 120 steps
    assert grid_cnn_output_shape(1, 2, 2) == (6, 1, 2, 2)  # never pooled below 3 (or its size)


def test_avg_pool_matches_a_direct_window_average():
    y = np.random.default_rng(0).normal(size=(2, 7, 4, 3, 5)).astype(np.float32)
    out = avg_pool_axis(y, 1)
    pad = np.pad(y, ((0, 0), (1, 1), (0, 0), (0, 0), (0, 0)))
    ref = np.stack([pad[:, 2 * u : 2 * u + 3].sum(axis=1) / 3 for u in range(4)], axis=1)
    np.testing.assert_allclose(out, ref, rtol=1e-6, atol=1e-7)
    assert avg_pool_axis(y, 3) is y  # length 3 would pool to 2 < 3: left as is


@pytest.mark.parametrize("name", list(mt.TASKS))
def test_latent_shape_and_sparse_pass_for_every_task(name):
    obj = MiniGridObjective(name, seed=2)
    X = 2.0 * np.random.default_rng(1).normal(size=(6, obj.dim))
    ro = obj.rollout(X)
    feats = obj.features(ro)
    e = obj._env.unwrapped
    c, f, w, h = grid_cnn_output_shape(obj.horizon // mt.FRAME_EVERY, e.width, e.height)
    assert feats is not None and feats.shape == (6, c * f * w * h) == (6, obj.n_features)
    dense = GridCNN(seed=2).encode(ro.frames)
    np.testing.assert_allclose(feats, dense, rtol=1e-5, atol=1e-6)
    assert np.isfinite(feats).all() and np.ptp(feats, axis=0).max() > 0


def test_sparse_pass_with_dead_frames_equals_dense():
    """Early ends (zero frames) and changed cells go through the sparse first layer exactly."""
    rng = np.random.default_rng(3)
    ref = rng.integers(0, 6, size=(7, 5, 3)).astype(np.uint8)
    frames = np.broadcast_to(ref, (4, 6, 7, 5, 3)).copy()
    frames[0, 3:] = 0
    frames[1, 1, 2, 3] = (10, 0, 2)
    frames[2, 5, 0, 0] = (4, 1, 1)
    frames[3, :] = 0
    cnn = GridCNN(seed=5)
    np.testing.assert_allclose(cnn.encode(frames, ref), cnn.encode(frames), rtol=1e-5, atol=1e-6)
    with pytest.raises(ValueError, match="frames: expected"):
        cnn.encode(frames[0])
    with pytest.raises(ValueError, match="reference: expected"):
        cnn.encode(frames, ref[:3])


@pytest.mark.parametrize("name", list(mt.TASKS))
def test_frame_encoder_equals_full_grid_along_random_rollouts(name):
    env = mt.make_env(name)
    e = env.unwrapped
    rng = np.random.default_rng(4)
    e.reset(seed=1)
    enc = mt.FrameEncoder(e)
    s0 = mt.snapshot(e)
    assert not enc.fallback
    for _ in range(8):
        mt.restore(e, s0)
        for _ in range(mt.TASKS[name].max_steps):
            _, _, term, trunc, _ = e.step(int(rng.choice(6, p=[0.15, 0.15, 0.3, 0.15, 0.1, 0.15])))
            np.testing.assert_array_equal(enc.frame(), e.full_grid())
            if term or trunc:
                break


def test_affine_pass_is_per_sample_and_caches_nothing_wrong():
    """The reference path (pattern features + changed cells times the cached linear responses): a
    sample's features do not depend on its batch, nor on what the caches held before; and they
    follow the dense pass on frames the caches have never seen."""
    rng = np.random.default_rng(7)
    ref = rng.integers(0, 6, size=(6, 6, 3)).astype(np.uint8)
    frames = np.broadcast_to(ref, (9, 8, 6, 6, 3)).copy()
    for i in range(9):  # a few changed cells per sample, some early ends
        for _ in range(5):
            frames[i, rng.integers(8), rng.integers(6), rng.integers(6)] = rng.integers(0, 11, size=3)
        if i % 3 == 0:
            frames[i, rng.integers(1, 8):] = 0
    cnn = GridCNN(seed=1)
    batch = cnn.encode(frames, ref)
    fresh = GridCNN(seed=1)
    one = np.concatenate([fresh.encode(frames[i : i + 1], ref) for i in reversed(range(9))])[::-1]
    assert np.array_equal(one, batch)
    np.testing.assert_allclose(batch, cnn.encode(frames), rtol=1e-5, atol=1e-6)
    other = frames.copy()
    other[:, :, 0, 0] = (2, 1, 0)  # cells and patterns no cache has seen
    np.testing.assert_allclose(cnn.encode(other, ref), cnn.encode(other), rtol=1e-5, atol=1e-6)
