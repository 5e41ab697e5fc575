"""The Policy protocol of the search phase and a base class that validates its inputs.

A policy maps the socket-frame belief vector ``b = [x_map (3, m), H (nats)]`` (§4.3) and the
direction currently followed to a unit search direction (docs/architecture.md, "Contracts")::

    direction(b (4,), current (3,)) -> (3,) unit vector.

``current`` is the last commanded direction (unit), or the zero vector when there is none yet
(right after a reset). Stochastic policies draw only from the generator given to ``reset``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from pbdpomdp.kernel_rule import overrides

__all__ = ["BasePolicy", "Policy", "PolicyKernel", "check_belief", "overrides", "check_current", "unit"]

#: |‖current‖ - 1| allowed for a "unit" current direction.
UNIT_TOLERANCE = 1e-6


@runtime_checkable
class Policy(Protocol):
    """A search policy in belief space (docs/architecture.md, "Contracts")."""

    def direction(self, b: np.ndarray, current: np.ndarray) -> np.ndarray:
        """Unit direction (3,) for belief ``b`` (4,) given the ``current`` direction (3,)."""


def check_belief(b: object, name: str = "b") -> np.ndarray:
    """A fresh (4,) float copy of a finite belief vector, or ValueError naming ``name``."""
    try:
        out = np.array(b, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a (4,) belief vector [x, y, z, H], got {b!r}") from None
    if out.shape != (4,):
        raise ValueError(f"{name} must be a (4,) belief vector [x, y, z, H], got shape {out.shape}")
    if not np.all(np.isfinite(out)):
        raise ValueError(f"{name} contains NaN or inf")
    return out


def check_current(current: object, name: str = "current") -> np.ndarray | None:
    """A fresh (3,) unit copy of ``current``, None for the zero vector, else ValueError."""
    try:
        out = np.array(current, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a (3,) unit vector (or zeros), got {current!r}") from None
    if out.shape != (3,):
        raise ValueError(f"{name} must be a (3,) unit vector (or zeros), got shape {out.shape}")
    if not np.all(np.isfinite(out)):
        raise ValueError(f"{name} contains NaN or inf")
    norm = math.sqrt(out.dot(out))
    if norm == 0.0:
        return None
    if abs(norm - 1.0) > UNIT_TOLERANCE:
        raise ValueError(f"{name} must have unit norm (or be zero), got norm {norm:.6g}")
    return out / norm


def unit(vector: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """``vector / ‖vector‖``, or ``fallback`` (already unit) when the norm is ~0."""
    vector = np.asarray(vector, dtype=np.float64)
    norm = math.sqrt(vector.dot(vector)) if vector.ndim == 1 else float(np.linalg.norm(vector))
    return vector / norm if norm > 1e-12 else np.array(fallback, dtype=np.float64)


@dataclass(frozen=True, eq=False)
class PolicyKernel:
    """How the agent's step kernel (:mod:`pbdpomdp.policy._agent_step`) runs a policy.

    ``kind`` is one of the kinds of :mod:`pbdpomdp.policy._baseline_kernels` (``KIND_*``); ``params``
    (P,) float64 its constants; ``state`` (S,) int64 and ``perturbation`` (3,) float64 are the
    policy's own state arrays (advanced in place by the kernel); ``normals`` says whether a step
    consumes one standard normal triple from the policy's generator; ``gmm`` the GMM policy's
    conditioning arrays (else None).
    """

    kind: int
    params: np.ndarray
    state: np.ndarray
    perturbation: np.ndarray
    normals: bool = False
    gmm: tuple | None = None


def _normalised(vector: np.ndarray) -> np.ndarray:
    """``vector / ‖vector‖`` for a float (3,) array (no ~0 guard: a zero vector gives NaN, as it did)."""
    return vector / math.sqrt(vector.dot(vector))


class BasePolicy:
    """Validates ``b`` and ``current``, calls ``_direction``, and checks the result is unit.

    Subclasses implement ``_direction(b, current)`` (``current`` is None when there is none) and,
    if they keep state or draw random numbers, ``_reset(rng)``.
    """

    def reset(self, rng: np.random.Generator | None = None) -> None:
        """Start a new episode; stochastic policies draw from ``rng`` only."""
        if rng is not None and not isinstance(rng, np.random.Generator):
            raise ValueError(f"rng must be a np.random.Generator, got {type(rng).__name__}")
        self._rng = rng
        self._reset(rng)

    def _reset(self, rng: np.random.Generator | None) -> None:
        """Hook for subclasses with state."""

    def _require_rng(self) -> np.random.Generator:
        rng = getattr(self, "_rng", None)
        if rng is None:
            raise ValueError(f"{type(self).__name__} is stochastic: call reset(rng) with a np.random.Generator first")
        return rng

    def direction(self, b: np.ndarray, current: np.ndarray) -> np.ndarray:
        """Unit search direction (3,) for the socket-frame belief ``b`` (4,)."""
        return _normalised(np.asarray(self._direction(check_belief(b), check_current(current)), dtype=np.float64))

    def kernel(self) -> PolicyKernel | None:
        """The policy's step kernel and state (None: the agent calls :meth:`direction` in Python)."""
        return None

    def _direction(self, b: np.ndarray, current: np.ndarray | None) -> np.ndarray:
        raise NotImplementedError
