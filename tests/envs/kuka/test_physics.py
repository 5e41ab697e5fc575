"""Physics that can be trusted (issue 7): force regulation, holding still, no tunnelling, insertion."""
import numpy as np
import pytest

from pbdpomdp.envs.kuka import HybridForceConfig, make_env
from pbdpomdp.world import PLUG_TIPS, feature_from_wrench

ENVS = ["kuka-socket", "handheld-socket"]


def _run(env, command, steps):
    ts = None
    for _ in range(steps):
        ts = env.step(np.asarray(command, dtype=float))
        if ts.last():
            break
    return ts


@pytest.mark.parametrize("name", ENVS)
def test_pressed_on_the_wall_the_sensed_normal_force_settles_at_3_newtons(name):
    env = make_env(name, socket="A", seed=0, start=[0.02, -0.12, 0.05])
    env.reset()
    _run(env, [-0.02, 0.0, 0.0], 200)  # reach the wall; the hybrid law then holds x
    forces = [env.step(np.array([-0.02, 0.0, 0.0])).observation["wrench"] for _ in range(100)]
    forces = np.array(forces)
    assert abs(forces[:, 0].mean() - 3.0) < 0.3
    assert np.all(np.abs(forces[-20:, 0] - 3.0) < 0.3)
    assert np.all(np.abs(forces[-20:, 1:3]) < 0.3)  # no lateral force when only pressing
    assert env.step(np.zeros(3)).observation["feature"] == 1  # SURFACE, as h(phi) must read it
    assert not env.failed


def test_force_is_held_while_sliding_along_the_wall():
    env = make_env("kuka-socket", socket="A", seed=1, start=[0.02, -0.15, 0.0])
    env.reset()
    _run(env, [-0.02, 0.0, 0.0], 150)
    forces = np.array([env.step(np.array([0.0, 0.01, 0.0])).observation["wrench"] for _ in range(150)])[50:]
    assert abs(forces[:, 0].mean() - 3.0) < 0.3
    assert forces[:, 0].std() < 0.5
    # kinetic friction (mu = 0.2 at 3 N: 0.6 N, below the 1 N edge threshold of h(phi)) opposes +y motion
    assert -0.9 < forces[:, 1].mean() < -0.35
    assert np.all(np.array([feature_from_wrench(f) for f in forces]) == 1)  # sliding reads as SURFACE only


def test_arm_holds_still_under_gravity_compensation():
    env = make_env("kuka-socket", socket="A", seed=2, start=[0.05, -0.1, 0.08])
    first = env.reset().observation["true_position"]
    speeds, positions = [], []
    for _ in range(200):  # 2 s, no command
        ts = env.step(np.zeros(6))
        positions.append(ts.observation["true_position"])
        speeds.append(np.linalg.norm(env.physics.step_twist_[:3]))
    # under 1 mm: the arm settles from the reset under its impedance (0.4-0.55 mm with the authors'
    # 0.18 m holder), then stays
    assert np.max(np.linalg.norm(np.array(positions) - first, axis=1)) < 1e-3
    assert max(speeds[-50:]) < 1e-3
    q = env.physics.data.qpos[:7]
    assert np.all(np.abs(env.physics.data.ctrl) <= env.physics.model.actuator_ctrlrange[:, 1] + 1e-9)
    assert not env.physics.saturated_ and np.all(np.isfinite(q))


def _tip_depths(env):
    """Largest depth (m) of any pin tip inside any solid box of the World."""
    tips = env.physics.tip_positions()
    depth = 0.0
    for box in env.world.solids:
        inside = np.all((tips > box.lower) & (tips < box.upper), axis=1)
        for tip in tips[inside]:
            depth = max(depth, float(np.min(np.minimum(tip - box.lower, box.upper - tip))))
    return depth


