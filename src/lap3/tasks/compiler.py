"""Compiler phase ordering as a planning task (appendix H.2, tables 8, 14, 18; docs/tasks.md §10).

A plan is a 45 x 46 matrix of logits; position t applies the pass ``argmax`` of row t (the
paper's encoding of discrete actions, as on MiniGrid), so that every continuous optimiser
searches the same space. The return of a plan is the paper's reward, the reduction of the
program's executed instructions from its unoptimised (-O0) count, in units of that count:
``(n_O0 - n) / n_O0``, maximised (one scale for every program, so that one Cp serves all); a
sequence that breaks the program scores the worst, ``1 - FAIL_FACTOR``
(:data:`lap3.envs.compiler.environment.FAIL_FACTOR`).

The features returned with the returns, LaP3's partition latent (``latent="features"``), are
AutoPhase-style counts of the optimised IR (:mod:`lap3.envs.compiler.features`) divided by the
unoptimised program's instruction count; ``latent="none"`` returns none (LaP3 then partitions
on the logits: the "-nolatent" row of table 18).

Tasks are named ``compiler-<program>`` (``compiler-sha``, ...). The environment is deterministic:
trials differ only by the optimiser's seed.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from lap3.envs.compiler.passes import N_PASSES, TRAJECTORY_LENGTH, flags
from lap3.space import FloatArray, as_sequences
from lap3.tasks.base import GaussianPlan

PREFIX = "compiler-"
LATENTS = ("features", "none")
SIGMA_INIT = 1.0
"""Prior standard deviation of every logit."""
BUDGET = 50
"""Sequences evaluated per run (appendix H.2: 50 trajectory queries)."""


@dataclass(eq=False)
class CompilerObjective(GaussianPlan):
    """One program's phase-ordering problem as a planning task and a batched objective.

    Attributes:
        program: One of :data:`lap3.envs.compiler.environment.PROGRAMS`.
        latent: ``"features"`` (IR feature counts) or ``"none"``.
        workers: Sequences of a batch evaluated at a time (each in its own processes).
        cache_dir: The evaluation cache (True: the default directory; None: memory only).
        timeout_s: Limit of each step of an evaluation.
    """

    family: ClassVar[str] = "compiler"

    program: str
    latent: str = "features"
    workers: int = 1
    cache_dir: Any = True
    timeout_s: float = 20.0
    sigma0: float = SIGMA_INIT
    horizon: int = field(init=False, default=TRAJECTORY_LENGTH)
    action_dim: int = field(init=False, default=N_PASSES)
    vectorized: bool = field(init=False, default=True)
    optimum: float | None = field(init=False, default=None)
    default_budget: int = field(init=False, default=BUDGET)
    default_batch: int = field(init=False, default=2)
    _env: Any = field(init=False, repr=False, default=None)

    def __post_init__(self) -> None:
        from lap3.envs.compiler.environment import HELD_OUT, PROGRAMS

        if self.program not in PROGRAMS + HELD_OUT:
            raise ValueError(f"program: unknown program {self.program!r}; "
                             f"choose from {', '.join(PROGRAMS + HELD_OUT)}")
        if self.latent not in LATENTS:
            raise ValueError(f"latent: expected one of {', '.join(LATENTS)}, got {self.latent!r}")
        if int(self.workers) < 1:
            raise ValueError(f"workers: expected a positive integer, got {self.workers!r}")
        _ = self.env  # builds the program once; raises ToolchainError without the toolchain

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state["_env"] = None  # rebuilt in a worker process (its caches are per process and disk)
        return state

    @property
    def env(self) -> Any:
        """The :class:`~lap3.envs.compiler.environment.CompilerEnv` of the program."""
        if self._env is None:
            from lap3.envs.compiler.environment import CompilerEnv

            self._env = CompilerEnv(self.program, cache_dir=self.cache_dir, timeout_s=self.timeout_s)
        return self._env

    @property
    def partition_latent(self) -> str:
        """The LaP3 ``latent`` option: ``"features"``, or ``"x"`` for ``latent="none"``."""
        return "x" if self.latent == "none" else "features"

    def initial_state(self) -> None:
        """Every sequence starts from the unoptimised program."""
        return None

    def actions(self, plans: Any) -> np.ndarray:
        """Pass indices (B, 45) of plans (B, 45, 46) or flattened (B, 2070)."""
        logits = as_sequences(plans, self.horizon, self.action_dim)
        return np.argmax(logits, axis=2)

    def _features(self, evs: list[Any]) -> FloatArray:
        from lap3.envs.compiler.features import N_FEATURES, normalise

        ref = float(self.env.o0.ir_instructions)
        rows = [normalise(np.asarray(e.counts, float), ref) if e.counts else np.zeros(N_FEATURES)
                for e in evs]
        return np.asarray(rows, dtype=float).reshape(len(evs), N_FEATURES)

    def evaluate(self, state: Any, action_seqs: Any) -> tuple[FloatArray, FloatArray | None]:
        """Returns (B,) (the fraction of -O0's instructions saved) and features (B, k) or None."""
        evs = self.env.evaluate_many(self.actions(action_seqs).tolist(), workers=int(self.workers))
        returns = np.array([self.reward(e.cost) for e in evs], dtype=float)
        return returns, (None if self.latent == "none" else self._features(evs))

    def reward(self, cost: float) -> float:
        """``(n_O0 - cost) / n_O0``: the fraction of the unoptimised count saved."""
        o0 = float(self.env.o0.cost)
        return (o0 - float(cost)) / o0

    def __call__(self, X: Any) -> tuple[FloatArray, FloatArray | None]:
        """Returns (and features) of candidates X (B, 2070)."""
        return self.evaluate(None, X)

    def outcome(self, plan: Any) -> dict[str, float]:
        """The executed plan's metrics: ``success`` (at or below -O3's count), ``return``,
        ``instructions``, ``ratio_o3``, ``ratio_o0``, ``ir_instructions``, ``ok``."""
        seq = self.actions(as_sequences(plan, self.horizon, self.action_dim)[:1])[0]
        ev = self.env.evaluate(seq.tolist())
        o0, o3 = self.env.o0.cost, self.env.o3.cost
        return {"success": float(ev.ok and ev.cost <= o3), "return": self.reward(ev.cost),
                "instructions": float(ev.cost), "ratio_o3": float(ev.cost / o3),
                "ratio_o0": float(ev.cost / o0), "ir_instructions": float(ev.ir_instructions),
                "ok": float(ev.ok)}

    def describe(self, plan: Any) -> str:
        """A few lines for the user: the pass sequence and its count against -O0 and -O3."""
        seq = self.actions(as_sequences(plan, self.horizon, self.action_dim)[:1])[0].tolist()
        ev = self.env.evaluate(seq)
        o0, o3 = self.env.o0, self.env.o3
        status = "ok" if ev.ok else f"FAILED: {ev.reason}"
        return "\n".join([
            f"program {self.program}: {status}",
            f"  executed instructions: {ev.cost:,.0f} (-O0 {o0.cost:,.0f}, -O3 {o3.cost:,.0f}; "
            f"{ev.cost / o3.cost:.3f} x -O3)",
            f"  IR instructions: {ev.ir_instructions} (-O0 {o0.ir_instructions}, -O3 {o3.ir_instructions})",
            f"  passes: {' '.join(flags(seq))}"])

    def save_plan(self, plan: Any, path: str | Path) -> Path:
        """Write the plan's pass sequence (AutoPhase flags, one line) to ``path``."""
        seq = self.actions(as_sequences(plan, self.horizon, self.action_dim)[:1])[0].tolist()
        p = Path(path)
        p.write_text(" ".join(flags(seq)) + "\n")
        return p


def compiler_task_names() -> list[str]:
    """``compiler-<program>`` for the nine programs and the held-out one (the toolchain is
    checked when a task is built)."""
    from lap3.envs.compiler.environment import HELD_OUT, PROGRAMS

    return [PREFIX + p for p in PROGRAMS + HELD_OUT]


def make_compiler_task(name: str, **kwargs: Any) -> CompilerObjective:
    """Build ``compiler-<program>`` (kwargs: :class:`CompilerObjective`'s options)."""
    if not name.startswith(PREFIX):
        raise ValueError(f"task: expected compiler-<program>, got {name!r}")
    return CompilerObjective(program=name[len(PREFIX):], **kwargs)
