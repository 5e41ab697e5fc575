"""The one rule of which components run in a compiled step kernel (docs/architecture.md, "The kernel rule").

A component (filter, policy, controller, world) that owns a numba step kernel says so through its
``kernel()`` method, which returns the kernel's plain-array arguments, or None. A subclass that
redefines one of the methods a kernel stands for is no longer described by it: ``kernel()`` returns
None and the agent and the rollouts call the component's Python methods instead.
"""
from __future__ import annotations

__all__ = ["overrides"]


def overrides(obj: object, base: type, *names: str) -> bool:
    """Whether ``obj``'s class redefines one of the methods ``names`` of ``base``."""
    return any(getattr(type(obj), name) is not getattr(base, name) for name in names)
