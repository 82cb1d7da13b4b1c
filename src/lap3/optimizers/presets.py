"""Named settings, in one place: the paper's (``"paper"``) and lap3's (``"recommended"``).

A preset depends on the task family, since the authors tuned per family (appendix F.5, G):
Cp 2 on the navigation and MiniGrid tasks and 4 on SelectObj, an initial spread of 8 on the
navigation tasks and 1 elsewhere. :func:`preset` gives, for a method and a task, the
optimiser's options, the planner's options (planning tasks) and the task's options; the CLI,
the runner, the benchmarks and :func:`lap3.make_optimizer` (``preset=``) all read them here.

The paper's LaP3 is the authors' released code (docs/algorithm.md, docs/protocol.md): 50
initial samples, a rebuild every 50 evaluations, UCB on the node max with the authors' sqrt
form and unnormalised values, a fresh CMA-ES warm-started from the selected leaf's best 20
samples at each selection (step size at least 1), plus the choices of :data:`AUTHORS_CODE`
and, on planning tasks, one candidate per selection. lap3's recommended LaP3 normalises values
by their observed range (one Cp for every task) and, on the navigation tasks, searches
AR(1)-correlated action coordinates, adds a novelty bonus, makes half of its warm-start draws
continuations of the leaf's best plan, and counts a goal reached only with no wall between
agent and goal (the strict success rule).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

PRESETS = ("paper", "recommended")
FAMILIES = ("synthetic", "nav", "nav-policy", "minigrid", "compiler", "molecules", "control", "pets",
            "pets-nav")

PAPER_CP = {"MazeS3": 2.0, "FourRooms": 2.0, "SelectObj": 4.0}
"""The authors' Cp per navigation task (appendix F.5: 2, and 4 for SelectObj)."""
PAPER_CP_DEFAULT = 2.0
"""The authors' Cp on MiniGrid (and on the navigation tasks but SelectObj)."""
SIGMA_INIT = {"nav": 8.0, "pets-nav": 8.0, "minigrid": 1.0, "nav-policy": 1.0, "compiler": 1.0,
              "molecules": 1.0}
"""The initial spread of the population methods per family (the authors' sigma_init)."""
PAPER_RS_SIGMA = 1.0
"""The authors' random shooting on the navigation tasks: every action from N(0, 1) (their
``cmaes_sigma_mult`` default; sigma_init = 8 is LaP3's initial spread only)."""
ACTION_CORR = 0.9
"""Correlation of consecutive actions in the searched coordinates of the recommended navigation
preset (:class:`lap3.planning.action_noise.AR1Actions`). With white-noise coordinates (the
paper's) a random plan is a random walk that rarely leaves the start's neighbourhood; with
rho = 0.9 every method measured (LaP3, CEM, CMA-ES) solved all three navigation tasks."""

NAV_SMALL_BUDGET = 500
"""Below this many rollouts the recommended navigation preset switches to its small-budget
settings: sooner rebuilds and the lighter novelty weight (:func:`nav_schedule`), and FourRooms'
stronger action correlation (:func:`nav_action_corr`)."""

NAV_ACTION_CORR_BELOW_500: dict[str, float] = {"FourRooms": 0.95}
"""The recommended LaP3's correlation on the navigation tasks where it differs from
:data:`ACTION_CORR` below 500 rollouts (:func:`nav_action_corr`). FourRooms' open rooms reward
long straight runs: on 256 tuning seeds (2000-2255) at 200 rollouts rho 0.95 solved 5.5 +- 2.6
% more layouts than 0.9 (0.97: +1.2, 0.99: -5.9, 0.8: -22.3), while on MazeS3 and MazeS4 it
lost 11.3 +- 3.1 and 10.5 +- 2.8 (README, "Measured: navigation against tuned iCEM and
MPPI"). At 500 rollouts the two are level on FourRooms (-0.4 +- 1.3), so 0.9 stays there."""

PAPER_TEXT_LAP3: dict[str, Any] = dict(
    n_init=50, leaf_size=20, repartition_every=50, repartition_growth=0.0, cp=PAPER_CP_DEFAULT,
    ucb="sqrt", normalize=False, node_value="max", sigma_min=1.0, persist=False, sigma_mult=1.0,
    first_from_prior=False, stall=0, polish=0.0)
