"""Numba kernels of the Gaussian mixture's EM, each with a NumPy twin that a test compares with it.

One EM iteration (Eq. 4.8.7-4.8.10) is fused into a single pass over the data: for every point
``x_n`` (weight ``w_n``) and component ``k`` the kernel forms the shifted vector
``d_nk = x_n - c_k`` with ``c_k`` the component's current mean, the Mahalanobis term
``q_nk = || d_nk^T P_k ||^2`` with ``P_k`` the upper-triangular Cholesky factor of the precision
(``Sigma_k^-1 = P_k P_k^T``), the log joint ``l_nk = log_const_k - q_nk / 2`` and, in log space,
the responsibility ``r_nk = exp(l_nk - logsumexp_k l_nk)`` (Eq. 4.8.8). It accumulates

    ll  = sum_n w_n logsumexp_k l_nk                           (weighted log-likelihood)
    nk  = sum_n w_n r_nk                                        (Eq. 4.8.10 numerator)
    s1  = sum_n w_n r_nk d_nk                                   (Eq. 4.8.7, shifted by c_k)
    s2  = sum_n w_n r_nk d_nk d_nk^T   (upper triangle only)    (Eq. 4.8.9, shifted by c_k)

Shifting by the current mean keeps the second moment free of the cancellation that
``E[x x^T] - mu mu^T`` suffers from; the caller forms ``mu = c + s1/nk`` and
``Sigma = s2/nk - (s1/nk)(s1/nk)^T``.

The data are split into a number of row blocks that depends on ``N`` only (never on the thread
count), and the blocks' partial sums are added in block order, so results are reproducible on any
machine. Points with zero weight are skipped, so they contribute exactly nothing.

**Single-query GMR direction** (Eq. 4.5.1-4.5.3, the per-step path of the GMM policy). For one
belief ``b`` the kernel evaluates the input marginal's log joint ``l_k`` as above, the conditional
weights ``w_k = exp(l_k - max_j l_j) / sum_j exp(l_j - max_j l_j)`` and means ``mu_k = m_o,k + G_k (b - m_i,k)`` (``G_k =
Sigma_oi,k Sigma_ii,k^-1``), then the alignment weights ``alpha_k = w_k exp(-arccos(<c, mu_k /
||mu_k||>))`` for the followed direction ``c`` (a zero mean counts as perpendicular) and the
direction-favouring expectation ``sum_k (alpha_k / sum_j alpha_j) mu_k``, normalised (twice: the
policy's own normalisation and the Policy protocol's). A status code tells the caller when it must
draw a new mode (no current direction, or its support below the threshold) or fall back.

Kernels are pure functions over contiguous float64 arrays; no objects, no RNG.
"""
from __future__ import annotations

import math

import numba
import numpy as np

__all__ = [
    "block_count",
    "em_accumulate",
    "em_accumulate_numpy",
    "favoured_direction",
    "favoured_direction_numpy",
    "favoured_sum",
    "favoured_sum_numpy",
    "gmr_conditional",
    "gmr_conditional_numpy",
    "gmr_direction",
    "gmr_direction_numpy",
    "weighted_log_prob",
    "weighted_log_prob_numpy",
]

#: Rows per block at least; larger data get at most ``_MAX_BLOCKS`` blocks.
_MIN_BLOCK_ROWS = 2048
_MAX_BLOCKS = 256


