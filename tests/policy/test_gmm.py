"""GaussianMixture: weighted EM against scikit-learn and closed forms, GMR, BIC, persistence, bad input."""
import json
import logging
import warnings

import numpy as np
import pytest
from scipy.stats import multivariate_normal
from sklearn.exceptions import ConvergenceWarning
from sklearn.mixture import GaussianMixture as SkGaussianMixture

from pbdpomdp.policy.gmm import (
    FORMAT_VERSION,
    GaussianMixture,
    select_n_components,
)


@pytest.fixture(autouse=True)
def quiet():
    logging.getLogger("pbdpomdp").setLevel(logging.ERROR)
    yield
    logging.getLogger("pbdpomdp").setLevel(logging.NOTSET)


def blobs(rng, sizes=(200, 300, 100), d=3):
    centres = np.array([[3.0, 0, 0, 0], [0, 0, 0, 0], [0, 4.0, 1.0, 0]])[:, :d]
    scales = [1.0, 0.5, 0.8]
    return np.concatenate([rng.normal(size=(n, d)) * s + c for n, s, c in zip(sizes, scales, centres)])


def start(rng, X, k):
    means = X[rng.choice(len(X), k, replace=False)]
    return dict(means_init=means, weights_init=np.full(k, 1.0 / k), precisions_init=np.tile(np.eye(X.shape[1]), (k, 1, 1)))


def assert_same_fit(a, b, tol=1e-9):
    np.testing.assert_allclose(a.means_, b.means_, atol=tol, rtol=0)
    np.testing.assert_allclose(a.covariances_, b.covariances_, atol=tol, rtol=0)
    np.testing.assert_allclose(a.weights_, b.weights_, atol=tol, rtol=0)


# ---------------------------------------------------------------- agreement with scikit-learn
@pytest.mark.parametrize("n_iter", [1, 4, 25])
def test_unit_weights_reproduce_sklearn(n_iter):
    rng = np.random.default_rng(0)
    X = blobs(rng)
    init = start(rng, X, 4)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        sk = SkGaussianMixture(
            4, init_params="random_from_data", max_iter=n_iter, tol=1e-300, random_state=0, **init
        ).fit(X)
    ours = GaussianMixture(4, max_iter=n_iter, tol=1e-300, **init).fit(X)
    np.testing.assert_allclose(ours.means_, sk.means_, atol=1e-6)
    np.testing.assert_allclose(ours.covariances_, sk.covariances_, atol=1e-6)
    np.testing.assert_allclose(ours.weights_, sk.weights_, atol=1e-6)
    assert ours.lower_bound_ == pytest.approx(sk.lower_bound_, abs=1e-9)
    assert ours.n_iter_ == sk.n_iter_ == n_iter
    assert ours.score(X) == pytest.approx(sk.score(X), abs=1e-9)
    np.testing.assert_allclose(ours.score_samples(X), sk.score_samples(X), atol=1e-8)
    np.testing.assert_allclose(ours.predict_proba(X), sk.predict_proba(X), atol=1e-8)
    assert ours.bic(X) == pytest.approx(sk.bic(X), rel=1e-10)
    assert ours.aic(X) == pytest.approx(sk.aic(X), rel=1e-10)


def test_converges_like_sklearn_with_default_tol():
    rng = np.random.default_rng(1)
    X = blobs(rng)
    init = start(rng, X, 3)
    sk = SkGaussianMixture(3, init_params="random_from_data", random_state=0, **init).fit(X)
    ours = GaussianMixture(3, **init).fit(X)
    assert ours.converged_ and sk.converged_
    assert ours.n_iter_ == sk.n_iter_
    np.testing.assert_allclose(ours.means_, sk.means_, atol=1e-6)


