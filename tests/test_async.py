"""Asynchronous evaluation in minimize: q evaluations in flight, results told in submission
order, so the same seed and q give the same run whatever the worker timing."""

from __future__ import annotations

import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

import lap3
from lap3.minimize import ObjectiveError
from lap3.registry import available_methods


def _jittery(x):
    # timing that differs from call to call (and run to run): results arrive out of order
    time.sleep(float(np.random.default_rng().uniform(0, 0.004)))
    return float(((np.asarray(x) - 0.5) ** 2).sum())


@pytest.mark.parametrize("method", ["lap3", "cmaes", "cem", "random"])
def test_async_runs_repeat_under_random_worker_timing(method):
    kw = dict(bounds=(-5, 5), dim=3, budget=40, method=method, seed=1, batch_size=3)
    if method == "lap3":
        kw.update(n_init=10, repartition_every=10, leaf_size=8)
    runs = []
    for workers in (3, 2):
        with ThreadPoolExecutor(workers) as ex:
            runs.append(lap3.minimize(_jittery, executor=ex, asynchronous=True, **kw))
    assert runs[0].nfev == 40 and runs[0].optimizer.n_pending == 0
    assert np.array_equal(runs[0].history.X, runs[1].history.X)
    assert runs[0].fun == runs[1].fun


def test_async_keeps_q_in_flight_and_stops_on_callback():
    in_flight, peak = [0], [0]

    def f(x):
        in_flight[0] += 1
        peak[0] = max(peak[0], in_flight[0])
        time.sleep(0.01)
        in_flight[0] -= 1
        return float(np.sum(np.asarray(x) ** 2))

    with ThreadPoolExecutor(4) as ex:
        res = lap3.minimize(f, (-1, 1), 30, "random", seed=0, dim=2, batch_size=4, executor=ex,
                            asynchronous=True)
        assert res.nfev == 30 and peak[0] >= 3
        stop = lap3.minimize(f, (-1, 1), 30, "random", seed=0, dim=2, batch_size=4, executor=ex,
                             asynchronous=True, callback=lambda r: r.nfev < 10)
    assert stop.nfev == 10 and stop.message == "stopped by callback"


def test_async_errors_are_clear_and_keep_results():
    def bad(x):
        if x[0] > 0.5:
            raise RuntimeError("simulator crashed")
        return float(x[0])

    with ThreadPoolExecutor(2) as ex:
        with pytest.raises(ObjectiveError, match="simulator crashed") as info:
            lap3.minimize(bad, (-1, 1), 50, "random", seed=0, dim=1, batch_size=2, executor=ex,
                          asynchronous=True)
    assert info.value.result.nfev >= 0
    with pytest.raises(ValueError, match="asynchronous: needs an executor"):
        lap3.minimize(bad, (-1, 1), 5, "random", seed=0, dim=1, asynchronous=True)


def test_every_method_supports_pending_asks():
    """Async mode asks while earlier candidates are pending: every optimiser must allow it."""
    for method in available_methods():
        opt = lap3.make_optimizer(method, lap3.Space.box(-1, 1, dim=2), seed=0)
        X1, X2 = opt.ask(1), opt.ask(1)
        opt.tell(X1, np.array([1.0]))
        X3 = opt.ask(1)
        opt.tell(X2, np.array([0.5]))
        opt.tell(X3, np.array([0.2]))
        assert opt.n_told == 3 and opt.n_pending == 0
