"""The compiled rollout loop (pbdpomdp.studies.common.search_loop) against search_rollout's Python loop, float for float.

``search_rollout(params, rng)`` takes the compiled loop for the studies' configurations and the
Python loop with ``params["fast"] = False`` (the reference). Every float of every result must be equal
(no tolerance), and the objects must be left in the same state (the filter's masses, offset, pressed
state and cached belief, the agent's belief and direction, the policy's state and generator, the
world's state and noise), over each policy kind, exp1 and exp2 conditions, a moved socket, budget
exhaustion, the socket found, the filter's recoveries and recorded rollouts; configurations it does
not take go the Python way.
"""
import dataclasses
import math

import numpy as np
import pytest

from pbdpomdp.envs.search import SearchEnv
from pbdpomdp.estimation import ACTIVE_THRESHOLD, PointMassFilter
from pbdpomdp.estimation.models import MotionModel
from pbdpomdp.policy.baselines import GreedyPolicy
from pbdpomdp.policy.registry import make as make_policy
from pbdpomdp.policy.control import ControllerConfig, SearchAgent, SearchController
from pbdpomdp.studies import exp1, exp2
from pbdpomdp.studies.common import search_loop
from pbdpomdp.studies.common.search import Condition, RolloutSettings, search_grid, search_rollout, start
from pbdpomdp.world import World
from tests.policy.test_rollout_fast_path import toy_gmm  # noqa: E402

SETTINGS = RolloutSettings(max_steps=1500)


def equal(a, b, where="result"):
    """Every float of ``a`` equal to ``b``'s (NaN to NaN), the same structure and types."""
    assert type(a) is type(b), f"{where}: {type(a).__name__} != {type(b).__name__}"
    if isinstance(a, dict):
        assert list(a) == list(b), f"{where}: keys {list(a)} != {list(b)}"
        for key in a:
            equal(a[key], b[key], f"{where}[{key!r}]")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), f"{where}: length {len(a)} != {len(b)}"
        for i, (x, y) in enumerate(zip(a, b)):
            equal(x, y, f"{where}[{i}]")
    elif isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and a.shape == b.shape, f"{where}: {a.dtype}{a.shape} != {b.dtype}{b.shape}"
        assert np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), f"{where}: arrays differ"
    elif isinstance(a, float):
        assert a == b or (math.isnan(a) and math.isnan(b)), f"{where}: {a!r} != {b!r}"
    else:
        assert a == b, f"{where}: {a!r} != {b!r}"


@pytest.fixture
def captured(monkeypatch):
    """The SearchEnv and SearchAgent of each search_rollout call, in call order."""
    objects = []
    env_reset, agent_reset = SearchEnv.reset, SearchAgent.reset

    def capture_env(self, **kwargs):
        objects.append(self)
        return env_reset(self, **kwargs)

    def capture_agent(self, prior, rng):
        objects.append(self)
        return agent_reset(self, prior, rng)

    monkeypatch.setattr(SearchEnv, "reset", capture_env)
    monkeypatch.setattr(SearchAgent, "reset", capture_agent)
    return objects


def state(env, agent) -> dict:
    """What a rollout leaves in its objects (the floats a further step would start from)."""
    filt, policy = agent.filter, agent.policy
    out = {
        "pdfs": filt._pdfs.copy(), "bbox": filt.bbox_.copy(), "offset": filt._offset.copy(),
        "pressed": filt._pressed.copy(), "scalars": filt._scal.copy(), "flags": filt._flags.copy(),
        "cache": filt._cache.copy(), "recoveries": filt.recoveries_,
        "belief": agent.belief_.as_vector(), "belief_mean": agent.belief_.mean.copy(),
        "belief_covariance": agent.belief_.covariance.copy(), "direction": agent.direction_.copy(),
        "current": agent._current.copy(), "socket_belief": agent.socket_belief_.copy(), "agent_steps": agent.steps_,
        "last_time": agent._last_time, "touched": agent.controller.touched_,
        "env_state": env._state.copy(), "env_out": env._out.copy(), "env_noise": env._noise.copy(), "row": env._row,
        "env_steps": env._steps, "needs_reset": env._needs_reset, "env_rng": env._rng.bit_generator.state,
    }
    for name in ("phase_", "mode_switches_", "_perturbation"):
        if hasattr(policy, name):
            out[name] = getattr(policy, name)
    if getattr(policy, "_rng", None) is not None:
        out["policy_rng"] = policy._rng.bit_generator.state
    return out


def both(policy, condition, seed, captured, settings=SETTINGS, **params):
    """search_rollout's fast and generic results (checked equal, with the objects' states); the fast one."""
    results, states = [], []
    for fast in (True, False):
        captured.clear()
        results.append(search_rollout({"policy": policy, "condition": condition, "settings": settings, "fast": fast,
                                       **params}, np.random.default_rng(seed)))
        agent, env = captured  # search_rollout resets the agent first
        states.append(state(env, agent))
    equal(results[0], results[1])
    equal(states[0], states[1], "state")
    return results[0]


EXP1 = exp1.conditions()
MOVED = Condition("Moved", start(0.15), socket_position=(0.25, 0.15))


@pytest.mark.parametrize("condition", [EXP1[0], EXP1[2], MOVED], ids=lambda c: c.name)
@pytest.mark.parametrize("name", ["greedy", "spiral"])
def test_baselines_on_exp1_and_a_moved_socket(name, condition, captured):
    result = both(make_policy(name), condition, 3, captured)
    assert result["steps"] > 1024  # past the world's first noise block


@pytest.mark.parametrize("threshold", [None, 0.9], ids=["gmm", "gmm-switching"])
def test_gmm_policies_with_new_modes(threshold, captured):
    policy = toy_gmm(threshold=threshold)
    for i, condition in enumerate((EXP1[1], MOVED)):
        both(policy, condition, 10 + i, captured)
        if threshold is not None:
            assert policy.mode_switches_ > 50  # the kernel handed the new modes to the policy's generator


