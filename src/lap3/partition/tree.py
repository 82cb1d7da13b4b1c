"""The partition tree of Algorithm 2, built lazily.

The tree is rebuilt from all samples every ``repartition_every`` evaluations (docs/algorithm.md §3). A node
is split only when something needs its children (a selection walk, :meth:`build_all`, a
membership test). Each node's split uses a random stream derived from (seed, rebuild epoch, node
path) alone, so the lazily built tree is exactly the tree a full breadth-first build (Algorithm 2's
queue) would give; only the cost differs: a selection touches one root-to-leaf path instead of
every node.

Splitting policy. Algorithm 2 splits every node holding at least N_thres samples. With a leaf
budget ``max_leaves`` the tree is instead grown eagerly, one split at a time, until it has that
many leaves; ``split_policy`` says which splittable leaf goes next:

* ``"breadth"``: Algorithm 2's queue order (shallowest first), truncated at the budget;
* ``"diluted"``: the most diluted region first (appendix B.5): the leaf with the largest
  c_k at z_k = 0.5 (:func:`lap3.diagnostics.c_k_estimate`, d = the search space's dimension).
  Theorem 1's bound grows with C_good = ||c_k||_d ~ max_k c_k in high dimension, so splitting
  the region with the highest c_k reduces it most.

Without a budget both policies give the full tree of Algorithm 2.

Utilities are "higher is better" (utility = -value of the minimised objective).
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from lap3.partition.regret import c_k_estimate
from lap3.partition.split import SplitConfig, SplitResult, split_node
from lap3.space import FloatArray

IntArray = NDArray[np.intp]

_TREE_STREAM = 101  # spawn-key prefix of the per-node streams
SPLIT_POLICIES = ("breadth", "diluted")


@dataclass(eq=False)
class Node:
    """A region of the search space.

    Attributes:
        indices: Store rows of the samples in this region at build time.
        path: Child choices from the root (0 = good, 1 = bad).
        n: Visit count: samples at build time plus samples credited since (step 5).
        vmax: Max utility (LaP3's node value).
        vsum: Sum of utilities (for the mean value of LaMCTS).
        pending: Candidates asked through this node whose values are not told yet (counted
            as visits by UCB, so a batch or asynchronous asks spread over the tree).
        split: The boundary, once split; None for a leaf or an unsplittable node.
        children: (good, bad) once split.
        grown_rows, grown_utility: Store rows and utilities of samples appended to this node
            since the build (the authors' back-propagation, ``LaP3Config.grow_leaves``).
    """

    indices: IntArray
    path: tuple[int, ...]
    n: int
    vmax: float
    vsum: float
    split: SplitResult | None = None
    children: tuple[Node, Node] | None = None
    expanded: bool = False
    parent: Node | None = field(default=None, repr=False)
    pending: int = 0
    grown_rows: list[int] = field(default_factory=list, repr=False)
    grown_utility: list[float] = field(default_factory=list, repr=False)

    @property
    def depth(self) -> int:
        """Distance from the root."""
        return len(self.path)

    @property
    def mean(self) -> float:
        """Mean utility."""
        return self.vsum / max(self.n, 1)

    def credit(self, utility: float) -> None:
        """Back-propagate one new sample into this node (step 5)."""
        self.n += 1
        self.vsum += utility
        if utility > self.vmax:
            self.vmax = utility


class PartitionTree:
    """Recursive 2-means + SVM partition of latent vectors (Algorithm 2).

    Args:
        Z: Latent vectors of all samples, shape (n, k).
        utility: Utilities (higher is better), shape (n,), finite.
        leaf_size: N_thres: a node with at least this many samples is split.
        config: Split options.
        entropy: Seed entropy of the owning optimiser.
        epoch: Rebuild counter (part of every node's random stream).
        max_depth: Optional depth limit.
        max_leaves: Leaf budget; None splits every qualifying node (Algorithm 2).
        split_policy: ``"breadth"`` or ``"diluted"``: which leaf to split next under a leaf
            budget (see the module docstring).
        dim: The search space's dimension d (for c_k under ``"diluted"``).
    """

    def __init__(self, Z: FloatArray, utility: FloatArray, leaf_size: int, config: SplitConfig,
                 entropy: int, epoch: int, max_depth: int = 64, max_leaves: int | None = None,
                 split_policy: str = "breadth", dim: int | None = None) -> None:
        if Z.shape[0] != utility.shape[0]:
            raise ValueError("Z and utility must have the same number of rows")
        self.Z = Z
        self.utility = utility
        self.leaf_size = int(leaf_size)
        self.config = config
        self.entropy = entropy
        self.epoch = epoch
        self.max_depth = max_depth
        if split_policy not in SPLIT_POLICIES:
            raise ValueError(f"split_policy: expected one of {', '.join(SPLIT_POLICIES)}, "
                             f"got {split_policy!r}")
        if max_leaves is not None and max_leaves < 1:
            raise ValueError(f"max_leaves: expected an integer >= 1 or None, got {max_leaves!r}")
        idx = np.arange(Z.shape[0])
        self.root = self._make_node(idx, ())
        self.max_leaves = max_leaves
        self.split_policy = split_policy
        self.dim = int(dim) if dim is not None else int(Z.shape[1])
        if max_leaves is not None:
            self._grow(max_leaves)

    def _priority(self, node: Node, order: int) -> tuple[float, int]:
        """Sort key of a splittable leaf (smallest goes first)."""
        if self.split_policy == "diluted":
            c = c_k_estimate(-self.utility[node.indices], 0.5, dim=self.dim)
            return (-c, order)
        return (0.0, order)

    def _grow(self, max_leaves: int) -> None:
        """Split one leaf at a time by the policy until ``max_leaves`` leaves (eager build).

        Leaves left unsplit are marked expanded with no children, so lazy selection walks
        see exactly this tree.
        """
        frontier: list[tuple[tuple[float, int], Node]] = []  # keys are unique
        counter = 0

        def push(node: Node) -> None:
            nonlocal counter
            if node.indices.size >= self.leaf_size and node.depth < self.max_depth:
                heapq.heappush(frontier, (self._priority(node, counter), node))
            else:
                node.expanded = True
            counter += 1

        push(self.root)
        leaves = 1
        while frontier and leaves < max_leaves:
            node = heapq.heappop(frontier)[1]
            ch = self.expand(node)
            if ch is None:
                continue
            leaves += 1
            push(ch[0])
            push(ch[1])
        for _, rest in frontier:
            rest.expanded = True

    def _make_node(self, idx: IntArray, path: tuple[int, ...], parent: Node | None = None) -> Node:
        u = self.utility[idx]
        return Node(indices=idx, path=path, n=int(idx.size), vmax=float(u.max()),
                    vsum=float(u.sum()), parent=parent)

    def _node_rng(self, path: tuple[int, ...]) -> np.random.Generator:
        code = int("1" + "".join(map(str, path)), 2)  # unique per path
        ss = np.random.SeedSequence(self.entropy, spawn_key=(_TREE_STREAM, self.epoch, code))
        return np.random.default_rng(ss)

    def expand(self, node: Node) -> tuple[Node, Node] | None:
        """Split ``node`` if it qualifies (Algorithm 2 lines 6-11); cached."""
        if node.expanded:
            return node.children
        node.expanded = True
        if node.indices.size < self.leaf_size or node.depth >= self.max_depth:
            return None
        res = split_node(self.Z[node.indices], self.utility[node.indices],
                         self._node_rng(node.path), self.config)
        if res is None:
            return None
        good_mask = res.labels == res.good_label
        node.split = res
        good = self._make_node(node.indices[good_mask], (*node.path, 0), node)
        bad = self._make_node(node.indices[~good_mask], (*node.path, 1), node)
        node.children = (good, bad)
        return node.children

    def build_all(self) -> list[Node]:
        """Expand every node breadth-first (Algorithm 2's queue); return the leaves."""
        leaves: list[Node] = []
        queue = [self.root]
        while queue:
            node = queue.pop(0)
            ch = self.expand(node)
            if ch is None:
                leaves.append(node)
            else:
                queue.extend(ch)
        return leaves

    def contains(self, node: Node, Zq: FloatArray) -> NDArray[np.bool_]:
        """Whether latent vectors fall in ``node``'s region (walk the SVMs along its path)."""
        inside = np.ones(Zq.shape[0], dtype=bool)
        cur = self.root
        for step in node.path:
            if cur.split is None or cur.children is None:  # pragma: no cover - path is valid
                break
            good = cur.split.is_good(Zq[inside]) if inside.any() else np.zeros(0, bool)
            side_ok = good if step == 0 else ~good
            sub = np.flatnonzero(inside)
            inside[sub[~side_ok]] = False
            cur = cur.children[step]
        return inside

    def locate(self, Zq: FloatArray) -> list[Node]:
        """The leaf (of the fully expanded tree) each latent vector falls in."""
        out: list[Node] = []
        for z in Zq:
            cur = self.root
            while True:
                ch = self.expand(cur)
                if ch is None or cur.split is None:
                    break
                cur = ch[0] if bool(cur.split.is_good(z[None])[0]) else ch[1]
            out.append(cur)
        return out
