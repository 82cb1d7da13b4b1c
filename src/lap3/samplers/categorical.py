"""Mutation and crossover of the leaf's best plans over categorical positions (the "categorical"
inner sampler).

For plans that encode a sequence of discrete choices as logits (position t takes the choice
``argmax`` of its row of ``categories`` logits: the compiler passes of appendix H.2, MiniGrid's
actions), CMA-ES moves every logit at once and changes a random number of positions. This
sampler makes the discrete moves of a genetic algorithm inside the selected leaf instead: the
leaf's best plan, with probability ``crossover`` uniformly crossed with another of the leaf's
``top_k`` best, then one position changed and each other with probability (``mutation_rate``
- 1) / (positions - 1), each to a uniformly chosen other choice. A mutated row keeps its logit
values and swaps the old and the new choice's entries, so a candidate stays a draw of the same
prior row by row. Candidates equal to
a sequence the sampler has seen are redrawn (a deterministic objective would waste a query).

With probability ``shift`` the candidate's first change is a shift instead: one position's row
is taken out and put in at another position, and the rows between move up or down by one. For an
ordering problem (compiler passes, where a pass only helps after another has run) this moves a
choice earlier or later without changing the others, which substitutions cannot do.

With probability ``suffix`` the candidate is a continuation instead of a mutation: it keeps the
parent's rows before a uniformly chosen position t and redraws every row from t on (each row's
logits in a random order, so again a draw of the prior). For a plan executed from a fixed start
this restarts exploration from the state the parent reached at step t, as Go-Explore does (Ecoffet
et al., 2021), where point mutations change a long plan only locally.

``schedule="lengler"`` raises the rate early in the run: ``max(mutation_rate, length * 1.54468 *
ln(n) / n)`` positions for the n-th sequence seen (Lengler's schedule for the (1+1) EA, the
mutation of nevergrad's DiscreteLenglerOnePlusOne), from nearly random plans to local moves.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from lap3.samplers.base import LeafContext
from lap3.space import FloatArray, Space

SCHEDULES = ("fixed", "lengler")
LENGLER_ALPHA = 1.54468


class CategoricalSampler:
    """Discrete mutation/crossover of the leaf's best plans (see the module docstring).

    Args:
        space: The search space; its dimension must be a multiple of ``categories``.
        rng: The sampler's random stream.
        categories: Choices per position (logits per row).
        mutation_rate: Expected positions changed per candidate (>= 1: one always is).
        crossover: Probability of crossing the leaf's best with another of its ``top_k`` best.
        shift: Probability that the first change is a shift (see the module docstring).
        top_k: The leaf's best samples that take part.
        tries: Redraws of a candidate that repeats a seen sequence.
        schedule: ``"fixed"`` or ``"lengler"`` (see the module docstring).
        suffix: Probability that a candidate keeps a prefix of the parent and redraws the rest.
    """

    def __init__(self, space: Space, rng: np.random.Generator, categories: int,
                 mutation_rate: float = 2.0, crossover: float = 0.5, top_k: int = 5,
                 tries: int = 32, schedule: str = "fixed", shift: float = 0.0,
                 suffix: float = 0.0) -> None:
        if categories < 2 or space.dim % categories:
            raise ValueError(f"categories: the plan's {space.dim} logits are not rows of "
                             f"{categories} choices (need a divisor of {space.dim}, >= 2)")
        self.space = space
        self.rng = rng
        self.k = int(categories)
        self.length = space.dim // self.k
        self.mutation_rate = min(max(float(mutation_rate), 1.0), float(self.length))
        self.crossover = float(crossover)
        self.shift = float(shift)
        self.suffix = float(suffix)
        self.top_k = int(top_k)
        self.tries = int(tries)
        if schedule not in SCHEDULES:
            raise ValueError(f"mutation_schedule: expected one of {', '.join(SCHEDULES)}, got {schedule!r}")
        self.schedule = schedule
        self._seen: set[bytes] = set()

    def on_rebuild(self) -> None:
        """The seen sequences outlive rebuilds."""

    def sequences(self, X: FloatArray) -> NDArray[np.intp]:
        """Choice indices (m, length) of plans X (m, D)."""
        return np.argmax(np.asarray(X, float).reshape(len(X), self.length, self.k), axis=2)

    def rate(self) -> float:
        """Positions changed per candidate on average, now."""
        r = self.mutation_rate
        n = len(self._seen)
        if self.schedule == "lengler" and n > 1:
            r = max(r, self.length * LENGLER_ALPHA * np.log(n) / n)
        return float(min(r, self.length))

    def shift_rows(self, x: FloatArray, seq: NDArray[np.intp], src: int, dst: int) -> None:
        """Move row ``src`` of (x, seq) to position ``dst`` in place; the rows between move by one."""
        rows = x.reshape(self.length, self.k)
        order = np.delete(np.arange(self.length), src)
        order = np.insert(order, dst, src)
        rows[:] = rows[order]
        seq[:] = seq[order]

    def _mutate(self, x: FloatArray, seq: NDArray[np.intp]) -> None:
        """Change one uniformly chosen position of (x, seq) in place, or with probability
        ``shift`` move one to another position, and change each other position with probability
        (mutation_rate - 1) / (length - 1): mutation_rate changes on average."""
        first = int(self.rng.integers(self.length))
        rate = self.rate()
        extra = (rate - 1.0) / (self.length - 1) if self.length > 1 else 0.0
        more = self.rng.random(self.length) < extra
        if self.shift > 0 and self.length > 1 and self.rng.random() < self.shift:
            dst = int(self.rng.integers(self.length - 1))
            self.shift_rows(x, seq, first, dst + (dst >= first))
        else:
            more[first] = True
        pos = np.flatnonzero(more)
        rows = x.reshape(self.length, self.k)
        for t in pos:
            old = int(seq[t])
            new = int(self.rng.integers(self.k - 1))
            new += new >= old  # uniform over the other choices
            rows[t, old], rows[t, new] = rows[t, new], rows[t, old]
            if rows[t, new] <= rows[t, old]:  # ties (e.g. all-zero rows): make new the argmax
                rows[t, new] = rows[t, old] + 1.0
            seq[t] = new

    def _redraw_suffix(self, x: FloatArray, seq: NDArray[np.intp]) -> None:
        """Redraw rows t.. of (x, seq) in place, t uniform: each row's logits permuted at random."""
        cut = int(self.rng.integers(self.length))
        rows = x.reshape(self.length, self.k)
        rows[cut:] = self.rng.permuted(rows[cut:], axis=1)
        seq[cut:] = np.argmax(rows[cut:], axis=1)

    def propose(self, ctx: LeafContext, n: int) -> tuple[FloatArray, list[Any]]:
        """``n`` candidates bred from the leaf's best samples."""
        X = np.asarray(ctx.X, float)
        S = self.sequences(X)
        self._seen.update(s.tobytes() for s in S)
        order = np.argsort(-np.asarray(ctx.utility, float), kind="stable")[: self.top_k]
        out = np.empty((n, self.space.dim))
        for i in range(n):
            for _ in range(self.tries):
                x = X[order[0]].copy()
                seq = S[order[0]].copy()
                if order.size > 1 and self.rng.random() < self.crossover:
                    j = order[1 + self.rng.integers(order.size - 1)]
                    take = self.rng.random(self.length) < 0.5
                    x.reshape(self.length, self.k)[take] = X[j].reshape(self.length, self.k)[take]
                    seq[take] = S[j][take]
                if self.suffix > 0 and self.rng.random() < self.suffix:
                    self._redraw_suffix(x, seq)
                else:
                    self._mutate(x, seq)
                if seq.tobytes() not in self._seen:
                    break
            self._seen.add(seq.tobytes())
            out[i] = x
        return out, [None] * n

    def observe(self, tokens: list[Any], values: FloatArray, indices: NDArray[np.intp]) -> None:
        """The sampler keeps no statistics of values."""