# ---------------------------------------------------------------- weights
def test_weighted_m_step_is_eq_4_8_7_to_4_8_10():
    rng = np.random.default_rng(2)
    X = blobs(rng)
    q = rng.uniform(0.0, 1.0, size=len(X))
    init = start(rng, X, 3)
    model = GaussianMixture(3, max_iter=1, tol=0.0, reg_covar=1e-4, **init).fit(X, q)
    # explicit Q-EM update from the initial parameters
    cov0 = np.linalg.inv(init["precisions_init"])
    joint = np.stack(
        [w * multivariate_normal(m, c).pdf(X) for w, m, c in zip(init["weights_init"], init["means_init"], cov0)],
        axis=1,
    )
    alpha = joint / joint.sum(axis=1, keepdims=True)  # Eq. 4.8.8
    qa = q[:, None] * alpha
    nk = qa.sum(axis=0)
    mu = qa.T @ X / nk[:, None]  # Eq. 4.8.7
    sigma = np.stack([(qa[:, k] * (X - mu[k]).T) @ (X - mu[k]) / nk[k] for k in range(3)])  # Eq. 4.8.9
    sigma += 1e-4 * np.eye(3)
    np.testing.assert_allclose(model.means_, mu, atol=1e-10)
    np.testing.assert_allclose(model.covariances_, sigma, atol=1e-10)
    np.testing.assert_allclose(model.weights_, nk / q.sum(), atol=1e-12)  # Eq. 4.8.10
    assert model.lower_bound_ == pytest.approx(q @ np.log(joint.sum(axis=1)) / q.sum(), rel=1e-10)


def test_integer_weights_equal_duplicated_samples():
    rng = np.random.default_rng(3)
    X = blobs(rng)
    counts = rng.integers(1, 4, size=len(X))
    init = start(rng, X, 3)
    weighted = GaussianMixture(3, max_iter=30, tol=1e-10, **init).fit(X, counts)
    duplicated = GaussianMixture(3, max_iter=30, tol=1e-10, **init).fit(np.repeat(X, counts, axis=0))
    assert_same_fit(weighted, duplicated)
    assert weighted.n_iter_ == duplicated.n_iter_
    assert weighted.lower_bound_ == pytest.approx(duplicated.lower_bound_, abs=1e-10)


def test_zero_weights_equal_removed_samples_including_kmeans_init():
    rng = np.random.default_rng(4)
    X = blobs(rng)
    w = np.ones(len(X))
    w[rng.choice(len(X), 150, replace=False)] = 0.0
    weighted = GaussianMixture(3, tol=1e-8).fit(X, w, rng=np.random.default_rng(9))
    removed = GaussianMixture(3, tol=1e-8).fit(X[w > 0], rng=np.random.default_rng(9))
    assert_same_fit(weighted, removed, tol=1e-12)
    assert weighted.bic(X, w) == pytest.approx(removed.bic(X[w > 0]), rel=1e-12)


def test_fit_is_invariant_to_weight_scale():
    rng = np.random.default_rng(5)
    X = blobs(rng)
    q = rng.uniform(0.1, 1.0, size=len(X))
    a = GaussianMixture(3).fit(X, q, rng=1)
    b = GaussianMixture(3).fit(X, 1e-7 * q, rng=1)
    assert_same_fit(a, b)
    assert a.bic(X, q) == pytest.approx(b.bic(X, 1e-7 * q), rel=1e-12)


def test_weights_pull_the_fit_toward_heavy_points():
    rng = np.random.default_rng(6)
    X = np.concatenate([rng.normal(-3, 1, size=(500, 1)), rng.normal(3, 1, size=(500, 1))])
    q = np.r_[np.full(500, 0.1), np.ones(500)]
    model = GaussianMixture(1).fit(X, q, rng=0)
    assert model.means_[0, 0] == pytest.approx((-3 * 0.1 + 3) / 1.1, abs=0.2)


def test_weighted_log_likelihood_never_decreases():
    rng = np.random.default_rng(7)
    X = blobs(rng)
    q = rng.uniform(0, 1, size=len(X))
    model = GaussianMixture(5, tol=0.0, max_iter=40).fit(X, q, rng=2)
    assert np.all(np.diff(model.lower_bounds_) > -1e-10)


