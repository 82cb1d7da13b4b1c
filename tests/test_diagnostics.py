"""Tests of the regret-analysis diagnostics (appendix B, F.1, F.2)."""

from __future__ import annotations

import numpy as np
import pytest

import lap3
from lap3.diagnostics import (
    DiagnosticsRecorder,
    c_k_estimate,
    lipschitz_estimate,
    region_diagnostics,
    sorted_gaps,
    z_k_estimate,
    z_k_over_time,
)


def _sphere(X: np.ndarray) -> np.ndarray:
    return np.sum(X**2, axis=1)


def _run(n_evals: int = 60, recorder: DiagnosticsRecorder | None = None,
         seed: int = 0) -> tuple[lap3.Optimizer, list[np.ndarray]]:
    opt = lap3.make_optimizer("lap3", lap3.Space.box(-5, 5, dim=3), seed=seed, n_init=10,
                              repartition_every=10, leaf_size=8)
    asked = []
    while opt.n_told < n_evals:
        X = opt.ask(5)
        asked.append(X.copy())
        opt.tell(X, _sphere(X))
        if recorder is not None:
            recorder.record(opt)
    return opt, asked


# -- Lipschitz -------------------------------------------------------------------------------
def test_lipschitz_abs_1d() -> None:
    x = np.linspace(-2, 2, 41)
    assert lipschitz_estimate(x, 3 * np.abs(x)) == pytest.approx(3.0)
    assert lipschitz_estimate(x[:, None], 3 * np.abs(x)) == pytest.approx(3.0)


def test_lipschitz_linear_attains_norm() -> None:
    rng = np.random.default_rng(0)
    a = np.array([1.0, -2.0, 0.5, 3.0])
    X = np.vstack([rng.normal(size=(30, 4)), [np.zeros(4), a / np.linalg.norm(a)]])
    L = lipschitz_estimate(X, X @ a)
    assert L == pytest.approx(np.linalg.norm(a), rel=1e-10)