"""LaP3 as the paper describes it (appendix A, F.5): the tree, UCB and warm-started CMA-ES (the
warm start's step unscaled, no run started at the prior, none retired, no final polish run:
lap3's black-box defaults differ there)."""

AUTHORS_CODE: dict[str, Any] = dict(
    leaf_size=21, warm_start="cma", grow_leaves=True, standardize=False, kmeans_restarts=10,
    svm_max_samples=None)
"""Where the authors' released code fixes what the paper leaves open (docs/protocol.md):
nodes split above 20 samples; the warm start is a CMA-ES told the leaf's best 20 as one
generation; told samples join their leaf and its ancestors until the next rebuild; 2-means on
the raw latent and value with 10 restarts; the SVM on every sample. On the planning families
they also ask one candidate per selection (:data:`PAPER_PLANNER`) and, on navigation,
partition on CNN(|frames - batch mean|) (the ``"cnn-authors"`` latent)."""

CODE_CHOICES_OFF: dict[str, Any] = dict(
    leaf_size=20, warm_start="recombine", grow_leaves=False, standardize=True, kmeans_restarts=2,
    svm_max_samples=500)
""":data:`AUTHORS_CODE` reverted to lap3's own behaviour (the LaP3Config defaults), which the
recommended preset keeps: turned on one at a time in the recommended navigation preset, none of
the authors' choices moved success by more than about one standard error (64 seeds at 200
rollouts, docs/protocol.md §5), and lap3's are the cheaper."""

PAPER_LAP3: dict[str, Any] = {**PAPER_TEXT_LAP3, **AUTHORS_CODE}
"""LaP3 as the authors ran it (planning families add ``latent="features"``)."""

COMPILER_LAP3: dict[str, Any] = dict(n_init=5, repartition_every=10, cp=1.0)
"""On the compiler task (appendix H.2): 5 initial samples of the 50 (the paper's), a rebuild
every 10 evaluations (the paper does not say; with 50 it would never rebuild) and Cp chosen on
the held-out program (docs/tasks.md §10; the returns are fractions of the -O0 count)."""

RECOMMENDED_MINIGRID_LAP3: dict[str, Any] = dict(normalize=True, cp=0.5, sampler="categorical", suffix=0.25,
                                                 novelty=2.0)
"""lap3's LaP3 on the MiniGrid tasks, on top of the paper's (:data:`PAPER_LAP3`, 20 candidates per
ask): values normalised by their range with Cp 0.5, and the categorical inner sampler breeding
argmax plans, a quarter of them continuations of a prefix of the leaf's best; the partition on
the state latent (``latent="state"``, :mod:`lap3.latents.grid_state`); and a novelty bonus of
weight 2 in the tree's utilities (:mod:`lap3.partition.novelty`), so rollouts with rare latents
(the key taken) are selected and bred. Chosen on environment seeds 1000-1015 and measured on
seeds 0-63 (README, "Measured: MiniGrid"). lap3's standardised split was measured worse here
(KeyCorridorS3R4: -1.1 +- 0.4 in return on the tuning seeds), so the authors' raw split stays."""

MOLECULE_CP = 0.5
"""The paper's Cp on the molecule tasks (appendix H.3)."""

RECOMMENDED_MOLECULE_LAP3: dict[str, Any] = dict(
    cp=0.0, sigma_min=0.0, leaf_size=50, persist=True, first_from_prior=True, stall=800)
"""lap3's LaP3 on the molecule tasks, on top of :data:`RECOMMENDED_PLANNING_LAP3`: one persistent
CMA-ES run started at the prior (where a plain CMA-ES starts), the walk greedy on the node's
maximum (Cp 0), and restarts placed by the tree: a run that has not improved in 800 candidates
retires and the best leaf's warm start (no step-size floor, leaves of 50) starts the next
(docs/algorithm.md §6). Chosen on held-out seeds 100-107 of zaleplon, sitagliptin,
fexofenadine and ranolazine MPO among stall 0, 400, 800 and 1200 (and restarts from the leaf, the
prior or the leaf's mean with the prior's step). Until 2026-12-23 the preset was Cp 0.02 without
persistent runs (``lap3-rec-persist=false-first_from_prior=false-cp0.02-stall=0`` in the
benchmark records)."""

