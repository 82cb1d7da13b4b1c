"""Trials on a real Dask LocalCluster of worker processes, including a worker killed mid-run."""

from __future__ import annotations

import os
import threading
import time
from pathlib import Path

import pytest

from lap3.runner import ResultStore, get_experiment, run_experiment

distributed = pytest.importorskip("distributed")


@pytest.fixture
def cluster():
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None, silence_logs=40) as c:
        yield c


def _exp():
    return get_experiment("synthetic-small").select(methods=["random", "cem"])


def test_dask_run_equals_local_run(cluster, tmp_path: Path) -> None:
    exp = _exp()
    with ResultStore(tmp_path / "local.sqlite") as a, ResultStore(tmp_path / "dask.sqlite") as b, \
            distributed.Client(cluster) as client:
        run_experiment(exp, a, trials=2, workers=1)
        s = run_experiment(exp, b, trials=2, client=client)
        assert s.ok and s.completed == 8
        va = {(r.setting_key, r.seed): r.value for r in a.records(exp.name)}
        vb = {(r.setting_key, r.seed): r.value for r in b.records(exp.name)}
        assert va == vb


def test_killed_worker_loses_and_duplicates_no_trial(cluster, tmp_path: Path) -> None:
    exp = get_experiment("synthetic-small").select(methods=["lap3", "random"])
    with ResultStore(tmp_path / "r.sqlite") as st, distributed.Client(cluster) as client:
        killed: list[int] = []

        def kill_one() -> None:
            time.sleep(1.0)  # trials are running by now
            pid = next(iter(client.run(os.getpid).values()))
            os.kill(pid, 9)  # the nanny restarts it; the scheduler reschedules its task
            killed.append(pid)

        killer = threading.Thread(target=kill_one)
        killer.start()
        s = run_experiment(exp, st, trials=3, client=client)
        killer.join()
        recs = st.records(exp.name)
        keys = [(r.setting_key, r.seed) for r in recs]
        assert s.ok and s.completed == s.total == 12
        assert len(keys) == len(set(keys)) == 12
        assert killed and killed[0] not in client.run(os.getpid).values()


def test_evaluations_on_dask_equal_a_sequential_run(cluster) -> None:
    """minimize's q candidates per ask on the cluster's workers (client.get_executor())."""
    import numpy as np

    import lap3
    from lap3.tasks.synthetic import ackley

    kw = dict(bounds=(-5, 10), dim=4, budget=40, method="lap3", seed=2, vectorized=True,
              batch_size=2, n_init=10, repartition_every=10, leaf_size=8)
    seq = lap3.minimize(ackley, **kw)
    with distributed.Client(cluster) as client:
        ex = client.get_executor()
        par = lap3.minimize(ackley, executor=ex, **kw)
        asy = lap3.minimize(ackley, executor=ex, asynchronous=True, **kw)
    assert np.array_equal(seq.history.X, par.history.X) and seq.fun == par.fun
    assert asy.nfev == 40 and np.isfinite(asy.fun)


def test_evaluations_survive_a_killed_worker(cluster) -> None:
    """One minimize run's evaluations on the cluster; a worker is killed mid-run. Its lost
    evaluations are recomputed elsewhere and the run equals a sequential one."""
    import numpy as np

    import lap3
    from lap3.tasks.synthetic import ackley

    def slow(X):  # nested: pickled by value, so workers need not import this test module
        time.sleep(0.05)
        return ackley(X)

    kw = dict(bounds=(-5, 10), dim=4, budget=80, method="lap3", seed=3, vectorized=True,
              batch_size=2, n_init=10, repartition_every=10, leaf_size=8)
    seq = lap3.minimize(ackley, **kw)
    with distributed.Client(cluster) as client:
        client.run(lambda: __import__("lap3.tasks.synthetic"))
        killed: list[int] = []

        def kill_one() -> None:
            time.sleep(0.6)
            pid = next(iter(client.run(os.getpid).values()))
            os.kill(pid, 9)
            killed.append(pid)

        killer = threading.Thread(target=kill_one)
        killer.start()
        par = lap3.minimize(slow, executor=client.get_executor(), **kw)
        killer.join()
        assert killed and killed[0] not in client.run(os.getpid).values()
    assert par.nfev == 80
    assert np.array_equal(seq.history.X, par.history.X) and seq.fun == par.fun
