"""pbdpomdp: learning haptic search policies from demonstrations in belief space (RL-PbD-POMDP)."""

__version__ = "0.1.0"

from pbdpomdp import _numba_cache  # noqa: E402  (before any kernel module: see its docstring)

_numba_cache.configure()
