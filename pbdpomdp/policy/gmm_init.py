"""Initialisation of :class:`~pbdpomdp.policy.gmm.GaussianMixture`: weighted k-means++ and Lloyd.

k-means++ seeding (greedy variant, sampling proportional to ``q_m D(x_m)^2``) draws from an injected
``np.random.Generator``; optional weighted Lloyd iterations refine the centres; the hard assignment
of every point to its nearest centre then gives the starting weights, means and covariances.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["assign_nearest", "kmeans_plusplus", "lloyd", "params_from_labels"]


def _sq_distances(X: np.ndarray, centres: np.ndarray, x_sq: np.ndarray) -> np.ndarray:
    """Squared Euclidean distances (N, C), clipped at zero."""
    d2 = x_sq[:, None] - 2.0 * (X @ centres.T) + np.einsum("cd,cd->c", centres, centres)[None, :]
    return np.maximum(d2, 0.0)


def kmeans_plusplus(X, w, n_clusters, rng) -> np.ndarray:
    """Greedy weighted k-means++ seeding (Arthur & Vassilvitskii 2007; scikit-learn's variant)."""
    n_samples = X.shape[0]
    n_trials = 2 + int(math.log(n_clusters))
    x_sq = np.einsum("nd,nd->n", X, X)
    centres = np.empty((n_clusters, X.shape[1]))
    first = rng.choice(n_samples, p=w / w.sum())
    centres[0] = X[first]
    closest = _sq_distances(X, centres[:1], x_sq)[:, 0]
    for c in range(1, n_clusters):
        mass = w * closest
        total = mass.sum()
        if total <= 0.0:  # every weighted point already sits on a centre
            candidates = rng.choice(n_samples, size=n_trials, p=w / w.sum())
        else:
            cdf = np.cumsum(mass)
            candidates = np.searchsorted(cdf, rng.random(n_trials) * cdf[-1], side="right")
            candidates = np.minimum(candidates, n_samples - 1)
        d2 = np.minimum(closest[None, :], _sq_distances(X, X[candidates], x_sq).T)
        best = int(np.argmin(d2 @ w))
        centres[c] = X[candidates[best]]
        closest = d2[best]
    return centres


def assign_nearest(X: np.ndarray, centres: np.ndarray, x_sq: np.ndarray, chunk: int = 16384) -> np.ndarray:
    """Index (N,) of the nearest of ``centres`` (C, d) for every row of X (N, d); ``x_sq`` = row norms squared."""
    labels = np.empty(X.shape[0], dtype=np.intp)
    for start in range(0, X.shape[0], chunk):
        stop = start + chunk
        labels[start:stop] = np.argmin(_sq_distances(X[start:stop], centres, x_sq[start:stop]), axis=1)
    return labels


def lloyd(X, w, centres, n_iter) -> np.ndarray:
    """Weighted Lloyd iterations; returns the final hard labels (N,)."""
    x_sq = np.einsum("nd,nd->n", X, X)
    labels = assign_nearest(X, centres, x_sq)
    for _ in range(n_iter):
        mass = np.bincount(labels, weights=w, minlength=centres.shape[0])
        sums = np.stack(
            [np.bincount(labels, weights=w * X[:, j], minlength=centres.shape[0]) for j in range(X.shape[1])],
            axis=1,
        )
        filled = mass > 0
        centres = centres.copy()
        centres[filled] = sums[filled] / mass[filled, None]
        new = assign_nearest(X, centres, x_sq)
        if np.array_equal(new, labels):
            break
        labels = new
    return labels


def params_from_labels(X, w, labels, n_components, reg_covar):
    """Weights, means, covariances of a hard partition (empty clusters get a global fallback)."""
    n_features = X.shape[1]
    weights = np.bincount(labels, weights=w, minlength=n_components) + 10.0 * np.finfo(float).eps
    means = np.empty((n_components, n_features))
    covariances = np.empty((n_components, n_features, n_features))
    global_mean = w @ X / w.sum()
    for k in range(n_components):
        members = labels == k
        wk = w[members]
        if wk.sum() > 0:
            means[k] = wk @ X[members] / wk.sum()
            diff = X[members] - means[k]
            covariances[k] = (wk * diff.T) @ diff / wk.sum()
        else:
            means[k] = global_mean
            diff = X - global_mean
            covariances[k] = (w * diff.T) @ diff / w.sum()
        covariances[k].flat[:: n_features + 1] += reg_covar
    return weights / weights.sum(), means, covariances
