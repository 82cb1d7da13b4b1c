"""The authors' CNN latent for navigation, ``"cnn-authors"``: CNN(|frames - batch mean|), every
sample re-encoded at each fit (docs/tasks.md §6; the network and its exact sparse evaluation are
in :mod:`lap3.latents.nav_cnn`)."""
from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from lap3.latents.nav_cnn import F32, U8, IntArray, PatternTables, RandomCNN3D, _encode_sparse
from lap3.space import FloatArray


class AuthorsCNNLatent:
    """Latent ``"cnn-authors"``: CNN(|frames - batch mean|), all samples re-encoded at each fit.

    With a ``layout``, features are :func:`lap3.envs.nav.render.pose_features` rows, and the frames
    they render to are never drawn: the batch mean and each live frame's changed pixels (the
    agent's) come from the poses (:mod:`lap3.latents.nav_pixels`), the same bits as from the
    frames. Otherwise features are flattened uint8 frames (n, F * 60 * 80 * 3), memory-hungry in
    the sample store (8 bytes per pixel channel).
    """

    uses_features = True

    def __init__(self, seed: int = 0, layout: Any = None, chunk: int = 32) -> None:
        self.cnn, self.layout, self.chunk = RandomCNN3D(seed), layout, int(chunk)
        self.mean: F32 | None = None
        self._frames_kept: U8 | None = None
        self._fit_features: Any = None
        self._Z: F32 | None = None
        self._encode: Callable[[Any], F32] | None = None
        self._work: dict[int, F32] = {}  # forward_sparse's scratch, all zeros between calls

    @property
    def frames(self) -> U8 | None:
        """The fitted samples' frames (n, F, 60, 80, 3) uint8, as the authors keep them; with a
        layout rendered from the poses on first access (and kept until the next fit)."""
        if self._frames_kept is None and self.layout is not None and self._fit_features is not None:
            self._frames_kept = self._frames(self._fit_features)
        return self._frames_kept

    def _frames(self, features: FloatArray) -> U8:
        from lap3.envs.nav import render

        F = np.asarray(features)
        if self.layout is not None:
            return render.render_poses(self.layout, F)
        per = render.FRAME_HEIGHT * render.FRAME_WIDTH * 3
        if F.ndim != 2 or F.shape[1] % per:
            raise ValueError(f"latent 'cnn-authors': features must be flattened frames (n, F * {per})")
        return np.clip(np.rint(F), 0, 255).astype(np.uint8).reshape(len(F), -1, render.FRAME_HEIGHT,
                                                                     render.FRAME_WIDTH, 3)

    def fit(self, X: FloatArray, features: FloatArray | None) -> None:
        """Take the frames' batch mean and encode them all (the authors' re-encoding)."""
        if features is None:
            raise ValueError("latent 'cnn-authors': the objective returned no features")
        self._frames_kept = None
        if self.layout is not None:
            from lap3.envs.nav.render import background
            from lap3.latents.nav_pixels import frame_sums, pose_pixels

            pixels = pose_pixels(self.layout, features)
            ref = background(self.layout)
            mean = (frame_sums(ref, *pixels) / len(pixels[0])).astype(np.float32)
        else:
            fr = self._frames_kept = self._frames(features)
            mean = (fr.sum(axis=0, dtype=np.int64) / len(fr)).astype(np.float32)
            # Any reference frame gives exact results; one close to most live frames keeps the sparse
            # part small.
            live = fr[fr.reshape(len(fr), fr.shape[1], -1).any(axis=2)]
            ref = live[0] if len(live) else fr[0, 0]
        ref_d = np.abs(ref.astype(np.float32) - mean)  # |reference - mean| per frame
        tables = PatternTables(self.cnn, lambda d: np.where(d[:, None, None, None], mean, ref_d))
        self.mean, self._fit_features = mean, features
        if self.layout is not None:
            from lap3.latents.nav_pixels import encode_poses

            def enc(poses: Any, px: Any = None) -> F32:
                return encode_poses(self.cnn, self.layout, poses, mean, ref_d, tables, self.chunk,
                                    self._work, px)

            self._encode, self._Z = enc, enc(features, pixels)
            return

        def delta(v: U8, t: IntArray, i: IntArray, j: IntArray) -> F32:
            return np.abs(v.astype(np.float32) - mean[t, i, j]) - ref_d[t, i, j]

        self._encode = lambda feats: _encode_sparse(self.cnn, self._frames(feats), ref, delta, tables,
                                                    self.chunk, {})
        self._Z = _encode_sparse(self.cnn, fr, ref, delta, tables, self.chunk, {})

    def transform(self, X: FloatArray, features: FloatArray | None) -> FloatArray:
        """The fitted encodings, or new samples encoded against the fitted mean."""
        if features is None or self._Z is None or self._encode is None:
            raise ValueError("latent 'cnn-authors': needs features and a prior fit")
        if features is self._fit_features:
            return self._Z.astype(float)
        return self._encode(features).astype(float)


def nav_authors_latent(task: str, seed: str, **kw: Any) -> AuthorsCNNLatent:
    """``"nav-cnn-authors:TASK:SEED"``: the authors' latent on pose features of that navigation episode."""
    from lap3.envs.nav.layouts import make_layout

    return AuthorsCNNLatent(seed=int(seed), layout=make_layout(task, int(seed)))
