"""The random 3-D CNN partition latent for MiniGrid episodes (docs/tasks.md §8; appendix tables 13, 17).

Input: a rollout's full-grid symbolic frames every 10 steps, (B, F, W, H, 3) uint8 with channels
(object type, colour, state) as :func:`lap3.envs.minigrid_tasks.rollout_logits` records them (zero
frames after an early end). Each channel is scaled to [0, 1] by its largest value in ``minigrid``'s
tables, so the object type does not outweigh the colour by its larger index range.

Network (the navigation CNN of docs/tasks.md §6 with average pooling): 3 x [conv 3x3x3, padding 1, with
bias -> average-pool kernel 3, stride 2, padding 1 (zero padding counted, as PyTorch's default)],
channels 3 -> 6 -> 6 -> 6, no non-linearity, weights uniform(+-1/sqrt(fan_in)) from a seeded
Generator (:class:`lap3.latents.nav_cnn.RandomCNN3D`). Sizes follow the input: an axis is pooled only
while the pooled length stays at least ``min_size`` (3), so a 6 x 6 grid keeps a 3 x 3 map instead
of collapsing to one cell, 8 x 8 ends at 4 x 4 and the 25 x 25 MultiRoom grid at 4 x 4
(:func:`grid_cnn_output_shape`).

Without a non-linearity the whole network is affine in the frames, so centring by the batch mean
before or after it is the same; the features are computed once per sample, when it is evaluated,
and LaP3 partitions on them directly (``latent="features"``).

Speed: a frame differs from the episode's first frame in a few cells (the agent, a door, a key),
and a frame after an early end is all zeros. Given that ``reference`` frame, and since the network
is affine, a sample's features are those of the reference volume with its dead frames zeroed (one
dense pass per pattern of dead frames, cached) plus, for each changed cell, its change times the
network's linear response to that cell (one dense pass of the bias-free network per channel of each
cell position, computed when first needed and cached). Equal to the dense pass up to rounding
(tested); one sample costs well under a millisecond, where a dense pass of a 6 x 6 grid's 18 frames
costs several (LaP3 with one candidate per selection encodes one sample at a time).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from lap3.latents.nav_cnn import RandomCNN3D

F32 = NDArray[np.float32]
MIN_SIZE = 3
"""An axis is pooled only while its pooled length stays at least this."""


def _pooled(n: int, min_size: int) -> int:
    return (n + 1) // 2 if (n + 1) // 2 >= min_size else n


def grid_cnn_output_shape(n_frames: int, width: int, height: int, channels: int = 6, layers: int = 3,
                          min_size: int = MIN_SIZE) -> tuple[int, int, int, int]:
    """(C, F, W, H) of the CNN's output, e.g. (6, 3, 3, 3) for 18 frames of a 6 x 6 grid."""
    f, w, h = n_frames, width, height
    for _ in range(layers):
        f, w, h = _pooled(f, min_size), _pooled(w, min_size), _pooled(h, min_size)
    return channels, f, w, h


