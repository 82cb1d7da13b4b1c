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

from collections.abc import Callable

import numpy as np
from scipy.spatial.distance import cdist

from lap3.space import FloatArray

_BLOCK = 512  # rows per block of the distance matrix (bounded memory at any sample count)
CACHE_MAX_ROWS = 4096
"""Most samples whose distance matrix :class:`KnnNovelty` keeps (128 MiB); beyond, it computes
the distances afresh at every call, in blocks."""


def _checked(Z: FloatArray, k: int) -> tuple[FloatArray, int]:
    Z = np.asarray(Z, dtype=float)
    if Z.ndim != 2:
        raise ValueError(f"knn_novelty: expected a 2-D array of latents, got shape {Z.shape}")
    if isinstance(k, bool) or not isinstance(k, int | np.integer) or k < 1:
        raise ValueError(f"knn_novelty: k must be an integer >= 1, got {k!r}")
    return Z, min(int(k), Z.shape[0] - 1)


def _sparseness(rows: FloatArray, start: int, kk: int) -> FloatArray:
    """Mean of the ``kk`` smallest distances of each row of ``rows`` (distances of samples
    ``start``, ``start + 1``, ... to all), leaving out its own."""
    d = np.array(rows, dtype=float)
    d[np.arange(len(d)), np.arange(start, start + len(d))] = np.inf  # not its own neighbour
    return np.partition(d, kk - 1, axis=1)[:, :kk].mean(axis=1)


def _novelty(rows: Callable[[int, int], FloatArray], n: int, kk: int) -> FloatArray:
    """:func:`_sparseness` of every sample, block by block of ``rows(start, end)`` (the blocks'
    distances to all samples), divided by the largest; zeros when ``kk`` < 1."""
    out = np.zeros(n)
    if kk < 1:
        return out
    for s in range(0, n, _BLOCK):
        e = min(s + _BLOCK, n)
        out[s:e] = _sparseness(rows(s, e), s, kk)
    top = out.max()
    return out / top if top > 0 else out


def knn_novelty(Z: FloatArray, k: int) -> FloatArray:
    """Each row's mean distance to its ``k`` nearest other rows, divided by the largest (in [0, 1]).

    Rows with no other row get 0, as do all rows when every distance is 0.

    Raises:
        ValueError: for ``k < 1`` or Z that is not 2-D.
    """
    Z, kk = _checked(Z, k)
    return _novelty(lambda s, e: cdist(Z[s:e], Z), Z.shape[0], kk)


class KnnNovelty:
    """:func:`knn_novelty` for a sample set that grows: the distances among the rows seen at the
    last call are kept, and only the new rows' distances are computed. LaP3 calls it at every
    rebuild with all samples' latents, so over a run of n samples it computes about n^2 / 2
    distances instead of n^2 per rebuild (at 2000 rollouts on navigation that was two thirds of
    the run's time). The result is the same, bit for bit: a cached distance is the one
    :func:`scipy.spatial.distance.cdist` gives for the same pair, and the cache is used only
    while the earlier rows are unchanged (a latent that re-encodes every sample, such as the
    authors' CNN(|frames - batch mean|), starts afresh each time).
    """

    def __init__(self) -> None:
        self._Z: FloatArray | None = None
        self._D: FloatArray | None = None

    def __call__(self, Z: FloatArray, k: int) -> FloatArray:
        Z, kk = _checked(Z, k)
        n = Z.shape[0]
        if n > CACHE_MAX_ROWS:
            self._Z = self._D = None
            return knn_novelty(Z, k)
        m = 0
        old, D0 = self._Z, self._D
        if (old is not None and D0 is not None and old.shape[1] == Z.shape[1]
                and len(old) <= n and np.array_equal(old, Z[: len(old)])):
            m = len(old)
        D = np.empty((n, n))
        if m:
            D[:m, :m] = D0
        for s in range(m, n, _BLOCK):
            e = min(s + _BLOCK, n)
            D[s:e] = cdist(Z[s:e], Z)
        D[:m, m:] = D[m:, :m].T  # the pair's distance either way round
        self._Z, self._D = Z.copy(), D
        return _novelty(lambda s, e: D[s:e], n, kk)


def novelty_utility(utility: FloatArray, Z: FloatArray, weight: float, k: int,
                    novelty: KnnNovelty | None = None) -> FloatArray:
    """``utility`` plus ``weight`` × its range × :func:`knn_novelty` of Z (the tree's utilities;
    ``novelty``: a :class:`KnnNovelty` that keeps earlier distances)."""
    if weight == 0 or utility.size < 2:
        return utility
    span = float(utility.max() - utility.min())
    if not np.isfinite(span) or span <= 0:
        return utility
    return utility + weight * span * (knn_novelty(Z, k) if novelty is None else novelty(Z, k))
