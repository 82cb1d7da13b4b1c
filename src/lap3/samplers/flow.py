"""Inner sampling in a flow's latent ("LaP3 -latent Phi_h", appendix F.7, table 19)."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
from numpy.typing import NDArray

from lap3.latents.realnvp import RealNVP
from lap3.samplers.base import InnerSampler, LeafContext
from lap3.space import FloatArray, Space


class FlowSampler:
    """Runs an inner sampler in the latent z of a :class:`RealNVP` (an :class:`InnerSampler`).

    The inner sampler must be built on :meth:`latent_space` (N(0, I) prior in z). The leaf's
    samples are mapped to z before the inner sampler sees them and its candidates are mapped
    back with the exact inverse; a region test is applied to the mapped-back points.

    Args:
        inner: Sampler working in z.
        flow: The flow (trained by :meth:`refit`).
        rng: Stream for minibatches and training subsets.
        steps: Adam steps per :meth:`refit`.
        max_samples: Train on at most this many points (a random subset beyond).
        batch_size: Adam minibatch size.
        lr: Adam learning rate.
    """

    def __init__(self, inner: InnerSampler, flow: RealNVP, rng: np.random.Generator,
                 steps: int = 50, max_samples: int = 2000, batch_size: int = 256,
                 lr: float = 1e-3) -> None:
        self.inner = inner
        self.flow = flow
        self.rng = rng
        self.steps = steps
        self.max_samples = max_samples
        self.batch_size = batch_size
        self.lr = lr
        self.n_refits = 0
        # z of the last leaf seen, by (epoch, leaf): a leaf's samples are fixed until the next
        # rebuild and the flow until the next refit, both of which clear it
        self._zcache: tuple[tuple[int, tuple[int, ...]], FloatArray] | None = None

    @staticmethod
    def latent_space(dim: int) -> Space:
        """The space the inner sampler should be given: N(0, I) in z."""
        return Space.gaussian(0.0, 1.0, dim=dim)

    def refit(self, X_all: FloatArray) -> None:
        """Train the flow ``steps`` more steps on (a subset of) the samples; reset the inner
        sampler, whose state refers to the previous map."""
        X = np.asarray(X_all, dtype=float)
        if X.ndim == 2:
            X = X[np.all(np.isfinite(X), axis=1)]
        if X.ndim == 2 and X.shape[0] > self.max_samples:
            X = X[np.sort(self.rng.choice(X.shape[0], self.max_samples, replace=False))]
        self.flow.fit(X, self.steps, batch_size=self.batch_size, lr=self.lr, rng=self.rng)
        self.n_refits += 1
        self._zcache = None
        reset = getattr(self.inner, "reset", None)
        if callable(reset):
            reset()
        else:
            self.inner.on_rebuild()

    @property
    def n_ended(self) -> int:
        """The inner sampler's CMA-ES runs that have ended (0 for other samplers), which the
        polish run's ``polish_after="retired"`` waits for. Runs reset at a refit do not count."""
        return int(getattr(self.inner, "n_ended", 0))

    def on_rebuild(self) -> None:
        """Forwarded to the inner sampler."""
        self._zcache = None
        self.inner.on_rebuild()

    def propose(self, ctx: LeafContext, n: int) -> tuple[FloatArray, list[Any]]:
        """Candidates from the inner sampler in z, mapped back to x."""
        region = ctx.region
        zregion = None if region is None else (lambda Zc: region(self.flow.inverse(Zc)))
        zctx = dataclasses.replace(ctx, X=self._latents(ctx), region=zregion)
        Z, tokens = self.inner.propose(zctx, n)
        return self.flow.inverse(np.asarray(Z, dtype=float)), tokens

    def _latents(self, ctx: LeafContext) -> FloatArray:
        """z of the leaf's samples, cached while the leaf and the flow stay the same. A leaf
        that grows between rebuilds (``grow_leaves``) appends rows: only those are mapped."""
        key = (ctx.epoch, tuple(ctx.key))
        X = np.asarray(ctx.X, dtype=float)
        if self._zcache is None or self._zcache[0] != key or len(self._zcache[1]) > len(X):
            self._zcache = (key, self.flow.forward(X))
        elif len(self._zcache[1]) < len(X):
            Z = self._zcache[1]
            self._zcache = (key, np.concatenate([Z, self.flow.forward(X[len(Z):])]))
        return self._zcache[1]

    def observe(self, tokens: list[Any], values: FloatArray, indices: NDArray[np.intp]) -> None:
        """Forwarded to the inner sampler."""
        self.inner.observe(tokens, values, indices)
