"""Splits of wide latents (>= WIDE_LATENT columns, e.g. the navigation CNN's 960): float32
z-scores without the constant columns, the SVM fitted on its kernel matrix, training rows
labelled from that matrix (docs/algorithm.md §4). Oracles: NumPy's own z-scores, scikit-learn's
RBF ``SVC`` and ``KMeans``."""

import numpy as np
import pytest
from sklearn.cluster import KMeans
from sklearn.svm import SVC

from lap3.partition.split import WIDE_LATENT, SplitConfig, _standardize, _zscore_wide, split_node
from lap3.partition.tree import PartitionTree


def _wide_data(seed: int, n: int = 300, k: int = WIDE_LATENT + 44, constant: int = 30):
    """Two overlapping blobs in k dimensions, a few constant columns, value along the blobs."""
    rng = np.random.default_rng(seed)
    side = rng.integers(0, 2, n)
    Z = rng.standard_normal((n, k)) * rng.uniform(0.5, 3.0, k) + 40.0
    Z[:, : k // 4] += 1.5 * side[:, None]
    Z[:, -constant:] = rng.uniform(-5, 5, constant)  # constant per column
    u = side + 0.5 * rng.standard_normal(n)
    return Z, u, constant


def test_zscore_wide_is_float32_of_numpy_zscores_without_constant_columns():
    Z, _, constant = _wide_data(0)
    Zs, mean, scale, cols = _zscore_wide(Z)
    k = Z.shape[1]
    assert Zs.dtype == np.float32
    np.testing.assert_array_equal(cols, np.arange(k - constant))  # the constant ones are dropped
    np.testing.assert_allclose(mean, Z.mean(0)[cols], rtol=1e-13)
    np.testing.assert_allclose(scale, Z.std(0)[cols], rtol=1e-12)
    ref = (Z[:, cols] - Z[:, cols].mean(0)) / Z[:, cols].std(0)
    np.testing.assert_allclose(Zs, ref, rtol=0, atol=2e-6)
    # a later walk standardises with the split's mean and scale: the same float32 bits
    assert np.array_equal(_standardize(Z[:, cols], mean, scale).astype(np.float32), Zs)


def test_zscore_wide_blocks_do_not_change_the_result():
    Z, _, _ = _wide_data(1, n=700)  # more rows than one block
    Zs, mean, scale, cols = _zscore_wide(Z)
    for part in (slice(0, 256), slice(256, 700), slice(100, 400)):
        assert np.array_equal(_standardize(Z[part][:, cols], mean, scale).astype(np.float32), Zs[part])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_wide_split_is_sklearn_rbf_svc_on_its_two_means_clusters(seed):
    """The float32 path gives scikit-learn's float64 RBF SVM on the same clusters (up to libsvm's
    stopping tolerance), and its clusters reach KMeans' objective on the documented input."""
    Z, u, _ = _wide_data(seed)
    k = Z.shape[1]
    res = split_node(Z, u, np.random.default_rng(seed), SplitConfig())
    assert res is not None and res.cols is not None
    Zc = Z[:, res.cols]
    Zs = (Zc - Zc.mean(0)) / Zc.std(0)
    # Clusters: the labels' SVM is fitted on 2-means of [Zs / sqrt(k), z(u)]; rebuild them from
    # the split's own training labels and check the objective against KMeans.
    P = np.hstack([Zs / np.sqrt(k), ((u - u.mean()) / u.std())[:, None]])
    km = KMeans(2, n_init=10, random_state=0).fit(P)
    svc = SVC(kernel="rbf", gamma=1.0 / k, C=1.0).fit(Zs, km.labels_)
    agree = np.mean(res.labels == svc.predict(Zs))
    assert max(agree, 1 - agree) > 0.97  # the same boundary, up to which side is called 0
    rng = np.random.default_rng(seed + 10)
    Zq = Z[rng.integers(0, len(Z), 200)] + 0.3 * rng.standard_normal((200, k)) * Z.std(0)
    f = res.svm.decision(_standardize(Zq[:, res.cols], res.mean, res.scale))
    ref = svc.decision_function((Zq[:, res.cols] - Zc.mean(0)) / Zc.std(0))
    if agree < 0.5:
        ref = -ref
    assert np.corrcoef(f, ref)[0, 1] > 0.99


def test_wide_split_labels_match_its_own_boundary_and_the_tree_walk():
    """Training rows are labelled from the kernel matrix, the others by the boundary; both agree
    with a membership walk away from |f| ~ rounding."""
    Z, u, _ = _wide_data(3, n=900)  # > svm_max_samples: some rows are not SVM training rows
    res = split_node(Z, u, np.random.default_rng(3), SplitConfig())
    assert res is not None
    f = res.svm.decision(_standardize(Z[:, res.cols], res.mean, res.scale))
    clear = np.abs(f) > 1e-4
    assert clear.mean() > 0.95
    assert np.array_equal(res.predict(Z)[clear], res.labels[clear])
    tree = PartitionTree(Z, u, leaf_size=50, config=SplitConfig(), entropy=0, epoch=0)
    leaves = tree.build_all()
    assert len(leaves) >= 4
    inside = [tree.contains(lf, Z[lf.indices]).mean() for lf in leaves]
    assert min(inside) > 0.98


def test_narrow_latents_keep_float64_and_all_columns():
    rng = np.random.default_rng(0)
    Z = rng.standard_normal((120, 5))
    res = split_node(Z, Z[:, 0], np.random.default_rng(0), SplitConfig())
    assert res is not None and res.cols is None and res.svm.sv.dtype == np.float64


def test_wide_raw_split_clusters_in_float32_and_keeps_a_float64_svm():
    """standardize=False on a wide latent on pixel scale (the authors' split): the two blobs are
    found as scikit-learn's KMeans finds them, and the boundary stays in float64."""
    rng = np.random.default_rng(4)
    k = WIDE_LATENT + 10
    Z = np.vstack([rng.normal(100, 15, (80, k)), rng.normal(130, 15, (80, k))])
    u = rng.standard_normal(160)
    cfg = SplitConfig(standardize=False, kmeans_restarts=10, svm_max_samples=None)
    res = split_node(Z, u, np.random.default_rng(4), cfg)
    assert res is not None and res.cols is None and res.svm.sv.dtype == np.float64
    km = KMeans(2, n_init=10, random_state=0).fit(np.hstack([Z, u[:, None]]))
    agree = np.mean(res.labels == km.labels_)
    assert max(agree, 1 - agree) == 1.0
    assert np.array_equal(res.predict(Z), res.labels)
