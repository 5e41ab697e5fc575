"""The kinematic world's contact feature against MuJoCo's collision of the same solids (issue 19)."""
import dataclasses

import numpy as np
import pytest

from pbdpomdp.envs.kuka.probe import ProbeScene
from pbdpomdp.world import World

BAND = 0.001


def _around_the_socket(world: World, rng: np.random.Generator, n: int) -> np.ndarray:
    """Free plug centres from just below the hole face to 4 mm above the socket's top, ±5 cm about its
    centre: where the plug touches the socket's faces, rims, ring, well."""
    top = max(b.upper[0] for b in world.socket_boxes)
    low = world.socket_face_x - 0.002 if world.socket_face_x > 0 else 0.0
    centre = world.socket_position
    points = rng.uniform([low, centre[1] - 0.05, centre[2] - 0.05], [top + 0.004, centre[1] + 0.05, centre[2] + 0.05],
                         size=(n, 3))
    return points[world.is_free(points)]


@pytest.mark.parametrize("kind", ["A", "B", "C", "C_mesh"])
def test_the_kinematic_feature_is_what_mujocos_collision_reports(kind):
    world = dataclasses.replace(World.default(kind), edge_contact=True).with_socket_at(0.05, -0.02)
    scene = ProbeScene(world, BAND)
    points = _around_the_socket(world, np.random.default_rng(11), 2500)
    physics = scene.features(points)
    kinematic = world.contact_feature(points, band=BAND)
    touching = (physics != 0) | (kinematic != 0)
    assert touching.sum() > 150  # the sample does touch the socket's parts
    assert len(np.unique(physics[touching])) >= 5
    agreement = np.mean(physics == kinematic)
    assert agreement >= 0.99, f"socket {kind}: {agreement:.4f} of positions agree"


@pytest.mark.parametrize("kind", ["A", "B", "C"])
def test_by_default_only_faces_are_felt_and_the_rest_lies_off_an_edge(kind):
    """The default world feels faces only; where MuJoCo's collision reports more, the plug is off a
    convex edge: the physical rule (edge_contact) gives MuJoCo's code there."""
    world = World.default(kind).with_socket_at(0.05, -0.02)
    physical = dataclasses.replace(world, edge_contact=True)
    points = _around_the_socket(world, np.random.default_rng(12), 2500)
    mujoco_codes = ProbeScene(world, BAND).features(points)
    faces = world.contact_feature(points)
    assert np.mean(mujoco_codes == faces) >= 0.95
    differ = mujoco_codes != faces
    assert np.all((faces[differ] & ~mujoco_codes[differ]) == 0)  # faces feel nothing MuJoCo does not
    assert np.mean(physical.contact_feature(points[differ]) == mujoco_codes[differ]) >= 0.95


def test_the_probe_rejects_a_bad_band():
    with pytest.raises(ValueError, match="band"):
        ProbeScene(World.default("A"), band=0.0)
