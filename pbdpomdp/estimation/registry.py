"""Filters by name (docs/architecture.md, house rule 10): ``make(name, world=world, **options)``.

=============  ====================================================================================
name           filter
=============  ====================================================================================
"pmf"          :class:`~pbdpomdp.estimation.pmf.PointMassFilter`, the whole grid at every step (§4.3)
"pmf-active"   the same, limited to the active region (``active_threshold`` = :data:`ACTIVE_THRESHOLD`)
"particle"     :class:`~pbdpomdp.estimation.particle.ParticleFilter` (SIR, the same models)
=============  ====================================================================================

Every filter needs the ``world`` option (a :class:`~pbdpomdp.world.World`); the others are its
constructor's keywords. The registry's shape is the same in every layer (:mod:`pbdpomdp._registry`).
"""
from __future__ import annotations

import math
from typing import Any, Callable

from pbdpomdp._registry import Registry
from pbdpomdp.estimation.base import Filter
from pbdpomdp.estimation.coarse import CoarseEntropyFilter
from pbdpomdp.estimation.particle import ParticleFilter
from pbdpomdp.estimation.pmf import ACTIVE_THRESHOLD, PointMassFilter
from pbdpomdp.world import World

__all__ = ["make", "names", "register"]


def _active_pmf(world: World, **options: Any) -> PointMassFilter:
    """``PointMassFilter`` limited to its active region (``active_threshold`` > 0, default :data:`ACTIVE_THRESHOLD`)."""
    options.setdefault("active_threshold", ACTIVE_THRESHOLD)
    if not options["active_threshold"] > 0:
        raise ValueError(f"active_threshold of 'pmf-active' must be positive, got {options['active_threshold']}")
    return PointMassFilter(world, **options)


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


_FILTERS = Registry("filter", {"pmf": PointMassFilter, "pmf-active": _active_pmf, "particle": ParticleFilter,
                               "pmf-coarse": _coarse_entropy_pmf})


def names() -> tuple[str, ...]:
    """Every registered filter name, sorted."""
    return _FILTERS.names()


def make(name: str, **options: Any) -> Filter:
    """A new filter of kind ``name``: ``make("pmf", world=World.default("A"), grid=Grid.standard())``.

    Raises ``ValueError`` for an unknown ``name`` (listing the known ones), options the filter does
    not take (``world`` is required), and whatever the filter's constructor refuses.
    """
    return _FILTERS.make(name, **options)


def register(name: str, factory: Callable[..., Filter]) -> None:
    """Register ``factory(world=..., **options) -> Filter`` under ``name`` (ValueError if taken)."""
    _FILTERS.register(name, factory)
