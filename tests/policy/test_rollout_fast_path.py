"""SearchAgent's step kernel: the rollouts of the public methods, and of the code before it (pinned sums).

``SearchAgent.act`` validates the observation once and runs the agent's step kernel
(:mod:`pbdpomdp.policy._agent_step`: the filter's, the policy's and the controller's kernels composed);
the GMM policy evaluates Eq. 4.5.1-4.5.3 in one kernel call. These tests pin that down on short
rollouts in the search world.
"""
import numpy as np
import pytest

from pbdpomdp.envs.search import SearchConfig, SearchEnv
from pbdpomdp.estimation import ACTIVE_THRESHOLD, Grid, PointMassFilter
from pbdpomdp.policy.baselines import GreedyPolicy
from pbdpomdp.policy.registry import make as make_policy
from pbdpomdp.policy.control import (
    ControllerConfig,
    GMMPolicy,
    SearchAgent,
    SearchController,
    alignment_weights,
    favoured_expectation,
)
from pbdpomdp.policy.gmm import GaussianMixture
from pbdpomdp.world import Box, World

SOCKET = (0.05, 0.0)
PRIOR = Box((0.0, 0.1, 0.05), (0.05, 0.2, 0.15))


def toy_gmm(threshold=None, k=8, seed=4):
    """A K = 8 mixture over [xdot (unit-ish), x_map, H] pointing roughly at the socket."""
    rng = np.random.default_rng(seed)
    x = rng.uniform([0.0, -0.15, -0.1], [0.1, 0.25, 0.2], (k, 3))
    v = -x + rng.normal(0, 0.1, (k, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    means = np.hstack([v, x, rng.uniform(-9, -5, (k, 1))])
    a = rng.normal(0, 1, (k, 7, 7)) * np.array([0.3, 0.3, 0.3, 0.05, 0.1, 0.1, 1.0])
    cov = a @ np.swapaxes(a, 1, 2) + 1e-3 * np.eye(7)
    model = GaussianMixture.from_parameters(np.full(k, 1.0 / k), means, cov)
    return GMMPolicy(model) if threshold is None else GMMPolicy(model, mode_threshold=threshold)


POLICIES = {
    "gmm": lambda: toy_gmm(),
    "gmm-switching": lambda: toy_gmm(threshold=0.6),
    "greedy": lambda: make_policy("greedy"),
    "spiral": lambda: make_policy("spiral"),
}

#: Sums over a 400-step rollout (below) computed with the code before the shortcuts (commit 8e6aac3), updated
#: for the PMF's cell occupancy (a cell is free when the plug fits at a sub-sample, not only its centre; the
#: likelihood averages the sub-samples where it fits): position sums moved by 1.6e-8 (gmm) and 0.44 m
#: (greedy, spiral: their contacts with the wall on the 2 cm grid changed, 32 -> 23 and 82 -> 41 steps).
REFERENCE = {
    "gmm": {"position": [8.391543133560015, 44.18436164146, 41.41172317709209],
            "belief": [12.376092316436749, 40.21864386584986, 41.494580668844264, -2794.8520452187067],
            "command": [0.3163647818346744, -7.91891659949237, 0.2507795035450854], "contacts": 0, "switches": 1},
    # Re-pinned when the GMM's new modes moved into its kernel (drawn from Φ of a standard normal of the
    # policy's generator, one triple a step, instead of Generator.choice in Python): 86 -> 88 switches.
    "gmm-switching": {"position": [8.389971962381766, 44.22860125092667, 41.41280029878216],
                      "belief": [12.374343523677595, 40.262250978817946, 41.49551425391067, -2794.8453156457686],
                      "command": [0.3341269399280886, -7.855666949630106, 0.2651331659038926], "contacts": 0,
                      "switches": 88},
    "greedy": {"position": [4.237220326072146, 49.553288939918126, 28.50236090406567],
               "belief": [9.78546347082191, 46.88085469099172, 29.0038920113719, -2846.849788724161],
               "command": [-1.9316735704711618, -5.247269267868133, -5.616582051870344], "contacts": 23,
               "switches": None},
    "spiral": {"position": [4.228384284519573, 49.552763348549306, 28.503798594080706],
               "belief": [9.785263424642551, 46.88035996557697, 28.965251232701654, -2846.709450767273],
               "command": [-1.9752292380172773, -5.250355863272206, -5.608735183342491], "contacts": 41,
               "switches": None},
}


def make(policy, seed=7, steps=400):
    world = World(socket="A", socket_position=np.array([0.0, *SOCKET]))
    env_rng, agent_rng = np.random.default_rng(seed).spawn(2)
    env = SearchEnv(SearchConfig(socket_position=SOCKET, start=(0.02, 0.15, 0.1), termination="budget",
                                 max_steps=steps), seed=env_rng)
    agent = SearchAgent(PointMassFilter(world, Grid.standard(0.02), active_threshold=ACTIVE_THRESHOLD,
                                        mode="centroid", border="wall"), policy,
                        SearchController(ControllerConfig(min_speed=0.02, max_speed=0.05)), world)
    agent.reset(PRIOR, agent_rng)
    return env, agent


def agent_rollout(policy):
    env, agent = make(policy)
    step = env.reset()
    rows = {k: [] for k in ("position", "belief", "command", "direction", "feature")}
    while not step.last():
        command = agent.act(step.observation)
        step = env.step(command)
        for key, value in (("position", step.observation["true_position"]), ("belief", agent.belief_.as_vector()),
                           ("command", command), ("direction", agent.direction_),
                           ("feature", step.observation["feature"])):
            rows[key].append(value)
    return {k: np.array(v) for k, v in rows.items()}


def public_rollout(policy):
    """The same rollout through the public, validating methods only (what act() did before)."""
    env, agent = make(policy)
    filt, controller, socket = agent.filter, agent.controller, np.array([0.0, *SOCKET])
    step = env.reset()
    current, last_time = np.zeros(3), None
    rows = {k: [] for k in ("position", "belief", "command", "direction", "feature")}
    while not step.last():
        obs = step.observation
        if last_time is not None:
            filt.predict(obs["velocity"], obs["time"] - last_time)
        last_time = obs["time"]
        filt.update(obs["feature"])
        belief = filt.belief()
        b = belief.as_vector()
        b[:3] -= socket
        current = policy.direction(b, current)
        command = controller.command(current, obs["wrench"], obs["feature"], b[:3])
        step = env.step(command)
        for key, value in (("position", step.observation["true_position"]), ("belief", belief.as_vector()),
                           ("command", command), ("direction", current), ("feature", step.observation["feature"])):
            rows[key].append(value)
    return {k: np.array(v) for k, v in rows.items()}


@pytest.mark.parametrize("name", sorted(POLICIES))
def test_rollout_is_the_one_before_the_shortcuts(name):
    policy = POLICIES[name]()
    rows = agent_rollout(policy)
    reference = REFERENCE[name]
    for key in ("position", "belief", "command"):
        np.testing.assert_allclose(rows[key].sum(axis=0), reference[key], rtol=0, atol=1e-9, err_msg=key)
    assert np.count_nonzero(rows["feature"]) == reference["contacts"]
    assert getattr(policy, "mode_switches_", None) == reference["switches"]


@pytest.mark.parametrize("name", ["gmm-switching", "greedy", "spiral"])
def test_agent_kernel_gives_the_public_methods_results(name):
    """act() runs the agent's step kernel, the public methods call each component's kernel: the same
    kernels in strict IEEE arithmetic, so the same floats wherever they are compiled."""
    fast, public = agent_rollout(POLICIES[name]()), public_rollout(POLICIES[name]())
    for key in fast:
        np.testing.assert_array_equal(fast[key], public[key], err_msg=key)
    assert np.count_nonzero(fast["feature"]) > 0 or name.startswith("gmm")


def test_gmm_kernel_direction_matches_the_numpy_formulation():
    policy = toy_gmm()
    policy.reset(np.random.default_rng(0))
    rng = np.random.default_rng(1)
    compared = 0
    for _ in range(50):
        b = np.r_[rng.uniform([0.0, -0.2, -0.1], [0.15, 0.3, 0.2]), rng.uniform(-9, -5)]
        current = rng.normal(size=3)
        current /= np.linalg.norm(current)
        weights, means = policy.conditional(b)
        if alignment_weights(weights, means, current).sum() < policy.mode_threshold:
            continue  # a mode switch draws from the rng: compared through the rollouts above
        expected = favoured_expectation(weights, means, current)
        np.testing.assert_allclose(policy.direction(b, current), expected, rtol=0, atol=1e-12)
        assert policy.mode_switches_ == 0
        compared += 1
    assert compared >= 10


def test_gmm_kernel_parameters_follow_a_refit():
    policy = toy_gmm()
    policy.reset(np.random.default_rng(0))
    b, current = np.array([0.05, 0.05, 0.05, -7.0]), np.array([-1.0, 0.0, 0.0])
    policy.direction(b, current)
    other = toy_gmm(seed=9).model
    policy.model._set_fitted(other.weights_, other.means_, other.covariances_, converged=True, n_iter=1,
                             lower_bounds=[0.0])
    weights, means = policy.conditional(b)
    state = policy._kernel_state()
    policy.direction(b, current)
    np.testing.assert_allclose(state.weights, weights, rtol=0, atol=1e-12)
    np.testing.assert_allclose(state.means, means, rtol=0, atol=1e-12)


def test_overridden_public_methods_are_not_bypassed():
    class Sideways(GreedyPolicy):
        def direction(self, b, current):
            return np.array([0.0, 1.0, 0.0])

    class Slow(SearchController):
        def command(self, direction, wrench, feature, position):
            return 0.5 * super().command(direction, wrench, feature, position)

    env, agent = make(Sideways())
    agent.controller = Slow(agent.controller.config)
    step = env.reset()
    for _ in range(3):
        command = agent.act(step.observation)
        np.testing.assert_array_equal(agent.direction_, [0.0, 1.0, 0.0])
        assert abs(command[1]) == pytest.approx(0.5 * 0.02, rel=1e-2)
        step = env.step(command)


def test_agent_still_validates_the_observation():
    env, agent = make(GreedyPolicy())
    obs = dict(env.reset().observation)
    for key, value, message in (("velocity", np.array([0.0, np.nan, 0.0]), "velocity"),
                                ("wrench", np.zeros(5), "wrench"), ("feature", 32, "feature")):
        with pytest.raises(ValueError, match=message):
            agent.act({**obs, key: value})
    agent.act(obs)
    with pytest.raises(ValueError, match="time"):
        agent.act({**obs, "time": np.inf})