@pytest.mark.parametrize("socket", ["A", "C"])
def test_no_pin_passes_through_a_solid(socket):
    # pure impedance (no force law): the reference dives 2 cm into the wall and the socket, pulling
    # with up to K * leash = 16 N; then sweep sideways into the socket's body
    env = make_env("kuka-socket", socket=socket, seed=3, hybrid=HybridForceConfig(enabled=False, stop_force=100.0),
                   start=[0.06, -0.09, 0.0])
    env.reset()
    worst = 0.0
    for command in ([-0.05, 0.0, 0.0],) * 120 + ([0.0, 0.03, 0.0],) * 150 + ([0.0, 0.0, 0.03],) * 60:
        env.step(np.array(command))
        worst = max(worst, _tip_depths(env))
    assert not env.failed
    assert np.linalg.norm(env.physics.step_wrench_[:3]) > 5.0  # it really pushed
    assert worst < 1e-3  # contact compliance only (about 0.1 mm), never through


@pytest.mark.parametrize("name", ENVS)
@pytest.mark.parametrize("socket", ["A", "B", "C"])
def test_an_aligned_plug_pushed_straight_inserts(name, socket):
    env = make_env(name, socket=socket, seed=4)
    world = env.world
    env.reset(start=[world.socket_face_x + 0.01, 0.0, 0.0])
    ts = _run(env, [-0.01, 0.0, 0.0], 300)
    assert ts.last() and ts.observation["connected"] and ts.reward == 100.0 and ts.discount == 0.0
    tips = env.physics.tip_positions()
    assert np.all(tips[:, 0] < world.socket_face_x - 0.002)
    assert not env.failed


@pytest.mark.parametrize("offset", [[0.0, 0.0, 0.001], [0.0, -0.001, 0.0], [0.0, 0.0009, -0.0009]])
@pytest.mark.parametrize("socket", ["A", "C"])
def test_a_plug_misaligned_by_more_than_the_clearance_does_not_insert(socket, offset):
    env = make_env("kuka-socket", socket=socket, seed=5)
    world = env.world
    clearance = env.physics.model_config.clearance
    assert np.linalg.norm(offset) > 1.4 * clearance
    env.reset(start=np.array([world.socket_face_x + 0.01, 0.0, 0.0]) + offset)
    ts = _run(env, [-0.01, 0.0, 0.0], 250)
    assert not ts.observation["connected"]
    tips = env.physics.tip_positions()
    assert np.all(tips[:, 0] > world.socket_face_x - 5e-4)  # resting on the face, pins out
    assert abs(ts.observation["wrench"][0] - 3.0) < 0.3
    assert ts.observation["socket_edge"]


def test_tips_follow_the_plug_frame():
    env = make_env("handheld-socket", socket="B", seed=6)
    env.reset(start=[0.05, 0.02, -0.03])
    np.testing.assert_allclose(env.physics.tip_positions(), np.array([0.05, 0.02, -0.03]) + PLUG_TIPS, atol=2e-4)


def _push_into_socket_side(stop_force):
    env = make_env("kuka-socket", socket="C", seed=7, start=[0.02, -0.065, 0.0],
                   hybrid=HybridForceConfig(stop_force=stop_force))
    env.reset()
    _run(env, [-0.02, 0.0, 0.0], 150)
    norms = []
    for _ in range(300):  # 3 s at 1 cm/s into socket C's -y side
        ts = env.step(np.array([0.0, 0.01, 0.0]))
        norms.append(np.linalg.norm(ts.observation["wrench"][:3]))
    return env, np.array(norms), ts


def test_motion_stops_above_8_newtons():
    env, norms, ts = _push_into_socket_side(8.0)
    assert ts.observation["socket_edge"] and ts.observation["feature"] & 2  # EDGE_POS_Y
    assert 7.5 < norms[-30:].mean() < 8.5  # |F| held at the stop threshold (3 N normal + lateral)
    assert norms.max() < 9.5
    _, unlimited, _ = _push_into_socket_side(100.0)
    assert unlimited[-30:].mean() > 12.0  # without the stop the 2 cm leash alone bounds it near 16 N


