"""lap3: Latent Space Partitions for Path Planning (LaP3) and friends.

Optimisers minimise (see :mod:`lap3.base`); :func:`maximize` and the planners speak rewards.
"""

from typing import TYPE_CHECKING, Any

from lap3.base import Optimizer
from lap3.checkpoint import load_checkpoint, save_checkpoint
from lap3.minimize import History, ObjectiveError, maximize, minimize
from lap3.planning.episode import Episode, run_episode
from lap3.planning.planner import Planner
from lap3.registry import available_methods, make_optimizer
from lap3.space import Space
from lap3.tasks.registry import available_tasks, make_task

if TYPE_CHECKING:
    from lap3.optimizers.lap3 import LaP3Config

__version__ = "0.1.0"

__all__ = [
    "Episode",
    "History",
    "LaP3Config",
    "ObjectiveError",
    "Optimizer",
    "Planner",
    "Space",
    "available_methods",
    "available_tasks",
    "load_checkpoint",
    "make_optimizer",
    "make_task",
    "maximize",
    "minimize",
    "run_episode",
    "save_checkpoint",
    "__version__",
]


def __getattr__(name: str) -> Any:
    # LaP3Config is imported on first use: lap3.optimizers.lap3 pulls in scikit-learn and pycma,
    # which `import lap3` alone does not need.
    if name == "LaP3Config":
        from lap3.optimizers.lap3 import LaP3Config

        return LaP3Config
    raise AttributeError(f"module 'lap3' has no attribute {name!r}")
