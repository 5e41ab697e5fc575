"""The one registry shape shared by the pluggable layers (filters, policies, environments).

Each layer's ``registry`` module (:mod:`pbdpomdp.estimation.registry`, :mod:`pbdpomdp.policy.registry`,
:mod:`pbdpomdp.envs.registry`) holds one :class:`Registry` and exposes its three methods as
module functions::

    names() -> tuple[str, ...]          every registered name, sorted
    make(name, **options) -> component  factory(**options) of the name
    register(name, factory) -> None     add a factory under a new name

Every refusal is a ``ValueError`` with one line: an unknown name (listing the known ones), a name
already taken, or options the factory does not accept.
"""
from __future__ import annotations

import inspect
from collections.abc import Callable, Mapping
from typing import Any

__all__ = ["Registry"]


class Registry:
    """Factories by name for one kind of component.

    Parameters
    ----------
    kind : str
        What the components are ("filter", "policy", "environment"); used in the error messages.
    factories : mapping of str to callable, optional
        The initial ``name -> factory(**options)`` entries.
    """

    def __init__(self, kind: str, factories: Mapping[str, Callable[..., Any]] | None = None) -> None:
        self.kind = kind
        self._factories: dict[str, Callable[..., Any]] = {}
        for name, factory in (factories or {}).items():
            self.register(name, factory)

    def names(self) -> tuple[str, ...]:
        """Every registered name, sorted."""
        return tuple(sorted(self._factories))

    def register(self, name: str, factory: Callable[..., Any]) -> None:
        """Register ``factory(**options) -> component`` under ``name`` (ValueError if taken or not callable)."""
        if not isinstance(name, str) or not name:
            raise ValueError(f"{self.kind} name must be a non-empty string, got {name!r}")
        if name in self._factories:
            raise ValueError(f"{self.kind} name {name!r} is already registered")
        if not callable(factory):
            raise ValueError(f"factory for {self.kind} {name!r} must be callable")
        self._factories[name] = factory

    def make(self, name: str, **options: Any) -> Any:
        """A new component built by the factory registered as ``name`` with ``options``.

        Options the factory's signature does not accept, and a TypeError the factory raises on its
        options (a factory taking ``**options`` passes them on), become one-line ValueErrors naming
        the component; whatever ValueError the factory raises itself is passed on unchanged.
        """
        factory = self._factories.get(name)
        if factory is None:
            raise ValueError(f"unknown {self.kind} name {name!r}; known: {', '.join(self.names())}")
        try:
            signature = inspect.signature(factory)
        except (TypeError, ValueError):  # some builtins have no signature: let the call decide
            signature = None
        if signature is not None:
            try:
                signature.bind(**options)
            except TypeError as error:
                raise ValueError(f"bad options for {self.kind} {name!r}: {error}") from None
        try:
            return factory(**options)
        except TypeError as error:
            raise ValueError(f"bad options for {self.kind} {name!r}: {error}") from error
