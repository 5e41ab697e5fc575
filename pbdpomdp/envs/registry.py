"""Environments registered by name (docs/architecture.md, house rule 10): ``make(name, **options)``.

The registry's shape is the same in every layer (:mod:`pbdpomdp._registry`). The factories import
their environment module when called, so asking for the kinematic search world never imports MuJoCo.
"""
from __future__ import annotations

from functools import partial
from typing import Any, Callable

from pbdpomdp._registry import Registry

__all__ = ["make", "names", "register"]


def _search(**options: Any) -> Any:
    """The kinematic search world (:func:`pbdpomdp.envs.search.make_search_env`)."""
    from pbdpomdp.envs.search import make_search_env

    return make_search_env(**options)


def _kuka(name: str, **options: Any) -> Any:
    """The MuJoCo environment ``name`` of :mod:`pbdpomdp.envs.kuka` (needs the ``robot`` extra)."""
    from pbdpomdp.envs.kuka import make_env

    return make_env(name, **options)


_ENVIRONMENTS = Registry("environment", {"search": _search, "kuka-socket": partial(_kuka, "kuka-socket"),
                                         "handheld-socket": partial(_kuka, "handheld-socket")})


def names() -> tuple[str, ...]:
    """Every registered environment name, sorted."""
    return _ENVIRONMENTS.names()


def make(name: str, **options: Any) -> Any:
    """Build the environment registered as ``name`` with ``options`` (see each factory's docstring).

    ``make("search", socket="B", termination="connect", seed=3)`` builds the kinematic search world
    (:func:`pbdpomdp.envs.search.make_search_env`); ``"kuka-socket"`` and ``"handheld-socket"`` build the
    MuJoCo environments of :mod:`pbdpomdp.envs.kuka` (:func:`pbdpomdp.envs.kuka.make_env`).
    """
    return _ENVIRONMENTS.make(name, **options)


def register(name: str, factory: Callable[..., Any]) -> None:
    """Register ``factory(**options) -> dm_env.Environment`` under ``name`` (ValueError if taken)."""
    _ENVIRONMENTS.register(name, factory)
