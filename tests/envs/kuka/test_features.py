"""What a person holding the plug feels: h(φ) without the jolt of its own hand nor the drag along an edge."""
import numpy as np

from pbdpomdp.envs.kuka import FeltFeature
from pbdpomdp.world import ContactFeature


def _felt(feature, wrench=(3.0, 0.0, 0.0)):
    return {"feature": int(feature), "wrench": np.array([*wrench, 0.0, 0.0, 0.0])}


def test_a_teacher_ignores_the_jolt_of_its_own_hand_but_feels_an_edge_that_lasts():
    felt = FeltFeature(persistence=4, friction=0.4)
    edge = int(ContactFeature.SURFACE | ContactFeature.EDGE_POS_Y)
    jolt = [felt(_felt(f, (3.0, -2.5, 0.0)))["feature"] for f in (edge, edge, 1, 1)]
    assert jolt == [1, 1, 1, 1]  # two samples of inertia: the surface only
    lasting = [felt(_felt(edge, (3.0, -3.0, 0.0)))["feature"] for _ in range(5)]
    assert lasting == [1, 1, 1, edge, edge]


def test_a_teacher_takes_a_weak_second_edge_for_the_drag_along_the_first():
    felt = FeltFeature(persistence=1, friction=0.4)
    corner = int(ContactFeature.SURFACE | ContactFeature.EDGE_POS_Y | ContactFeature.EDGE_NEG_Z)
    # pushed into socket A's side (-6 N along y) while sliding down: 1.2 N of drag upward
    assert felt(_felt(corner, (2.5, -6.0, 1.2)))["feature"] == int(ContactFeature.SURFACE | ContactFeature.EDGE_POS_Y)
    # a real inner corner pushes back on both axes
    assert felt(_felt(corner, (2.5, -4.0, 3.5)))["feature"] == corner
    observation = _felt(corner, (2.5, -4.0, 3.5))
    assert felt(observation) is observation  # nothing changed: the same dict, not a copy
    # without the friction correction the drag is felt as a second edge
    assert FeltFeature(persistence=1, friction=0.0)(_felt(corner, (2.5, -6.0, 1.2)))["feature"] == corner
