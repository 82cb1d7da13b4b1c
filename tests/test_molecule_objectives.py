"""lap3.molecules.objectives against independent oracles.

* QED: ``rdkit.Chem.QED.qed`` called here, and paroxetine's published QED (Bickerton et al.,
  Nature Chem. 4, 90, 2012: 0.935; RDKit's own regression test gives 0.934).
* Penalised logP: Crippen logP (RDKit's pure-Python ``Crippen._pyMolLogP``) minus the SA score of
  RDKit's Contrib ``sascorer`` (imported here from its file) minus a ring penalty worked out by hand
  per molecule; SA scores against the reference values shipped with it
  (``Contrib/SA_Score/data/zim.100.txt``).
* GuacaMol MPOs: GuacaMol's own scoring functions (``pip install --no-deps guacamol==0.5.5``),
  imported with two shims for imports the MPOs never use (``scipy.histogram``, removed from SciPy,
  and the ``fcd`` package of the distribution benchmarks); plus hand-worked building blocks.
"""

from __future__ import annotations

import importlib.util
import math
import sys
import types
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rdkit import Chem, RDConfig, rdBase
from rdkit.Chem import QED, Crippen

from lap3.molecules import objectives as obj

ASPIRIN = "CC(=O)Oc1ccccc1C(=O)O"
CAFFEINE = "Cn1cnc2c1c(=O)n(C)c(=O)n2C"
BENZENE = "c1ccccc1"
PAROXETINE = "c1cc2OCOc2cc1OCC1CNCCC1c1ccc(F)cc1"
CELECOXIB = "CC1=CC=C(C=C1)C1=CC(=NN1C1=CC=C(C=C1)S(N)(=O)=O)C(F)(F)F"
MPOS = [name for name in obj.OBJECTIVES if name.endswith("_mpo")]
INVALID: list[str | None] = ["C1CC", "xyz", "", None, "[H][H]"]

# ring penalty max(0, largest ring - 6), worked out by hand from each structure
HAND_RING_PENALTY = {
    ASPIRIN: 0.0,  # one benzene ring
    CAFFEINE: 0.0,  # fused 6 + 5 rings
    BENZENE: 0.0,
    "C1CCCCC1": 0.0,  # cyclohexane
    "C1CCCCCC1": 1.0,  # cycloheptane
    "c1ccc2cccc2cc1": 1.0,  # azulene: fused 5 + 7 rings
    "C1CCCCCCC1": 2.0,  # cyclooctane
    "O=C1CCCCCCCCCCC1": 6.0,  # cyclododecanone
}


def crippen_logp(mol: Chem.Mol) -> float:
    """Wildman-Crippen logP by RDKit's pure-Python implementation (lap3 uses the C++ one)."""
    return float(Crippen._pyMolLogP(mol))


@pytest.fixture(autouse=True)
def _fresh_cache() -> Iterator[None]:
    obj.clear_cache()
    yield
    obj.clear_cache()


def _load_sascorer() -> Any:
    """RDKit's Contrib sascorer, imported here from its file (independently of lap3)."""
    path = Path(RDConfig.RDContribDir) / "SA_Score" / "sascorer.py"
    spec = importlib.util.spec_from_file_location("test_sascorer", path)
    assert spec is not None and spec.loader is not None, f"no sascorer at {path}"
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


# ------------------------------------------------------------------------------ the API --
def test_names_and_worst_scores() -> None:
    assert obj.OBJECTIVES == ("qed", "plogp", "osimertinib_mpo", "fexofenadine_mpo", "ranolazine_mpo",
                              "perindopril_mpo", "amlodipine_mpo", "sitagliptin_mpo", "zaleplon_mpo")
    assert set(obj.WORST) == set(obj.OBJECTIVES)
    assert all(math.isfinite(v) for v in obj.WORST.values())
    assert obj.WORST["plogp"] == -100.0
    assert all(obj.WORST[name] == 0.0 for name in obj.OBJECTIVES if name != "plogp")


def test_output_shape_dtype_and_errors() -> None:
    out = obj.score([ASPIRIN, BENZENE, None], "qed")
    assert out.dtype == np.float64 and out.shape == (3,)
    assert obj.score([], "plogp").shape == (0,)
    with pytest.raises(ValueError, match=r"objective.*qed, plogp, osimertinib_mpo.*zaleplon_mpo.*'drd2'"):
        obj.score([ASPIRIN], "drd2")
    with pytest.raises(ValueError, match="objective"):
        obj.score([], "QED")
    with pytest.raises(TypeError):
        obj.score(ASPIRIN, "qed")


