r"""Gaussian mixture with full covariances: weighted EM (Q-EM), BIC selection, GMR conditional.

Model (Eq. 4.4.2)::

    pi_theta(x) = sum_k w_k g(x; mu_k, Sigma_k),     sum_k w_k = 1.

Fitting is expectation-maximisation with optional non-negative sample weights ``q_m`` (the Q-EM
M-step of Appendix 4.8.3; unit weights give standard EM). The E-step works in log space,

    log alpha(z_mk) = log w_k + log g(x_m; mu_k, Sigma_k) - logsumexp_j(...)       (Eq. 4.8.8)

and the M-step is

    N_k      = sum_m q_m alpha(z_mk)
    mu_k     = sum_m q_m alpha(z_mk) x_m / N_k                                      (Eq. 4.8.7)
    Sigma_k  = sum_m q_m alpha(z_mk) (x_m - mu_k)(x_m - mu_k)^T / N_k + reg_covar I (Eq. 4.8.9)
    w_k      = N_k / sum_m q_m                                                      (Eq. 4.8.10)

Eq. 4.8.9 prints the *old* mean inside the outer product; the maximiser of the weighted likelihood
uses the new one (as scikit-learn does), and so do we. ``reg_covar`` is the covariance floor: a
cluster that collapses onto a point or a line keeps ``reg_covar I`` and never turns NaN. EM stops
when the weighted mean log-likelihood ``sum_m q_m log pi(x_m) / sum_m q_m`` changes by less than
``tol`` between iterations. Integer weights are equivalent to duplicated samples and zero weights to
removed samples (the fit depends on the weights only through their ratios).

Initialisation is k-means++ (greedy variant, sampling proportional to ``q_m D(x_m)^2``) from an
injected ``np.random.Generator``, optionally refined by weighted Lloyd iterations; the hard
assignments then give the starting weights, means and covariances.

**BIC with weights.** ``BIC = -2 n L + p ln n`` with ``L`` the weighted mean log-likelihood and
``p = K d + K d (d+1)/2 + K - 1`` free parameters. With weights, ``n`` is Kish's *effective sample
size* ``n_eff = (sum q)^2 / sum q^2``: it equals the number of points for unit (or any constant)
weights, so the criterion is scikit-learn's, it is invariant to rescaling the weights, as the fit
is, and it counts a sample whose weight is nearly zero as nearly absent. (Integer *frequency*
weights are therefore not counted as duplicates by the BIC; pass duplicated rows if that is what
the weights mean.)

**Gaussian mixture regression** (Eq. 4.5.1). Splitting ``x = (x_o, x_i)`` into outputs and inputs,

    pi(x_o | x_i) = sum_k w_k(x_i) g(x_o; mu_o|i,k(x_i), Sigma_o|i,k)
    w_k(x_i)      ∝ w_k g(x_i; mu_i,k, Sigma_ii,k)
    mu_o|i,k      = mu_o,k + Sigma_oi,k Sigma_ii,k^-1 (x_i - mu_i,k)
    Sigma_o|i,k   = Sigma_oo,k - Sigma_oi,k Sigma_ii,k^-1 Sigma_io,k

computed for many ``x_i`` at once.

Persistence is one ``.npz`` holding the arrays and a JSON header (format name and version),
loaded with ``allow_pickle=False``.

This module holds the model, its EM and the BIC selection; the numerics are in
:mod:`~pbdpomdp.policy.gmm_numerics`, the k-means initialisation in :mod:`~pbdpomdp.policy.gmm_init`,
the conditioning (GMR) in :mod:`~pbdpomdp.policy.gmm_regression` and the file format in
:mod:`~pbdpomdp.policy.gmm_io`.
"""
from __future__ import annotations

import logging
import math
import os
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np

from pbdpomdp.policy import _kernels, gmm_io, gmm_regression
from pbdpomdp.policy.gmm_init import assign_nearest, kmeans_plusplus, lloyd, params_from_labels
from pbdpomdp.policy.gmm_io import FORMAT_NAME, FORMAT_VERSION
from pbdpomdp.policy.gmm_numerics import (as_rng, check_X, check_weights, log_const, logsumexp, normalised_weights,
                                          precision_cholesky, weighted_log_prob)
