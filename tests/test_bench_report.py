"""The navigation benchmark's paired report (benchmarks/bench_nav.py): the per-seed differences."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import bench_nav  # noqa: E402


def _row(method: str, seed: int, success: float, task: str = "MazeS3") -> dict[str, object]:
    return {"task": task, "method": method, "seed": seed, "budget": bench_nav.BUDGET,
            "success": success, "return": 0.0, "wall": 1.0}


def test_paired_difference_uses_only_shared_seeds(capsys: pytest.CaptureFixture[str]) -> None:
    rows = [_row("base", s, v) for s, v in enumerate([1, 0, 1, 1])]
    rows += [_row("abl", s, v) for s, v in enumerate([1, 1, 0, 1, 0])]  # seed 4: no base row
    rows += [_row("abl", 0, 1, task="FourRooms")]  # no base on FourRooms
    bench_nav.paired(rows, ["base", "abl"], ["MazeS3", "FourRooms"], "base")
    line = next(x for x in capsys.readouterr().out.splitlines() if x.startswith("abl"))
    # differences 0, +100, -100, 0 (%): mean 0, s.e. sqrt(20000 / 3) / 2 = 40.8
    assert "+0.0 ±" in line and "40.8 n=4" in line
    assert line.rstrip().endswith("—")


def test_paired_difference_sign(capsys: pytest.CaptureFixture[str]) -> None:
    rows = [_row("base", s, 0) for s in range(3)] + [_row("abl", s, 1) for s in range(3)]
    bench_nav.paired(rows, ["abl"], ["MazeS3"], "base")
    line = next(x for x in capsys.readouterr().out.splitlines() if x.startswith("abl"))
    assert "+100.0 ±  0.0 n=3" in line
