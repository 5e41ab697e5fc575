"""The pluggable Bayesian layer: filters over the plug position and their compressed beliefs (§4.3)."""
from pbdpomdp.estimation.base import Belief, Filter, Grid
from pbdpomdp.estimation.coarse import CoarseEntropyFilter
from pbdpomdp.estimation.compress import compress, gaussian_entropy, histogram, hpd_mass, TWO_SIGMA_MASS
from pbdpomdp.estimation.models import ContactLikelihood, GridLikelihood, MotionModel
from pbdpomdp.estimation.pmf import ACTIVE_THRESHOLD, PointMassFilter
from pbdpomdp.estimation.particle import ParticleFilter
from pbdpomdp.estimation.registry import FILTERS, make_filter

__all__ = [
    "ACTIVE_THRESHOLD", "Belief", "CoarseEntropyFilter", "ContactLikelihood", "Filter", "Grid", "GridLikelihood", "MotionModel",
    "FILTERS", "ParticleFilter", "PointMassFilter", "TWO_SIGMA_MASS", "make_filter", "compress", "gaussian_entropy", "histogram", "hpd_mass",
]
