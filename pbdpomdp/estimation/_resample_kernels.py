"""numba resampling kernels of the particle filter, each with a plain NumPy twin that a test compares with it.

Resampling draws n ancestor indices a_1..a_n from the weights w_1..w_N (non-negative, at least one
positive, not necessarily normalised): P(a = j) = w_j / Σ w. With W_j = Σ_{i≤j} w_i / max w the
cumulative weights (scaled by the largest weight, so that neither overflow nor underflow can occur)
and T = W_N their total, a "position" t ∈ [0, T) selects the first j with W_j > t:

* multinomial: t_i = u_i T with n independent uniforms u_i (i.i.d. draws);
* stratified:  t_i = (u_i + i) T / n, one uniform in each of n equal strata;
* systematic:  t_i = (u + i) T / n, one uniform shared by all strata;
* residual:    ⌊n w_j / Σ w⌋ deterministic copies of every j, then the n − k remaining draws
  multinomial over the residual weights n w_j / Σ w − ⌊n w_j / Σ w⌋ (Liu and Chen 1998).

Round-off (weights summing to 1 − 1e-9, float32 weights, t_i rounding up to T) never makes an index
run past the end: a selected index is clipped to the last positive weight, and because the choice is
"first j with W_j > t", a zero weight (W_j = W_{j−1}) is never selected.

Conventions (house rule 4): pure functions over contiguous float64 arrays and scalars; the uniforms
are drawn by the caller (no RNG here) in [0, 1); the kernels do not validate (the caller does).
"""
from __future__ import annotations

import numpy as np
from numba import njit

__all__ = [
    "SCHEMES", "uniform_count",
    "multinomial", "multinomial_numpy",
    "stratified", "stratified_numpy",
    "systematic", "systematic_numpy",
    "residual", "residual_numpy",
]

#: Resampling schemes, by name.
SCHEMES = ("multinomial", "stratified", "systematic", "residual")


def uniform_count(scheme: str, n_out: int) -> int:
    """Number of uniforms the caller must draw for ``scheme`` to produce ``n_out`` indices."""
    if scheme not in SCHEMES:
        raise ValueError(f"scheme must be one of {SCHEMES}, got {scheme!r}")
    return 1 if scheme == "systematic" else int(n_out)


# ---------------------------------------------------------------------------------------------
@njit(cache=True)
def _cumulative(weights):
    """(W (N,) cumulative weights scaled by the largest weight, index of the last positive weight)."""
    n = weights.shape[0]
    peak = 0.0
    last = -1
    for i in range(n):
        if weights[i] > peak:
            peak = weights[i]
        if weights[i] > 0.0:
            last = i
    cumulative = np.empty(n)
    acc = 0.0
    for i in range(n):
        acc += weights[i] / peak
        cumulative[i] = acc
    return cumulative, last


def _cumulative_numpy(weights):
    """NumPy twin of :func:`_cumulative` (np.cumsum accumulates in order, as the loop does)."""
    positive = np.flatnonzero(weights > 0.0)
    last = int(positive[-1])
    return np.cumsum(weights / weights.max()), last


@njit(cache=True)
def _select_sorted(cumulative, last, positions, out, start):
    """out[start + i] = first j ≤ last with W_j > positions[i], for ascending positions (one merge)."""
    j = 0
    for i in range(positions.shape[0]):
        t = positions[i]
        while j < last and cumulative[j] <= t:
            j += 1
        out[start + i] = j


@njit(cache=True)
def _select(cumulative, last, positions, out, start):
    """out[start + i] = first j ≤ last with W_j > positions[i], for positions in any order (bisection)."""
    for i in range(positions.shape[0]):
        t = positions[i]
        lo = 0
        hi = last  # invariant: the answer lies in [lo, hi]
        while lo < hi:
            mid = (lo + hi) // 2
            if cumulative[mid] > t:
                hi = mid
            else:
                lo = mid + 1
        out[start + i] = lo


def _select_numpy(cumulative, last, positions):
    """NumPy twin of :func:`_select` and :func:`_select_sorted`."""
    return np.minimum(np.searchsorted(cumulative, positions, side="right"), last).astype(np.int64)


