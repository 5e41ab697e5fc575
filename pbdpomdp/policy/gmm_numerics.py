"""Numerics of :mod:`pbdpomdp.policy.gmm`: input checks and the log densities of a Gaussian mixture.

Conventions are scikit-learn's: a component's precision Cholesky factor is the upper-triangular
``P_k`` with ``Sigma_k^-1 = P_k P_k^T``, and the weighted log density of row ``x_n`` under component
``k`` is ``log w_k + log det P_k - d/2 log(2 pi) - ||(x_n - mu_k) P_k||^2 / 2``.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from pbdpomdp.policy import _kernels

__all__ = ["KERNEL_ROWS", "as_rng", "check_X", "check_weights", "is_positive_definite", "log_const", "logsumexp",
           "normalised_weights", "precision_cholesky", "weighted_log_prob"]

LOG_2PI = math.log(2.0 * math.pi)
#: Above this many rows the numba kernel evaluates log densities; below, NumPy does.
KERNEL_ROWS = 2048


def as_rng(rng: np.random.Generator | int | None, why: str) -> np.random.Generator:
    """``rng`` itself, or a new generator seeded by the int ``rng``; ValueError saying ``why`` it is needed."""
    if isinstance(rng, np.random.Generator):
        return rng
    if isinstance(rng, (int, np.integer)) and not isinstance(rng, bool):
        return np.random.default_rng(int(rng))
    raise ValueError(f"rng must be a np.random.Generator (or an int seed) to {why}, got {rng!r}")


def check_X(X: Any, name: str = "X", n_features: int | None = None) -> np.ndarray:
    """A C-contiguous float copy of finite data X (N, d), or ValueError naming ``name``."""
    try:
        out = np.asarray(X, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{name} must be a real 2-D array: {error}") from None
    if out.ndim != 2:
        raise ValueError(f"{name} must be 2-D (n_samples, n_features), got shape {out.shape}")
    if out.shape[0] == 0 or out.shape[1] == 0:
        raise ValueError(f"{name} must have at least one sample and one feature, got shape {out.shape}")
    if n_features is not None and out.shape[1] != n_features:
        raise ValueError(f"{name} must have {n_features} features, got {out.shape[1]}")
    if not np.all(np.isfinite(out)):
        raise ValueError(f"{name} contains NaN or inf")
    return np.ascontiguousarray(out)


def check_weights(sample_weight: Any, n_samples: int, name: str = "sample_weight") -> np.ndarray:
    """Validated non-negative sample weights (n_samples,), not all zero; ones for None."""
    if sample_weight is None:
        return np.ones(n_samples)
    try:
        w = np.asarray(sample_weight, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{name} must be a real 1-D array: {error}") from None
    if w.shape != (n_samples,):
        raise ValueError(f"{name} must have shape ({n_samples},), got {w.shape}")
    if not np.all(np.isfinite(w)):
        raise ValueError(f"{name} contains NaN or inf")
    if np.any(w < 0):
        raise ValueError(f"{name} must be non-negative, got minimum {w.min()!r}")
    if not np.any(w > 0):
        raise ValueError(f"{name} is all zero: there is nothing to fit")
    return np.ascontiguousarray(w)


def normalised_weights(w: np.ndarray) -> np.ndarray:
    """Weights rescaled to sum to the number of rows (unit weights stay exactly 1)."""
    total = w.sum()
    return w if total == w.shape[0] else w * (w.shape[0] / total)


def precision_cholesky(covariances: np.ndarray, name: str = "covariances") -> np.ndarray:
    """Upper-triangular ``P_k`` with ``Sigma_k^-1 = P_k P_k^T`` (scikit-learn's convention)."""
    try:
        chol = np.linalg.cholesky(covariances)
    except np.linalg.LinAlgError:
        bad = next(k for k in range(covariances.shape[0]) if not is_positive_definite(covariances[k]))
        raise ValueError(
            f"{name}[{bad}] is not positive definite (a singular cluster); "
            "increase reg_covar, the covariance floor"
        ) from None
    # One batched call (per-component LAPACK calls cost more than the maths at this size).
    eye = np.broadcast_to(np.eye(covariances.shape[-1]), covariances.shape)
    return np.triu(np.swapaxes(np.linalg.solve(chol, eye), 1, 2))


def is_positive_definite(matrix: np.ndarray) -> bool:
    """Whether the symmetric ``matrix`` (d, d) has a Cholesky factor."""
    try:
        np.linalg.cholesky(matrix)
    except np.linalg.LinAlgError:
        return False
    return True


def logsumexp(values: np.ndarray, axis: int = 1, keepdims: bool = False) -> np.ndarray:
    """log sum exp along ``axis`` (rows of finite log densities; cheaper than SciPy's on small arrays)."""
    top = values.max(axis=axis, keepdims=True)
    out = top + np.log(np.exp(values - top).sum(axis=axis, keepdims=True))
    return out if keepdims else np.squeeze(out, axis=axis)


def log_const(weights: np.ndarray, prec_chol: np.ndarray) -> np.ndarray:
    """``log w_k + log det P_k - d/2 log(2 pi)`` per component."""
    n_features = prec_chol.shape[-1]
    with np.errstate(divide="ignore"):
        log_w = np.log(weights)
    log_det = np.log(np.diagonal(prec_chol, axis1=1, axis2=2)).sum(axis=1)
    return log_w + log_det - 0.5 * n_features * LOG_2PI


def weighted_log_prob(X, means, prec_chol, log_const) -> np.ndarray:
    """``log w_k + log g(x_n; mu_k, Sigma_k)`` for every row of X (N, d) and component: (N, K) nats."""
    if X.shape[0] >= KERNEL_ROWS:
        return _kernels.weighted_log_prob(X, means, prec_chol, log_const)
    return _kernels.weighted_log_prob_numpy(X, means, prec_chol, log_const)
