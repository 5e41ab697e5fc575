"""Environments registered by name (docs/architecture.md, house rule 10): ``make_env(name, **options)``.

Factories are imported lazily, so asking for the kinematic search world never imports MuJoCo.
"""
from __future__ import annotations

import importlib
from typing import Any, Callable

__all__ = ["make_env", "register_env", "env_names"]

# name -> (module, attribute, whether the factory takes the name as its first argument)
_LAZY: dict[str, tuple[str, str, bool]] = {
    "search": ("pbdpomdp.envs.search", "make_search_env", False),
    "kuka-socket": ("pbdpomdp.envs.kuka", "make_env", True),
    "handheld-socket": ("pbdpomdp.envs.kuka", "make_env", True),
}
_FACTORIES: dict[str, Callable[..., Any]] = {}


def register_env(name: str, factory: Callable[..., Any]) -> None:
    """Register ``factory(**options) -> dm_env.Environment`` under ``name`` (ValueError if taken)."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"name must be a non-empty string, got {name!r}")
    if name in _FACTORIES or name in _LAZY:
        raise ValueError(f"environment name {name!r} is already registered")
    if not callable(factory):
        raise ValueError(f"factory for {name!r} must be callable")
    _FACTORIES[name] = factory


def env_names() -> tuple[str, ...]:
    """Every registered environment name."""
    return tuple(sorted(set(_LAZY) | set(_FACTORIES)))


def make_env(name: str, **options: Any) -> Any:
    """Build the environment registered as ``name`` with ``options`` (see each factory's docstring).

    ``make_env("search", socket="B", termination="connect", seed=3)`` builds the kinematic search world
    (:func:`pbdpomdp.envs.search.make_search_env`); ``"kuka-socket"`` and ``"handheld-socket"`` build the
    MuJoCo environments of :mod:`pbdpomdp.envs.kuka` (needs the ``robot`` extra).
    """
    if name in _FACTORIES:
        return _FACTORIES[name](**options)
    if name not in _LAZY:
        raise ValueError(f"unknown environment name {name!r}; known: {', '.join(env_names())}")
    module, attribute, takes_name = _LAZY[name]
    factory = getattr(importlib.import_module(module), attribute)
    return factory(name, **options) if takes_name else factory(**options)
