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


def recommendation(method: str) -> dict:
    res = lap3.minimize(ackley, (-5, 10), 150, method=method, seed=2024, dim=4, vectorized=True)
    return {"fun": float(res.fun), "x": [float(v) for v in res.x]}


def test_golden_recommendations():
    current = {m: recommendation(m) for m in available_methods()}
    if os.environ.get("LAP3_UPDATE_GOLDEN"):
        GOLDEN.write_text(json.dumps(current, indent=1, sort_keys=True) + "\n")
        pytest.skip("golden file regenerated")
    golden = json.loads(GOLDEN.read_text())
    assert sorted(golden) == sorted(current), "methods changed: regenerate deliberately"
    for m, rec in golden.items():
        np.testing.assert_allclose(current[m]["x"], rec["x"], rtol=1e-9, atol=1e-12, err_msg=m)
        assert current[m]["fun"] == pytest.approx(rec["fun"], rel=1e-9, abs=1e-12), m
