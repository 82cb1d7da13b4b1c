"""What :func:`lap3.envs.nav.render.render_poses` draws, without drawing it, for the authors' latent.

A live frame is the layout's :func:`~lap3.envs.nav.render.background` with the agent's pixels set
to :data:`~lap3.envs.nav.render.AGENT_COLOUR`; a dead frame (alive flag off) is all zeros. So the
batch's integer frame sum and each frame's pixels that differ from the background follow from the
poses and the renderer's agent pixels (:func:`lap3.envs.nav.render.rollout_agent_pixels`),
exactly, with no (B, F, 60, 80, 3) array: :class:`lap3.latents.nav_cnn_authors.AuthorsCNNLatent` uses them.
"""
from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

IntArray = NDArray[np.intp]
BoolArray = NDArray[np.bool_]
F32 = NDArray[np.float32]


def pose_pixels(layout: Any, poses: Any) -> tuple[BoolArray, IntArray]:
    """Live frames (B, F) of :func:`~lap3.envs.nav.render.pose_features` rows (B, 4 F), and the
    flat indices into (B, F, 60, 80) of the pixels :func:`~lap3.envs.nav.render.render_poses`
    paints the agent's colour, ascending (sample, frame, row, column), each once."""
    from lap3.envs.nav.render import rollout_agent_pixels

    p = np.asarray(poses, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] % 4:
        raise ValueError(f"poses: expected shape (B, 4 F), got {p.shape}")
    p = p.reshape(len(p), -1, 4)  # the frames' poses themselves: every step is a frame
    live, px = rollout_agent_pixels(layout, p[..., :2], p[..., 2], p[..., 3] > 0.5, every=1)
    return live, np.asarray(px, np.intp)


def frame_sums(bg: NDArray[np.uint8], live: BoolArray, px: IntArray) -> NDArray[np.int64]:
    """The int64 sum over samples of the frames (F, H, W, 3), as ``frames.sum(0, dtype=np.int64)``:
    n_live[t] * background + count[t, pixel] * (agent colour - background)."""
    from lap3.envs.nav.render import AGENT_COLOUR

    f = live.shape[1]
    h, w = bg.shape[:2]
    bg64 = bg.reshape(h * w, 3).astype(np.int64)
    count = np.bincount(px % (f * h * w), minlength=f * h * w).reshape(f, h * w, 1)
    s = live.sum(axis=0).reshape(f, 1, 1) * bg64 + count * (np.array(AGENT_COLOUR, np.int64) - bg64)
    return s.reshape(f, h, w, 3)


def changed_pixels(bg: NDArray[np.uint8], live: BoolArray, px: IntArray) -> tuple[BoolArray, IntArray]:
    """Dead frames (B, F) and the flat (B, F, H, W) indices of the live frames' pixels that differ
    from the background ``bg``, ascending: what ``_changed_pixels(frames, bg)`` finds. (It also
    calls dead a live frame that is all zeros, possible only on an all-zero background, where the
    dead and the live volumes, |0 - mean| and |bg - mean|, are the same: no difference.)"""
    from lap3.envs.nav.render import AGENT_COLOUR

    h, w = bg.shape[:2]
    dead = ~live
    shows = (bg != np.array(AGENT_COLOUR, np.uint8)).any(axis=2).reshape(-1)  # pixels the agent changes
    return dead, px[shows[px % (h * w)]]


def encode_poses(cnn: Any, layout: Any, poses: Any, mean: F32, ref_d: F32, tables: Any, chunk: int,
                 work: dict[int, F32], pixels: tuple[BoolArray, IntArray] | None = None) -> F32:
    """:func:`lap3.latents.nav_cnn._encode_sparse` of the rendered poses against the background,
    bit for bit, without the frames: ``delta`` is |agent colour - mean| - ``ref_d`` at the agent's
    pixels. ``work`` (forward_sparse's scratch) is emptied if a call fails, as it may be left dirty.
    ``pixels``: :func:`pose_pixels` of ``poses``, if already at hand."""
    from lap3.envs.nav.render import AGENT_COLOUR, background
    from lap3.latents.nav_cnn import cnn_output_shape

    bg = background(layout)
    live, px = pose_pixels(layout, poses) if pixels is None else pixels
    (n, f), (h, w) = live.shape, bg.shape[:2]
    dead, px = changed_pixels(bg, live, px)
    table = (np.abs(np.array(AGENT_COLOUR, np.uint8).astype(np.float32) - mean) - ref_d).reshape(-1, 3)
    out = np.empty((n, int(np.prod(cnn_output_shape(f, h, w, cnn.channels[-1], len(cnn.weights))))),
                   np.float32)
    cuts = np.searchsorted(px, np.arange(0, n + chunk, chunk) * (f * h * w))  # samples s.. s + chunk
    for k, s in enumerate(range(0, n, chunk)):
        bt, p = np.divmod(px[cuts[k] : cuts[k + 1]] - s * (f * h * w), h * w)
        b, t = np.divmod(bt, f)
        i, j = np.divmod(p, w)
        m = min(chunk, n - s)
        try:
            out[s : s + m] = cnn.forward_sparse(b, np.stack([t, i, j], axis=1), table[t * (h * w) + p],
                                                tables.ids_of(dead[s : s + m]), tables, m, (f, h, w), work)
        except BaseException:
            work.clear()
            raise
    return out
