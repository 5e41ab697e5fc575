"""Policies by name (docs/architecture.md, house rule 10): ``make(name, **options)``.

==============  ===================================================================================
name            policy
==============  ===================================================================================
"greedy"        :class:`~pbdpomdp.policy.baselines.GreedyPolicy`
"spiral"        :class:`~pbdpomdp.policy.baselines.SpiralPolicy`
"random"        :class:`~pbdpomdp.policy.baselines.RandomPolicy`
"noisy-greedy"  :class:`~pbdpomdp.policy.baselines.NoisyGreedyDemonstrator`
"gmm"           :class:`~pbdpomdp.policy.control.GMMPolicy`, from ``model=`` or ``path=``
==============  ===================================================================================

The options are the class's constructor arguments. The registry's shape is the same in every layer
(:mod:`pbdpomdp._registry`).
"""
from __future__ import annotations

from typing import Any, Callable

from pbdpomdp._registry import Registry
from pbdpomdp.policy.base import BasePolicy
from pbdpomdp.policy.baselines import GreedyPolicy, NoisyGreedyDemonstrator, RandomPolicy, SpiralPolicy

__all__ = ["make", "names", "register"]


def _make_gmm(model: Any = None, path: Any = None, **options: Any) -> BasePolicy:
    """``GMMPolicy(model, **options)``, or the policy saved at ``path`` (options override its settings)."""
    from pbdpomdp.policy.control import GMMPolicy

    if (model is None) == (path is None):
        raise ValueError("the 'gmm' policy needs exactly one of model=GaussianMixture or path=POLICY.npz")
    if path is None:
        return GMMPolicy(model, **options)
    saved = GMMPolicy.load(path)
    settings = dict(velocity_indices=saved.velocity_indices, belief_indices=saved.belief_indices,
                    mode_threshold=saved.mode_threshold, metadata=saved.metadata)
    return GMMPolicy(saved.model, **{**settings, **options})


_POLICIES = Registry("policy", {
    "greedy": GreedyPolicy,
    "spiral": SpiralPolicy,
    "random": RandomPolicy,
    "noisy-greedy": NoisyGreedyDemonstrator,
    "gmm": _make_gmm,
})


def names() -> tuple[str, ...]:
    """Every registered policy name, sorted."""
    return _POLICIES.names()


def make(name: str, **options: Any) -> Any:
    """Build the policy registered as ``name`` with ``options`` (the class's constructor arguments).

    ``make("spiral", pitch=0.01)``; ``make("gmm", path="policy.npz")``.
    """
    return _POLICIES.make(name, **options)


def register(name: str, factory: Callable[..., Any]) -> None:
    """Register ``factory(**options) -> Policy`` under ``name`` (ValueError if taken)."""
    _POLICIES.register(name, factory)
