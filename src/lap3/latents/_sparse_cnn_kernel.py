"""Compiled (numba) layer of :meth:`lap3.latents.nav_cnn.RandomCNN3D.forward_sparse` (docs/tasks.md §6).

One layer of the exact sparse pass: scatter the changed input voxels' conv contributions into the
zeroed canvas, max-pool (kernel 3, stride 2, padding 1) every window they reach on canvas + the
pattern's pre-pool table, keep the windows whose pooled value differs from the pattern's, and zero
the canvas again. The NumPy path does the same with ``np.add.at`` and gathers; this loop gives the
same bits: each canvas voxel receives its contributions in input order, starting from zero, in
float32 (no fused multiply-add: the products come from the caller's matmul), and each window is
reduced over frames, then rows, then columns with ``a if a >= b else b``, which equals NumPy's
maximum on the finite and -inf values that occur. Windows come out in (sample, frame, row, column)
order, as ``np.nonzero`` lists them.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit


@njit(cache=True, nogil=True, boundscheck=False)
def _max3(a: float, b: float, c: float) -> float:  # pragma: no cover - np.maximum(np.maximum(a, b), c)
    m = a if a >= b else b
    return m if m >= c else c


@njit(cache=True, nogil=True, boundscheck=False, inline="always")
def _v(canvas: Any, pflat: Any, bc: int, bp: int, off: int) -> float:  # pragma: no cover
    """A window voxel's pre-pool value: canvas + the pattern's table."""
    return canvas[bc + off] + pflat[bp + off]


@njit(cache=True, nogil=True, boundscheck=False, inline="always")
def _frames(canvas: Any, pflat: Any, bc: int, bp: int, offs: Any, c: int) -> float:  # pragma: no cover
    """Max over the window's frames kt of tap ``c`` (row and column fixed): taps c, c + 9, c + 18."""
    return _max3(_v(canvas, pflat, bc, bp, offs[c]), _v(canvas, pflat, bc, bp, offs[c + 9]),
                 _v(canvas, pflat, bc, bp, offs[c + 18]))


@njit(cache=True, nogil=True, boundscheck=False, inline="always")
def _column(canvas: Any, pflat: Any, bc: int, bp: int, offs: Any, kj: int) -> float:  # pragma: no cover
    """Max of window column ``kj``: over frames, then rows (taps kj, kj + 3, kj + 6)."""
    return _max3(_frames(canvas, pflat, bc, bp, offs, kj), _frames(canvas, pflat, bc, bp, offs, kj + 3),
                 _frames(canvas, pflat, bc, bp, offs, kj + 6))


@njit(cache=True, nogil=True, boundscheck=False)
def _taps(g1: int, g2: int, cout: int) -> Any:  # pragma: no cover
    """Flat canvas offsets of the 27 taps (kt, ki, kj), lexicographic, on a padded (., g1, g2) grid."""
    offs = np.empty(27, np.int64)
    for kt in range(3):
        for ki in range(3):
            for kj in range(3):
                offs[kt * 9 + ki * 3 + kj] = ((kt * g1 + ki) * g2 + kj) * cout
    return offs


@njit(cache=True, nogil=True, boundscheck=False)
def sparse_layer(canvas: Any, b: Any, q: Any, contrib: Any, pids: Any, pre: Any, post: Any,
                 n_samples: int, shp: Any, cout: int) -> tuple[Any, Any, Any, Any]:  # pragma: no cover
    """One layer (:func:`_layer`). The authors' CNN has 6 channels in every layer: with the channel
    count a compile-time constant the channel loops unroll (same code, half the time)."""
    if cout == 6:
        return _layer(canvas, b, q, contrib, pids, pre, post, n_samples, shp, 6)
    return _layer(canvas, b, q, contrib, pids, pre, post, n_samples, shp, cout)


