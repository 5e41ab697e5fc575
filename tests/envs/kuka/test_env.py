"""The dm_control environments: observation contract, registry, bad input, determinism, instability."""
import dm_env
import numpy as np
import pytest

from pbdpomdp.envs.kuka import ENV_NAMES, OBSERVATION_KEYS, ImpedanceGains, make_env
from pbdpomdp.world import feature_from_wrench

SHAPES = {"velocity": (3,), "angular_velocity": (3,), "wrench": (6,), "true_position": (3,)}


@pytest.fixture(scope="module", params=ENV_NAMES)
def env(request):
    return make_env(request.param, socket="A", seed=0)


def test_registry_names():
    assert set(ENV_NAMES) == {"kuka-socket", "handheld-socket"}
    with pytest.raises(ValueError, match="unknown environment name 'kuka'"):
        make_env("kuka")


def _check_observation(obs):
    assert tuple(obs) == OBSERVATION_KEYS
    for key, shape in SHAPES.items():
        assert isinstance(obs[key], np.ndarray) and obs[key].shape == shape and obs[key].dtype == np.float64
        assert np.all(np.isfinite(obs[key]))
    assert isinstance(obs["feature"], int) and 0 <= obs["feature"] <= 31
    assert obs["feature"] == feature_from_wrench(obs["wrench"])
    assert isinstance(obs["socket_edge"], bool) and isinstance(obs["connected"], bool)
    assert isinstance(obs["time"], float)


def test_observation_contract(env):
    ts = env.reset()
    assert ts.step_type == dm_env.StepType.FIRST
    _check_observation(ts.observation)
    assert ts.observation["time"] == 0.0
    spec = env.observation_spec()
    assert tuple(spec) == OBSERVATION_KEYS
    for _ in range(3):
        ts = env.step(np.array([0.0, 0.0, 0.01]))  # (3,) command
        _check_observation(ts.observation)
    ts = env.step(np.array([0.0, 0.0, 0.01, 0.0, 0.0, 0.05]))  # (6,) command
    _check_observation(ts.observation)
    assert ts.observation["time"] == pytest.approx(0.04)
    assert ts.reward == 0.0 and ts.discount == 1.0
    assert env.action_spec().shape == (6,)
    np.testing.assert_allclose(ts.observation["true_position"], env.physics.plug_position())


def test_measured_velocity_tracks_the_command(env):
    env.reset()
    velocities = [env.step(np.array([0.0, 0.01, 0.0])).observation["velocity"] for _ in range(60)]
    np.testing.assert_allclose(np.mean(velocities[30:], axis=0), [0.0, 0.01, 0.0], atol=1e-3)


@pytest.mark.parametrize("action", [[np.nan, 0, 0], [0, 0, np.inf, 0, 0, 0], [0.0, 0.0], np.zeros((2, 3))])
def test_bad_actions_raise(env, action):
    env.reset()
    with pytest.raises(ValueError, match="action"):
        env.step(np.array(action, dtype=float))


def test_bad_construction_arguments(tmp_path):
    with pytest.raises(ValueError, match="socket"):
        make_env("kuka-socket", socket="D")
    with pytest.raises(FileNotFoundError, match="missing.xml"):
        make_env("kuka-socket", model_path=tmp_path / "missing.xml")
    broken = tmp_path / "broken.xml"
    broken.write_text("<mujoco><worldbody><body><geom type='box'/></worldbody></mujoco>")
    with pytest.raises(ValueError, match="broken.xml"):
        make_env("kuka-socket", model_path=broken)
    no_sensor = tmp_path / "no_sensor.xml"
    no_sensor.write_text("<mujoco><worldbody><geom type='sphere' size='0.1'/></worldbody></mujoco>")
    with pytest.raises(ValueError, match="no_sensor.xml"):
        make_env("kuka-socket", model_path=no_sensor)
    with pytest.raises(ValueError, match="start"):
        make_env("kuka-socket", start=[0.0, np.nan, 0.0])
    env = make_env("kuka-socket", start=[-0.01, 0.0, 0.0])  # inside the wall
    with pytest.raises(ValueError, match="start"):
        env.reset()
    env = make_env("kuka-socket", socket="C", start=[0.01, -0.058, 0.0])  # the plug's body inside socket C
    with pytest.raises(ValueError, match="housing"):
        env.reset()


