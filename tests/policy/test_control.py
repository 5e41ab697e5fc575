"""The control law of §4.5: Eq. 4.5.2-4.5.5, hybrid force control, GMMPolicy and SearchAgent."""
import math

import numpy as np
import pytest

from pbdpomdp.policy.baselines import GreedyPolicy
from pbdpomdp.policy.control import (
    ControllerConfig,
    GMMPolicy,
    SearchAgent,
    SearchController,
    alignment_weights,
    favoured_expectation,
    force_modulation,
)
from pbdpomdp.policy.gmm import GaussianMixture
from pbdpomdp.world import Box, ContactFeature, World


# ---------------------------------------------------------------- Eq. 4.5.2-4.5.3
def test_alignment_weights_follow_eq_4_5_2():
    weights = np.array([0.5, 0.3, 0.2])
    means = np.array([[0.0, 2.0, 0.0], [0.0, 0.0, 0.5], [0.0, -1.0, 0.0]])
    current = np.array([0.0, 1.0, 0.0])
    alpha = alignment_weights(weights, means, current)
    np.testing.assert_allclose(alpha, [0.5, 0.3 * math.exp(-math.pi / 2), 0.2 * math.exp(-math.pi)])


def test_favoured_expectation_does_not_cancel_opposite_modes():
    weights = np.array([0.5, 0.5])
    means = np.array([[0.0, 1.0, 0.0], [0.0, -1.0, 0.0]])
    plain = weights @ means
    assert np.linalg.norm(plain) == 0.0  # the plain expectation cancels out
    for sign in (+1, -1):
        out = favoured_expectation(weights, means, np.array([0.0, sign * 1.0, 0.0]))
        alpha = alignment_weights(weights, means, np.array([0.0, sign * 1.0, 0.0]))
        expected = (alpha / alpha.sum()) @ means
        np.testing.assert_allclose(out, expected / np.linalg.norm(expected))
        assert out[1] * sign > 0.9


# ---------------------------------------------------------------- Eq. 4.5.4
@pytest.mark.parametrize(
    "direction, force",
    [
        ([0, 1, 0], [0, -5, 0]),  # moving +y, an edge on the +y side pushes the plug toward -y
        ([0, -1, 0], [0, 5, 0]),
        ([0, 0, 1], [0, 0, -5]),
        ([0, 0, -1], [0, 0, 5]),
        ([0, 0, 1], [0, 0, -50]),  # clipped at 5 N
    ],
)
def test_force_opposing_the_motion_turns_it_off_the_surface(direction, force):
    out = force_modulation(np.array(direction, float), np.array(force, float))
    np.testing.assert_allclose(out, [1.0, 0.0, 0.0], atol=1e-12)


def test_force_modulation_scales_and_preserves_norm():
    np.testing.assert_allclose(force_modulation(np.array([0, 1.0, 0]), np.zeros(3)), [0, 1, 0])
    half = force_modulation(np.array([0, 1.0, 0]), np.array([0.0, -2.5, 0.0]))
    np.testing.assert_allclose(half, [math.sqrt(0.5), math.sqrt(0.5), 0.0], atol=1e-12)
    rng = np.random.default_rng(0)
    for _ in range(20):
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        assert np.linalg.norm(force_modulation(d, rng.normal(scale=4, size=3))) == pytest.approx(1.0)


# ---------------------------------------------------------------- Eq. 4.5.5 and hybrid control
def test_speed_law_clips():
    controller = SearchController()
    assert controller.speed(np.array([0.3, 0.1, 0.0])) == pytest.approx(0.01)  # about 1 cm/s far away
    assert controller.speed(np.array([0.0, 0.07, 0.0])) == pytest.approx(0.007)
    assert controller.speed(np.zeros(3)) == pytest.approx(0.005)


def test_hybrid_force_regulation_on_surface_contact():
    cfg = ControllerConfig(modulate=False)
    controller = SearchController(cfg)
    direction = np.array([-0.6, 0.8, 0.0])
    far = np.array([0.0, 0.3, 0.0])
    free = controller.command(direction, np.zeros(6), 0, far)
    np.testing.assert_allclose(free, 0.01 * direction)
    light = controller.command(direction, np.zeros(6), int(ContactFeature.SURFACE), far)
    assert light[0] == pytest.approx(-cfg.force_gain * 3.0)  # push toward 3 N
    np.testing.assert_allclose(light[1:], 0.01 * direction[1:])
    held = controller.command(direction, np.r_[3.0, np.zeros(5)], int(ContactFeature.SURFACE), far)
    assert held[0] == pytest.approx(0.0)
    hard = controller.command(direction, np.r_[5.0, np.zeros(5)], int(ContactFeature.SURFACE), far)
    assert hard[0] == pytest.approx(cfg.force_gain * 2.0)  # back off