@njit(cache=True, nogil=True, boundscheck=False, inline="always")
def _layer(canvas: Any, b: Any, q: Any, contrib: Any, pids: Any, pre: Any, post: Any,
           n_samples: int, shp: Any, cout: int) -> tuple[Any, Any, Any, Any]:  # pragma: no cover
    """One layer. ``canvas`` (at least prod(shp + 2) * cout,) float32 zeros, one sample's padded
    grid (zeros again on return); inputs sorted by sample: sample ``b`` (n,), voxel ``q`` (n, 3) of
    the unpadded grid ``shp``, conv contributions ``contrib`` (n, 27 * cout) with tap-major
    columns; ``pids`` (n_samples,) pattern ids; ``pre`` (patterns * padded size, cout) pre-pool
    tables padded with -inf, ``post`` (patterns * pooled size, cout) pooled tables. Returns the
    kept windows' sample, pooled voxel (m, 3), pooled - table value and pooled value (m, cout).
    Samples go one at a time through one sample's canvas, which stays in cache."""
    f, h, w = shp[0], shp[1], shp[2]
    g1, g2 = h + 2, w + 2
    gsize = (f + 2) * g1 * g2
    o0, o1, o2 = (f + 1) // 2, (h + 1) // 2, (w + 1) // 2
    osize = o0 * o1 * o2
    osh = (o0, o1, o2)
    n = b.shape[0]
    offs = _taps(g1, g2, cout)
    pflat = pre.reshape(-1)
    qflat = post.reshape(-1)
    cap = 27 * n  # an input reaches at most 27 windows
    bt = np.empty(cap, np.int64)
    ut = np.empty((cap, 3), np.int64)
    dv = np.empty((cap, cout), np.float32)
    last = np.empty((cap, cout), np.float32)
    mark = np.zeros(osize, np.bool_)
    lo = np.empty(3, np.int64)
    hi = np.empty(3, np.int64)
    kept = 0
    start = 0
    while start < n:
        s = b[start]
        stop = start
        while stop < n and b[stop] == s:
            stop += 1
        # Scatter: input i at padded q + 1 feeds padded output q + 2 - tap, in input order.
        for i in range(start, stop):
            d0 = (((q[i, 0] + 2) * g1 + (q[i, 1] + 2)) * g2 + (q[i, 2] + 2)) * cout
            for tap in range(27):
                d, c = d0 - offs[tap], tap * cout
                for o in range(cout):
                    canvas[d + o] += contrib[i, c + o]
        # Windows u within reach of an input: |2u - q| <= 2 on every axis.
        wlo, whi = osize, -1
        for i in range(start, stop):
            for a in range(3):
                v = q[i, a]
                lo[a] = max(v // 2 - 1 if v % 2 == 0 else v // 2, 0)
                hi[a] = min(v // 2 + 1, osh[a] - 1)
            for u0 in range(lo[0], hi[0] + 1):
                for u1 in range(lo[1], hi[1] + 1):
                    base = (u0 * o1 + u1) * o2
                    for u2 in range(lo[2], hi[2] + 1):
                        mark[base + u2] = True
                        wlo, whi = min(wlo, base + u2), max(whi, base + u2)
        pid = pids[s]
        for k in range(wlo, whi + 1):  # in (frame, row, column) order
            if not mark[k]:
                continue
            mark[k] = False
            u0, r = divmod(k, o1 * o2)
            u1, u2 = divmod(r, o2)
            # The window's voxels are padded 2u + tap: canvas + the pattern's pre-pool value.
            w0 = (((2 * u0) * g1 + 2 * u1) * g2 + 2 * u2) * cout
            pb = pid * gsize * cout + w0
            p = (pid * osize + k) * cout
            changed = False
            for o in range(cout):  # frames (kt), then rows (ki), then columns (kj)
                bc, bp = w0 + o, pb + o
                last[kept, o] = _max3(_column(canvas, pflat, bc, bp, offs, 0),
                                      _column(canvas, pflat, bc, bp, offs, 1),
                                      _column(canvas, pflat, bc, bp, offs, 2))
                if last[kept, o] != qflat[p + o]:
                    changed = True
            if changed:
                bt[kept] = s
                ut[kept, 0], ut[kept, 1], ut[kept, 2] = u0, u1, u2
                for o in range(cout):
                    dv[kept, o] = last[kept, o] - qflat[p + o]
                kept += 1
        # Zero what the scatter wrote.
        for i in range(start, stop):
            d0 = (((q[i, 0] + 2) * g1 + (q[i, 1] + 2)) * g2 + (q[i, 2] + 2)) * cout
            for tap in range(27):
                d = d0 - offs[tap]
                for o in range(cout):
                    canvas[d + o] = 0.0
        start = stop
    return bt[:kept], ut[:kept], dv[:kept], last[:kept]