def test_effective_n():
    assert GaussianMixture.effective_n(None, 10) == pytest.approx(10)
    assert GaussianMixture.effective_n(np.full(10, 0.3), 10) == pytest.approx(10)
    assert GaussianMixture.effective_n(np.r_[1.0, np.zeros(9)], 10) == pytest.approx(1)
    assert GaussianMixture.effective_n(np.array([1.0, 1.0, 2.0]), 3) == pytest.approx(16 / 6)


# ---------------------------------------------------------------- initialisation and selection
def test_kmeans_init_is_seeded_and_finds_the_blobs():
    rng = np.random.default_rng(8)
    X = blobs(rng)
    a = GaussianMixture(3).fit(X, rng=np.random.default_rng(11))
    b = GaussianMixture(3).fit(X, rng=np.random.default_rng(11))
    assert_same_fit(a, b, tol=0.0)
    order = np.argsort(a.means_[:, 0] + 10 * a.means_[:, 1])
    np.testing.assert_allclose(a.means_[order], [[0, 0, 0], [3, 0, 0], [0, 4, 1]], atol=0.25)
    np.testing.assert_allclose(a.weights_[order], [0.5, 1 / 3, 1 / 6], atol=0.03)
    c = GaussianMixture(3, init_params="k-means++", n_init=3).fit(X, rng=5)
    assert c.converged_


def test_bic_selects_the_true_number_of_components():
    rng = np.random.default_rng(9)
    X = blobs(rng)
    selection = select_n_components(X, [1, 2, 3, 4, 5], rng=0)
    assert selection.model.n_components_ == 3
    assert selection.bic.shape == (5,)
    assert np.argmin(selection.bic) == 2


def test_bic_skips_candidates_with_too_few_points():
    rng = np.random.default_rng(10)
    X = rng.normal(size=(4, 2))
    selection = select_n_components(X, [1, 6], rng=0)
    assert selection.model.n_components_ == 1
    assert np.isinf(selection.bic[1])


# ---------------------------------------------------------------- degenerate data
def test_singular_cluster_is_floored_not_nan():
    rng = np.random.default_rng(12)
    X = np.concatenate([np.tile([5.0, 5.0, 5.0], (50, 1)), rng.normal(size=(200, 3))])
    X[:30, 2] = np.linspace(0, 1, 30) * 0 + 5.0
    model = GaussianMixture(2, reg_covar=1e-4).fit(X, rng=0)
    assert np.all(np.isfinite(model.covariances_))
    eigen = np.linalg.eigvalsh(model.covariances_)
    assert eigen.min() >= 1e-4 * (1 - 1e-6)
    assert np.all(np.isfinite(model.score_samples(X)))


def test_points_on_a_line_are_floored():
    t = np.linspace(0, 1, 100)
    X = np.stack([t, 2 * t, -t], axis=1)
    model = GaussianMixture(1).fit(X, rng=0)
    assert np.linalg.eigvalsh(model.covariances_[0]).min() == pytest.approx(1e-6, rel=1e-3)


def test_no_floor_and_a_singular_cluster_is_a_clear_error():
    X = np.tile([1.0, 2.0], (20, 1))
    with pytest.raises(ValueError, match="reg_covar"):
        GaussianMixture(1, reg_covar=0.0).fit(X, rng=0)


def test_more_components_than_distinct_points_stays_finite():
    X = np.repeat(np.array([[0.0, 0.0], [1.0, 1.0]]), 10, axis=0)
    model = GaussianMixture(4).fit(X, rng=0)
    assert np.all(np.isfinite(model.means_)) and np.all(np.isfinite(model.covariances_))
    assert model.weights_.sum() == pytest.approx(1.0)


# ---------------------------------------------------------------- bad input
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_data_is_refused(bad):
    X = np.random.default_rng(0).normal(size=(20, 2))
    X[3, 1] = bad
    with pytest.raises(ValueError, match="X contains NaN or inf"):
        GaussianMixture(2).fit(X, rng=0)


