"""SearchAgent.act's step kernel and its lazily built ``belief_``: the same results as the public
methods, the same errors on bad observations."""
import numpy as np
import pytest

from pbdpomdp.envs.search import SearchConfig, SearchEnv
from pbdpomdp.estimation import ACTIVE_THRESHOLD, Grid, PointMassFilter
from pbdpomdp.policy.registry import make as make_policy
from pbdpomdp.policy.control import ControllerConfig, SearchAgent, SearchController
from pbdpomdp.world import Box, World

SOCKET = (0.05, 0.0)
PRIOR = Box((0.0, 0.1, 0.05), (0.05, 0.2, 0.15))


class PublicBelief(PointMassFilter):
    """A PMF that overrides belief() (so it has no kernel: the agent calls its methods)."""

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
