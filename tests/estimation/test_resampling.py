"""Resampling kernels: twins agree, filterpy agrees on well-formed input, nothing breaks on any weights."""
import numpy as np
import pytest
from filterpy.monte_carlo import resampling as fp
from hypothesis import given, settings, strategies as st
from hypothesis.extra.numpy import arrays

from pbdpomdp.estimation import _resample_kernels as RK
from pbdpomdp.estimation.particle import resample

KERNELS = {"multinomial": RK.multinomial, "stratified": RK.stratified, "residual": RK.residual}
TWINS = {"multinomial": RK.multinomial_numpy, "stratified": RK.stratified_numpy, "residual": RK.residual_numpy}


def run(scheme, weights, uniforms, twin=False):
    """Indices of ``scheme`` from the kernel (or its twin), with ``uniforms`` (n,) (systematic: uniforms[0])."""
    weights = np.ascontiguousarray(weights, dtype=float)
    if scheme == "systematic":
        fn = RK.systematic_numpy if twin else RK.systematic
        return fn(weights, float(uniforms[0]), len(uniforms))
    return (TWINS if twin else KERNELS)[scheme](weights, np.ascontiguousarray(uniforms, dtype=float))


@pytest.fixture
def global_rng():
    """filterpy draws from numpy's global RandomState: seed it, and restore it afterwards."""
    state = np.random.get_state()
    yield
    np.random.set_state(state)


# -- filterpy on well-formed input: the same uniforms give the same indices ------------------------
@pytest.mark.parametrize("n", [1, 7, 100, 5000])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_multinomial_stratified_systematic_match_filterpy(global_rng, n, seed):
    weights = np.random.default_rng(seed + 100).random(n) ** 3
    weights /= weights.sum()
    # filterpy: multinomial and stratified call random(N), systematic calls random() once; reseeding the
    # global RandomState replays exactly those uniforms for our kernels.
    for scheme, reference, count in [("multinomial", fp.multinomial_resample, n),
                                     ("stratified", fp.stratified_resample, n),
                                     ("systematic", fp.systematic_resample, 1)]:
        np.random.seed(seed)
        expected = reference(weights)
        np.random.seed(seed)
        uniforms = np.atleast_1d(np.random.random(count) if count > 1 else np.random.random())
        if scheme == "systematic":
            ours, twin = RK.systematic(weights, float(uniforms[0]), n), RK.systematic_numpy(weights, float(uniforms[0]), n)
        else:
            ours, twin = run(scheme, weights, uniforms), run(scheme, weights, uniforms, twin=True)
        np.testing.assert_array_equal(ours, expected, err_msg=scheme)
        np.testing.assert_array_equal(twin, expected, err_msg=scheme)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_residual_matches_filterpy_copies_and_the_corrected_residual_draw(global_rng, seed):
    """filterpy's residual_resample normalises ``weights - num_copies`` instead of ``N*weights - num_copies``
    (rlabbe/filterpy#290), so only its deterministic copies can be compared; the residual draw is compared
    with filterpy's own algorithm with that line corrected, on the same uniforms."""
    n = 400
    weights = np.random.default_rng(seed).random(n) ** 4
    weights /= weights.sum()
    copies = np.floor(n * weights).astype(int)
    k = int(copies.sum())
    np.random.seed(seed)
    filterpy_indices = fp.residual_resample(weights)
    np.random.seed(seed)
    uniforms = np.random.random(n)  # random(N - k) replays the first N - k of these
    ours = RK.residual(weights, uniforms)
    np.testing.assert_array_equal(ours[:k], filterpy_indices[:k])
    np.testing.assert_array_equal(ours[:k], np.repeat(np.arange(n), copies))
    rest = n * weights - copies
    cumulative = np.cumsum(rest / rest.sum())
    cumulative[-1] = 1.0
    np.testing.assert_array_equal(ours[k:], np.searchsorted(cumulative, uniforms[:n - k]))
    np.testing.assert_array_equal(RK.residual_numpy(weights, uniforms), ours)


def test_filterpy_systematic_raises_where_ours_does_not(monkeypatch):
    """Weights summing to 1 - 1e-9 and a uniform near 1: filterpy indexes past its cumulative sum."""
    n = 10**6
    weights = np.full(n, (1.0 - 1e-9) / n)
    monkeypatch.setattr(fp, "random", lambda *size: 1.0 - 1e-6 if not size else np.full(size, 1.0 - 1e-6))
    with pytest.raises(IndexError):
        fp.systematic_resample(weights)
    for scheme in RK.SCHEMES:
        indices = run(scheme, weights, np.full(n, 1.0 - 1e-6))
        assert indices.shape == (n,) and indices.min() >= 0 and indices.max() < n


