"""LaMCTS (Wang et al. 2020), the paper's baseline (appendix G): LaP3 with LaMCTS's settings."""

from __future__ import annotations

from dataclasses import dataclass

from lap3.optimizers.lap3 import LaP3, LaP3Config


@dataclass(frozen=True)
class LaMCTSConfig(LaP3Config):
    """LaMCTS (Wang et al. 2020) as the paper's baseline: mean UCB, partition on x (with the
    value), candidates restricted to the region, a fresh warm-started CMA-ES per selection
    (the appendix's LaMCTS-CMA; the original used TuRBO/BO). Its initial samples, Cp, step
    multiplier and restarts stay at LaP3's black-box defaults of before 2026-12-24; no final
    polish run."""

    node_value: str = "mean"
    latent: str = "x"
    persist: bool = False
    n_init: int = 50
    cp: float = 0.001
    sigma_mult: float = 1.0
    first_from_prior: bool = False
    stall: int | None = 0
    restrict_to_region: bool = True
    repartition_every: int = 20
    polish: float | None = 0.0


class LaMCTS(LaP3):
    """LaMCTS baseline (see :class:`LaMCTSConfig`)."""

    name = "lamcts"
    Config = LaMCTSConfig
