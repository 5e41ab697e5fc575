"""Filters by name (docs/architecture.md, house rule 10): ``make_filter(name, world, **options)``.

=============  ====================================================================================
name           filter
=============  ====================================================================================
"pmf"          :class:`~pbdpomdp.estimation.pmf.PointMassFilter`, the whole grid at every step (§4.3)
"pmf-active"   the same, limited to the active region (``active_threshold`` = :data:`ACTIVE_THRESHOLD`)
"particle"     :class:`~pbdpomdp.estimation.particle.ParticleFilter` (SIR, the same models)
"pmf-coarse"   a "pmf" (its options) whose beliefs report the entropy of cells ``entropy_resolution``
               m wide (default 0.01, the studies' grid; at least the PMF's own cells):
               :class:`~pbdpomdp.estimation.coarse.CoarseEntropyFilter`
=============  ====================================================================================
"""
from __future__ import annotations

import math
from typing import Any

from pbdpomdp.estimation.base import Filter
from pbdpomdp.estimation.coarse import CoarseEntropyFilter
from pbdpomdp.estimation.particle import ParticleFilter
from pbdpomdp.estimation.pmf import ACTIVE_THRESHOLD, PointMassFilter
from pbdpomdp.world import World

__all__ = ["FILTERS", "make_filter"]

#: Names accepted by :func:`make_filter`.
FILTERS: tuple[str, ...] = ("pmf", "pmf-active", "particle", "pmf-coarse")


def make_filter(name: str, world: World, **options: Any) -> Filter:
    """A new filter of kind ``name`` over ``world``, with its constructor's keyword ``options``.

    Raises ``ValueError`` naming ``name`` when it is not one of :data:`FILTERS` (and whatever the
    filter's constructor raises for bad options).
    """
    if name == "pmf":
        return PointMassFilter(world, **options)
    if name == "pmf-active":
        options.setdefault("active_threshold", ACTIVE_THRESHOLD)
        if not options["active_threshold"] > 0:
            raise ValueError(f"active_threshold of 'pmf-active' must be positive, got {options['active_threshold']}")
        return PointMassFilter(world, **options)
    if name == "particle":
        return ParticleFilter(world, **options)
    if name == "pmf-coarse":
        return _coarse_entropy_pmf(world, **options)
    raise ValueError(f"name must be one of {FILTERS}, got {name!r}")


def _coarse_entropy_pmf(world: World, entropy_resolution: float = 0.01, **options: Any) -> CoarseEntropyFilter:
    """A PointMassFilter (``options``) wrapped to report the entropy of ``entropy_resolution``-m cells:
    its covariance widened by (r_p² − r²)/12 m² per axis, r being its own cell size."""
    if not (isinstance(entropy_resolution, (int, float)) and math.isfinite(entropy_resolution)):
        raise ValueError(f"entropy_resolution must be a finite number of metres, got {entropy_resolution!r}")
    pmf = PointMassFilter(world, **options)
    resolution = pmf.grid.resolution
    if entropy_resolution < resolution:
        raise ValueError(f"entropy_resolution ({entropy_resolution} m) must be at least the grid's cell "
                         f"({resolution} m)")
    return CoarseEntropyFilter(pmf, (entropy_resolution**2 - resolution**2) / 12.0)
