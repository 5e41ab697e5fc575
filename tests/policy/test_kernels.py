"""The numba kernels of the EM agree with their NumPy twins."""
import numpy as np
import pytest

from pbdpomdp.policy import _kernels


def random_problem(rng, n=3000, d=4, k=5):
    X = rng.normal(size=(n, d)) * rng.uniform(0.5, 2.0, size=d)
    means = rng.normal(size=(k, d))
    prec_chol = np.triu(rng.normal(scale=0.3, size=(k, d, d)), 1) + np.eye(d) * rng.uniform(0.5, 1.5, size=(k, 1, d))
    log_const = rng.normal(size=k)
    return X, means, prec_chol, log_const


@pytest.mark.parametrize("n", [1, 7, 3000])
def test_em_accumulate_matches_numpy(n):
    rng = np.random.default_rng(n)
    X, means, prec_chol, log_const = random_problem(rng, n=n)
    weights = rng.uniform(0.0, 3.0, size=n)
    weights[::3] = 0.0
    fast = _kernels.em_accumulate(X, weights, means, prec_chol, log_const)
    slow = _kernels.em_accumulate_numpy(X, weights, means, prec_chol, log_const)
    assert fast[0] == pytest.approx(slow[0], rel=1e-12, abs=1e-12)
    for a, b in zip(fast[1:], slow[1:]):
        np.testing.assert_allclose(a, b, rtol=1e-11, atol=1e-12)
    np.testing.assert_array_equal(fast[3], np.swapaxes(fast[3], 1, 2))


def test_weighted_log_prob_matches_numpy():
    rng = np.random.default_rng(3)
    X, means, prec_chol, log_const = random_problem(rng, n=500, d=3, k=6)
    np.testing.assert_allclose(
        _kernels.weighted_log_prob(X, means, prec_chol, log_const),
        _kernels.weighted_log_prob_numpy(X, means, prec_chol, log_const),
        rtol=1e-12,
        atol=1e-10,
    )


def test_zero_weight_rows_contribute_nothing():
    rng = np.random.default_rng(4)
    X, means, prec_chol, log_const = random_problem(rng, n=400)
    weights = np.ones(400)
    weights[100:] = 0.0
    full = _kernels.em_accumulate(X, weights, means, prec_chol, log_const)
    head = _kernels.em_accumulate(X[:100], weights[:100], means, prec_chol, log_const)
    assert full[0] == head[0]
    for a, b in zip(full[1:], head[1:]):
        np.testing.assert_array_equal(a, b)


def test_block_count_depends_on_rows_only():
    assert _kernels.block_count(1) == 1
    assert _kernels.block_count(2048) == 1
    assert _kernels.block_count(2049) == 2
    assert _kernels.block_count(10**9) == 256
