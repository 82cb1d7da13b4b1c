"""Learned dynamics models for model-based planning: PETS's probabilistic ensemble and its
TS-inf trajectory sampling (Chua et al., 2018; the paper's appendices C and E).

Needs torch (``pip install 'lap3[torch]'``): importing this package without it raises an
ImportError naming the install; ``import lap3`` never imports it.
"""

from lap3.models.dynamics import DynamicsModel, Prediction
from lap3.models.ensemble import INSTALL_HINT, ProbabilisticEnsemble, gaussian_nll

__all__ = ["INSTALL_HINT", "DynamicsModel", "Prediction", "ProbabilisticEnsemble", "gaussian_nll"]
