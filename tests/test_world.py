"""World geometry: contact features at known places, h(φ) from wrenches, moving the socket, bad input."""
import numpy as np
import pytest

from pbdpomdp.world import PLUG_TIPS, Box, ContactFeature as F, World, feature_from_wrench, feature_probabilities


@pytest.fixture(scope="module")
def world():
    return World.default("A")


def test_free_space_and_wall_surface(world):
    assert world.contact_feature([0.3, 0.2, 0.1]) == 0
    assert world.contact_feature([0.0005, 0.2, 0.1]) == F.SURFACE
    assert world.contact_feature([0.002, 0.2, 0.1]) == 0  # beyond the 1 mm contact distance


def test_socket_sides_are_felt_as_edges_toward_the_socket(world):
    # Left of socket A (+y side): its side face is on the plug's −y side.
    assert world.contact_feature([0.0, 0.0426 + 0.010, 0.0]) == F.SURFACE | F.EDGE_NEG_Y
    assert world.contact_feature([0.0, -0.0426 - 0.010, 0.0]) == F.SURFACE | F.EDGE_POS_Y
    # Above the socket: its top face is below the plug's lowest tips.
    assert world.contact_feature([0.0, 0.0, 0.0426]) == F.SURFACE | F.EDGE_NEG_Z
    # Below: the third tip at +5 mm touches the socket's bottom face.
    assert world.contact_feature([0.0, 0.0, -0.0426 - 0.005]) == F.SURFACE | F.EDGE_POS_Z
    assert world.socket_contact([0.0, 0.0426 + 0.010, 0.0])
    assert not world.socket_contact([0.0, 0.2, 0.1])


def test_inside_socket_a_ring_the_ring_is_felt(world):
    # On the socket face inside the round ring (inner radius 20.5 mm), moved left until the +y tip
    # touches the ring's inner wall.
    code = world.contact_feature([0.0105, 0.0205 - 0.0100 - 0.0005, 0.0])
    assert code & F.SURFACE and code & F.EDGE_POS_Y


def test_solid_and_connection(world):
    assert not world.is_free([0.005, 0.0, 0.0])  # inside socket A's body
    assert world.is_free([0.0105, 0.0, 0.0])
    assert world.is_connected([0.0105, 0.001, -0.001])
    assert not world.is_connected([0.0105, 0.004, 0.0])  # a tip 4 mm off its hole
    assert not world.is_connected([0.05, 0.0, 0.0])  # not at the face


def test_vectorised_queries_match_single(world):
    rng = np.random.default_rng(0)
    points = rng.uniform([0, -0.1, -0.1], [0.06, 0.1, 0.1], size=(500, 3))
    codes = world.contact_feature(points, band=0.005)
    assert codes.shape == (500,)
    assert [world.contact_feature(p, band=0.005) for p in points[:50]] == codes[:50].tolist()
    assert world.is_free(points).shape == (500,)


def test_sockets_differ_and_move(world):
    for kind, face in (("A", 0.010), ("B", 0.0), ("C", 0.050)):  # B's holes: in the wall, down its well
        w = World.default(kind)
        assert w.socket_face_x == pytest.approx(face)
        assert w.is_connected(np.array([face + 0.0005, 0.0, 0.0]))
    moved = world.with_socket_at(0.3, 0.15)
    assert moved.socket_contact([0.0, 0.3 + 0.0426 + 0.01, 0.15])
    assert not moved.socket_contact([0.0, 0.0426 + 0.01, 0.0])
    assert World.from_json(moved.to_json()) == moved


def test_bad_world_input():
    with pytest.raises(ValueError, match="socket"):
        World.default("D")
    with pytest.raises(ValueError, match="does not fit"):
        World.default("A").with_socket_at(0.39, 0.0)
    with pytest.raises(ValueError, match="positions"):
        World.default().contact_feature([0.0, 0.0])
    with pytest.raises(ValueError, match="NaN"):
        World.default().contact_feature([np.nan, 0.0, 0.0])
    with pytest.raises(ValueError, match="upper"):
        Box([0, 0, 0], [0, 1, 1])