def test_edge_climb_survives_the_force_regulation():
    controller = SearchController()
    feature = int(ContactFeature.SURFACE | ContactFeature.EDGE_POS_Y)
    wrench = np.array([3.0, -5.0, 0.0, 0.0, 0.0, 0.0])
    command = controller.command(np.array([0.0, 1.0, 0.0]), wrench, feature, np.array([0.0, 0.2, 0.0]))
    assert command[0] == pytest.approx(0.01)  # lifts off at full speed
    assert abs(command[1]) < 1e-12


def test_force_limit_stops_the_lateral_motion():
    controller = SearchController()
    command = controller.command(np.array([0.0, 1.0, 0.0]), np.r_[9.0, np.zeros(5)], 1, np.array([0, 0.2, 0]))
    assert command[1] == 0.0 and command[2] == 0.0 and command[0] > 0


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(min_speed=0.02), "min_speed"),
        (dict(force_target=9.0), "force_target"),
        (dict(force_gain=0.0), "force_gain"),
        (dict(dt=-1.0), "dt"),
    ],
)
def test_controller_config_validation(kwargs, message):
    with pytest.raises(ValueError, match=message):
        ControllerConfig(**kwargs)


def test_controller_refuses_bad_input():
    controller = SearchController()
    with pytest.raises(ValueError, match="wrench"):
        controller.command(np.array([1.0, 0, 0]), np.zeros(3), 0, np.zeros(3))
    with pytest.raises(ValueError, match="feature"):
        controller.command(np.array([1.0, 0, 0]), np.zeros(6), 40, np.zeros(3))


# ---------------------------------------------------------------- GMMPolicy
def two_mode_model(w_up=0.8):
    """pi(xdot, b): at every belief, +z with weight w_up and -y otherwise; -x only near the wall."""
    belief_mean = np.array([0.2, 0.0, 0.0, -5.0])
    means = np.array([np.r_[0.0, 0.0, 1.0, belief_mean], np.r_[0.0, -1.0, 0.0, belief_mean]])
    cov = np.diag([0.01, 0.01, 0.01, 0.01, 0.01, 0.01, 1.0])
    return GaussianMixture.from_parameters([w_up, 1.0 - w_up], means, np.stack([cov, cov]))


def test_gmm_policy_follows_the_current_mode():
    policy = GMMPolicy(two_mode_model())
    policy.reset(np.random.default_rng(0))
    b = np.array([0.2, 0.0, 0.0, -5.0])
    np.testing.assert_allclose(policy.direction(b, np.array([0.0, 0.0, 1.0])), [0, 0, 1], atol=0.1)
    # the minority mode (w = 0.2) still leads when it is the one followed (alpha: 0.2 vs 0.8 e^-pi/2)
    assert policy.direction(b, np.array([0.0, -1.0, 0.0]))[1] < -0.75
    assert policy.mode_switches_ == 0


def test_gmm_policy_samples_a_new_mode_from_the_conditional_weights():
    policy = GMMPolicy(two_mode_model(w_up=0.8))
    b = np.array([0.2, 0.0, 0.0, -5.0])
    ups = 0
    rng = np.random.default_rng(1)
    for _ in range(400):
        policy.reset(rng)
        ups += policy.direction(b, np.zeros(3))[2] > 0.9  # the -y mode gives z ~ 0.6
    assert ups / 400 == pytest.approx(0.8, abs=0.06)


def test_gmm_policy_takes_a_new_mode_when_the_current_one_vanishes():
    policy = GMMPolicy(two_mode_model(w_up=0.5))
    policy.reset(np.random.default_rng(2))
    b = np.array([0.2, 0.0, 0.0, -5.0])
    out = policy.direction(b, np.array([0.0, 1.0, 0.0]))  # opposite to -y, perpendicular to +z
    assert policy.mode_switches_ == 1
    assert max(out[2], -out[1]) > 0.9


def test_gmm_policy_needs_an_rng_to_sample():
    policy = GMMPolicy(two_mode_model())
    with pytest.raises(ValueError, match="reset\\(rng\\)"):
        policy.direction(np.array([0.2, 0, 0, -5.0]), np.zeros(3))


def test_gmm_policy_validates_its_model():
    with pytest.raises(ValueError, match="fitted GaussianMixture"):
        GMMPolicy(GaussianMixture(2))
    with pytest.raises(ValueError, match="split"):
        GMMPolicy(two_mode_model(), belief_indices=(3, 4, 5, 5))


def test_gmm_policy_save_load(tmp_path):
    policy = GMMPolicy(two_mode_model(), metadata={"learned_by": "test"})
    path = tmp_path / "policy.npz"
    policy.save(path)
    loaded = GMMPolicy.load(path)
    assert loaded.metadata == {"learned_by": "test"}
    for p in (policy, loaded):
        p.reset(np.random.default_rng(3))
    b, current = np.array([0.2, 0.01, 0.0, -5.0]), np.array([0.0, 0.0, 1.0])
    np.testing.assert_array_equal(loaded.direction(b, current), policy.direction(b, current))
    plain = tmp_path / "plain.npz"
    two_mode_model().save(plain)
    with pytest.raises(ValueError, match="not a GMMPolicy"):
        GMMPolicy.load(plain)


