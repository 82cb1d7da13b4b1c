"""The authors' random-CNN partition latent for the navigation tasks, in NumPy (docs/tasks.md §6).

The network (docs/tasks.md §6): an untrained random 3-D CNN over a rollout's video, 3 x [conv 3x3x3,
padding 1 -> max-pool 3, stride 2, padding 1], channels 3 -> 6 -> 6 -> 6, no non-linearity: 11 or
13 frames of 60 x 80 give 6 x 2 x 8 x 10 = 960 features. Sizes follow the input
(docs/pitfalls.md §10). Weights and biases are uniform(+-1/sqrt(fan_in)) as in PyTorch, from a
seeded Generator. Videos are channels-last uint8 (B, F, H, W, 3) from :mod:`lap3.envs.nav.render`,
on the 0..255 scale as in the authors' code; features are flattened in PyTorch's (C, F, H, W) order.

Two definitions. They differ because max-pool and |.| are not linear: CNN(|f - mean|) cannot be
had from cached CNN(f).

* Default, cached (:class:`CNNFeaturizer`, latent ``"cnn"``): features = CNN(frames - background),
  the layout's static agent-free frame (so dead, all-zero frames give -background). Each sample is
  encoded ONCE, when evaluated; the objective returns it as the candidate's ``features``, and at
  each rebuild :class:`CNNLatent` only centres them by the batch mean (no re-encoding: docs/pitfalls.md §6).
* The authors' (latent ``"cnn-authors"``,
  :class:`lap3.latents.nav_cnn_authors.AuthorsCNNLatent`): CNN(|frames - batch mean|),
  the mean over all samples, every sample re-encoded at each fit; from poses it never draws the
  frames (:mod:`lap3.latents.nav_pixels`; ``frames`` renders them on request). For the ablation
  and as a cross-check.

Both are computed exactly and sparsely: a live frame differs from a reference frame at the agent's
few pixels and a dead frame is all zeros, so an input is "a dense volume set by the pattern of dead
frames" + "a few pixels". Each pattern's volume goes through the network once (cached tables); the
pixels are scattered through each linear convolution and each max-pool is redone only in the
windows they reach (or, on a small crowded grid, over the box of windows any pixel reaches: same
bits). A sample's features depend on that sample alone, bit for bit, however batched.
:meth:`RandomCNN3D.forward` is the dense reference. :meth:`CNNFeaturizer.encode_rollouts` does not
draw the frames at all: it takes the agent's pixels from the renderer
(:func:`lap3.envs.nav.render.rollout_agent_pixels`), giving :meth:`CNNFeaturizer.encode`'s bits.
"""
from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from lap3.space import FloatArray

F32 = NDArray[np.float32]
U8 = NDArray[np.uint8]
IntArray = NDArray[np.intp]


def cnn_output_shape(n_frames: int, height: int = 60, width: int = 80, channels: int = 6,
                     layers: int = 3) -> tuple[int, int, int, int]:
    """(C, F, H, W) of the CNN's output, e.g. (6, 2, 8, 10) for 11 frames of 60 x 80."""
    f, h, w = n_frames, height, width
    for _ in range(layers):
        f, h, w = (f + 1) // 2, (h + 1) // 2, (w + 1) // 2
    return channels, f, h, w