from pbdpomdp.policy.gmm_regression import ConditionalMaps, GMRConditional

__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "BICSelection",
    "GMRConditional",
    "GaussianMixture",
    "select_n_components",
    "warm_start",
]

logger = logging.getLogger(__name__)

_INIT_METHODS = ("kmeans", "k-means++")
#: A component whose (normalised) weight mass falls below this keeps its previous parameters.
_DEAD_MASS = 1e-8


class GaussianMixture:
    """Gaussian mixture model with full covariances, fitted by (weighted) EM.

    Parameters
    ----------
    n_components : int, default 1
        Number of Gaussian components K.
    reg_covar : float, default 1e-6
        Covariance floor added to every covariance's diagonal (units of the data squared).
    tol : float, default 1e-3
        Convergence threshold on the change of the weighted mean log-likelihood (nats).
    max_iter : int, default 100
        Maximum number of EM iterations per initialisation (0: keep the initial parameters).
    n_init : int, default 1
        Number of initialisations; the one with the best final log-likelihood is kept.
    init_params : {"kmeans", "k-means++"}, default "kmeans"
        ``"kmeans"``: k-means++ seeding refined by up to ``kmeans_iter`` weighted Lloyd iterations;
        ``"k-means++"``: seeding only. Points are then assigned to their nearest centre.
    kmeans_iter : int, default 20
        Lloyd iterations of the ``"kmeans"`` initialisation.
    weights_init : (K,) array, optional
        Initial weights (positive, summing to 1).
    means_init : (K, d) array, optional
        Initial means. When given, the initialisation is deterministic: missing weights and
        covariances come from assigning each point to its nearest initial mean.
    precisions_init : (K, d, d) array, optional
        Initial precision matrices (inverse covariances), as in scikit-learn.
    covariances_init : (K, d, d) array, optional
        Initial covariances (alternative to ``precisions_init``).

    Attributes
    ----------
    weights_ : (K,) array
    means_ : (K, d) array
    covariances_ : (K, d, d) array
    precisions_cholesky_ : (K, d, d) array
        Upper-triangular ``P_k`` with ``Sigma_k^-1 = P_k P_k^T``.
    converged_ : bool
    n_iter_ : int
        EM iterations of the best initialisation.
    lower_bound_ : float
        Weighted mean log-likelihood at the last E-step of the best initialisation, nats.
    lower_bounds_ : list of float
        The same at every iteration.
    n_features_in_ : int
    metadata_ : dict
        JSON-able data stored with the model by :meth:`save` (empty after :meth:`fit`).
    """

    def __init__(
        self,
        n_components: int = 1,
        *,
        reg_covar: float = 1e-6,
        tol: float = 1e-3,
        max_iter: int = 100,
        n_init: int = 1,
        init_params: str = "kmeans",
        kmeans_iter: int = 20,
        weights_init: np.ndarray | None = None,
        means_init: np.ndarray | None = None,
        precisions_init: np.ndarray | None = None,
        covariances_init: np.ndarray | None = None,
    ) -> None:
        self.n_components = n_components
        self.reg_covar = reg_covar
        self.tol = tol
        self.max_iter = max_iter
        self.n_init = n_init
        self.init_params = init_params
        self.kmeans_iter = kmeans_iter
        self.weights_init = weights_init
        self.means_init = means_init
        self.precisions_init = precisions_init
        self.covariances_init = covariances_init

    _PARAMS = (
        "n_components", "reg_covar", "tol", "max_iter", "n_init", "init_params", "kmeans_iter",
        "weights_init", "means_init", "precisions_init", "covariances_init",
    )

    def get_params(self, deep: bool = True) -> dict[str, Any]:
        """Constructor arguments (scikit-learn convention, so ``sklearn.base.clone`` works)."""
        return {name: getattr(self, name) for name in self._PARAMS}

    def set_params(self, **params: Any) -> "GaussianMixture":
        """Set constructor arguments; returns self."""
        for name, value in params.items():
            if name not in self._PARAMS:
                raise ValueError(f"unknown parameter {name!r} of GaussianMixture; known: {self._PARAMS}")
            setattr(self, name, value)
        return self

    # ------------------------------------------------------------------ validation
    def _check_hyperparameters(self) -> None:
        def is_int(value: Any) -> bool:
            return isinstance(value, (int, np.integer)) and not isinstance(value, bool)

        if not is_int(self.n_components) or self.n_components < 1:
            raise ValueError(f"n_components must be an int >= 1, got {self.n_components!r}")
        if not (isinstance(self.reg_covar, (int, float)) and math.isfinite(self.reg_covar) and self.reg_covar >= 0):
            raise ValueError(f"reg_covar must be a finite float >= 0, got {self.reg_covar!r}")
        if not (isinstance(self.tol, (int, float)) and math.isfinite(self.tol) and self.tol >= 0):
            raise ValueError(f"tol must be a finite float >= 0, got {self.tol!r}")
        if not is_int(self.max_iter) or self.max_iter < 0:
            raise ValueError(f"max_iter must be an int >= 0, got {self.max_iter!r}")
        if not is_int(self.n_init) or self.n_init < 1:
            raise ValueError(f"n_init must be an int >= 1, got {self.n_init!r}")
        if not is_int(self.kmeans_iter) or self.kmeans_iter < 0:
            raise ValueError(f"kmeans_iter must be an int >= 0, got {self.kmeans_iter!r}")
        if self.init_params not in _INIT_METHODS:
            raise ValueError(f"init_params must be one of {_INIT_METHODS}, got {self.init_params!r}")
        if self.precisions_init is not None and self.covariances_init is not None:
            raise ValueError("give precisions_init or covariances_init, not both")

    def _user_init(self, n_features: int) -> tuple[np.ndarray | None, np.ndarray | None, np.ndarray | None]:
        K, d = self.n_components, n_features
        weights = means = covariances = None
        if self.weights_init is not None:
            weights = np.asarray(self.weights_init, dtype=np.float64)
            if weights.shape != (K,) or not np.all(np.isfinite(weights)) or np.any(weights <= 0):
                raise ValueError(f"weights_init must be {K} positive finite weights, got {self.weights_init!r}")
            if abs(weights.sum() - 1.0) > 1e-6:
                raise ValueError(f"weights_init must sum to 1, got {weights.sum()!r}")
            weights = weights / weights.sum()
        if self.means_init is not None:
            means = np.asarray(self.means_init, dtype=np.float64)
            if means.shape != (K, d) or not np.all(np.isfinite(means)):
                raise ValueError(f"means_init must be a finite ({K}, {d}) array, got shape {means.shape}")
        for name, value in (("precisions_init", self.precisions_init), ("covariances_init", self.covariances_init)):
            if value is None:
                continue
            matrices = np.asarray(value, dtype=np.float64)
            if matrices.shape != (K, d, d) or not np.all(np.isfinite(matrices)):
                raise ValueError(f"{name} must be a finite ({K}, {d}, {d}) array, got shape {matrices.shape}")
            if not np.allclose(matrices, np.swapaxes(matrices, 1, 2), rtol=1e-10, atol=0):
                raise ValueError(f"{name} must be symmetric")
            precision_cholesky(matrices, name)  # positive definite or a clear error
            covariances = np.linalg.inv(matrices) if name == "precisions_init" else matrices.copy()
            covariances = 0.5 * (covariances + np.swapaxes(covariances, 1, 2))
        return weights, means, covariances

    # ------------------------------------------------------------------ fitting
    def fit(
        self,
        X: np.ndarray,
        sample_weight: np.ndarray | None = None,
        *,
        rng: np.random.Generator | int | None = None,
    ) -> "GaussianMixture":
        """Fit the mixture by (weighted) EM.

        Parameters
        ----------
        X : (N, d) array
            Data (finite).
        sample_weight : (N,) array, optional
            Non-negative weights q_m (Q-EM); at least ``n_components`` must be positive.
            ``None`` means unit weights (standard EM).
        rng : np.random.Generator or int, optional
            Randomness of the k-means++ initialisation; required unless ``means_init`` is given.

        Returns
        -------
        self
        """
        self._check_hyperparameters()
        X = check_X(X)
        w = check_weights(sample_weight, X.shape[0])
        n_positive = int(np.count_nonzero(w))
        if n_positive < self.n_components:
            raise ValueError(
                f"X has {n_positive} samples with positive weight, fewer than "
                f"n_components = {self.n_components}"
            )
        user = self._user_init(X.shape[1])
        generator = None if self.means_init is not None else as_rng(rng, "initialise by k-means++")
        # Zero-weight rows take no part in anything: drop them once.
        if n_positive < X.shape[0]:
            keep = w > 0
            X, w = np.ascontiguousarray(X[keep]), w[keep]
        w = normalised_weights(w)
        total = float(w.sum())

        best: tuple | None = None
        best_bound = -np.inf
        for _ in range(self.n_init):
            result = self._run_em(X, w, total, *self._initial_parameters(X, w, user, generator))
            bound = result[-1][-1] if result[-1] else -np.inf
            if best is None or bound > best_bound:
                best, best_bound = result, bound
        weights, means, covariances, prec_chol, converged, n_iter, lower_bounds = best
        self.weights_, self.means_, self.covariances_ = weights, means, covariances
        self.precisions_cholesky_ = prec_chol
        self.converged_ = converged
        self.n_iter_ = n_iter
        self.lower_bounds_ = lower_bounds
        self.lower_bound_ = lower_bounds[-1] if lower_bounds else float("nan")
        self.n_features_in_ = X.shape[1]
        self.metadata_ = {}
        self._conditional_cache: dict[tuple[int, ...], ConditionalMaps] = {}
        if not converged and self.max_iter > 0:
            logger.warning(
                "EM did not converge in %d iterations (tol %g); increase max_iter or tol", n_iter, self.tol
            )
        return self

    def _initial_parameters(self, X, w, user, rng):
        weights, means, covariances = user
        if means is None:
            centres = kmeans_plusplus(X, w, self.n_components, rng)
            if self.init_params == "kmeans":
                labels = lloyd(X, w, centres, self.kmeans_iter)
            else:
                labels = assign_nearest(X, centres, np.einsum("nd,nd->n", X, X))
        else:
            labels = assign_nearest(X, means, np.einsum("nd,nd->n", X, X))
        if weights is None or means is None or covariances is None:
            w0, m0, c0 = params_from_labels(X, w, labels, self.n_components, self.reg_covar)
            weights = w0 if weights is None else weights
            means = m0 if means is None else means
            covariances = c0 if covariances is None else covariances
        return weights, means, covariances

    def _run_em(self, X, w, total, weights, means, covariances):
        prec_chol = precision_cholesky(covariances)
        lower_bounds: list[float] = []
        converged = False
        n_iter = 0
        eps = 10.0 * np.finfo(float).eps
        d = X.shape[1]
        for n_iter in range(1, self.max_iter + 1):
            ll, nk_raw, s1, s2 = _kernels.em_accumulate(X, w, means, prec_chol, log_const(weights, prec_chol))
            lower_bounds.append(ll / total)
            nk = nk_raw + eps
            shift = s1 / nk[:, None]
            new_cov = s2 / nk[:, None, None] - shift[:, :, None] * shift[:, None, :]
            new_cov = 0.5 * (new_cov + np.swapaxes(new_cov, 1, 2))
            new_cov[:, np.arange(d), np.arange(d)] += self.reg_covar
            dead = nk_raw < _DEAD_MASS
            if np.any(dead):
                logger.debug("EM: %d components with no mass keep their parameters", int(dead.sum()))
                shift[dead] = 0.0
                new_cov[dead] = covariances[dead]
            means = means + shift
            covariances = new_cov
            weights = nk / nk.sum()
            prec_chol = precision_cholesky(covariances)
            if len(lower_bounds) > 1 and abs(lower_bounds[-1] - lower_bounds[-2]) < self.tol:
                converged = True
                break
        return weights, means, covariances, prec_chol, converged, n_iter, lower_bounds

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_parameters(
        cls, weights: np.ndarray, means: np.ndarray, covariances: np.ndarray, **hyperparameters: Any
    ) -> "GaussianMixture":
        """A fitted mixture with the given parameters (validated).

        Parameters
        ----------
        weights : (K,) array
            Positive, summing to 1 (renormalised within 1e-6).
        means : (K, d) array
        covariances : (K, d, d) array
            Symmetric positive definite.
        **hyperparameters
            Constructor arguments (``reg_covar``, ``tol``, ...).
        """
        weights = np.asarray(weights, dtype=np.float64)
        means = np.asarray(means, dtype=np.float64)
        covariances = np.asarray(covariances, dtype=np.float64)
        if means.ndim != 2:
            raise ValueError(f"means must be (K, d), got shape {means.shape}")
        K, d = means.shape
        model = cls(K, weights_init=weights, means_init=means, covariances_init=covariances, **hyperparameters)
        model._check_hyperparameters()
        w0, m0, c0 = model._user_init(d)
        model.weights_init = model.means_init = model.covariances_init = None
        if w0 is None or c0 is None:
            raise ValueError("weights and covariances are required")
        model._set_fitted(w0, m0, c0, converged=False, n_iter=0, lower_bounds=[])
        return model

    def _set_fitted(self, weights, means, covariances, *, converged, n_iter, lower_bounds, metadata=None):
        self.weights_ = np.array(weights, dtype=np.float64)
        self.means_ = np.array(means, dtype=np.float64)
        self.covariances_ = np.array(covariances, dtype=np.float64)
        self.precisions_cholesky_ = precision_cholesky(self.covariances_)
        self.converged_ = bool(converged)
        self.n_iter_ = int(n_iter)
        self.lower_bounds_ = [float(v) for v in lower_bounds]
        self.lower_bound_ = self.lower_bounds_[-1] if self.lower_bounds_ else float("nan")
        self.n_features_in_ = self.means_.shape[1]
        self.metadata_ = dict(metadata or {})
        self._conditional_cache = {}

    def _check_fitted(self) -> None:
        if not hasattr(self, "means_"):
            raise ValueError("this GaussianMixture is not fitted yet; call fit() or load()")

    # ------------------------------------------------------------------ densities
    def _log_joint(self, X: np.ndarray) -> np.ndarray:
        self._check_fitted()
        X = check_X(X, n_features=self.n_features_in_)
        return weighted_log_prob(
            X, self.means_, self.precisions_cholesky_, log_const(self.weights_, self.precisions_cholesky_)
        )

    def score_samples(self, X: np.ndarray) -> np.ndarray:
        """Log density log pi(x) of every row of X (N, d); returns (N,) nats."""
        return logsumexp(self._log_joint(X), axis=1)

    def score(self, X: np.ndarray, sample_weight: np.ndarray | None = None) -> float:
        """Weighted mean log density ``sum q log pi(x) / sum q``, nats."""
        log_density = self.score_samples(X)
        w = check_weights(sample_weight, log_density.shape[0])
        return float(w @ log_density / w.sum())

    def predict_proba(self, X: np.ndarray) -> np.ndarray:
        """Responsibilities alpha(z_nk) (Eq. 4.8.8), shape (N, K)."""
        log_joint = self._log_joint(X)
        return np.exp(log_joint - logsumexp(log_joint, axis=1, keepdims=True))

    def predict(self, X: np.ndarray) -> np.ndarray:
        """Most responsible component of every row, shape (N,) int."""
        return np.argmax(self._log_joint(X), axis=1)

    def sample(self, n_samples: int, rng: np.random.Generator | int) -> tuple[np.ndarray, np.ndarray]:
        """Draw ``n_samples`` points; returns ``(X (n, d), labels (n,))``."""
        self._check_fitted()
        if not isinstance(n_samples, (int, np.integer)) or isinstance(n_samples, bool) or n_samples < 0:
            raise ValueError(f"n_samples must be an int >= 0, got {n_samples!r}")
        generator = as_rng(rng, "sample")
        labels = generator.choice(self.n_components_, size=int(n_samples), p=self.weights_)
        chol = np.linalg.cholesky(self.covariances_)
        z = generator.standard_normal((int(n_samples), self.n_features_in_))
        return self.means_[labels] + np.einsum("nij,nj->ni", chol[labels], z), labels

    @property
    def n_components_(self) -> int:
        """Number of components of the fitted model."""
        self._check_fitted()
        return self.means_.shape[0]

    # ------------------------------------------------------------------ model selection
    def n_parameters(self) -> int:
        """Free parameters ``K d + K d (d+1)/2 + K - 1``."""
        self._check_fitted()
        K, d = self.means_.shape
        return K * d + K * d * (d + 1) // 2 + K - 1

    @staticmethod
    def effective_n(sample_weight: np.ndarray | None, n_samples: int) -> float:
        """Kish's effective sample size ``(sum q)^2 / sum q^2`` (``n_samples`` for unit weights)."""
        w = check_weights(sample_weight, n_samples)
        w = w / w.max()
        return float(w.sum() ** 2 / (w @ w))

    def _information(self, X: np.ndarray, sample_weight: np.ndarray | None) -> tuple[float, float]:
        """``(n_eff, -2 n_eff L)`` of the data under the model."""
        self._check_fitted()
        X = check_X(X, n_features=self.n_features_in_)
        n = self.effective_n(sample_weight, X.shape[0])
        return n, -2.0 * n * self.score(X, sample_weight)

    def bic(self, X: np.ndarray, sample_weight: np.ndarray | None = None) -> float:
        """Bayesian information criterion ``-2 n_eff L + p ln n_eff`` (lower is better)."""
        n, deviance = self._information(X, sample_weight)
        return deviance + self.n_parameters() * math.log(n)

    def aic(self, X: np.ndarray, sample_weight: np.ndarray | None = None) -> float:
        """Akaike information criterion ``-2 n_eff L + 2 p`` (lower is better)."""
        return self._information(X, sample_weight)[1] + 2.0 * self.n_parameters()

    # ------------------------------------------------------------------ regression (gmm_regression)
    def _conditional_maps(self, inputs: tuple[int, ...]) -> ConditionalMaps:
        """The per-component maps of conditioning on ``inputs`` (cached)."""
        return gmm_regression.conditional_maps(self, inputs)

    def condition(self, input_indices: Sequence[int], x: np.ndarray) -> GMRConditional:
        """The conditional mixture pi(x_o | x_i) (Eq. 4.5.1) at many input points.

        Parameters
        ----------
        input_indices : sequence of int
            Dimensions conditioned on (d_in of them); the outputs are the remaining dimensions
            in increasing order.
        x : (N, d_in) array, or (d_in,) for one point
            Input values.

        Returns
        -------
        GMRConditional
            ``weights`` (N, K), ``means`` (N, K, d_out), ``covariances`` (K, d_out, d_out).
        """
        return gmm_regression.condition(self, input_indices, x)

    def regress(self, input_indices: Sequence[int], x: np.ndarray) -> np.ndarray:
        """Gaussian mixture regression E[x_o | x_i], shape (N, d_out)."""
        return gmm_regression.regress(self, input_indices, x)

    def marginal(self, indices: Sequence[int]) -> "GaussianMixture":
        """The marginal mixture over the dimensions ``indices`` (a new fitted model)."""
        self._check_fitted()
        d = self.n_features_in_
        keep = [int(i) for i in indices]
        if not keep or len(set(keep)) != len(keep) or not all(0 <= i < d for i in keep):
            raise ValueError(f"indices must be distinct indices in [0, {d}), got {indices!r}")
        sub = np.ix_(keep, keep)
        return GaussianMixture.from_parameters(
            self.weights_, self.means_[:, keep], self.covariances_[:, sub[0], sub[1]], reg_covar=self.reg_covar
        )

    # ------------------------------------------------------------------ persistence (gmm_io)
    def save(self, path: str | os.PathLike, metadata: Mapping[str, Any] | None = None) -> None:
        """Write the fitted model to ``path`` (.npz with arrays and a JSON header; no pickle).

        Parameters
        ----------
        path : path-like
            Output file (written as given, no suffix added).
        metadata : mapping, optional
            JSON-able data stored with the model (read back into ``metadata_``); defaults to
            the model's current ``metadata_``.
        """
        gmm_io.save(self, path, metadata)

    @classmethod
    def load(cls, path: str | os.PathLike) -> "GaussianMixture":
        """Read a model written by :meth:`save`; checks the format name and version.

        Raises
        ------
        FileNotFoundError
            If ``path`` does not exist.
        ValueError
            If the file is not a valid saved mixture of this format version.
        """
        return gmm_io.load(cls, path)

    def __repr__(self) -> str:
        state = f"fitted K={self.means_.shape[0]} d={self.means_.shape[1]}" if hasattr(self, "means_") else "unfitted"
        return f"GaussianMixture(n_components={self.n_components}, reg_covar={self.reg_covar}, {state})"


