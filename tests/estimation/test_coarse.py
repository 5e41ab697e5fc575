"""CoarseEntropyFilter: the wrapped filter's beliefs with the entropy of coarser cells, through its public
methods only."""
import math

import numpy as np
import pytest

from pbdpomdp.estimation import Belief, CoarseEntropyFilter, Grid
from pbdpomdp.estimation import registry as filter_registry
from pbdpomdp.world import Box, World


class _FixedBelief:
    """A stand-in filter whose belief has a fixed covariance; it records the calls it gets."""

    def __init__(self, covariance):
        self._belief = Belief(np.zeros(3), 0.0, np.zeros(3), covariance)
        self.calls = []
        self.recoveries_ = 3

    def reset(self, prior, rng):
        self.calls.append("reset")

    def predict(self, velocity, dt):
        self.calls.append("predict")

    def update(self, feature):
        self.calls.append("update")
        return -1.0

    def belief(self):
        return self._belief


def _gaussian_entropy(covariance):
    return 0.5 * math.log((2 * math.pi * math.e) ** 3 * np.linalg.det(covariance))


def test_the_entropy_is_that_of_the_covariance_widened_by_the_extra_variance():
    cov = np.diag([1e-6, 4e-6, 9e-6])
    inner = _FixedBelief(cov)
    wrapped = CoarseEntropyFilter(inner, 2e-6)
    wrapped.reset(None, np.random.default_rng(0))
    wrapped.predict(np.zeros(3), 0.01)
    assert wrapped.update(1) == -1.0 and inner.calls == ["reset", "predict", "update"]
    b = wrapped.belief()
    assert b.entropy == pytest.approx(_gaussian_entropy(cov + 2e-6 * np.eye(3)))
    np.testing.assert_array_equal(b.covariance, cov)  # position statistics are the filter's
    assert CoarseEntropyFilter(inner, 0.0).belief().entropy == pytest.approx(_gaussian_entropy(cov))
    singular = CoarseEntropyFilter(_FixedBelief(np.zeros((3, 3))), 0.0)
    assert singular.belief().entropy == 0.0  # no positive determinant: the filter's own entropy
    assert wrapped.recoveries_ == 3  # public attributes read through
    with pytest.raises(ValueError, match="extra_variance"):
        CoarseEntropyFilter(inner, -1.0)


def test_only_public_methods_and_attributes_of_the_wrapped_filter_are_used():
    world = World.default("A")
    wrapped = filter_registry.make("pmf-coarse", world=world, grid=Grid([0.0, -0.06, -0.06], [0.06, 0.06, 0.06], 0.004))
    for name in ("_predict_unchecked", "_update_unchecked", "_belief_floats", "_belief_from"):
        assert not hasattr(type(wrapped), name)
        with pytest.raises(AttributeError):
            getattr(wrapped, name)  # the wrapped filter's private state is not forwarded
    assert wrapped.grid is wrapped.filter.grid
    # its step kernel is the wrapped filter's with the entropy widened (ENTROPY_EXTRA)
    wrapped.reset(Box([0.004, -0.05, -0.05], [0.012, 0.05, 0.05]), np.random.default_rng(0))
    from pbdpomdp.estimation import _pmf_step as S

    (_, _, params), _ = wrapped.kernel()
    assert params[S.ENTROPY_EXTRA] == wrapped.extra_variance > 0
    assert wrapped.filter.kernel()[0][2][S.ENTROPY_EXTRA] == 0.0


def test_an_agent_sees_the_coarse_entropy():
    """SearchAgent runs the wrapper's kernel: the belief it hands the policy has the widened entropy of the
    wrapper's own belief() (det(Σ + v I) from the characteristic polynomial there: to round-off)."""
    from pbdpomdp.policy.baselines import GreedyPolicy
    from pbdpomdp.policy.control import SearchAgent

    world = World.default("A")
    grid = Grid([0.0, -0.1, -0.08], [0.06, 0.1, 0.08], 0.004)
    wrapped = filter_registry.make("pmf-coarse", world=world, grid=grid, entropy_resolution=0.01, active_threshold=1e-9)
    agent = SearchAgent(wrapped, GreedyPolicy(), world=world)
    agent.reset(Box([0.004, -0.09, -0.03], [0.012, -0.06, 0.03]), np.random.default_rng(0))
    for t in range(60):
        observation = {"velocity": np.array([-0.03, 0.02, 0.0]), "feature": int(t > 20), "wrench": np.zeros(6),
                       "time": 0.01 * t}
        agent.act(observation)
        expected = wrapped.belief()
        assert agent.socket_belief_[3] == pytest.approx(expected.entropy, rel=1e-12)
        np.testing.assert_allclose(agent.belief_.as_vector(), expected.as_vector(), rtol=1e-12)
    assert expected.entropy > wrapped.filter.belief().entropy


def test_the_registered_filter_is_the_pmf_with_the_coarse_cells_entropy():
    """Along a search from free space into contact with socket A, "pmf-coarse" gives the very MAP,
    mean and covariance of a "pmf" with the same options, and the entropy of Σ + (r_p² − r²)/12 I."""
    world = World.default("A")
    grid = Grid([0.0, -0.1, -0.08], [0.06, 0.1, 0.08], 0.004)
    options = {"grid": grid, "miss": 0.1, "active_threshold": 1e-9}
    coarse = filter_registry.make("pmf-coarse", world=world, entropy_resolution=0.01, **options)
    plain = filter_registry.make("pmf", world=world, **options)
    extra = (0.01**2 - 0.004**2) / 12
    assert isinstance(coarse, CoarseEntropyFilter) and coarse.extra_variance == extra
    prior = Box([0.004, -0.09, -0.03], [0.012, -0.06, 0.03])
    for f in (coarse, plain):
        f.reset(prior, np.random.default_rng(0))
    features = []
    for t in range(300):
        velocity = np.array([-0.03, 0.03, 0.01 * math.sin(t / 30)])
        true = np.array([max(0.008 - 0.0003 * t, 0.0), -0.075 + 0.0003 * t, 0.0])
        feature = int(world.contact_feature(true, 0.001))
        features.append(feature)
        for f in (coarse, plain):
            f.predict(velocity, 0.01)
        assert coarse.update(feature) == plain.update(feature)
        got, expected = coarse.belief(), plain.belief()
        np.testing.assert_array_equal(got.map_position, expected.map_position)
        np.testing.assert_array_equal(got.mean, expected.mean)
        np.testing.assert_array_equal(got.covariance, expected.covariance)
        assert got.entropy == pytest.approx(_gaussian_entropy(expected.covariance + extra * np.eye(3)), abs=1e-9)
        assert got.entropy > expected.entropy
    assert sum(f != 0 for f in features) > 50  # the search reached the wall


def test_the_coarse_cells_must_not_be_finer_than_the_grid():
    grid = Grid([0.0, -0.06, -0.06], [0.06, 0.06, 0.06], 0.004)
    with pytest.raises(ValueError, match="entropy_resolution"):
        filter_registry.make("pmf-coarse", world=World.default("A"), grid=grid, entropy_resolution=0.002)
    with pytest.raises(ValueError, match="entropy_resolution"):
        filter_registry.make("pmf-coarse", world=World.default("A"), grid=grid, entropy_resolution=float("nan"))
    assert filter_registry.make("pmf-coarse", world=World.default("A"), grid=grid, entropy_resolution=0.004).extra_variance == 0.0
