"""LaMCTS-parameter: a linear closed-loop policy's weights as the search space (appendix F.4, table 10).

Appendix F.4 runs "essentially the original LaMCTS adapted to path planning": instead of an
open-loop action sequence, LaMCTS searches "the parameters of a linear policy for outputting
actions given states", "featurizing with the same randomly initialized CNN as LaP3". Here
:class:`NavPolicyObjective` turns a navigation episode (appendix H.1; docs/tasks.md §1) into a batched
objective over flattened policy weights::

    x (P,) = W.ravel(),  W (k + 1, 2),   a_t = [phi(s_t), 1] @ W,   P = 2 (k + 1)

so row j of W holds feature j's weights on (a0, a1) and the last row the biases. B policies are
rolled out in parallel, step by step, with the simulator's rules (:func:`nav_transition` is the
move-or-reject rule of :meth:`lap3.envs.nav.sim.NavSim.rollout` for B different states; the
episode bookkeeping below is that method's, so a policy rollout equals a loop over
:meth:`~lap3.envs.nav.sim.NavSim.step` bit for bit, which the tests check).

State features phi (``features=``):

* ``"state"`` (k = 4): the agent position normalised to [-1, 1] over the floor plan, and
  sin / cos of the heading (the direction of the last action: the only memory the state has).
* ``"cnn"`` (k = 480 for the paper's 60 x 80 frames): the paper's untrained random 3-D CNN
  (:class:`lap3.latents.nav_cnn.CNNFeaturizer`, seeded by the environment seed, as the LaP3 objective's)
  on a one-frame clip of the agent's current top-down frame; the size comes from
  :meth:`~lap3.latents.nav_cnn.CNNFeaturizer.n_features` (1 frame). The encoding is **exact**, no
  approximation: a frame is the layout's static background with the agent's pixels painted over
  it, so it is a function of the set of agent pixels alone (the background holds no agent-coloured
  pixel; checked). That set is computed cheaply for every (position, heading) and used as the key
  of a per-objective cache; only frames never seen before are rendered and encoded (the CNN is
  not linear through its max-pools, so contributions cannot simply be summed). In a 2000-rollout
  LaMCTS trial about 6,000-25,000 distinct frames get encoded for 140,000-310,000 look-ups. The
  features are then affine-normalised: ``phi = (CNN(frame - background) - CNN(0)) / scale`` where
  ``CNN(0)`` is the agent-free frame's constant code and ``scale`` the mean norm of the agent's
  contribution over 16 headings at the start (so ||phi|| is about 1). The shift only moves the
  bias row; the scale sets the prior.

A second exact shortcut serves both choices: the policy sees only the pose, so an agent whose pose
did not change over a step is at a fixed point of the closed loop and is carried to the timeout
without being simulated further (see :meth:`NavPolicyObjective.rollout`).

Prior (:attr:`NavPolicyObjective.space`): N(0, sigma0^2 I) with sigma0 = :data:`POLICY_SIGMA` = 1.
Both feature vectors have norm about 1 ("cnn", by the scaling) to 1.7 ("state": sin^2 + cos^2 = 1
plus the position in [-1, 1]^2), so a unit-variance weight vector gives pre-tanh actions of
standard deviation about 1.4-2 (features and bias): the prior's policies range from gentle to
saturated steering (tanh saturates beyond about 2), and the LaMCTS preset's CMA-ES step-size floor
(``sigma_min=1``) is on the same scale. The open-loop tasks' sigma 8 (docs/algorithm.md §2) is for
raw actions, not for weights.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from lap3.envs.nav.layouts import FloatArray, disc_hits
from lap3.space import Space
from lap3.tasks.nav import NAV_TASKS

POLICY_FEATURES = ("state", "cnn")
POLICY_SIGMA = 1.0
"""Prior standard deviation of every policy weight (see the module docstring)."""
_CALIBRATION_HEADINGS = 16


def nav_transition(layout: Any, pos: FloatArray, actions: FloatArray) -> FloatArray:
    """The simulator's move rule for B independent agents (docs/tasks.md §1).

    Proposes (dx, dz) = s (tanh(a1), tanh(a0)) and rejects the whole step where the agent disc
    would hit a wall or a box, with the same floating-point operations as
    :meth:`lap3.envs.nav.sim.NavSim.rollout` (so results agree bit for bit). Episode ends and
    rewards are not handled here.

    Args:
        layout: The :class:`~lap3.envs.nav.layouts.NavLayout`.
        pos: Agent centres (x, z), shape (B, 2).
        actions: Raw actions (a0, a1), shape (B, 2), no NaN.

    Returns:
        The new centres, (B, 2).
    """
    s = layout.step_size
    th = np.tanh(actions)
    move = np.empty_like(th)
    move[:, 0] = s * th[:, 1]  # dx = s tanh(a1)
    move[:, 1] = s * th[:, 0]  # dz = s tanh(a0)
    prop = pos + move
    ok = ~disc_hits(prop, np.asarray(layout.walls, dtype=np.float64),
                    np.asarray(layout.goals, dtype=np.float64), layout.object_radius)
    out: FloatArray = np.where(ok[:, None], prop, pos)
    return out


def _check_task(task: str) -> str:
    if task not in NAV_TASKS:
        raise ValueError(f"task: unknown navigation task {task!r}; choose from {', '.join(NAV_TASKS)}")
    return task


class _CNNStateFeatures:
    """Exact, cached random-CNN features of single frames (module docstring)."""

    def __init__(self, layout: Any, seed: int) -> None:
        from lap3.envs.nav import render
        from lap3.latents.nav_cnn import CNNFeaturizer

        self.layout = layout
        self.featurizer = CNNFeaturizer.from_layout(layout, seed=seed)
        bg = self.featurizer.background
        if (bg == np.asarray(render.AGENT_COLOUR, dtype=np.uint8)).all(axis=2).any():
            raise ValueError("background contains agent-coloured pixels: frames are not keyed by the agent")
        self.n_features = self.featurizer.n_features(1)
        self._pixels = render._agent_pixels  # the renderer's own rasteriser: keys match frames
        self._render = render.render_frames
        self._frame_size = int(bg.shape[0] * bg.shape[1])
        self._index: dict[bytes, int] = {}
        self._table = np.zeros((1024, self.n_features))  # rows 0 .. len(_index) - 1 in use; grown x2
        self.n_encoded = 0
        self.n_lookups = 0
        empty = self.featurizer.encode(np.ascontiguousarray(bg)[None, None].copy())
        self._zero = empty[0].astype(np.float64)
        start = np.broadcast_to(np.asarray(layout.start, dtype=np.float64), (_CALIBRATION_HEADINGS, 2))
        heads = np.linspace(-np.pi, np.pi, _CALIBRATION_HEADINGS, endpoint=False)
        frames = self._render(layout, np.ascontiguousarray(start), heads)
        raw = self.featurizer.encode(frames[:, None]).astype(np.float64) - self._zero
        norm = float(np.linalg.norm(raw, axis=1).mean())
        self._scale = norm if norm > 0.0 else 1.0

    def _raw(self, pos: FloatArray, heads: FloatArray) -> FloatArray:
        """CNN(frame - background) - CNN(0) of the frames at (pos, heads), via the cache."""
        n = len(pos)
        idx = self._pixels(self.layout, pos, heads, np.arange(n, dtype=np.intp))
        frame, pix = np.divmod(idx, self._frame_size)
        bounds = np.searchsorted(frame, np.arange(n + 1))
        pix32 = pix.astype(np.int32)
        keys = [pix32[bounds[i]: bounds[i + 1]].tobytes() for i in range(n)]
        rows = np.empty(n, dtype=np.intp)
        new: dict[bytes, int] = {}
        miss: list[int] = []
        for i, key in enumerate(keys):
            r = self._index.get(key)
            if r is None:
                r = new.get(key)
                if r is None:
                    r = new[key] = len(self._index) + len(new)
                    miss.append(i)
            rows[i] = r
        self.n_lookups += n
        if miss:
            m = np.asarray(miss, dtype=np.intp)
            frames = self._render(self.layout, pos[m], heads[m])
            z = self.featurizer.encode(frames[:, None]).astype(np.float64) - self._zero
            used = len(self._index)
            if used + len(m) > len(self._table):
                grown = np.zeros((max(2 * len(self._table), used + len(m)), self.n_features))
                grown[:used] = self._table[:used]
                self._table = grown
            self._table[used: used + len(m)] = z / self._scale
            self._index.update(new)
            self.n_encoded += len(m)
        out: FloatArray = self._table[rows]
        return out

    def __call__(self, pos: FloatArray, heads: FloatArray) -> FloatArray:
        return self._raw(pos, heads)


@dataclass(eq=False)
class NavPolicyObjective:
    """A navigation episode as an objective over linear-policy weights (appendix F.4).

    ``objective(X (B, P)) -> (returns (B,), None)``: the returns (higher is better) of B
    closed-loop policies rolled out in parallel; no features (LaMCTS partitions on x itself).

    Args:
        task: ``"MazeS3"``, ``"FourRooms"`` or ``"SelectObj"``.
        seed: Environment seed (trial i uses seed i); also seeds the random CNN, as in
            :class:`lap3.tasks.nav.NavObjective`.
        features: ``"state"`` or ``"cnn"`` (module docstring).
        sigma0: Prior standard deviation of the weights (default :data:`POLICY_SIGMA`).

    Attributes:
        layout: The episode's :class:`~lap3.envs.nav.layouts.NavLayout`.
        sim: Its :class:`~lap3.envs.nav.sim.NavSim` (for the start state and final rewards).
        n_features: k, the number of state features (bias excluded).
        dim: P = 2 (k + 1).
    """

    task: str
    seed: int
    features: str = "state"
    sigma0: float = POLICY_SIGMA
    layout: Any = field(init=False)
    sim: Any = field(init=False)
    n_features: int = field(init=False)
    action_dim: int = field(init=False, default=2)
    vectorized: bool = field(init=False, default=True)
    optimum: float | None = field(init=False, default=None)
    _cnn: _CNNStateFeatures | None = field(init=False, default=None, repr=False)

    def __post_init__(self) -> None:
        _check_task(self.task)
        if self.features not in POLICY_FEATURES:
            raise ValueError(f"features: expected one of {', '.join(POLICY_FEATURES)}, got {self.features!r}")
        if not (isinstance(self.sigma0, int | float) and np.isfinite(self.sigma0) and self.sigma0 > 0):
            raise ValueError(f"sigma0: expected a finite number > 0, got {self.sigma0!r}")
        from lap3.envs.nav.layouts import make_layout
        from lap3.envs.nav.sim import NavSim

        self.layout = make_layout(self.task, self.seed)
        self.sim = NavSim(self.layout)
        if self.features == "cnn":
            self._cnn = _CNNStateFeatures(self.layout, self.seed)
            self.n_features = self._cnn.n_features
        else:
            self.n_features = 4

    # -- shapes ------------------------------------------------------------------------------
    @property
    def horizon(self) -> int:
        """Episode length T."""
        return int(self.layout.horizon)

    @property
    def dim(self) -> int:
        """Size of x: 2 (k + 1) (features plus bias, two actions)."""
        return (self.n_features + 1) * self.action_dim

    @property
    def space(self) -> Space:
        """Unbounded search space with prior N(0, sigma0^2 I) over the weights."""
        return Space.gaussian(0.0, self.sigma0, dim=self.dim)

    @property
    def cache_stats(self) -> dict[str, int]:
        """CNN frame cache use: ``{"lookups": ..., "encoded": ...}`` (zeros for ``"state"``)."""
        if self._cnn is None:
            return {"lookups": 0, "encoded": 0}
        return {"lookups": self._cnn.n_lookups, "encoded": self._cnn.n_encoded}

    def weights(self, X: Any) -> FloatArray:
        """Candidates (B, P), (P,), (B, k + 1, 2) or (k + 1, 2) as weights (B, k + 1, 2) (row k: biases)."""
        a = np.asarray(X, dtype=np.float64)
        wshape = (self.n_features + 1, self.action_dim)
        flat = a.ndim in (1, 2) and a.shape[-1] == self.dim
        if not (flat or (a.ndim in (2, 3) and a.shape[-2:] == wshape)):
            raise ValueError(f"X: expected shape (B, {self.dim}), ({self.dim},) or (B, {wshape[0]}, 2), "
                             f"got {a.shape}")
        if not np.isfinite(a).all():
            raise ValueError("X: policy weights must be finite")
        return a.reshape(-1, self.n_features + 1, self.action_dim)

    # -- policy --------------------------------------------------------------------------------
    def state_features(self, pos: Any, heading: Any) -> FloatArray:
        """phi(s) for agent centres ``pos`` (B, 2) and headings (B,): (B, k)."""
        p = np.asarray(pos, dtype=np.float64)
        h = np.asarray(heading, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != 2 or h.shape != (len(p),):
            raise ValueError(f"pos, heading: expected shapes (B, 2) and (B,), got {p.shape} and {h.shape}")
        if self._cnn is not None:
            return self._cnn(np.ascontiguousarray(p), np.ascontiguousarray(h))
        x0, z0, x1, z1 = (float(v) for v in self.layout.floor)
        out = np.empty((len(p), 4))
        out[:, 0] = 2.0 * (p[:, 0] - x0) / (x1 - x0) - 1.0
        out[:, 1] = 2.0 * (p[:, 1] - z0) / (z1 - z0) - 1.0
        out[:, 2] = np.sin(h)
        out[:, 3] = np.cos(h)
        return out

    @staticmethod
    def policy_actions(W: FloatArray, phi: FloatArray) -> FloatArray:
        """a = [phi, 1] @ W per row: W (B, k + 1, 2), phi (B, k) -> (B, 2); rows independent."""
        a: FloatArray = np.einsum("bk,bkm->bm", phi, W[:, :-1]) + W[:, -1]
        return a

    def rollout(self, X: Any) -> tuple[Any, FloatArray]:
        """Closed-loop rollouts of B policies from the episode's start.

        Exact shortcut: the policy sees only the pose (position, heading), so an agent whose
        pose did not change over a step (its move rejected, the same heading) takes the same
        action again and stays put for the rest of the episode; such agents are no longer
        simulated, only carried to the timeout (2/3 of all steps for prior draws on MazeS3).

        Returns:
            ``(rollout, actions)``: a :class:`~lap3.envs.nav.sim.Rollout` (record_every 20, as
            the open-loop objective's) and the actions taken, (B, T, 2), zeros after an early
            end. Executing a row of ``actions`` open-loop reproduces that row's rollout.
        """
        from lap3.envs.nav.sim import Rollout

        W = self.weights(X)
        B, T = len(W), self.horizon
        lay = self.layout
        st = self.sim.initial_state()
        pos = np.broadcast_to(st.pos, (B, 2)).copy()
        hd = np.full(B, float(st.heading))
        positions = np.empty((B, T + 1, 2))
        headings = np.empty((B, T + 1))
        alive = np.zeros((B, T + 1), dtype=bool)
        actions = np.zeros((B, T, 2))
        positions[:, 0], headings[:, 0], alive[:, 0] = pos, hd, True
        running = np.ones(B, dtype=bool)
        frozen = np.zeros(B, dtype=bool)  # at a fixed point of the closed loop
        frozen_at = np.full(B, T, dtype=np.int64)  # first step index repeating the last action
        last_a = np.zeros((B, 2))
        success = np.zeros(B, dtype=bool)
        returns = np.zeros(B)
        end_t = np.zeros(B, dtype=np.int64)
        goal = np.asarray(lay.goals, dtype=np.float64)[0]
        r2 = lay.success_radius * lay.success_radius
        t = 0
        while t < T:
            act = np.flatnonzero(running & ~frozen)
            if len(act) == 0:
                break
            t += 1
            a = self.policy_actions(W[act], self.state_features(pos[act], hd[act]))
            actions[act, t - 1] = a
            last_a[act] = a
            new_pos = nav_transition(lay, pos[act], a)
            new_hd = np.arctan2(a[:, 0], a[:, 1])
            stuck = act[(new_pos == pos[act]).all(axis=1) & (new_hd == hd[act])]
            frozen[stuck] = True
            frozen_at[stuck] = t
            pos[act], hd[act] = new_pos, new_hd
            positions[:, t], headings[:, t], alive[:, t] = pos, hd, running
            end_t[running] = t
            if lay.early_end:  # a frozen agent was checked where it stands already
                dx = pos[:, 0] - goal[0]
                dz = pos[:, 1] - goal[1]
                hit = running & (dx * dx + dz * dz < r2)
                if hit.any():
                    returns[hit] += 1.0 - 0.2 * t / T
                    success |= hit
                    running &= ~hit
        # Carry what is left (frozen agents) to the timeout, and hold ended ones.
        positions[:, t + 1:] = pos[:, None]
        headings[:, t + 1:] = hd[:, None]
        alive[:, t + 1:] = running[:, None]
        steps = np.arange(T)
        rep = frozen[:, None] & running[:, None] & (steps >= frozen_at[:, None])
        actions = np.where(rep[:, :, None], last_a[:, None, :], actions)
        if running.any():  # the timeout, t = T
            end_t[running] = T
            fr = self.sim.final_reward(pos)
            returns[running] += fr[running]
            if not lay.early_end:
                success[running] = fr[running] > 0.0
            running[:] = False
        frame_steps = np.arange(0, T + 1, 20, dtype=np.int64)
        ro = Rollout(returns, success, ~running, end_t, positions, headings, alive, frame_steps)
        return ro, actions

    def __call__(self, X: Any) -> tuple[FloatArray, None]:
        """Returns of candidates X (B, P), rolled out in parallel; no features."""
        ro, _ = self.rollout(X)
        return np.asarray(ro.returns, dtype=float), None

    def outcome(self, x: Any) -> dict[str, float]:
        """Run one policy: ``{"success": 0/1, "return": ..., "end_t": ...}`` (as NavObjective's)."""
        ro, _ = self.rollout(self.weights(x)[:1])
        return {"success": float(bool(ro.success[0])), "return": float(ro.returns[0]),
                "end_t": float(ro.end_t[0])}

    def plan(self, x: Any) -> FloatArray:
        """The open-loop action sequence (T, 2) one policy produces (zeros after an early end)."""
        _, actions = self.rollout(self.weights(x)[:1])
        return actions[0]


@dataclass(eq=False)
class PolicySearchTask:
    """:class:`NavPolicyObjective` in the runner's planning-trial protocol (appendix table 10).

    The "plan" is the weight vector, seen as P steps of one real (``horizon`` = P,
    ``action_dim`` = 1), so a planning trial (the :class:`~lap3.planning.planner.Planner`, budget, seed,
    success metrics) searches policy weights with any registered optimiser.
    """

    family: ClassVar[str] = "nav-policy"

    task: str
    seed: int = 0
    features: str = "cnn"
    objective: NavPolicyObjective = field(init=False)
    action_dim: int = field(init=False, default=1)
    optimum: float | None = field(init=False, default=None)

    def __post_init__(self) -> None:
        self.objective = NavPolicyObjective(self.task, self.seed, features=self.features)

    @classmethod
    def from_name(cls, name: str, seed: int = 0, features: str = "cnn") -> PolicySearchTask:
        """The task registered as ``"MazeS3-policy"`` etc. (see :mod:`lap3.tasks.registry`)."""
        if not isinstance(name, str) or not name.endswith("-policy"):
            raise ValueError(f"task: expected a name like 'MazeS3-policy', got {name!r}")
        return cls(name[: -len("-policy")], seed, features)

    @property
    def partition_latent(self) -> str:
        """The policy's return has no features: partition on the weights."""
        return "x"

    @property
    def horizon(self) -> int:
        """P, the number of weights."""
        return int(self.objective.dim)

    @property
    def space(self) -> Space:
        """The weights' prior."""
        return self.objective.space

    def __call__(self, X: Any) -> tuple[FloatArray, None]:
        """Returns of weight vectors X (B, P) (the objective itself)."""
        return self.objective(X)

    def initial_state(self) -> None:
        """No state: every policy starts from the episode's start."""
        return None

    def evaluate(self, state: Any, action_seqs: Any) -> tuple[FloatArray, None]:
        """Returns of the policies ``action_seqs`` (B, P, 1)."""
        X = np.asarray(action_seqs, dtype=float).reshape(-1, self.horizon)
        return self.objective(X)

    def outcome(self, plan: Any) -> dict[str, float]:
        """Run the policy with weights ``plan``."""
        return self.objective.outcome(np.asarray(plan, dtype=float).reshape(-1))


def policy_task_names() -> list[str]:
    """The runner's ``policy`` task family: the navigation tasks."""
    import lap3.envs.nav.sim  # noqa: F401

    return [f"{t}-policy" for t in NAV_TASKS]

