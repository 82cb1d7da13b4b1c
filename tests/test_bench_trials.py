"""The benchmark scripts' shared trial helpers (benchmarks/_trials.py) and the molecule
benchmark's labels and table (benchmarks/bench_molecules.py)."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from typing import Any

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import _trials  # noqa: E402
import bench_molecules  # noqa: E402

CALLS: list[tuple[str, str, int]] = []


def fake_trial(task: str, label: str, seed: int, budget: int = 10) -> dict[str, Any]:
    """Deterministic per (task, label, seed), like a real trial; "changed" differs from the store."""
    CALLS.append((task, label, seed))
    ret = float(seed) + (0.5 if label == "changed" else 0.0)
    return {"task": task, "method": label, "seed": seed, "budget": budget, "success": 1.0,
            "return": ret, "wall": 0.0}


def slow_then_fast(i: int) -> dict[str, Any]:
    time.sleep(0.6 if i == 0 else 0.0)
    return {"i": i}


def _store(path: Path, rows: list[dict[str, Any]]) -> None:
    path.write_text("".join(json.dumps(r) + "\n" for r in rows))


def test_reuse_verified_copies_after_matching_reruns(tmp_path: Path) -> None:
    src, out = tmp_path / "old.jsonl", tmp_path / "new.jsonl"
    rows = [{"task": t, "method": "same", "seed": s, "budget": 10, "success": 1.0,
             "return": float(s), "wall": 0.0} for t in ("A", "B") for s in range(4)]
    _store(src, rows)
    CALLS.clear()
    new = _trials.reuse_verified(fake_trial, src, out, ["same"], ["A", "B"], range(3), 10, verify=2)
    assert len(CALLS) == 2 and len(new) == 6  # seeds 0-2 on A and B: two re-run, four copied
    assert sum("same_as" in r for r in new) == 4
    assert {(r["task"], r["seed"]) for r in _trials.load_rows(out)} == {
        (t, s) for t in ("A", "B") for s in range(3)}
    CALLS.clear()
    assert _trials.reuse_verified(fake_trial, src, out, ["same"], ["A", "B"], range(3), 10) == []
    assert CALLS == []  # nothing left to copy: nothing re-run


def test_reuse_verified_refuses_trials_that_no_longer_reproduce(tmp_path: Path) -> None:
    src, out = tmp_path / "old.jsonl", tmp_path / "new.jsonl"
    _store(src, [{"task": "A", "method": "changed", "seed": 1, "budget": 10, "success": 1.0,
                  "return": 1.0, "wall": 0.0}])
    with pytest.raises(SystemExit, match="changed on A seed 1"):
        _trials.reuse_verified(fake_trial, src, out, ["changed"], ["A"], range(2), 10)
    assert not out.exists() or _trials.load_rows(out) == []


def test_run_missing_stores_each_trial_as_it_finishes(tmp_path: Path) -> None:
    out = tmp_path / "r.jsonl"
    new = _trials.run_missing(slow_then_fast, [(0,), (1,), (2,)], out, workers=2)
    assert sorted(r["i"] for r in new) == [0, 1, 2]
    assert [r["i"] for r in _trials.load_rows(out)][-1] == 0  # the slow first job lands last


def test_molecule_labels_map_to_the_paper_preset_and_its_variants() -> None:
    method, opts, task, batch, suffix = bench_molecules.method_options("lap3")
    assert method == "lap3" and opts["cp"] == 0.5 and batch == 1 and suffix == ""
    _, opts, task, batch, suffix = bench_molecules.method_options("lap3-mean-fp-strings")
    assert opts["node_value"] == "mean" and task["latent"] == "fingerprint" and suffix == "-strings"
    _, opts, _, batch, _ = bench_molecules.method_options("lap3-rec")
    assert opts["normalize"] is True and batch is None
    # the stored records' labels keep their meaning: the preset before 2026-12-23 spelt out
    _, old, _, _, _ = bench_molecules.method_options(
        "lap3-rec-persist=false-first_from_prior=false-cp0.02-stall=0")
    assert {k: old[k] for k in ("persist", "cp", "stall", "sigma_min", "leaf_size")} == {
        "persist": False, "cp": 0.02, "stall": 0, "sigma_min": 0.0, "leaf_size": 50}
    assert {k: opts[k] for k in ("persist", "first_from_prior", "cp", "stall")} == {
        "persist": True, "first_from_prior": True, "cp": 0.0, "stall": 800}
    assert bench_molecules.method_options("nevergrad")[2] == {"latent": "none"}
    label = "lap3-sigma_min=0-persist=true-sampler=turbo-rec-leaf_size=30"
    _, opts, _, _, _ = bench_molecules.method_options(label)
    assert isinstance(opts["leaf_size"], int) and opts["leaf_size"] == 30  # a config's int field
    assert opts["sigma_min"] == 0 and opts["persist"] is True and opts["sampler"] == "turbo"
    assert opts["normalize"] is True  # the option rides on the recommended preset
    _, opts, _, _, _ = bench_molecules.method_options("cmaes-popsize=14")
    assert opts == {"sigma": 1.0, "popsize": 14}  # a baseline's option, on its paper preset
    with pytest.raises(ValueError, match="unknown modifier 'fast'"):
        bench_molecules.method_options("cmaes-fast")


def test_molecule_table_pairs_seeds(capsys: pytest.CaptureFixture[str]) -> None:
    def row(m: str, s: int, best: float) -> dict[str, Any]:
        return {"objective": "qed", "method": m, "seed": s, "best": best, "wall": 1.0,
                "top": [["CCO", best]]}

    rows = [row("lap3", s, v) for s, v in enumerate([0.9, 0.8, 0.7])]
    rows += [row("random", s, v) for s, v in enumerate([0.8, 0.8, 0.5, 0.99])]  # seed 3 unpaired
    bench_molecules.table(rows, ["lap3", "random"], ["qed"])
    out = capsys.readouterr().out
    mean_line, paired_line = [x for x in out.splitlines() if x.startswith("random")]
    assert "0.7725±0.1013" in mean_line  # all four seeds
    assert "-0.1000±0.0577" in paired_line  # differences -0.1, 0, -0.2: mean -0.1, s.e. 0.1/sqrt(3)
    assert "best qed: 0.9900 (random, seed 3)" in out


def test_molecule_markdown_table_has_mean_se_and_the_best_in_bold() -> None:
    def row(o: str, m: str, s: int, best: float) -> dict[str, Any]:
        return {"objective": o, "method": m, "seed": s, "best": best, "wall": 1.0, "top": []}

    rows = [row("qed", "lap3", s, v) for s, v in enumerate([0.9, 0.8, 0.7])]
    rows += [row("qed", "cem", s, v) for s, v in enumerate([0.95, 0.85, 0.75])]
    rows += [row("plogp", "lap3", s, v) for s, v in enumerate([20.0, 10.0, 30.0])]
    rows += [row("plogp", "cem", s, v) for s, v in enumerate([4.0, 6.0])]
    md = bench_molecules.markdown(rows, ["lap3", "cem"], ["qed", "plogp"], {"cem": "CEM"})
    lines = md.splitlines()
    assert lines[0] == "| objective | lap3 | CEM |"
    # s.e. of (0.9, 0.8, 0.7): 0.1 / sqrt(3) = 0.0577; CEM's mean is higher, so it is bold
    assert lines[2] == "| qed | 0.8000 ± 0.0577 | **0.8500 ± 0.0577** |"
    # plogP has two digits; the two-seed cell says its count (s.e. of (4, 6): 1)
    assert lines[3] == "| plogp | **20.00 ± 5.77** | 5.00 ± 1.00 (n=2) |"
