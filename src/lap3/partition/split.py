"""One split of Algorithm 2 (appendix A, lines 6-9): 2-means, then an SVM boundary.

Line 7: the node's samples are clustered by 2-means on [s(x), value]. The authors clustered the
raw vectors, so with a high-dimensional latent the value column hardly mattered (docs/algorithm.md §4). Here
each latent column is z-scored within the node and the latent block is scaled by 1/sqrt(k), so it
carries unit total variance; the z-scored value column gets weight ``value_weight`` (default 1).
The value thus counts as much as the whole latent, whatever k is.

Lines 8-9: an RBF SVM (gamma = 1/k, C = 1, fitted on the kernel matrix; retried with
C = 10 ... 1e10 when it predicts one class, as the authors did) learns s(x) -> cluster label,
and its *predictions* define the children, so that a later membership walk agrees with the
assignment (up to rounding where the decision value is 0). The child with the higher max
utility is "good". Any degenerate case (a cluster or predicted side with < 2 samples,
constant data, an SVM failure) returns ``None``: the node stays a leaf. Nothing here raises on
ties or duplicates.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
import sklearn
from numpy.typing import NDArray
from sklearn.exceptions import ConvergenceWarning
from sklearn.svm import SVC

from lap3._numerics import mean_std
from lap3.space import FloatArray

IntArray = NDArray[np.intp]
Floats = NDArray[np.floating[Any]]  # float64, or float32 for wide latents

WIDE_LATENT = 256
"""Latents with at least this many columns are standardised and split in float32 (raw
clustering: 2-means in float32, the SVM in float64)."""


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
            O(n) instead of O(n^2) at large budgets. None: every sample (the authors).
        kmeans_restarts: Restarts of 2-means (best inertia kept).
    """

    use_value: bool = True
    standardize: bool = True
    value_weight: float = 1.0
    svm_c: float = 1.0
    svm_max_samples: int | None = 500
    kmeans_restarts: int = 2


@dataclass
class SvmBoundary:
    """The decision function of a fitted binary RBF SVM, evaluated with NumPy.

    f(z) = sum_i a_i exp(-gamma |z - sv_i|^2) + b; label = classes[1] if f(z) > 0 else
    classes[0] (scikit-learn's convention). One matrix product per batch instead of
    scikit-learn's per-call validation: membership walks call it thousands of times. The split
    labels of the SVM's training rows come from its kernel matrix instead, so a walk can
    disagree with them only where |f| is at rounding level (1e-6 in float32, 1e-15 in float64).
    """

    sv: FloatArray
    sv_sq: FloatArray
    coef: FloatArray
    intercept: float
    gamma: float
    classes: IntArray

    @classmethod
    def from_svc(cls, svc: SVC, gamma: float, X: FloatArray | None = None) -> SvmBoundary:
        """Extract the boundary of a fitted two-class ``SVC``: an RBF one, or one fitted on the
        precomputed RBF kernel of the training rows ``X`` (its support vectors are rows of X)."""
        sv = np.asarray(svc.support_vectors_, float) if X is None else X[svc.support_]
        return cls(sv=sv, sv_sq=np.einsum("ij,ij->i", sv, sv), coef=np.asarray(svc.dual_coef_[0], float),
                   intercept=float(svc.intercept_[0]), gamma=gamma,
                   classes=np.asarray(svc.classes_, dtype=np.intp))

    def decision(self, Zs: Floats) -> FloatArray:
        """Decision values of standardised latents (in the support vectors' precision)."""
        Zs = np.asarray(Zs, self.sv.dtype)
        d2 = np.einsum("ij,ij->i", Zs, Zs)[:, None] - 2.0 * Zs @ self.sv.T + self.sv_sq[None, :]
        k = np.exp(-self.gamma * np.maximum(d2, 0.0))
        return k.astype(float, copy=False) @ self.coef + self.intercept

    def predict(self, Zs: Floats) -> IntArray:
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
    cols: IntArray | None = None  # the latent columns the split uses (None: all)

    def predict(self, Z: FloatArray) -> IntArray:
        """SVM labels of latent vectors Z (n, k)."""
        Zc = Z if self.cols is None else np.take(Z, self.cols, axis=1)
        return self.svm.predict(_standardize(Zc, self.mean, self.scale))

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
    # Finite mean and std bound every |d| by sqrt(n) * std, so d / scale is finite: no check.
    return np.divide(d, scale, out=d), mean, scale


_BLOCK = 256  # rows per block of the wide z-scoring (temporaries stay in cache)


