"""The inner-sampler protocol: propose candidates inside the leaf the MCTS walk selected.

One protocol (:class:`InnerSampler`) so that CMA-ES, uniform/Sobol and, later, TuRBO plug into
the same loop. A sampler sees a :class:`LeafContext` and returns candidates plus opaque tokens;
it is told each candidate's value through the same tokens.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from lap3.space import FloatArray, Space

RegionTest = Callable[[FloatArray], NDArray[np.bool_]]


@dataclass
class LeafContext:
    """What a sampler knows about the selected leaf.

    Attributes:
        key: Identifies the leaf within the current tree (its path).
        epoch: Tree rebuild counter.
        indices: Store rows of the leaf's samples.
        X: The leaf's points, shape (m, D).
        utility: Their utilities (higher is better), shape (m,).
        region: Tests whether candidate points lie in the leaf's region, or None when the
            latent is not computable from x (LaP3 on rollout features).
        holds_best: Whether the leaf held the best sample when the tree was built.
        partial: Whether the ask also holds initial-design points, so that the sampler fills
            only part of a batch (a persistent CMA-ES run is not started on such a share: its
            population would be sized to the share, not to the batch).
    """

    key: tuple[int, ...]
    epoch: int
    indices: NDArray[np.intp]
    X: FloatArray
    utility: FloatArray
    region: RegionTest | None
    holds_best: bool = False
    partial: bool = False


class InnerSampler(Protocol):
    """Protocol of an inner solver."""

    def propose(self, ctx: LeafContext, n: int) -> tuple[FloatArray, list[Any]]:
        """``n`` candidates for the leaf and one token per candidate."""

    def observe(self, tokens: list[Any], values: FloatArray, indices: NDArray[np.intp]) -> None:
        """Values (minimised, finite) of earlier candidates, with their store rows."""

    def on_rebuild(self) -> None:
        """Called after the tree is rebuilt."""



def _in_region(region: RegionTest | None, space: Space, n: int,
               draw: Callable[[int, float], FloatArray], tries: int) -> FloatArray:
    """Rejection sampling into the region (LaMCTS's restriction).

    ``draw(m, shrink)`` proposes m points with its spread scaled by ``shrink``; each round that
    hits too few points halves the spread, so small regions in high dimension are still found
    in a few rounds instead of by thousands of rejected draws.
    """
    if region is None:
        return space.clip(draw(n, 1.0))
    got: list[FloatArray] = []
    have = 0
    shrink = 1.0
    last = None
    for _ in range(tries):
        C = space.clip(draw(max(8 * n, 64), shrink))
        last = C
        ok = C[region(C)]
        if ok.size:
            got.append(ok)
            have += ok.shape[0]
        if have >= n:
            return np.concatenate(got)[:n]
        shrink *= 0.5
    # Region too small to hit: keep what was found, complete with the last (tightest) draws.
    assert last is not None
    return np.concatenate([*got, last])[:n]
