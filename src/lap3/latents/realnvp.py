"""A RealNVP flow as a sampling latent ("LaP3 -latent Phi_h", appendix F.7, table 19).

:class:`RealNVP` is an invertible map z = h(x) fitted to the samples by maximum likelihood
(pure NumPy, hand-written backprop, Adam). :class:`FlowSampler` runs any inner sampler (CMA-ES
by default) in the flow's latent z and maps its candidates back with x = h^{-1}(z).

The flow is a fixed standardisation (per-coordinate mean/std of the data at the first
:meth:`RealNVP.fit`) followed by affine coupling layers. Layer k splits the coordinates into a
conditioning half A and a transformed half B (layers 2j and 2j+1 swap the two halves of a random
permutation drawn at construction, so every coordinate is transformed) and maps

    y_B <- y_B * exp(s) + t,    s = scale_max * tanh(raw),    (raw, t) = MLP(y_A),

with a one-hidden-layer tanh MLP whose output layer starts at zero (the untrained flow is just
the standardisation).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import DTypeLike, NDArray

from lap3.space import FloatArray

Params = list[dict[str, FloatArray]]
_LOG_2PI = float(np.log(2.0 * np.pi))
_KEYS = ("W1", "b1", "W2", "b2")


class RealNVP:
    """Affine-coupling normalising flow on R^D with a N(0, I) base.

    Args:
        dim: Dimension D (>= 2).
        n_layers: Number of coupling layers.
        hidden: Width of each conditioner's hidden layer.
        scale_max: Bound on the per-coordinate log-scale |s|.
        rng: Random stream for the permutations and the first-layer weights (default: seed 0).
        max_grad_norm: Gradients are clipped to this global norm in :meth:`fit`.

    Raises:
        ValueError: on a dimension below 2 or non-positive sizes.
    """

    def __init__(self, dim: int, n_layers: int = 4, hidden: int = 64, scale_max: float = 2.0,
                 rng: np.random.Generator | None = None, max_grad_norm: float = 10.0) -> None:
        for name, v, low in (("dim", dim, 2), ("n_layers", n_layers, 1), ("hidden", hidden, 1)):
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < low:
                raise ValueError(f"{name}: expected an integer >= {low}, got {v!r}")
        if not (np.isfinite(scale_max) and scale_max > 0):
            raise ValueError(f"scale_max: expected a finite number > 0, got {scale_max!r}")
        rng = np.random.default_rng(0) if rng is None else rng
        self.dim, self.n_layers, self.hidden = int(dim), int(n_layers), int(hidden)
        self.scale_max = float(scale_max)
        self.max_grad_norm = float(max_grad_norm)
        self.mu = np.zeros(self.dim)
        self.sd = np.ones(self.dim)
        self.fitted = False
        self.perms: list[NDArray[np.intp]] = []
        self.params: Params = []
        half = self.dim // 2
        for k in range(self.n_layers):
            if k % 2 == 0:
                perm = rng.permutation(self.dim).astype(np.intp)
            else:  # swap the halves of the previous layer's permutation
                prev = self.perms[-1]
                perm = np.concatenate([prev[half:], prev[:half]])
            self.perms.append(perm)
            A, B = self._split(k)
            na, nb = A.size, B.size
            self.params.append({
                "W1": rng.standard_normal((na, self.hidden)) / np.sqrt(na),
                "b1": np.zeros(self.hidden),
                "W2": np.zeros((self.hidden, 2 * nb)),
                "b2": np.zeros(2 * nb),
            })
        self._adam_t = 0
        self._adam_m = [{k: np.zeros_like(v) for k, v in p.items()} for p in self.params]
        self._adam_v = [{k: np.zeros_like(v) for k, v in p.items()} for p in self.params]

    # -- helpers ---------------------------------------------------------------------------
    def _split(self, k: int) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
        """Conditioning and transformed index sets of layer k."""
        perm = self.perms[k]
        h = perm.size // 2 if k % 2 == 0 else perm.size - perm.size // 2
        return perm[:h], perm[h:]

    def _check(self, X: Any, name: str) -> FloatArray:
        arr = np.asarray(X, dtype=float)
        if arr.ndim == 1 and arr.shape[0] == self.dim:
            arr = arr[None, :]
        if arr.ndim != 2 or arr.shape[1] != self.dim:
            raise ValueError(f"{name}: expected shape (n, {self.dim}), got {np.shape(X)}")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name}: contains NaN or inf")
        return arr

    def _cond(self, k: int, a: FloatArray, params: Params | None = None
              ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Conditioner of layer k on its conditioning half a: (s, t, hidden, tanh(raw))."""
        p = (self.params if params is None else params)[k]
        h = np.tanh(a @ p["W1"] + p["b1"])
        o = h @ p["W2"] + p["b2"]
        nb = p["b2"].size // 2
        th = np.tanh(o[:, :nb])
        return self.scale_max * th, o[:, nb:], h, th

    def _halves(self, k: int, y: FloatArray) -> list[FloatArray]:
        """Split y into the two halves of layer k's permutation (layers 2j, 2j+1 share it)."""
        P = self.perms[k - k % 2]
        h = self.dim // 2
        return [y[:, P[:h]], y[:, P[h:]]]

    def _join(self, k: int, halves: list[FloatArray]) -> FloatArray:
        """Inverse of :meth:`_halves`."""
        return np.concatenate(halves, axis=1)[:, np.argsort(self.perms[k - k % 2])]

    def _last_of_pair(self, k: int) -> bool:
        return k % 2 == 1 or k == self.n_layers - 1

    def _run(self, X: FloatArray, cache: bool, params: Params | None = None,
             dtype: DTypeLike = np.float64) -> tuple[FloatArray, FloatArray, list[Any]]:
        """Forward pass from x: latent, per-sample log|det dz/dx|, and backprop caches.

        Layer k conditions on half k % 2 and transforms the other (see :meth:`_split`).
        ``params``/``dtype``: weights and precision of the pass (training uses float32).
        """
        y = ((X - self.mu) / self.sd).astype(dtype, copy=False)
        logdet = np.full(X.shape[0], -float(np.log(self.sd).sum()))
        caches: list[Any] = []
        halves: list[FloatArray] = []
        for k in range(self.n_layers):
            if k % 2 == 0:
                halves = self._halves(k, y)
            c = k % 2
            a, b = halves[c], halves[1 - c]
            s, t, h, th = self._cond(k, a, params)
            es = np.exp(s)
            halves[1 - c] = b * es + t
            logdet += s.sum(axis=1)
            if cache:
                caches.append((a, b, h, th, es))
            if self._last_of_pair(k):
                y = self._join(k, halves)
        return y, logdet, caches

    # -- the map ---------------------------------------------------------------------------
    def forward(self, X: Any) -> FloatArray:
        """Latent z = h(x) of points X, shape (n, D)."""
        return self._run(self._check(X, "X"), cache=False)[0]

    def inverse(self, Z: Any) -> FloatArray:
        """Exact inverse x = h^{-1}(z) of latents Z, shape (n, D)."""
        y = self._check(Z, "Z")
        halves: list[FloatArray] = []
        for k in reversed(range(self.n_layers)):
            if self._last_of_pair(k):
                halves = self._halves(k, y)
            c = k % 2
            s, t, _, _ = self._cond(k, halves[c])
            halves[1 - c] = (halves[1 - c] - t) * np.exp(-s)
            if k % 2 == 0:
                y = self._join(k, halves)
        return y * self.sd + self.mu

    def log_prob(self, X: Any) -> FloatArray:
        """Log-density of X under the flow (N(0, I) base plus the log-determinant), shape (n,)."""
        z, logdet, _ = self._run(self._check(X, "X"), cache=False)
        return -0.5 * (z**2).sum(axis=1) - 0.5 * self.dim * _LOG_2PI + logdet

    # -- training --------------------------------------------------------------------------
    def nll_and_grad(self, X: Any, dtype: DTypeLike = np.float64) -> tuple[float, Params]:
        """Mean negative log-likelihood of X and its analytic gradient w.r.t. :attr:`params`.

        Args:
            X: Points, shape (n, D).
            dtype: Precision of the computation (the gradients come back in it).
        """
        X = self._check(X, "X")
        n = X.shape[0]
        dt = np.dtype(dtype)
        params = self.params if dt == np.float64 else [
            {k: v.astype(dt) for k, v in p.items()} for p in self.params]
        z, logdet, caches = self._run(X, cache=True, params=params, dtype=dt)
        nll = float(np.mean(0.5 * (z**2).sum(axis=1) - logdet)) + 0.5 * self.dim * _LOG_2PI
        g = z / n  # dL/dz
        grads: Params = [{} for _ in range(self.n_layers)]
        gh: list[FloatArray] = []
        for k in reversed(range(self.n_layers)):
            if self._last_of_pair(k):
                gh = self._halves(k, g)
            p = params[k]
            c = k % 2
            a, b, h, th, es = caches[k]
            gB = gh[1 - c]
            nb = gB.shape[1]
            gBes = gB * es  # dL/dy_B
            do = np.empty((n, 2 * nb), dtype=gB.dtype)  # [dL/draw, dL/dt]
            ds = do[:, :nb]
            np.multiply(gBes, b, out=ds)
            ds -= 1.0 / n  # the log-det term contributes -1/n per element of s
            th *= th
            np.subtract(1.0, th, out=th)
            ds *= th
            ds *= self.scale_max
            do[:, nb:] = gB
            dpre = (do @ p["W2"].T) * (1.0 - h**2)
            grads[k] = {"W1": a.T @ dpre, "b1": dpre.sum(axis=0),
                        "W2": h.T @ do, "b2": do.sum(axis=0)}
            gh[1 - c] = gBes
            gh[c] = gh[c] + dpre @ p["W1"].T
            if k % 2 == 0:
                g = self._join(k, gh)
        return nll, grads

    def fit(self, X: Any, steps: int, batch_size: int = 256, lr: float = 1e-3,
            rng: np.random.Generator | None = None,
            dtype: DTypeLike = np.float32) -> FloatArray:
        """Maximum-likelihood training with Adam, continuing from the current weights.

        The first call also fixes the standardisation layer from X. A step whose loss or
        gradient is not finite is skipped and training stops there.

        Args:
            X: Training points, shape (n, D), finite.
            steps: Adam steps (0 only sets the standardisation).
            batch_size: Minibatch size (the full data when n is not larger).
            lr: Adam learning rate.
            rng: Stream for the minibatches (default: seed 0).
            dtype: Precision of the forward/backward passes (float32 is ~2.5x faster at
                D = 720; the weights and Adam state stay float64).

        Returns:
            The minibatch losses (mean negative log-likelihood before each step).

        Raises:
            ValueError: on a wrong shape, non-finite points or bad settings.
        """
        X = self._check(X, "X")
        if X.shape[0] < 1:
            raise ValueError("X: needs at least one point")
        if isinstance(steps, bool) or not isinstance(steps, int | np.integer) or steps < 0:
            raise ValueError(f"steps: expected an integer >= 0, got {steps!r}")
        if isinstance(batch_size, bool) or not isinstance(batch_size, int | np.integer) \
                or batch_size < 1:
            raise ValueError(f"batch_size: expected an integer >= 1, got {batch_size!r}")
        if not (np.isfinite(lr) and lr > 0):
            raise ValueError(f"lr: expected a finite number > 0, got {lr!r}")
        rng = np.random.default_rng(0) if rng is None else rng
        if not self.fitted:
            self.mu = X.mean(axis=0)
            self.sd = np.maximum(X.std(axis=0), 1e-6)
            self.fitted = True
        n = X.shape[0]
        losses: list[float] = []
        b1, b2, eps = 0.9, 0.999, 1e-8
        for _ in range(int(steps)):
            batch = X if n <= batch_size else X[np.sort(rng.choice(n, batch_size, replace=False))]
            loss, grads = self.nll_and_grad(batch, dtype)
            norm = float(np.sqrt(sum(float((g**2).sum()) for lg in grads for g in lg.values())))
            if not (np.isfinite(loss) and np.isfinite(norm)):
                break
            clip = min(1.0, self.max_grad_norm / norm) if norm > 0 else 1.0
            self._adam_t += 1
            c1, c2 = 1.0 - b1**self._adam_t, 1.0 - b2**self._adam_t
            for p, lg, m, v in zip(self.params, grads, self._adam_m, self._adam_v, strict=True):
                for key in _KEYS:
                    g = lg[key].astype(np.float64) * clip
                    m[key] *= b1
                    m[key] += (1 - b1) * g
                    v[key] *= b2
                    v[key] += (1 - b2) * g**2
                    p[key] -= (lr / c1) * m[key] / (np.sqrt(v[key] / c2) + eps)
            losses.append(loss)
        return np.asarray(losses, dtype=float)

    # -- persistence -----------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        """Weights, permutations, standardisation and Adam state (plain arrays and numbers)."""
        out: dict[str, Any] = {"dim": self.dim, "n_layers": self.n_layers, "hidden": self.hidden,
                               "scale_max": self.scale_max, "max_grad_norm": self.max_grad_norm,
                               "mu": self.mu.copy(), "sd": self.sd.copy(),
                               "fitted": bool(self.fitted), "adam_t": int(self._adam_t)}
        for k in range(self.n_layers):
            out[f"perm{k}"] = self.perms[k].copy()
            for key in _KEYS:
                out[f"layer{k}.{key}"] = self.params[k][key].copy()
                out[f"adam_m{k}.{key}"] = self._adam_m[k][key].copy()
                out[f"adam_v{k}.{key}"] = self._adam_v[k][key].copy()
        return out

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict` output into this flow (same dim, layers and width).

        Raises:
            ValueError: if the state is for another architecture.
        """
        for name in ("dim", "n_layers", "hidden"):
            if int(state[name]) != getattr(self, name):
                raise ValueError(f"state: {name}={state[name]} does not match {getattr(self, name)}")
        self.scale_max = float(state["scale_max"])
        self.max_grad_norm = float(state["max_grad_norm"])
        self.mu = np.asarray(state["mu"], dtype=float).copy()
        self.sd = np.asarray(state["sd"], dtype=float).copy()
        self.fitted = bool(state["fitted"])
        self._adam_t = int(state["adam_t"])
        for k in range(self.n_layers):
            self.perms[k] = np.asarray(state[f"perm{k}"], dtype=np.intp).copy()
            for key in _KEYS:
                self.params[k][key] = np.asarray(state[f"layer{k}.{key}"], dtype=float).copy()
                self._adam_m[k][key] = np.asarray(state[f"adam_m{k}.{key}"], dtype=float).copy()
                self._adam_v[k][key] = np.asarray(state[f"adam_v{k}.{key}"], dtype=float).copy()
