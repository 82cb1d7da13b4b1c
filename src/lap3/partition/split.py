"""One split of Algorithm 2 (appendix A, lines 6-9): 2-means, then an SVM boundary.

Line 7: the node's samples are clustered by 2-means on [s(x), value]. The authors clustered the
raw vectors, so with a high-dimensional latent the value column hardly mattered (docs/algorithm.md §4). Here
each latent column is z-scored within the node and the latent block is scaled by 1/sqrt(k), so it
carries unit total variance; the z-scored value column gets weight ``value_weight`` (default 1).
The value thus counts as much as the whole latent, whatever k is.

Lines 8-9: an RBF SVM (gamma = 1/k, C = 1, retried with C = 10 ... 1e10 when it predicts one
class, as the authors did) learns s(x) -> cluster label, and its *predictions* define the
children, so that a later membership walk agrees with the assignment. The child with the higher
max utility is "good". Any degenerate case (a cluster or predicted side with < 2 samples,
constant data, an SVM failure) returns ``None``: the node stays a leaf. Nothing here raises on
ties or duplicates.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from sklearn.exceptions import ConvergenceWarning
from sklearn.svm import SVC

from lap3._numerics import mean_std
from lap3.space import FloatArray

IntArray = NDArray[np.intp]


@dataclass(frozen=True)
class SplitConfig:
    """Options of a split.

    Attributes:
        use_value: Cluster on [s(x), value] (True, Algorithm 2 / LaMCTS) or on s(x) alone.
        standardize: Z-score columns before clustering (see module docstring); False is the
            authors' raw clustering.
        value_weight: Weight of the standardised value column.
        svm_c: First SVM regularisation constant (retries multiply it by 10 up to 1e10).
        svm_max_samples: Train the SVM on at most this many samples (a stratified random
            subset); all samples are then assigned by its predictions. Keeps rebuilds
            O(n) instead of O(n^2) at large budgets.
        kmeans_restarts: Restarts of 2-means (best inertia kept).
    """

    use_value: bool = True
    standardize: bool = True
    value_weight: float = 1.0
    svm_c: float = 1.0
    svm_max_samples: int = 500
    kmeans_restarts: int = 2


@dataclass
class SvmBoundary:
    """The decision function of a fitted binary RBF SVM, evaluated with NumPy.

    f(z) = sum_i a_i exp(-gamma |z - sv_i|^2) + b; label = classes[1] if f(z) > 0 else
    classes[0] (scikit-learn's convention). One matrix product per batch instead of
    scikit-learn's per-call validation: membership walks call it thousands of times. The split
    labels are computed with the same function, so the walk agrees with the assignment exactly.
    """

    sv: FloatArray
    sv_sq: FloatArray
    coef: FloatArray
    intercept: float
    gamma: float
    classes: IntArray

    @classmethod
    def from_svc(cls, svc: SVC, gamma: float) -> SvmBoundary:
        """Extract the boundary of a fitted two-class ``SVC``."""
        sv = np.asarray(svc.support_vectors_, dtype=float)
        return cls(sv=sv, sv_sq=(sv**2).sum(axis=1), coef=np.asarray(svc.dual_coef_[0], float),
                   intercept=float(svc.intercept_[0]), gamma=gamma,
                   classes=np.asarray(svc.classes_, dtype=np.intp))

    def decision(self, Zs: FloatArray) -> FloatArray:
        """Decision values of standardised latents."""
        d2 = (Zs**2).sum(axis=1)[:, None] - 2.0 * Zs @ self.sv.T + self.sv_sq[None, :]
        return np.exp(-self.gamma * np.maximum(d2, 0.0)) @ self.coef + self.intercept

    def predict(self, Zs: FloatArray) -> IntArray:
        """Labels of standardised latents."""
        return np.where(self.decision(Zs) > 0, self.classes[1], self.classes[0]).astype(np.intp)


@dataclass
class SplitResult:
    """A successful split: the boundary and which samples went where."""

    svm: SvmBoundary
    mean: FloatArray
    scale: FloatArray
    good_label: int
    labels: IntArray  # SVM prediction per node sample, in node order

    def predict(self, Z: FloatArray) -> IntArray:
        """SVM labels of latent vectors Z (n, k)."""
        return self.svm.predict(_standardize(Z, self.mean, self.scale))

    def is_good(self, Z: FloatArray) -> NDArray[np.bool_]:
        """Whether each latent vector falls on the good side."""
        return self.predict(Z) == self.good_label


def _zscore(A: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    # Fast path: numpy's own mean and std arithmetic (same bits as A.mean(0), A.std(0)) with
    # the centred matrix computed once and reused for the z-scores.
    with np.errstate(over="ignore", invalid="ignore"):
        mean = np.add.reduce(A, axis=0) / A.shape[0]
        d = A - mean
        sq = np.multiply(d, d)
        std = np.sqrt(np.add.reduce(sq, axis=0) / A.shape[0])
    if not (np.all(np.isfinite(mean)) and np.all(np.isfinite(std))):
        mean, std = mean_std(A)  # finite even for |values| near 1e308
        d = None
    scale = np.where(std > 1e-12 * (1.0 + np.abs(mean)), std, 1.0)
    if d is None:
        return _standardize(A, mean, scale), mean, scale
    with np.errstate(over="ignore", invalid="ignore"):
        out = np.divide(d, scale, out=d)
    if not np.all(np.isfinite(out)):
        out = _standardize(A, mean, scale)
    return out, mean, scale


def _standardize(A: FloatArray, mean: FloatArray, scale: FloatArray) -> FloatArray:
    """(A - mean) / scale, without overflowing for values near the float limit."""
    with np.errstate(over="ignore", invalid="ignore"):
        out = (A - mean) / scale
    if not np.all(np.isfinite(out)):
        out = A / scale - mean / scale
    return out


def two_means(P: FloatArray, rng: np.random.Generator, restarts: int = 3,
              iters: int = 50) -> IntArray | None:
    """2-means (k-means++ seeding, Lloyd iterations) of rows of P; None if not separable.

    A small dedicated routine: scikit-learn's KMeans costs milliseconds of overhead per call,
    which would dominate a rebuild along a whole tree path.
    """
    n = P.shape[0]
    big = float(np.max(np.abs(P))) if P.size else 0.0
    if big > 1e100:
        # Squared distances would overflow (k-means++ probabilities NaN); scaling by a power
        # of two leaves the labels unchanged.
        P = P * np.ldexp(1.0, -int(np.frexp(big)[1]))
    best: IntArray | None = None
    best_inertia = np.inf
    total = P.sum(axis=0)
    sq_rows = np.einsum("ij,ij->i", P, P)
    sq_total = float(sq_rows.sum())
    for _ in range(max(1, restarts)):
        c0 = P[rng.integers(n)]
        d0 = np.maximum(sq_rows - 2.0 * (P @ c0) + c0 @ c0, 0.0)
        tot = d0.sum()
        if tot <= 0:
            return None  # all points identical
        c1 = P[rng.choice(n, p=d0 / tot)]
        labels = np.zeros(n, dtype=np.intp)
        s1 = np.zeros_like(total)
        m1 = 0
        for it in range(iters):
            # Nearest of two centres: sign of the projection on (c1 - c0) against the midpoint.
            new = (P @ (c1 - c0) > 0.5 * (c1 @ c1 - c0 @ c0)).astype(np.intp)
            if it > 0 and np.array_equal(new, labels):
                break
            labels = new
            m1 = int(labels.sum())
            if m1 == 0 or m1 == n:
                break
            # Cluster means by matrix-vector products (no (n, k) temporaries).
            s1 = labels.astype(float) @ P
            c1 = s1 / m1
            c0 = (total - s1) / (n - m1)
        if m1 == 0 or m1 == n:
            continue
        s1 = labels.astype(float) @ P
        s0 = total - s1
        # sum_i |p_i - c_(l_i)|^2 expanded, so the (n, k) differences are never formed.
        inertia = sq_total - 2.0 * float(s1 @ c1 + s0 @ c0) + m1 * float(c1 @ c1) + (n - m1) * float(c0 @ c0)
        if inertia < best_inertia:
            best, best_inertia = labels, inertia
    return best


def split_node(Z: FloatArray, utility: FloatArray, rng: np.random.Generator,
               config: SplitConfig) -> SplitResult | None:
    """Split one node's samples (latent Z (n, k), utility (n,), higher is better).

    Returns:
        The split, or None when the node must stay a leaf.
    """
    n, k = Z.shape
    if n < 4 or k == 0:  # k == 0: zero-width features, nothing to separate on
        return None
    if config.standardize:
        Zs, mean, scale = _zscore(Z)
        # [Zs / sqrt(k), w * zscore(u)] written into one array (no hstack copy of the latents)
        P = np.empty((n, k + 1 if config.use_value else k))
        np.divide(Zs, np.sqrt(k), out=P[:, :k])
        if config.use_value:
            us, _, _ = _zscore(utility[:, None])
            P[:, k] = config.value_weight * us[:, 0]
    else:
        mean, scale = np.zeros(k), np.ones(k)
        Zs = Z
        P = np.hstack([Z, utility[:, None]]) if config.use_value else Z
    clusters = two_means(P, rng, config.kmeans_restarts)
    if clusters is None or np.bincount(clusters, minlength=2).min() < 2:
        return None
    # SVM on s(x) -> cluster (line 8), on a stratified subset for large nodes.
    train = np.arange(n)
    if n > config.svm_max_samples:
        frac = config.svm_max_samples / n
        parts = []
        for lab in (0, 1):
            idx = np.flatnonzero(clusters == lab)
            take = max(2, int(round(frac * idx.size)))
            parts.append(rng.choice(idx, size=min(take, idx.size), replace=False))
        train = np.sort(np.concatenate(parts))
    c = config.svm_c
    svm: SvmBoundary | None = None
    labels: IntArray | None = None
    while c <= 1e10:
        svc = SVC(kernel="rbf", gamma=1.0 / k, C=c, max_iter=200_000)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", ConvergenceWarning)
                svc.fit(Zs[train], clusters[train])
        except (ValueError, np.linalg.LinAlgError):
            return None
        cand = SvmBoundary.from_svc(svc, 1.0 / k)
        pred = cand.predict(Zs)
        if np.bincount(pred, minlength=2).min() >= 2:
            svm, labels = cand, pred
            break
        c *= 10.0
    if svm is None or labels is None:
        return None
    # Good child: higher max utility (LaP3); ties broken by the mean, then label 0.
    stats = [(float(utility[labels == lab].max()), float(utility[labels == lab].mean()))
             for lab in (0, 1)]
    good = 0 if stats[0] >= stats[1] else 1
    return SplitResult(svm=svm, mean=mean, scale=scale, good_label=good, labels=labels)