@pytest.mark.parametrize("scheme", RK.SCHEMES)
def test_a_million_float32_weights(scheme):
    rng = np.random.default_rng(7)
    weights = rng.random(10**6, dtype=np.float32)
    weights[rng.random(10**6) < 0.3] = 0.0
    weights /= weights.sum(dtype=np.float32)  # sums to 1 only to float32 precision
    indices = resample(weights, rng, scheme)
    assert indices.dtype == np.int64 and indices.shape == (10**6,)
    assert indices.min() >= 0 and indices.max() < 10**6 and np.all(weights[indices] > 0)
    counts = np.bincount(indices, minlength=10**6)
    # Every scheme is unbiased; over 300k zero-weight cells none is drawn, and the counts follow N w.
    expected = weights.astype(float) / weights.astype(float).sum() * 10**6
    assert abs(counts[expected > 1.5].sum() - expected[expected > 1.5].sum()) < 0.01 * 10**6


# -- kernel and twin agree; no exception and valid indices for any weights -------------------------
weight_values = st.one_of(st.just(0.0), st.just(5e-324), st.floats(1e-300, 1e-290),
                          st.floats(0.0, 1.0), st.floats(1.0, 1e300), st.floats(0.0, 1.0, width=32))


@st.composite
def weight_vectors(draw):
    n = draw(st.integers(1, 300))
    weights = draw(arrays(np.float64, n, elements=weight_values))
    if not np.any(weights > 0):
        weights[draw(st.integers(0, n - 1))] = draw(st.floats(5e-324, 1e300))
    return weights


uniform_values = st.one_of(st.floats(0.0, 1.0, exclude_max=True), st.just(1.0 - 2.0**-53), st.just(0.0))


@settings(max_examples=150, deadline=None)
@given(weights=weight_vectors(), scheme=st.sampled_from(RK.SCHEMES), data=st.data())
def test_valid_indices_for_any_weights(weights, scheme, data):
    n_out = data.draw(st.integers(1, 300))
    uniforms = data.draw(arrays(np.float64, n_out, elements=uniform_values))
    ours = run(scheme, weights, uniforms)
    assert ours.dtype == np.int64 and ours.shape == (n_out,)
    assert ours.min() >= 0 and ours.max() < len(weights)
    assert np.all(weights[ours] > 0), "a zero weight was drawn"
    np.testing.assert_array_equal(run(scheme, weights, uniforms, twin=True), ours)


@settings(max_examples=25, deadline=None)
@given(n=st.integers(1, 200_000), seed=st.integers(0, 2**32 - 1), scheme=st.sampled_from(RK.SCHEMES))
def test_valid_indices_for_long_sparse_vectors(n, seed, scheme):
    rng = np.random.default_rng(seed)
    weights = np.where(rng.random(n) < 0.01, rng.random(n), 0.0)
    weights[rng.integers(n)] = 1e-300  # at least one positive, possibly tiny
    indices = resample(weights, rng, scheme)
    assert indices.shape == (n,) and np.all(weights[indices] > 0)


# -- statistics ------------------------------------------------------------------------------------
@pytest.mark.parametrize("scheme", RK.SCHEMES)
def test_schemes_are_unbiased(scheme):
    rng = np.random.default_rng(3)
    weights = rng.random(20) ** 2
    expected = weights / weights.sum() * 20
    counts = np.zeros(20)
    repeats = 2000
    for _ in range(repeats):
        counts += np.bincount(resample(weights, rng, scheme), minlength=20)
    np.testing.assert_allclose(counts / repeats, expected, atol=0.12)


def test_systematic_and_residual_counts_stay_near_n_w():
    rng = np.random.default_rng(4)
    weights = rng.random(50) ** 3
    expected = weights / weights.sum() * 50
    for _ in range(50):
        counts = np.bincount(resample(weights, rng, "systematic"), minlength=50)
        assert np.all(counts >= np.floor(expected) - 1e-9) and np.all(counts <= np.ceil(expected) + 1e-9)
        assert np.all(np.bincount(resample(weights, rng, "residual"), minlength=50) >= np.floor(expected))


def test_resample_refuses_bad_weights_and_arguments():
    rng = np.random.default_rng(0)
    for bad in ([], [0.0, 0.0], [1.0, -0.1], [1.0, np.nan], [np.inf, 1.0], [[1.0, 2.0]]):
        with pytest.raises(ValueError, match="weights"):
            resample(np.array(bad), rng)
    with pytest.raises(ValueError, match="scheme"):
        resample(np.ones(3), rng, "bootstrap")
    with pytest.raises(ValueError, match="rng"):
        resample(np.ones(3), np.random.RandomState(0))
    with pytest.raises(ValueError, match="n must"):
        resample(np.ones(3), rng, n=0)
