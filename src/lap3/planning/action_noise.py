"""Time-correlated action coordinates: an invertible linear map from search space to actions.

Samplers that draw i.i.d. Gaussian coordinates (the prior, CMA-ES, CEM, LaP3's warm start) make
white-noise action sequences. Through a saturating ``tanh`` such a sequence is a random walk
whose net displacement grows like sqrt(H): with the navigation tasks' step sizes most of the
2000 rollouts stay within a couple of units of the start, and reaching a goal five units away
in a straight line (SelectObj) needs a 6-sigma event. iCEM (Pinneri et al., CoRL 2020) samples
coloured noise for this reason.

:class:`AR1Actions` keeps the optimisers unchanged and changes the coordinates instead: the
optimiser searches u in R^(H*m) and the plan's actions are a stationary AR(1) filter of u, per
action channel,

    a_0 = u_0,    a_t = rho * a_(t-1) + sqrt(1 - rho^2) * u_t,

so that u ~ N(0, s^2 I) gives actions with the same marginal N(0, s^2) per step, correlated
over about 1 / (1 - rho) steps. The map is lower-triangular and exactly invertible
(:meth:`AR1Actions.to_coords`), so a known action plan (a warm start, a replanning shift) can be
put into the search space. ``rho = 0`` is the identity (the paper's white-noise coordinates).
This is a fixed *sampling latent* in the sense of the paper's table 19 (CMA-ES proposes in a
latent, here a linear one, and the plan is decoded from it).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from lap3.space import FloatArray, as_sequences


@dataclass(frozen=True)
class AR1Actions:
    """The stationary AR(1) action map of the module docstring.

    Attributes:
        horizon: Plan length H.
        action_dim: Reals per step m.
        rho: Correlation between consecutive steps, in [0, 1).
    """

    horizon: int
    action_dim: int = 2
    rho: float = 0.0

    def __post_init__(self) -> None:
        for name in ("horizon", "action_dim"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 1:
                raise ValueError(f"{name}: expected a positive integer, got {v!r}")
        if not (isinstance(self.rho, int | float) and 0.0 <= float(self.rho) < 1.0):
            raise ValueError(f"rho: expected a number in [0, 1), got {self.rho!r}")

    @property
    def dim(self) -> int:
        """Size of a flattened plan, H * m."""
        return int(self.horizon) * int(self.action_dim)

    def to_actions(self, U: Any) -> FloatArray:
        """Actions (B, H, m) of search coordinates U, (B, H*m), (H*m,) or (B, H, m)."""
        u = as_sequences(U, self.horizon, self.action_dim, "U")
        if self.rho == 0.0:
            return u.copy()
        rho = float(self.rho)
        c = float(np.sqrt(1.0 - rho * rho))
        from scipy.signal import lfilter  # here: scipy.signal takes 0.35 s to import

        zi = (1.0 - c) * u[:, :1, :]  # makes a_0 = u_0 exactly
        out, _ = lfilter([c], [1.0, -rho], u, axis=1, zi=zi)
        return np.asarray(out, dtype=float)

    def to_coords(self, A: Any) -> FloatArray:
        """The inverse: search coordinates (B, H*m) of actions (B, H, m) or (B, H*m)."""
        a = as_sequences(A, self.horizon, self.action_dim, "A")
        if self.rho == 0.0:
            return a.reshape(len(a), -1).copy()
        rho = float(self.rho)
        c = float(np.sqrt(1.0 - rho * rho))
        u = np.empty_like(a)
        u[:, 0] = a[:, 0]
        u[:, 1:] = (a[:, 1:] - rho * a[:, :-1]) / c
        return u.reshape(len(a), -1)
