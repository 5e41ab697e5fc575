"""One conformance test over every registered environment (ARCHITECTURE house rule 10).

Each environment is a dm_env.Environment whose time steps carry what a SearchAgent reads (velocity,
wrench, feature, time), finite, and that replays exactly for a seed. The MuJoCo worlds are slow to
step, so every episode here is a few steps long.
"""
import dm_env
import numpy as np
import pytest

from pbdpomdp.envs import registry

#: The observation keys SearchAgent.act reads, with their shapes (feature: an int code 0..31).
AGENT_KEYS = {"velocity": (3,), "wrench": (6,), "feature": (), "time": ()}
STEPS = 6


def actions(env):
    """A zero command, then a slow push toward the wall (-x), padded to the environment's action shape."""
    shape = env.action_spec().shape
    push = np.zeros(shape)
    push[0] = -0.02
    return [np.zeros(shape)] + [push] * (STEPS - 1)


def episode(name, seed):
    env = registry.make(name, seed=seed)
    steps = [env.reset()]
    for action in actions(env):
        steps.append(env.step(action))
    return env, steps


def check_observation(observation):
    for key, shape in AGENT_KEYS.items():
        assert key in observation, key
        value = np.asarray(observation[key])
        assert value.shape == shape, key
        assert np.all(np.isfinite(value.astype(float))), key
    assert 0 <= int(observation["feature"]) <= 31


def test_registry_names_and_refusals():
    assert {"search", "kuka-socket", "handheld-socket"} <= set(registry.names())
    assert list(registry.names()) == sorted(registry.names())
    with pytest.raises(ValueError, match="unknown environment name 'nowhere'; known: .*search"):
        registry.make("nowhere")
    with pytest.raises(ValueError, match="already registered"):
        registry.register("search", lambda **options: None)
    with pytest.raises(ValueError, match="callable"):
        registry.register("not-callable", 3)


@pytest.mark.parametrize("name", registry.names())
def test_environment_conformance(name):
    env, steps = episode(name, seed=5)
    assert isinstance(env, dm_env.Environment)
    assert steps[0].step_type == dm_env.StepType.FIRST
    assert all(step.step_type == dm_env.StepType.MID for step in steps[1:])
    for step in steps:
        check_observation(step.observation)
    for step in steps[1:]:
        assert np.isfinite(step.reward) and np.isfinite(step.discount)
    times = [float(step.observation["time"]) for step in steps]
    assert np.all(np.diff(times) > 0)  # time moves forward by one control step each step

    # Seeded determinism: the same seed replays the same episode exactly.
    _, again = episode(name, seed=5)
    for a, b in zip(steps, again):
        assert a.step_type == b.step_type and a.reward == b.reward
        for key in AGENT_KEYS:
            np.testing.assert_array_equal(a.observation[key], b.observation[key])