@pytest.mark.parametrize(
    "weights, message",
    [
        (np.r_[np.nan, np.ones(19)], "sample_weight contains NaN or inf"),
        (np.r_[np.inf, np.ones(19)], "sample_weight contains NaN or inf"),
        (np.r_[-1.0, np.ones(19)], "sample_weight must be non-negative"),
        (np.zeros(20), "sample_weight is all zero"),
        (np.ones(19), r"sample_weight must have shape \(20,\)"),
        (np.r_[1.0, np.zeros(19)], "fewer than n_components"),
    ],
)
def test_bad_weights_are_refused(weights, message):
    X = np.random.default_rng(0).normal(size=(20, 2))
    with pytest.raises(ValueError, match=message):
        GaussianMixture(2).fit(X, weights, rng=0)


@pytest.mark.parametrize(
    "X, kwargs, message",
    [
        (np.zeros((3, 2)), dict(n_components=4), "fewer than n_components"),
        (np.zeros(5), dict(), "must be 2-D"),
        (np.zeros((0, 2)), dict(), "at least one sample"),
        ([["a", "b"]], dict(), "real 2-D array"),
        (np.zeros((5, 2)), dict(n_components=0), "n_components"),
        (np.zeros((5, 2)), dict(reg_covar=-1.0), "reg_covar"),
        (np.zeros((5, 2)), dict(init_params="magic"), "init_params"),
        (np.zeros((5, 2)), dict(means_init=np.zeros((2, 3))), "means_init"),
        (np.zeros((5, 2)), dict(weights_init=[0.2, 0.2]), "weights_init"),
        (np.zeros((5, 2)), dict(precisions_init=-np.tile(np.eye(2), (1, 1, 1))), "precisions_init"),
    ],
)
def test_bad_arguments_are_refused(X, kwargs, message):
    with pytest.raises(ValueError, match=message):
        GaussianMixture(**{"n_components": 1, **kwargs}).fit(X, rng=0)


def test_random_init_needs_an_injected_rng():
    X = np.random.default_rng(0).normal(size=(20, 2))
    with pytest.raises(ValueError, match="rng must be a np.random.Generator"):
        GaussianMixture(2).fit(X)
    GaussianMixture(2, means_init=X[:2]).fit(X)  # deterministic start: no rng needed


def test_unfitted_model_is_a_clear_error():
    with pytest.raises(ValueError, match="not fitted"):
        GaussianMixture(2).score_samples(np.zeros((1, 2)))


# ---------------------------------------------------------------- densities, sampling
def test_score_samples_matches_scipy_on_both_code_paths():
    rng = np.random.default_rng(13)
    model = GaussianMixture(3).fit(blobs(rng), rng=0)
    X = rng.normal(size=(3000, 3)) * 2  # above the kernel threshold
    expected = np.log(
        sum(w * multivariate_normal(m, c).pdf(X) for w, m, c in zip(model.weights_, model.means_, model.covariances_))
    )
    np.testing.assert_allclose(model.score_samples(X), expected, rtol=1e-10)
    np.testing.assert_allclose(model.score_samples(X[:10]), expected[:10], rtol=1e-10)
    proba = model.predict_proba(X[:50])
    np.testing.assert_allclose(proba.sum(axis=1), 1.0)
    np.testing.assert_array_equal(model.predict(X[:50]), proba.argmax(axis=1))


def test_sample_is_seeded_and_follows_the_model():
    model = GaussianMixture.from_parameters(
        [0.3, 0.7], [[0.0, 0.0], [5.0, 1.0]], [np.eye(2), [[1.0, 0.5], [0.5, 2.0]]]
    )
    a, la = model.sample(20000, np.random.default_rng(0))
    b, lb = model.sample(20000, np.random.default_rng(0))
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(la, lb)
    assert a.shape == (20000, 2) and la.shape == (20000,)
    assert np.mean(la == 1) == pytest.approx(0.7, abs=0.02)
    np.testing.assert_allclose(np.cov(a[la == 1].T), [[1.0, 0.5], [0.5, 2.0]], atol=0.08)
    assert model.sample(0, 1)[0].shape == (0, 2)


