"""A probabilistic ensemble of MLPs: the dynamics model of PETS (Chua et al., NeurIPS 2018), which
the paper's appendices C and E use to plug planners into model-based RL.

E members, each an MLP ``in -> hidden (x layers, SiLU/swish) -> 2 * out``, run side by side as
batched matrix products (weights shaped (E, in, out)). Each member outputs the mean and the
log-variance of a diagonal Gaussian; the log-variance is soft-bounded by learned parameters,
as in PETS::

    logvar = max_logvar - softplus(max_logvar - raw)
    logvar = min_logvar + softplus(logvar - min_logvar)

and the loss is the Gaussian negative log-likelihood (averaged over rows and outputs, summed over
members), plus PETS's bound penalty ``0.01 * (max_logvar.sum() - min_logvar.sum())``, which keeps
the bounds tight, plus an optional L2 weight decay ``decay_l * ||W_l||^2 / 2`` per layer (PETS
used 2.5e-5 ... 1e-4 from the first layer to the last).

Needs torch (``pip install 'lap3[torch]'``); ``import lap3`` never imports this module.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

INSTALL_HINT = "lap3.models needs torch: pip install 'lap3[torch]' (or pip install torch)"

try:
    import torch
    from torch import nn
    from torch.nn import functional as F
except ImportError as exc:  # pragma: no cover - exercised with torch hidden in the tests
    raise ImportError(INSTALL_HINT) from exc

BOUND_PENALTY = 0.01
"""Weight of ``max_logvar.sum() - min_logvar.sum()`` in the loss (PETS)."""
LOG_2PI = math.log(2.0 * math.pi)


def gaussian_nll(mean: torch.Tensor, logvar: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Elementwise negative log-density of ``target`` under N(mean, exp(logvar)), constant
    included: ``0.5 * (logvar + (target - mean)^2 / exp(logvar) + log(2 pi))``."""
    return 0.5 * (logvar + (target - mean) ** 2 * torch.exp(-logvar) + LOG_2PI)


class EnsembleLinear(nn.Module):
    """E independent affine maps applied at once: ``x (E, N, in) -> (E, N, out)``.

    Weights are drawn from a normal truncated at two standard deviations, std ``1 / (2
    sqrt(in))`` (PETS's initialisation), biases start at zero.
    """

    def __init__(self, ensemble_size: int, in_dim: int, out_dim: int,
                 generator: torch.Generator | None = None) -> None:
        super().__init__()
        std = 1.0 / (2.0 * math.sqrt(in_dim))
        w = torch.empty(ensemble_size, in_dim, out_dim)
        nn.init.trunc_normal_(w, 0.0, std, -2.0 * std, 2.0 * std, generator=generator)
        self.weight = nn.Parameter(w)
        self.bias = nn.Parameter(torch.zeros(ensemble_size, 1, out_dim))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.baddbmm(self.bias, x, self.weight)


def _decays(weight_decay: float | Sequence[float], n: int) -> list[float]:
    vals = [float(weight_decay)] * n if isinstance(weight_decay, int | float) else \
        [float(v) for v in weight_decay]
    if len(vals) != n or not all(math.isfinite(v) and v >= 0 for v in vals):
        raise ValueError(f"weight_decay: expected a number >= 0 or {n} of them (one per layer), "
                         f"got {weight_decay!r}")
    return vals


def _size(name: str, v: object, low: int = 1) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or v < low:
        raise ValueError(f"{name}: expected an integer >= {low}, got {v!r}")
    return v


