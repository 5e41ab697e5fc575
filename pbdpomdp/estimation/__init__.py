"""The pluggable Bayesian layer: filters over the plug position and their compressed beliefs (§4.3).

Filters by name: :mod:`pbdpomdp.estimation.registry` (``make("pmf", world=world)``).
"""
from pbdpomdp.estimation.base import Belief, Filter, Grid
from pbdpomdp.estimation.compress import compress, gaussian_entropy, histogram, hpd_mass, TWO_SIGMA_MASS
from pbdpomdp.estimation.models import ContactLikelihood, GridLikelihood, MotionModel
from pbdpomdp.estimation.pmf import ACTIVE_THRESHOLD, PointMassFilter
from pbdpomdp.estimation.particle import ParticleFilter
from pbdpomdp.estimation.coarse import CoarseEntropyFilter

__all__ = [
    "ACTIVE_THRESHOLD", "Belief", "CoarseEntropyFilter", "ContactLikelihood", "Filter", "Grid", "GridLikelihood", "MotionModel",
    "ParticleFilter", "PointMassFilter", "TWO_SIGMA_MASS", "compress", "gaussian_entropy", "histogram", "hpd_mass",
]
