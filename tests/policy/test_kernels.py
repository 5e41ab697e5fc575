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


def gmr_problem(rng, k=40, di=4, do=3):
    mean_in = rng.normal(size=(k, di))
    prec_chol = np.triu(rng.normal(scale=0.3, size=(k, di, di)), 1) + np.eye(di) * rng.uniform(0.5, 3.0, size=(k, 1, di))
    log_const = rng.normal(size=k)
    mean_out = rng.normal(size=(k, do))
    mean_out[3] = 0.0  # a zero conditional mean counts as perpendicular (when its gain is zero too)
    gain = rng.normal(scale=0.5, size=(k, do, di))
    gain[3] = 0.0
    return mean_in, prec_chol, log_const, mean_out, gain


@pytest.mark.parametrize("seed", range(5))
def test_gmr_direction_matches_numpy(seed):
    rng = np.random.default_rng(seed)
    parameters = gmr_problem(rng)
    k, do = parameters[3].shape
    b = rng.normal(size=4)
    statuses = set()
    for current, threshold in ((rng.normal(size=3), 0.0), (np.zeros(3), 0.0), (parameters[3][0], 0.0),
                               (rng.normal(size=3), 0.99)):
        current = current / max(np.linalg.norm(current), 1.0)
        fast = [np.empty(k), np.empty((k, do)), np.empty(k), np.empty(do)]
        slow = [np.empty(k), np.empty((k, do)), np.empty(k), np.empty(do)]
        status = _kernels.gmr_direction(b, current, threshold, *parameters, *fast)
        assert status == _kernels.gmr_direction_numpy(b, current, threshold, *parameters, *slow)
        statuses.add(status)
        for a, c in zip(fast[:2], slow[:2]):
            np.testing.assert_allclose(a, c, rtol=1e-10, atol=1e-12)
        assert fast[0].sum() == pytest.approx(1.0, abs=1e-12)
        np.testing.assert_array_equal(fast[1][3], 0.0)
        if status == _kernels.DIRECTION_NEW_MODE:
            continue
        for a, c in zip(fast[2:], slow[2:]):
            np.testing.assert_allclose(a, c, rtol=1e-10, atol=1e-12)
        assert fast[2][3] == pytest.approx(fast[0][3] * np.exp(-np.pi / 2), rel=1e-12)
        assert np.linalg.norm(fast[3]) == pytest.approx(1.0, abs=1e-15)
    assert statuses == {_kernels.DIRECTION_DONE, _kernels.DIRECTION_NEW_MODE}


def test_favoured_sum_matches_numpy_and_handles_no_support():
    rng = np.random.default_rng(9)
    weights = rng.dirichlet(np.ones(6))
    means = rng.normal(size=(6, 3))
    current = np.array([0.0, 0.6, 0.8])
    outs = [(np.empty(6), np.empty(3)) for _ in range(2)]
    total = _kernels.favoured_sum(weights, means, current, *outs[0])
    assert total == pytest.approx(_kernels.favoured_sum_numpy(weights, means, current, *outs[1]), rel=1e-12)
    for a, c in zip(*outs):
        np.testing.assert_allclose(a, c, rtol=1e-10, atol=1e-14)
    alpha, out = np.empty(6), np.ones(3)
    assert _kernels.favoured_sum(np.zeros(6), means, current, alpha, out) == 0.0
    np.testing.assert_array_equal(out, 0.0)
    for threshold in (-np.inf, 0.5):
        alpha, out = np.empty(6), np.empty(3)
        status = _kernels.favoured_direction(np.zeros(6), means, current, threshold, alpha, out)
        assert status == _kernels.favoured_direction_numpy(np.zeros(6), means, current, threshold, alpha, out)
        assert status == (_kernels.DIRECTION_NO_SUPPORT if threshold < 0 else _kernels.DIRECTION_NEW_MODE)
    opposite = np.array([[0.0, 1.0, 0.0], [0.0, -1.0, 0.0]])
    status = _kernels.favoured_direction(np.array([0.5, 0.5]), opposite, np.array([1.0, 0.0, 0.0]), 0.0,
                                         np.empty(2), np.empty(3))
    assert status == _kernels.DIRECTION_CANCELLED
