"""The ``lap3`` command line: user errors are one line with exit 2; commands run end to end."""

from __future__ import annotations

from pathlib import Path

import pytest

from lap3.cli import main, parse_option
from tests.test_runner import BOOM, TOY  # noqa: F401  (registers the toy tasks/experiments)


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def assert_user_error(code: int, err: str, *needles: str) -> None:
    assert code == 2
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("lap3: error: "), err
    for n in needles:
        assert n in lines[0]


@pytest.mark.parametrize(("argv", "needles"), [
    (["minimize", "nope"], ["unknown task 'nope'", "ackley"]),
    (["minimize", "ackley", "--method", "nope"], ["unknown optimiser 'nope'", "random"]),
    (["minimize", "ackley", "--budget", "0"], ["--budget", "positive integer", "'0'"]),
    (["minimize", "ackley", "--budget", "-5"], ["--budget"]),
    (["minimize", "ackley", "--budget", "ten"], ["--budget", "'ten'"]),
    (["minimize", "ackley", "--dim", "0"], ["--dim"]),
    (["minimize", "ackley", "--seed", "-1"], ["--seed"]),
    (["minimize", "ackley", "--method", "random", "-o", "cp"], ["KEY=VALUE", "'cp'"]),
    (["minimize", "ackley", "--method", "random", "-o", "=1"], ["KEY=VALUE"]),
    (["minimize", "ackley", "--method", "random", "-o", "cp=1"], ["unknown option", "cp"]),
    (["minimize", "ackley", "--method", "random", "-o", "a=1", "-o", "a=2"], ["given twice"]),
    (["minimize"], ["TASK"]),
    (["bench", "nope"], ["unknown experiment 'nope'", "synthetic"]),
    (["bench", "test-toy", "--trials", "0"], ["--trials"]),
    (["bench", "test-toy", "--workers", "x"], ["--workers"]),
    (["bench", "test-toy", "--methods", "nope"], ["'nope' not in experiment"]),
    (["report", "nope"], ["unknown experiment 'nope'"]),
    (["frobnicate"], ["invalid choice"]),
])
def test_user_errors_are_one_line(capsys: pytest.CaptureFixture[str], tmp_path: Path,
                                  argv: list[str], needles: list[str]) -> None:
    if argv[0] == "bench":
        argv = [*argv, "--db", str(tmp_path / "r.sqlite")]
    code, _, err = run(capsys, *argv)
    assert_user_error(code, err, *needles)


def test_report_without_database(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    code, _, err = run(capsys, "report", "test-toy", "--db", str(tmp_path / "none.sqlite"))
    assert_user_error(code, err, "no results database", "lap3 bench test-toy")


def test_parse_option() -> None:
    assert parse_option("cp=1.5") == ("cp", 1.5)
    assert parse_option("use_x=true") == ("use_x", True)
    assert parse_option("kernel=rbf") == ("kernel", "rbf")
    assert parse_option("sizes=[1, 2]") == ("sizes", [1, 2])
    assert parse_option("name=") == ("name", "")


def test_help_and_list(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "--help")
    assert code == 0 and "examples:" in out and "lap3 bench" in out
    for cmd in ("minimize", "bench", "report"):
        code, out, _ = run(capsys, cmd, "--help")
        assert code == 0 and ("example:" in out or "examples:" in out)
    code, out, _ = run(capsys, "list")
    assert code == 0
    assert "random" in out and "ackley" in out and "synthetic-small" in out and "toy" in out


def test_minimize_runs(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["minimize", "ackley", "--dim", "5", "--budget", "50", "--method", "random",
            "--seed", "3", "--no-progress"]
    code, out, err = run(capsys, *argv)
    assert code == 0, err
    assert "nfev        50" in out and "regret" in out and "wall time" in out
    value = next(line for line in out.splitlines() if line.startswith("best value"))
    assert run(capsys, *argv)[1].splitlines()[2] == value  # same seed, same result


def test_bench_then_report(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    db = str(tmp_path / "r.sqlite")
    code, out, err = run(capsys, "bench", "test-toy", "--methods", "random", "--trials", "2",
                         "--workers", "1", "--db", db, "--no-progress")
    assert code == 0, err
    assert "RS" in out and "Toy-2D" in out and "±" in out and "(paper)" in out
    code, _, err = run(capsys, "bench", "test-toy", "--methods", "random", "--trials", "2",
                       "--workers", "1", "--db", db, "--no-progress")
    assert code == 0 and "4 of 4 trials were already stored" in err
    csv = tmp_path / "t.csv"
    code, out, err = run(capsys, "report", "test-toy", "--db", db, "--out",
                         str(tmp_path / "plots"), "--csv", str(csv))
    assert code == 0, err
    assert "Median wall seconds per trial" in out and "wrote 4 trials" in out
    assert (tmp_path / "plots" / "toy-2d.png").stat().st_size > 0
    assert len(csv.read_text().splitlines()) == 5


def test_bench_synthetic_small_random(capsys: pytest.CaptureFixture[str],
                                      tmp_path: Path) -> None:
    code, out, err = run(capsys, "bench", "synthetic-small", "--methods", "random", "--tasks",
                         "ackley", "--trials", "1", "--workers", "1", "--db",
                         str(tmp_path / "r.sqlite"), "--no-progress")
    assert code == 0, err
    assert "Ackley-10D" in out and "Levy-10D" not in out


def test_bench_failures_exit_nonzero(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    code, out, err = run(capsys, "bench", "test-boom", "--workers", "1", "--db",
                         str(tmp_path / "r.sqlite"), "--no-progress")
    assert code == 1
    assert "2 of 4 trials failed" in err and "boom: this task always fails" in err
    assert "Traceback" not in err
    assert "Toy-2D" in out  # the table of what did finish is still printed