def test_lipschitz_lower_bound_and_chunking(monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(1)
    X = rng.normal(size=(300, 5))
    f = np.linalg.norm(X, axis=1)  # 1-Lipschitz
    L = lipschitz_estimate(X, f)
    assert 0.5 < L <= 1.0 + 1e-12
    # brute force agrees; tiny chunks agree too
    D = np.linalg.norm(X[:, None] - X[None], axis=2)
    iu = np.triu_indices(300, 1)
    brute = float(np.max(np.abs(f[:, None] - f[None])[iu] / D[iu]))
    assert L == pytest.approx(brute, rel=1e-12)
    import lap3.partition.regret as regret

    monkeypatch.setattr(regret, "_CHUNK_ELEMENTS", 7)
    assert lipschitz_estimate(X, f) == pytest.approx(brute, rel=1e-12)


def test_lipschitz_ignores_coincident_and_degenerate() -> None:
    X = np.array([[0.0], [0.0], [1.0]])
    assert lipschitz_estimate(X, [0.0, 5.0, 2.0]) == pytest.approx(3.0)  # (0,1) coincident
    assert np.isnan(lipschitz_estimate(np.zeros((3, 2)), [1.0, 2.0, 3.0]))
    assert np.isnan(lipschitz_estimate(np.zeros((1, 2)), [1.0]))


def test_lipschitz_bad_input() -> None:
    with pytest.raises(ValueError, match="rows"):
        lipschitz_estimate(np.zeros((3, 2)), [1.0, 2.0])
    with pytest.raises(ValueError, match="finite"):
        lipschitz_estimate(np.zeros((2, 2)), [1.0, np.nan])
    with pytest.raises(ValueError, match="finite"):
        lipschitz_estimate(np.array([[0.0], [np.nan]]), [1.0, 2.0])
    with pytest.raises(ValueError, match="1-D"):
        lipschitz_estimate(np.zeros((2, 2)), np.zeros((2, 2)))
    with pytest.raises(ValueError, match="shape"):
        lipschitz_estimate(np.zeros((2, 2, 2)), [1.0, 2.0])


# -- c_k / z_k ------------------------------------------------------------------------------
def test_ck_zk_by_hand() -> None:
    f = [10.0, 11.0, 12.0, 13.0, 14.0]  # best 10; gaps 1, 2, 3, 4; m = 4
    np.testing.assert_allclose(sorted_gaps(f), [1, 2, 3, 4])
    # d = 1: y_(i) / (i/m) = 4 for all i
    assert c_k_estimate(f, 0.5, dim=1) == pytest.approx(4.0)
    assert z_k_estimate(f, 4.0, dim=1) == pytest.approx(0.0)
    assert z_k_estimate(f, 3.9, dim=1) == pytest.approx(1.0)  # y_(1)=1 > 3.9 * 0.25
    # d = 2: ratios 1/0.5, 2/sqrt(.5), 3/sqrt(.75), 4/1 = 2, 2.83, 3.46, 4
    assert c_k_estimate(f, 0.5, dim=2) == pytest.approx(2 / np.sqrt(0.5))
    assert c_k_estimate(f, 0.75, dim=2) == pytest.approx(2.0)
    assert c_k_estimate(f, 0.0, dim=2) == pytest.approx(4.0)
    # c = 3, d = 2: 1 <= 1.5, 2 <= 2.12, 3 > 2.60 -> i* = 2 -> z_k = 1 - 2/4
    assert z_k_estimate(f, 3.0, dim=2) == pytest.approx(0.5)
    # order and the sign convention: utilities (maximisation) give the same gaps
    assert c_k_estimate(f[::-1], 0.5, dim=2) == pytest.approx(2 / np.sqrt(0.5))


def test_ck_zk_consistency_and_monotone() -> None:
    rng = np.random.default_rng(3)
    f = rng.exponential(size=41)
    for d in (1, 3, 10):
        for z in (0.0, 0.25, 0.5, 0.9):
            c = c_k_estimate(f, z, dim=d)
            assert z_k_estimate(f, c, dim=d) <= z + 1e-12
        zs = [z_k_estimate(f, c, dim=d) for c in (0.1, 0.5, 1.0, 2.0, 10.0)]
        assert all(a >= b for a, b in zip(zs, zs[1:], strict=False))
        assert zs[-1] == 0.0 or c_k_estimate(f, 0.0, dim=d) > 10.0


def test_ck_zk_degenerate_and_bad_input() -> None:
    assert np.isnan(c_k_estimate([1.0], 0.5, dim=2))
    assert np.isnan(c_k_estimate([1.0, 2.0], 0.5, dim=2))  # m = 1 < 1/(1-z)
    assert c_k_estimate([1.0, 2.0], 0.0, dim=2) == pytest.approx(1.0)
    assert np.isnan(z_k_estimate([1.0], 1.0, dim=2))
    assert c_k_estimate([1.0, 1.0, 1.0], 0.5, dim=2) == 0.0
    with pytest.raises(ValueError, match="finite"):
        c_k_estimate([1.0, np.inf], 0.5, dim=1)
    with pytest.raises(ValueError, match="z_k"):
        c_k_estimate([1.0, 2.0], 1.0, dim=1)
    with pytest.raises(ValueError, match="dim"):
        c_k_estimate([1.0, 2.0], 0.5, dim=0)
    with pytest.raises(ValueError, match="c_k"):
        z_k_estimate([1.0, 2.0], 0.0, dim=1)
    with pytest.raises(ValueError, match="1-D"):
        z_k_estimate(np.zeros((2, 2)), 1.0, dim=1)


def test_zk_over_time_windows() -> None:
    v = np.concatenate([[0, 1, 2, 3, 4], [5, 5.1, 5.2, 5.3, 5.4], [9.0, 9.0]])
    t, z = z_k_over_time(v, [4.0, 0.4], dim=1, window=5)
    np.testing.assert_array_equal(t, [5, 10])  # trailing partial window dropped
    assert z.shape == (2, 2)
    np.testing.assert_allclose(z[0], [0.0, 1.0])
    np.testing.assert_allclose(z[1], [0.0, 0.0])  # gaps 0.1..0.4 <= 0.4 * i/4
    with pytest.raises(ValueError, match="window"):
        z_k_over_time(v, [1.0], dim=1, window=1)
    with pytest.raises(ValueError, match="c_values"):
        z_k_over_time(v, [], dim=1)


# -- LaP3 regions ------------------------------------------------------------------------------
def test_region_diagnostics_on_lap3_run() -> None:
    opt, _ = _run(60)
    leaves = region_diagnostics(opt, c_values=[1.0, 10.0])
    assert len(leaves) >= 2
    tree_n = opt.tree.root.indices.size
    assert sum(lf["n"] for lf in leaves) == tree_n
    rows = np.concatenate([lf["rows"] for lf in leaves])
    assert np.unique(rows).size == tree_n
    values = opt.store.clean_values()
    X = opt.store.X
    dim = opt.dim
    for lf in leaves:
        assert lf["n"] < 8  # leaf_size: every leaf of the full tree is below N_thres
        v = values[lf["rows"]]
        assert lf["best_value"] == pytest.approx(v.min())
        assert lf["mean_value"] == pytest.approx(v.mean())
        if lf["n"] >= 2:
            assert lf["L_k"] == pytest.approx(lipschitz_estimate(X[lf["rows"]], v))
            # sphere on [-5, 5]^3 is at most 2 * 5 * sqrt(3)-Lipschitz
            assert 0.0 <= lf["L_k"] <= 10 * np.sqrt(3) + 1e-9
            assert set(lf["z_k"]) == {1.0, 10.0}
            assert lf["z_k"][10.0] <= lf["z_k"][1.0]
        if lf["n"] >= 3:
            assert lf["c_k"] == pytest.approx(c_k_estimate(v, 0.5, dim=dim))
    # the global best sample lies in some leaf
    assert min(lf["best_value"] for lf in leaves) == pytest.approx(values[opt.partition.rows].min())


def test_region_diagnostics_requires_tree() -> None:
    opt = lap3.make_optimizer("lap3", lap3.Space.box(-5, 5, dim=3), seed=0, n_init=10)
    with pytest.raises(ValueError, match="tree"):
        region_diagnostics(opt)


def test_recorder_does_not_change_the_run() -> None:
    rec = DiagnosticsRecorder(c_values=[1.0, 5.0])
    _, asked_rec = _run(40, rec)
    _, asked = _run(40)
    for a, b in zip(asked_rec, asked, strict=True):
        np.testing.assert_array_equal(a, b)
    assert [s["n_told"] for s in rec.snapshots] == list(range(5, 45, 5))
    assert rec.snapshots[0]["leaves"] == []  # before the first rebuild
    assert rec.snapshots[-1]["leaves"]
    h = rec.history()
    assert h["z_mean"].shape == (8, 2)
    assert np.all(np.isnan(h["z_mean"][0]))
    assert np.all((h["z_mean"][-1] >= 0) & (h["z_mean"][-1] <= 1))


def test_recorder_as_minimize_callback() -> None:
    rec = DiagnosticsRecorder(c_values=[1.0])
    kw = dict(bounds=(-5, 5), dim=3, budget=60, seed=1, vectorized=True, batch_size=5,
              n_init=10, repartition_every=10, leaf_size=8)
    with_rec = lap3.minimize(lambda X: (X**2).sum(1), callback=rec, **kw)
    plain = lap3.minimize(lambda X: (X**2).sum(1), **kw)
    assert with_rec.nfev == 60 and np.array_equal(with_rec.history.X, plain.history.X)
    assert [s["n_told"] for s in rec.snapshots] == list(range(5, 65, 5))
    assert rec.snapshots[-1]["leaves"] and rec.history()["z_mean"].shape == (12, 1)


def test_recorder_plot_png(tmp_path: object) -> None:
    pytest.importorskip("matplotlib")
    from pathlib import Path

    rec = DiagnosticsRecorder()  # automatic c_values
    _run(50, rec)
    out = rec.plot(Path(str(tmp_path)) / "fig9.png")
    data = out.read_bytes()
    assert len(data) > 1000
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(ValueError, match="recorded"):
        DiagnosticsRecorder().plot(Path(str(tmp_path)) / "empty.png")


def test_optimizer_exposes_diagnostics():
    import lap3

    opt = lap3.make_optimizer("lap3", lap3.Space.box(-5, 5, dim=3), seed=0, n_init=10,
                              repartition_every=10, leaf_size=8)
    for _ in range(12):
        X = opt.ask(5)
        opt.tell(X, (X**2).sum(axis=1))
    opt.ask(1)
    leaves = opt.diagnostics()
    assert leaves and all({"path", "L_k", "c_k"} <= set(d) for d in leaves)
    assert sum(d["n"] for d in leaves) == len(opt.partition.rows)
