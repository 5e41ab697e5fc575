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

from typing import Any, Callable

from pbdpomdp._registry import Registry
from pbdpomdp.estimation.base import Filter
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


_FILTERS = Registry("filter", {"pmf": PointMassFilter, "pmf-active": _active_pmf, "particle": ParticleFilter})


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
