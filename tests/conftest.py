import os
from collections.abc import Generator

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

# -- LAP3_REQUIRE_EXTRAS=1 (set by `make test`, hence CI): a missing extra fails, never skips --
# ``pytest.importorskip`` lets a user's partial install skip the tests of an extra it lacks. In
# CI every extra is installed, so such a skip means a broken install (or a broken import): turn
# every skip whose reason is importorskip's ("could not import 'X': ..." or a too-old
# ``__version__``), at collection or in a test, into a failure that names the module.
REQUIRE_EXTRAS = os.environ.get("LAP3_REQUIRE_EXTRAS", "") not in ("", "0")
_IMPORTORSKIP_REASONS = ("could not import ", "has __version__ ")


def _importorskip_reason(report: pytest.CollectReport | pytest.TestReport) -> str | None:
    """The reason of a skip raised by ``pytest.importorskip``, else None."""
    if not report.skipped:
        return None
    longrepr = report.longrepr
    reason = str(longrepr[2]) if isinstance(longrepr, tuple) and len(longrepr) == 3 else str(longrepr)
    return reason if any(r in reason for r in _IMPORTORSKIP_REASONS) else None


def _fail_missing_extra(report: pytest.CollectReport | pytest.TestReport) -> None:
    reason = _importorskip_reason(report) if REQUIRE_EXTRAS else None
    if reason is not None:
        report.outcome = "failed"
        report.longrepr = (f"{reason}\nLAP3_REQUIRE_EXTRAS is set (make test / CI): a test skipped for "
                           "a missing module fails; install every extra (pip install -e '.[dev,plots]')")


@pytest.hookimpl(wrapper=True)
def pytest_make_collect_report(
        collector: pytest.Collector) -> Generator[None, pytest.CollectReport, pytest.CollectReport]:
    report = yield
    _fail_missing_extra(report)
    return report


@pytest.hookimpl(wrapper=True)
def pytest_runtest_makereport(
        item: pytest.Item, call: pytest.CallInfo[None],
) -> Generator[None, pytest.TestReport, pytest.TestReport]:
    report = yield
    _fail_missing_extra(report)
    return report


def sphere(X: np.ndarray) -> np.ndarray:
    return (np.atleast_2d(X) ** 2).sum(axis=1)


def ackley(X: np.ndarray) -> np.ndarray:
    X = np.atleast_2d(X)
    return (-20 * np.exp(-0.2 * np.sqrt((X**2).mean(1))) - np.exp(np.cos(2 * np.pi * X).mean(1))
            + 20 + np.e)


def assert_resumes_exactly(method: str, space, f, steps: int, q: int = 3, seed: int = 0,
                           **options) -> None:
    """A run of ``steps`` asks of ``q`` equals one stopped halfway and resumed from its
    ``state_dict`` in a fresh optimiser (made with another seed, which the state overrides)."""
    from lap3.registry import make_optimizer

    ref = make_optimizer(method, space, seed=seed, **options)
    half = make_optimizer(method, space, seed=seed, **options)
    for opt, n in ((ref, steps), (half, steps // 2)):
        for _ in range(n):
            X = opt.ask(q)
            opt.tell(X, f(X))
    resumed = make_optimizer(method, space, seed=seed + 1, **options)
    resumed.load_state_dict(half.state_dict())
    for _ in range(steps - steps // 2):
        X = resumed.ask(q)
        resumed.tell(X, f(X))
    assert np.array_equal(resumed.store.X, ref.store.X)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)
