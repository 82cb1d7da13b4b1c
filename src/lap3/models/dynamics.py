"""A learned transition model for model-based planning: PETS (Chua et al., NeurIPS 2018), as the
paper's appendices C and E plug random shooting, CEM and LaP3 into it.

:class:`DynamicsModel` wraps a :class:`~lap3.models.ensemble.ProbabilisticEnsemble` over
inputs ``(obs, action)`` and targets ``(next_obs - obs, reward)`` (the reward is one more output
when ``learn_reward``), both normalised by statistics of the training data (a standard
deviation below ``std_floor`` is replaced by 1, as PETS does). :meth:`DynamicsModel.fit`
trains each member on its own bootstrap resample with Adam, watches a held-out split and keeps
the best validation snapshot (early stopping with ``patience``).

:meth:`DynamicsModel.propagate` scores candidate action sequences by trajectory sampling TS-inf:
every candidate gets P particles, particle p follows member ``p // (P / E)`` for the whole
trajectory, each next state is drawn from that member's Gaussian, a step's reward is the
member's mean reward (or ``reward_fn``), a particle earns nothing after ``termination`` fires,
and a candidate's return is the mean over its particles of their summed rewards. All B * P
particles advance together (one batched forward per step), so
``evaluate=lambda s, seqs: model.propagate(s, seqs)`` is a :class:`lap3.Planner` rollout.

Arrays in and out are NumPy (float64 out); the work is torch float32 under ``no_grad``. Every
random draw uses a private ``torch.Generator`` seeded from ``seed`` (or from the model's own
stream when ``seed`` is None), so results repeat per seed and torch's global state is untouched.
Weights and statistics save to ``.npz`` (no pickle): :meth:`DynamicsModel.to_npz`,
:meth:`DynamicsModel.from_npz`.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

try:
    import torch
except ImportError as exc:  # pragma: no cover - exercised with torch hidden in the tests
    raise ImportError("lap3.models needs torch: pip install 'lap3[torch]' (or pip install torch)") from exc

from lap3.models.ensemble import ProbabilisticEnsemble, gaussian_nll

FloatArray = NDArray[np.float64]
RewardFn = Callable[[FloatArray, FloatArray, FloatArray], ArrayLike]
"""``reward_fn(obs (N, obs_dim), action (N, A), next_obs (N, obs_dim)) -> rewards (N,)``."""
TerminationFn = Callable[[FloatArray], ArrayLike]
"""``termination(next_obs (N, obs_dim)) -> done (N,)`` (booleans)."""


@dataclass(frozen=True)
class Prediction:
    """Per-member Gaussian predictions of :meth:`DynamicsModel.predict`, in the data's units.

    Attributes:
        next_obs: Mean next observation of each member, (E, N, obs_dim).
        next_obs_var: Its variance (aleatoric, per member), (E, N, obs_dim).
        reward: Mean reward of each member, (E, N), or None without ``learn_reward``.
        reward_var: Its variance, (E, N), or None.
    """

    next_obs: FloatArray
    next_obs_var: FloatArray
    reward: FloatArray | None
    reward_var: FloatArray | None

    @property
    def mean_next_obs(self) -> FloatArray:
        """The ensemble's mean next observation, (N, obs_dim)."""
        return self.next_obs.mean(axis=0)


def _pos_int(name: str, v: Any, low: int = 1) -> int:
    if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < low:
        raise ValueError(f"{name}: expected an integer >= {low}, got {v!r}")
    return int(v)


def _array(name: str, x: Any, shape: tuple[int | None, ...]) -> FloatArray:
    """``x`` as a finite float64 array of ``shape`` (None: any size), or a ValueError."""
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: expected numbers, got {type(x).__name__}") from exc
    dims = ", ".join("N" if s is None else str(s) for s in shape)
    want = f"({dims},)" if len(shape) == 1 else f"({dims})"
    if a.ndim != len(shape) or any(s is not None and s != d for s, d in zip(shape, a.shape, strict=True)):
        raise ValueError(f"{name}: expected shape {want}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: contains NaN or inf")
    return a


def _seed(name: str, v: Any) -> int:
    if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 0:
        raise ValueError(f"{name}: expected a non-negative integer or None, got {v!r}")
    return int(v)