def _zscore_wide(A: FloatArray) -> tuple[NDArray[np.float32], FloatArray, FloatArray, IntArray]:
    """float32 z-scores of the non-constant columns of a wide A (n, k), with their float64 mean
    and scale and their indices: constant columns are 0 after z-scoring and add nothing to a
    distance. Each z-score is ``_standardize(A[:, cols], mean, scale)`` rounded to float32,
    bit for bit, so a later membership walk agrees with the split's labels."""
    n, k = A.shape
    with np.errstate(over="ignore", invalid="ignore"):
        mean = np.add.reduce(A, axis=0) / n
        var = np.zeros(k)
        for s in range(0, n, _BLOCK):
            d = A[s : s + _BLOCK] - mean
            var += np.einsum("ij,ij->j", d, d)
        std = np.sqrt(var / n)
    finite = bool(np.all(np.isfinite(mean)) and np.all(np.isfinite(std)))
    if not finite:
        mean, std = mean_std(A)  # finite even for |values| near 1e308
    cols = np.flatnonzero(std > 1e-12 * (1.0 + np.abs(mean)))
    mean, scale = mean[cols], std[cols]
    if not finite:
        return _standardize(np.take(A, cols, axis=1), mean, scale).astype(np.float32), mean, scale, cols
    out = np.empty((n, cols.size), np.float32)
    every = cols.size == k
    for s in range(0, n, _BLOCK):
        blk = A[s : s + _BLOCK] if every else np.take(A[s : s + _BLOCK], cols, axis=1)
        np.divide(blk - mean, scale, out=out[s : s + _BLOCK], casting="same_kind")
    return out, mean, scale, cols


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
    big = max(float(P.max()), -float(P.min())) if P.size else 0.0
    if big > 1e100:
        # Squared distances would overflow (k-means++ probabilities NaN); scaling by a power
        # of two leaves the labels unchanged.
        P = P * np.ldexp(1.0, -int(np.frexp(big)[1]))
    dt = P.dtype  # float32 P (wide latents): products in float32, centres and sums in float64

    def mv(v: FloatArray) -> FloatArray:
        return P @ np.asarray(v, dt)

    best: IntArray | None = None
    best_inertia = np.inf
    total = P.sum(axis=0) if dt == np.float64 else (np.ones(n, dt) @ P).astype(float)
    sq_rows = np.einsum("ij,ij->i", P, P).astype(float, copy=False)
    sq_total = float(sq_rows.sum())
    for _ in range(max(1, restarts)):
        c0 = P[rng.integers(n)].astype(float, copy=False)
        d0 = np.maximum(sq_rows - 2.0 * mv(c0) + c0 @ c0, 0.0)
        tot = d0.sum()
        if tot <= 0:
            return None  # all points identical
        c1 = P[rng.choice(n, p=d0 / tot)].astype(float, copy=False)
        labels = np.zeros(n, dtype=np.intp)
        s1 = np.zeros_like(total)  # after each update: the sum of the rows labelled 1
        m1 = 0
        for it in range(iters):
            # Nearest of two centres: sign of the projection on (c1 - c0) against the midpoint.
            new = (mv(c1 - c0) > 0.5 * (c1 @ c1 - c0 @ c0)).astype(np.intp)
            if it > 0 and np.array_equal(new, labels):
                break
            labels = new
            m1 = int(labels.sum())
            if m1 == 0 or m1 == n:
                break
            # Cluster means by matrix-vector products (no (n, k) temporaries).
            s1 = (labels.astype(dt) @ P).astype(float, copy=False)
            c1 = s1 / m1
            c0 = (total - s1) / (n - m1)
        if m1 == 0 or m1 == n:
            continue
        s0 = total - s1  # s1 is labels @ P of the final labels (set with them in the loop)
        # sum_i |p_i - c_(l_i)|^2 expanded, so the (n, k) differences are never formed.
        inertia = sq_total - 2.0 * float(s1 @ c1 + s0 @ c0) + m1 * float(c1 @ c1) + (n - m1) * float(c0 @ c0)
        if inertia < best_inertia:
            best, best_inertia = labels, inertia
    return best


def _merge_duplicates(X: Any, y: IntArray) -> tuple[Any, IntArray, FloatArray | None,
                                                   IntArray | None]:
    """The SVM's training rows with identical (row, label) pairs merged into one of weight m
    (its C scaled by m): the same dual problem, since duplicates enter it only through the sum
    of their multipliers. Discrete latents (MiniGrid's progress) repeat most rows, and libsvm
    on the repeated rows took 0.4 s per fit. Returns (rows, labels, weights, inverse), with
    None weights and inverse when every pair is unique (the rows unchanged)."""
    # Equal rows project equally, so distinct projections rule duplicates out cheaply (np.unique
    # over rows costs 20 ms on 500 x 960 latents, where duplicates are rare).
    proj = X @ np.random.default_rng(0).standard_normal(X.shape[1]).astype(X.dtype)
    if np.unique(proj).size == X.shape[0]:
        return X, y, None, None
    key = np.concatenate([X, y[:, None].astype(X.dtype)], axis=1)
    uniq, first, inv, counts = np.unique(key, axis=0, return_index=True, return_inverse=True,
                                         return_counts=True)
    if uniq.shape[0] == X.shape[0]:
        return X, y, None, None
    order = np.argsort(first, kind="stable")  # the merged rows in their first occurrence's order
    rank = np.empty_like(order)
    rank[order] = np.arange(order.size)
    return (X[first[order]], y[first[order]], counts[order].astype(float),
            rank[np.asarray(inv).reshape(-1)])


