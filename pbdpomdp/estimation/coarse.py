"""A filter wrapper whose beliefs report the entropy a coarser grid would give (:class:`CoarseEntropyFilter`).

A policy learned on the beliefs of one grid sees, on a finer grid, entropies below anything in its
training data (the within-cell variance r²/12 that the covariance holds shrinks with the cell r).
Widening the covariance by the difference, v = (r_p² − r²)/12 per axis for training cells r_p,
gives back the training range while the position statistics stay the fine filter's. The registry
builds it over a point-mass filter as ``registry.make("pmf-coarse", world=world, entropy_resolution=r_p, ...)``.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from pbdpomdp.estimation import _pmf_step as S
from pbdpomdp.estimation.base import Belief
from pbdpomdp.kernel_rule import overrides

__all__ = ["CoarseEntropyFilter"]


class CoarseEntropyFilter:
    """A filter whose beliefs report the entropy of their covariance widened by ``extra_variance``.

    H = ½ ln((2πe)³ det(Σ + v I)) with Σ the wrapped filter's covariance (which holds its own cells'
    variance r²/12) and v = ``extra_variance`` m²: the entropy a filter on coarser cells would give,
    so that a policy learned on such beliefs sees its training range. Position, mean and covariance
    are the wrapped filter's; reset, predict and update are passed through (Filter protocol). Only
    the wrapped filter's public methods and attributes are used; its other public attributes
    (``pdf``, ``grid``, ``recoveries_``, ``density_at`` ...) read through this wrapper, but for its
    step kernel (:meth:`kernel`: the wrapped PMF's, the entropy widened).

    Parameters
    ----------
    filter : Filter
    extra_variance : float
        v, m² per axis (non-negative).
    """

    _LOG_2PIE3 = 3.0 * math.log(2.0 * math.pi * math.e)

    def __init__(self, filter: Any, extra_variance: float) -> None:
        if not (math.isfinite(extra_variance) and extra_variance >= 0):
            raise ValueError(f"extra_variance must be a non-negative number of m², got {extra_variance!r}")
        self.filter = filter
        self.extra_variance = float(extra_variance)

    def __getattr__(self, name: str) -> Any:  # public attributes of the wrapped filter: pdf, grid, recoveries_ ...
        if name.startswith("_") or name == "filter":  # not forwarded: private state stays the wrapped filter's
            raise AttributeError(name)
        return getattr(self.filter, name)

    def kernel(self) -> tuple | None:
        """The wrapped point-mass filter's step kernels with the entropy widened by ``extra_variance``
        (their ENTROPY_EXTRA), or None when the wrapped filter has none or this class is redefined
        (:mod:`pbdpomdp.kernel_rule`: the agent then calls the methods here)."""
        inner = getattr(self.filter, "kernel", None)
        found = inner() if callable(inner) else None
        if found is None or overrides(self, CoarseEntropyFilter, "reset", "predict", "update", "belief", "entropy_of"):
            return None
        (state, model, params), noise = found
        params = params.copy()
        params[S.ENTROPY_EXTRA] = self.extra_variance
        return (state, model, params), noise

    def replay(self, velocity: np.ndarray, dt: np.ndarray, features: np.ndarray) -> np.ndarray | None:
        """Beliefs (N, 4) of a recording in the wrapped filter's kernel loop with this wrapper's kernel (the
        entropy widened); None without a kernel (the caller then calls the methods here)."""
        kernel = self.kernel()
        if kernel is None:
            return None
        return self.filter.replay(velocity, dt, features, kernel=kernel)

    def reset(self, prior: Any, rng: np.random.Generator) -> None:
        self.filter.reset(prior, rng)

    def predict(self, velocity: np.ndarray, dt: float) -> None:
        self.filter.predict(velocity, dt)

    def update(self, feature: int) -> float:
        return self.filter.update(feature)

    def belief(self) -> Belief:
        """The wrapped filter's belief with the widened entropy (:meth:`entropy_of`)."""
        b = self.filter.belief()
        return Belief(b.map_position, self.entropy_of(b), b.mean, b.covariance)

    def entropy_of(self, b: Belief) -> float:
        """½ ln((2πe)³ det(Σ + v I)), nats, of a belief ``b`` of the wrapped filter (its own entropy
        if the determinant is not positive)."""
        v = self.extra_variance
        (a, d, e), (_, b_, f), (_, _, c) = b.covariance.tolist()  # symmetric: a d e / d b f / e f c
        a, b_, c = a + v, b_ + v, c + v
        det = a * (b_ * c - f * f) - d * (d * c - f * e) + e * (d * f - b_ * e)
        return 0.5 * (self._LOG_2PIE3 + math.log(det)) if det > 0 else b.entropy