def test_canonical() -> None:
    assert obj.canonical("OCC") == obj.canonical("C(O)C") == "CCO"
    assert obj.canonical("c1ccccc1") == obj.canonical("C1=CC=CC=C1") == "c1ccccc1"
    for bad in INVALID[:4]:
        assert obj.canonical(bad) is None


def test_invalid_molecules_score_worst_silently(capfd: pytest.CaptureFixture[str]) -> None:
    rdBase.EnableLog("rdApp.error")  # undo any earlier global muting (GuacaMol's import mutes RDKit)
    rdBase.EnableLog("rdApp.warning")
    assert Chem.MolFromSmiles("C1CC") is None
    assert "C1CC" in capfd.readouterr().err, "control: RDKit should report the unclosed ring"
    for name in obj.OBJECTIVES:
        out = obj.score(INVALID, name)
        assert np.array_equal(out, np.full(len(INVALID), obj.WORST[name])), name
    assert obj.canonical("xyz") is None
    captured = capfd.readouterr()
    assert captured.err == "" and captured.out == ""


# ------------------------------------------------------------------------------------ QED --
@pytest.mark.parametrize("smiles", [ASPIRIN, CAFFEINE, BENZENE, PAROXETINE, CELECOXIB])
def test_qed_equals_rdkit(smiles: str) -> None:
    assert obj.score([smiles], "qed")[0] == QED.qed(Chem.MolFromSmiles(smiles))


def test_qed_of_paroxetine_matches_the_literature() -> None:
    # Bickerton et al. 2012 report QED(paroxetine) = 0.935; RDKit's implementation gives 0.934
    assert obj.score([PAROXETINE], "qed")[0] == pytest.approx(0.935, abs=0.002)


# ---------------------------------------------------------------------------------- plogP --
@pytest.mark.parametrize("smiles", list(HAND_RING_PENALTY))
def test_plogp_equals_logp_minus_sa_minus_ring_penalty(smiles: str) -> None:
    mol = Chem.MolFromSmiles(smiles)
    expected = crippen_logp(mol) - _load_sascorer().calculateScore(mol) - HAND_RING_PENALTY[smiles]
    assert obj.score([smiles], "plogp")[0] == pytest.approx(expected, abs=1e-12)
    assert obj.ring_penalty(mol) == HAND_RING_PENALTY[smiles]


def test_ring_penalty_of_a_seven_ring_is_exactly_one_more() -> None:
    # the penalty term logP - SA - plogP: 0 for the 6-ring, exactly 1 more for the 7-ring, 2 for the 8-ring
    sa = _load_sascorer()

    def penalty(smiles: str) -> float:
        mol = Chem.MolFromSmiles(smiles)
        return float(crippen_logp(mol) - sa.calculateScore(mol) - obj.score([smiles], "plogp")[0])

    six, seven, eight = penalty("C1CCCCC1"), penalty("C1CCCCCC1"), penalty("C1CCCCCCC1")
    assert six == pytest.approx(0.0, abs=1e-12)
    assert seven - six == pytest.approx(1.0, abs=1e-12)
    assert eight - six == pytest.approx(2.0, abs=1e-12)


def test_sa_score_and_plogp_against_reference_values() -> None:
    # SA scores shipped with RDKit's Contrib SA_Score (data/zim.100.txt), to its 3 decimals
    reference = {"CC(C(=O)[O-])c1ccc(-c2ccccc2)cc1": 2.462,
                 "Cc1c(C(=O)NCCO)[n+](=O)c2ccccc2n1[O-]": 3.166,
                 "OC(c1ccncc1)c1ccc(OCC[NH+]2CCCC2)cc1": 3.822}
    for smiles, sa in reference.items():
        mol = Chem.MolFromSmiles(smiles)
        assert obj.sascorer().calculateScore(mol) == pytest.approx(sa, abs=6e-4)
        assert obj.score([smiles], "plogp")[0] == pytest.approx(crippen_logp(mol) - sa, abs=6e-4)


