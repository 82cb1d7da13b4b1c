"""The molecule tables of the runner (appendix tables 9, 15, 20): their grid, a trial's stored
molecules, and the report's RDKit grid of them."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
from PIL import Image
from rdkit import Chem

from lap3.molecules.objectives import OBJECTIVES, score
from lap3.runner import ResultStore, get_experiment, run_experiment, write_plots
from lap3.runner.execute import Job, run_trial
from lap3.runner.experiments import Setting


def test_molecule_tables_use_the_paper_budgets_and_preset() -> None:
    t9 = get_experiment("table9")
    assert t9.rows == ["RS", "CEM", "CMA-ES", "LaMCTS", "NGOpt", "LaP3", "LaP3 (recommended)"]
    assert t9.columns == list(OBJECTIVES)  # every objective, by the names the tasks take
    assert {s.task for s in t9.settings} == {f"mol-{o}" for o in OBJECTIVES}
    budgets = {s.column: s.budget for s in t9.settings}
    assert budgets["qed"] == 1000 and set(budgets.values()) == {1000, 4000}
    lap3 = dict(next(s for s in t9.settings if s.row == "LaP3").options)
    assert lap3["cp"] == 0.5 and lap3["batch_size"] == 1 and lap3["grow_leaves"] is True
    assert t9.reference_for("LaP3", "qed").mean == 0.916  # type: ignore[union-attr]
    rec = dict(next(s for s in t9.settings if s.row == "LaP3 (recommended)").options)
    # lap3's molecule preset: one persistent CMA-ES run from the prior, Cp 0, restarts after
    # 800 candidates without improvement from a leaf of 50 with no step-size floor, lap3's own
    # code choices and one batch of candidates per selection
    assert (rec["cp"], rec["sigma_min"], rec["leaf_size"], rec["normalize"]) == (0.0, 0.0, 50, True)
    assert (rec["persist"], rec["first_from_prior"], rec["stall"]) == (True, True, 800)
    assert "batch_size" not in rec and "grow_leaves" not in rec
    t20 = get_experiment("table20")
    assert {s.task for s in t20.settings if s.column == "qed"} == {"mol-qed", "mol-qed-strings"}
    t15 = get_experiment("table15")
    assert {dict(s.options)["node_value"] for s in t15.settings} == {"max", "mean"}


def test_a_trial_stores_its_best_molecules_and_the_report_draws_them(tmp_path: Path) -> None:
    setting = Setting("mol-qed-strings", (), "random", (), 40, "RS", "qed")
    out = run_trial(Job(setting, 0))
    top = out.artifacts["top"]
    assert 1 <= len(top) <= 5
    smiles = [s for s, _ in top]
    assert len(set(smiles)) == len(smiles) and all(Chem.MolFromSmiles(s) for s in smiles)
    np.testing.assert_allclose([v for _, v in top], score(smiles, "qed"))
    assert top[0][1] == max(v for _, v in top) == out.value  # best first, the trial's best
    exp = get_experiment("table20").select(methods=["LaP3 (strings)"], tasks=["qed"])
    exp = dataclasses.replace(exp, trials=2, settings=tuple(  # a short run of the table's cell
        dataclasses.replace(s, options=(("n_init", 10),), budget=30) for s in exp.settings))
    with ResultStore(tmp_path / "m.sqlite") as st:
        assert run_experiment(exp, st, workers=1).ok
        recs = st.records(exp.name)
        assert all(r.artifacts["top"] for r in recs)
        paths = write_plots(exp, st, tmp_path / "plots")
    grid = [p for p in paths if p.name.endswith("-molecules.png")]
    assert [p.name for p in grid] == ["qed-lap3-strings-molecules.png"]
    with Image.open(grid[0]) as im:
        assert im.size[0] >= 200 and np.asarray(im.convert("L")).std() > 5  # drawn, not blank
