"""LaP3 (Latent Space Partitions for Path Planning) and LaMCTS, one ask/tell optimiser.

The loop of docs/algorithm.md §2-§7:

1. ``n_init`` initial samples (Latin hypercube in a box, N(x0, sigma0^2 I) otherwise).
2. Every ``repartition_every`` evaluations the tree is rebuilt from all samples (Algorithm 2,
   :mod:`lap3.partition.tree`) on the latent s(x) (:mod:`lap3.latents`).
3. Each ask walks the tree by UCB on the node max (LaP3) or mean (LaMCTS), :mod:`lap3.partition.ucb`.
4. The inner sampler proposes the batch inside the selected leaf (:mod:`lap3.samplers`).
5. Each told value is credited to the leaf and its ancestors until the next rebuild.

With ``sampling_latent="realnvp"`` (appendix F.7, table 19) the inner sampler works in the
latent of a RealNVP flow refitted at every rebuild. With ``polish`` a final elitist run follows.

Utility = -value: the tree speaks "higher is better" like the paper, the optimiser minimises
like every optimiser in the package.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from lap3.base import IntArray, Optimizer
from lap3.latents import LatentMap, make_latent
from lap3.latents.realnvp import RealNVP
from lap3.optimizers.lap3_checks import check_lap3_config
from lap3.optimizers.lap3_sampler import inner_sampler
from lap3.optimizers.polish import polish_due, polish_run, polish_share, polish_start, polish_step
from lap3.partition.novelty import KnnNovelty, novelty_utility
from lap3.partition.split import SplitConfig
from lap3.partition.tree import Node, PartitionTree
from lap3.partition.ucb import select_leaf
from lap3.partition.view import PartitionView
from lap3.samplers import FlowSampler, InnerSampler, LeafContext
from lap3.samplers.cma_stream import CMAStream
from lap3.samplers.noise import sequence_noise
from lap3.space import FloatArray

_RNG_SELECT, _RNG_SAMPLER, _RNG_INIT, _RNG_FLOW, _RNG_POLISH = 11, 12, 13, 14, 15  # child streams
_RNG_TREE_SUBSET = 1000  # + epoch


@dataclass(frozen=True)
class LaP3Config:
    """Options of :class:`LaP3` (defaults: lap3's recommended setting for black-box use).

    The black-box defaults (docs/algorithm.md §10) were chosen on BBOB instances 6-7 at D = 10
    and 20 with 100 D evaluations (README, "Measured: BBOB"): 20 initial samples; one persistent
    CMA-ES run started where a plain CMA-ES starts, the prior's centre, with 0.67 times its step
    (a sixth of a box's width); the walk greedy on the node's maximum (Cp 0); and restarts placed
    by the tree: a run without improvement in 10 D candidates retires and the best leaf's warm
    start begins the next. Until 2026-12-24 they were 50 initial samples, Cp 0.001 on
    normalised values (about half of the evaluations went to leaves other than the best one),
    the first run warm-started from the best leaf with step multiplier 1, and no retirement.

    Attributes:
        n_init: Initial samples (authors: 50; 5 for the 50-query compiler task).
        leaf_size: N_thres: nodes with at least this many samples are split (the authors split
            nodes with more than 20 samples: 21).
        repartition_every: Evaluations between tree rebuilds (authors: 50).
        repartition_growth: Also wait for this fraction of the sample count between rebuilds
            (0 keeps the fixed interval; > 0 keeps rebuild cost bounded at large budgets).
        cp: Exploration constant Cp.
        ucb: ``"sqrt"`` (authors' code: sqrt(n_parent)) or ``"log"`` (paper text).
        node_value: ``"max"`` (LaP3) or ``"mean"`` (LaMCTS; the "-mean" ablation).
        normalize: Divide values by the observed range so Cp is scale-free.
        descend: Walk the tree (True) or pick the best-UCB leaf directly ("-notree").
        latent: Partition latent: ``"auto"`` (features if the objective returns them, else x),
            ``"x"`` ("-nolatent"), ``"features"``, ``"pca"``, ``"pca-features"`` or a name
            registered with :func:`lap3.latents.register_latent`.
        latent_dim: Components for PCA latents.
        cluster_on_value: 2-means on [s(x), value] (True) or s(x) alone.
        standardize: Standardise clustering inputs (see :mod:`lap3.partition.split`).
        value_weight: Weight of the value column in 2-means.
        svm_c: First SVM C (retried x10 up to 1e10).
        svm_max_samples: Cap on SVM training samples per node (None: all, as the authors).
        kmeans_restarts: Restarts of each node's 2-means, best inertia kept (authors: 10, as
            scikit-learn's KMeans).
        sampler: ``"cmaes"``, ``"uniform"``, ``"turbo"`` (TuRBO-1 trust regions with a GP,
            the original LaMCTS's inner solver, appendix table 21; :mod:`lap3.samplers.turbo`)
            or ``"categorical"`` (mutation and crossover of the leaf's best plans, for logits
            decoded by argmax per row of ``categories``; :mod:`lap3.samplers.categorical`).
        categories: Choices per position of the ``"categorical"`` sampler.
        mutation_rate: Positions the ``"categorical"`` sampler changes per candidate on average;
            ``mutation_schedule="lengler"`` raises it early in the run (or ``"fixed"``).
        crossover: Probability that it crosses the leaf's best with another of its ``parents``.
        shift: Probability that its first change moves one position to another (the rows between
            move by one) instead of substituting a choice: for ordering problems.
        suffix: Probability that it (``"cmaes"``: a warm-start draw) keeps a random prefix of
            the parent (the leaf's best) and redraws the rest: a continuation of its plan.
        parents: The leaf's best samples it breeds from.
        turbo_batch: Candidates per TuRBO Thompson-sampling batch.
        turbo_fit: TuRBO's GP hyperparameter fit: ``"fresh"`` at every batch from TuRBO-1's
            initial values (the reference code's), or ``"warm"`` every 20 points from the last
            fit (about half the wall time).
        turbo_restart_design: Points of the own design with which a TuRBO region restarts
            after a collapse (TuRBO-1's restart; 0: at the leaf's best point, in its basin).
        persist: Keep CMA-ES runs alive across selections and rebuilds (lap3) or restart
            each selection (authors).
        popsize: CMA-ES population of persistent runs (None: the multiple of the ask's size
            nearest 4 + 3 ln D, so that no batch straddles two generations).
        top_k: Samples for the warm start (authors: 20).
        warm_start: How a fresh CMA-ES starts from the leaf's best ``top_k`` samples:
            ``"recombine"`` (lap3: mean = their log-weighted recombination) or ``"cma"`` (the
            authors': a pycma run started at their mean is told them as one generation, so the
            mean is pycma's weighted mean of the best half and the step size has had one
            adaptation) or ``"diagonal"`` (lap3: the recombination's mean with a step per
            coordinate, the best samples' spread along it, as CEM fits its elites;
            :func:`lap3.samplers.cmaes.warm_start`).
        grow_leaves: Append every told sample to the leaf it was proposed from and the leaf's
            ancestors until the next rebuild, so later warm starts in that leaf see it (the
            authors' back-propagation); False: a leaf keeps the samples it held at build time.
        sigma_mult: Warm-start step-size multiplier.
        sigma_min: Warm-start step-size floor (authors: 1 on their unbounded tasks).
        max_streams: CMA-ES runs kept alive at once.
        first_from_prior: Start the first CMA-ES run at the space's x0/sigma0, as a plain
            CMA-ES would (False: from the best leaf's samples, as the authors).
        first_wide: Give the first CMA-ES run at least the prior's step size sigma0.
        stall: Retire a persistent CMA-ES run after this many of its candidates in a row
            failed to improve its best (0: never; None: 10 D, :data:`STALL_PER_DIM`); the
            walk's next leaf starts a new run.
        restart: How a run starts when every earlier one has stopped or retired: ``"leaf"``
            (the leaf's warm start), ``"wide"`` (its mean, the prior's sigma0) or ``"prior"``
            (x0, sigma0).
        elitist: Persistent CMA-ES runs keep their best point in the selection (pycma's
            ``CMA_elitist``): worse on BBOB f15-19 and 100-D Levy (docs/algorithm.md §6).
        boundary: How the CMA-ES runs keep to a box: ``"resample"`` (the default: draws outside
            the box are replaced) or ``"transform"`` (pycma's bounds, the default until
            2026-12-25; :class:`lap3.samplers.cma_stream.CMAStream`).
        polish: Budget share of a final elitist CMA-ES run at the best sample (None: 0.65 with
            the CMA-ES sampler, else 0; :mod:`lap3.optimizers.polish`), when ``budget_hint``
            is known. The planning presets set 0.
        polish_after: When the polish run starts: ``"mark"``, as soon as the share's mark is
            passed; ``"retired"`` (the default), at the mark only once some CMA-ES run has
            retired or stopped (else at the first such end after the mark, or never), so a
            search whose first run is still improving goes on (docs/algorithm.md §6).
        polish_covariance: The polish run's covariance: ``"diagonal"`` (the default since
            2026-12-25's evening) or ``"full"`` (docs/algorithm.md §6).
        budget_hint: The evaluation budget (:func:`lap3.minimize` and the planner set it).
        restrict_to_region: Reject candidates outside the leaf's region (LaMCTS); needs a
            latent computable from x.
        max_depth: Depth limit of the tree.
        max_leaves: Leaf budget of the tree (None: split every node with >= N_thres samples,
            Algorithm 2).
        split_policy: Which leaf to split next under ``max_leaves``: ``"breadth"``
            (Algorithm 2's queue order) or ``"diluted"`` (the largest c_k first, appendix B.5;
            see :mod:`lap3.partition.tree`).
        batch: How a batch ``ask(q)`` is proposed: ``"leaf"`` (one MCTS walk, all q from the
            selected leaf, as the authors) or ``"ucb"`` (one walk per candidate, earlier
            candidates of the batch counted as pending visits, so the batch spreads over the
            top-UCB leaves; each leaf's sampler proposes its share).
        tree_max_samples: Build the tree on at most this many samples: the best half of them
            and a random draw from the rest (all samples while the count is below it; the
            authors' budgets never exceed it). Keeps rebuilds cheap at large budgets.
        novelty: Weight w of the novelty bonus in the tree's utilities: u + w (max u - min u)
            times each sample's normalised distance to its ``novelty_k`` nearest latents
            (:mod:`lap3.partition.novelty`; 0: none, the paper's).
        novelty_k: Neighbours of that distance.
        noise_beta: Colour exponent of the Gaussian draws of the initial design (unbounded
            spaces) and of the fresh warm starts, along the time axis of a flattened
            (``horizon``, D / ``horizon``) sequence: iCEM's coloured noise inside the selected
            leaf (:mod:`lap3.samplers.noise`; 0: white, the paper's).
        horizon: Time steps of that sequence (:class:`lap3.Planner` sets the plan's; None:
            every coordinate is a step).
        sampling_latent: Where the inner sampler searches: ``"none"`` (x) or ``"realnvp"``
            (the latent z of a RealNVP flow fitted to the samples, candidates mapped back by
            its inverse; the "-latent Phi_h" ablation, appendix F.7, table 19). The sampler's
            step sizes (``sigma_min``) are then in z units.
        flow_layers: Coupling layers of the flow.
        flow_hidden: Hidden width of each coupling layer's conditioner.
        flow_steps: Adam steps per rebuild (the flow is trained on, warm-started).
        flow_max_samples: Train the flow on at most this many samples (a random subset).
    """

    n_init: int = 20
    leaf_size: int = 20
    repartition_every: int = 50
    repartition_growth: float = 0.05
    cp: float = 0.0
    ucb: str = "log"
    node_value: str = "max"
    normalize: bool = True
    descend: bool = True
    latent: str = "auto"
    latent_dim: int | None = None
    cluster_on_value: bool = True
    standardize: bool = True
    value_weight: float = 1.0
    svm_c: float = 1.0
    svm_max_samples: int | None = 500
    kmeans_restarts: int = 2
    sampler: str = "cmaes"
    turbo_batch: int = 5
    turbo_fit: str = "fresh"
    turbo_restart_design: int = 20
    categories: int | None = None
    mutation_rate: float = 2.0
    mutation_schedule: str = "fixed"
    crossover: float = 0.5
    shift: float = 0.0
    suffix: float = 0.0
    parents: int = 5
    persist: bool = True
    popsize: int | None = None
    top_k: int = 20
    warm_start: str = "recombine"
    grow_leaves: bool = False
    sigma_mult: float = 0.67
    sigma_min: float = 0.0
    max_streams: int = 8
    first_from_prior: bool = True
    first_wide: bool = False
    stall: int | None = None
    restart: str = "leaf"
    elitist: bool = False
    boundary: str = "resample"
    polish: float | None = None
    polish_after: str = "retired"
    polish_covariance: str = "diagonal"
    budget_hint: int | None = None
    restrict_to_region: bool = False
    max_depth: int = 64
    max_leaves: int | None = None
    split_policy: str = "breadth"
    batch: str = "leaf"
    tree_max_samples: int = 2000
    novelty: float = 0.0
    novelty_k: int = 10
    noise_beta: float = 0.0
    horizon: int | None = None
    sampling_latent: str = "none"
    flow_layers: int = 4
    flow_hidden: int = 64
    flow_steps: int = 50
    flow_max_samples: int = 2000

    @classmethod
    def preset(cls, name: str, family: str = "synthetic", task: str | None = None,
               budget: int | None = None, **overrides: Any) -> LaP3Config:
        """The named settings (``"paper"``, ``"recommended"``) for a task family, e.g.
        ``LaP3Config.preset("paper", "nav", "SelectObj")`` (:mod:`lap3.optimizers.presets`)."""
        from lap3.optimizers.presets import lap3_options

        return cls(**{**lap3_options(name, family, task, budget), **overrides})

    def __post_init__(self) -> None:
        check_lap3_config(self)  # types (numpy scalars -> Python), ranges and names


class LaP3(Optimizer):
    """LaP3: MCTS over a learned latent partition, CMA-ES inside the selected region.

    Minimises. Pass per-sample ``features`` to :meth:`tell` (or return them from the objective
    in :func:`lap3.minimize`) to partition on outcomes instead of x. With
    ``sampling_latent="realnvp"`` (appendix F.7) the inner sampler proposes in a flow's latent
    z = h(x), trained ``flow_steps`` more Adam steps at every rebuild; CMA-ES runs restart then.
    """

    name = "lap3"
    Config = LaP3Config
    config: LaP3Config

    def _setup(self) -> None:
        c = self.config
        self._select_rng = self.child_rng(_RNG_SELECT)
        srng = self.child_rng(_RNG_SAMPLER)
        flow = c.sampling_latent == "realnvp"
        if flow and self.dim < 2:
            raise ValueError("sampling_latent: 'realnvp' needs a space of dimension >= 2")
        sspace = FlowSampler.latent_space(self.dim) if flow else self.space
        if flow and c.sampler == "categorical":
            raise ValueError("sampler: 'categorical' searches the logits themselves; it "
                             "does not combine with sampling_latent='realnvp'")
        self.sampler: InnerSampler = inner_sampler(c, sspace, srng)
        self.flow_sampler: FlowSampler | None = None
        if flow:
            frng = self.child_rng(_RNG_FLOW)
            self.flow_sampler = FlowSampler(
                self.sampler, RealNVP(self.dim, c.flow_layers, c.flow_hidden, rng=frng), frng,
                steps=c.flow_steps, max_samples=c.flow_max_samples)
            self.sampler = self.flow_sampler
        if c.noise_beta and self.dim % (c.horizon or self.dim):
            raise ValueError(f"horizon: {c.horizon} does not divide the dimension {self.dim}")
        irng = self.child_rng(_RNG_INIT)
        if c.noise_beta and not self.space.bounded:
            self._init_X = self.space.x0 + self.space.sigma0 * sequence_noise(
                irng, c.noise_beta, c.n_init, self.dim, c.horizon)
        else:
            self._init_X = self.space.sample_init(irng, c.n_init)
        self._init_given = 0
        self.tree: PartitionTree | None = None
        self.latent_map: LatentMap | None = None
        self._epoch = 0
        self._n_at_build = 0
        self._split = SplitConfig(use_value=c.cluster_on_value, standardize=c.standardize,
                                  value_weight=c.value_weight, svm_c=c.svm_c,
                                  svm_max_samples=c.svm_max_samples,
                                  kmeans_restarts=c.kmeans_restarts)
        self._ticket_info: dict[int, tuple[int, list[Node], Any]] = {}
        self._tree_rows = np.zeros(0, dtype=np.intp)  # store row of each tree sample
        self._novelty = KnnNovelty()  # distances among samples kept between rebuilds
        self._tree_best = -np.inf
        self.last_path: list[Node] = []
        self._polish: CMAStream | None = None
        self._polish_at = polish_start(c.budget_hint, polish_share(c.polish, c.sampler))

    # -- tree ------------------------------------------------------------------------------
    def _needs_rebuild(self) -> bool:
        if self.tree is None:
            return True
        since = self.n_told - self._n_at_build
        c = self.config
        return since >= max(c.repartition_every, int(c.repartition_growth * self.n_told))

    def rebuild(self) -> PartitionTree:
        """Rebuild the partition from all samples (Algorithm 2); returns the new tree."""
        c = self.config
        st = self.store
        self._epoch += 1
        values = st.clean_values()
        rows = np.arange(st.n)
        if st.n > c.tree_max_samples:
            half = c.tree_max_samples // 2
            order = np.argsort(values, kind="stable")
            rest = self.child_rng(_RNG_TREE_SUBSET + self._epoch).choice(
                order[half:], size=c.tree_max_samples - half, replace=False)
            rows = np.sort(np.concatenate([order[:half], rest]))
        X = st.X[rows]
        F = None if st.features is None else st.features[rows]
        latent = make_latent(c.latent, F is not None, latent_dim=c.latent_dim)
        latent.fit(X, F)
        Z = np.asarray(latent.transform(X, F), dtype=float)
        util = novelty_utility(-values[rows], Z, c.novelty, c.novelty_k, self._novelty)
        self.tree = PartitionTree(Z, util, c.leaf_size, self._split,
                                  self._entropy, self._epoch, c.max_depth,
                                  max_leaves=c.max_leaves, split_policy=c.split_policy,
                                  dim=self.dim)
        self._tree_rows = rows
        self._tree_best = float(self.tree.utility.max())
        self.latent_map = latent
        self._n_at_build = self.n_told
        if self.flow_sampler is not None:
            self.flow_sampler.refit(st.X)
        self.sampler.on_rebuild()
        return self.tree

    @property
    def partition(self) -> PartitionView | None:
        """Read-only view of the current partition (None before the first rebuild)."""
        if self.tree is None or self.latent_map is None:
            return None
        rows = self._tree_rows.view()
        rows.flags.writeable = False
        return PartitionView(self.tree, self.latent_map, rows, tuple(self.last_path), self._epoch)

    def diagnostics(self, **kwargs: Any) -> list[dict[str, Any]]:
        """Per-region regret diagnostics of the current tree (appendix B, F.1, F.2): L_k, c_k,
        z_k; see :func:`lap3.diagnostics.region_diagnostics` for the keys and options."""
        from lap3.diagnostics import region_diagnostics

        return region_diagnostics(self, **kwargs)

    def _region_test(self, path: list[Node]) -> Any:
        if not self.config.restrict_to_region or self.tree is None or self.latent_map is None:
            return None
        if self.latent_map.uses_features:
            raise ValueError("restrict_to_region: the latent uses features, which exist only "
                             "after evaluation; use latent='x' or a PCA of x")
        tree, lm, leaf = self.tree, self.latent_map, path[-1]
        return lambda Xc: tree.contains(leaf, np.asarray(lm.transform(Xc, None), dtype=float))

    # -- ask/tell --------------------------------------------------------------------------
    def _ask(self, n: int, tickets: IntArray) -> FloatArray:
        c = self.config
        if polish_due(self._polish_at, c.polish_after, int(tickets[0]), self.n_told, self.sampler):
            if self._polish is None:  # the final phase (lap3.optimizers.polish)
                self._polish = polish_run(self.space, self.child_rng(_RNG_POLISH), self.best_x,
                                          polish_step(self.space, self.sampler), c.boundary,
                                          c.polish_covariance)
            X, toks = self._polish.ask(n)
            self._ticket_info.update((int(t), (-1, [], tok)) for t, tok in zip(tickets, toks, strict=True))
            return X
        out: list[FloatArray] = []
        k = 0
        while k < n and self._init_given < c.n_init:  # step 1
            take = min(n - k, c.n_init - self._init_given)
            out.append(self._init_X[self._init_given : self._init_given + take])
            self._init_given += take
            k += take
        if k < n:
            if self.n_told == 0:
                # Nothing told yet (a batch larger than n_init): more initial-design points.
                out.append(self.space.sample_uniform(self.rng, n - k))
            else:
                if self._needs_rebuild():
                    self.rebuild()  # step 2
                out.append(self._propose(n - k, tickets[k:], partial=k > 0))
        return np.concatenate(out)

    def _walk(self) -> list[Node]:
        """One MCTS walk (step 3)."""
        c = self.config
        assert self.tree is not None
        shift, scale = self._value_scale()
        return select_leaf(self.tree, self._select_rng, c.cp, c.node_value, c.ucb, shift, scale,
                           descend=c.descend)

    def _propose(self, m: int, tickets: IntArray, partial: bool = False) -> FloatArray:
        """``m`` candidates from the selected leaf or leaves (steps 3-4); ``partial``: the ask's
        other candidates are initial-design points."""
        assert self.tree is not None
        tree = self.tree
        groups: dict[tuple[int, ...], tuple[list[Node], int]] = {}
        if self.config.batch == "ucb":
            for _ in range(m):
                path = self._walk()
                for node in path:
                    node.pending += 1
                key = path[-1].path
                groups[key] = (path, groups[key][1] + 1 if key in groups else 1)
        else:
            path = self._walk()
            for node in path:
                node.pending += m
            groups[path[-1].path] = (path, m)
        out: list[FloatArray] = []
        j = 0
        for path, count in groups.values():
            if not out:
                self.last_path = path
            leaf = path[-1]
            rows = self._tree_rows[leaf.indices]
            built = util = tree.utility[leaf.indices]
            if leaf.grown_rows:  # samples appended since the build (grow_leaves)
                rows = np.concatenate([rows, np.asarray(leaf.grown_rows, dtype=np.intp)])
                util = np.concatenate([util, np.asarray(leaf.grown_utility, dtype=float)])
            ctx = LeafContext(key=leaf.path, epoch=self._epoch, indices=rows,
                              X=self.store.X[rows], utility=util,
                              region=self._region_test(path),
                              holds_best=bool(built.max() >= self._tree_best), partial=partial)
            Xs, tokens = self.sampler.propose(ctx, count)  # step 4
            for tok in tokens:
                self._ticket_info[int(tickets[j])] = (self._epoch, path, tok)
                j += 1
            out.append(self.space.clip(np.asarray(Xs, dtype=float)))
        return np.concatenate(out)

    def _value_scale(self) -> tuple[float, float]:
        if not self.config.normalize or self.n_told == 0:
            return 0.0, 1.0
        vlo, vhi = self.store.finite_range
        if not vhi > vlo:
            return 0.0, 1.0
        # utilities = -values: shift by the worst, scale by the range (capped: values of
        # opposite signs near 1e308 have a range beyond the largest float)
        return -vhi, min(vhi - vlo, float(np.finfo(float).max))

    def _tell(self, X: FloatArray, values: FloatArray, features: FloatArray | None,
              tickets: IntArray, indices: IntArray) -> None:
        toks: list[Any] = []
        vals: list[float] = []
        idxs: list[int] = []
        for t, v, i in zip(tickets, values, indices, strict=True):
            info = self._ticket_info.pop(int(t), None)
            if info is None:
                continue
            epoch, path, tok = info
            if epoch < 0 and self._polish is not None:  # a polish candidate
                self._polish.tell([tok], np.array([float(v)]))
                continue
            if epoch == self._epoch:
                for node in path:  # step 5: credit the leaf and its ancestors
                    node.pending -= 1
                    node.credit(-float(v))
                    if self.config.grow_leaves:
                        node.grown_rows.append(int(i))
                        node.grown_utility.append(-float(v))
            toks.append(tok)
            vals.append(float(v))
            idxs.append(int(i))
        if toks:
            self.sampler.observe(toks, np.asarray(vals), np.asarray(idxs, dtype=np.intp))

