"""A read-only view of a LaP3 optimiser's current partition, for pictures, diagnostics and users.

Other modules read the partition through this view instead of the optimiser's private fields.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from lap3.partition.tree import Node, PartitionTree

if TYPE_CHECKING:
    from lap3.latents.base import LatentMap
    from lap3.space import Space
    from lap3.store import SampleStore


@dataclass(frozen=True)
class PartitionView:
    """The partition as of the last rebuild (Algorithm 2) and the last MCTS walk.

    Attributes:
        tree: The (lazily expanded) partition tree; its samples are the rows below.
        latent_map: The fitted latent map s(.) the tree was built on.
        rows: Store row (``opt.store``) of each tree sample, in tree order (read-only array).
        last_path: The nodes of the last walk, root first (empty before the first walk).
        epoch: Rebuild counter (1 after the first rebuild).
    """

    tree: PartitionTree
    latent_map: LatentMap
    rows: NDArray[np.intp]
    last_path: tuple[Node, ...]
    epoch: int

    def leaves(self, expand: bool = True) -> list[Node]:
        """Leaves of the fully built tree (``expand=True``, breadth first) or of the current
        frontier (depth first). Expanding is deterministic per node and does not change later asks."""
        if expand:
            return list(self.tree.build_all())
        out: list[Node] = []
        stack = [self.tree.root]
        while stack:
            node = stack.pop()
            if node.children is None:
                out.append(node)
            else:
                stack.extend(reversed(node.children))
        return out

    def leaf_rows(self, node: Node) -> NDArray[np.intp]:
        """Store rows of the samples of ``node`` at the last rebuild."""
        return self.rows[node.indices]


@runtime_checkable
class Partitioned(Protocol):
    """An optimiser that keeps a partition (LaP3, LaMCTS)."""

    dim: int
    space: Space
    store: SampleStore

    @property
    def partition(self) -> PartitionView | None:
        """The current partition, None before the first rebuild."""
