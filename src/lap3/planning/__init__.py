"""Planning: the receding-horizon :class:`Planner` over any optimiser, time-correlated action
coordinates, and the planning baselines that are not ask/tell optimisers (iLQR, PPO)."""

from lap3.planning.action_noise import AR1Actions
from lap3.planning.planner import Planner

__all__ = ["AR1Actions", "Planner"]