def test_plogp_is_floored() -> None:
    macrocycle = "C1" + "C(O)" * 200 + "C1"  # a 202-membered polyol ring: penalty 196, logP < 0
    mol = Chem.MolFromSmiles(macrocycle)
    raw = crippen_logp(mol) - _load_sascorer().calculateScore(mol) - 196.0
    assert raw < obj.PLOGP_FLOOR
    assert obj.score([macrocycle], "plogp")[0] == obj.PLOGP_FLOOR


# ---------------------------------------------------------------------------- GuacaMol MPOs --
def _restore_rdkit_logs(status: str) -> None:
    for line in status.splitlines():
        name, _, state = line.partition(":")
        (rdBase.EnableLog if state.strip() == "enabled" else rdBase.DisableLog)(name.strip())


@pytest.fixture(scope="module")
def guacamol_mpos() -> dict[str, Any]:
    """GuacaMol's own benchmark of each MPO, from ``guacamol.standard_benchmarks``."""
    import scipy

    added_histogram = not hasattr(scipy, "histogram")  # imported (unused by MPOs) by guacamol.utils
    stub_fcd = "fcd" not in sys.modules and importlib.util.find_spec("fcd") is None
    status = rdBase.LogStatus()
    if added_histogram:
        scipy.histogram = np.histogram
    if stub_fcd:  # the Frechet ChemNet distance package, needed only by distribution benchmarks
        sys.modules["fcd"] = types.ModuleType("fcd")
    try:
        from guacamol import standard_benchmarks as sb
        from guacamol.benchmark_suites import goal_directed_suite_v2
    except ImportError as exc:
        pytest.fail(f"GuacaMol is the oracle of these tests: pip install --no-deps guacamol==0.5.5 ({exc})")
    finally:
        if added_histogram:
            del scipy.histogram
        if stub_fcd:
            sys.modules.pop("fcd", None)
        _restore_rdkit_logs(status)  # guacamol.utils.chemistry mutes RDKit globally on import
    benchmarks = {
        "osimertinib_mpo": (sb.hard_osimertinib(), "Osimertinib MPO"),
        "fexofenadine_mpo": (sb.hard_fexofenadine(), "Fexofenadine MPO"),
        "ranolazine_mpo": (sb.ranolazine_mpo(), "Ranolazine MPO"),
        "perindopril_mpo": (sb.perindopril_rings(), "Perindopril MPO"),
        "amlodipine_mpo": (sb.amlodipine_rings(), "Amlodipine MPO"),
        "sitagliptin_mpo": (sb.sitagliptin_replacement(), "Sitagliptin MPO"),
        "zaleplon_mpo": (sb.zaleplon_with_other_formula(), "Zaleplon MPO"),
    }
    with rdBase.BlockLogs():
        v2_names = {b.name for b in goal_directed_suite_v2()}
    for benchmark, title in benchmarks.values():
        assert benchmark.name == title and title in v2_names  # the v2 suite's versions
    return {name: benchmark for name, (benchmark, _) in benchmarks.items()}


ORACLE_MOLECULES = [
    *obj.MPO_TARGETS.values(), "CCO", BENZENE, ASPIRIN, CAFFEINE, CELECOXIB, PAROXETINE,
    "C[C@H](N)C(=O)O", "[Na+].[Cl-]", "C", "FC(F)(F)c1ccccc1",
    "CCN(C(C)=O)c1cccc(-c2ccnc3c(C#N)cnn23)c1F",  # a fluorinated zaleplon analogue
]


@pytest.mark.parametrize("name", MPOS)
def test_mpo_equals_guacamol(name: str, guacamol_mpos: dict[str, Any]) -> None:
    with rdBase.BlockLogs():  # GuacaMol's deprecated RDKit fingerprint calls log warnings
        expected = np.array([guacamol_mpos[name].objective.score(s) for s in ORACLE_MOLECULES])
    assert np.all(expected >= 0.0)  # all valid: GuacaMol's corrupt score is -1
    np.testing.assert_allclose(obj.score(ORACLE_MOLECULES, name), expected, rtol=0.0, atol=1e-9)


@pytest.mark.parametrize("name", MPOS)
def test_mpo_prefers_its_target_drug_to_ethanol(name: str) -> None:
    target, ethanol = obj.score([obj.MPO_TARGETS[name], "CCO"], name)
    assert 0.0 < target <= 1.0 and 0.0 <= ethanol < target


