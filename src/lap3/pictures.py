"""Pictures of a run: the partition of a 2-D problem and the t-SNE of sample latents (figure 10).

Both write a PNG with matplotlib's Agg canvas (the ``plots`` extra; a clear ImportError names it
when matplotlib is missing). Best-so-far curves with IQR bands across trials are written by
:func:`lap3.runner.write_plots` (``lap3 report``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, cast

import numpy as np

from lap3.partition.view import Partitioned
from lap3.space import FloatArray


def new_figure(size: tuple[float, float]) -> Any:
    """A matplotlib Figure on an Agg canvas (no pyplot, no global backend state).

    Raises:
        ImportError: naming the ``plots`` extra when matplotlib is missing.
    """
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError as exc:  # pragma: no cover - the plots extra
        raise ImportError("pictures need matplotlib: pip install lap3[plots]") from exc
    fig = Figure(figsize=size, dpi=100)
    FigureCanvasAgg(fig)
    return fig


def save_figure(fig: Any, path: str | Path) -> Path:
    """Lay out ``fig`` and write it as a PNG (creating the folder); returns the path."""
    fig.tight_layout()
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    return out


def plot_partition_2d(opt: Any, path: str | Path, objective: Any = None, resolution: int = 160,
                      title: str = "") -> Path:
    """The regions of a LaP3/LaMCTS tree over a 2-D space, its samples and the selected leaf.

    Every grid point is placed in a leaf by walking the SVM boundaries (Algorithm 2's splits;
    the tree is expanded fully); samples are coloured by when they were drawn, the leaf of the
    last MCTS walk is outlined, and ``objective`` (batched, minimised) adds contour lines.

    Args:
        opt: A :class:`~lap3.optimizers.lap3.LaP3` after at least one rebuild, on a 2-D space with
            a latent computable from x (e.g. ``latent="x"``).
        path: The PNG to write.
        objective: Optional f(X (n, 2)) -> (n,) for contours.
        resolution: Grid points per axis.
        title: Figure title.

    Raises:
        ValueError: for another dimension, no tree yet, or a latent that needs rollout features.
    """
    if not isinstance(opt, Partitioned):
        raise ValueError(f"opt: expected a LaP3-type optimiser with a partition, got {type(opt).__name__}")
    if opt.dim != 2:
        raise ValueError(f"opt: plot_partition_2d needs a 2-D problem, got dim {opt.dim}")
    view = opt.partition
    opt = cast(Any, opt)  # a LaP3: its space and store as well
    if view is None:
        raise ValueError("opt: no partition yet (tell at least n_init samples and ask once)")
    tree, lm = view.tree, view.latent_map
    if lm.uses_features:
        raise ValueError("opt: the partition latent uses rollout features; it cannot be drawn over x")
    X = opt.store.X
    if opt.space.bounded:
        lo, hi = opt.space.lower, opt.space.upper
    else:
        lo, hi = X.min(axis=0), X.max(axis=0)
        pad = 0.05 * np.maximum(hi - lo, 1e-9)
        lo, hi = lo - pad, hi + pad
    gx, gy = np.linspace(lo[0], hi[0], resolution), np.linspace(lo[1], hi[1], resolution)
    G = np.stack(np.meshgrid(gx, gy), axis=-1).reshape(-1, 2)
    Zg = np.asarray(lm.transform(G, None), dtype=float)
    leaves = tree.build_all()
    label = np.full(len(G), -1)
    for k, leaf in enumerate(leaves):
        label[tree.contains(leaf, Zg)] = k
    fig = new_figure((6.4, 5.6))
    ax = fig.add_subplot()
    ax.imshow(label.reshape(resolution, resolution), origin="lower", cmap="tab20", alpha=0.45,
              extent=(lo[0], hi[0], lo[1], hi[1]), aspect="auto", interpolation="nearest")
    if objective is not None:
        F = np.asarray(objective(G), dtype=float).reshape(resolution, resolution)
        ax.contour(gx, gy, F, levels=12, colors="k", linewidths=0.5, alpha=0.5)
    sc = ax.scatter(X[:, 0], X[:, 1], c=np.arange(len(X)), cmap="viridis", s=8, zorder=3)
    fig.colorbar(sc, ax=ax, label="sample index (time)")
    last = view.last_path
    if last:
        sel = tree.contains(last[-1], Zg).reshape(resolution, resolution).astype(float)
        ax.contour(gx, gy, sel, levels=[0.5], colors="red", linewidths=2)
    best = opt.store.X[int(np.argmin(opt.store.clean_values()))]
    ax.plot(*best, "*", color="red", ms=14, zorder=4)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_title(title or f"{len(leaves)} regions, {len(X)} samples (red: selected leaf, star: best)")
    return save_figure(fig, path)


def tsne_embedding(latents: FloatArray, seed: int = 0) -> FloatArray:
    """2-D t-SNE (scikit-learn) of latents (n, k), deterministic for a seed.

    Raises:
        ValueError: for fewer than 5 points, a non-2-D array or non-finite values.
    """
    L = np.asarray(latents, dtype=float)
    if L.ndim != 2 or L.shape[0] < 5:
        raise ValueError(f"latents: expected (n >= 5, k), got shape {L.shape}")
    if not np.isfinite(L).all():
        raise ValueError("latents: contains NaN or inf")
    from sklearn.manifold import TSNE

    perplexity = float(min(30.0, (L.shape[0] - 1) / 3))
    return np.asarray(TSNE(n_components=2, init="pca", random_state=seed, perplexity=perplexity)
                      .fit_transform(L), dtype=float)


def plot_latent_tsne(latents: FloatArray, path: str | Path, times: FloatArray | None = None,
                     seed: int = 0, title: str = "") -> Path:
    """Figure 10: the t-SNE of sample latents coloured by sampling time (index by default).

    Args:
        latents: (n, k), e.g. an objective's features or ``opt.store.features``.
        path: The PNG to write.
        times: (n,) colour values; default the sample order.
        seed: t-SNE seed.
        title: Figure title.
    """
    E = tsne_embedding(latents, seed)
    t = np.arange(len(E)) if times is None else np.asarray(times, dtype=float)
    if t.shape != (len(E),):
        raise ValueError(f"times: expected shape ({len(E)},), got {t.shape}")
    fig = new_figure((6.0, 5.0))
    ax = fig.add_subplot()
    sc = ax.scatter(E[:, 0], E[:, 1], c=t, cmap="viridis", s=8)
    fig.colorbar(sc, ax=ax, label="sampling time")
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_title(title or f"t-SNE of {len(E)} sample latents")
    return save_figure(fig, path)
