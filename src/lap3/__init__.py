"""lap3: Latent Space Partitions for Path Planning (LaP3) and friends.

Optimisers minimise (see :mod:`lap3.base`); :func:`maximize` and the planners speak rewards.
"""

from lap3.base import Optimizer
from lap3.checkpoint import load_checkpoint, save_checkpoint
from lap3.minimize import History, ObjectiveError, maximize, minimize
from lap3.planning.planner import Planner
from lap3.registry import available_methods, make_optimizer
from lap3.space import Space

__version__ = "0.1.0"

__all__ = [
    "History",
    "ObjectiveError",
    "Optimizer",
    "Planner",
    "Space",
    "available_methods",
    "load_checkpoint",
    "make_optimizer",
    "maximize",
    "minimize",
    "save_checkpoint",
    "__version__",
]
