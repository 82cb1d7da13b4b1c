"""Latent maps s(.): what the partition tree clusters and separates (Algorithm 2's input).

A latent map turns a batch of points X (and, when the objective returns them, per-sample
features such as rollout frames) into partition vectors Z. LaP3's point is that Z may differ from
the optimised space: partitioning on trajectory outcomes instead of action sequences.

The protocol and the generic maps (identity, the told features, PCA); the registry by name is
:mod:`lap3.latents`.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from lap3.space import FloatArray


@runtime_checkable
class LatentMap(Protocol):
    """Protocol of a latent map."""

    uses_features: bool
    """Whether the map reads the told features (then regions cannot be tested from x alone)."""

    def fit(self, X: FloatArray, features: FloatArray | None) -> None:
        """Fit on all stored samples (called at each tree rebuild)."""

    def transform(self, X: FloatArray, features: FloatArray | None) -> FloatArray:
        """Latent vectors, shape (n, k)."""


class IdentityLatent:
    """s(x) = x: partition the optimised space itself (LaMCTS; the "-nolatent" ablation)."""

    uses_features = False

    def fit(self, X: FloatArray, features: FloatArray | None) -> None:
        """Nothing to fit."""

    def transform(self, X: FloatArray, features: FloatArray | None) -> FloatArray:
        """Return X."""
        return X


class FeatureLatent:
    """s = the objective's features as told (e.g. cached trajectory embeddings)."""

    uses_features = True

    def fit(self, X: FloatArray, features: FloatArray | None) -> None:
        """Check features are present."""
        if features is None:
            raise ValueError("latent 'features': the objective returned no features")

    def transform(self, X: FloatArray, features: FloatArray | None) -> FloatArray:
        """Return the features."""
        if features is None:
            raise ValueError("latent 'features': the objective returned no features")
        return features


class PCALatent:
    """Principal components of x or of the features, refitted at every rebuild.

    Args:
        n_components: Number of components kept (capped by the data's rank).
        source: ``"x"`` or ``"features"``.
    """

    def __init__(self, n_components: int = 8, source: str = "x") -> None:
        if source not in ("x", "features"):
            raise ValueError(f"latent 'pca': source must be 'x' or 'features', got {source!r}")
        if n_components < 1:
            raise ValueError(f"latent_dim: expected a positive integer, got {n_components}")
        self.n_components = int(n_components)
        self.source = source
        self.uses_features = source == "features"
        self._mean: FloatArray | None = None
        self._comp: FloatArray | None = None

    def _src(self, X: FloatArray, features: FloatArray | None) -> FloatArray:
        if self.source == "features":
            if features is None:
                raise ValueError("latent 'pca' on features: the objective returned no features")
            return features
        return X

    def fit(self, X: FloatArray, features: FloatArray | None) -> None:
        """Fit the components by an SVD of the centred data."""
        S = self._src(X, features)
        self._mean = S.mean(axis=0)
        _, _, vt = np.linalg.svd(S - self._mean, full_matrices=False)
        self._comp = vt[: min(self.n_components, vt.shape[0])]

    def transform(self, X: FloatArray, features: FloatArray | None) -> FloatArray:
        """Project onto the fitted components."""
        if self._mean is None or self._comp is None:
            raise RuntimeError("PCALatent.transform called before fit")
        return (self._src(X, features) - self._mean) @ self._comp.T