def split_node(Z: FloatArray, utility: FloatArray, rng: np.random.Generator,
               config: SplitConfig) -> SplitResult | None:
    """Split one node's samples (latent Z (n, k), utility (n,), higher is better).

    Returns:
        The split, or None when the node must stay a leaf.
    """
    n, k = Z.shape
    if n < 4 or k == 0:  # k == 0: zero-width features, nothing to separate on
        return None
    cols: IntArray | None = None
    Zs: Floats
    if config.standardize:
        if k >= WIDE_LATENT:
            # Wide latents (the CNN's 960 columns) are split in float32 without their constant
            # columns: z-scores are O(1), so 7 digits are ample, and memory traffic dominates.
            Zs, mean, scale, cols = _zscore_wide(Z)
        else:
            Zs, mean, scale = _zscore(Z)
        kk = Zs.shape[1]
        # [Zs / sqrt(k), w * zscore(u)] written into one array (no hstack copy of the latents)
        P = np.empty((n, kk + 1 if config.use_value else kk), Zs.dtype)
        np.divide(Zs, float(np.sqrt(k)), out=P[:, :kk])
        if config.use_value:
            us, _, _ = _zscore(utility[:, None])
            P[:, kk] = config.value_weight * us[:, 0]
    else:
        mean, scale = np.zeros(k), np.ones(k)
        Zs = Z
        # Raw clustering (the authors'): wide latents are clustered in float32 (the SVM stays in
        # float64 on the raw values); 2-means is memory-bound and restarted 10 times there.
        dt = np.float32 if k >= WIDE_LATENT else np.float64
        P = np.empty((n, k + 1 if config.use_value else k), dt)
        P[:, :k] = Z
        if config.use_value:
            P[:, k] = utility
    clusters = two_means(P, rng, config.kmeans_restarts)
    if clusters is None or np.bincount(clusters, minlength=2).min() < 2:
        return None
    # SVM on s(x) -> cluster (line 8), on a stratified subset for large nodes.
    train = np.arange(n)
    if config.svm_max_samples is not None and n > config.svm_max_samples:
        frac = config.svm_max_samples / n
        parts = []
        for lab in (0, 1):
            idx = np.flatnonzero(clusters == lab)
            take = max(2, int(round(frac * idx.size)))
            parts.append(rng.choice(idx, size=min(take, idx.size), replace=False))
        train = np.sort(np.concatenate(parts))
    # The RBF kernel of the training rows by one matrix product: libsvm's own kernel loop costs
    # ~0.1 s per fit on 500 x 960 latents, most of a split. Same SVM up to rounding.
    Xt, yt, weight, inv = _merge_duplicates(Zs[train], clusters[train])
    gamma = 1.0 / k
    sq = np.einsum("ij,ij->i", Xt, Xt)
    K = np.exp(-gamma * np.maximum(sq[:, None] - 2.0 * (Xt @ Xt.T) + sq[None, :], 0.0)).astype(float)
    rest = np.setdiff1d(np.arange(n), train, assume_unique=True)
    c = config.svm_c
    svm: SvmBoundary | None = None
    labels: IntArray | None = None
    while c <= 1e10:
        # No shrinking: the same problem and tolerance, and faster when most samples end up
        # as bounded support vectors (overlapping clusters).
        svc = SVC(kernel="precomputed", C=c, max_iter=200_000, shrinking=False)
        try:  # finite float64 inputs and valid parameters: skip scikit-learn's checks
            with warnings.catch_warnings(), sklearn.config_context(assume_finite=True,
                                                                   skip_parameter_validation=True):
                warnings.simplefilter("ignore", ConvergenceWarning)
                svc.fit(K, yt, sample_weight=weight)
        except (ValueError, np.linalg.LinAlgError):
            return None
        cand = SvmBoundary.from_svc(svc, gamma, Xt)
        # Decision values: of the training rows from the kernel matrix the SVM was fitted on
        # (no second kernel evaluation), of the others by the boundary.
        f = np.empty(n)
        f_t = K[:, svc.support_] @ cand.coef + cand.intercept
        f[train] = f_t if inv is None else f_t[inv]
        if rest.size:
            f[rest] = cand.decision(Zs[rest])
        pred = np.where(f > 0, cand.classes[1], cand.classes[0]).astype(np.intp)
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
    return SplitResult(svm=svm, mean=mean, scale=scale, good_label=good, labels=labels, cols=cols)
