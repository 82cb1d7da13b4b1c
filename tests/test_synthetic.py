"""Synthetic test functions (appendix D): values, vectorisation, validation."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import lap3
from lap3.tasks import make_task
from lap3.tasks.synthetic import SyntheticTask, ackley, available_tasks, levy, rastrigin, rosenbrock


def naive_ackley(x: list[float]) -> float:
    d = len(x)
    s1 = sum(v * v for v in x) / d
    s2 = sum(math.cos(2 * math.pi * v) for v in x) / d
    return -20.0 * math.exp(-0.2 * math.sqrt(s1)) - math.exp(s2) + 20.0 + math.e


def naive_levy(x: list[float]) -> float:
    w = [1 + (v - 1) / 4 for v in x]
    total = math.sin(math.pi * w[0]) ** 2
    for i in range(len(x) - 1):
        total += (w[i] - 1) ** 2 * (1 + 10 * math.sin(math.pi * w[i] + 1) ** 2)
    return total + (w[-1] - 1) ** 2 * (1 + math.sin(2 * math.pi * w[-1]) ** 2)


def naive_rastrigin(x: list[float]) -> float:
    return 10 * len(x) + sum(v * v - 10 * math.cos(2 * math.pi * v) for v in x)


def naive_rosenbrock(x: list[float]) -> float:
    return sum(100 * (x[i + 1] - x[i] ** 2) ** 2 + (x[i] - 1) ** 2 for i in range(len(x) - 1))


NAIVE = {"ackley": naive_ackley, "levy": naive_levy, "rastrigin": naive_rastrigin,
         "rosenbrock": naive_rosenbrock}
BOUNDS = {"ackley": (-5.0, 10.0), "levy": (-10.0, 10.0), "rastrigin": (-5.12, 5.12),
          "rosenbrock": (-5.0, 10.0)}


def test_available_tasks() -> None:
    assert available_tasks() == ["ackley", "levy", "rastrigin", "rosenbrock"]


@pytest.mark.parametrize("name", sorted(NAIVE))
@pytest.mark.parametrize("dim", [2, 5, 20, 100])
def test_zero_at_optimum(name: str, dim: int) -> None:
    task = make_task(name, dim=dim)
    assert task.optimum == 0.0
    assert abs(float(task(task.optimum_x))) < 1e-12
    assert task.space.bounded
    lo, hi = BOUNDS[name]
    np.testing.assert_array_equal(task.space.lower, np.full(dim, lo))
    np.testing.assert_array_equal(task.space.upper, np.full(dim, hi))
    assert np.all(task.optimum_x >= lo) and np.all(task.optimum_x <= hi)


def test_known_values() -> None:
    # Hand-computed: Ackley at (1, ..., 1) = 20 - 20 exp(-0.2) since cos(2 pi) = 1.
    assert float(make_task("ackley", dim=7)(np.ones(7))) == pytest.approx(20 - 20 * math.exp(-0.2))
    # Rastrigin at (1, 1): 20 + 2 * (1 - 10) = 2.
    assert float(make_task("rastrigin", dim=2)(np.ones(2))) == pytest.approx(2.0)
    # Rosenbrock at the origin: d - 1.
    assert float(make_task("rosenbrock", dim=6)(np.zeros(6))) == pytest.approx(5.0)
    # Levy at x = -3 (w = 0): sin^2(0) + (d-1) (1 + 10 sin^2(1)) + 1 * (1 + 0).
    expected = 2 * (1 + 10 * math.sin(1.0) ** 2) + 1.0
    assert float(make_task("levy", dim=3)(np.full(3, -3.0))) == pytest.approx(expected)


@pytest.mark.parametrize("name", sorted(NAIVE))
@pytest.mark.parametrize("dim", [2, 3, 10])
def test_matches_naive_loop_and_rows(name: str, dim: int) -> None:
    task = make_task(name, dim=dim)
    rng = np.random.default_rng(dim)
    X = task.space.sample_uniform(rng, 25)
    batch = task(X)
    assert batch.shape == (25,)
    assert batch.dtype == np.float64
    for x, v in zip(X, batch, strict=True):
        single = task(x)
        assert single.shape == ()
        assert float(single) == float(v)  # vectorisation equals per-row, bit for bit
        assert float(v) == pytest.approx(NAIVE[name](x.tolist()), rel=1e-12, abs=1e-12)
        assert float(v) >= 0.0


def test_levy_and_ackley_in_one_dimension() -> None:
    assert float(make_task("levy", dim=1)(np.array([1.0]))) == pytest.approx(0.0, abs=1e-30)
    x = np.array([[0.3], [-2.0]])
    np.testing.assert_allclose(levy(x), [naive_levy([0.3]), naive_levy([-2.0])])
    np.testing.assert_allclose(ackley(x), [naive_ackley([0.3]), naive_ackley([-2.0])])
    np.testing.assert_allclose(rastrigin(x), [naive_rastrigin([0.3]), naive_rastrigin([-2.0])])
    np.testing.assert_allclose(rosenbrock(np.array([[0.5, 0.5]])), [naive_rosenbrock([0.5, 0.5])])


def test_lists_are_accepted() -> None:
    task = make_task("rastrigin", dim=2)
    expected = task(np.array([[0, 0], [1, 1.0]]))
    np.testing.assert_array_equal(task([[0.0, 0.0], [1.0, 1.0]]), expected)


@pytest.mark.parametrize(
    "bad", [np.zeros(3), np.zeros((4, 3)), np.zeros((2, 2, 2)), np.zeros(()), [["a", "b"]]]
)
def test_bad_shapes(bad: object) -> None:
    with pytest.raises(ValueError, match="X"):
        make_task("ackley", dim=2)(bad)  # type: ignore[arg-type]


def test_make_task_errors() -> None:
    with pytest.raises(ValueError, match="unknown task 'sphere'"):
        make_task("sphere", dim=3)
    with pytest.raises(ValueError, match="ackley, levy, rastrigin, rosenbrock"):
        SyntheticTask.named("sphere", 3)
    with pytest.raises(ValueError, match="dim"):
        make_task("rosenbrock", dim=1)
    with pytest.raises(ValueError, match="dim"):
        make_task("ackley", dim=0)
    with pytest.raises(ValueError, match="dim"):
        make_task("levy", dim=2.5)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="task"):
        make_task(3, dim=3)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="name"):
        SyntheticTask.named(3, 3)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="bounds"):
        SyntheticTask("ackley", 2, 1.0, -1.0)
    assert SyntheticTask.named("Ackley", 2).name == "ackley"


def test_frozen_and_regret() -> None:
    task = make_task("levy", dim=4)
    with pytest.raises(dataclasses.FrozenInstanceError):
        task.dim = 5  # type: ignore[misc]
    np.testing.assert_array_equal(task.regret([1.0, 2.0]), [1.0, 2.0])
    assert task == make_task("levy", dim=4)


def test_usable_with_minimize() -> None:
    task = make_task("ackley", dim=3)
    a = lap3.minimize(task, task.space, budget=30, method="random", seed=0)
    b = lap3.minimize(task, task.space, budget=30, method="random", seed=0, vectorized=True)
    assert a.fun == b.fun
    np.testing.assert_array_equal(a.history.values, task(a.history.X))
