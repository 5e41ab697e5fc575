"""The generated MJCF: kinematics on the LWR4's DH parameters, limits, sockets with holes, load errors."""
import math

import mujoco
import numpy as np
import pytest

from pbdpomdp.envs.kuka.model import (DH_ALPHA, DH_D, JOINT_LIMITS, TORQUE_LIMITS, ModelConfig, build_mjcf,
                                      hole_face_boxes, load_model)
from pbdpomdp.world import HOLE_RADIUS, Box, World


def _dh_forward(q):
    """Standard DH: T = prod Rz(q_i) Tz(d_i) Rx(alpha_i)."""
    transform = np.eye(4)
    for angle, d, alpha in zip(q, DH_D, DH_ALPHA):
        c, s = math.cos(angle), math.sin(angle)
        ca, sa = math.cos(alpha), math.sin(alpha)
        step = np.array([[c, -s * ca, s * sa, 0.0], [s, c * ca, -c * sa, 0.0], [0.0, sa, ca, d], [0, 0, 0, 1.0]])
        transform = transform @ step
    return transform


def test_arm_follows_the_dh_kinematics():
    config = ModelConfig()
    world = World.default("A").with_socket_at(0.2, -0.05)
    model = load_model(build_mjcf(world, "arm", config))
    data = mujoco.MjData(model)
    rng = np.random.default_rng(3)
    link7 = model.body("link7").id
    for _ in range(5):
        q = rng.uniform(-1, 1, 7) * np.asarray(JOINT_LIMITS) * 0.8
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        flange = data.xpos[link7] + data.xmat[link7].reshape(3, 3) @ np.array([0, 0, DH_D[6]])
        expected = _dh_forward(q)
        np.testing.assert_allclose(flange, world.socket_position + np.asarray(config.base_offset) + expected[:3, 3], atol=1e-9)
        np.testing.assert_allclose(data.xmat[link7].reshape(3, 3), expected[:3, :3], atol=1e-9)


def test_limits_masses_and_options():
    model = load_model(build_mjcf("B"))
    np.testing.assert_allclose(model.jnt_range[:, 1], JOINT_LIMITS, rtol=1e-6)
    np.testing.assert_allclose(model.actuator_ctrlrange[:, 1], TORQUE_LIMITS)
    assert np.all(model.dof_armature > 0) and np.all(model.dof_damping > 0)
    assert 14.0 < model.body_subtreemass[model.body("base").id] < 19.0
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    assert model.opt.timestep == pytest.approx(0.001)
    colliding = model.geom_contype > 0
    assert np.all(model.geom_margin[colliding] == 0) and np.all(model.geom_gap[colliding] == 0)


@pytest.mark.parametrize("socket", ["A", "B", "C"])
def test_hole_face_leaves_the_holes_open(socket):
    world = World.default(socket)
    boxes, bottoms = hole_face_boxes(world, 0.010)
    assert np.all(bottoms < world.socket_face_x)
    for hole in world.holes:
        inside_hole = hole[1:] + np.array([[0, 0], [0.9, 0], [-0.9, 0], [0, 0.9], [0, -0.9]]) * HOLE_RADIUS
        outside = hole[1:] + np.array([[1.2, 0], [-1.2, 0], [0, 1.2], [0, -1.2]]) * HOLE_RADIUS
        x = world.socket_face_x - 0.002
        for lo, hi in boxes:
            for yz in inside_hole:
                assert not np.all((np.r_[x, yz] > lo) & (np.r_[x, yz] < hi)), "a box covers a hole"
        covered = [any(np.all((np.r_[x, yz] > lo) & (np.r_[x, yz] < hi)) for lo, hi in boxes) for yz in outside]
        assert all(covered), "the face around a hole must be solid"


@pytest.mark.parametrize("mode", ["arm", "handheld"])
@pytest.mark.parametrize("socket", ["A", "B", "C"])
def test_every_variant_compiles_with_the_sensor(socket, mode):
    model = load_model(build_mjcf(socket, mode))
    assert model.sensor("ft_force").dim[0] == 3 and model.sensor("ft_torque").dim[0] == 3
    assert model.nv == (7 if mode == "arm" else 6)


def test_bad_inputs_raise_value_errors():
    with pytest.raises(ValueError, match="socket"):
        build_mjcf("D")
    with pytest.raises(ValueError, match="mode"):
        build_mjcf("A", mode="robot")
    with pytest.raises(ValueError, match="my_model.xml"):
        load_model("<mujoco><worldbody><geom type='nonsense'/></worldbody></mujoco>", "my_model.xml")
    with pytest.raises(ValueError, match="pin_radius"):
        ModelConfig(pin_radius=0.003)


@pytest.mark.parametrize("socket", ["A", "B", "C"])
def test_the_scene_is_written_from_the_worlds_solids(socket):
    """Every solid of the world's socket is in the MJCF as it is: a box geom of its size, or a convex
    mesh with its corners; the carrier of the holes is cut around them instead."""
    world = World.default(socket)
    model = load_model(build_mjcf(world))
    for i, solid in enumerate(world.socket_solids):
        if solid is world.hole_carrier:
            continue
        g = model.geom(f"socket_part{i}").id
        if isinstance(solid, Box):
            np.testing.assert_allclose(model.geom_size[g], solid.size / 2, atol=1e-6)
            np.testing.assert_allclose(model.geom_pos[g], solid.centre, atol=1e-6)
        else:
            mesh = model.geom_dataid[g]
            start, count = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
            # MuJoCo stores mesh vertices about the mesh's centre of mass; compare in world coordinates
            verts = model.mesh_vert[start:start + count].astype(float)
            rot = np.empty(9)
            mujoco.mju_quat2Mat(rot, model.geom_quat[g])
            world_verts = verts @ rot.reshape(3, 3).T + model.geom_pos[g]
            expected = solid.vertices()
            assert count == len(expected)
            distances = np.linalg.norm(world_verts[:, None] - expected[None], axis=2).min(axis=1)
            assert distances.max() < 2e-6
    if socket == "B":  # the holes are in the wall at the well's floor: the wall is cut around them
        names = [model.geom(g).name for g in range(model.ngeom)]
        assert "wall" not in names and sum(n.startswith("wall_part") for n in names) >= 4


def test_rounded_pins_are_capsules_whose_domes_end_at_the_tips():
    import mujoco

    from pbdpomdp.world import PLUG_TIPS

    config = ModelConfig(pin_tip="round")
    model = load_model(build_mjcf("A", "handheld", config))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    site = model.site("plug").id
    for i, tip in enumerate(PLUG_TIPS):
        g = model.geom(f"pin{i}").id
        assert model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE
        radius, half = model.geom_size[g][:2]
        assert radius == pytest.approx(config.pin_radius)
        # the dome's pole: the capsule's centre minus (half-length + radius) along the pin's axis (+x)
        pole = data.geom_xpos[g] - (half + radius) * data.geom_xmat[g].reshape(3, 3)[:, 2] * np.sign(
            data.geom_xmat[g].reshape(3, 3)[0, 2])
        np.testing.assert_allclose(pole, data.site_xpos[site] + tip, atol=1e-9)
        assert 2 * (half + radius) == pytest.approx(config.pin_length)
    assert config.clearance == ModelConfig().clearance  # the same pins and holes, only the ends differ
    with pytest.raises(ValueError, match="pin_tip"):
        ModelConfig(pin_tip="pointed")
