"""A novelty bonus on the utilities the tree is built from (docs/algorithm.md §5; not in the paper).

LaP³ walks the tree by UCB on each node's *maximum* utility (appendix B). On a deceptive return,
such as MiniGrid's −(distance to the target)² where the key lies the other way, the samples that
took a step the task needs (picked up the key) score worse than those that walked straight at the
target, so their region is rarely selected and the inner sampler never breeds them. With
``LaP3Config.novelty = w`` the tree is built on

    u'_i = u_i + w · (max u − min u) · ν_i,

where ν_i in [0, 1] is the sample's mean Euclidean distance to its ``k`` nearest other samples
in the partition latent, divided by the largest such distance (the sparseness of novelty search,
Lehman and Stanley 2011). Rare latents (few rollouts carry the key) get a bonus of up to w times
the utility range, so the regions holding them win the walk more often, and the inner sampler
ranks them higher inside the leaf. The bonus enters only the tree and the sampler: the returned
best point is the best true value.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.distance import cdist

from lap3.space import FloatArray

_BLOCK = 512  # rows per block of the distance matrix (bounded memory at any sample count)


def knn_novelty(Z: FloatArray, k: int) -> FloatArray:
    """Each row's mean distance to its ``k`` nearest other rows, divided by the largest (in [0, 1]).

    Rows with no other row get 0, as do all rows when every distance is 0.

    Raises:
        ValueError: for ``k < 1`` or Z that is not 2-D.
    """
    Z = np.asarray(Z, dtype=float)
    if Z.ndim != 2:
        raise ValueError(f"knn_novelty: expected a 2-D array of latents, got shape {Z.shape}")
    if isinstance(k, bool) or not isinstance(k, int | np.integer) or k < 1:
        raise ValueError(f"knn_novelty: k must be an integer >= 1, got {k!r}")
    n = Z.shape[0]
    out = np.zeros(n)
    kk = min(int(k), n - 1)
    if kk < 1:
        return out
    for s in range(0, n, _BLOCK):
        e = min(s + _BLOCK, n)
        d = cdist(Z[s:e], Z)
        d[np.arange(e - s), np.arange(s, e)] = np.inf  # not its own neighbour
        out[s:e] = np.partition(d, kk - 1, axis=1)[:, :kk].mean(axis=1)
    top = out.max()
    return out / top if top > 0 else out


def novelty_utility(utility: FloatArray, Z: FloatArray, weight: float, k: int) -> FloatArray:
    """``utility`` plus ``weight`` × its range × :func:`knn_novelty` of Z (the tree's utilities)."""
    if weight == 0 or utility.size < 2:
        return utility
    span = float(utility.max() - utility.min())
    if not np.isfinite(span) or span <= 0:
        return utility
    return utility + weight * span * knn_novelty(Z, k)
