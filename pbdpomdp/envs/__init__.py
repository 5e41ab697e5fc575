"""Environments (dm_env style) registered by name in :mod:`pbdpomdp.envs.registry`: ``make("search", **options)``.

* ``"search"`` — the fast kinematic search world (:mod:`pbdpomdp.envs.search`, §4.6);
* ``"kuka-socket"``, ``"handheld-socket"`` — MuJoCo worlds of :mod:`pbdpomdp.envs.kuka` (imported lazily).

The simulated blindfolded teachers that act in them live in :mod:`pbdpomdp.envs.teachers`.
"""
from pbdpomdp.envs.search import SearchConfig, SearchEnv

__all__ = ["SearchConfig", "SearchEnv"]