def test_exp2_believed_starts(captured):
    for i, condition in enumerate(exp2.conditions()):
        both(make_policy("greedy" if i == 0 else "spiral"), condition, 20 + i, captured)


def test_socket_found_and_budget_exhausted(captured):
    found = both(make_policy("greedy"), EXP1[0], 1, captured, RolloutSettings(max_steps=3000))
    assert found["success"] and found["steps"] < 3000 and found["first_contact"] is not None
    short = both(make_policy("greedy"), EXP1[0], 1, captured, RolloutSettings(max_steps=700, path_stride=7))
    assert not short["success"] and short["steps"] == 700 and short["first_contact"] is None


def test_recoveries_of_a_prior_that_misses_the_plug(captured):
    # 3 cm from the wall below a prior box: the first contact is explained by no cell holding mass.
    condition = Condition("Missed", (0.03, 0.1, 0.0), (0.1, 0.1, 0.0), (0.2, 0.2, 0.1))
    for name in ("spiral", "greedy"):
        result = both(make_policy(name), condition, 5, captured, RolloutSettings(max_steps=2500))
        assert result["recoveries"] > 0 and result["success"]


def test_recorded_noisy_greedy_from_random_starts(captured):
    condition = dataclasses.replace(EXP1[0], name="start-region", start=None)
    for seed in (0, 1):
        result = both(make_policy("noisy-greedy"), condition, seed, captured, record=True)
        recording = result["recording"]
        assert len(recording["time"]) == result["steps"] + 1 and recording["wrench"].shape == (result["steps"] + 1, 6)


def test_other_controller_options(captured):
    for i, settings in enumerate((dataclasses.replace(SETTINGS, modulation="direction", hold_contact=False),
                                  dataclasses.replace(SETTINGS, modulation="tangential"))):
        both(make_policy("greedy"), EXP1[0], 30 + i, captured, settings)


def agent_for(policy, filt=None, controller=None):
    world = World(socket="A")
    filt = filt or PointMassFilter(world, search_grid(), active_threshold=ACTIVE_THRESHOLD)
    agent = SearchAgent(filt, policy, controller or SearchController(), world)
    agent.reset(EXP1[0].prior, np.random.default_rng(0))
    env = SearchEnv()
    return env, agent


class StubbornGreedy(GreedyPolicy):
    """A Greedy with a direction of its own: no longer described by Greedy's kernel."""

    def _direction(self, b, current):
        return super()._direction(b, current)


class NoisyMotion(MotionModel):
    """A motion model whose variance is not q·distance (no kernel form)."""

    def variance(self, displacement):
        return 2.0 * super().variance(displacement)


def test_the_kernel_rule_decides_which_loop_runs(captured, monkeypatch):
    world = World(socket="A")
    env, agent = agent_for(make_policy("greedy"))
    assert env.kernel() is None  # a world not reset
    env.reset()
    assert env.kernel() is not None and agent.kernels() is not None
    # Every option of the filter and the controller is in their kernels: these run compiled.
    comply = SearchController(ControllerConfig(over_limit="comply", tangent_floor=0.3, lift_priority=True))
    for env, agent in (agent_for(make_policy("greedy"), PointMassFilter(world, search_grid(), entropy="exact")),
                       agent_for(make_policy("greedy"), controller=comply)):
        assert agent.kernels() is not None
    for env, agent in (agent_for(make_policy("random")), agent_for(StubbornGreedy()),
                       agent_for(make_policy("greedy"), PointMassFilter(world, search_grid(), motion=NoisyMotion()))):
        assert agent.kernels() is None
    calls = []
    monkeypatch.setattr(search_loop, "steps", lambda *args: calls.append(args) or pytest.fail("compiled loop taken"))
    for policy in (make_policy("random"), StubbornGreedy()):
        result = search_rollout({"policy": policy, "condition": EXP1[0], "settings": RolloutSettings(max_steps=200)},
                                np.random.default_rng(0))
        assert result["steps"] == 200
    assert not calls


def test_options_outside_the_studies_defaults_agree_too(captured):
    """The exact entropy and the complying controller, through both loops (the same kernels)."""
    world = World(socket="A")
    for filt, controller in ((PointMassFilter(world, search_grid(), entropy="exact", active_threshold=ACTIVE_THRESHOLD),
                              None),
                             (None, SearchController(ControllerConfig(over_limit="comply", tangent_floor=0.3,
                                                                      lift_priority=True, force_limit=3.5)))):
        outcomes = []
        for fast in (True, False):
            env, agent = agent_for(make_policy("greedy"), filt, controller)
            step = env.reset(start=np.array(EXP1[0].start))
            if fast:
                outcomes.append(search_loop.run(env, agent, step, 10, None))
            else:
                steps = 0
                while not step.last():
                    step = env.step(agent.act(step.observation))
                    steps += 1
                outcomes.append({"steps": steps, "final": env._state[0:3].tolist(),
                                 "belief": agent.belief_.as_vector().tolist()})
        fast, python = outcomes
        assert fast["steps"] == python["steps"] > 100
        assert fast["path"][-1] == python["final"] and fast["final_belief"] == python["belief"]


def test_an_observation_the_agent_rejects_raises_as_it_does():
    env, agent = agent_for(make_policy("greedy"))
    step = env.reset()
    env._out[7] = np.nan  # the measured velocity
    with pytest.raises(ValueError, match="finite"):
        agent.act(step.observation | {"velocity": env._out[6:9].copy()})
    with pytest.raises(ValueError, match="finite"):
        search_loop.run(env, agent, step, 10, None)