def test_feature_from_wrench_thresholds():
    assert feature_from_wrench(np.zeros(6)) == 0
    assert feature_from_wrench([3.0, 0, 0, 0, 0, 0]) == F.SURFACE
    assert feature_from_wrench([3.0, -2.0, 0, 0, 0, 0]) == F.SURFACE | F.EDGE_POS_Y
    assert feature_from_wrench([3.0, 2.0, 0, 0, 0, 0]) == F.SURFACE | F.EDGE_NEG_Y
    assert feature_from_wrench([3.0, 0, -2.0, 0, 0, 0]) == F.SURFACE | F.EDGE_POS_Z
    assert feature_from_wrench([3.0, 0, 2.0, 0, 0, 0]) == F.SURFACE | F.EDGE_NEG_Z
    assert feature_from_wrench([0.6, 0.6, 0.0, 0, 0, 0]) == 0  # below 1 N: no contact at all
    assert feature_from_wrench([0.9, 0.0, 0.0, 5, 5, 5]) == 0  # torques alone are no contact
    soft = feature_probabilities([30.0, 0, 0, 0, 0, 0])
    assert soft[0] == pytest.approx(1 / (1 + np.exp(-8 * (6 - 1))))  # clipped to 6 N
    many = feature_from_wrench(np.array([[3.0, 0, 0, 0, 0, 0], [0, 0, 0, 0, 0, 0]]))
    assert many.tolist() == [1, 0]
    with pytest.raises(ValueError, match="wrench"):
        feature_from_wrench([1.0, 2.0])
    with pytest.raises(ValueError, match="wrench"):
        feature_from_wrench([np.inf, 0, 0, 0, 0, 0])


def test_kernels_agree_with_numpy_twins():
    rng = np.random.default_rng(1)
    for kind in ("A", "B", "C"):
        world = World.default(kind).with_socket_at(0.1, -0.05)
        points = rng.uniform([-0.01, -0.05, -0.15], [0.07, 0.25, 0.05], size=(20_000, 3))
        for band in (0.001, 0.005, 0.01):
            np.testing.assert_array_equal(world.contact_feature(points, band=band),
                                          world.contact_feature_numpy(points, band=band))
        np.testing.assert_array_equal(world.is_free(points), world.is_free_numpy(points))


def test_kernel_and_twin_agree_on_the_solids_surfaces_and_corners():
    """Tips exactly on faces, edges and corners of the exact solids (the on-surface branch)."""
    rng = np.random.default_rng(3)
    for kind in ("A", "B", "C"):
        world = World.default(kind)
        corners = np.concatenate([s.vertices() if hasattr(s, "vertices") else
                                  np.array(np.meshgrid(*zip(s.lower, s.upper))).reshape(3, -1).T
                                  for s in world.socket_solids])
        on_edges = corners[rng.integers(0, len(corners), 3000)]
        mixed = on_edges + rng.choice([0.0, 0.0003, -0.0003], size=on_edges.shape)
        points = np.concatenate([on_edges, mixed]) - PLUG_TIPS[rng.integers(0, 3, 2 * len(on_edges))]
        for band in (0.001, 0.005):
            kernel = world.contact_feature(points, band=band)
            np.testing.assert_array_equal(kernel, world.contact_feature_numpy(points, band=band))
        assert len(np.unique(kernel)) >= 6  # faces, edges and corners of several kinds were hit


@pytest.mark.parametrize("kind", ["A", "B"])
def test_the_round_and_sloped_solids_are_felt_along_their_normals(kind):
    """A tip just outside a slanted side feels both the y and the z bit when the side's normal has
    components above 1/3 on both axes (socket B's well sides, socket A's ring at 45°)."""
    world = World.default(kind)
    if kind == "A":  # outside the ring, level with it, 0.5 mm off the middle of its facet at 45-50.6°
        angle = np.pi / 4 + np.pi / 64
        direction = np.array([np.cos(angle), np.sin(angle)])
        tip = np.r_[0.011, (0.0225 * np.cos(np.pi / 64) + 0.0005) * direction]
        expected = F.EDGE_NEG_Y | F.EDGE_NEG_Z  # the ring lies toward −y and −z of the tip
    else:  # inside the well, 0.5 mm from its upper-right side (from (0.01, 0.008) to (0.02, -0.002))
        normal = np.array([1.0, 1.0]) / np.sqrt(2)
        tip = np.r_[0.005, np.array([0.015, 0.003]) - 0.0005 * normal]
        expected = F.EDGE_POS_Y | F.EDGE_POS_Z
    centre = tip - PLUG_TIPS[0]
    code = world.contact_feature(centre)
    assert code & expected == expected
