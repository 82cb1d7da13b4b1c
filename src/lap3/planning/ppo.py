"""PPO on the navigation tasks through stable-baselines3 (appendix G; needs the ``rl`` extra).

The paper lists PPO as "a standard reinforcement learning algorithm which operates in the parameter
space" and reports 0.0 / 0.0 / 31.3 +- 8.2 % success on MazeS3 / FourRooms / SelectObj (tables 5
and 10), "not systematically tuned". Here, as for the other methods, one trial plans one episode:
all copies of the vectorised environment replay the same layout (environment seed = trial seed),
the budget is counted in finished episodes (2000 = the paper's 2000 rollouts), and the result is
the trained policy's deterministic (mean-action) rollout of that episode, scored by
:meth:`lap3.envs.nav.sim.NavSim.rollout` as an open-loop plan.

Observation. The paper does not say what its PPO observed, so the choice here is ours: a small
state vector (agent centre, then each goal box centre, both mapped to [-1, 1] by the floor's
extent; sin and cos of the heading; the time fraction t / T). Rewards are the task's own sparse
return, paid on the episode's last step (appendix H.1). Every episode end, the timeout included, is a
true terminal (no value bootstrapping): with t / T observed, the time limit is part of the task.

torch and stable-baselines3 are imported on first use; without them :func:`ppo_plan` and
:func:`make_vec_env` raise ImportError naming ``pip install 'lap3[rl]'``.
"""

from __future__ import annotations

import functools
import sys
import time
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from lap3.envs.nav.layouts import FloatArray, NavLayout, disc_hits, make_layout
from lap3.envs.nav.sim import NavSim

if TYPE_CHECKING:
    from stable_baselines3.common.vec_env import VecEnv

BoolArray = NDArray[np.bool_]

ACTION_BOUND = 3.0
"""SB3 needs a bounded action box: raw actions are clipped to [-3, 3] before the simulator's tanh
(tanh(3) = 0.995, so nearly the full step s is reachable)."""

_INSTALL_HINT = "lap3.planning.ppo needs torch and stable-baselines3: pip install 'lap3[rl]'"

DEFAULT_PPO: dict[str, Any] = {"n_steps": 256, "batch_size": 256}
"""Options of :func:`ppo_plan` that differ from stable-baselines3's PPO defaults: with 8 copies a
rollout batch holds 2048 steps (SB3's single-environment default) and is learnt in minibatches of
256; everything else (learning rate 3e-4, 10 epochs, gamma 0.99, GAE 0.95, clip 0.2, a 64-64 tanh
MLP) is SB3's default, as the paper did not tune PPO."""


def _require() -> None:
    """Import torch and stable-baselines3, or raise ImportError with the install hint."""
    try:
        import stable_baselines3  # noqa: F401
        import torch  # noqa: F401
    except ImportError as exc:
        raise ImportError(_INSTALL_HINT) from exc