def test_mpo_building_blocks_by_hand() -> None:
    clipped = obj.Clipped(upper_x=0.8)
    assert [clipped(x) for x in (-0.1, 0.0, 0.4, 0.8, 0.95)] == pytest.approx([0.0, 0.0, 0.5, 1.0, 1.0])
    assert obj.Gaussian(2.0, 0.5)(3.0) == pytest.approx(math.exp(-2.0))
    min_g, max_g = obj.MinGaussian(1.0, 1.0), obj.MaxGaussian(100.0, 10.0)
    assert min_g(-3.0) == min_g(1.0) == 1.0 and min_g(3.0) == pytest.approx(math.exp(-2.0))
    assert max_g(250.0) == max_g(100.0) == 1.0 and max_g(80.0) == pytest.approx(math.exp(-2.0))
    assert obj.geometric_mean([0.25, 1.0, 4.0]) == pytest.approx(1.0)
    assert obj.parse_formula("C16H15F6N5O") == [("C", 16), ("H", 15), ("F", 6), ("N", 5), ("O", 1)]
    sitagliptin = Chem.MolFromSmiles(obj.MPO_TARGETS["sitagliptin_mpo"])  # C16H15F6N5O
    assert obj.Isomer("C16H15F6N5O")(sitagliptin) == pytest.approx(1.0, abs=1e-15)
    # one carbon too few: Gaussian(sigma=1) of 1 on C, Gaussian(sigma=2) of 1 on the total, 6 terms
    assert obj.Isomer("C17H15F6N5O")(sitagliptin) == pytest.approx(
        (math.exp(-0.5) * math.exp(-0.125)) ** (1 / 6))
    for fp_type in ("ECFP4", "ECFP6", "FCFP4", "AP"):
        target = obj.MPO_TARGETS["fexofenadine_mpo"]
        assert obj.Similarity(target, fp_type)(Chem.MolFromSmiles(target)) == 1.0
    # zaleplon MPO of zaleplon (C17H15N5O vs the target formula C19H17N3O2): similarity 1 x isomer score
    zaleplon = obj.MPO_TARGETS["zaleplon_mpo"]
    isomer = (math.exp(-0.5 * 4) * math.exp(-0.5 * 4) * math.exp(-0.5 * 4) * math.exp(-0.5)
              * math.exp(-0.5 * (3 / 2) ** 2)) ** (1 / 5)
    assert obj.score([zaleplon], "zaleplon_mpo")[0] == pytest.approx(math.sqrt(isomer), rel=1e-12)


# ---------------------------------------------------------------------------------- cache --
def test_cache_avoids_rescoring(monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[str] = []
    rdkit_qed = QED.qed

    def counting_qed(mol: Chem.Mol, *args: Any, **kwargs: Any) -> float:
        calls.append(Chem.MolToSmiles(mol))
        return float(rdkit_qed(mol, *args, **kwargs))

    monkeypatch.setattr(QED, "qed", counting_qed)
    batch = ["CCO", "OCC", ASPIRIN, "C(O)C", CAFFEINE, ASPIRIN, None]
    first = obj.score(batch, "qed")
    assert sorted(calls) == sorted({"CCO", Chem.CanonSmiles(ASPIRIN), Chem.CanonSmiles(CAFFEINE)})
    calls.clear()
    second = obj.score(batch, "qed")
    assert calls == [] and np.array_equal(first, second)
    assert first[0] == first[1] == first[3] == rdkit_qed(Chem.MolFromSmiles("CCO"))


def test_cache_covers_mpos_and_is_capped(monkeypatch: pytest.MonkeyPatch) -> None:
    calls = []
    fingerprint = obj.fingerprint

    def counting_fingerprint(mol: Chem.Mol, fp_type: str) -> Any:
        calls.append(fp_type)
        return fingerprint(mol, fp_type)

    monkeypatch.setattr(obj, "fingerprint", counting_fingerprint)
    batch = [ASPIRIN, CAFFEINE, BENZENE]
    first = obj.score(batch, "osimertinib_mpo")
    assert len(calls) >= 3
    calls.clear()
    assert np.array_equal(obj.score(batch, "osimertinib_mpo"), first) and calls == []
    monkeypatch.setattr(obj, "CACHE_SIZE", 2)
    obj.score(["CCO", "CCCO", "CCCCO"], "qed")
    assert len(obj._CACHE) <= 2