# ---------------------------------------------------------------- regression
def explicit_conditional(model, inputs, outputs, x):
    weights, means = [], []
    for w, m, c in zip(model.weights_, model.means_, model.covariances_):
        cii, coi = c[np.ix_(inputs, inputs)], c[np.ix_(outputs, inputs)]
        weights.append(w * multivariate_normal(m[inputs], cii).pdf(x))
        means.append(m[outputs] + coi @ np.linalg.solve(cii, x - m[inputs]))
    weights = np.array(weights)
    return weights / weights.sum(), np.array(means)


def test_condition_matches_the_explicit_formula():
    rng = np.random.default_rng(14)
    X = rng.normal(size=(400, 4)) @ rng.normal(size=(4, 4))
    model = GaussianMixture(3).fit(X, rng=0)
    inputs, outputs = [3, 1], [0, 2]
    x = rng.normal(size=(6, 2))
    conditional = model.condition(inputs, x)
    assert conditional.weights.shape == (6, 3)
    assert conditional.means.shape == (6, 3, 2)
    assert conditional.covariances.shape == (3, 2, 2)
    for n in range(6):
        weights, means = explicit_conditional(model, inputs, outputs, x[n])
        np.testing.assert_allclose(conditional.weights[n], weights, atol=1e-10)
        np.testing.assert_allclose(conditional.means[n], means, atol=1e-10)
    for k in range(3):
        c = model.covariances_[k]
        expected = c[np.ix_(outputs, outputs)] - c[np.ix_(outputs, inputs)] @ np.linalg.solve(
            c[np.ix_(inputs, inputs)], c[np.ix_(inputs, outputs)]
        )
        np.testing.assert_allclose(conditional.covariances[k], expected, atol=1e-10)
    single = model.condition(inputs, x[2])
    np.testing.assert_allclose(single.means[0], conditional.means[2])
    np.testing.assert_allclose(model.regress(inputs, x), np.einsum("nk,nko->no", conditional.weights, conditional.means))


def test_regression_of_one_gaussian_is_linear():
    cov = np.array([[2.0, 0.6], [0.6, 1.0]])
    model = GaussianMixture.from_parameters([1.0], [[1.0, -1.0]], [cov])
    x = np.array([[0.0], [2.0]])
    np.testing.assert_allclose(model.regress([1], x)[:, 0], 1.0 + 0.6 / 1.0 * (x[:, 0] + 1.0))


def test_condition_far_from_the_data_stays_normalised():
    model = GaussianMixture.from_parameters([0.5, 0.5], [[0.0, 0.0], [1.0, 1.0]], np.tile(np.eye(2) * 1e-3, (2, 1, 1)))
    weights = model.condition([1], [[1e4]]).weights
    assert np.all(np.isfinite(weights)) and weights.sum() == pytest.approx(1.0)


@pytest.mark.parametrize("indices", [[], [0, 0], [5], [0, 1, 2], ["a"]])
def test_condition_refuses_bad_indices(indices):
    model = GaussianMixture.from_parameters([1.0], [[0.0, 0.0, 0.0]], [np.eye(3)])
    with pytest.raises(ValueError, match="input_indices"):
        model.condition(indices, np.zeros((1, max(1, len(indices)))))


def test_condition_refuses_bad_points():
    model = GaussianMixture.from_parameters([1.0], [[0.0, 0.0, 0.0]], [np.eye(3)])
    with pytest.raises(ValueError, match="x must have 2 features"):
        model.condition([0, 1], np.zeros((1, 3)))
    with pytest.raises(ValueError, match="x contains NaN"):
        model.condition([0, 1], [[np.nan, 0.0]])


