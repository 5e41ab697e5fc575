r"""Gaussian mixture regression (Eq. 4.5.1): the conditional of a fitted mixture at many inputs.

Splitting ``x = (x_o, x_i)`` into outputs and inputs,

    pi(x_o | x_i) = sum_k w_k(x_i) g(x_o; mu_o|i,k(x_i), Sigma_o|i,k)
    w_k(x_i)      ∝ w_k g(x_i; mu_i,k, Sigma_ii,k)
    mu_o|i,k      = mu_o,k + Sigma_oi,k Sigma_ii,k^-1 (x_i - mu_i,k)
    Sigma_o|i,k   = Sigma_oo,k - Sigma_oi,k Sigma_ii,k^-1 Sigma_io,k

The per-component quantities that do not depend on ``x_i`` (:class:`ConditionalMaps`) are computed
once per input index set and cached on the model. :class:`~pbdpomdp.policy.gmm.GaussianMixture`'s
``condition`` and ``regress`` call these functions.
"""
from __future__ import annotations

import operator
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from pbdpomdp.policy.gmm_numerics import check_X, log_const, logsumexp, precision_cholesky, weighted_log_prob

if TYPE_CHECKING:
    from pbdpomdp.policy.gmm import GaussianMixture

__all__ = ["ConditionalMaps", "GMRConditional", "check_inputs", "condition", "conditional_maps", "regress"]


class GMRConditional(NamedTuple):
    """The conditional mixture pi(x_o | x_i) of Eq. 4.5.1 for N query points.

    Attributes
    ----------
    weights : (N, K) array
        Conditional component weights w_k(x_i); each row sums to 1.
    means : (N, K, d_out) array
        Conditional means mu_o|i,k(x_i).
    covariances : (K, d_out, d_out) array
        Conditional covariances Sigma_o|i,k (they do not depend on x_i).
    """

    weights: np.ndarray
    means: np.ndarray
    covariances: np.ndarray

    def expectation(self) -> np.ndarray:
        """E[x_o | x_i] = sum_k w_k(x_i) mu_o|i,k(x_i), shape (N, d_out)."""
        return np.einsum("nk,nko->no", self.weights, self.means)


@dataclass(frozen=True)
class ConditionalMaps:
    """Per-component quantities of a conditioning, computed once per input index set."""

    inputs: tuple[int, ...]
    outputs: tuple[int, ...]
    mean_in: np.ndarray  # (K, di)
    mean_out: np.ndarray  # (K, do)
    gain: np.ndarray  # (K, do, di) = Sigma_oi Sigma_ii^-1
    covariances: np.ndarray  # (K, do, do)
    prec_chol_in: np.ndarray  # (K, di, di)
    log_const_in: np.ndarray  # (K,)


def check_inputs(model: GaussianMixture, input_indices: Sequence[int]) -> tuple[int, ...]:
    """``input_indices`` as distinct ints of the model's dimensions that leave at least one output."""
    model._check_fitted()
    d = model.n_features_in_
    try:
        inputs = tuple(operator.index(i) for i in input_indices)
    except TypeError:
        raise ValueError(f"input_indices must be a sequence of ints, got {input_indices!r}") from None
    if not inputs or len(set(inputs)) != len(inputs) or not all(0 <= i < d for i in inputs):
        raise ValueError(f"input_indices must be distinct indices in [0, {d}), got {input_indices!r}")
    if len(inputs) == d:
        raise ValueError("input_indices must leave at least one output dimension")
    return inputs


def conditional_maps(model: GaussianMixture, inputs: tuple[int, ...]) -> ConditionalMaps:
    """The model's :class:`ConditionalMaps` for ``inputs``, computed on first use and cached on the model."""
    maps = model._conditional_cache.get(inputs)
    if maps is not None:
        return maps
    outputs = tuple(i for i in range(model.n_features_in_) if i not in inputs)
    cov = model.covariances_
    cov_ii = cov[:, np.ix_(inputs, inputs)[0], np.ix_(inputs, inputs)[1]]
    cov_oi = cov[:, np.ix_(outputs, inputs)[0], np.ix_(outputs, inputs)[1]]
    cov_oo = cov[:, np.ix_(outputs, outputs)[0], np.ix_(outputs, outputs)[1]]
    gain = np.linalg.solve(cov_ii, np.swapaxes(cov_oi, 1, 2)).swapaxes(1, 2)  # Sigma_oi Sigma_ii^-1
    cond = cov_oo - gain @ np.swapaxes(cov_oi, 1, 2)
    cond = 0.5 * (cond + np.swapaxes(cond, 1, 2))
    prec_chol_in = precision_cholesky(cov_ii, "the input marginal covariances")
    maps = ConditionalMaps(
        inputs=inputs,
        outputs=outputs,
        mean_in=np.ascontiguousarray(model.means_[:, list(inputs)]),
        mean_out=np.ascontiguousarray(model.means_[:, list(outputs)]),
        gain=gain,
        covariances=cond,
        prec_chol_in=prec_chol_in,
        log_const_in=log_const(model.weights_, prec_chol_in),
    )
    model._conditional_cache[inputs] = maps
    return maps


def condition(model: GaussianMixture, input_indices: Sequence[int], x: np.ndarray) -> GMRConditional:
    """The conditional mixture pi(x_o | x_i) at the inputs ``x`` (see :meth:`GaussianMixture.condition
    <pbdpomdp.policy.gmm.GaussianMixture.condition>` for the shapes)."""
    maps = conditional_maps(model, check_inputs(model, input_indices))
    x = np.asarray(x, dtype=np.float64)
    if x.ndim == 1:
        x = x[None, :]
    x = check_X(x, "x", n_features=len(maps.inputs))
    log_joint = weighted_log_prob(x, maps.mean_in, maps.prec_chol_in, maps.log_const_in)
    weights = np.exp(log_joint - logsumexp(log_joint, axis=1, keepdims=True))
    diff = x[:, None, :] - maps.mean_in[None, :, :]
    means = maps.mean_out[None, :, :] + np.einsum("koi,nki->nko", maps.gain, diff)
    return GMRConditional(weights, means, maps.covariances.copy())


def regress(model: GaussianMixture, input_indices: Sequence[int], x: np.ndarray) -> np.ndarray:
    """Gaussian mixture regression E[x_o | x_i], shape (N, d_out)."""
    return condition(model, input_indices, x).expectation()
