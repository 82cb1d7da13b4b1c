"""The partition and t-SNE pictures render (a non-empty PNG) and reject bad input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import lap3
from lap3.pictures import plot_latent_tsne, plot_partition_2d, tsne_embedding

pytest.importorskip("matplotlib")


def _sphere(X):
    return ((np.asarray(X) - 1.0) ** 2).sum(axis=1)


def _run(dim: int, **kw):
    opt = lap3.make_optimizer("lap3", lap3.Space.box(-5, 5, dim=dim), seed=0, n_init=10,
                              repartition_every=10, leaf_size=8, latent="x", **kw)
    for _ in range(12):
        X = opt.ask(5)
        opt.tell(X, _sphere(X))
    opt.ask(1)
    return opt


def test_partition_picture_of_a_2d_run(tmp_path: Path) -> None:
    opt = _run(2)
    out = plot_partition_2d(opt, tmp_path / "part.png", objective=_sphere, resolution=60)
    data = out.read_bytes()
    assert data.startswith(b"\x89PNG") and len(data) > 5000
    with pytest.raises(ValueError, match="2-D"):
        plot_partition_2d(_run(3), tmp_path / "x.png")
    fresh = lap3.make_optimizer("lap3", lap3.Space.box(-5, 5, dim=2), seed=0)
    with pytest.raises(ValueError, match="no partition"):
        plot_partition_2d(fresh, tmp_path / "y.png")


def test_tsne_picture_and_determinism(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    L = np.concatenate([rng.normal(0, 1, (30, 6)), rng.normal(6, 1, (30, 6))])
    a, b = tsne_embedding(L, seed=3), tsne_embedding(L, seed=3)
    assert a.shape == (60, 2) and np.array_equal(a, b)
    out = plot_latent_tsne(L, tmp_path / "tsne.png")
    assert out.read_bytes().startswith(b"\x89PNG")
    with pytest.raises(ValueError, match="NaN"):
        tsne_embedding(np.full((10, 2), np.nan))
    with pytest.raises(ValueError, match="times"):
        plot_latent_tsne(L, tmp_path / "t.png", times=np.zeros(3))
