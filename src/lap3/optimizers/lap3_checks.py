"""Validation of :class:`lap3.optimizers.lap3.LaP3Config`: each field's type, range and name,
with an error that names the field (docs/algorithm.md)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from lap3._checks import check_config_fields
from lap3.latents import available_latents, is_latent_name
from lap3.optimizers.polish import POLISH_AFTER, POLISH_COVARIANCE
from lap3.partition.tree import SPLIT_POLICIES
from lap3.samplers.categorical import SCHEDULES
from lap3.samplers.cma_stream import BOUNDARIES
from lap3.samplers.cmaes import RESTARTS, WARM_STARTS
from lap3.samplers.turbo import FITS

if TYPE_CHECKING:
    from lap3.optimizers.lap3 import LaP3Config

SAMPLERS = ("cmaes", "uniform", "turbo", "categorical")
"""The inner samplers of LaP3Config.sampler."""


def check_lap3_config(cfg: LaP3Config) -> None:
    """Raise ValueError naming the first invalid field of ``cfg`` (numpy scalars become Python)."""
    check_config_fields(cfg)  # types; numpy scalars -> Python
    def pos_int(name: str, low: int = 1) -> None:
        v = getattr(cfg, name)
        if isinstance(v, bool) or not isinstance(v, int) or v < low:
            raise ValueError(f"{name}: expected an integer >= {low}, got {v!r}")

    for name, low in (("n_init", 1), ("leaf_size", 4), ("repartition_every", 1),
                      ("top_k", 1), ("parents", 1), ("max_streams", 1), ("turbo_batch", 1),
                      ("max_depth", 1),
                      ("kmeans_restarts", 1), ("tree_max_samples", 16),
                      ("flow_layers", 1), ("flow_hidden", 1), ("flow_steps", 0),
                      ("flow_max_samples", 2), ("novelty_k", 1)):
        pos_int(name, low)
    if cfg.stall is not None:  # None: 10 D (STALL_PER_DIM)
        pos_int("stall", 0)
    for name in ("cp", "repartition_growth", "sigma_min", "value_weight", "novelty"):
        v = getattr(cfg, name)
        if not (isinstance(v, int | float) and np.isfinite(v) and v >= 0):
            raise ValueError(f"{name}: expected a finite number >= 0, got {v!r}")
    if cfg.polish is not None and not (isinstance(cfg.polish, int | float) and 0 <= cfg.polish < 1):
        raise ValueError(f"polish: expected a budget share in [0, 1) or None, got {cfg.polish!r}")
    if cfg.budget_hint is not None:
        pos_int("budget_hint", 1)
    for name in ("crossover", "shift", "suffix"):
        v = getattr(cfg, name)
        if not (isinstance(v, int | float) and 0 <= v <= 1):
            raise ValueError(f"{name}: expected a probability in [0, 1], got {v!r}")
    for name in ("sigma_mult", "svm_c", "mutation_rate"):
        v = getattr(cfg, name)
        if not (isinstance(v, int | float) and np.isfinite(v) and v > 0):
            raise ValueError(f"{name}: expected a finite number > 0, got {v!r}")
    if cfg.ucb not in ("sqrt", "log"):
        raise ValueError(f"ucb: expected 'sqrt' or 'log', got {cfg.ucb!r}")
    if cfg.node_value not in ("max", "mean"):
        raise ValueError(f"node_value: expected 'max' or 'mean', got {cfg.node_value!r}")
    pos_int("turbo_restart_design", 0)
    for name, allowed in (("sampler", SAMPLERS), ("mutation_schedule", SCHEDULES),
                          ("turbo_fit", FITS), ("warm_start", WARM_STARTS),
                          ("restart", RESTARTS), ("boundary", BOUNDARIES),
                          ("polish_after", POLISH_AFTER), ("polish_covariance", POLISH_COVARIANCE)):
        if getattr(cfg, name) not in allowed:
            raise ValueError(f"{name}: expected one of {', '.join(map(repr, allowed))}, got "
                             f"{getattr(cfg, name)!r}")
    if (cfg.sampler == "categorical") != (cfg.categories is not None):
        raise ValueError(f"categories: give it (choices per position) with sampler='categorical' "
                         f"only; got sampler={cfg.sampler!r}, categories={cfg.categories!r}")
    if cfg.categories is not None:
        pos_int("categories", 2)
    if not is_latent_name(cfg.latent):
        raise ValueError(f"latent: unknown {cfg.latent!r}; choose from {', '.join(available_latents())}")
    if cfg.sampling_latent not in ("none", "realnvp"):
        raise ValueError("sampling_latent: expected 'none' or 'realnvp', got "
                         f"{cfg.sampling_latent!r}")
    if cfg.popsize is not None:
        pos_int("popsize", 2)
    if cfg.svm_max_samples is not None:
        pos_int("svm_max_samples", 8)
    if cfg.max_leaves is not None:
        pos_int("max_leaves", 1)
    if not (isinstance(cfg.noise_beta, int | float) and 0.0 <= cfg.noise_beta <= 4.0):
        raise ValueError(f"noise_beta: expected a number in [0, 4], got {cfg.noise_beta!r}")
    if cfg.noise_beta and cfg.sampler != "cmaes":
        raise ValueError(f"noise_beta: colours the 'cmaes' sampler's warm starts; sampler="
                         f"{cfg.sampler!r} draws its own candidates (use noise_beta=0)")
    if cfg.horizon is not None:
        pos_int("horizon", 1)
    if cfg.split_policy not in SPLIT_POLICIES:
        raise ValueError(f"split_policy: expected one of {', '.join(SPLIT_POLICIES)}, got "
                         f"{cfg.split_policy!r}")
    if cfg.split_policy != "breadth" and cfg.max_leaves is None:
        raise ValueError(f"split_policy: {cfg.split_policy!r} needs max_leaves (without a "
                         "leaf budget every qualifying node is split, in any order)")
    if cfg.batch not in ("leaf", "ucb"):
        raise ValueError(f"batch: expected 'leaf' or 'ucb', got {cfg.batch!r}")
    if cfg.restrict_to_region and cfg.sampler == "cmaes" and cfg.persist:
        raise ValueError("restrict_to_region: needs persist=False with the cmaes sampler")
