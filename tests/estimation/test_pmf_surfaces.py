"""PointMassFilter at surfaces that do not fall on the grid: a cell holds mass when the plug fits anywhere in it.

Regression for the 5 mm "recoveries" of `pbdpomdp bench filters`: socket A's −y side (and its top) lie
exactly on 5 mm cell centres, which round-off makes solid, so the last free cell centre was a whole
cell short of the surface. The truth pressed against the surface was then one cell ahead of the mass
(the offset wraps at ½ and the shift into the solid-centred cell is blocked) and no cell explained
the contact. The test slides the plug along the wall into the socket's side on small 5 mm grids whose
cell centres stop a fraction ``frac`` of a cell short of the surface.
"""
import numpy as np
import pytest

from pbdpomdp.estimation import TWO_SIGMA_MASS, Grid, PointMassFilter
from pbdpomdp.estimation.scripted import Move, run_script
from pbdpomdp.world import Box, World

RES = 0.005
EDGES = 2 | 4 | 8 | 16
SIDE_PLANE_Y = -0.0525  # plug-centre y at which the plug touches socket A's −y side (−0.0425 − 0.01)
TOP_PLANE_Z = 0.0425  # plug-centre z at which the plug rests on socket A's top


@pytest.fixture(scope="module")
def world():
    return World.default("A")


def replay(world, grid, start, moves, prior, mode="sticky"):
    path = run_script(world, np.array(start), moves, speed=0.05, dt=0.01)
    filt = PointMassFilter(world, grid, mode=mode)
    filt.reset(prior, None)
    hpd = []
    for x, v, y in zip(path.positions, path.velocities, path.features):
        filt.predict(v, path.dt)
        filt.update(int(y))
        hpd.append(filt.hpd_mass(x))
    # From the first wall contact on (before it, a no-contact reading within the contact band of the
    # wall leaves the truth behind the mass already pressed there: a known, separate limitation).
    contact = int(np.argmax(path.features & 1))
    return path, filt, np.array(hpd)[contact:]


@pytest.mark.parametrize("frac", [0.3, 0.6, 0.8, 0.99])
def test_sliding_into_the_socket_side_keeps_the_truth(world, frac):
    # The last cell centre before the socket's side lies ``frac`` cells short of the contact plane
    # (frac → 1: a centre on the plane, solid by round-off, as on the standard 5 mm grid).
    lower = np.array([-0.02, SIDE_PLANE_Y - (frac + 9.5) * RES, -0.06])
    grid = Grid(lower, lower + np.array([20, 24, 24]) * RES, RES)
    moves = [Move((-1.0, 0.0, 0.0), until=1), Move((-0.2, 1.0, 0.0), until=EDGES)]
    prior = Box([0.02, -0.09, -0.01], [0.04, -0.07, 0.01])
    path, filt, hpd = replay(world, grid, [0.03, -0.08, 0.0], moves, prior)
    assert path.features[-1] == 3  # pressed on the wall and against the socket's side
    assert filt.recoveries_ == 0
    assert np.all(hpd < TWO_SIGMA_MASS)
    # The sticky mode (default) sits on a cell holding ≥ 0.8 of the peak, within two cells of the truth;
    # the centroid rule's mode (the peak cell nearest the tied set's centre) within one.
    sticky = filt.belief().map_position
    assert filt.density_at(sticky) >= 0.8 * filt.pdf.max() / filt.grid.cell_volume * (1 - 1e-9)
    assert abs(sticky[1] - path.positions[-1, 1]) <= 2 * RES
    _, centroid, _ = replay(world, grid, [0.03, -0.08, 0.0], moves, prior, mode="centroid")
    assert abs(centroid.belief().map_position[1] - path.positions[-1, 1]) <= RES


@pytest.mark.parametrize("frac", [0.4, 0.9, 0.99])
def test_sliding_down_onto_the_socket_top_and_lifting_off_keeps_the_truth(world, frac):
    lower = np.array([-0.02, -0.06, TOP_PLANE_Z + (frac - 9.5) * RES])
    grid = Grid(lower, lower + np.array([20, 16, 24]) * RES, RES)
    moves = [Move((-1.0, 0.0, 0.0), until=1), Move((-0.2, 0.0, -1.0), until=EDGES),
             Move((-0.2, 1.0, -0.3), distance=0.01), Move((1.0, 0.0, 0.0), distance=0.02)]
    path, filt, hpd = replay(world, grid, [0.03, -0.02, 0.07], moves, Box([0.02, -0.03, 0.06], [0.04, -0.01, 0.08]))
    assert set(path.features.tolist()) >= {16, 17}  # on the top, with and without the wall
    assert filt.recoveries_ == 0
    assert np.all(hpd < TWO_SIGMA_MASS)