def test_marginal():
    rng = np.random.default_rng(15)
    model = GaussianMixture(2).fit(rng.normal(size=(200, 3)), rng=0)
    marginal = model.marginal([2, 0])
    np.testing.assert_allclose(marginal.means_, model.means_[:, [2, 0]])
    np.testing.assert_allclose(marginal.covariances_[:, 0, 1], model.covariances_[:, 2, 0])


# ---------------------------------------------------------------- persistence
def test_save_load_round_trip(tmp_path):
    rng = np.random.default_rng(16)
    model = GaussianMixture(3, reg_covar=1e-5).fit(blobs(rng), rng=0)
    path = tmp_path / "policy.npz"
    model.save(path, metadata={"kind": "test", "inputs": [1, 2]})
    loaded = GaussianMixture.load(path)
    assert_same_fit(model, loaded, tol=0.0)
    assert loaded.metadata_ == {"kind": "test", "inputs": [1, 2]}
    assert loaded.reg_covar == 1e-5
    assert loaded.converged_ == model.converged_ and loaded.n_iter_ == model.n_iter_
    X = rng.normal(size=(5, 3))
    np.testing.assert_array_equal(loaded.score_samples(X), model.score_samples(X))
    with np.load(path, allow_pickle=False) as data:  # plain arrays, no pickle
        assert set(data.files) == {"header", "weights", "means", "covariances"}


def test_load_refuses_missing_corrupt_and_foreign_files(tmp_path):
    model = GaussianMixture.from_parameters([1.0], [[0.0, 0.0]], [np.eye(2)])
    with pytest.raises(FileNotFoundError, match="nowhere.npz"):
        GaussianMixture.load(tmp_path / "nowhere.npz")
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"this is not a zip file at all")
    with pytest.raises(ValueError, match="junk.npz"):
        GaussianMixture.load(junk)
    good = tmp_path / "good.npz"
    model.save(good)
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(good.read_bytes()[:200])
    with pytest.raises(ValueError, match="truncated.npz"):
        GaussianMixture.load(truncated)
    other = tmp_path / "other.npz"
    np.savez(other, a=np.zeros(3))
    with pytest.raises(ValueError, match="missing member"):
        GaussianMixture.load(other)


def rewrite(path, out, **changes):
    with np.load(path, allow_pickle=False) as data:
        members = {name: data[name] for name in data.files}
    header = json.loads(str(members["header"][()]))
    header.update(changes.pop("header", {}))
    members.update(changes)
    members["header"] = np.array(json.dumps(header))
    np.savez(out, **members)


def test_load_checks_version_format_and_parameters(tmp_path):
    model = GaussianMixture.from_parameters([0.4, 0.6], [[0.0, 0.0], [1.0, 1.0]], np.tile(np.eye(2), (2, 1, 1)))
    good = tmp_path / "good.npz"
    model.save(good)
    cases = {
        "version.npz": (dict(header={"version": FORMAT_VERSION + 1}), "format version"),
        "format.npz": (dict(header={"format": "something.else"}), "not a pbdpomdp.GaussianMixture"),
        "nan.npz": (dict(means=np.array([[np.nan, 0.0], [1.0, 1.0]])), "invalid mixture parameters"),
        "singular.npz": (dict(covariances=np.zeros((2, 2, 2))), "invalid mixture parameters"),
        "shape.npz": (dict(header={"n_features": 3}), "invalid mixture parameters"),
    }
    for name, (changes, message) in cases.items():
        rewrite(good, tmp_path / name, **changes)
        with pytest.raises(ValueError, match=message):
            GaussianMixture.load(tmp_path / name)


def test_sklearn_style_params_and_clone():
    from sklearn.base import clone

    model = GaussianMixture(3, reg_covar=1e-5, max_iter=7)
    copy = clone(model)
    assert copy.get_params() == model.get_params() and copy is not model
    assert model.set_params(tol=0.5) is model and model.tol == 0.5
    with pytest.raises(ValueError, match="unknown parameter"):
        model.set_params(colour="red")
