"""The molecule task family: the string space, fingerprints, pictures and a planning run."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from rdkit import Chem, DataStructs
from rdkit.Chem import rdFingerprintGenerator

from lap3.molecules.objectives import WORST, score
from lap3.planning.episode import run_episode
from lap3.tasks import available_tasks, make_task
from lap3.tasks.molecules import FINGERPRINT_BITS, STRING_LENGTH, STRING_SYMBOLS, MoleculeObjective


def logits(symbols: list[str]) -> np.ndarray:
    """A plan whose argmax spells ``symbols`` then [nop]s."""
    idx = [STRING_SYMBOLS.index(s) for s in symbols] + \
        [STRING_SYMBOLS.index("[nop]")] * (STRING_LENGTH - len(symbols))
    X = np.zeros((STRING_LENGTH, len(STRING_SYMBOLS)))
    X[np.arange(STRING_LENGTH), idx] = 1.0
    return X.reshape(-1)


def test_string_space_decodes_argmax_symbols_with_selfies() -> None:
    task = make_task("mol-qed-strings")
    assert isinstance(task, MoleculeObjective) and task.space.dim == 500
    X = np.stack([logits(["[C]", "[C]", "[O]"]), logits(["[C]", "[=C]", "[C]", "[=C]", "[C]", "[=C]",
                                                         "[Ring1]", "[=Branch1]"]), logits([])])
    smiles = task.smiles(X)
    assert Chem.CanonSmiles(smiles[0]) == "CCO"
    assert Chem.CanonSmiles(smiles[1]) == "c1ccccc1"  # SELFIES ring closure: benzene
    assert smiles[2] == ""
    values, feats = task(X)
    np.testing.assert_allclose(values, score(smiles, "qed"))
    assert values[2] == WORST["qed"] and feats is None


def test_fingerprint_features_are_rdkit_morgan_bits() -> None:
    task = make_task("mol-qed-strings", latent="fingerprint")
    X = np.stack([logits(["[C]"] * 6 + ["[O]"]), logits([])])  # hexanol: long enough that radius matters
    _, feats = task(X)
    assert feats is not None and feats.shape == (2, FINGERPRINT_BITS)
    gen = rdFingerprintGenerator.GetMorganGenerator(radius=2, fpSize=FINGERPRINT_BITS)
    want = np.zeros(FINGERPRINT_BITS)
    DataStructs.ConvertToNumpyArray(gen.GetFingerprint(Chem.MolFromSmiles("CCCCCCO")), want)
    np.testing.assert_array_equal(feats[0], want)
    assert not feats[1].any()  # the empty molecule has no bits
    assert task.partition_latent == "features"


def test_bad_names_and_options_are_named() -> None:
    assert "mol-qed-strings" in available_tasks()["molecules"]
    with pytest.raises(ValueError, match="unknown task 'mol-nope-strings'"):
        make_task("mol-nope-strings")
    with pytest.raises(ValueError, match="objective: unknown 'nope'"):
        MoleculeObjective("nope", search="strings")
    with pytest.raises(ValueError, match="latent"):
        make_task("mol-qed-strings", latent="cnn")
    with pytest.raises(ValueError, match="finite"):
        make_task("mol-qed-strings")(np.full((1, 500), np.nan))


def test_a_planning_run_reports_its_molecule_and_draws_it(tmp_path: Path) -> None:
    ep = run_episode("mol-qed-strings", "lap3", preset=None, budget=60, seed=0)
    task = ep.task_object
    best = task.smiles(ep.x)[0]
    assert ep.metrics["return"] == pytest.approx(score([best], "qed")[0])
    assert ep.metrics["return"] == pytest.approx(ep.value)  # the best return found is the plan's
    out = task.plot(ep.x, tmp_path / "best.png")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert task.save_plan(ep.x, tmp_path / "best.smi").read_text().strip() == best


def test_cli_plan_draws_and_lists_the_best_distinct_molecules(tmp_path: Path,
                                                              capsys: pytest.CaptureFixture[str]) -> None:
    from lap3.cli import main

    png, smi = tmp_path / "top.png", tmp_path / "top.smi"
    assert main(["plan", "mol-qed-strings", "--method", "random", "--budget", "40", "--out", str(png)]) == 0
    assert png.read_bytes()[:4] == b"\x89PNG" and "wrote" in capsys.readouterr().out
    assert main(["plan", "mol-qed-strings", "--method", "random", "--budget", "40", "--out", str(smi)]) == 0
    lines = [ln.split() for ln in smi.read_text().splitlines()]
    assert 1 <= len(lines) <= 12 and len({s for s, _ in lines}) == len(lines)  # distinct
    vals = [float(v) for _, v in lines]
    assert vals == sorted(vals, reverse=True)
    np.testing.assert_allclose(vals, score([s for s, _ in lines], "qed"), rtol=1e-5)
