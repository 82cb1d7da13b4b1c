"""Built-in optimisers (ask/tell, minimising). Look them up by name with
:func:`lap3.make_optimizer`; :mod:`lap3.registry` lists which module implements each name."""

from lap3.optimizers.cem import CEM
from lap3.optimizers.cmaes import CMAES
from lap3.optimizers.icem import ICEM
from lap3.optimizers.lamcts import LaMCTS
from lap3.optimizers.lap3 import LaP3, LaP3Config
from lap3.optimizers.mppi import MPPI
from lap3.optimizers.random_search import RandomSearch
from lap3.optimizers.voo import VOO
from lap3.optimizers.voot import VOOT, RandDOOT

__all__ = ["CEM", "CMAES", "ICEM", "MPPI", "LaMCTS", "LaP3", "LaP3Config", "RandDOOT", "RandomSearch", "VOO",
           "VOOT"]
