"""ControllerConfig.hold_contact: x stays force-regulated after the first surface contact."""
import numpy as np
import pytest

from pbdpomdp.policy.registry import make as make_policy
from pbdpomdp.policy.control import ControllerConfig, SearchAgent, SearchController
from pbdpomdp.world import Box, ContactFeature, World

SURFACE = int(ContactFeature.SURFACE)
ALONG_WALL = np.array([0.0, 1.0, 0.0])
FAR = np.array([0.0, 0.3, 0.0])


def test_without_the_hold_a_lost_contact_follows_the_direction():
    controller = SearchController(ControllerConfig(modulate=False))
    controller.command(ALONG_WALL, np.r_[3.5, np.zeros(5)], SURFACE, FAR)
    lost = controller.command(ALONG_WALL, np.zeros(6), 0, FAR)
    assert lost[0] == 0.0  # floats along the wall: nothing brings it back


def test_the_hold_keeps_pressing_after_the_contact_flickers_off_until_reset():
    cfg = ControllerConfig(modulate=False, hold_contact=True)
    controller = SearchController(cfg)
    before = controller.command(ALONG_WALL, np.zeros(6), 0, FAR)
    assert before[0] == 0.0 and not controller.touched_  # free space before any contact: the direction
    controller.command(ALONG_WALL, np.r_[3.5, np.zeros(5)], SURFACE, FAR)
    lost = controller.command(ALONG_WALL, np.zeros(6), 0, FAR)
    assert lost[0] == pytest.approx(-cfg.force_gain * cfg.force_target)  # back toward 3 N
    np.testing.assert_allclose(lost[1:], cfg.max_speed * ALONG_WALL[1:])
    controller.reset()
    assert controller.command(ALONG_WALL, np.zeros(6), 0, FAR)[0] == 0.0


def test_the_agent_resets_the_controller_with_each_episode():
    world = World.default("A")

    class NoFilter:  # the smallest Filter: the agent's reset is what is tested
        def reset(self, prior, rng): pass
        def predict(self, velocity, dt): pass
        def update(self, feature): return 0.0
        def belief(self): raise AssertionError("not used")

    controller = SearchController(ControllerConfig(hold_contact=True))
    controller.touched_ = True
    agent = SearchAgent(NoFilter(), make_policy("greedy"), controller, world)
    agent.reset(Box([0.4, -0.1, 0.0], [0.5, 0.1, 0.1]), np.random.default_rng(0))
    assert not controller.touched_


def test_edges_modulation_lifts_only_at_an_edge():
    cfg = ControllerConfig(hold_contact=True, modulation="edges")
    friction = np.array([3.0, -0.6, 0.0, 0.0, 0.0, 0.0])  # sliding +y: friction opposes the motion
    sliding = SearchController(cfg).command(ALONG_WALL, friction, SURFACE, FAR)
    assert sliding[0] <= 0.0 and sliding[1] == pytest.approx(cfg.max_speed)  # stays on the wall
    lifting = SearchController(ControllerConfig(hold_contact=True, modulation="tangential")).command(
        ALONG_WALL, friction, SURFACE, FAR)
    assert lifting[0] > 0.0  # the same friction lifts a "tangential" plug off the wall
    edge = np.array([3.0, -5.0, 0.0, 0.0, 0.0, 0.0])
    climbing = SearchController(cfg).command(ALONG_WALL, edge, SURFACE | int(ContactFeature.EDGE_POS_Y), FAR)
    assert climbing[0] == pytest.approx(cfg.max_speed) and abs(climbing[1]) < 1e-12  # a quarter turn: over it
    with pytest.raises(ValueError, match="modulation"):
        ControllerConfig(modulation="edge")
