"""High-level loops: :func:`minimize` and :func:`maximize` on top of ask/tell.

``minimize`` minimises; ``maximize`` is the same loop on the negated objective, and reports
values in the caller's (reward) sign. This is the only place in the package that negates.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable
from concurrent.futures import Executor, Future
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy.optimize import OptimizeResult

from lap3._checks import as_numbers, check_bool
from lap3.base import Optimizer
from lap3.registry import make_optimizer, with_budget_hint
from lap3.space import FloatArray, Space, as_space

Callback = Callable[[OptimizeResult], bool | None]


class ObjectiveError(RuntimeError):
    """The objective raised or returned something unusable; ``result`` holds what was done."""

    def __init__(self, message: str, result: OptimizeResult) -> None:
        super().__init__(message)
        self.result = result


@dataclass
class History:
    """Every evaluation of a run, in order (values in the caller's sign)."""

    X: FloatArray
    values: FloatArray
    maximize: bool = False

    @property
    def best_so_far(self) -> FloatArray:
        """Running best value after each evaluation (NaN counts as worst)."""
        v = np.where(np.isnan(self.values), -np.inf if self.maximize else np.inf, self.values)
        return np.maximum.accumulate(v) if self.maximize else np.minimum.accumulate(v)


def _split_output(out: Any, n: int) -> tuple[FloatArray, FloatArray | None]:
    feats = None
    if isinstance(out, tuple):
        if len(out) != 2:
            raise ValueError("objective: return values, or a (values, features) pair")
        out, feats = out
    if out is None:
        raise TypeError(f"objective: returned None; expected {'a number' if n == 1 else f'{n} numbers'}"
                        " (or a (values, features) pair) - a missing return statement?")
    vals = as_numbers(out, "objective: values")
    if vals.ndim == 0 and n == 1:
        vals = vals.reshape(1)
    if vals.shape != (n,):
        raise ValueError(f"objective: expected {n} values (shape ({n},)), got shape {vals.shape}")
    F = None
    if feats is not None:
        F = as_numbers(feats, "objective: features")
        if F.ndim == 0 or F.shape[0] != n:
            raise ValueError(f"objective: features must have a leading dimension of {n}, got {F.shape}")
        F = F.reshape(n, -1)
    return vals, F


def _evaluate(
    fun: Callable[..., Any], X: FloatArray, vectorized: bool, executor: Executor | None,
    chunk_size: int = 1,
) -> tuple[FloatArray, FloatArray | None]:
    n = X.shape[0]
    if vectorized:
        if executor is None:
            return _split_output(fun(X), n)
        pieces = [X[i : i + chunk_size] for i in range(0, n, chunk_size)]
        parts = list(executor.map(fun, pieces))
        outs = [_split_output(p, x.shape[0]) for p, x in zip(parts, pieces, strict=True)]
    else:
        rows = list(executor.map(fun, list(X))) if executor is not None else [fun(x) for x in X]
        outs = [_scalar_output(r) for r in rows]
    vals = np.concatenate([o[0] for o in outs])
    feats = [o[1] for o in outs]
    if all(f is None for f in feats):
        return vals, None
    if any(f is None for f in feats):
        raise ValueError("objective: returned features for some candidates and not others")
    return vals, np.concatenate([f for f in feats if f is not None])


def _scalar_output(r: Any) -> tuple[FloatArray, FloatArray | None]:
    """One candidate's ``f(x)``: a value, or ``(value, features)``."""
    if isinstance(r, tuple) and len(r) == 2:
        if r[0] is None or r[1] is None:
            which = "value" if r[0] is None else "features"
            raise TypeError(f"objective: returned None as the {which} of a (value, features) pair")
        r = ([r[0]], as_numbers(r[1], "objective: features")[None])
    return _split_output(r, 1)


def _run_async(opt: Optimizer, fun: Callable[..., Any], vectorized: bool, executor: Executor,
               q: int, budget: int, sign: float, step: Callable[[int], bool],
               failed: Callable[[Exception], Exception]) -> None:
    """Keep ``q`` single evaluations in flight; tell each result in submission order and ask
    the next candidate at once (the optimiser sees the others as pending). The sequence of asks
    and tells is fixed, so a seed gives the same run whatever the worker timing."""
    inflight: deque[tuple[FloatArray, Future[Any]]] = deque()

    def submit() -> None:
        X = opt.ask(1)
        inflight.append((X, executor.submit(fun, X if vectorized else X[0])))

    try:
        while len(inflight) < q and opt.n_told + len(inflight) < budget:
            submit()
        while inflight:
            X, fut = inflight.popleft()
            try:
                out = fut.result()
                vals, feats = _split_output(out, 1) if vectorized else _scalar_output(out)
                opt.check_tell(X, vals, feats)
            except Exception as exc:
                raise failed(exc) from exc
            opt.tell(X, sign * vals, feats)
            if not step(1):
                break
            if opt.n_told + len(inflight) < budget:
                submit()
    finally:
        for _, fut in inflight:
            fut.cancel()


def _result(opt: Optimizer, nit: int, t0: float, message: str, success: bool, sign: float,
            maximize: bool) -> OptimizeResult:
    X = opt.store.X.copy()
    vals = sign * opt.store.values.copy()
    best = opt.best_x
    return OptimizeResult(
        x=best,
        fun=sign * opt.best_value if best is not None else (-np.inf if maximize else np.inf),
        nfev=opt.n_told,
        nit=nit,
        success=success,
        message=message,
        history=History(X, vals, maximize=maximize),
        optimizer=opt,
        wall_time=time.perf_counter() - t0,
    )


def minimize(
    fun: Callable[..., Any],
    bounds: Any = None,
    budget: int = 1000,
    method: str | Optimizer = "lap3",
    seed: int | None = None,
    *,
    dim: int | None = None,
    x0: ArrayLike | None = None,
    sigma0: float | None = None,
    vectorized: bool = False,
    batch_size: int | None = None,
    executor: Executor | None = None,
    asynchronous: bool = False,
    chunk_size: int | None = None,
    callback: Callback | None = None,
    progress: bool = False,
    **options: Any,
) -> OptimizeResult:
    """Minimise ``fun`` with a fixed budget of evaluations.

    Args:
        fun: ``f(x) -> float`` (or ``-> (float, features)``) for one point of shape (D,); with
            ``vectorized=True``, ``f(X) -> values`` (or ``(values, features)``) for a batch
            X of shape (n, D).
        bounds: ``(low, high)`` scalars with ``dim``, ``(lower, upper)`` vectors of length D
            (pycma's and nevergrad's form), a (D, 2) array of (low, high) pairs per dimension
            (scipy's form), ``scipy.optimize.Bounds``, a :class:`~lap3.Space`, or None with
            ``x0``/``sigma0`` for an unbounded space with a Gaussian prior. A 2 x 2 array is
            read as pairs per dimension, ``[[lo0, hi0], [lo1, hi1]]``; give 2-D lower/upper
            vectors as ``scipy.optimize.Bounds(lower, upper)``.
        budget: Number of evaluations.
        method: A registered optimiser name (see :func:`lap3.available_methods`) or an
            :class:`~lap3.Optimizer` instance.
        seed: Seed; the same seed gives the same result.
        dim, x0, sigma0: See ``bounds``.
        vectorized: Whether ``fun`` takes a batch.
        batch_size: Candidates per ask (q); default: the optimiser's own preference.
        executor: A ``concurrent.futures.Executor`` that evaluates candidates in parallel.
        asynchronous: With ``executor``: keep ``batch_size`` single evaluations in flight and
            ask a new candidate as soon as the oldest one is told (results are told in
            submission order, so the run is the same whatever the worker timing), instead of
            waiting for whole batches.
        chunk_size: With ``executor`` and ``vectorized=True``: candidates per executor task
            (default 1). A batch of q is sent as ceil(q / chunk_size) calls of ``fun`` on row
            blocks, so a vectorised simulator keeps its batching on each worker; results are the
            same for any chunk size. Asynchronous mode always sends single candidates.
        callback: Called with a partial result after every batch; return False to stop early.
        progress: Show a progress bar.
        **options: Options of the method (e.g. ``cp=1.0``, ``leaf_size=20`` for LaP3).

    Returns:
        A ``scipy.optimize.OptimizeResult`` with ``x``, ``fun``, ``nfev``, ``nit``, ``success``,
        ``message``, ``history`` (:class:`History`), ``optimizer`` and ``wall_time``.
        ``success`` is False when no evaluation returned a finite value (NaN and +inf rank
        worst, so such a search ran blind); ``message`` says so.

    Raises:
        ValueError: on bad bounds, budget, method or options.
        TypeError: on arguments of the wrong type (e.g. ``method=None``, ``sigma0="abc"``).
        ObjectiveError: when ``fun`` raises or returns something unusable (None, complex or
            non-numeric values, wrong shapes, NaN/inf features, features of a changing width);
            its ``result`` keeps every evaluation made.
    """
    return _minimize(fun, bounds, budget, method, seed, 1.0, dim=dim, x0=x0, sigma0=sigma0,
                     vectorized=vectorized, batch_size=batch_size, executor=executor,
                     asynchronous=asynchronous, chunk_size=chunk_size, callback=callback,
                     progress=progress, **options)


def _minimize(
    fun: Callable[..., Any], bounds: Any, budget: int, method: str | Optimizer,
    seed: int | None, _sign: float, *, dim: int | None = None, x0: ArrayLike | None = None,
    sigma0: float | None = None, vectorized: bool = False, batch_size: int | None = None,
    executor: Executor | None = None, asynchronous: bool = False, chunk_size: int | None = None,
    callback: Callback | None = None, progress: bool = False, **options: Any,
) -> OptimizeResult:
    """The loop of :func:`minimize`, telling ``_sign * fun`` (-1 for :func:`maximize`)."""
    for flag, v in (("vectorized", vectorized), ("asynchronous", asynchronous),
                    ("progress", progress)):
        check_bool(flag, v)
    if isinstance(budget, bool) or not isinstance(budget, int | np.integer) or budget < 1:
        raise ValueError(f"budget: expected a positive integer number of evaluations, got {budget!r}")
    if not callable(fun):
        raise TypeError(f"fun: expected a callable, got {type(fun).__name__}")
    if isinstance(method, Optimizer):
        opt = method
        same_space = isinstance(bounds, Space) and bounds == opt.space
        given = [k for k, v in (("seed", seed), ("bounds", None if same_space else bounds), ("dim", dim),
                                ("x0", x0), ("sigma0", sigma0)) if v is not None] + sorted(options)
        if given:
            raise ValueError(f"{', '.join(given)}: the optimiser instance already has its space, "
                             "seed and options; pass them to its constructor instead")
    else:
        space: Space = as_space(bounds, dim=dim, x0=x0, sigma0=sigma0)
        opt = make_optimizer(method, space, seed=seed, **with_budget_hint(method, options, int(budget)))
    if batch_size is not None and (isinstance(batch_size, bool)
                                   or not isinstance(batch_size, int | np.integer) or batch_size < 1):
        raise ValueError(f"batch_size: expected a positive integer, got {batch_size!r}")
    q = int(batch_size) if batch_size is not None else opt.batch_hint
    if chunk_size is not None and (isinstance(chunk_size, bool)
                                   or not isinstance(chunk_size, int | np.integer) or chunk_size < 1):
        raise ValueError(f"chunk_size: expected a positive integer, got {chunk_size!r}")
    chunk = int(chunk_size) if chunk_size is not None else 1
    maximize = _sign < 0
    t0 = time.perf_counter()
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=int(budget), desc=opt.name, unit="eval")
    nit = 0
    message = "budget exhausted"
    if asynchronous and executor is None:
        raise ValueError("asynchronous: needs an executor")

    def step(n: int) -> bool:
        nonlocal nit, message
        nit += 1
        if bar is not None:
            bar.update(n)
            bar.set_postfix(best=f"{_sign * opt.best_value:.4g}")
        if callback is not None:
            if callback(_result(opt, nit, t0, "running", True, _sign, maximize)) is False:
                message = "stopped by callback"
                return False
        return True

    def failed(exc: Exception) -> ObjectiveError:
        res = _result(opt, nit, t0, f"objective failed: {exc}", False, _sign, maximize)
        return ObjectiveError(f"objective failed after {opt.n_told} evaluations: {exc}", res)

    try:
        if asynchronous:
            assert executor is not None
            _run_async(opt, fun, vectorized, executor, q, int(budget), _sign, step, failed)
        while not asynchronous and opt.n_told < budget:
            n = min(q, int(budget) - opt.n_told)
            X = opt.ask(n)
            try:
                vals, feats = _evaluate(fun, X, vectorized, executor, chunk)
                opt.check_tell(X, vals, feats)  # NaN or re-sized features: keep the result
            except Exception as exc:
                raise failed(exc) from exc
            opt.tell(X, _sign * vals, feats)
            if not step(n):
                break
    finally:
        if bar is not None:
            bar.close()
    if opt.n_told and not np.isfinite(opt.store.values).any():
        # NaN and inf rank worst (or -inf best), so the search ran blind: say so
        return _result(opt, nit, t0, f"{message}, but no evaluation returned a finite value",
                       False, _sign, maximize)
    return _result(opt, nit, t0, message, True, _sign, maximize)


def maximize(fun: Callable[..., Any], bounds: Any = None, budget: int = 1000,
             method: str | Optimizer = "lap3", seed: int | None = None,
             **kwargs: Any) -> OptimizeResult:
    """Maximise ``fun`` (e.g. a planning return). Same arguments as :func:`minimize`.

    The optimiser is told ``-fun``; the result's ``fun`` and ``history.values`` are in the
    caller's sign (the maximum found and the returns as evaluated).
    """
    return _minimize(fun, bounds, budget, method, seed, -1.0, **kwargs)
