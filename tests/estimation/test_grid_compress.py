"""Grid indexing and belief compression (MAP, Gaussian and exact entropy)."""
import numpy as np
import pytest

from pbdpomdp.estimation import Belief, Grid, compress, gaussian_entropy, histogram
from pbdpomdp.estimation.compress import displaced
from pbdpomdp.estimation.compress import hpd_mass
from pbdpomdp.world import Box


def test_standard_and_fine_grids():
    assert Grid.standard().shape == (65, 90, 50) and Grid.standard().size == 292_500
    assert Grid.fine().shape == (130, 180, 100)
    np.testing.assert_allclose(Grid.standard(0.02).upper, [0.56, 0.45, 0.25])


def test_index_position_round_trip():
    grid = Grid.standard()
    index = np.array([[0, 0, 0], [64, 89, 49], [10, 20, 30]])
    np.testing.assert_array_equal(grid.index_of(grid.position_of(index)), index)
    assert grid.index_of([10.0, 10.0, 10.0]).tolist() == [64, 89, 49]  # clipped


def test_bad_grids_and_prior_boxes():
    with pytest.raises(ValueError, match="whole number"):
        Grid([0, 0, 0], [0.105, 0.1, 0.1], 0.01)
    with pytest.raises(ValueError, match="resolution"):
        Grid([0, 0, 0], [0.1, 0.1, 0.1], -0.01)
    with pytest.raises(ValueError, match="not inside the grid"):
        Grid.standard().box_slices(Box([0.4, -0.5, 0.0], [0.5, 0.4, 0.2]))


def test_single_cell_belief_has_the_cell_entropy():
    grid = Grid.standard()
    pdf = np.zeros(grid.shape)
    pdf[10, 20, 30] = 1.0
    belief = compress(pdf, grid)
    np.testing.assert_allclose(belief.map_position, grid.position_of([10, 20, 30]))
    # Uniform over one 1 cm cell: the Gaussian-equivalent variance is res²/12 per axis.
    assert belief.entropy == pytest.approx(0.5 * (3 * np.log(2 * np.pi * np.e) + 3 * np.log(1e-4 / 12)))
    assert compress(pdf, grid, entropy="exact").entropy == pytest.approx(np.log(1e-6))


def test_uniform_box_entropy_and_map():
    grid = Grid.standard()
    pdf = np.zeros(grid.shape)
    view = grid.box_slices(Box([0.40, -0.40, 0.05], [0.50, 0.40, 0.20]))
    pdf[view] = 1.0
    belief = compress(pdf, grid)
    np.testing.assert_allclose(belief.map_position, belief.mean, atol=0.006)  # the box's centre
    volume = 0.1 * 0.8 * 0.15
    assert compress(pdf, grid, entropy="exact").entropy == pytest.approx(np.log(volume), abs=1e-9)
    # A uniform box's Gaussian-equivalent entropy is above its exact entropy (Gaussian maximises it).
    assert belief.entropy > np.log(volume)
    assert belief.entropy == pytest.approx(gaussian_entropy(np.diag([0.1, 0.8, 0.15]) ** 2 / 12), abs=1e-6)


def test_belief_is_immutable_and_vector_is_fresh():
    belief = Belief(np.zeros(3), -5.0, np.zeros(3), np.eye(3))
    with pytest.raises(ValueError):
        belief.map_position[0] = 1.0
    vector = belief.as_vector()
    vector[0] = 9.0
    assert belief.map_position[0] == 0.0 and vector.shape == (4,)


def test_displaced_belief_widens_the_entropy_through_the_characteristic_polynomial():
    rng = np.random.default_rng(0)
    a = rng.normal(scale=0.03, size=(3, 3))
    belief = Belief(np.array([0.1, 0.2, 0.3]), -4.0, np.array([0.1, 0.2, 0.25]), a @ a.T + 1e-5 * np.eye(3))
    offset = np.array([0.001, -0.002, 0.0005])
    for variance in (0.0, 1e-6, 3e-4):
        moved = displaced(belief, offset, variance, "gaussian")
        widened = belief.covariance + variance * np.eye(3)
        assert moved.entropy == pytest.approx(gaussian_entropy(widened), rel=0, abs=1e-12)
        np.testing.assert_array_equal(moved.covariance, widened)
        np.testing.assert_array_equal(moved.map_position, belief.map_position + offset)
        np.testing.assert_array_equal(moved.mean, belief.mean + offset)
        for array in (moved.map_position, moved.mean, moved.covariance):
            with pytest.raises(ValueError):
                array[0] = 1.0
    assert displaced(belief, offset, 1e-4, "exact").entropy == -4.0
    with pytest.raises(ValueError, match="positive definite"):
        displaced(Belief(np.zeros(3), 0.0, np.zeros(3), np.diag([1.0, 1.0, -1.0])), offset, 0.0, "gaussian")
    with pytest.raises(ValueError, match="offset"):
        displaced(belief, np.zeros(2), 0.0, "gaussian")


def test_hpd_mass_and_histogram():
    grid = Grid([0, 0, 0], [0.1, 0.1, 0.1], 0.01)
    points = np.array([[0.015, 0.015, 0.015]] * 3 + [[0.055, 0.055, 0.055]])
    pdf = histogram(points, np.ones(4), grid)
    assert pdf.sum() == pytest.approx(1.0)
    assert hpd_mass(pdf, grid, [0.015, 0.015, 0.015]) == 0.0
    assert hpd_mass(pdf, grid, [0.055, 0.055, 0.055]) == pytest.approx(0.75)
    assert hpd_mass(pdf, grid, [0.095, 0.095, 0.095]) == pytest.approx(1.0)
