"""SearchAgent.act's input fast paths and its lazily built ``belief_``: the same results as the
validating path they skip, the same errors on bad observations."""
import numpy as np
import pytest

from pbdpomdp.envs.search import SearchConfig, SearchEnv
from pbdpomdp.estimation import ACTIVE_THRESHOLD, Grid, PointMassFilter
from pbdpomdp.policy.baselines import make_policy
from pbdpomdp.policy.control import ControllerConfig, SearchAgent, SearchController
from pbdpomdp.world import Box, World

SOCKET = (0.05, 0.0)
PRIOR = Box((0.0, 0.1, 0.05), (0.05, 0.2, 0.15))


class PublicBelief(PointMassFilter):
    """A PMF that overrides belief() (so the agent cannot use the _belief_floats shortcut)."""

    def belief(self):
        return super().belief()


def agent(policy="greedy", filter_class=PointMassFilter, seed=3):
    world = World(socket="A", socket_position=np.array([0.0, *SOCKET]))
    a = SearchAgent(filter_class(world, Grid.standard(0.02), active_threshold=ACTIVE_THRESHOLD),
                    make_policy(policy), SearchController(ControllerConfig(min_speed=0.02, max_speed=0.05)), world)
    a.reset(PRIOR, np.random.default_rng(seed))
    return a


def observations(steps=600, seed=5):
    env = SearchEnv(SearchConfig(socket_position=SOCKET, start=(0.02, 0.15, 0.1), termination="budget",
                                 max_steps=steps), seed=seed)
    step = env.reset()
    fast = agent()
    out = []
    while not step.last():
        out.append(step.observation)
        step = env.step(fast.act(step.observation))
    return out