class ProbabilisticEnsemble(nn.Module):
    """E Gaussian MLPs evaluated in parallel (see the module docstring).

    Args:
        in_dim: Size of an input row.
        out_dim: Size of a target row (the Gaussian's dimension).
        ensemble_size: E, the number of members (PETS: 5).
        hidden: Width of the hidden layers (PETS: 200).
        layers: Number of hidden layers (PETS: 4).
        weight_decay: L2 weight per layer: one number for all ``layers + 1`` weight matrices, or
            one per matrix (biases and bounds are not decayed).
        init_max_logvar: Initial upper bound of the log-variance (PETS: 0.5).
        init_min_logvar: Initial lower bound (PETS: -10).
        seed: Seed of the weights' initialisation (a private generator: torch's global random
            state is left alone).

    Raises:
        ValueError: on bad sizes, decays or bounds.
    """

    def __init__(self, in_dim: int, out_dim: int, *, ensemble_size: int = 5, hidden: int = 200,
                 layers: int = 4, weight_decay: float | Sequence[float] = 0.0,
                 init_max_logvar: float = 0.5, init_min_logvar: float = -10.0,
                 seed: int = 0) -> None:
        super().__init__()
        self.in_dim = _size("in_dim", in_dim)
        self.out_dim = _size("out_dim", out_dim)
        self.ensemble_size = _size("ensemble_size", ensemble_size)
        self.hidden = _size("hidden", hidden)
        self.layers = _size("layers", layers, low=0)
        self.decays = _decays(weight_decay, self.layers + 1)
        if not (math.isfinite(init_min_logvar) and math.isfinite(init_max_logvar)
                and init_min_logvar < init_max_logvar):
            raise ValueError(f"init_min_logvar, init_max_logvar: expected finite numbers with "
                             f"min < max, got {init_min_logvar!r}, {init_max_logvar!r}")
        g = torch.Generator().manual_seed(int(seed))
        sizes = [self.in_dim] + [self.hidden] * self.layers + [2 * self.out_dim]
        self.linears = nn.ModuleList(
            EnsembleLinear(self.ensemble_size, a, b, generator=g) for a, b in zip(sizes[:-1], sizes[1:],
                                                                                   strict=True))
        self.max_logvar = nn.Parameter(torch.full((self.out_dim,), float(init_max_logvar)))
        self.min_logvar = nn.Parameter(torch.full((self.out_dim,), float(init_min_logvar)))

    def _expand(self, x: torch.Tensor) -> torch.Tensor:
        if x.ndim == 2:
            x = x.unsqueeze(0).expand(self.ensemble_size, -1, -1)
        if x.ndim != 3 or x.shape[0] != self.ensemble_size or x.shape[2] != self.in_dim:
            raise ValueError(f"x: expected shape (N, {self.in_dim}) or ({self.ensemble_size}, N, "
                             f"{self.in_dim}), got {tuple(x.shape)}")
        return x

    def bound_logvar(self, raw: torch.Tensor) -> torch.Tensor:
        """Soft-bound a raw log-variance into (min_logvar, max_logvar) (PETS's softplus pair)."""
        logvar = self.max_logvar - F.softplus(self.max_logvar - raw)
        return self.min_logvar + F.softplus(logvar - self.min_logvar)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(mean, logvar), each (E, N, out), of inputs (N, in) (every member sees the same
        rows) or (E, N, in) (member e sees ``x[e]``)."""
        h = self._expand(x)
        for lin in self.linears[:-1]:
            h = F.silu(lin(h))
        out = self.linears[-1](h)
        mean, raw = out[..., : self.out_dim], out[..., self.out_dim:]
        return mean, self.bound_logvar(raw)

    def bound_penalty(self) -> torch.Tensor:
        """``0.01 * (max_logvar.sum() - min_logvar.sum())`` (PETS)."""
        return BOUND_PENALTY * (self.max_logvar.sum() - self.min_logvar.sum())

    def decay_loss(self) -> torch.Tensor:
        """Sum over layers of ``decay_l * ||W_l||^2 / 2``."""
        total = torch.zeros(())
        for d, lin in zip(self.decays, self.linears, strict=True):
            if d > 0 and isinstance(lin, EnsembleLinear):
                total = total + 0.5 * d * (lin.weight ** 2).sum()
        return total

    def nll(self, x: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        """Gaussian NLL per member, (E,), averaged over rows and outputs; ``target`` is (N, out)
        or (E, N, out), shaped like ``x``."""
        mean, logvar = self(x)
        return gaussian_nll(mean, logvar, target).mean(dim=(1, 2))

    def loss(self, x: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        """The training loss: members' NLLs summed, plus the bound penalty and the decay."""
        return self.nll(x, target).sum() + self.bound_penalty() + self.decay_loss()