# ---------------------------------------------------------------------------------------------
@njit(cache=True)
def multinomial(weights, uniforms):
    """Indices (n,) int64 of n = len(uniforms) i.i.d. draws from ``weights`` (N,)."""
    cumulative, last = _cumulative(weights)
    out = np.empty(uniforms.shape[0], dtype=np.int64)
    _select(cumulative, last, uniforms * cumulative[last], out, 0)
    return out


def multinomial_numpy(weights, uniforms):
    """NumPy twin of :func:`multinomial`."""
    cumulative, last = _cumulative_numpy(weights)
    return _select_numpy(cumulative, last, uniforms * cumulative[last])


@njit(cache=True)
def stratified(weights, uniforms):
    """Indices (n,) int64, one draw in each of n = len(uniforms) strata of the cumulative weights."""
    cumulative, last = _cumulative(weights)
    n = uniforms.shape[0]
    positions = (uniforms + np.arange(n)) * (cumulative[last] / n)
    out = np.empty(n, dtype=np.int64)
    _select_sorted(cumulative, last, positions, out, 0)
    return out


def stratified_numpy(weights, uniforms):
    """NumPy twin of :func:`stratified`."""
    cumulative, last = _cumulative_numpy(weights)
    n = len(uniforms)
    return _select_numpy(cumulative, last, (uniforms + np.arange(n)) * (cumulative[last] / n))


@njit(cache=True)
def systematic(weights, u, n):
    """Indices (n,) int64 at the n evenly spaced positions (u + i) / n of the cumulative weights."""
    cumulative, last = _cumulative(weights)
    positions = (u + np.arange(n)) * (cumulative[last] / n)
    out = np.empty(n, dtype=np.int64)
    _select_sorted(cumulative, last, positions, out, 0)
    return out


def systematic_numpy(weights, u, n):
    """NumPy twin of :func:`systematic`."""
    cumulative, last = _cumulative_numpy(weights)
    return _select_numpy(cumulative, last, (u + np.arange(n)) * (cumulative[last] / n))


@njit(cache=True)
def residual(weights, uniforms):
    """Indices (n,) int64: ⌊n w_j / Σw⌋ copies of each j in order, then multinomial draws over the residuals.

    The first n − k of ``uniforms`` (n,) serve the k-th to n-th draws.
    """
    cumulative, last = _cumulative(weights)
    n = uniforms.shape[0]
    scale = n / cumulative[last]
    peak = 0.0
    for i in range(weights.shape[0]):
        if weights[i] > peak:
            peak = weights[i]
    out = np.empty(n, dtype=np.int64)
    rest = np.empty(weights.shape[0])
    k = 0
    for j in range(weights.shape[0]):
        expected = weights[j] / peak * scale
        copies = np.floor(expected)
        rest[j] = expected - copies
        c = 0
        while c < copies and k < n:  # k < n guards a floor sum exceeding n by round-off
            out[k] = j
            k += 1
            c += 1
    if k < n:
        rest_cumulative, rest_last = _cumulative(rest) if np.any(rest > 0.0) else (cumulative, last)
        draws = uniforms[:n - k] * rest_cumulative[rest_last]
        _select(rest_cumulative, rest_last, draws, out, k)
    return out


def residual_numpy(weights, uniforms):
    """NumPy twin of :func:`residual`."""
    cumulative, last = _cumulative_numpy(weights)
    n = len(uniforms)
    expected = weights / weights.max() * (n / cumulative[last])
    copies = np.floor(expected)
    out = np.repeat(np.arange(len(weights)), copies.astype(np.int64))[:n]
    k = len(out)
    if k == n:
        return out.astype(np.int64)
    rest = expected - copies
    rest_cumulative, rest_last = _cumulative_numpy(rest) if np.any(rest > 0.0) else (cumulative, last)
    drawn = _select_numpy(rest_cumulative, rest_last, uniforms[:n - k] * rest_cumulative[rest_last])
    return np.concatenate([out, drawn]).astype(np.int64)
