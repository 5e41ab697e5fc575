"""Environments (dm_env style) registered by name: ``make_env("search", **options)``.

* ``"search"`` — the fast kinematic search world (:mod:`pbdpomdp.envs.search`, §4.6);
* ``"kuka-socket"``, ``"handheld-socket"`` — MuJoCo worlds of :mod:`pbdpomdp.envs.kuka` (imported lazily).

The simulated blindfolded teachers that act in them live in :mod:`pbdpomdp.envs.teachers`.
"""
from pbdpomdp.envs.registry import env_names, make_env, register_env
from pbdpomdp.envs.search import SearchConfig, SearchEnv

__all__ = ["make_env", "register_env", "env_names", "SearchConfig", "SearchEnv"]