def same_belief(a, b):
    for name in ("map_position", "mean", "covariance"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert a.entropy == b.entropy


def variants(obs, i):
    """The observation in other admissible forms: lists, float32/int arrays, numpy ints, tuples."""
    velocity, wrench = obs["velocity"], obs["wrench"]
    forms = [
        {**obs, "velocity": velocity.tolist(), "wrench": tuple(wrench.tolist())},
        {**obs, "feature": np.int64(obs["feature"]), "wrench": wrench.astype(np.float32).astype(np.float64)},
        {**obs, "velocity": velocity[None, :][0], "feature": float(obs["feature"])},
        {**obs, "velocity": np.ascontiguousarray(np.stack([velocity, velocity])[:, :][0])},
    ]
    return forms[i % len(forms)]


@pytest.mark.parametrize("policy", ["greedy", "spiral", "noisy-greedy"])
def test_other_observation_forms_and_the_public_belief_give_the_same_commands(policy):
    obs = observations()
    fast, slow, public = agent(policy), agent(policy), agent(policy, PublicBelief)
    contacts = 0
    for i, o in enumerate(obs):
        contacts += o["feature"] != 0
        other = variants(o, i)
        if i % 4 == 1:  # float32-rounded wrench: compare with the fast agent fed the same values
            o = {**o, "wrench": other["wrench"]}
        a, b, c = fast.act(o), slow.act(other), public.act(o)
        assert np.array_equal(a, b) and np.array_equal(a, c)
        assert np.array_equal(fast.socket_belief_, slow.socket_belief_)
        assert np.array_equal(fast.socket_belief_, public.socket_belief_)
        same_belief(fast.belief_, public.belief_)
        same_belief(fast.belief_, fast.filter.belief())
        assert fast.belief_ is fast.belief_  # built once per step
    assert contacts > 0


def test_belief_before_act_is_missing():
    a = agent()
    assert not hasattr(a, "belief_")
    with pytest.raises(AttributeError):
        a.belief_


@pytest.mark.parametrize("key, value, match", [
    ("velocity", np.array([0.0, np.nan, 0.0]), "velocity"),
    ("velocity", np.array([0.0, np.inf, 0.0]), "velocity"),
    ("velocity", np.zeros(4), "velocity"),
    ("velocity", [0.0, 0.0], "velocity"),
    ("velocity", "fast", "velocity"),
    ("wrench", np.array([0.0, 0.0, np.nan, 0.0, 0.0, 0.0]), "wrench"),
    ("wrench", np.zeros(3), "wrench"),
    ("feature", 32, "feature"),
    ("feature", -1, "feature"),
    ("feature", np.int64(40), "feature"),
])
def test_bad_observations_are_refused_as_before(key, value, match):
    obs = observations(steps=3)[1]
    a = agent()
    a.act(obs)
    with pytest.raises(ValueError, match=match):
        a.act({**obs, key: value, "time": obs["time"] + 0.01})


def _generic_direction(policy, b, current):
    """BasePolicy._direction_unchecked as it was: numpy dot products and division."""
    import math

    norm = math.sqrt(current.dot(current))
    out = np.asarray(policy._direction(b.copy(), current / norm if norm != 0.0 else None), dtype=np.float64)
    return out / math.sqrt(out.dot(out))


def _edge_beliefs(rng, n):
    rows = [rng.normal(0, 1, (n, 4)) * rng.choice([1e-14, 1e-13, 1e-12, 1e-6, 0.01, 0.3, 10.0], (n, 1))]
    special = np.array([[0.0, 0.0, 0.0, -5.0], [-0.0, 0.0, -0.0, 1.0], [1e-12, 0.0, 0.0, 0.0],
                        [0.0, -1e-12, 0.0, 0.0], [5e-13, 5e-13, 5e-13, 0.0], [0.1, -0.0, 0.0, -9.0],
                        [1e-300, 0.0, 0.0, 0.0], [3.0, 4.0, 0.0, 0.0]])
    return np.concatenate(rows + [special])


@pytest.mark.parametrize("name", ["greedy", "spiral", "noisy-greedy", "random"])
def test_policy_direction_shortcuts_are_the_numpy_path(name):
    from pbdpomdp.policy.baselines import GreedyPolicy

    class OwnGreedy(GreedyPolicy):  # a subclass with its own direction goes the generic way
        def _direction(self, b, current):
            return np.array([b[1], -b[0], 0.5])

    rng = np.random.default_rng(13)
    policies = [make_policy(name), make_policy(name)]
    if name == "greedy":
        policies = [OwnGreedy(), OwnGreedy()] + policies
    for fast, slow in zip(policies[0::2], policies[1::2]):
        fast.reset(np.random.default_rng(1))
        slow.reset(np.random.default_rng(1))
        current = np.zeros(3)
        for b in _edge_beliefs(rng, 3000):
            got = fast._direction_unchecked(b, current)
            want = _generic_direction(slow, b, current)
            assert got.dtype == want.dtype and got.shape == want.shape == (3,)
            assert np.array_equal(got, want) and np.array_equal(np.signbit(got), np.signbit(want)), b
            if name in ("greedy", "spiral"):  # deterministic: the public method gives it too
                assert np.array_equal(fast.direction(b, current), want)
                slow.direction(b, current)  # (keeps the spiral's phase in step)
            current = got
        assert getattr(fast, "phase_", "spiral") == getattr(slow, "phase_", "spiral") == "spiral"


def test_a_zero_or_odd_direction_is_normalised_by_numpy_as_before():
    from pbdpomdp.policy.base import BasePolicy

    class Returns(BasePolicy):
        def __init__(self, value):
            self.value = value

        def _direction(self, b, current):
            return self.value

    b = np.array([0.1, 0.2, 0.3, -1.0])
    for value in (np.zeros(3), [3.0, 4.0, 0.0], np.array([1, 2, 2]), np.array([np.inf, 0.0, 0.0]),
                  np.array([np.nan, 1.0, 0.0]), np.float32([1.0, 2.0, 3.0])):
        with np.errstate(invalid="ignore", divide="ignore"):
            got = Returns(value)._direction_unchecked(b, np.zeros(3))
            want = _generic_direction(Returns(value), b, np.zeros(3))
        assert got.dtype == want.dtype and np.array_equal(got, want, equal_nan=True)
