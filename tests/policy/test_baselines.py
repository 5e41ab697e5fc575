"""Baseline policies, the policy registry, and one conformance test over every registered policy."""
import math

import numpy as np
import pytest

from pbdpomdp.policy.base import Policy
from pbdpomdp.policy.baselines import (
    GreedyPolicy,
    NoisyGreedyDemonstrator,
    RandomPolicy,
    SpiralPolicy,
)
from pbdpomdp.policy.gmm import GaussianMixture
from pbdpomdp.policy.registry import make as make_policy
from pbdpomdp.policy.registry import names as policy_names
from pbdpomdp.policy.registry import register as register_policy


def small_gmm():
    rng = np.random.default_rng(0)
    b = np.column_stack([rng.uniform(0, 0.5, 300), rng.uniform(-0.4, 0.4, (300, 2)), rng.uniform(-12, -2, 300)])
    v = -b[:, :3] + rng.normal(scale=0.05, size=(300, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    return GaussianMixture(4).fit(np.column_stack([v, b]), rng=0)


OPTIONS = {"gmm": lambda: {"model": small_gmm()}}


def build(name):
    return make_policy(name, **OPTIONS.get(name, lambda: {})())


def beliefs(n=25):
    rng = np.random.default_rng(7)
    out = np.column_stack([rng.uniform(0.0, 0.5, n), rng.uniform(-0.4, 0.4, (n, 2)), rng.uniform(-12, -2, n)])
    out[::4, 0] = 0.0  # some on the wall
    return out


def roll(policy, seed):
    policy.reset(np.random.default_rng(seed))
    current = np.zeros(3)
    out = []
    for b in beliefs():
        current = policy.direction(b, current)
        out.append(current)
    return np.array(out)


# ---------------------------------------------------------------- conformance
@pytest.mark.parametrize("name", policy_names())
def test_policy_conformance(name):
    policy = build(name)
    assert isinstance(policy, Policy)
    first, second = roll(policy, 11), roll(build(name), 11)
    np.testing.assert_array_equal(first, second)  # seeded determinism
    np.testing.assert_allclose(np.linalg.norm(first, axis=1), 1.0, atol=1e-12)  # unit output
    assert np.all(np.isfinite(first))
    policy.reset(np.random.default_rng(0))
    b, current = beliefs()[3].copy(), np.array([0.0, 0.6, 0.8])
    b_before, current_before = b.copy(), current.copy()
    policy.direction(b, current)
    np.testing.assert_array_equal(b, b_before)  # inputs not mutated
    np.testing.assert_array_equal(current, current_before)
    for bad_b in (np.zeros(3), np.array([0.1, 0.0, np.nan, -3.0]), "belief"):
        with pytest.raises(ValueError, match="b "):
            policy.direction(bad_b, current)
    for bad_current in (np.array([0.0, 0.0, 2.0]), np.zeros(4), np.array([np.inf, 0, 0])):
        with pytest.raises(ValueError, match="current"):
            policy.direction(b, bad_current)
    with pytest.raises(ValueError, match="rng"):
        policy.reset(42)


def test_registry():
    assert {"greedy", "spiral", "random", "noisy-greedy", "gmm"} <= set(policy_names())
    with pytest.raises(ValueError, match="unknown policy name 'nope'"):
        make_policy("nope")
    with pytest.raises(ValueError, match="bad options"):
        make_policy("spiral", wobble=3)
    with pytest.raises(ValueError, match="exactly one of model"):
        make_policy("gmm")
    with pytest.raises(ValueError, match="already registered"):
        register_policy("greedy", GreedyPolicy)


def test_gmm_from_a_file(tmp_path):
    from pbdpomdp.policy.control import GMMPolicy

    path = tmp_path / "p.npz"
    GMMPolicy(small_gmm()).save(path)
    policy = make_policy("gmm", path=path, mode_threshold=0.5)
    assert policy.mode_threshold == 0.5


# ---------------------------------------------------------------- behaviour
def test_greedy_heads_straight_for_the_socket():
    policy = GreedyPolicy()
    policy.reset()
    b = np.array([0.3, -0.1, 0.2, -4.0])
    np.testing.assert_allclose(policy.direction(b, np.zeros(3)), -b[:3] / np.linalg.norm(b[:3]))
    # it ignores the uncertainty
    np.testing.assert_array_equal(policy.direction(b, np.zeros(3)), policy.direction(np.r_[b[:3], -12.0], np.zeros(3)))
    np.testing.assert_allclose(policy.direction(np.zeros(4), np.zeros(3)), [-1, 0, 0])


def test_spiral_approaches_centres_then_spirals_outward():
    pitch = 0.02
    policy = SpiralPolicy(pitch=pitch)
    policy.reset()
    far = np.array([0.3, 0.1, 0.1, -3.0])
    np.testing.assert_allclose(policy.direction(far, np.zeros(3)), -far[:3] / np.linalg.norm(far[:3]))
    assert policy.phase_ == "approach"
    # on the wall, away from the socket: slide toward it
    position = np.array([0.0, 0.1, -0.05])
    d = policy.direction(np.r_[position, -6.0], np.zeros(3))
    assert policy.phase_ == "centre"
    assert d[0] < 0 and np.dot(d[1:], -position[1:]) > 0.9 * np.linalg.norm(d[1:]) * np.linalg.norm(position[1:])
    # integrate on the wall plane: reach the centre, then the radius grows by one pitch per turn
    ds = 0.0002  # (a step of ds along the tangent drifts outward by about pi ds per turn)
    angles, radii = [], []
    for _ in range(9000):
        d = policy.direction(np.r_[position, -6.0], d)
        position[1:] += ds * d[1:] / np.linalg.norm(d[1:])
        if policy.phase_ == "spiral":
            radii.append(np.linalg.norm(position[1:]))
            angles.append(math.atan2(position[2], position[1]))
    assert policy.phase_ == "spiral"
    turns = np.unwrap(angles) / (2 * math.pi)
    assert turns[-1] - turns[0] > 3  # it circles the socket
    slope = np.polyfit(turns, radii, 1)[0]
    assert slope == pytest.approx(pitch, rel=0.08)  # Archimedean: r grows by the pitch per turn
    policy.reset()
    assert policy.phase_ == "approach"


def test_random_policy_is_a_persistent_walk():
    policy = RandomPolicy(persistence_noise=0.05)
    directions = roll(policy, 3)
    assert np.mean(np.sum(directions[1:] * directions[:-1], axis=1)) > 0.99
    wild = roll(RandomPolicy(persistence_noise=5.0), 3)
    assert np.mean(np.sum(wild[1:] * wild[:-1], axis=1)) < 0.6
    with pytest.raises(ValueError, match="reset\\(rng\\)"):
        RandomPolicy().direction(np.zeros(4), np.zeros(3))


def test_noisy_greedy_explores_around_greedy():
    policy = NoisyGreedyDemonstrator(sigma=0.5, time_constant=0.5)
    policy.reset(np.random.default_rng(4))
    b = np.array([0.3, 0.0, 0.0, -4.0])
    outs = np.array([policy.direction(b, np.zeros(3)) for _ in range(3000)])
    greedy = np.array([-1.0, 0.0, 0.0])
    cosines = outs @ greedy
    assert cosines.mean() > 0.7  # mostly greedy
    assert cosines.min() < 0.95  # but perturbed
    lag1 = np.mean(np.sum(outs[1:] * outs[:-1], axis=1))
    white = NoisyGreedyDemonstrator(sigma=0.5, time_constant=0.01)  # dt / tau = 1: white noise
    white.reset(np.random.default_rng(4))
    noise = np.array([white.direction(b, np.zeros(3)) for _ in range(3000)])
    assert lag1 > 0.97 > 0.9 > np.mean(np.sum(noise[1:] * noise[:-1], axis=1))  # temporally correlated
    with pytest.raises(ValueError, match="sigma"):
        NoisyGreedyDemonstrator(sigma=0.0)
