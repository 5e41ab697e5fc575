"""The box world in the configuration space of round pins: grown socket sides, holes that capture."""
import numpy as np
import pytest

from pbdpomdp.pin_world import PinWorld, pin_world
from pbdpomdp.world import World


def test_pin_world_grows_the_socket_sideways_by_the_pin_radius():
    world = World.default("A")
    grown = pin_world(world, 0.002)
    assert isinstance(grown, PinWorld) and pin_world(world, 0.0) is world
    assert grown != world and hash(grown) != hash(world)  # filter caches keep them apart
    for real, big in zip(world.socket_boxes, grown.socket_boxes):
        np.testing.assert_allclose(big.lower, real.lower - [0.0, 0.002, 0.002])
        np.testing.assert_allclose(big.upper, real.upper + [0.0, 0.002, 0.002])
    # a plug on the wall whose +y pin (2 mm radius) would overlap socket A's right side by 0.5 mm
    beside = np.array([0.001, -0.0425 - 0.010 - 0.0015, 0.0])
    assert world.is_free(beside) and not grown.is_free(beside)
    np.testing.assert_allclose(grown.holes, world.holes)
    assert grown.to_json() == {**world.to_json(), "pin_radius": 0.002, "hole_capture": False}
    with pytest.raises(ValueError, match="pin_radius"):
        PinWorld(socket="A", pin_radius=-0.001)
    with pytest.raises(ValueError, match="hole_capture"):
        PinWorld(socket="A", hole_capture=1)


def test_the_face_is_not_felt_where_the_domed_pins_would_slide_into_the_holes():
    world = World.default("A")
    capture = pin_world(world, 0.002, hole_capture=True)
    plain = pin_world(world, 0.002)
    assert capture != plain and hash(capture) != hash(plain) and capture.to_json()["hole_capture"]
    face, (sy, sz) = world.socket_face_x, world.socket_position[1:]
    points = np.array([[face, sy + 0.001, sz - 0.0015],  # every tip within the 2.5 mm hole radius
                       [face, sy + 0.003, sz],           # beyond the rims: the face is felt
                       [face + 0.004, sy, sz]])          # above the holes: nothing either way
    assert capture.captured(points, 0.001).tolist() == [True, False, False]
    assert plain.contact_feature(points, 0.001).tolist() == [1, 1, 0]
    assert capture.contact_feature(points, 0.001).tolist() == [0, 1, 0]
    assert capture.contact_feature_numpy(points, 0.001).tolist() == [0, 1, 0]
    assert capture.contact_feature(points[0], 0.001) == 0
    assert capture.is_free(points[0]) == plain.is_free(points[0])  # only what is felt changes
