"""OpenTuner (Ansel et al., PACT 2014) behind lap3's ask/tell: the compiler baseline of appendix H.2.

``method="opentuner"`` runs OpenTuner's default ensemble (an AUC bandit over differential
evolution, greedy mutation and Nelder-Mead, ``AUCBanditMetaTechniqueA``) through its
``TuningRunManager`` API, with an in-memory results database. With ``choices=k`` the D
coordinates are D/k categorical variables (``EnumParameter`` of k values: the compiler task's
45 passes of 46), each asked point being the one-hot logit matrix of its choices; without, each
coordinate is a ``FloatParameter`` over the box (an unbounded space: the prior's x0 ± 3 sigma0).

OpenTuner draws from Python's and NumPy's global generators: lap3 keeps their states of its
own (seeded from the optimiser's generator) and swaps them in only around OpenTuner's calls,
so a seed gives the same run and the caller's global generators are left as they were.
OpenTuner is an optional extra (``pip install lap3[bench]``).
"""

from __future__ import annotations

import contextlib
import logging
import random
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from lap3._checks import check_config_fields
from lap3.base import IntArray, Optimizer
from lap3.space import FloatArray


@dataclass(frozen=True)
class OpenTunerConfig:
    """Options of :class:`OpenTuner`.

    Attributes:
        choices: Categorical encoding with this many values per variable (D must be a multiple).
        technique: An OpenTuner technique name (``"AUCBanditMetaTechniqueA"``, its default).
    """

    choices: int | None = None
    technique: str = "AUCBanditMetaTechniqueA"

    def __post_init__(self) -> None:
        check_config_fields(self)
        if self.choices is not None and self.choices < 2:
            raise ValueError(f"choices: expected an integer >= 2 or None, got {self.choices!r}")


def _opentuner() -> Any:
    try:
        import opentuner
    except ImportError as exc:
        raise ImportError("method opentuner needs the opentuner package: "
                          "pip install 'lap3[bench]' (or pip install opentuner)") from exc
    import opentuner.tuningrunmain as main

    # OpenTuner would set up the root logger (console, and a file opentuner.log in the working
    # directory) when a run starts, and replaces logging.Formatter when imported: undo both.
    main.init_logging = lambda: None
    logging.Formatter = getattr(main, "_OldFormatter", logging.Formatter)  # type: ignore[misc]
    logging.getLogger("opentuner").setLevel(logging.ERROR)  # its progress notes
    return opentuner


class OpenTuner(Optimizer):
    """An OpenTuner tuning run asked and told through lap3's protocol (minimisation)."""

    name = "opentuner"
    Config = OpenTunerConfig
    config: OpenTunerConfig

    def _setup(self) -> None:
        ot = _opentuner()
        from opentuner import ConfigurationManipulator, EnumParameter, FloatParameter
        from opentuner.api import TuningRunManager
        from opentuner.measurement.interface import DefaultMeasurementInterface

        cfg, sp = self.config, self.space
        seed = int(self.child_rng(0).integers(2**31 - 1))
        rs = random.Random(seed)
        self._py_state = rs.getstate()
        self._np_state = np.random.RandomState(seed).get_state()
        manip = ConfigurationManipulator()
        if cfg.choices is not None:
            if sp.dim % cfg.choices:
                raise ValueError(f"choices: {cfg.choices} does not divide the space's {sp.dim} coordinates")
            self._names = [f"x{i}" for i in range(sp.dim // cfg.choices)]
            for n in self._names:
                manip.add_parameter(EnumParameter(n, list(range(cfg.choices))))
        else:
            lower, upper = sp.lower, sp.upper
            if lower is None or upper is None:  # the prior's x0 +- 3 sigma0
                lower, upper = sp.x0 - 3.0 * sp.sigma0, sp.x0 + 3.0 * sp.sigma0
            self._names = [f"x{i}" for i in range(sp.dim)]
            for n, lo, hi in zip(self._names, lower, upper, strict=True):
                manip.add_parameter(FloatParameter(n, float(lo), float(hi)))
        args = ot.default_argparser().parse_args([])
        args.database = "sqlite://"  # in memory
        args.technique = [cfg.technique]
        with self._globals():
            interface = DefaultMeasurementInterface(args=args, manipulator=manip, project_name="lap3",
                                                    program_name="lap3", program_version="0")
            self._api = TuningRunManager(interface, args)
        self._cands: dict[int, Any] = {}

    @contextlib.contextmanager
    def _globals(self) -> Iterator[None]:
        """Swap in OpenTuner's own states of Python's and NumPy's global generators (and keep
        its database layer's warnings to itself)."""
        py, npy = random.getstate(), np.random.get_state()  # noqa: NPY002 (OpenTuner uses them)
        random.setstate(self._py_state)
        np.random.set_state(self._np_state)  # noqa: NPY002
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                yield
        finally:
            self._py_state, self._np_state = random.getstate(), np.random.get_state()  # noqa: NPY002
            random.setstate(py)
            np.random.set_state(npy)  # noqa: NPY002

    def _encode(self, data: dict[str, Any]) -> FloatArray:
        vals = np.array([data[n] for n in self._names], dtype=float)
        if self.config.choices is None:
            return vals
        out = np.zeros((len(self._names), self.config.choices))
        out[np.arange(len(self._names)), vals.astype(np.intp)] = 1.0
        return out.reshape(-1)

    def _ask(self, n: int, tickets: IntArray) -> FloatArray:
        rows = []
        with self._globals():
            for t in tickets:
                dr = None
                for _ in range(100):  # None: OpenTuner has nothing new to propose right now
                    dr = self._api.get_next_desired_result()
                    if dr is not None:
                        break
                if dr is None:
                    raise RuntimeError("method opentuner: OpenTuner proposed no configuration")
                self._cands[int(t)] = dr
                rows.append(self._encode(dr.configuration.data))
        return np.asarray(rows, dtype=float).reshape(n, self.space.dim)

    def _tell(self, X: FloatArray, values: FloatArray, features: FloatArray | None,
              tickets: IntArray, indices: IntArray) -> None:
        from opentuner import Result

        with self._globals():
            for v, t in zip(values, tickets, strict=True):
                dr = self._cands.pop(int(t), None)
                if dr is not None:  # a point OpenTuner did not propose is not told to it
                    self._api.report_result(dr, Result(time=float(v)))
