"""Golden regression of recommendations after a short seeded run (nevergrad's practice).

A change that alters any optimiser's search shows up here. If the change is deliberate,
regenerate with ``LAP3_UPDATE_GOLDEN=1 pytest tests/test_golden.py`` and commit the file with
the reason; never loosen the tolerance to make it pass.
"""

import json
import os
from pathlib import Path

import numpy as np
import pytest

import lap3
from lap3.registry import available_methods

from .conftest import ackley

GOLDEN = Path(__file__).parent / "golden" / "recommendations.json"

PAPER_LAP3 = dict(n_init=50, leaf_size=20, repartition_every=50, repartition_growth=0.0,
                  cp=2.0, ucb="sqrt", normalize=False, node_value="max", sigma_min=1.0,
                  persist=False, sigma_mult=1.0, polish=0.0)
"""The paper's LaP3 (docs/algorithm.md; the authors' code): N_thres 20, a rebuild every 50
evaluations, UCB on the node max with the sqrt form on unnormalised values at Cp 2 (their
MiniWorld / MiniGrid setting), a fresh CMA-ES warm-started from the selected leaf's best samples
at every selection with a step of at least 1, no final polish run. Written out, not read from
the presets, so that the entry pins the algorithm at these settings.

On this run's unnormalised Ackley values the bonus at Cp <= 4 never outweighs the value gaps
(Cp 0 to 4 give the same result), so this entry pins the tree, the warm start and its sigma_min
floor but not the UCB; the same settings with values normalised by their range
(``"lap3[paper,normalize]"``, where Cp 2 explores hard) pin the UCB's constant and form too."""

SETTINGS = {"lap3[paper]": ("lap3", PAPER_LAP3),
            "lap3[paper,normalize]": ("lap3", {**PAPER_LAP3, "normalize": True})}
"""Entries beyond each method's defaults: name -> (method, options)."""


def recommendation(method: str, **options) -> dict:
    res = lap3.minimize(ackley, (-5, 10), 150, method=method, seed=2024, dim=4, vectorized=True,
                        **options)
    return {"fun": float(res.fun), "x": [float(v) for v in res.x]}


def test_golden_recommendations():
    current = {m: recommendation(m) for m in available_methods()}
    current.update({name: recommendation(m, **opts) for name, (m, opts) in SETTINGS.items()})
    if os.environ.get("LAP3_UPDATE_GOLDEN"):
        GOLDEN.write_text(json.dumps(current, indent=1, sort_keys=True) + "\n")
        pytest.skip("golden file regenerated")
    golden = json.loads(GOLDEN.read_text())
    assert sorted(golden) == sorted(current), "methods changed: regenerate deliberately"
    for m, rec in golden.items():
        # "x_also": other exact outputs of an external library, seen in environments built from the
        # same pins (nevergrad's NGOpt returns coordinates 2 and 4 swapped in some; it runs scipy's
        # COBYLA, and scipy is not pinned; the cause is not established)
        if not any(np.allclose(current[m]["x"], x, rtol=1e-9, atol=1e-12) for x in rec.get("x_also", [])):
            np.testing.assert_allclose(current[m]["x"], rec["x"], rtol=1e-9, atol=1e-12, err_msg=m)
        assert current[m]["fun"] == pytest.approx(rec["fun"], rel=1e-9, abs=1e-12), m