# ---------------------------------------------------------------- SearchAgent
class RecordingFilter:
    """A minimal Filter-protocol object that records its calls."""

    def __init__(self, position):
        self.position = np.array(position, float)
        self.calls = []

    def reset(self, prior, rng):
        self.calls.append(("reset",))

    def predict(self, velocity, dt):
        self.calls.append(("predict", np.array(velocity), dt))

    def update(self, feature):
        self.calls.append(("update", feature))
        return 0.0

    def belief(self):
        from pbdpomdp.estimation.base import Belief

        return Belief(self.position, -6.0, self.position, np.eye(3) * 1e-4)


class RecordingPolicy:
    def __init__(self):
        self.seen = []

    def direction(self, b, current):
        self.seen.append((np.array(b), np.array(current)))
        return np.array([-1.0, 0.0, 0.0])


def observation(time, feature=0, velocity=(0.0, 0.0, 0.0), wrench=None):
    return {
        "velocity": np.array(velocity, float),
        "feature": feature,
        "wrench": np.zeros(6) if wrench is None else np.array(wrench, float),
        "time": time,
    }


def test_agent_feeds_the_filter_and_translates_to_the_socket_frame():
    world = World.default().with_socket_at(0.1, -0.05)
    filt, policy = RecordingFilter([0.3, 0.1, 0.05]), RecordingPolicy()
    agent = SearchAgent(filt, policy, SearchController(), world)
    agent.reset(Box(np.zeros(3), np.ones(3)), np.random.default_rng(0))
    first = agent.act(observation(0.0))
    agent.act(observation(0.01, feature=1, velocity=(-0.01, 0, 0)))
    agent.act(observation(0.03, feature=1, velocity=(-0.01, 0, 0)))
    kinds = [c[0] for c in filt.calls]
    assert kinds == ["reset", "update", "predict", "update", "predict", "update"]  # no predict before the first dt
    assert filt.calls[2][2] == pytest.approx(0.01) and filt.calls[4][2] == pytest.approx(0.02)
    np.testing.assert_allclose(filt.calls[2][1], [-0.01, 0, 0])
    b, current = policy.seen[0]
    np.testing.assert_allclose(b, [0.3, 0.0, 0.1, -6.0])  # wall frame minus socket_position
    np.testing.assert_array_equal(current, np.zeros(3))
    np.testing.assert_array_equal(policy.seen[1][1], [-1.0, 0.0, 0.0])  # the last direction
    np.testing.assert_allclose(first, [-0.01, 0.0, 0.0])


def test_agent_refuses_bad_observations():
    agent = SearchAgent(RecordingFilter([0.3, 0, 0]), RecordingPolicy(), None, World.default())
    with pytest.raises(ValueError, match="reset"):
        agent.act(observation(0.0))
    agent.reset(Box(np.zeros(3), np.ones(3)), np.random.default_rng(0))
    with pytest.raises(ValueError, match="'wrench'"):
        agent.act({"velocity": np.zeros(3), "feature": 0})
    agent.act(observation(0.5))
    with pytest.raises(ValueError, match="time"):
        agent.act(observation(0.5))
    with pytest.raises(ValueError, match="Filter protocol"):
        SearchAgent(object(), RecordingPolicy(), None, World.default())


def test_agent_with_the_point_mass_filter_in_the_search_world():
    from pbdpomdp.envs.search import SearchConfig, SearchEnv
    from pbdpomdp.estimation import Grid, PointMassFilter

    world = World.default()
    env = SearchEnv(SearchConfig(start=(0.12, 0.02, 0.03), max_steps=2500, termination="search"), seed=0)
    prior = Box(np.array([0.10, -0.02, 0.01]), np.array([0.14, 0.06, 0.05]))
    agent = SearchAgent(PointMassFilter(world, Grid.standard(0.02)), GreedyPolicy(), SearchController(), world)
    agent.reset(prior, np.random.default_rng(0))
    step = env.reset()
    start = step.observation["true_position"].copy()
    commands = []
    while not step.last():
        command = agent.act(step.observation)
        commands.append(command)
        step = env.step(command)
    commands = np.array(commands)
    assert np.all(np.isfinite(commands))
    assert np.linalg.norm(commands, axis=1).max() <= 0.0101 + 0.01
    end = step.observation["true_position"]
    assert end[0] < start[0] - 0.08  # it went to the wall
    assert step.observation["socket_edge"] or step.observation["connected"]  # and found the socket