PAPER_PLANNER: dict[str, Any] = {"batch_size": 1}
"""The paper's LaP3 plans with one candidate per selection and evaluation (authors' code)."""

RECOMMENDED_PLANNING_LAP3: dict[str, Any] = {**PAPER_TEXT_LAP3, "normalize": True, "cp": 0.5}
"""lap3's LaP3 for planning: the paper's fresh warm-started CMA-ES per selection, values
normalised by their observed range so one Cp serves every task (Cp 0.5). Persistent CMA-ES runs
were measured worse on navigation: in 432-500 dimensions with 2000 rollouts a run's step size
hardly shrinks, while the warm start refines around a leaf's best samples (16 seeds, CNN latent:
FourRooms 0 % with persist against 62.5 % without)."""

NAV_NOVELTY: tuple[float, float] = (2.0, 4.0)
"""On the navigation tasks the recommended preset adds the novelty bonus (10 neighbours in the
CNN latent; :mod:`lap3.partition.novelty`): weight 2 below 500 rollouts and 4 from 500 on
(:func:`nav_schedule`). Weight 4 was chosen among 2, 4 and 8 on environment seeds 100-163 at
500 rollouts and 100-131 at 2000. At 200 rollouts, on 256 tuning seeds (2000-2255), weight 2 solved
every SelectObj layout where weight 4 was caught by the near box on 3.1 % of them, level
elsewhere (README, "Measured: navigation against tuned iCEM and MPPI"). Not for PETS
navigation: unmeasured there."""

NAV_SUFFIX = 0.5
"""Share of the recommended navigation LaP3's warm-start draws that are continuations of the
leaf's best plan (``suffix``, :meth:`lap3.samplers.cmaes.CMAESSampler.continue_best`): they keep
its first t steps, t uniform over the horizon, so their rollouts follow the best one's and
explore from where it had got to. Chosen among 0.25, 0.5, 0.75 and 1 on FourRooms at 200
rollouts (tuning seeds 2000-2255: +2.3, +5.1, +1.2, +3.1 % in success against none), level or
better on the other four tasks there, then measured on the evaluation blocks at 200, 500 and
2000 rollouts (README, "Measured: navigation against tuned iCEM and MPPI", fifth revision)."""

NAV_FIRST_REBUILD = (20, 50)
"""The recommended navigation preset's initial samples and rebuild interval: a tenth of the
budget, within these bounds (:func:`nav_schedule`)."""


