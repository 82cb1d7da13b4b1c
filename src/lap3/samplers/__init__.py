"""Inner samplers: propose candidates inside the leaf the MCTS walk selected (step 4).

One protocol (:class:`InnerSampler`, :mod:`lap3.samplers.base`); CMA-ES warm-started from the
leaf's best samples (:mod:`lap3.samplers.cmaes`, the paper's inner solver), uniform/Sobol
(:mod:`lap3.samplers.uniform`), TuRBO-1 (:mod:`lap3.samplers.turbo`), discrete mutation and
crossover of argmax-encoded plans (:mod:`lap3.samplers.categorical`), and any of them in a
RealNVP flow's latent (:mod:`lap3.samplers.flow`, appendix F.7).
"""

from lap3.samplers.base import InnerSampler, LeafContext, RegionTest
from lap3.samplers.categorical import CategoricalSampler
from lap3.samplers.cma_stream import CMAStream
from lap3.samplers.cmaes import CMAESSampler, warm_start
from lap3.samplers.flow import FlowSampler
from lap3.samplers.turbo import TuRBOSampler
from lap3.samplers.uniform import UniformSampler

__all__ = [
    "CategoricalSampler",
    "CMAESSampler",
    "CMAStream",
    "FlowSampler",
    "InnerSampler",
    "LeafContext",
    "RegionTest",
    "TuRBOSampler",
    "UniformSampler",
    "warm_start",
]
