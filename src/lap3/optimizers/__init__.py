"""Built-in optimisers; importing this package registers them."""

from lap3.optimizers.cem import CEM
from lap3.optimizers.cmaes import CMAES
from lap3.optimizers.icem import ICEM
from lap3.optimizers.mppi import MPPI
from lap3.optimizers.random_search import RandomSearch
from lap3.optimizers.voo import VOO
from lap3.optimizers.voot import VOOT, RandDOOT

__all__ = ["CEM", "CMAES", "ICEM", "MPPI", "RandDOOT", "RandomSearch", "VOO", "VOOT"]
from lap3.optimizers.lap3 import LaMCTS, LaP3  # noqa: E402

__all__ += ["LaMCTS", "LaP3"]
