"""nevergrad's optimisers behind lap3's ask/tell (the peer a user would reach for; docs/protocol.md).

``method="nevergrad"`` runs any optimiser of nevergrad's registry (``NGOpt`` by default, its
algorithm selector) on the space. With ``choices=k`` the D coordinates are D/k categorical
variables of k values each, ``ng.p.Choice(range(k), repetitions=D/k)``: the encoding of a
discrete plan whose every step is the argmax of k logits (the compiler task's 45 passes of
46, appendix H.2), so that nevergrad searches the categorical space itself and each asked
point is the one-hot logit matrix of its choices. Without ``choices`` the space is a real
array (bounded by a box, or with the prior's spread as nevergrad's mutation scale).

nevergrad is an optional extra (``pip install lap3[bench]``); its random state is seeded from
the optimiser's generator, so a seed gives the same run.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from lap3._checks import check_config_fields
from lap3.base import IntArray, Optimizer
from lap3.space import FloatArray


@dataclass(frozen=True)
class NevergradConfig:
    """Options of :class:`Nevergrad`.

    Attributes:
        optimizer: A name of ``nevergrad.optimizers.registry`` (e.g. ``"NGOpt"``,
            ``"DiscreteOnePlusOne"``, ``"CMA"``).
        choices: Categorical encoding with this many values per variable (D must be a multiple).
        budget_hint: The evaluation budget, which NGOpt uses to choose its algorithm
            (:func:`lap3.minimize` and the planner pass theirs; None: 100 x D, a guess).
        num_workers: Candidates nevergrad may have in flight (None: the size of the first ask,
            i.e. the batch size).
    """

    optimizer: str = "NGOpt"
    choices: int | None = None
    budget_hint: int | None = None
    num_workers: int | None = None

    def __post_init__(self) -> None:
        check_config_fields(self)
        if self.choices is not None and self.choices < 2:
            raise ValueError(f"choices: expected an integer >= 2 or None, got {self.choices!r}")
        if self.budget_hint is not None and self.budget_hint < 1:
            raise ValueError(f"budget_hint: expected a positive integer or None, got {self.budget_hint!r}")
        if self.num_workers is not None and self.num_workers < 1:
            raise ValueError(f"num_workers: expected a positive integer, got {self.num_workers!r}")


def _nevergrad() -> Any:
    try:
        import nevergrad as ng
    except ImportError as exc:
        raise ImportError("method nevergrad needs the nevergrad package: "
                          "pip install 'lap3[bench]' (or pip install nevergrad)") from exc
    return ng


class Nevergrad(Optimizer):
    """A nevergrad optimiser asked and told through lap3's protocol (minimisation)."""

    name = "nevergrad"
    Config = NevergradConfig
    config: NevergradConfig

    def _setup(self) -> None:
        ng = _nevergrad()
        cfg, sp = self.config, self.space
        if cfg.optimizer not in ng.optimizers.registry:
            raise ValueError(f"optimizer: {cfg.optimizer!r} is not in nevergrad's registry "
                             "(e.g. NGOpt, DiscreteOnePlusOne, CMA, OnePlusOne)")
        if cfg.choices is not None:
            if sp.dim % cfg.choices:
                raise ValueError(f"choices: {cfg.choices} does not divide the space's {sp.dim} coordinates")
            param: Any = ng.p.Choice(list(range(cfg.choices)), repetitions=sp.dim // cfg.choices,
                                     deterministic=True)  # the argmax of its weights
        elif sp.lower is not None and sp.upper is not None:
            # nevergrad searches [0, 1]^D and lap3 maps it onto the box (any box: nevergrad's
            # own bound transforms fail on boxes as wide as 1e200).
            init = np.clip((np.asarray(sp.x0, float) - sp.lower) / sp.width, 0.0, 1.0)
            param = ng.p.Array(init=init).set_bounds(0.0, 1.0)
        else:
            param = ng.p.Array(init=np.asarray(sp.x0, float)).set_mutation(sigma=float(sp.sigma0))
        param.random_state = np.random.RandomState(int(self.child_rng(0).integers(2**31 - 1)))
        self._param = param
        self._opt: Any = None  # made at the first ask (num_workers=None: that ask's size)
        self._workers = 1
        self._early: list[tuple[Any, float]] = []
        self._cands: dict[int, Any] = {}

    def _optimizer(self, n: int) -> Any:
        if self._opt is None:
            ng = _nevergrad()
            cfg = self.config
            self._workers = cfg.num_workers or max(1, n)
            self._opt = ng.optimizers.registry[cfg.optimizer](
                parametrization=self._param, budget=cfg.budget_hint or 100 * self.space.dim,
                num_workers=self._workers)
            for value, loss in self._early:  # points told before the first ask
                self._opt.tell(self._param.spawn_child(new_value=value), loss)
            self._early.clear()
        return self._opt

    def _encode(self, value: Any) -> FloatArray:
        if self.config.choices is None:
            u = np.asarray(value, dtype=float).reshape(-1)
            sp = self.space
            if sp.lower is None or sp.upper is None:
                return u
            return np.clip(sp.lower + u * sp.width, sp.lower, sp.upper)
        k = self.config.choices
        idx = np.asarray(value, dtype=np.intp)
        out = np.zeros((idx.size, k))
        out[np.arange(idx.size), idx] = 1.0
        return out.reshape(-1)

    def _decode(self, x: FloatArray) -> Any:
        if self.config.choices is None:
            sp = self.space
            if sp.lower is None or sp.upper is None:
                return np.asarray(x, dtype=float)
            return np.clip((np.asarray(x, float) - sp.lower) / sp.width, 0.0, 1.0)
        return tuple(int(i) for i in np.argmax(x.reshape(-1, self.config.choices), axis=1))

    def _ask(self, n: int, tickets: IntArray) -> FloatArray:
        rows = []
        opt = self._optimizer(n)
        for t in tickets:
            cand = None
            if len(self._cands) < self._workers:
                try:
                    cand = opt.ask()
                except AssertionError:  # the algorithm nevergrad chose has nothing to propose
                    cand = None
            if cand is None:
                # More candidates in flight than nevergrad was set up for (its sequential
                # algorithms would block waiting for a tell): a draw from the parametrization,
                # told back as a point it did not ask.
                rows.append(self._encode(self._param.sample().value))
                continue
            self._cands[int(t)] = cand
            rows.append(self._encode(cand.value))
        return np.asarray(rows, dtype=float).reshape(n, self.space.dim)

    def _tell(self, X: FloatArray, values: FloatArray, features: FloatArray | None,
              tickets: IntArray, indices: IntArray) -> None:
        for x, v, t in zip(X, values, tickets, strict=True):
            cand = self._cands.pop(int(t), None) if t >= 0 else None
            if cand is None:  # a point nevergrad did not propose (e.g. a user's initial guess)
                if self._opt is None:  # kept until the first ask sets nevergrad up
                    self._early.append((self._decode(x), float(v)))
                    continue
                cand = self._param.spawn_child(new_value=self._decode(x))
            self._opt.tell(cand, float(v))