def _rollout(seed, name="kuka-socket", steps=40):
    env = make_env(name, socket="B", seed=seed, start=[0.04, -0.06, 0.02], start_jitter=0.005)
    obs = [env.reset().observation]
    for k in range(steps):
        obs.append(env.step(np.array([-0.02, 0.005 * np.sin(k / 5), 0.0])).observation)
    return obs


@pytest.mark.parametrize("name", ENV_NAMES)
def test_seeded_determinism(name):
    a, b, c = _rollout(7, name), _rollout(7, name), _rollout(8, name)
    for oa, ob in zip(a, b):
        for key in OBSERVATION_KEYS:
            np.testing.assert_array_equal(oa[key], ob[key])
    assert not np.array_equal(a[-1]["wrench"], c[-1]["wrench"])
    assert not np.array_equal(a[0]["true_position"], c[0]["true_position"])  # start jitter


def test_an_unstable_simulation_ends_the_episode_marked_failed():
    # explicit damping far beyond what a 1 ms step can integrate: the arm diverges
    gains = ImpedanceGains(damping=(1e6, 1e6, 1e6, 500.0, 500.0, 500.0))
    env = make_env("kuka-socket", seed=0, gains=gains)
    env.reset()
    ts = env.step(np.array([0.0, 0.01, 0.0]))
    for _ in range(100):
        if ts.last():
            break
        ts = env.step(np.array([0.0, 0.01, 0.0]))
    assert ts.last() and ts.discount == 0.0 and ts.reward == 0.0
    assert env.failed and env.failure_reason
    assert not ts.observation["connected"]
    _check_observation(ts.observation)
    env.reset()
    assert not env.failed


def test_moved_socket_moves_the_robot_with_it():
    from pbdpomdp.world import World
    world = World.default("A").with_socket_at(0.25, 0.1)
    env = make_env("kuka-socket", world=world, seed=0)
    ts = env.reset()
    np.testing.assert_allclose(ts.observation["true_position"], world.socket_position + [0.03, -0.08, 0.0], atol=5e-4)
    env.reset(start=world.socket_position + [world.socket_face_x + 0.01, 0.0, 0.0])
    for _ in range(200):
        ts = env.step(np.array([-0.01, 0.0, 0.0]))
        if ts.last():
            break
    assert ts.observation["connected"]


def test_termination_modes_and_start_region():
    env = make_env("handheld-socket", socket="C", seed=3, termination="search", max_steps=300,
                   start_region=([0.06, -0.005, -0.005], [0.07, 0.005, 0.005]))
    ts = env.reset()
    start = ts.observation["true_position"]
    assert 0.06 - 1e-3 < start[0] < 0.07 + 1e-3 and np.all(np.abs(start[1:]) < 0.006)
    steps = 0
    while not ts.last():
        ts = env.step(np.array([-0.02, 0.0, 0.0]))
        steps += 1
    assert ts.observation["socket_edge"] and ts.discount == 0.0 and not ts.observation["connected"]
    env = make_env("handheld-socket", socket="C", seed=3, termination="budget", max_steps=30)
    env.reset()
    for _ in range(29):
        assert not env.step(np.zeros(3)).last()
    ts = env.step(np.zeros(3))
    assert ts.last() and ts.discount == 1.0  # truncated by the budget
    with pytest.raises(ValueError, match="termination"):
        make_env("kuka-socket", termination="never")
    with pytest.raises(ValueError, match="socket_position"):
        make_env("kuka-socket", socket_position=(0.1,))