class DynamicsModel(torch.nn.Module):
    """PETS's probabilistic-ensemble transition model (see the module docstring).

    Args:
        obs_dim: Size of an observation.
        action_dim: Size of an action.
        ensemble_size: E, members of the ensemble (PETS: 5).
        hidden: Hidden width (PETS: 200).
        layers: Hidden layers (PETS: 4).
        learn_reward: Learn the reward as an extra output (else :meth:`propagate` needs a
            ``reward_fn``).
        weight_decay: L2 decay per weight matrix (see :class:`ProbabilisticEnsemble`).
        lr: Adam's learning rate (PETS: 1e-3).
        std_floor: Standard deviations of the data below this are replaced by 1.
        seed: Seed of the weights, and of the stream that seeds ``fit`` and ``propagate`` calls
            made with ``seed=None``.

    Attributes:
        ensemble: The :class:`ProbabilisticEnsemble` (inputs and targets normalised).
        in_mean, in_std, out_mean, out_std: Buffers, the normalisation of inputs ``(obs,
            action)`` and targets ``(next_obs - obs[, reward])``; identity until :meth:`fit`.
    """

    in_mean: torch.Tensor
    in_std: torch.Tensor
    out_mean: torch.Tensor
    out_std: torch.Tensor
    fitted: torch.Tensor

    def __init__(self, obs_dim: int, action_dim: int, *, ensemble_size: int = 5, hidden: int = 200,
                 layers: int = 4, learn_reward: bool = True,
                 weight_decay: float | Sequence[float] = 0.0, lr: float = 1e-3,
                 std_floor: float = 1e-6, seed: int = 0) -> None:
        super().__init__()
        self.obs_dim = _pos_int("obs_dim", obs_dim)
        self.action_dim = _pos_int("action_dim", action_dim)
        if not isinstance(learn_reward, bool | np.bool_):
            raise ValueError(f"learn_reward: expected True or False, got {learn_reward!r}")
        self.learn_reward = bool(learn_reward)
        if not (isinstance(lr, int | float) and math.isfinite(lr) and lr > 0):
            raise ValueError(f"lr: expected a finite positive number, got {lr!r}")
        if not (isinstance(std_floor, int | float) and math.isfinite(std_floor) and std_floor >= 0):
            raise ValueError(f"std_floor: expected a finite number >= 0, got {std_floor!r}")
        self.lr = float(lr)
        self.std_floor = float(std_floor)
        self.seed = _seed("seed", seed)
        self.in_dim = self.obs_dim + self.action_dim
        self.out_dim = self.obs_dim + int(self.learn_reward)
        self.ensemble = ProbabilisticEnsemble(self.in_dim, self.out_dim, ensemble_size=ensemble_size,
                                              hidden=hidden, layers=layers, weight_decay=weight_decay,
                                              seed=self.seed)
        self.weight_decay = (list(self.ensemble.decays) if not isinstance(weight_decay, int | float)
                             else float(weight_decay))
        self.register_buffer("in_mean", torch.zeros(self.in_dim))
        self.register_buffer("in_std", torch.ones(self.in_dim))
        self.register_buffer("out_mean", torch.zeros(self.out_dim))
        self.register_buffer("out_std", torch.ones(self.out_dim))
        self.register_buffer("fitted", torch.zeros((), dtype=torch.bool))
        self._stream = np.random.default_rng(self.seed)

    @property
    def ensemble_size(self) -> int:
        return self.ensemble.ensemble_size

    def config(self) -> dict[str, Any]:
        """The constructor's arguments (what :meth:`from_npz` rebuilds from)."""
        return {"obs_dim": self.obs_dim, "action_dim": self.action_dim,
                "ensemble_size": self.ensemble.ensemble_size, "hidden": self.ensemble.hidden,
                "layers": self.ensemble.layers, "learn_reward": self.learn_reward,
                "weight_decay": self.weight_decay, "lr": self.lr, "std_floor": self.std_floor,
                "seed": self.seed}

    # -- data ---------------------------------------------------------------------------------

    def _generator(self, seed: int | None) -> torch.Generator:
        s = int(self._stream.integers(2**63 - 1)) if seed is None else _seed("seed", seed)
        return torch.Generator(device=self.in_mean.device).manual_seed(s)

    def _batch(self, obs: Any, actions: Any, next_obs: Any = None, rewards: Any = None,
               need_targets: bool = False) -> tuple[FloatArray, FloatArray | None]:
        """Checked inputs (N, in) and targets (N, out) (None unless ``need_targets``)."""
        o = _array("obs", obs, (None, self.obs_dim))
        n = len(o)
        a = _array("actions", actions, (n, self.action_dim))
        if not need_targets:
            return np.concatenate([o, a], axis=1), None
        no = _array("next_obs", next_obs, (n, self.obs_dim))
        cols = [no - o]
        if self.learn_reward:
            if rewards is None:
                raise ValueError("rewards: needed when learn_reward=True")
            cols.append(_array("rewards", rewards, (n,))[:, None])
        return np.concatenate([o, a], axis=1), np.concatenate(cols, axis=1)

    def _tensor(self, x: FloatArray) -> torch.Tensor:
        return torch.as_tensor(x, dtype=torch.float32, device=self.in_mean.device)

    def _floored_std(self, x: FloatArray) -> torch.Tensor:
        std = x.std(axis=0)
        return self._tensor(np.where(std < self.std_floor, 1.0, std))

    def _norm_in(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.in_mean) / self.in_std

    # -- training -----------------------------------------------------------------------------

    def fit(self, obs: ArrayLike, actions: ArrayLike, next_obs: ArrayLike,
            rewards: ArrayLike | None = None, *, epochs: int = 50, batch_size: int = 256,
            val_fraction: float = 0.1, patience: int | None = None, bootstrap: bool = True,
            seed: int | None = None) -> dict[str, Any]:
        """Train on transitions ``(obs, actions) -> (next_obs, rewards)``, each (N, ...).

        A random ``floor(val_fraction * N)`` transitions are held out; the normalisation is fitted
        on the rest, and each member trains on its own bootstrap resample of it (``bootstrap``)
        in minibatches of ``batch_size`` with Adam, minimising
        :meth:`ProbabilisticEnsemble.loss`. After every epoch the held-out NLL is measured; the
        weights end at the best epoch's snapshot (the weights before training count as epoch
        0), and training stops after ``patience`` epochs without improvement. Warm: the
        weights start where the last fit left them.

        Returns:
            A history dict: ``train_loss``, ``val_nll``, ``val_mse`` (lists, one per epoch run;
            the validation lists empty when ``val_fraction=0``), ``val_nll_init`` and
            ``val_mse_init`` (before training), ``best_epoch`` (0: the initial weights) and
            ``epochs_run``. Validation NLL (per output, mean over members, constant included) and
            MSE (of members' means) are in normalised target units.

        Raises:
            ValueError: on bad shapes, NaN or inf, or too few transitions to split.
        """
        X, Y = self._batch(obs, actions, next_obs, rewards, need_targets=True)
        assert Y is not None
        epochs = _pos_int("epochs", epochs)
        batch_size = _pos_int("batch_size", batch_size)
        if patience is not None:
            patience = _pos_int("patience", patience)
        if not (isinstance(val_fraction, int | float) and 0 <= val_fraction < 1):
            raise ValueError(f"val_fraction: expected a number in [0, 1), got {val_fraction!r}")
        n = len(X)
        n_val = int(math.floor(val_fraction * n))
        if val_fraction > 0 and n_val < 1:
            raise ValueError(f"too few transitions ({n}) for a validation split of val_fraction="
                             f"{val_fraction}: need at least {math.ceil(1 / val_fraction)}")
        if n - n_val < 2:
            raise ValueError(f"too few transitions ({n}): need at least 2 for training besides "
                             f"{n_val} held out")
        g = self._generator(seed)
        perm = torch.randperm(n, generator=g, device=g.device).cpu().numpy()
        tr, va = perm[n_val:], perm[:n_val]
        with torch.no_grad():
            self.in_mean.copy_(self._tensor(X[tr].mean(axis=0)))
            self.in_std.copy_(self._floored_std(X[tr]))
            self.out_mean.copy_(self._tensor(Y[tr].mean(axis=0)))
            self.out_std.copy_(self._floored_std(Y[tr]))
            self.fitted.fill_(True)
        Xt = self._norm_in(self._tensor(X[tr]))
        Yt = (self._tensor(Y[tr]) - self.out_mean) / self.out_std
        Xv = self._norm_in(self._tensor(X[va]))
        Yv = (self._tensor(Y[va]) - self.out_mean) / self.out_std

        def validate() -> tuple[float, float]:
            with torch.no_grad():
                mean, logvar = self.ensemble(Xv)
                return (float(gaussian_nll(mean, logvar, Yv).mean()),
                        float(((mean - Yv) ** 2).mean()))

        E, n_tr = self.ensemble.ensemble_size, len(tr)
        boot = (torch.randint(n_tr, (E, n_tr), generator=g, device=g.device) if bootstrap
                else torch.arange(n_tr, device=g.device).expand(E, n_tr))
        opt = torch.optim.Adam(self.ensemble.parameters(), lr=self.lr)
        hist: dict[str, Any] = {"train_loss": [], "val_nll": [], "val_mse": [],
                                "val_nll_init": math.nan, "val_mse_init": math.nan,
                                "best_epoch": 0, "epochs_run": 0}
        best = math.inf
        snapshot: dict[str, torch.Tensor] | None = None
        if n_val:
            best, hist["val_mse_init"] = validate()
            hist["val_nll_init"] = best
            snapshot = {k: v.detach().clone() for k, v in self.ensemble.state_dict().items()}
        stale = 0
        self.ensemble.train()
        for epoch in range(1, epochs + 1):
            order = torch.argsort(torch.rand(E, n_tr, generator=g, device=g.device), dim=1)
            idx = torch.gather(boot, 1, order)
            total = 0.0
            for start in range(0, n_tr, batch_size):
                b = idx[:, start:start + batch_size]
                loss = self.ensemble.loss(Xt[b], Yt[b])
                opt.zero_grad()
                loss.backward()
                opt.step()
                total += float(loss.detach()) * b.shape[1]
            hist["train_loss"].append(total / n_tr)
            hist["epochs_run"] = epoch
            if not n_val:
                continue
            v_nll, v_mse = validate()
            hist["val_nll"].append(v_nll)
            hist["val_mse"].append(v_mse)
            if v_nll < best:
                best, stale, hist["best_epoch"] = v_nll, 0, epoch
                snapshot = {k: v.detach().clone() for k, v in self.ensemble.state_dict().items()}
            else:
                stale += 1
                if patience is not None and stale >= patience:
                    break
        if snapshot is not None:
            self.ensemble.load_state_dict(snapshot)
        else:
            hist["best_epoch"] = hist["epochs_run"]
        self.ensemble.eval()
        return hist

    # -- prediction ---------------------------------------------------------------------------

    @torch.no_grad()
    def _raw(self, obs: ArrayLike, actions: ArrayLike) -> tuple[torch.Tensor, torch.Tensor]:
        X, _ = self._batch(obs, actions)
        mean, logvar = self.ensemble(self._norm_in(self._tensor(X)))
        return mean * self.out_std + self.out_mean, logvar + 2.0 * torch.log(self.out_std)

    def predict(self, obs: ArrayLike, actions: ArrayLike) -> Prediction:
        """Each member's Gaussian over the next observation (and reward) of rows (N, ...)."""
        mean, logvar = self._raw(obs, actions)
        m = mean.double().cpu().numpy()
        v = torch.exp(logvar).double().cpu().numpy()
        d = self.obs_dim
        o = np.asarray(obs, dtype=float)
        return Prediction(next_obs=o[None] + m[..., :d], next_obs_var=v[..., :d],
                          reward=m[..., d] if self.learn_reward else None,
                          reward_var=v[..., d] if self.learn_reward else None)

    def nll(self, obs: ArrayLike, actions: ArrayLike, next_obs: ArrayLike,
            rewards: ArrayLike | None = None) -> float:
        """Gaussian NLL of transitions in the data's units, per target coordinate (the state's
        change and the reward), averaged over members, rows and coordinates."""
        _, Y = self._batch(obs, actions, next_obs, rewards, need_targets=True)
        assert Y is not None
        mean, logvar = self._raw(obs, actions)
        return float(gaussian_nll(mean, logvar, self._tensor(Y)).mean())

    @torch.no_grad()
    def propagate(self, obs0: ArrayLike, action_seqs: ArrayLike, particles: int = 20, *,
                  termination: TerminationFn | None = None, reward_fn: RewardFn | None = None,
                  seed: int | None = None, per_particle: bool = False,
                  return_states: bool = False) -> Any:
        """Expected returns of action sequences from ``obs0`` by TS-inf trajectory sampling.

        Args:
            obs0: The start, (obs_dim,).
            action_seqs: Candidates (B, H, A).
            particles: P per candidate, a multiple of E; particle p follows member
                ``p // (P / E)`` at every step.
            termination: ``termination(next_obs (N, obs_dim)) -> (N,)`` booleans: a particle's
                rewards after the step that ends it are zero.
            reward_fn: ``reward_fn(obs, action, next_obs) -> (N,)`` replacing the learned mean
                reward (required without ``learn_reward``).
            seed: Seed of the state noise (None: the next from the model's stream).
            per_particle: Return every particle's return, (B, P), not their mean.
            return_states: Also return the sampled observations after each step, (B, P, H,
                obs_dim), as ``(returns, states)``.

        Returns:
            The mean over particles of the summed rewards, (B,) float64 (or (B, P)).
        """
        d, A, E = self.obs_dim, self.action_dim, self.ensemble.ensemble_size
        s0 = _array("obs0", obs0, (d,))
        acts = _array("action_seqs", action_seqs, (None, None, A))
        B, H = acts.shape[:2]
        if B < 1 or H < 1:
            raise ValueError(f"action_seqs: expected at least one candidate and one step, got "
                             f"shape {acts.shape}")
        P = _pos_int("particles", particles)
        if P % E:
            raise ValueError(f"particles: expected a multiple of the ensemble size {E}, got {P}")
        if reward_fn is None and not self.learn_reward:
            raise ValueError("reward_fn: needed when the model does not learn rewards")
        K, M = P // E, B * (P // E)
        g = self._generator(seed)
        at_all = self._tensor(acts)  # (B, H, A)
        obs = self._tensor(s0).expand(E, M, d)
        total = torch.zeros(E, M, device=obs.device)
        alive = torch.ones(E, M, dtype=torch.bool, device=obs.device)
        visited = []
        for t in range(H):
            a = at_all[:, t, :][None, :, None, :].expand(E, B, K, A).reshape(E, M, A)
            mean, logvar = self.ensemble(self._norm_in(torch.cat([obs, a], dim=2)))
            noise = torch.randn(mean.shape, generator=g, device=g.device, dtype=mean.dtype)
            out = (mean + torch.exp(0.5 * logvar) * noise) * self.out_std + self.out_mean
            nxt = obs + out[..., :d]
            if reward_fn is None:
                r = mean[..., d] * self.out_std[d] + self.out_mean[d]
            else:
                r = self._call(reward_fn, "reward_fn", (obs, a, nxt), torch.float32)
            total += torch.where(alive, r, torch.zeros_like(r))
            if termination is not None:
                alive &= ~self._call(termination, "termination", (nxt,), torch.bool)
            obs = nxt
            if return_states:
                visited.append(nxt)
        per = total.reshape(E, B, K).permute(1, 0, 2).reshape(B, P).double().cpu().numpy()
        returns = per if per_particle else per.mean(axis=1)
        if not return_states:
            return returns
        states = torch.stack(visited, dim=2).reshape(E, B, K, H, d).permute(1, 0, 2, 3, 4)
        return returns, states.reshape(B, P, H, d).double().cpu().numpy()

    def _call(self, fn: Callable[..., ArrayLike], name: str, args: tuple[torch.Tensor, ...],
              dtype: torch.dtype) -> torch.Tensor:
        """``fn`` on (N, ...) float64 NumPy views of (E, M, ...) tensors, back as (E, M)."""
        E, M = args[0].shape[:2]
        out = np.asarray(fn(*(x.reshape(E * M, -1).double().cpu().numpy() for x in args)))
        if out.shape != (E * M,):
            raise ValueError(f"{name}: expected an array of shape ({E * M},), got {out.shape}")
        if dtype == torch.bool:
            return torch.as_tensor(out.astype(bool), device=args[0].device).reshape(E, M)
        return self._tensor(out.astype(float)).reshape(E, M)

    # -- saving -------------------------------------------------------------------------------

    def to_npz(self, path: str | os.PathLike[str]) -> None:
        """Save the configuration (JSON) and every weight and statistic as plain arrays."""
        arrays = {f"p.{k}": v.detach().cpu().numpy() for k, v in self.state_dict().items()}
        np.savez(path, config=np.array(json.dumps(self.config())), **arrays)

    @classmethod
    def from_npz(cls, path: str | os.PathLike[str]) -> DynamicsModel:
        """A model saved by :meth:`to_npz` (read with ``allow_pickle=False``)."""
        with np.load(path, allow_pickle=False) as f:
            model = cls(**json.loads(str(f["config"])))
            state = {k[2:]: torch.from_numpy(np.array(f[k])) for k in f.files if k.startswith("p.")}
        model.load_state_dict(state)
        model.ensemble.eval()
        return model
