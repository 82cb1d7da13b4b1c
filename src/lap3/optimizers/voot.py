"""VOOT and RandDOOT (appendix G): Monte Carlo tree search over the actions of an open-loop plan.

Both baselines come from Kim et al. (AAAI 2020), "Monte Carlo tree search in continuous spaces
using Voronoi optimistic optimization". A candidate x in R^(H * A) is read as a plan of H steps
of ``action_dim`` (A) reals each; the tree's level d chooses the action of step d.

**Tree.** Node u at depth d stands for the plan prefix a_0 .. a_{d-1} (the root for the empty
one); each child of u carries one action a_d. Every node keeps its told visits N, its pending
(asked, not yet told) visits P, and the value V = the best reward (-told value; optimisers
minimise) of any candidate through it: the backup is by max, as in the authors' VOOT. The tree
stops at depth ``max_depth`` (default: H); the steps beyond it come from the space's prior, i.e.
a random rollout policy.

**One simulation** (one candidate of :meth:`~lap3.Optimizer.ask`) descends from the root. At
node u with n = N + P visits (the current one included) and m children it

* *widens* when m < ``widening_k`` * n^``widening_alpha`` (progressive widening): it samples
  one new action (below), adds the child and continues below it as from a fresh node;
* otherwise follows the child with the best optimistic score
  q + ``ucb_c`` * sqrt(ln n / n_child), where q is the child's V scaled to [0, 1] by the range of
  the values of u's children (so one ``ucb_c`` serves any reward scale), and 0 for a child
  whose visits are all pending. Pending visits count in n and n_child (virtual visits), so the
  candidates of one ``ask(n)`` spread over the tree; scoring pending children as the worst
  keeps a batch from piling into subtrees where nothing is known yet (measured better than
  scoring them as the best, where most widenings find no told sibling and use the prior);
* at the last level of a full-horizon tree (``max_depth`` = H) it always widens: following a
  child there would evaluate an already asked plan again, and the objective is deterministic.

A fresh node (no children) is extended to ``max_depth`` in one vectorised step by a chain of
first children whose actions are drawn from the node sampler's "uniform" law (VOOT: the prior;
RandDOOT: uniform in the step's action range), as VOO and DOO start. The candidate is
the actions along the path followed by the prior tail. :meth:`tell` backs the reward up along
the stored path (N += 1, P -= 1, V = max(V, reward)). Points told without being asked are stored
(they count for ``best_x``) but do not enter the tree.

**VOOT's sampler** is VOO on the children of the node: with probability ``exploration`` (the
parameter appendix G tunes in {0.1, 0.3, 0.5}) the new action is drawn from the prior of that
step (N(x0, sigma0^2) unbounded, uniform in the box otherwise); else it is drawn in the Voronoi
cell, among the node's children's actions, of the child with the best V, by the rejection of
:mod:`lap3.optimizers.voo`: Gaussian perturbations of that action with std ``local_sigma`` *
width * ``shrink``^t for tries t = 0, 1, ... (width: the box's, or 4 * sigma0), keeping the
first one nearer to it than to every sibling; after ``max_tries`` the smallest is used. With no
told child the prior is used.

**RandDOOT's sampler** is randomised DOO on an axis-aligned partition of the step's action range
(the box, or x0 ± ``cell_sigmas`` * sigma0 when unbounded). Each leaf cell holds exactly one
child action. To widen, the cell with the largest optimistic value q + ``exploration`` * (its
diameter relative to the root cell's) is chosen, as in the authors' DOO (f + explr_p * delta_h),
and split in half across its longest side (relative to the range); the half holding the old
action keeps it and a new
action is drawn uniformly in the other half. The first action of a node is uniform in the whole
range, so the leaf cells always tile it. Here ``exploration`` is the DOO optimism weight, the
parameter the authors' RandDOOT takes in the place of VOO's exploration probability, and q is
scaled as for the selection (a cell whose action is still pending scores 0).

**Defaults.** ``ucb_c`` 0.5 and progressive widening k = 1 with alpha 0.7 (VOOT) or 0.5
(RandDOOT) were picked on small checks (Ackley-5D, discounted per-step quadratics, 15-20 seeds);
the differences between neighbouring settings were mostly within the seed noise. Both methods
judge a new action by one rollout with a random continuation, so on long plans whose steps
matter equally (e.g. 10 equally weighted per-step quadratics) they do about as well as random
search with twice the budget, far behind flat VOO or CEM, which refine every step at once.

**Plan layout.** ``action_dim=None`` (the default) means 2, the navigation tasks' action size,
when 2 divides the dimension and 1 otherwise (one coordinate per level), so the method runs on
any space; an explicit ``action_dim`` must divide the dimension.

Random streams (:meth:`~lap3.Optimizer.child_rng`): VOOT uses keys 5001 (new in-tree actions),
5002 (fresh chains and prior tails) and 5003 (exploration coins); RandDOOT 5011 (new in-tree
actions) and 5012 (fresh chains and prior tails).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from lap3._checks import check_config_fields
from lap3.base import IntArray, Optimizer
from lap3.space import FloatArray

_VOOT_KEYS = (5001, 5002, 5003)
_RANDDOOT_KEYS = (5011, 5012, 5013)
_INIT_CAPACITY = 1024


def _is_int(x: object) -> bool:
    return not isinstance(x, bool) and isinstance(x, int | np.integer)


@dataclass(frozen=True)
class TreeConfig:
    """Options shared by :class:`VOOT` and :class:`RandDOOT`.

    Attributes:
        action_dim: Reals per plan step (A); H = D / A steps. None: 2 when 2 divides D, else 1.
        exploration: VOOT: probability of a prior sample instead of a best-cell sample.
            RandDOOT: weight of the cell-size bonus in DOO's optimistic cell value.
        widening_k: Progressive widening: a node with n visits and m children widens when
            m < widening_k * n^widening_alpha.
        widening_alpha: Exponent of the progressive widening, in [0, 1].
        max_depth: Depth of the tree (steps it chooses); later steps come from the prior.
            None: the whole horizon H.
        ucb_c: Exploration weight of the child selection score (values scaled to [0, 1]).
    """

    action_dim: int | None = None
    exploration: float = 0.3
    widening_k: float = 1.0
    widening_alpha: float = 0.5
    max_depth: int | None = None
    ucb_c: float = 0.5

    def __post_init__(self) -> None:
        check_config_fields(self)  # types; numpy scalars -> Python
        if self.action_dim is not None and (not _is_int(self.action_dim) or self.action_dim < 1):
            raise ValueError(f"action_dim: expected a positive integer or None, got {self.action_dim!r}")
        if not (np.isfinite(self.widening_k) and self.widening_k > 0):
            raise ValueError(f"widening_k: expected a positive number, got {self.widening_k!r}")
        if not 0.0 <= float(self.widening_alpha) <= 1.0:
            raise ValueError(f"widening_alpha: expected a number in [0, 1], got {self.widening_alpha!r}")
        if self.max_depth is not None and (not _is_int(self.max_depth) or self.max_depth < 1):
            raise ValueError(f"max_depth: expected a positive integer or None, got {self.max_depth!r}")
        if not (np.isfinite(self.ucb_c) and self.ucb_c >= 0):
            raise ValueError(f"ucb_c: expected a finite number >= 0, got {self.ucb_c!r}")


@dataclass(frozen=True)
class VOOTConfig(TreeConfig):
    """Options of :class:`VOOT` (see :class:`TreeConfig` for the tree's).

    Attributes:
        local_sigma: Std of the first perturbation in the best cell, as a fraction of the box
            width (unbounded: of 4 * sigma0). The authors' value is 1/e.
        shrink: Factor applied to the std after each rejected try (authors: 1/e).
        max_tries: Tries per new action before falling back to the smallest perturbation.
    """

    widening_alpha: float = 0.7
    local_sigma: float = float(np.exp(-1.0))
    shrink: float = float(np.exp(-1.0))
    max_tries: int = 40

    def __post_init__(self) -> None:
        super().__post_init__()
        if not 0.0 <= float(self.exploration) <= 1.0:
            raise ValueError(f"exploration: expected a probability in [0, 1], got {self.exploration!r}")
        if not (np.isfinite(self.local_sigma) and self.local_sigma > 0):
            raise ValueError(f"local_sigma: expected a positive number, got {self.local_sigma!r}")
        if not 0.0 < float(self.shrink) < 1.0:
            raise ValueError(f"shrink: expected a number in (0, 1), got {self.shrink!r}")
        if not _is_int(self.max_tries) or self.max_tries < 1:
            raise ValueError(f"max_tries: expected a positive integer, got {self.max_tries!r}")


@dataclass(frozen=True)
class RandDOOTConfig(TreeConfig):
    """Options of :class:`RandDOOT` (see :class:`TreeConfig` for the tree's).

    Attributes:
        cell_sigmas: Half-width of each step's action range in units of sigma0, for an
            unbounded space (a box uses its bounds).
    """

    cell_sigmas: float = 2.0

    def __post_init__(self) -> None:
        super().__post_init__()
        if not (np.isfinite(self.exploration) and self.exploration >= 0):
            raise ValueError(f"exploration: expected a finite number >= 0, got {self.exploration!r}")
        if not (np.isfinite(self.cell_sigmas) and self.cell_sigmas > 0):
            raise ValueError(f"cell_sigmas: expected a positive number, got {self.cell_sigmas!r}")


class _ActionTree(Optimizer):
    """The tree search shared by VOOT and RandDOOT; subclasses supply the action samplers.

    Attributes:
        action_dim: Reals per plan step (A).
        horizon: Plan steps H = D / A.
        tree_depth: Levels of the tree, min(max_depth, H).
        n_nodes: Nodes in the tree (node 0 is the root).
    """

    config: TreeConfig
    _keys: ClassVar[tuple[int, int, int]] = (0, 0, 0)

    # -- setup -----------------------------------------------------------------------------
    def _setup(self) -> None:
        c = self.config
        A = c.action_dim if c.action_dim is not None else (2 if self.dim % 2 == 0 else 1)
        if self.dim % A:
            raise ValueError(f"{self.name}: action_dim={A} does not divide the search space's dimension "
                             f"{self.dim}; the plan needs H = dim / action_dim whole steps")
        self.action_dim = int(A)
        self.horizon = self.dim // self.action_dim
        self.tree_depth = self.horizon if c.max_depth is None else min(int(c.max_depth), self.horizon)
        self._act_rng = self.child_rng(self._keys[0])
        self._tail_rng = self.child_rng(self._keys[1])
        self._coin_rng = self.child_rng(self._keys[2])
        H, A = self.horizon, self.action_dim
        self._x0 = self.space.x0.reshape(H, A)
        if self.space.lower is not None and self.space.upper is not None:
            self._lower: FloatArray | None = self.space.lower.reshape(H, A)
            self._upper: FloatArray | None = self.space.upper.reshape(H, A)
        else:
            self._lower = self._upper = None
        self._width = self.space.width.reshape(H, A)
        cap = _INIT_CAPACITY
        self._parent = np.full(cap, -1, dtype=np.intp)
        self._depth = np.zeros(cap, dtype=np.intp)
        self._first = np.full(cap, -1, dtype=np.intp)  # first child, -1 for none
        self._kids: dict[int, list[int]] = {}  # all children of nodes with two or more
        self._N = np.zeros(cap, dtype=np.int64)
        self._P = np.zeros(cap, dtype=np.int64)
        self._V = np.full(cap, -np.inf)
        self._act = np.zeros((cap, A))
        self.n_nodes = 1  # node 0 is the root
        self._paths: dict[int, IntArray] = {}
        self._setup_sampler()

    def _setup_sampler(self) -> None:
        """Sampler state (subclasses)."""

    # -- tree storage ----------------------------------------------------------------------
    def _reserve(self, k: int) -> None:
        need = self.n_nodes + k
        cap = self._N.shape[0]
        if need <= cap:
            return
        new = max(need, 2 * cap)

        def grow(a: np.ndarray, fill: float) -> np.ndarray:
            out = np.full((new, *a.shape[1:]), fill, dtype=a.dtype)
            out[:cap] = a
            return out

        self._parent, self._depth = grow(self._parent, -1), grow(self._depth, 0)
        self._first, self._N, self._P = grow(self._first, -1), grow(self._N, 0), grow(self._P, 0)
        self._V, self._act = grow(self._V, -np.inf), grow(self._act, 0.0)

    def _link(self, u: int, c: int) -> None:
        if self._first[u] < 0:
            self._first[u] = c
        elif u in self._kids:
            self._kids[u].append(c)
        else:
            self._kids[u] = [int(self._first[u]), c]

    def _add_child(self, u: int, action: FloatArray) -> int:
        """New child of ``u`` carrying ``action``; returns its id."""
        self._reserve(1)
        c = self.n_nodes
        self.n_nodes += 1
        self._parent[c] = u
        self._depth[c] = self._depth[u] + 1
        self._act[c] = action
        self._link(u, c)
        return c

    def _add_chain(self, u: int, actions: FloatArray) -> IntArray:
        """A chain of first children below ``u`` with the given actions (L, A); returns the ids."""
        L = actions.shape[0]
        self._reserve(L)
        ids = np.arange(self.n_nodes, self.n_nodes + L, dtype=np.intp)
        self.n_nodes += L
        self._parent[ids[0]] = u
        self._parent[ids[1:]] = ids[:-1]
        self._depth[ids] = self._depth[u] + 1 + np.arange(L)
        self._first[ids[:-1]] = ids[1:]
        self._act[ids] = actions
        self._link(u, int(ids[0]))
        return ids

    def children(self, u: int) -> list[int]:
        """Ids of the children of node ``u``, in creation order."""
        if u in self._kids:
            return list(self._kids[u])
        f = int(self._first[u])
        return [] if f < 0 else [f]

    def n_children(self, u: int) -> int:
        """Number of children of node ``u``."""
        if u in self._kids:
            return len(self._kids[u])
        return 1 if self._first[u] >= 0 else 0

    def node_stats(self, u: int) -> tuple[int, int, float]:
        """(told visits, pending visits, best reward below) of node ``u``."""
        return int(self._N[u]), int(self._P[u]), float(self._V[u])

    # -- values ----------------------------------------------------------------------------
    @staticmethod
    def _q(v: FloatArray) -> FloatArray:
        """Values of siblings scaled to [0, 1] by their own range (1: the best); untold (-inf)
        entries, children whose visits are all pending, get 0 like the worst sibling."""
        told = np.isfinite(v)
        if not told.any():
            return np.zeros_like(v)
        lo, hi = float(v[told].min()), float(v[told].max())
        q = (v - lo) / (hi - lo) if hi > lo else np.ones_like(v)
        return np.where(told, q, 0.0)

    def _select(self, u: int, n_u: float) -> int:
        ids = np.asarray(self._kids[u], dtype=np.intp)
        q = self._q(self._V[ids])
        n_c = (self._N[ids] + self._P[ids]).astype(float)
        score = q + self.config.ucb_c * np.sqrt(np.log(n_u) / n_c)
        return int(ids[int(np.argmax(score))])

    def _best_child(self, u: int) -> int:
        """The child of ``u`` with the best told value (-1 when none has a told visit)."""
        ids = self.children(u)
        v = self._V[ids]
        if not np.isfinite(v).any():
            return -1
        return int(ids[int(np.argmax(v))])

    # -- samplers (subclasses) ---------------------------------------------------------------
    def _prior(self, rng: np.random.Generator, d0: int, d1: int) -> FloatArray:
        """Prior actions of steps [d0, d1): N(x0, sigma0^2), or uniform in the box."""
        if self._lower is None or self._upper is None:
            return self._x0[d0:d1] + self.space.sigma0 * rng.standard_normal((d1 - d0, self.action_dim))
        lo, hi = self._lower[d0:d1], self._upper[d0:d1]
        return lo + rng.random(lo.shape) * (hi - lo)

    def _fresh(self, d0: int, d1: int) -> FloatArray:
        """Actions of a fresh chain for steps [d0, d1) (first actions of new nodes)."""
        return self._prior(self._tail_rng, d0, d1)

    def _widen(self, u: int, d: int) -> int:
        """Add one new child of ``u`` (at depth ``d``) by the method's sampler; return its id."""
        raise NotImplementedError

    # -- ask/tell --------------------------------------------------------------------------
    def _simulate(self) -> tuple[IntArray, FloatArray]:
        """One descent: the node path (root first) and the candidate."""
        k, alpha = float(self.config.widening_k), float(self.config.widening_alpha)
        D = self.tree_depth
        last = D - 1 if D == self.horizon else -1  # level whose reselection would repeat a plan
        path = [0]
        self._P[0] += 1
        u, d = 0, 0
        while d < D:
            m = self.n_children(u)
            if m == 0:
                break
            n_u = float(self._N[u] + self._P[u])
            if m < k * n_u**alpha or d == last:
                c = self._widen(u, d)
            elif m == 1:
                c = int(self._first[u])
            else:
                c = self._select(u, n_u)
            self._P[c] += 1
            path.append(c)
            u, d = c, d + 1
            if self.n_children(u) == 0:
                break
        nodes = np.asarray(path, dtype=np.intp)
        if d < D:
            ids = self._add_chain(u, self._fresh(d, D))
            self._P[ids] += 1
            nodes = np.concatenate([nodes, ids])
        acts = self._act[nodes[1:]]
        if D < self.horizon:
            acts = np.concatenate([acts, self._prior(self._tail_rng, D, self.horizon)])
        return nodes, acts.reshape(-1)

    def _ask(self, n: int, tickets: IntArray) -> FloatArray:
        out = np.empty((n, self.dim))
        for i, t in enumerate(tickets):
            path, out[i] = self._simulate()
            self._paths[int(t)] = path
        return out

    def _tell(self, X: FloatArray, values: FloatArray, features: FloatArray | None,
              tickets: IntArray, indices: IntArray) -> None:
        for t, v in zip(tickets, values, strict=True):
            path = self._paths.pop(int(t), None)
            if path is None:
                continue  # not asked by this tree (ticket -1): stored only
            r = -float(v)
            self._N[path] += 1
            self._P[path] -= 1
            self._V[path] = np.maximum(self._V[path], r)


class VOOT(_ActionTree):
    """VOOT: MCTS over plan steps whose new actions are VOO samples among the siblings.

    See the module docstring for the tree and the sampler.
    """

    name = "voot"
    Config = VOOTConfig
    config: VOOTConfig
    _keys = _VOOT_KEYS

    def _setup_sampler(self) -> None:
        c = self.config
        self._scales = c.local_sigma * c.shrink ** np.arange(c.max_tries, dtype=float)
        self.n_explore = 0  # new in-tree actions drawn from the prior
        self.n_local = 0  # drawn in the best child's Voronoi cell
        self.n_fallback = 0  # of which no try landed in the cell

    def _widen(self, u: int, d: int) -> int:
        explore = self._coin_rng.random() < self.config.exploration
        b = -1 if explore else self._best_child(u)
        if b < 0:
            self.n_explore += 1
            a = self._prior(self._act_rng, d, d + 1)[0]
        else:
            ids = self.children(u)
            a = self._voronoi_sample(d, ids.index(b), self._act[ids])
        return self._add_child(u, a)

    def _voronoi_sample(self, d: int, best: int, sites: FloatArray) -> FloatArray:
        """A point of the Voronoi cell of ``sites[best]`` among ``sites`` (m, A), step ``d``."""
        self.n_local += 1
        xb = sites[best]
        Z = self._act_rng.standard_normal((self._scales.size, self.action_dim))
        C = xb + (self._scales[:, None] * self._width[d]) * Z
        if self._lower is not None and self._upper is not None:
            C = np.clip(C, self._lower[d], self._upper[d])
        D2 = ((C[:, None, :] - sites[None, :, :]) ** 2).sum(axis=2)
        ok = np.flatnonzero(D2[:, best] <= D2.min(axis=1))
        if ok.size:
            return C[ok[0]]
        self.n_fallback += 1
        return C[-1]


class RandDOOT(_ActionTree):
    """RandDOOT: MCTS over plan steps whose new actions are randomised-DOO samples in halved
    axis-aligned cells of the step's action range.

    See the module docstring for the tree and the sampler.
    """

    name = "randdoot"
    Config = RandDOOTConfig
    config: RandDOOTConfig
    _keys = _RANDDOOT_KEYS

    def _setup_sampler(self) -> None:
        if self._lower is not None and self._upper is not None:
            self._root_lo, self._root_hi = self._lower, self._upper
        else:
            half = self.config.cell_sigmas * self.space.sigma0
            self._root_lo, self._root_hi = self._x0 - half, self._x0 + half
        self._root_w = self._root_hi - self._root_lo
        # node -> (cell lower corners (m, A), upper corners (m, A), child ids), once it widens
        self._cells: dict[int, tuple[FloatArray, FloatArray, list[int]]] = {}

    def _fresh(self, d0: int, d1: int) -> FloatArray:
        lo, hi = self._root_lo[d0:d1], self._root_hi[d0:d1]
        return lo + self._tail_rng.random(lo.shape) * (hi - lo)

    def cells(self, u: int) -> tuple[FloatArray, FloatArray, list[int]]:
        """The partition of node ``u``'s action range: (lower corners, upper corners, child of
        each cell). A node that never widened has one cell, the whole range."""
        if u in self._cells:
            lo, hi, ck = self._cells[u]
            return lo.copy(), hi.copy(), list(ck)
        d = int(self._depth[u])
        return self._root_lo[d][None].copy(), self._root_hi[d][None].copy(), self.children(u)

    def _widen(self, u: int, d: int) -> int:
        if u not in self._cells:
            self._cells[u] = (self._root_lo[d][None].copy(), self._root_hi[d][None].copy(),
                              [int(self._first[u])])
        lo, hi, ck = self._cells[u]
        ids = np.asarray(ck, dtype=np.intp)
        q = self._q(self._V[ids])
        rel = (hi - lo) / self._root_w[d]
        diam = np.sqrt((rel**2).mean(axis=1))
        j = int(np.argmax(q + self.config.exploration * diam))
        ax = int(np.argmax(rel[j]))  # the longest side, relative to the range
        mid = 0.5 * (lo[j, ax] + hi[j, ax])
        new_lo, new_hi = lo[j].copy(), hi[j].copy()
        if self._act[ck[j], ax] < mid:  # the old action keeps the lower half
            hi[j, ax] = mid
            new_lo[ax] = mid
        else:
            lo[j, ax] = mid
            new_hi[ax] = mid
        a = new_lo + self._act_rng.random(self.action_dim) * (new_hi - new_lo)
        c = self._add_child(u, a)
        self._cells[u] = (np.vstack([lo, new_lo]), np.vstack([hi, new_hi]), [*ck, c])
        return c
