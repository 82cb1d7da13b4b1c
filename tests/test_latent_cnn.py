"""The random-CNN partition latent (docs/tasks.md §6), its cached, sparse evaluation (docs/pitfalls.md §6)."""

from __future__ import annotations

import numpy as np
import pytest

import lap3.latents.nav_cnn as lc
import lap3.latents.nav_cnn_authors as lca
from lap3.envs.nav.layouts import NavLayout
from lap3.envs.nav.render import background, pose_features, rollout_frames
from lap3.latents import available_latents, make_latent


def maze_like_layout() -> NavLayout:
    """A 9.5 x 9.5 floor with a few inner walls (MazeS3-sized view), built by hand."""
    walls = np.array([[-0.25, -0.25, 0.0, 9.75], [9.5, -0.25, 9.75, 9.75], [0.0, -0.25, 9.5, 0.0],
                      [0.0, 9.5, 9.5, 9.75], [3.0, 0.0, 3.25, 6.25], [6.25, 3.25, 6.5, 9.5]])
    return NavLayout("Test", 0, walls, np.array([0.0, 0.0, 9.5, 9.5]), np.array([1.5, 1.5]),
                     np.array([[8.0, 8.0]]), 0.8, 0.3, 200, True)


def random_rollouts(b: int, horizon: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    pos = np.clip(1.5 + np.cumsum(rng.normal(0.0, 0.3, (b, horizon + 1, 2)), axis=1), 0.4, 9.1)
    head = rng.uniform(-np.pi, np.pi, (b, horizon + 1))
    alive = np.ones((b, horizon + 1), bool)
    for i in range(0, b, 3):  # a third end early, at various steps
        alive[i, rng.integers(1, horizon + 1) :] = False
    return pos, head, alive


@pytest.fixture(scope="module")
def rollouts() -> dict[str, np.ndarray]:
    lay = maze_like_layout()
    pos, head, alive = random_rollouts(24, 200)
    return {"pos": pos, "head": head, "alive": alive, "frames": rollout_frames(lay, pos, head, alive)}


@pytest.mark.parametrize(("horizon", "n_frames"), [(216, 11), (250, 13), (200, 11)])
def test_output_size_960_for_paper_horizons(horizon: int, n_frames: int) -> None:
    assert lc.cnn_output_shape(n_frames) == (6, 2, 8, 10)
    feat = lc.CNNFeaturizer(background(maze_like_layout()))
    assert feat.n_features(n_frames) == 960
    frames = np.broadcast_to(feat.background, (2, n_frames, 60, 80, 3)).copy()
    frames[1, -1] = 0
    assert feat.encode(frames).shape == (2, 960)


def test_other_sizes_work_and_match_dense() -> None:
    rng = np.random.default_rng(3)
    for f, h, w in [(1, 60, 80), (5, 20, 24), (4, 7, 5)]:  # 7 x 5 x 3 bytes: the generic pixel path
        bg = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
        frames = np.broadcast_to(bg, (3, f, h, w, 3)).copy()
        frames[0, :, 2:4, 1:3] = 7  # a small "agent"
        frames[1, -1] = 0  # a dead frame
        frames[2] = rng.integers(0, 256, frames[2].shape, dtype=np.uint8)  # dense noise
        feat = lc.CNNFeaturizer(bg, seed=1)
        z = feat.encode(frames)
        assert z.shape == (3, int(np.prod(lc.cnn_output_shape(f, h, w))))
        ref = feat.cnn.forward(frames.astype(np.float32) - bg.astype(np.float32))
        np.testing.assert_allclose(z, ref, rtol=1e-5, atol=1e-4 * np.abs(ref).max())


def test_weights_deterministic_per_seed() -> None:
    a, b, c = lc.RandomCNN3D(5), lc.RandomCNN3D(5), lc.RandomCNN3D(6)
    for wa, wb, wc in zip(a.weights + a.biases, b.weights + b.biases, c.weights + c.biases, strict=True):
        assert np.array_equal(wa, wb) and not np.array_equal(wa, wc)
    bound = 1.0 / np.sqrt(3 * 27)
    assert a.weights[0].shape == (6, 3, 3, 3, 3) and np.abs(a.weights[0]).max() <= bound


def test_conv_matches_naive_and_is_linear() -> None:
    rng = np.random.default_rng(0)
    cnn = lc.RandomCNN3D(1, bias=False)
    x, y = rng.standard_normal((2, 2, 4, 5, 6, 3)).astype(np.float32)
    xp = np.pad(x, ((0, 0), (1, 1), (1, 1), (1, 1), (0, 0)))
    naive = sum(np.einsum("bfhwc,oc->bfhwo", xp[:, a:a + 4, i:i + 5, j:j + 6], cnn.weights[0][:, :, a, i, j])
                for a in range(3) for i in range(3) for j in range(3))
    np.testing.assert_allclose(cnn.conv(0, x), naive, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(cnn.conv(0, 2.0 * x - 3.0 * y), 2.0 * cnn.conv(0, x) - 3.0 * cnn.conv(0, y),
                               rtol=1e-4, atol=1e-4)
    biased = lc.RandomCNN3D(1)  # with biases the layer is affine
    zero = biased.conv(0, np.zeros_like(x))
    np.testing.assert_allclose(biased.conv(0, x + y) - zero,
                               (biased.conv(0, x) - zero) + (biased.conv(0, y) - zero), rtol=1e-4, atol=1e-4)


def test_max_pool_matches_naive() -> None:
    y = np.random.default_rng(2).standard_normal((1, 5, 6, 7, 2)).astype(np.float32)
    yp = np.pad(y, ((0, 0), (1, 1), (1, 1), (1, 1), (0, 0)), constant_values=-np.inf)
    out = lc.max_pool3d(y)
    assert out.shape == (1, 3, 3, 4, 2)
    for u in range(3):
        for r in range(3):
            for s in range(4):
                window = yp[0, 2 * u:2 * u + 3, 2 * r:2 * r + 3, 2 * s:2 * s + 3]
                assert np.array_equal(out[0, u, r, s], window.max((0, 1, 2)))


def test_sparse_encoding_equals_dense_reference(rollouts: dict[str, np.ndarray]) -> None:
    feat = lc.CNNFeaturizer.from_layout(maze_like_layout(), seed=3)
    frames = rollouts["frames"][:8]
    z = feat.encode(frames)
    ref = feat.cnn.forward(frames.astype(np.float32) - background(feat.layout).astype(np.float32))
    np.testing.assert_allclose(z, ref, rtol=1e-5, atol=1e-5 * np.abs(ref).max())


def test_cached_features_equal_full_recomputation(rollouts: dict[str, np.ndarray]) -> None:
    lay = maze_like_layout()
    frames = rollouts["frames"]
    full = lc.CNNFeaturizer.from_layout(lay, seed=3).encode(frames)
    inc = lc.CNNFeaturizer.from_layout(lay, seed=3, chunk=5)  # new tables, other batching and order
    starts = list(range(0, len(frames), 7))
    parts = {s: inc.encode(frames[s:s + 7]) for s in reversed(starts)}  # last batch first
    assert np.array_equal(np.concatenate([parts[s] for s in starts]), full)
    assert np.array_equal(inc.encode(frames[3:4])[0], full[3])
    rendered = lc.CNNFeaturizer.from_layout(lay, seed=3).encode_rollouts(rollouts["pos"], rollouts["head"],
                                                                          rollouts["alive"])
    assert np.array_equal(rendered, full)
    assert not np.array_equal(lc.CNNFeaturizer.from_layout(lay, seed=4).encode(frames[:2]), full[:2])


@pytest.mark.parametrize(("kernel", "dense_below"), [("numpy", 0.0), ("numpy", 1e12), ("numpy", 64.0),
                                                    ("numba", 0.0)])
def test_sparse_and_dense_pooling_give_the_same_bits(rollouts: dict[str, np.ndarray], kernel: str,
                                                     dense_below: float,
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    """The compiled layer (the default), and the NumPy one pooling every layer sparsely, densely or
    as DENSE_BELOW picks: the same bits."""
    lay = maze_like_layout()
    assert lc.SPARSE_KERNEL == "numba"
    default = lc.CNNFeaturizer.from_layout(lay, seed=3).encode(rollouts["frames"])
    monkeypatch.setattr(lc, "SPARSE_KERNEL", kernel)
    monkeypatch.setattr(lc, "DENSE_BELOW", dense_below)  # NumPy: every layer sparse, or every layer dense
    forced = lc.CNNFeaturizer.from_layout(lay, seed=3)
    assert np.array_equal(forced.encode(rollouts["frames"]), default)
    rendered = forced.encode_rollouts(rollouts["pos"], rollouts["head"], rollouts["alive"])
    assert np.array_equal(rendered, default)


def test_cnn_latent_centres_by_batch_mean() -> None:
    lat = make_latent("cnn", True)
    assert isinstance(lat, lc.CNNLatent) and lat.uses_features
    F = np.random.default_rng(0).normal(3.0, 1.0, (10, 960))
    lat.fit(np.zeros((10, 2)), F)
    np.testing.assert_allclose(lat.transform(np.zeros((10, 2)), F).mean(axis=0), 0.0, atol=1e-12)
    with pytest.raises(ValueError, match="features"):
        lat.fit(np.zeros((10, 2)), None)


def test_authors_variant_matches_dense_and_flat_frames(rollouts: dict[str, np.ndarray]) -> None:
    lay = maze_like_layout()
    poses = pose_features(rollouts["pos"], rollouts["head"], rollouts["alive"])[:10]
    frames = rollouts["frames"][:10]
    lat = lca.AuthorsCNNLatent(seed=2, layout=lay)
    lat.fit(np.zeros((10, 2)), poses)
    assert lat.frames is not None and np.array_equal(lat.frames, frames) and lat.mean is not None
    mean = frames.astype(np.float64).mean(0).astype(np.float32)
    ref = lat.cnn.forward(np.abs(frames.astype(np.float32) - mean))
    z = lat.transform(np.zeros((10, 2)), poses)
    np.testing.assert_allclose(z, ref, rtol=1e-5, atol=1e-5 * np.abs(ref).max())
    assert isinstance(make_latent("cnn-authors", True), lca.AuthorsCNNLatent)
    flat = lca.AuthorsCNNLatent(seed=2)  # features = the flattened frames themselves
    flat_f = frames.reshape(10, -1).astype(float)
    flat.fit(np.zeros((10, 2)), flat_f)
    np.testing.assert_allclose(flat.transform(np.zeros((10, 2)), flat_f), ref, rtol=1e-5,
                               atol=1e-5 * np.abs(ref).max())
    # The batch mean matters: encoding a sub-batch changes the features (why it is not cacheable).
    lat2 = lca.AuthorsCNNLatent(seed=2, layout=lay)
    lat2.fit(np.zeros((5, 2)), poses[:5])
    assert not np.allclose(lat2.transform(np.zeros((5, 2)), poses[:5]), z[:5])


def test_positions_features_hold_last_live_position() -> None:
    pos = np.arange(2 * 46 * 2, dtype=float).reshape(2, 46, 2)
    alive = np.ones((2, 46), bool)
    alive[1, 30:] = False
    f = lc.positions_features(pos, alive)
    assert f.shape == (2, 6)
    assert np.array_equal(f[0], pos[0, [0, 20, 40]].ravel())
    assert np.array_equal(f[1], pos[1, [0, 20, 29]].ravel())
    assert np.array_equal(lc.positions_features(pos, None, every=45), pos[:, [0, 45]].reshape(2, -1))


def test_latents_registered() -> None:
    names = available_latents()
    assert {"cnn", "cnn-authors", "positions"} <= set(names)
    lat = make_latent("positions", True)
    F = np.ones((3, 4))
    lat.fit(np.zeros((3, 1)), F)
    assert np.array_equal(lat.transform(np.zeros((3, 1)), F), F)


def test_bad_frames_raise() -> None:
    feat = lc.CNNFeaturizer(np.zeros((60, 80, 3), np.uint8))
    with pytest.raises(ValueError, match="frames"):
        feat.encode(np.zeros((2, 3, 60, 80, 3), np.float32))
    with pytest.raises(ValueError, match="frames"):
        feat.encode(np.zeros((2, 3, 60, 81, 3), np.uint8))
    with pytest.raises(ValueError, match="encode_rollouts"):
        feat.encode_rollouts(np.zeros((1, 3, 2)), np.zeros((1, 3)), None)


def test_nav_authors_latent_wired_through_objective() -> None:
    """latent "cnn-authors": pose features from the objective, the re-rendering latent by name."""
    import lap3
    from lap3.latents import is_latent_name
    from lap3.tasks import make_task

    obj = make_task("MazeS3", 3, latent="cnn-authors")
    assert obj.partition_latent == "nav-cnn-authors:MazeS3:3"
    assert is_latent_name(obj.partition_latent) and not is_latent_name("nope:MazeS3:3")
    rng = np.random.default_rng(0)
    X = rng.normal(0, 8, (6, obj.dim))
    _, poses = obj(X)
    assert poses is not None and poses.shape == (6, 4 * 11)
    lat = make_latent(obj.partition_latent, True)
    lat.fit(X, poses)
    Z = lat.transform(X, poses)
    ref = lca.AuthorsCNNLatent(seed=3, layout=obj.layout)
    ref.fit(X, poses)
    assert Z.shape == (6, 960) and np.allclose(Z, ref.transform(X, poses))
    res = lap3.maximize(obj, obj.space, 60, method="lap3", seed=0, vectorized=True, batch_size=20,
                        n_init=20, leaf_size=8, repartition_every=20, latent=obj.partition_latent)
    assert res.nfev == 60 and np.isfinite(res.fun)


def test_compiled_layer_takes_inputs_in_any_sample_order(rollouts: dict[str, np.ndarray],
                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    """forward_sparse with the inputs shuffled (within and across samples): the
    compiled layer gives the NumPy layer's bits, and both the sorted inputs' bits."""
    lay = maze_like_layout()
    feat = lc.CNNFeaturizer.from_layout(lay, seed=3)
    frames = np.ascontiguousarray(rollouts["frames"][:6])
    dead, (b, t, i, j) = lc._changed_pixels(frames, feat.background)
    vals = frames[b, t, i, j].astype(np.float32) - feat.background[i, j].astype(np.float32)
    f, h, w = frames.shape[1:4]
    pids = feat._tables.ids_of(dead)
    order = np.argsort(np.random.default_rng(0).permutation(len(b)) % 3 + 10 * (b % 2), kind="stable")
    order = order[np.argsort(b[order] % 2 == 0, kind="stable")]  # odd samples first, then even
    assert (np.diff(b[order]) < 0).any()
    outs = {}
    for kernel in ("numba", "numpy"):
        monkeypatch.setattr(lc, "SPARSE_KERNEL", kernel)
        for name, ix in (("sorted", np.arange(len(b))), ("shuffled", order)):
            q = np.stack([t[ix], i[ix], j[ix]], axis=1)
            outs[kernel, name] = feat.cnn.forward_sparse(b[ix], q, vals[ix], pids, feat._tables, len(frames),
                                                         (f, h, w), {})
    assert np.array_equal(outs["numba", "sorted"], feat.encode(frames))
    assert np.array_equal(outs["numba", "sorted"], outs["numpy", "sorted"])
    assert np.array_equal(outs["numba", "shuffled"], outs["numpy", "shuffled"])
    np.testing.assert_allclose(outs["numba", "shuffled"], outs["numba", "sorted"], rtol=1e-5, atol=1e-4)


def test_compiled_layer_with_other_channel_counts(rollouts: dict[str, np.ndarray],
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    """The compiled layer specialises 6 channels (the authors' CNN); other counts take its generic
    loop: the NumPy layer's bits there too, and the dense forward pass up to rounding."""
    lay = maze_like_layout()
    feat = lc.CNNFeaturizer.from_layout(lay, seed=3)
    cnn = lc.RandomCNN3D(2, channels=(3, 4, 5, 7))
    bg = feat.background.astype(np.float32)
    tables = lc.PatternTables(cnn, lambda d: np.where(d[:, None, None, None], -bg, np.float32(0.0)))
    frames = np.ascontiguousarray(rollouts["frames"][:5])
    outs = {}
    for kernel in ("numba", "numpy"):
        monkeypatch.setattr(lc, "SPARSE_KERNEL", kernel)
        outs[kernel] = lc._encode_sparse(cnn, frames, feat.background,
                                         lambda v, t, i, j: v.astype(np.float32) - bg[i, j], tables, 32, {})
    assert outs["numba"].shape == (5, 7 * 2 * 8 * 10)
    assert np.array_equal(outs["numba"], outs["numpy"])
    dense = cnn.forward(frames.astype(np.float32) - bg)
    np.testing.assert_allclose(outs["numba"], dense, rtol=1e-4, atol=1e-3)