class BICSelection(NamedTuple):
    """Result of :func:`select_n_components`.

    Attributes
    ----------
    model : GaussianMixture
        The fitted mixture with the lowest BIC.
    n_components : tuple of int
        The candidates tried.
    bic : (C,) array
        BIC of each candidate (``inf`` where the fit was impossible, e.g. too few points).
    """

    model: GaussianMixture
    n_components: tuple[int, ...]
    bic: np.ndarray


def warm_start(model: GaussianMixture) -> dict[str, np.ndarray]:
    """The constructor arguments that start EM from ``model``'s fitted parameters (a warm start)."""
    model._check_fitted()
    return {"weights_init": model.weights_ / model.weights_.sum(), "means_init": model.means_.copy(),
            "covariances_init": model.covariances_.copy()}


def select_n_components(
    X: np.ndarray,
    candidates: Sequence[int],
    *,
    rng: np.random.Generator | int,
    sample_weight: np.ndarray | None = None,
    warm: GaussianMixture | None = None,
    **options: Any,
) -> BICSelection:
    """Fit one mixture per candidate K and keep the one with the lowest (weighted) BIC.

    Parameters
    ----------
    X : (N, d) array
    candidates : sequence of int
        Numbers of components to try.
    rng : np.random.Generator or int
        Randomness of the initialisations (one stream shared by the candidates, in order).
    sample_weight : (N,) array, optional
        Sample weights (see the module docstring for what n means in the BIC).
    warm : GaussianMixture, optional
        A fitted mixture over the same columns: the candidate with its number of components starts EM
        from its parameters (a warm start, drawing nothing), the others from k-means++.
    **options
        Further :class:`GaussianMixture` arguments (``reg_covar``, ``max_iter``, ...).
    """
    candidates = tuple(int(k) for k in candidates)
    if not candidates:
        raise ValueError("candidates must hold at least one number of components")
    X = check_X(X)
    w = check_weights(sample_weight, X.shape[0])
    generator = as_rng(rng, "initialise the candidates")
    n_positive = int(np.count_nonzero(w))
    scores = np.full(len(candidates), np.inf)
    best: GaussianMixture | None = None
    best_score = np.inf
    for index, k in enumerate(candidates):
        if k > n_positive:
            continue
        if warm is not None and k == warm.n_components_:
            model = GaussianMixture(k, **warm_start(warm), **options).fit(X, sample_weight)
        else:
            model = GaussianMixture(k, **options).fit(X, sample_weight, rng=generator)
        scores[index] = model.bic(X, sample_weight)
        if best is None or scores[index] < best_score:
            best, best_score = model, scores[index]
    if best is None:
        raise ValueError(f"no candidate in {candidates} fits {n_positive} weighted samples")
    return BICSelection(best, candidates, scores)
