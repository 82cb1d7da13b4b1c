"""Selection (docs/algorithm.md §5): the MCTS walk by UCB on the node's max value (LaP3) or mean (LaMCTS).

UCB(child) = v(child) + 2 Cp sqrt(2 g(n_parent) / n_child), with g = sqrt (the authors' code) or
log (the paper's text). Visit counts n include the node's pending candidates (asked, not yet
told), so that the walks of one batch, or of asynchronous asks, spread over the tree. With
``scale`` the values are divided by the observed utility range, so Cp is scale-free. Ties are
broken at random with the optimiser's generator.
"""

from __future__ import annotations

import math

import numpy as np

from lap3.partition.tree import Node, PartitionTree


def ucb_scores(children: list[Node], n_parent: int, cp: float, value: str, form: str,
               shift: float, scale: float) -> np.ndarray:
    """UCB of each child; values are mapped (v - shift) / scale first."""
    if form == "sqrt":
        g = math.sqrt(max(n_parent, 1))
    elif form == "log":
        g = math.log(max(n_parent, 2))
    else:
        raise ValueError(f"ucb: unknown form {form!r}; use 'sqrt' or 'log'")
    out = np.empty(len(children))
    for i, c in enumerate(children):
        v = c.vmax if value == "max" else c.mean
        term = (v - shift) / scale
        if not math.isfinite(term):  # v - shift overflowed (values near 1e308)
            term = v / scale - shift / scale
        out[i] = term + 2.0 * cp * math.sqrt(2.0 * g / max(c.n + c.pending, 1))
    return out


def _argmax_random(scores: np.ndarray, rng: np.random.Generator) -> int:
    scores = np.where(np.isnan(scores), -np.inf, scores)  # e.g. a mean of overflowed sums
    top = scores.max()
    tol = 1e-12 * (1.0 + abs(top)) if np.isfinite(top) else 0.0
    best = np.flatnonzero(scores >= top - tol)
    return int(best[0]) if best.size == 1 else int(rng.choice(best))


def select_leaf(tree: PartitionTree, rng: np.random.Generator, cp: float, value: str = "max",
                form: str = "sqrt", shift: float = 0.0, scale: float = 1.0,
                descend: bool = True) -> list[Node]:
    """Pick a leaf; returns the path [root, ..., leaf].

    Args:
        descend: True walks from the root choosing the best-UCB child (LaP3). False is the
            "-notree" ablation: every leaf competes directly, with n_parent = the root count.
    """
    if not descend:
        leaves = tree.build_all()
        scores = ucb_scores(leaves, tree.root.n + tree.root.pending, cp, value, form, shift,
                            scale)
        leaf = leaves[_argmax_random(scores, rng)]
        path = [leaf]
        while path[-1].parent is not None:
            p = path[-1].parent
            assert p is not None
            path.append(p)
        return path[::-1]
    path = [tree.root]
    while True:
        ch = tree.expand(path[-1])
        if ch is None:
            return path
        scores = ucb_scores(list(ch), path[-1].n + path[-1].pending, cp, value, form, shift,
                            scale)
        path.append(ch[_argmax_random(scores, rng)])