def block_count(n_samples: int) -> int:
    """Number of row blocks for ``n_samples`` rows (a function of ``n_samples`` only)."""
    return max(1, min(_MAX_BLOCKS, -(-n_samples // _MIN_BLOCK_ROWS)))


@numba.njit(cache=True, nogil=True)
def _log_joint_row(x, means_t, prec_chol_t, log_const, diff, y, out):
    """Fill ``diff`` (d, K) with ``x - c_k`` and ``out`` (K,) with the log joint ``l_k``.

    The component index is the innermost (contiguous) one, so every loop over ``k`` vectorises.
    ``y`` (K,) is scratch space. Returns ``max_k l_k``.
    """
    n_features, n_components = means_t.shape
    for i in range(n_features):
        xi = x[i]
        for k in range(n_components):
            diff[i, k] = xi - means_t[i, k]
    for k in range(n_components):
        out[k] = 0.0
    for j in range(n_features):
        for k in range(n_components):
            y[k] = 0.0
        for i in range(j + 1):
            for k in range(n_components):
                y[k] += diff[i, k] * prec_chol_t[i, j, k]
        for k in range(n_components):
            out[k] += y[k] * y[k]
    top = -np.inf
    for k in range(n_components):
        out[k] = log_const[k] - 0.5 * out[k]
        if out[k] > top:
            top = out[k]
    return top


@numba.njit(cache=True, nogil=True)
def _em_accumulate_block(X, weights, means_t, prec_chol_t, log_const, start, stop, ll, nk, s1, s2):
    """Accumulate rows ``start:stop`` into ``ll`` (1,), ``nk`` (K,), ``s1`` (d, K), ``s2`` (d, d, K)."""
    n_features, n_components = means_t.shape
    diff = np.empty((n_features, n_components))
    y = np.empty(n_components)
    resp = np.empty(n_components)
    for n in range(start, stop):
        w = weights[n]
        if w == 0.0:
            continue
        top = _log_joint_row(X[n], means_t, prec_chol_t, log_const, diff, y, resp)
        total = 0.0
        for k in range(n_components):
            resp[k] = np.exp(resp[k] - top)
            total += resp[k]
        ll[0] += w * (top + np.log(total))
        scale = w / total
        for k in range(n_components):
            resp[k] *= scale
            nk[k] += resp[k]
        for i in range(n_features):
            for k in range(n_components):
                y[k] = resp[k] * diff[i, k]
                s1[i, k] += y[k]
            for j in range(i, n_features):
                for k in range(n_components):
                    s2[i, j, k] += y[k] * diff[j, k]


def _allocate(n_blocks, n_features, n_components):
    return (
        np.zeros((n_blocks, 1)),
        np.zeros((n_blocks, n_components)),
        np.zeros((n_blocks, n_features, n_components)),
        np.zeros((n_blocks, n_features, n_features, n_components)),
    )


@numba.njit(parallel=True, cache=True, nogil=True)
def _em_accumulate_parallel(X, weights, means_t, prec_chol_t, log_const, ll, nk, s1, s2):
    n_samples = X.shape[0]
    n_blocks = ll.shape[0]
    for b in numba.prange(n_blocks):
        _em_accumulate_block(
            X, weights, means_t, prec_chol_t, log_const,
            (b * n_samples) // n_blocks, ((b + 1) * n_samples) // n_blocks, ll[b], nk[b], s1[b], s2[b],
        )


@numba.njit(cache=True, nogil=True)
def _em_accumulate_serial(X, weights, means_t, prec_chol_t, log_const, ll, nk, s1, s2):
    n_samples = X.shape[0]
    n_blocks = ll.shape[0]
    for b in range(n_blocks):
        _em_accumulate_block(
            X, weights, means_t, prec_chol_t, log_const,
            (b * n_samples) // n_blocks, ((b + 1) * n_samples) // n_blocks, ll[b], nk[b], s1[b], s2[b],
        )


def _component_last(means: np.ndarray, prec_chol: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(K, d) and (K, d, d) parameters re-laid out as (d, K) and (d, d, K), C-contiguous."""
    return (
        np.ascontiguousarray(np.asarray(means, dtype=np.float64).T),
        np.ascontiguousarray(np.transpose(np.asarray(prec_chol, dtype=np.float64), (1, 2, 0))),
    )


def _symmetrise_upper(s2: np.ndarray) -> np.ndarray:
    """Copy the upper triangle of each (d, d) block of ``s2`` (K, d, d) into its lower triangle."""
    upper = np.triu(s2)
    return upper + np.swapaxes(np.triu(s2, 1), -1, -2)


def em_accumulate(
    X: np.ndarray,
    weights: np.ndarray,
    means: np.ndarray,
    prec_chol: np.ndarray,
    log_const: np.ndarray,
) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """One fused E-step + M-step accumulation (numba, parallel over row blocks).

    Parameters
    ----------
    X : (N, d) float64, C-contiguous
        Data.
    weights : (N,) float64
        Non-negative sample weights.
    means : (K, d) float64
        Current means ``c_k`` (the shift of the accumulated moments).
    prec_chol : (K, d, d) float64
        Upper-triangular precision Cholesky factors ``P_k``.
    log_const : (K,) float64
        ``log w_k + sum(log diag P_k) - d/2 log(2 pi)``.

    Returns
    -------
    ll : float
        ``sum_n w_n log p(x_n)``.
    nk : (K,) float64
    s1 : (K, d) float64
    s2 : (K, d, d) float64, symmetric
    """
    means_t, prec_chol_t = _component_last(means, prec_chol)
    n_blocks = block_count(X.shape[0])
    ll, nk, s1, s2 = _allocate(n_blocks, means_t.shape[0], means_t.shape[1])
    # One block: no thread pool (its wake-up costs more than small data take to process).
    driver = _em_accumulate_parallel if n_blocks > 1 else _em_accumulate_serial
    driver(
        np.ascontiguousarray(X, dtype=np.float64),
        np.ascontiguousarray(weights, dtype=np.float64),
        means_t,
        prec_chol_t,
        np.ascontiguousarray(log_const, dtype=np.float64),
        ll,
        nk,
        s1,
        s2,
    )
    # Blocks are summed in a fixed order: reproducible whatever the thread count.
    s2 = np.transpose(s2.sum(axis=0), (2, 0, 1))
    return float(ll.sum()), nk.sum(axis=0), s1.sum(axis=0).T.copy(), _symmetrise_upper(s2)


def _log_joint_numpy(X, means, prec_chol, log_const):
    diff = X[:, None, :] - means[None, :, :]  # (n, K, d)
    y = np.einsum("nki,kij->nkj", diff, prec_chol)
    return diff, log_const[None, :] - 0.5 * np.einsum("nkj,nkj->nk", y, y)


def _logsumexp_rows(values: np.ndarray) -> np.ndarray:
    top = values.max(axis=1)
    safe = np.where(np.isfinite(top), top, 0.0)
    with np.errstate(under="ignore"):
        out = safe + np.log(np.exp(values - safe[:, None]).sum(axis=1))
    return np.where(np.isfinite(top), out, top)


def em_accumulate_numpy(
    X: np.ndarray,
    weights: np.ndarray,
    means: np.ndarray,
    prec_chol: np.ndarray,
    log_const: np.ndarray,
) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """NumPy twin of :func:`em_accumulate` (same inputs, same outputs, vectorised by blocks)."""
    n_components, n_features = means.shape
    ll = 0.0
    nk = np.zeros(n_components)
    s1 = np.zeros((n_components, n_features))
    s2 = np.zeros((n_components, n_features, n_features))
    keep = weights != 0.0
    X, weights = X[keep], weights[keep]
    for start in range(0, X.shape[0], _MIN_BLOCK_ROWS):
        xb, wb = X[start : start + _MIN_BLOCK_ROWS], weights[start : start + _MIN_BLOCK_ROWS]
        diff, log_joint = _log_joint_numpy(xb, means, prec_chol, log_const)
        norm = _logsumexp_rows(log_joint)
        ll += float(wb @ norm)
        resp = wb[:, None] * np.exp(log_joint - norm[:, None])
        nk += resp.sum(axis=0)
        s1 += np.einsum("nk,nki->ki", resp, diff)
        s2 += np.einsum("nk,nki,nkj->kij", resp, diff, diff)
    return ll, nk, s1, s2


@numba.njit(parallel=True, cache=True, nogil=True)
def _weighted_log_prob_rows(X, means_t, prec_chol_t, log_const, out):  # used above 2048 rows only
    n_samples = X.shape[0]
    n_features, n_components = means_t.shape
    n_blocks = min(n_samples, 64)
    for b in numba.prange(n_blocks):
        diff = np.empty((n_features, n_components))
        y = np.empty(n_components)
        for n in range((b * n_samples) // n_blocks, ((b + 1) * n_samples) // n_blocks):
            _log_joint_row(X[n], means_t, prec_chol_t, log_const, diff, y, out[n])


def weighted_log_prob(
    X: np.ndarray, means: np.ndarray, prec_chol: np.ndarray, log_const: np.ndarray
) -> np.ndarray:
    """Log joint ``log w_k + log g(x_n; mu_k, Sigma_k)`` for every point and component, (N, K)."""
    out = np.empty((X.shape[0], means.shape[0]))
    if X.shape[0]:
        means_t, prec_chol_t = _component_last(means, prec_chol)
        _weighted_log_prob_rows(
            np.ascontiguousarray(X, dtype=np.float64),
            means_t,
            prec_chol_t,
            np.ascontiguousarray(log_const, dtype=np.float64),
            out,
        )
    return out


def weighted_log_prob_numpy(
    X: np.ndarray, means: np.ndarray, prec_chol: np.ndarray, log_const: np.ndarray
) -> np.ndarray:
    """NumPy twin of :func:`weighted_log_prob`."""
    return _log_joint_numpy(X, means, prec_chol, log_const)[1]


# ---------------------------------------------------------------- single-query GMR direction
#: Status codes of :func:`gmr_direction` and :func:`favoured_direction`.
DIRECTION_DONE, DIRECTION_NEW_MODE, DIRECTION_NO_SUPPORT, DIRECTION_CANCELLED = 0, 1, 2, 3


@numba.njit(cache=True, nogil=True)
def favoured_sum(weights, means, current, alpha, out):
    """Alignment weights and direction-favouring expectation (Eq. 4.5.2-4.5.3).

    Parameters
    ----------
    weights : (K,) float64
        Conditional weights w_k.
    means : (K, d) float64
        Conditional means mu_k.
    current : (d,) float64
        The followed (unit) direction c.
    alpha : (K,) float64, output
        ``w_k exp(-arccos(clip(<c, mu_k / ||mu_k||>, -1, 1)))`` (a zero mean counts as perpendicular).
    out : (d,) float64, output
        ``sum_k (alpha_k / sum_j alpha_j) mu_k`` (zeros when the sum is not positive).

    Returns
    -------
    float
        ``sum_k alpha_k``, the followed mode's support.
    """
    n_components, n_out = means.shape
    total = 0.0
    for k in range(n_components):
        norm = 0.0
        for o in range(n_out):
            norm += means[k, o] * means[k, o]
        norm = np.sqrt(norm)
        cosine = 0.0
        if norm > 1e-12:
            for o in range(n_out):
                cosine += (means[k, o] / norm) * current[o]
        cosine = min(max(cosine, -1.0), 1.0)
        alpha[k] = weights[k] * np.exp(-np.arccos(cosine))
        total += alpha[k]
    for o in range(n_out):
        out[o] = 0.0
    if total > 0.0:
        for k in range(n_components):
            share = alpha[k] / total
            for o in range(n_out):
                out[o] += share * means[k, o]
    return total


@numba.njit(cache=True, nogil=True)
def _normalise_twice(out):
    """``out / ||out||`` in place, then once more (as the policy's final normalisation); False if ~0."""
    norm = 0.0
    for o in range(out.size):
        norm += out[o] * out[o]
    norm = np.sqrt(norm)
    if not norm > 1e-12:
        return False
    for _ in range(2):
        for o in range(out.size):
            out[o] /= norm
        norm = 0.0
        for o in range(out.size):
            norm += out[o] * out[o]
        norm = np.sqrt(norm)
    return True


@numba.njit(cache=True, nogil=True)
def favoured_direction(weights, means, current, threshold, alpha, out):
    """:func:`favoured_sum`, then the unit direction in ``out`` if the support reaches ``threshold``.

    Returns a status: ``DIRECTION_DONE`` (``out`` is the unit direction), ``DIRECTION_NEW_MODE`` (the
    support is below ``threshold``), ``DIRECTION_NO_SUPPORT`` (the support is not positive) or
    ``DIRECTION_CANCELLED`` (the expectation is ~0).
    """
    total = favoured_sum(weights, means, current, alpha, out)
    if total < threshold:
        return 1
    if not total > 0.0:
        return 2
    return 0 if _normalise_twice(out) else 3


@numba.njit(cache=True, nogil=True)
def gmr_conditional(b, mean_in, prec_chol_in, log_const, mean_out, gain, weights, means):
    """GMR conditional pi(x_o | x_i = b) at one input point (Eq. 4.5.1), into ``weights`` and ``means``.

    Parameters
    ----------
    b : (di,) float64
        The input point (the belief).
    mean_in : (K, di) float64
        Input means m_i,k.
    prec_chol_in : (K, di, di) float64
        Upper-triangular Cholesky factors of the input marginals' precisions.
    log_const : (K,) float64
        ``log w_k + sum(log diag P_k) - di/2 log(2 pi)`` of the input marginals.
    mean_out : (K, do) float64
        Output means m_o,k.
    gain : (K, do, di) float64
        ``Sigma_oi,k Sigma_ii,k^-1``.
    weights : (K,) float64, output
        Conditional weights w_k(b) (summing to 1).
    means : (K, do) float64, output
        Conditional means mu_k(b).
    """
    n_components, n_in = mean_in.shape
    n_out = mean_out.shape[1]
    diff = np.empty(n_in)
    top = -np.inf
    for k in range(n_components):
        for i in range(n_in):
            diff[i] = b[i] - mean_in[k, i]
        q = 0.0
        for j in range(n_in):
            y = 0.0
            for i in range(j + 1):
                y += diff[i] * prec_chol_in[k, i, j]
            q += y * y
        log_joint = log_const[k] - 0.5 * q
        weights[k] = log_joint
        if log_joint > top:
            top = log_joint
        for o in range(n_out):
            shift = 0.0
            for i in range(n_in):
                shift += gain[k, o, i] * diff[i]
            means[k, o] = mean_out[k, o] + shift
    total = 0.0
    for k in range(n_components):
        weights[k] = np.exp(weights[k] - top)
        total += weights[k]
    for k in range(n_components):
        weights[k] /= total


@numba.njit(cache=True, nogil=True)
def gmr_direction(b, current, threshold, mean_in, prec_chol_in, log_const, mean_out, gain, weights, means,
                  alpha, out):
    """The GMM policy's direction at one belief: :func:`gmr_conditional`, then :func:`favoured_direction`
    for ``current / ||current||``; ``DIRECTION_NEW_MODE`` also when ``current`` is zero (no mode yet).
    """
    gmr_conditional(b, mean_in, prec_chol_in, log_const, mean_out, gain, weights, means)
    norm = 0.0
    for o in range(current.size):
        norm += current[o] * current[o]
    if norm == 0.0:
        return 1
    norm = np.sqrt(norm)
    unit = np.empty(current.size)
    for o in range(current.size):
        unit[o] = current[o] / norm
    return favoured_direction(weights, means, unit, threshold, alpha, out)


def favoured_sum_numpy(weights, means, current, alpha, out) -> float:
    """NumPy twin of :func:`favoured_sum` (same arguments, same outputs)."""
    norms = np.linalg.norm(means, axis=1, keepdims=True)
    units = np.divide(means, norms, out=np.zeros_like(means), where=norms > 1e-12)
    alpha[:] = weights * np.exp(-np.arccos(np.clip(units @ current, -1.0, 1.0)))
    total = float(alpha.sum())
    out[:] = (alpha / total) @ means if total > 0.0 else 0.0
    return total


def favoured_direction_numpy(weights, means, current, threshold, alpha, out) -> int:
    """NumPy twin of :func:`favoured_direction`."""
    total = favoured_sum_numpy(weights, means, current, alpha, out)
    if total < threshold:
        return DIRECTION_NEW_MODE
    if not total > 0.0:
        return DIRECTION_NO_SUPPORT
    if not np.linalg.norm(out) > 1e-12:
        return DIRECTION_CANCELLED
    out /= np.linalg.norm(out)
    out /= np.linalg.norm(out)
    return DIRECTION_DONE


def gmr_conditional_numpy(b, mean_in, prec_chol_in, log_const, mean_out, gain, weights, means) -> None:
    """NumPy twin of :func:`gmr_conditional`."""
    diff, log_joint = _log_joint_numpy(b[None, :], mean_in, prec_chol_in, log_const)
    log_joint = log_joint[0]
    weights[:] = np.exp(log_joint - _logsumexp_rows(log_joint[None, :])[0])
    means[:] = mean_out + np.einsum("koi,ki->ko", gain, diff[0])


def gmr_direction_numpy(b, current, threshold, mean_in, prec_chol_in, log_const, mean_out, gain, weights, means,
                        alpha, out) -> int:
    """NumPy twin of :func:`gmr_direction`."""
    gmr_conditional_numpy(b, mean_in, prec_chol_in, log_const, mean_out, gain, weights, means)
    norm = np.linalg.norm(current)
    if norm == 0.0:
        return DIRECTION_NEW_MODE
    return favoured_direction_numpy(weights, means, current / norm, threshold, alpha, out)


@numba.njit(cache=True, nogil=True)
def _unit_into(vector, fallback, out):
    """``out = vector / ||vector||``, or ``fallback`` when the norm is ~0 (as :func:`pbdpomdp.policy.base.unit`)."""
    norm = 0.0
    for o in range(vector.size):
        norm += vector[o] * vector[o]
    norm = np.sqrt(norm)
    for o in range(vector.size):
        out[o] = vector[o] / norm if norm > 1e-12 else fallback[o]


@numba.njit(cache=True, nogil=True)
def gmm_step(b, current, threshold, mean_in, prec_chol_in, log_const, mean_out, gain, weights, means, alpha,
             normal, switches, out):
    """The GMM policy's whole direction (Eq. 4.5.1-4.5.3) into ``out``: :func:`gmr_direction`, and when the
    followed mode vanished (or there is none yet) a new mode k drawn from the conditional weights with
    the uniform Φ(``normal[0]``) (a standard normal of the policy's generator), ``switches[0]`` counted,
    then Eq. 4.5.3 around it; the fallbacks of a support that is not positive (the followed direction)
    or an expectation that cancels out (the most aligned mode). Returns False when a new mode is needed
    but ``normal`` is not finite (the policy has no generator)."""
    status = gmr_direction(b, current, threshold, mean_in, prec_chol_in, log_const, mean_out, gain, weights,
                           means, alpha, out)
    if status == DIRECTION_DONE:
        return True
    n_components, n_out = means.shape
    norm = 0.0
    for o in range(n_out):
        norm += current[o] * current[o]
    norm = np.sqrt(norm)
    followed = np.empty(n_out)
    for o in range(n_out):
        followed[o] = current[o] / norm if norm != 0.0 else (-1.0 if o == 0 else 0.0)
    if status == DIRECTION_NEW_MODE:
        if not math.isfinite(normal[0]):
            return False  # no generator to draw the new mode with
        total = 0.0
        for k in range(n_components):
            total += weights[k]
        u = 0.5 * math.erfc(-normal[0] / math.sqrt(2.0))  # Φ(z): a uniform from the standard normal
        target = u * total
        acc = 0.0
        chosen = n_components - 1
        for k in range(n_components):
            acc += weights[k]
            if acc > target:
                chosen = k
                break
        _unit_into(means[chosen], followed.copy(), followed)
        switches[0] += 1
        status = favoured_direction(weights, means, followed, -np.inf, alpha, out)
        if status == DIRECTION_DONE:
            return True
    if status == DIRECTION_NO_SUPPORT:
        fallback = followed.copy()
    else:  # the expectation cancelled out: the most aligned mode
        best = 0
        for k in range(n_components):
            if alpha[k] > alpha[best]:
                best = k
        fallback = np.empty(n_out)
        _unit_into(means[best], followed, fallback)
    norm = 0.0
    for o in range(n_out):
        norm += fallback[o] * fallback[o]
    norm = np.sqrt(norm)
    for o in range(n_out):
        out[o] = fallback[o] / norm
    return True


def gmm_step_numpy(b, current, threshold, mean_in, prec_chol_in, log_const, mean_out, gain, weights, means, alpha,
                   normal, switches, out):
    """NumPy twin of :func:`gmm_step`."""
    from scipy.special import ndtr

    status = gmr_direction_numpy(b, current, threshold, mean_in, prec_chol_in, log_const, mean_out, gain, weights,
                                 means, alpha, out)
    if status == DIRECTION_DONE:
        return True
    norm = float(np.linalg.norm(current))
    followed = current / norm if norm != 0.0 else np.array([-1.0, 0.0, 0.0])

    def unit_or(v, fallback):
        n = float(np.linalg.norm(v))
        return v / n if n > 1e-12 else np.array(fallback, dtype=float)

    if status == DIRECTION_NEW_MODE:
        if not np.isfinite(normal[0]):
            return False
        cdf = np.cumsum(weights)
        chosen = min(int(np.searchsorted(cdf, float(ndtr(normal[0])) * cdf[-1], side="right")), len(weights) - 1)
        followed = unit_or(means[chosen], followed)
        switches[0] += 1
        status = favoured_direction_numpy(weights, means, followed, -np.inf, alpha, out)
        if status == DIRECTION_DONE:
            return True
    fallback = followed if status == DIRECTION_NO_SUPPORT else unit_or(means[int(np.argmax(alpha))], followed)
    out[:] = fallback / np.linalg.norm(fallback)
    return True