class NavBatch:
    """``n`` copies of one navigation episode stepped together in NumPy (docs/tasks.md §1 rules).

    Each copy keeps its own position, heading and step count; :meth:`step` applies one action per
    copy with exactly the arithmetic of :meth:`NavSim.rollout`, and :meth:`reset` puts chosen
    copies back at the layout's start.

    Args:
        layout: The episode's geometry.
        n: Number of copies.

    Raises:
        ValueError: If ``n < 1``.
    """

    def __init__(self, layout: NavLayout, n: int) -> None:
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
            raise ValueError(f"n must be a positive int, got {n!r}")
        self.layout = layout
        self.n = int(n)
        self._sim = NavSim(layout)
        self._walls = np.ascontiguousarray(layout.walls, dtype=np.float64)
        self._objects = np.ascontiguousarray(layout.goals, dtype=np.float64)
        fl = np.asarray(layout.floor, dtype=np.float64)
        self._centre = (fl[:2] + fl[2:]) / 2.0
        self._half = (fl[2:] - fl[:2]) / 2.0
        self._goal_obs = ((self._objects - self._centre) / self._half).reshape(-1)
        self.pos = np.zeros((self.n, 2))
        self.heading = np.zeros(self.n)
        self.t = np.zeros(self.n, dtype=np.int64)
        self.reset()

    @property
    def obs_dim(self) -> int:
        """Length of one observation: 2 + 2 G + 3 (G goal boxes)."""
        return 5 + self._goal_obs.size

    def reset(self, mask: BoolArray | None = None) -> None:
        """Put the copies selected by ``mask`` (all when None) at the start, heading 0, t = 0."""
        sel = np.ones(self.n, dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
        self.pos[sel] = self.layout.start
        self.heading[sel] = 0.0
        self.t[sel] = 0

    def obs(self) -> NDArray[np.float32]:
        """Observations (n, :attr:`obs_dim`): position, goal(s), sin/cos heading, t / T."""
        out = np.empty((self.n, self.obs_dim), dtype=np.float32)
        out[:, 0:2] = (self.pos - self._centre) / self._half
        out[:, 2:-3] = self._goal_obs
        out[:, -3] = np.sin(self.heading)
        out[:, -2] = np.cos(self.heading)
        out[:, -1] = self.t / self.layout.horizon
        return out

    def step(self, actions: Any) -> tuple[FloatArray, BoolArray, BoolArray]:
        """Apply one raw action (a0, a1) per copy; ended copies are left for the caller to reset.

        Args:
            actions: Array (n, 2), finite or +-inf, not NaN.

        Returns:
            (rewards (n,), done (n,), success (n,)): the reward of this step (non-zero only on an
            episode's last step), whether the episode ended here and whether it was a success.

        Raises:
            ValueError: For a wrong shape or NaN actions.
        """
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != (self.n, 2):
            raise ValueError(f"actions must have shape ({self.n}, 2), got {a.shape}")
        if np.isnan(a).any():
            raise ValueError("actions contain NaN")
        lay = self.layout
        T, s = lay.horizon, lay.step_size
        th = np.tanh(a)
        move = np.empty((self.n, 2))
        move[:, 0] = s * th[:, 1]  # dx = s tanh(a1)
        move[:, 1] = s * th[:, 0]  # dz = s tanh(a0)
        prop = self.pos + move
        ok = ~disc_hits(prop, self._walls, self._objects, lay.object_radius)
        self.pos = np.where(ok[:, None], prop, self.pos)
        self.heading = np.arctan2(a[:, 0], a[:, 1])
        self.t = self.t + 1
        rewards = np.zeros(self.n)
        success = np.zeros(self.n, dtype=bool)
        if lay.early_end:
            dx = self.pos[:, 0] - self._objects[0, 0]
            dz = self.pos[:, 1] - self._objects[0, 1]
            r = lay.success_radius
            success = dx * dx + dz * dz < r * r
            rewards[success] = 1.0 - 0.2 * self.t[success] / T
        timeout = (self.t >= T) & ~success
        if timeout.any():
            fr = self._sim.final_reward(self.pos)
            rewards[timeout] += fr[timeout]
            if not lay.early_end:
                success = timeout & (fr > 0.0)
        return rewards, success | timeout, success


@functools.cache
def _vec_env_class() -> Callable[[NavLayout, int], VecEnv]:
    """Build :class:`NavVecEnv` on first use (it subclasses stable-baselines3's VecEnv)."""
    _require()
    from gymnasium import spaces
    from stable_baselines3.common.vec_env import VecEnv

    class NavVecEnv(VecEnv):
        """stable-baselines3 ``VecEnv`` of ``n_envs`` copies of one navigation episode.

        Ended copies restart at once (SB3's convention); their info holds
        ``terminal_observation``, ``episode`` ({"r", "l", "t"}) and ``is_success``. The env also
        keeps :attr:`episode_returns` and :attr:`episode_successes`, in the order episodes end
        (copies ending on the same step in index order), and :attr:`env_steps`.

        Args:
            layout: The episode's geometry (:func:`~lap3.envs.nav.layouts.make_layout`).
            n_envs: Number of copies.
        """

        def __init__(self, layout: NavLayout, n_envs: int = 8) -> None:
            self.batch = NavBatch(layout, n_envs)
            self.render_mode: str | None = None
            obs_space = spaces.Box(-1.0, 1.0, shape=(self.batch.obs_dim,), dtype=np.float32)
            # Raw actions, as NavSim takes them (it squashes them with tanh); SB3 needs a bounded box.
            act_space = spaces.Box(-ACTION_BOUND, ACTION_BOUND, shape=(2,), dtype=np.float32)
            super().__init__(self.batch.n, obs_space, act_space)
            self._actions = np.zeros((self.batch.n, 2))
            self._ret = np.zeros(self.batch.n)
            self.episode_returns: list[float] = []
            self.episode_successes: list[bool] = []
            self.env_steps = 0
            self._t0 = time.perf_counter()

        @property
        def layout(self) -> NavLayout:
            """The episode's geometry."""
            return self.batch.layout

        def reset(self) -> NDArray[np.float32]:
            """Restart every copy; returns the observations (n_envs, obs_dim)."""
            self.batch.reset()
            self._ret[:] = 0.0
            self._reset_seeds()
            self._reset_options()
            return self.batch.obs()

        def step_async(self, actions: np.ndarray) -> None:
            """Store the actions (n_envs, 2) for :meth:`step_wait`."""
            self._actions = np.asarray(actions, dtype=np.float64).reshape(self.batch.n, 2)

        def step_wait(self) -> tuple[NDArray[np.float32], NDArray[np.float32], BoolArray,
                                     list[dict[str, Any]]]:
            """Step every copy; returns (obs, rewards, dones, infos) in SB3's layout."""
            lengths = self.batch.t + 1
            rewards, done, success = self.batch.step(self._actions)
            self.env_steps += self.batch.n
            self._ret += rewards
            infos: list[dict[str, Any]] = [{} for _ in range(self.batch.n)]
            if done.any():
                term_obs = self.batch.obs()
                wall = time.perf_counter() - self._t0
                for i in np.flatnonzero(done):
                    ret = float(self._ret[i])
                    infos[i] = {"terminal_observation": term_obs[i], "TimeLimit.truncated": False,
                                "is_success": bool(success[i]),
                                "episode": {"r": ret, "l": int(lengths[i]), "t": round(wall, 6)}}
                    self.episode_returns.append(ret)
                    self.episode_successes.append(bool(success[i]))
                self.batch.reset(done)
                self._ret[done] = 0.0
            return self.batch.obs(), rewards.astype(np.float32), done, infos

        def close(self) -> None:
            """Nothing to release."""

        def _indices(self, indices: Any) -> list[int]:
            if indices is None:
                return list(range(self.batch.n))
            if isinstance(indices, int | np.integer):
                return [int(indices)]
            return [int(i) for i in indices]

        def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
            """The attribute of this (shared) env, once per index."""
            return [getattr(self, attr_name) for _ in self._indices(indices)]

        def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
            """Set an attribute of the shared env."""
            setattr(self, attr_name, value)

        def env_method(self, method_name: str, *method_args: Any, indices: Any = None,
                       **method_kwargs: Any) -> list[Any]:
            """Call a method of the shared env once per index."""
            return [getattr(self, method_name)(*method_args, **method_kwargs)
                    for _ in self._indices(indices)]

        def env_is_wrapped(self, wrapper_class: Any, indices: Any = None) -> list[bool]:
            """No copy is a wrapped gymnasium env."""
            return [False for _ in self._indices(indices)]

    return NavVecEnv


def __getattr__(name: str) -> Any:
    if name == "NavVecEnv":
        return _vec_env_class()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def make_vec_env(task: str | NavLayout, seed: int = 0, n_envs: int = 8) -> VecEnv:
    """The SB3 ``VecEnv`` (``NavVecEnv``) of ``n_envs`` copies of one episode.

    Args:
        task: Task name ("MazeS3", "FourRooms", "SelectObj") or a ready :class:`NavLayout`.
        seed: Environment seed (ignored for a layout).
        n_envs: Number of copies.

    Raises:
        ImportError: Without the ``rl`` extra.
    """
    _require()
    layout = task if isinstance(task, NavLayout) else make_layout(task, seed)
    return _vec_env_class()(layout, n_envs)


def policy_plan(model: Any, layout: NavLayout) -> FloatArray:
    """Roll ``model``'s deterministic policy out on ``layout``; the actions as a plan (T, 2).

    Actions after an early end are zero (the simulator ignores them), so
    ``NavSim(layout).rollout(initial_state, plan[None])`` replays the episode.
    """
    batch = NavBatch(layout, 1)
    plan = np.zeros((layout.horizon, 2))
    for k in range(layout.horizon):
        act, _ = model.predict(batch.obs(), deterministic=True)
        plan[k] = np.asarray(act, dtype=np.float64).reshape(2)
        _, done, _ = batch.step(plan[k: k + 1])
        if done[0]:
            break
    return plan


def ppo_plan(task: str, seed: int, episodes: int = 2000, n_envs: int = 8, *,
             callback: Any = None, torch_threads: int | None = 1, verbose: int = 0,
             **ppo_kwargs: Any) -> tuple[FloatArray, dict[str, Any]]:
    """Train SB3's PPO on one episode of ``task`` for ``episodes`` episodes and return its plan.

    Training stops on the step where the ``episodes``-th episode ends (the rollout batch then in
    progress is not learnt from). The result is the deterministic policy's rollout of the episode
    (:func:`policy_plan`), scored by :meth:`NavSim.rollout`.

    Args:
        task: "MazeS3", "FourRooms" or "SelectObj".
        seed: Trial seed: the environment seed and SB3's ``seed``.
        episodes: Episode budget (the paper's 2000 rollouts).
        n_envs: Copies of the episode stepped together.
        callback: Extra SB3 callback(s), run after the budget check.
        torch_threads: If not None, ``torch.set_num_threads`` is called with it (1 keeps runs
            reproducible and polite on small machines).
        verbose: SB3 verbosity.
        **ppo_kwargs: Options of ``stable_baselines3.PPO`` overriding :data:`DEFAULT_PPO` (e.g.
            ``n_steps``, ``batch_size``, ``learning_rate``, ``gamma``, ``policy_kwargs``);
            ``device`` defaults to "cpu".

    Returns:
        (plan (T, 2) of raw actions, info) with info keys "success", "return", "end_t" (the
        plan's outcome), "wall" (seconds), "env_steps" (simulator steps of all copies),
        "episodes" (episodes finished), "best_return" and "best_success" (best training episode
        among the first ``episodes``), "train_success_rate".

    Raises:
        ImportError: Without the ``rl`` extra.
        ValueError: For a non-positive ``episodes``.
    """
    _require()
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback, CallbackList

    if isinstance(episodes, bool) or not isinstance(episodes, int | np.integer) or episodes < 1:
        raise ValueError(f"episodes must be a positive int, got {episodes!r}")
    if torch_threads is not None:
        torch.set_num_threads(int(torch_threads))
    t0 = time.perf_counter()
    env: Any = make_vec_env(task, seed, n_envs)

    class _Budget(BaseCallback):
        def _on_step(self) -> bool:
            return len(env.episode_returns) < episodes

    cbs: list[Any] = [_Budget()]
    if callback is not None:
        cbs.extend(callback if isinstance(callback, Sequence) else [callback])
    opts = {**DEFAULT_PPO, "device": "cpu", **ppo_kwargs}
    model = PPO("MlpPolicy", env, seed=int(seed), verbose=verbose, **opts)
    if opts.get("tensorboard_log") is None:
        # SB3's own logger makes a tempdir/SB3-<time> folder at every learn(), even when it
        # writes nothing there: log to stdout only (verbose) or nowhere.
        from stable_baselines3.common.logger import HumanOutputFormat, Logger

        model.set_logger(Logger(None, [HumanOutputFormat(sys.stdout)] if verbose else []))
    # Every copy ends an episode at least every T steps, so ceil(episodes / n) rounds of T steps
    # per copy reach the budget; the callback stops training there.
    rounds = -(-int(episodes) // env.num_envs)
    model.learn(total_timesteps=rounds * env.num_envs * env.layout.horizon + env.num_envs,
                callback=CallbackList(cbs))
    layout: NavLayout = env.layout
    plan = policy_plan(model, layout)
    sim = NavSim(layout)
    ro = sim.rollout(sim.initial_state(), plan[None], record_every=layout.horizon)
    rets = np.asarray(env.episode_returns[:episodes])
    succ = np.asarray(env.episode_successes[:episodes], dtype=bool)
    info = {
        "success": bool(ro.success[0]),
        "return": float(ro.returns[0]),
        "end_t": int(ro.end_t[0]),
        "wall": time.perf_counter() - t0,
        "env_steps": int(env.env_steps),
        "episodes": len(env.episode_returns),
        "best_return": float(rets.max()) if rets.size else float("nan"),
        "best_success": bool(succ.any()),
        "train_success_rate": float(succ.mean()) if succ.size else 0.0,
    }
    return plan, info