def max_pool3d(y: F32) -> F32:
    """Max-pool (kernel 3, stride 2, padding 1; padding never wins) over axes 1-3 of (B, F, H, W, C)."""
    for ax in (3, 2, 1):
        z = np.moveaxis(y, ax, 0)
        n, m = len(z), (len(z) + 1) // 2
        out = z[0::2].copy()  # window centres 2u, then the neighbours 2u - 1 and 2u + 1
        np.maximum(out[1:], z[1 : 2 * m - 1 : 2], out=out[1:])
        np.maximum(out[: n // 2], z[1 : 2 * (n // 2) : 2], out=out[: n // 2])
        y = np.moveaxis(out, 0, ax)
    return y


def _grid_index(offset: IntArray, coords: IntArray, shape: tuple[int, ...]) -> IntArray:
    """Flat indices offset + ravel(t, i, j), (n, 27), of all combinations of coords (n, 3 axes, 3)."""
    _, h, w = shape
    t, i, j = coords[:, 0] * (h * w), coords[:, 1] * w, coords[:, 2]
    idx = (offset[:, None, None, None] + t[:, :, None, None]) + (i[:, None, :, None] + j[:, None, None, :])
    return idx.reshape(len(offset), 27)


def _rows_matmul(a: F32, b: F32, block: int = 256) -> F32:
    """a @ b in fixed-shape row blocks: a row's result never depends on the other rows (bitwise).

    Full blocks are multiplied in place into the result; the last, partial one through a
    zero-padded buffer of the same shape.
    """
    a = np.ascontiguousarray(a, np.float32)
    out = np.empty((len(a), b.shape[1]), np.float32)
    full = len(a) - len(a) % block
    for s in range(0, full, block):
        np.matmul(a[s : s + block], b, out=out[s : s + block])
    if full < len(a):
        buf = np.zeros((block, a.shape[1]), np.float32)
        buf[: len(a) - full] = a[full:]
        out[full:] = (buf @ b)[: len(a) - full]
    return out


_TAPS = np.stack(np.unravel_index(np.arange(27), (3, 3, 3)), axis=1)
"""The 27 taps (kt, ki, kj) of a 3x3x3 kernel in lexicographic order, the weights' flattening order."""

SPARSE_KERNEL = "numba"
"""How :meth:`RandomCNN3D.forward_sparse` runs each layer: ``"numba"``, one compiled loop
(:mod:`lap3.latents._sparse_cnn_kernel`), or ``"numpy"``, the vectorised reference; the same bits."""

DENSE_BELOW = 64.0
"""A layer max-pools densely, over the box of windows that any changed input voxel reaches in every
sample, when that box has at most this many (padded) voxels per changed input voxel, and sparsely,
only in the windows each input reaches, otherwise. Both give the same bits; dense is faster for the
small, crowded deeper layers."""


def _flat(c: IntArray, shape: tuple[int, ...]) -> IntArray:
    """Row-major flat index of coordinates c (..., 3) in a grid of ``shape`` (F, H, W)."""
    _, h, w = shape
    out: IntArray = (c[..., 0] * h + c[..., 1]) * w + c[..., 2]
    return out


class RandomCNN3D:
    """Untrained 3-D CNN of the authors (docs/tasks.md §6), weights from ``default_rng(seed)``;
    ``channels`` input first; ``bias`` as PyTorch's default (the authors' model). Dense and exact
    sparse passes."""

    def __init__(self, seed: int = 0, channels: tuple[int, ...] = (3, 6, 6, 6), bias: bool = True) -> None:
        rng = np.random.default_rng(seed)
        self.channels = tuple(int(c) for c in channels)
        self.weights: list[F32] = []
        self.biases: list[F32] = []
        for cin, cout in zip(self.channels[:-1], self.channels[1:], strict=True):
            bound = 1.0 / np.sqrt(cin * 27)
            self.weights.append(rng.uniform(-bound, bound, (cout, cin, 3, 3, 3)).astype(np.float32))
            b = rng.uniform(-bound, bound, cout).astype(np.float32)
            self.biases.append(b if bias else np.zeros(cout, np.float32))

    def conv(self, layer: int, x: F32, chunk_bytes: int = 64 << 20) -> F32:
        """Dense 3x3x3 convolution (padding 1, plus bias) of ``layer`` on (B, F, H, W, Cin)."""
        w, bias = self.weights[layer], self.biases[layer]
        cout, cin = w.shape[:2]
        b, f, h, wd, c = x.shape
        if c != cin:
            raise ValueError(f"x: expected {cin} channels in the last axis, got {c}")
        fp, hp, wp = f + 2, h + 2, wd + 2
        wk = w.transpose(2, 3, 4, 1, 0).reshape(3, 9 * cin, cout)  # kt, (ki, kj, c), o
        step = max(1, chunk_bytes // (fp * hp * wp * 9 * cin * 4))
        out = np.empty((b, f, h, wd, cout), np.float32)
        for s in range(0, b, step):  # on the flattened padded grid every tap is a row offset
            xp = np.pad(np.asarray(x[s : s + step], np.float32), ((0, 0), (1, 1), (1, 1), (1, 1), (0, 0)))
            n, flat = len(xp), xp.reshape(-1, cin)
            n9 = len(flat) - 2 * wp - 2
            # Row r of x9: flat rows r + ki * wp + kj for (ki, kj) in order, kj and c adjacent in memory.
            e = flat.strides[1]
            x9 = np.ascontiguousarray(np.lib.stride_tricks.as_strided(
                flat, (n9, 3, 3 * cin), (cin * e, wp * cin * e, e), writeable=False)).reshape(n9, 9 * cin)
            nout = n9 - 2 * hp * wp
            full = np.empty((len(flat), cout), np.float32)
            full[:nout] = x9[:nout] @ wk[0]
            for kt in (1, 2):
                full[:nout] += x9[kt * hp * wp : kt * hp * wp + nout] @ wk[kt]
            out[s : s + n] = full.reshape(n, fp, hp, wp, cout)[:, :f, :h, :wd] + bias
        return out

    def forward(self, x: F32) -> F32:
        """Dense reference forward pass: (B, F, H, W, 3) -> (B, C * F' * H' * W') float32."""
        y = np.asarray(x, dtype=np.float32)
        for layer in range(len(self.weights)):
            y = max_pool3d(self.conv(layer, y))
        return np.ascontiguousarray(y.transpose(0, 4, 1, 2, 3)).reshape(len(y), -1)

    def forward_sparse(self, b: IntArray, q: IntArray, vals: F32, pids: IntArray, tables: PatternTables,
                       n_samples: int, shape: tuple[int, int, int], work: dict[int, F32]) -> F32:
        """Exact forward pass of inputs ``dense[pids[s]] + sparse`` (module docstring); equals
        :meth:`forward` up to rounding. The sparse part: sample ``b`` (n,), voxel ``q`` (n, 3) as
        (frame, row, column), each at most once, channel values ``vals`` (n, Cin). ``work`` holds
        scratch buffers, all zeros between calls (reused: fresh pages would dominate the cost).
        :data:`SPARSE_KERNEL` picks the compiled layer or the NumPy steps below (the same bits).
        Each layer scatters the inputs' contributions, then max-pools either the windows within
        their reach or, for a small crowded grid (:data:`DENSE_BELOW`), the whole grid: the same
        bits either way.
        """
        vals = np.asarray(vals, np.float32)
        last, shp = vals, tuple(shape)
        compiled = SPARSE_KERNEL == "numba"
        if compiled:
            from lap3.latents._sparse_cnn_kernel import sparse_layer

            if len(b) > 1 and bool((np.diff(b) < 0).any()):  # the loop takes the samples in turn;
                order = np.argsort(b, kind="stable")  # a sample's inputs keep their order (its sums)
                b, q, vals = b[order], q[order], vals[order]
        for layer, w in enumerate(self.weights):
            cout, cin = w.shape[:2]
            grid = tuple(v + 2 for v in shp)  # padded by one voxel; tables hold -inf there
            osh = tuple((v + 1) // 2 for v in shp)
            # The compiled layer takes one sample at a time: one sample's canvas.
            gsize = int(np.prod(grid))
            need = (1 if compiled else n_samples) * gsize * cout
            if len(work.get(layer, ())) < need:
                work[layer] = np.zeros(need, np.float32)
            flat = work[layer][:need]
            contrib = _rows_matmul(vals, w.transpose(1, 2, 3, 4, 0).reshape(cin, 27 * cout))
            if compiled:  # the same bits as the NumPy steps below (lap3.latents._sparse_cnn_kernel)
                b, q, vals, last = sparse_layer(flat, b.astype(np.int64, copy=False),
                                                q.astype(np.int64, copy=False), contrib,
                                                pids.astype(np.int64, copy=False), tables.pre[layer],
                                                tables.post[layer], n_samples, np.array(shp, np.int64), cout)
                shp = osh
                continue
            off = _flat(_TAPS, grid)  # each tap's offset on the padded grid
            # Input q feeds output q + 1 - tap: padded coordinate q + 2 - tap, flat dst0 - off[tap].
            dst0 = b * gsize + _flat(q + 2, grid)
            # np.add.at adds in index order: each voxel sums its inputs' contributions from 0 in their
            # order. With an even channel count, channel pairs go as complex64 (float32 adds).
            h = cout // 2 if cout % 2 == 0 else cout
            canvas = flat.view(np.complex64) if h != cout else flat
            cidx = ((dst0 * h)[:, None] + (np.arange(h) - off[:, None] * h).ravel()).ravel()
            np.add.at(canvas, cidx, (contrib.view(np.complex64) if h != cout else contrib).ravel())
            # The windows within reach of any input: lo..hi per axis (|2u - q| <= 2).
            qmax = q.max(axis=0, initial=-1)
            lo = np.maximum((q.min(axis=0, initial=1 << 40) - 1) // 2, 0)
            hi = np.minimum((qmax + 2) // 2, np.array(osh) - 1)
            if len(b) and n_samples * np.prod(2 * (hi - lo) + 3) <= DENSE_BELOW * len(b):
                bt, ut, v, base = self._pool_dense(layer, flat, pids, tables, n_samples, grid, osh, lo, hi)
                y = flat.reshape(n_samples, *grid, cout)  # zero what the inputs reached: q .. q + 2
                y[(slice(None), *(slice(2 * a, max(2 * z, m) + 3)
                                  for a, z, m in zip(lo, hi, qmax, strict=True)))] = 0.0
            else:
                bt, ut, v, base = self._pool_sparse(layer, flat, b, q, pids, tables, n_samples, grid, osh,
                                                    off)
                canvas[cidx] = 0
            keep = (v != base).any(axis=1)  # v: the pooled values of the touched windows
            b, q, vals, shp, last = bt[keep], ut[keep], (v - base)[keep], osh, v[keep]
        out = tables.post[-1].reshape(-1, *shp, self.channels[-1])[pids]
        out[b, q[:, 0], q[:, 1], q[:, 2]] = last
        return np.ascontiguousarray(out.transpose(0, 4, 1, 2, 3)).reshape(n_samples, -1)

    def _pool_sparse(self, layer: int, flat: F32, b: IntArray, q: IntArray, pids: IntArray,
                     tables: PatternTables, n_samples: int, grid: tuple[int, ...], osh: tuple[int, ...],
                     off: IntArray) -> tuple[IntArray, IntArray, F32, F32]:
        """Max-pool of canvas + pre-pool table in the windows within reach of the inputs ``q``:
        (sample, window (n, 3), pooled (n, C), the pattern's pooled values (n, C))."""
        cout = self.channels[layer + 1]
        gsize, osize, msh = int(np.prod(grid)), int(np.prod(osh)), tuple(v + 2 for v in osh)
        # Windows u with |2u - q| <= 2: 3 per axis for even q, 2 for odd (padded by one).
        cand = np.minimum(np.arange(3), 1 + (q[:, :, None] % 2 == 0))
        u = np.minimum((q[:, :, None] - 1) // 2 + cand, np.array(osh)[:, None]) + 1
        mark = np.zeros(n_samples * int(np.prod(msh)), dtype=bool)
        mark[_grid_index(b * int(np.prod(msh)), u, msh).ravel()] = True
        bt, *uc = np.nonzero(mark.reshape(n_samples, *msh)[:, 1:-1, 1:-1, 1:-1])
        ut = np.stack(uc, axis=1)
        rel = _flat(2 * ut, grid)[:, None] + off  # the window's 27 voxels, padded coordinates
        v = np.take(flat.reshape(-1, cout), rel + (bt * gsize)[:, None], axis=0)
        v += np.take(tables.pre[layer], rel + (pids[bt] * gsize)[:, None], axis=0)
        v = v.reshape(len(v), 3, 3, 3, cout)  # separable max over the window's 27 voxels
        for _ in range(3):  # frames, then rows, then columns
            v = np.maximum(np.maximum(v[:, 0], v[:, 1]), v[:, 2])
        base = np.take(tables.post[layer], pids[bt] * osize + _flat(ut, osh), 0)
        return bt, ut, v, base

    def _pool_dense(self, layer: int, flat: F32, pids: IntArray, tables: PatternTables, n_samples: int,
                    grid: tuple[int, ...], osh: tuple[int, ...], lo: IntArray,
                    hi: IntArray) -> tuple[IntArray, IntArray, F32, F32]:
        """:meth:`_pool_sparse` over the whole box of windows ``lo..hi`` (per axis) of every sample:
        the same maxima in the same order, so the same bits; untouched windows equal their table
        values and drop out as unchanged."""
        cout = self.channels[layer + 1]
        box = (slice(None), *(slice(2 * a, 2 * z + 3) for a, z in zip(lo, hi, strict=True)))
        pre = tables.pre[layer].reshape(-1, *grid, cout)[box]
        y = flat.reshape(n_samples, *grid, cout)[box]
        y = y + (pre[pids[0]] if (pids == pids[0]).all() else pre[pids])
        for ax, m in enumerate(hi - lo + 1, start=1):  # frames, then rows, then columns
            sl: list[slice] = [slice(None)] * 5
            three = []
            for d in range(3):
                sl[ax] = slice(d, d + 2 * int(m) - 1, 2)
                three.append(y[tuple(sl)])
            y = np.maximum(np.maximum(three[0], three[1]), three[2])
        base = tables.post[layer].reshape(-1, *osh, cout)[
            (slice(None), *(slice(a, z + 1) for a, z in zip(lo, hi, strict=True)))][pids]
        bt, *uc = np.nonzero((y != base).any(axis=-1))
        idx = (bt, *uc)
        return bt, np.stack(uc, axis=1) + lo, y[idx], base[idx]


class PatternTables:
    """Per pattern of dead frames, the pre-pool (padded with -inf) and pooled maps of each layer for
    the dense input volume ``volume(dead)`` (F, H, W, 3); stacked over patterns for gathers."""

    def __init__(self, cnn: RandomCNN3D, volume: Callable[[NDArray[np.bool_]], F32]) -> None:
        self.cnn, self.volume = cnn, volume
        self.ids: dict[bytes, int] = {}
        self.pre: list[F32] = []  # views of the first len(ids) patterns' rows of the buffers
        self.post: list[F32] = []
        self._bufs: list[F32] = []  # pre and post per layer, room for a doubling number of patterns

    def ids_of(self, dead: NDArray[np.bool_]) -> IntArray:
        """Pattern ids of the rows of ``dead`` (B, F), computing the tables of new patterns."""
        rows = np.ascontiguousarray(dead, dtype=bool)
        keys = [r.tobytes() for r in rows]  # a dict lookup per row (np.unique(axis=0) is slower)
        for key in sorted(set(keys) - self.ids.keys()):  # new patterns, in a fixed order
            row = np.frombuffer(key, dtype=bool)
            y = np.asarray(self.volume(row), np.float32)[None]
            pres, posts = [], []
            for layer in range(len(self.cnn.weights)):  # one sample at a time: bitwise reproducible
                pre = self.cnn.conv(layer, y)
                pad = np.pad(pre[0], ((1, 1), (1, 1), (1, 1), (0, 0)), constant_values=-np.inf)
                y = max_pool3d(pre)
                pres.append(pad.reshape(-1, pad.shape[-1]))
                posts.append(y[0].reshape(-1, y.shape[-1]))
            k = len(self.ids)
            self.ids[key] = k
            new = pres + posts
            if not self._bufs or len(self._bufs[0]) < (k + 1) * len(new[0]):  # grow by doubling
                cap = max(2 * k, 1)
                old = self._bufs
                self._bufs = [np.empty((cap * len(a), a.shape[1]), np.float32) for a in new]
                for o, bnew, a in zip(old, self._bufs, new, strict=False):
                    bnew[: k * len(a)] = o[: k * len(a)]
            for buf, a in zip(self._bufs, new, strict=True):
                buf[k * len(a) : (k + 1) * len(a)] = a
            views = [buf[: (k + 1) * len(a)] for buf, a in zip(self._bufs, new, strict=True)]
            self.pre, self.post = views[: len(pres)], views[len(pres) :]
        return np.array([self.ids[key] for key in keys], dtype=np.intp).reshape(-1)


def _changed_pixels(fr: U8, ref: U8) -> tuple[NDArray[np.bool_], tuple[IntArray, ...]]:
    """Dead frames (B, F) and the (b, t, i, j) of live frames' pixels that differ from ``ref``."""
    n, f, h, w, _ = fr.shape
    flat = fr.reshape(n, f, -1)
    words = flat.view(np.uint64) if flat.shape[2] % 8 == 0 else flat  # 8 bytes at a time
    dead = np.asarray(~words.any(axis=2), dtype=bool)
    if words is flat:  # generic path
        return dead, np.nonzero((fr != ref).any(axis=4) & ~dead[:, :, None, None])
    ref_words = np.ascontiguousarray(ref).reshape(-1).view(np.uint64)
    bb, tt, kk = np.nonzero((words != ref_words) & ~dead[:, :, None])
    px = np.unique(((bb * f + tt) * (h * w))[:, None] + (kk[:, None] * 8 + np.arange(8)) // 3)
    bt, p = np.divmod(px, h * w)
    b, t = np.divmod(bt, f)
    ok = (flat.reshape(n, f, h * w, 3)[b, t, p] != ref.reshape(-1, 3)[p]).any(axis=1)
    i, j = np.divmod(p[ok], w)
    return dead, (b[ok], t[ok], i, j)


def _encode_sparse(cnn: RandomCNN3D, frames: U8, ref: U8, delta: Callable[..., F32],
                   tables: PatternTables, chunk: int, work: dict[int, F32]) -> F32:
    """CNN(volume(dead) + sparse), the sparse part being delta(pixel, t, i, j) where a live frame != ref."""
    n, f, h, w, _ = frames.shape
    out = np.empty((n, int(np.prod(cnn_output_shape(f, h, w, cnn.channels[-1], len(cnn.weights))))), "f4")
    for s in range(0, n, chunk):
        fr = np.ascontiguousarray(frames[s : s + chunk])
        dead, (b, t, i, j) = _changed_pixels(fr, ref)
        vals = delta(fr[b, t, i, j], t, i, j)
        out[s : s + len(fr)] = cnn.forward_sparse(b, np.stack([t, i, j], axis=1), vals, tables.ids_of(dead),
                                                  tables, len(fr), (f, h, w), work)
    return out


class CNNFeaturizer:
    """Per-sample cached features CNN(frames - background), the default (module docstring).

    Args:
        background: The layout's static frame (H, W, 3) uint8 (:func:`lap3.envs.nav.render.background`).
        seed: Seed of the random CNN's weights.
        chunk: Samples per internal batch (bounds memory; results do not depend on it).
    """

    def __init__(self, background: U8, seed: int = 0, chunk: int = 32) -> None:
        bg = np.asarray(background)
        if bg.ndim != 3 or bg.shape[2] != 3 or bg.dtype != np.uint8:
            raise ValueError(f"background: expected an (H, W, 3) uint8 image, got {bg.shape} {bg.dtype}")
        self.background, self.cnn, self.chunk, self._bg32 = bg, RandomCNN3D(seed), int(chunk), bg.astype("f4")
        self.layout: Any = None
        self._work: dict[int, F32] = {}  # scratch (about 50 MB for chunk 32), kept between calls
        self._tables = PatternTables(self.cnn, lambda d: np.where(d[:, None, None, None], -self._bg32,
                                                                  np.float32(0.0)))

    @classmethod
    def from_layout(cls, layout: Any, seed: int = 0, chunk: int = 32) -> CNNFeaturizer:
        """Featurizer of a :class:`~lap3.envs.nav.layouts.NavLayout` (enables :meth:`encode_rollouts`)."""
        from lap3.envs.nav.render import background

        feat = cls(background(layout), seed, chunk)
        feat.layout = layout
        return feat

    def n_features(self, n_frames: int) -> int:
        """Feature count for videos of ``n_frames`` frames (960 for 11 or 13 frames of 60 x 80)."""
        h, w = self.background.shape[:2]
        return int(np.prod(cnn_output_shape(n_frames, h, w, self.cnn.channels[-1])))

    def encode(self, frames: U8) -> F32:
        """Features of each video (B, F, H, W, 3) uint8 -> (B, n_features) float32."""
        fr, (h, w) = np.asarray(frames), self.background.shape[:2]
        if fr.ndim != 5 or fr.shape[2:] != (h, w, 3) or fr.dtype != np.uint8:
            raise ValueError(f"frames: expected uint8 (B, F, {h}, {w}, 3), got {fr.dtype} {fr.shape}")

        def delta(v: U8, t: IntArray, i: IntArray, j: IntArray) -> F32:
            return v.astype(np.float32) - self._bg32[i, j]

        return _encode_sparse(self.cnn, fr, self.background, delta, self._tables, self.chunk, self._work)

    def encode_rollouts(self, positions: FloatArray, headings: FloatArray, alive: NDArray[np.bool_] | None,
                        every: int = 20) -> F32:
        """Encode rollouts (B, H+1, ...) as :meth:`encode` of their frames does, bit for bit, in chunks:
        the objective's per-candidate features.

        The frames are not drawn: the renderer's agent pixels of the live frames
        (:func:`~lap3.envs.nav.render.rollout_agent_pixels`) are the only ones that differ from the
        background, and dead frames are all zeros.
        """
        from lap3.envs.nav.render import AGENT_COLOUR, rollout_agent_pixels

        if self.layout is None:
            raise ValueError("encode_rollouts: build the featurizer with CNNFeaturizer.from_layout")
        (h, w), n = self.background.shape[:2], len(positions)
        agent = np.array(AGENT_COLOUR, np.uint8)
        delta = (agent.astype(np.float32) - self._bg32).reshape(-1, 3)  # as encode's delta, per pixel
        shows = (self.background != agent).any(axis=2).reshape(-1)  # pixels the agent changes
        out: F32 | None = None
        for s in range(0, n, self.chunk):
            live, px = rollout_agent_pixels(self.layout, positions[s : s + self.chunk],
                                            headings[s : s + self.chunk],
                                            None if alive is None else alive[s : s + self.chunk], every)
            f = live.shape[1]
            if out is None:
                out = np.empty((n, self.n_features(f)), np.float32)
            bt, p = np.divmod(px, h * w)
            on = shows[p]
            bt, p = bt[on], p[on]
            b, t = np.divmod(bt, f)
            i, j = np.divmod(p, w)
            out[s : s + len(live)] = self.cnn.forward_sparse(b, np.stack([t, i, j], axis=1), delta[p],
                                                             self._tables.ids_of(~live), self._tables,
                                                             len(live), (f, h, w), self._work)
        if out is None:  # no rollouts: still check the shapes
            live, _ = rollout_agent_pixels(self.layout, positions, headings, alive, every)
            out = np.empty((0, self.n_features(live.shape[1])), np.float32)
        return out


class CNNLatent:
    """Latent ``"cnn"``: the cached per-sample CNN features, centred by the batch mean at each fit."""

    uses_features = True

    def __init__(self) -> None:
        self._mean: FloatArray | None = None

    def fit(self, X: FloatArray, features: FloatArray | None) -> None:
        """Store the batch mean of the features (cheap: nothing is re-encoded)."""
        if features is None:
            raise ValueError("latent 'cnn': the objective returned no features (see CNNFeaturizer)")
        self._mean = np.asarray(features, dtype=float).mean(axis=0)

    def transform(self, X: FloatArray, features: FloatArray | None) -> FloatArray:
        """Centred features."""
        if features is None or self._mean is None:
            raise ValueError("latent 'cnn': needs features and a prior fit")
        return np.asarray(features, dtype=float) - self._mean


def positions_features(positions: FloatArray, alive: NDArray[np.bool_] | None, every: int = 20) -> FloatArray:
    """Sub-sampled agent positions (B, 2 F): (x, z) at steps 0, every, ...; the last live one after an end."""
    pos = np.asarray(positions, dtype=float)
    if pos.ndim != 3 or pos.shape[2] != 2:
        raise ValueError(f"positions: expected shape (B, H+1, 2), got {pos.shape}")
    b, t1 = pos.shape[:2]
    steps = np.broadcast_to(np.arange(t1), (b, t1))
    if alive is not None:
        al = np.asarray(alive, dtype=bool)
        if al.shape != (b, t1):
            raise ValueError(f"alive: expected shape ({b}, {t1}), got {al.shape}")
        steps = np.maximum(np.maximum.accumulate(np.where(al, steps, -1), axis=1), 0)
    return np.take_along_axis(pos, steps[:, ::every, None], axis=1).reshape(b, -1)
