"""Filters by name (docs/architecture.md, house rule 10): ``make_filter(name, world, **options)``.

=============  ====================================================================================
name           filter
=============  ====================================================================================
"pmf"          :class:`~pbdpomdp.estimation.pmf.PointMassFilter`, the whole grid at every step (§4.3)
"pmf-active"   the same, limited to the active region (``active_threshold`` = :data:`ACTIVE_THRESHOLD`)
"particle"     :class:`~pbdpomdp.estimation.particle.ParticleFilter` (SIR, the same models)
=============  ====================================================================================
"""
from __future__ import annotations

from typing import Any

from pbdpomdp.estimation.base import Filter
from pbdpomdp.estimation.particle import ParticleFilter
from pbdpomdp.estimation.pmf import ACTIVE_THRESHOLD, PointMassFilter
from pbdpomdp.world import World

__all__ = ["FILTERS", "make_filter"]

#: Names accepted by :func:`make_filter`.
FILTERS: tuple[str, ...] = ("pmf", "pmf-active", "particle")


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
    raise ValueError(f"name must be one of {FILTERS}, got {name!r}")
