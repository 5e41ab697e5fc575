"""One conformance test over every registered policy (ARCHITECTURE house rule 10).

Every name builds with default (or, for "gmm", minimal) options, resets from a seeded generator and
maps beliefs to finite unit (3,) directions, the same ones for the same seed.
"""
import numpy as np
import pytest

from pbdpomdp.policy import registry
from pbdpomdp.policy.base import Policy
from pbdpomdp.policy.gmm import GaussianMixture


def tiny_mixture():
    """Two components over [velocity (3), belief (4)]: a direction toward the socket from each belief."""
    rng = np.random.default_rng(1)
    beliefs = np.column_stack([rng.uniform(0.0, 0.5, 120), rng.uniform(-0.3, 0.3, (120, 2)), rng.uniform(-10, -3, 120)])
    velocities = -beliefs[:, :3] + rng.normal(scale=0.05, size=(120, 3))
    velocities /= np.linalg.norm(velocities, axis=1, keepdims=True)
    return GaussianMixture(2).fit(np.column_stack([velocities, beliefs]), rng=0)


#: The least each policy needs to be built; the others take their defaults.
MINIMAL_OPTIONS = {"gmm": lambda: {"model": tiny_mixture()}}
#: Beliefs [x_map (3) m, H nats]: in free space, on the wall (x = 0), at the socket, far to one side.
BELIEFS = np.array([[0.45, 0.10, 0.12, -4.0], [0.0, -0.20, 0.05, -6.0], [0.0, 0.0, 0.0, -9.0],
                    [0.30, 0.35, -0.20, -3.0], [0.0, 0.01, -0.01, -8.0]])


def build(name):
    return registry.make(name, **MINIMAL_OPTIONS.get(name, dict)())


def directions(policy, seed):
    policy.reset(np.random.default_rng(seed))
    current, out = np.zeros(3), []
    for b in BELIEFS:
        current = policy.direction(b, current)
        out.append(current)
    return np.array(out)


def test_registry_names_and_refusals():
    assert registry.names() == ("gmm", "greedy", "noisy-greedy", "random", "spiral")
    with pytest.raises(ValueError, match="unknown policy name 'nope'; known: gmm, greedy, noisy-greedy, random, spiral"):
        registry.make("nope")
    with pytest.raises(ValueError, match="bad options for policy 'spiral'.*wobble"):
        registry.make("spiral", wobble=3)
    with pytest.raises(ValueError, match="already registered"):
        registry.register("greedy", lambda: None)


@pytest.mark.parametrize("name", registry.names())
def test_policy_conformance(name):
    policy = build(name)
    assert isinstance(policy, Policy)
    first = directions(policy, seed=3)
    assert first.shape == (len(BELIEFS), 3) and np.all(np.isfinite(first))
    np.testing.assert_allclose(np.linalg.norm(first, axis=1), 1.0, atol=1e-12)
    # The same seed gives the same directions, from the same object after a reset and from a new one.
    np.testing.assert_array_equal(directions(policy, seed=3), first)
    np.testing.assert_array_equal(directions(build(name), seed=3), first)