def avg_pool_axis(y: F32, axis: int, min_size: int = MIN_SIZE) -> F32:
    """Average-pool (kernel 3, stride 2, zero padding 1, divisor 3) along ``axis`` if the pooled
    length stays at least ``min_size``; a 3 x 3 x 3 average pool is the product of three of these."""
    n = y.shape[axis]
    if _pooled(n, min_size) == n:
        return y
    z = np.moveaxis(y, axis, 0)
    m = (n + 1) // 2
    out = z[0::2].copy()  # centres 2u, plus the neighbours 2u - 1 and 2u + 1 where they exist
    out[1:] += z[1 : 2 * m - 1 : 2]
    out[: n // 2] += z[1 : 2 * (n // 2) : 2]
    out /= np.float32(3.0)
    return np.moveaxis(out, 0, axis)


class GridCNN:
    """Untrained random 3-D CNN over MiniGrid frames with average pooling (see the module).

    Args:
        seed: Seed of the weights.
        scale: Divisors of the three symbolic channels (default: the largest object, colour and
            state indices of ``minigrid``; (10, 5, 2) when the package is missing).
        min_size: An axis is pooled only while its pooled length stays at least this.
        chunk: Samples per dense pass (bounds memory).
    """

    def __init__(self, seed: int = 0, scale: tuple[float, float, float] | None = None,
                 min_size: int = MIN_SIZE, chunk: int = 256) -> None:
        self.cnn = RandomCNN3D(seed, channels=(3, 6, 6, 6), bias=True)
        self.scale = np.asarray(scale if scale is not None else _symbol_scale(), np.float32)
        if self.scale.shape != (3,) or not np.all(self.scale > 0):
            raise ValueError(f"scale: expected 3 positive divisors, got {scale!r}")
        self.min_size = int(min_size)
        self.chunk = int(chunk)
        self._linear = RandomCNN3D(seed, channels=(3, 6, 6, 6), bias=False)  # same weights, no biases
        self._patterns: dict[tuple[bytes, bytes, tuple[int, ...]], F32] = {}
        self._columns: dict[tuple[int, int, int], tuple[F32, NDArray[np.bool_]]] = {}

    def output_shape(self, n_frames: int, width: int, height: int) -> tuple[int, int, int, int]:
        """(C, F, W, H) of the features of (n_frames, width, height) frames."""
        return grid_cnn_output_shape(n_frames, width, height, self.cnn.channels[-1],
                                     len(self.cnn.weights), self.min_size)

    def n_features(self, n_frames: int, width: int, height: int) -> int:
        """Length of a sample's feature vector."""
        return int(np.prod(self.output_shape(n_frames, width, height)))

    def encode(self, frames: NDArray[np.uint8], reference: NDArray[np.uint8] | None = None) -> F32:
        """Features (B, k) of frames (B, F, W, H, 3), flattened in PyTorch's (C, F, W, H) order.

        Args:
            frames: Symbolic frames, all-zero for the steps after an early end.
            reference: A frame (W, H, 3) most frames differ from in few cells (the episode's first
                frame) for the sparse first layer; None computes every layer densely.

        Raises:
            ValueError: for frames that are not (B, F, W, H, 3) or a reference of another shape.
        """
        frames = np.asarray(frames)
        if frames.ndim != 5 or frames.shape[-1] != 3:
            raise ValueError(f"frames: expected (B, F, W, H, 3), got shape {frames.shape}")
        if reference is not None and np.shape(reference) != frames.shape[2:]:
            raise ValueError(f"reference: expected shape {frames.shape[2:]}, got {np.shape(reference)}")
        if reference is not None:
            return self._encode_affine(frames, np.asarray(reference))
        b, f, w, h, _ = frames.shape
        out = np.empty((b, self.n_features(f, w, h)), np.float32)
        for s in range(0, b, self.chunk):
            out[s : s + self.chunk] = self._dense(self.cnn, frames[s : s + self.chunk].astype(np.float32)
                                                  / self.scale)
        return out

    def _dense(self, net: RandomCNN3D, x: F32) -> F32:
        """The network ``net`` on scaled volumes x (B, F, W, H, 3): features (B, k)."""
        y = x
        for layer in range(len(net.weights)):
            y = self._pool(net.conv(layer, y))
        return np.ascontiguousarray(y.transpose(0, 4, 1, 2, 3)).reshape(len(y), -1)

    def _pool(self, y: F32) -> F32:
        for ax in (1, 2, 3):
            y = avg_pool_axis(y, ax, self.min_size)
        return y

    def _encode_affine(self, frames: NDArray[np.uint8], ref: NDArray[np.uint8]) -> F32:
        """Features of frames as (reference volume of the dead-frame pattern) + sum over changed
        cells of (change) @ (the linear response to the cell) (see the module)."""
        b, f, w, h, _ = frames.shape
        live = np.asarray(frames.reshape(b, f, -1).any(axis=2))
        r = ref.astype(np.float32) / self.scale
        out = np.stack([self._pattern(ref, r, row) for row in live]) if b else \
            np.empty((0, self.n_features(f, w, h)), np.float32)
        changed = np.asarray(frames != ref).any(axis=-1) & live[:, :, None, None]
        bi, ti, xi, yi = np.nonzero(changed)
        if len(bi):
            d = frames[bi, ti, xi, yi].astype(np.float32) / self.scale - r[xi, yi]  # (n, 3)
            cols = self._response((f, w, h), (ti * w + xi) * h + yi)  # (n, 3, k)
            # Elementwise, in channel order: a sample's sum does not depend on its batch.
            part = d[:, 0, None] * cols[:, 0] + d[:, 1, None] * cols[:, 1] + d[:, 2, None] * cols[:, 2]
            np.add.at(out, bi, part)
        return out

    def _pattern(self, ref: NDArray[np.uint8], r: F32, live: NDArray[np.bool_]) -> F32:
        """Features (k,) of the reference volume with the frames of ``live`` False zeroed (cached)."""
        key = (ref.tobytes(), live.tobytes(), ref.shape)
        if key not in self._patterns:
            vol = np.where(live[:, None, None, None], r, np.float32(0.0)).astype(np.float32)[None]
            self._patterns[key] = self._dense(self.cnn, vol)[0]
        return self._patterns[key]  # np.stack copies it

    def _response(self, shape: tuple[int, int, int], cells: NDArray[np.intp]) -> F32:
        """The bias-free network's features (n, 3, k) of a unit change of each channel at the flat
        cell positions ``cells`` of an (F, W, H) volume; computed once per position."""
        f, w, h = shape
        if shape not in self._columns:
            k = self.n_features(f, w, h)
            self._columns[shape] = (np.zeros((f * w * h, 3, k), np.float32), np.zeros(f * w * h, bool))
        table, done = self._columns[shape]
        vol = np.zeros((3, f * w * h, 3), np.float32)
        for pos in np.unique(cells[~done[cells]]):  # one position per pass: the same bits whatever
            vol[[0, 1, 2], pos, [0, 1, 2]] = 1.0  # the cache held before (resumed runs replay)
            table[pos] = self._dense(self._linear, vol.reshape(3, f, w, h, 3))
            vol[[0, 1, 2], pos, [0, 1, 2]] = 0.0
            done[pos] = True
        return table[cells]


def _symbol_scale() -> tuple[float, float, float]:
    try:
        from minigrid.core.constants import COLOR_TO_IDX, OBJECT_TO_IDX, STATE_TO_IDX
    except ImportError:  # pragma: no cover - minigrid is an optional extra
        return 10.0, 5.0, 2.0
    return (float(max(OBJECT_TO_IDX.values())), float(max(COLOR_TO_IDX.values())),
            float(max(max(STATE_TO_IDX.values()), 3)))