def test_commanded_angular_velocity_rotates_the_plug():
    env = make_env("kuka-socket", socket="A", seed=8)
    env.reset()
    start = env.physics.plug_rotation()
    measured = [env.step(np.array([0.0, 0.0, 0.0, 0.1, 0.0, 0.0])).observation["angular_velocity"] for _ in range(100)]
    np.testing.assert_allclose(np.mean(measured[50:], axis=0), [0.1, 0.0, 0.0], atol=0.01)
    relative = env.physics.plug_rotation() @ start.T
    angle = np.arctan2(relative[2, 1], relative[1, 1])
    assert abs(angle - 0.1) < 0.015  # 1 s at 0.1 rad/s about +x


def test_a_modulated_command_climbs_onto_socket_c():
    # the policy layer's force modulation (Eq. 4.5.4) turns the direction out of the wall when an edge
    # pushes back; the hybrid law lets such a command lift the plug, and holds 3 N on the face above
    env = make_env("kuka-socket", socket="C", seed=9, start=[0.02, -0.065, 0.0])
    env.reset()
    _run(env, [-0.02, 0.0, 0.0], 150)
    ts = None
    for _ in range(550):
        wrench = env.physics.step_wrench_
        climbing = -wrench[1] > 1.0  # an obstacle on the +y side
        command = [0.02, 0.001, 0.0] if climbing else [-0.01, 0.01, 0.0]
        ts = env.step(np.array(command))
    ts = _run(env, [-0.01, 0.0, 0.0], 50)  # settle on the face above
    world = env.world
    position = ts.observation["true_position"]
    assert abs(position[0] - world.socket_face_x) < 1e-3  # resting on socket C's face, 5 cm proud
    assert abs(ts.observation["wrench"][0] - 3.0) < 0.5


def _round_env(socket, seed):
    from pbdpomdp.envs.kuka import ModelConfig

    return make_env("kuka-socket", socket=socket, seed=seed, model_config=ModelConfig(pin_tip="round"))


@pytest.mark.parametrize("socket", ["A", "C"])
def test_rounded_pins_pushed_straight_slide_off_the_rim_into_the_holes(socket):
    # 1.5 mm off in z (three times the clearance): the domed ends rest on the holes' rims, whose
    # slope pushes them onto the axis; the flat pins of the test above stay on the face
    env = _round_env(socket, 10)
    world = env.world
    env.reset(start=[world.socket_face_x + 0.01, 0.0, 0.0015])
    ts = _run(env, [-0.01, 0.0, 0.0], 300)
    assert ts.last() and ts.observation["connected"] and not env.failed


@pytest.mark.parametrize("offset", [[0.0, 0.0, 0.003], [0.0, -0.003, 0.0]])
def test_rounded_pins_beyond_the_holes_rims_rest_on_the_face(offset):
    # the domes' poles 3 mm off the holes' axes (beyond the 2.5 mm rim): nothing leads them in
    env = _round_env("C", 11)
    world = env.world
    env.reset(start=np.array([world.socket_face_x + 0.01, 0.0, 0.0]) + offset)
    ts = _run(env, [-0.01, 0.0, 0.0], 250)
    assert not ts.observation["connected"]
    assert np.all(env.physics.tip_positions()[:, 0] > world.socket_face_x - 5e-4)
    assert abs(ts.observation["wrench"][0] - 3.0) < 0.3


@pytest.mark.parametrize("pin_tip, connects", [("flat", False), ("round", True)])
def test_pins_pressed_at_3_newtons_drop_into_holes_they_slide_across(pin_tip, connects):
    # sliding along +y over the holes 1.5 mm above their axes: domed pins drop in, flat ones pass over
    from pbdpomdp.envs.kuka import ModelConfig

    env = make_env("kuka-socket", socket="C", seed=12, model_config=ModelConfig(pin_tip=pin_tip), time_limit=4.0)
    world = env.world
    env.reset(start=[world.socket_face_x + 0.004, -0.008, 0.0015])
    _run(env, [-0.005, 0.0, 0.0], 80)  # onto the face; the force law then holds 3 N
    ts = _run(env, [-0.005, 0.01, 0.0], 300)
    assert bool(ts.observation["connected"]) == connects and not env.failed