def nav_schedule(budget: int | None) -> dict[str, Any]:
    """Initial samples, rebuild interval and novelty weight of the recommended navigation preset
    for ``budget`` rollouts (``None``: the default budget of 2000). Samples and interval are a
    tenth of the budget, at least 20 (a leaf) and at most 50 (the paper's, kept from 500
    rollouts on); the weight is :data:`NAV_NOVELTY`'s first below 500 rollouts, its second from
    500. At 200 rollouts the paper's 50 leave three rebuilds; 20 gained +9.4 and +12.5 % in
    success on MazeS3 and MazeS4 (tuning seeds 100-163; level on the other three tasks)."""
    lo, hi = NAV_FIRST_REBUILD
    first = hi if budget is None else max(lo, min(hi, int(budget) // 10))
    weight = NAV_NOVELTY[0] if _small_nav_budget(budget) else NAV_NOVELTY[1]
    return {"n_init": first, "repartition_every": first, "novelty": weight}


RECOMMENDED_CONTROL_LAP3: dict[str, Any] = {**RECOMMENDED_PLANNING_LAP3, "sigma_min": 0.0,
                                             "persist": True}
"""lap3's LaP3 for MPC on the control tasks (appendix C): the planning preset without the
authors' step-size floor of 1, which exceeds the whole prior spread of the actions there (a
quarter of the action range, 0.5 on most tasks) and would drive every warm start to the bounds,
and with persistent CMA-ES runs (a leaf's run goes on while it is selected: with 200 rollouts
per replan a fresh run per selection never gets past its first generation). The recommended
preset also partitions the plans themselves rather than the rollouts' states (the task option
``latent="none"``, see :func:`preset`). Chosen on tuning seeds 100-105 (300 steps, 200 rollouts
per replan) of walker2d and halfcheetah among persistent runs, 20 candidates per ask, Cp 0 and
the two latents, then of inverted_pendulum among the last three: persistent runs moved
walker2d from 56 +- 16 behind CEM to level, and partitioning the plans was the one setting
level with or ahead of CEM on all three tasks (README, "Measured: control")."""


@dataclass(frozen=True)
class Preset:
    """What a preset sets for one method on one task.

    Attributes:
        name: ``"paper"`` or ``"recommended"``.
        method: The optimiser's options (its ``Config`` fields).
        planner: Options of :class:`lap3.Planner` itself (e.g. ``action_corr``).
        task: Options of the task (e.g. the navigation ``success`` rule).
        note: Said to the user when the preset is not what its name suggests (e.g. the
            recommended LaP3 of a family where nothing has been measured better than the paper's).
    """

    name: str
    method: dict[str, Any] = field(default_factory=dict)
    planner: dict[str, Any] = field(default_factory=dict)
    task: dict[str, Any] = field(default_factory=dict)
    note: str = ""


def check_preset(name: str) -> str:
    """``name`` if it is a preset, else a ValueError listing them."""
    if name not in PRESETS:
        raise ValueError(f"preset: expected one of {', '.join(PRESETS)}, got {name!r}")
    return name


def _check_family(family: str) -> str:
    if family not in FAMILIES:
        raise ValueError(f"family: expected one of {', '.join(FAMILIES)}, got {family!r}")
    return family


def nav_action_corr(task: str | None, budget: int | None) -> float:
    """The recommended LaP3's action correlation on navigation task ``task`` with ``budget``
    rollouts (``None``: the default 2000): :data:`ACTION_CORR`, or
    :data:`NAV_ACTION_CORR_BELOW_500`'s value below 500 rollouts."""
    if _small_nav_budget(budget):
        return NAV_ACTION_CORR_BELOW_500.get(task or "", ACTION_CORR)
    return ACTION_CORR


def _small_nav_budget(budget: int | None) -> bool:
    """Whether ``budget`` rollouts (``None``: the default 2000) are below :data:`NAV_SMALL_BUDGET`."""
    return budget is not None and int(budget) < NAV_SMALL_BUDGET


def lap3_options(name: str, family: str = "synthetic", task: str | None = None,
                 budget: int | None = None) -> dict[str, Any]:
    """LaP3's options under preset ``name`` for a task family (and task, for Cp; and the budget,
    for the recommended navigation preset's :func:`nav_schedule`).

    ``"synthetic"``: the paper's tree and UCB with the authors' default Cp 1 (``"paper"``), or
    :class:`~lap3.optimizers.lap3.LaP3Config`'s defaults (``"recommended"``). ``"nav"``:
    :data:`RECOMMENDED_PLANNING_LAP3` is recommended; ``"minigrid"``:
    :data:`RECOMMENDED_MINIGRID_LAP3`. Policy search: no setting has been measured better than the
    paper's yet, so ``"recommended"`` is the paper's text (:data:`PAPER_TEXT_LAP3`) there.
    """
    check_preset(name)
    _check_family(family)
    learned = family == "pets-nav"
    if learned:  # planning in a learned model of a navigation task: as navigation
        family, task = "nav", (task or "").removeprefix("pets-")
    if family == "synthetic":
        return {**PAPER_LAP3, "cp": 1.0} if name == "paper" else {}
    if name == "recommended" and family == "nav":  # novelty, continuations: measured on the simulator
        nav = {} if learned else {**nav_schedule(budget), "suffix": NAV_SUFFIX}
        return {**RECOMMENDED_PLANNING_LAP3, "latent": "features", **nav}
    if name == "recommended" and family == "minigrid":
        return {**PAPER_LAP3, "latent": "features", **RECOMMENDED_MINIGRID_LAP3}
    if name == "recommended" and family in ("control", "pets"):
        return {**RECOMMENDED_CONTROL_LAP3, "latent": "features"}
    if family == "molecules":
        if name == "paper":
            return {**PAPER_LAP3, "latent": "features", "cp": MOLECULE_CP}
        return {**RECOMMENDED_PLANNING_LAP3, "latent": "features", **RECOMMENDED_MOLECULE_LAP3}
    if family == "compiler":
        if name == "paper":
            return {**PAPER_LAP3, "latent": "features", **COMPILER_LAP3}
        return {**RECOMMENDED_PLANNING_LAP3, "latent": "features", **COMPILER_LAP3, "cp": 0.5}
    cp = PAPER_CP.get(task or "", PAPER_CP_DEFAULT) if family in ("nav", "nav-policy") else PAPER_CP_DEFAULT
    # Recommended on policy search: the paper's text, as measured there (the
    # authors' code-level choices have not been measured better on those families).
    base = PAPER_LAP3 if name == "paper" else PAPER_TEXT_LAP3
    return {**base, "latent": "features", "cp": cp}


def lamcts_options(family: str = "synthetic", task: str | None = None) -> dict[str, Any]:
    """LaMCTS "tuned similarly to" LaP3 (appendix G): the authors' tree settings and Cp, on top
    of LaMCTS's own mean UCB, partition on x and region-restricted CMA-ES."""
    _check_family(family)
    if family == "synthetic":
        return {}
    cp = PAPER_CP.get(task or "", PAPER_CP_DEFAULT)
    return dict(n_init=50, leaf_size=20, cp=cp, ucb="sqrt", normalize=False, sigma_min=1.0)


def preset(name: str, method: str, family: str = "synthetic", task: str | None = None,
           budget: int | None = None) -> Preset:
    """The options preset ``name`` gives ``method`` on a task of ``family``.

    Args:
        name: ``"paper"`` or ``"recommended"``.
        method: A registered optimiser name; methods without tuned settings get none.
        family: One of :data:`FAMILIES` (``"synthetic"``, ``"nav"``, ``"minigrid"``,
            ``"control"``, ``"pets"``, ``"pets-nav"``, ...).
        task: The task name (Cp differs on SelectObj).
        budget: Evaluations the method will get, or None for the family's default (the
            recommended navigation LaP3 rebuilds sooner below 500 rollouts, :func:`nav_schedule`).

    Raises:
        ValueError: for an unknown preset or family.
    """
    check_preset(name)
    _check_family(family)
    if method == "lap3":
        opts = lap3_options(name, family, task, budget)
    elif method == "lamcts":
        opts = lamcts_options(family, task)
    elif method in ("cem", "cmaes", "icem", "mppi") and family in SIGMA_INIT:
        opts = {"sigma": SIGMA_INIT[family]}
    elif method == "nevergrad" and family == "compiler":
        opts = {"choices": 46}  # 45 categorical variables of 46 passes
    elif method == "opentuner" and family == "compiler":
        opts = {"choices": 46}
    elif method == "random" and family == "nav" and name == "paper":
        opts = {"sigma": PAPER_RS_SIGMA}
    else:
        opts = {}
    planner: dict[str, Any] = {}
    task_opts: dict[str, Any] = {}
    if family in ("nav", "minigrid", "compiler", "molecules", "control") and method != "lap3":
        task_opts["latent"] = "none"  # only LaP3 partitions on features: skip rendering, the CNN
    if family == "control" and method == "lap3" and name == "recommended":
        task_opts["latent"] = "none"  # the plans partition better than the rollout states
    if family == "minigrid" and method == "lap3" and name == "recommended":
        task_opts["latent"] = "state"  # the state latent (lap3.latents.grid_state)
    if family in ("nav", "pets-nav") and name == "recommended":
        corr = nav_action_corr(task, budget) if (method, family) == ("lap3", "nav") else ACTION_CORR
        planner = {"action_corr": corr}
        task_opts["success"] = "strict"
    if name == "paper" and method == "lap3" and family in ("nav", "minigrid", "compiler", "molecules"):
        planner = dict(PAPER_PLANNER)
        if family == "nav":
            task_opts["latent"] = "cnn-authors"
    note = ""
    if name == "recommended" and method == "lap3" and family == "nav-policy":
        note = (f"the recommended LaP3 on {family} tasks is the paper's: no other setting has been "
                "measured better there yet")
    return Preset(name, opts, planner, task_opts, note)
