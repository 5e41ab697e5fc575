"""uniform_with_mode: the start region's uniform prior with its most likely state placed (Exp. 2, Fixed)."""
import numpy as np
import pytest

from pbdpomdp.estimation import Grid, PointMassFilter
from pbdpomdp.estimation.priors import uniform_with_mode
from pbdpomdp.world import Box, World

BOX = Box([0.40, -0.40, 0.05], [0.50, 0.40, 0.20])


def test_the_mode_is_the_map_and_the_rest_of_the_belief_stays_uniform():
    world = World.default("A")
    grid = Grid.standard()
    uniform, peaked = PointMassFilter(world, grid), PointMassFilter(world, grid, mode="centroid")
    uniform.reset(BOX)
    peaked.reset(uniform_with_mode(grid, BOX, np.array([0.45, 0.35, 0.125])))
    belief = peaked.belief()
    assert np.allclose(belief.map_position, [0.45, 0.35, 0.125], atol=0.0051)
    # The sticky mode (the default) is drawn among the cells holding ≥ 0.8 of the peak: the bump's
    # cells within about its width (1 cm) of the mode, for every seed.
    for seed in range(5):
        sticky = PointMassFilter(world, grid)
        sticky.reset(uniform_with_mode(grid, BOX, np.array([0.45, 0.35, 0.125])), np.random.default_rng(seed))
        assert np.linalg.norm(sticky.belief().map_position - [0.45, 0.35, 0.125]) <= 0.0105 + grid.resolution
    assert abs(belief.entropy - uniform.belief().entropy) < 0.01
    pdf = uniform_with_mode(grid, BOX, np.array([0.45, 0.35, 0.125]))
    inside = grid.box_slices(BOX)
    assert pdf.sum() == pytest.approx(pdf[inside].sum())  # no mass outside the box
    assert pdf[inside].min() == pytest.approx(1.0) and 1.5 < pdf.max() <= 2.0


def test_the_truth_far_from_the_mode_keeps_its_prior_mass():
    pmf = PointMassFilter(World.default("A"), Grid.standard())
    pmf.reset(uniform_with_mode(Grid.standard(), BOX, np.array([0.45, 0.35, 0.125])))
    truth, mode = pmf.density_at([0.45, 0.0, 0.125]), pmf.density_at([0.45, 0.35, 0.125])
    assert truth > 0 and 1.5 * truth < mode <= 2 * truth  # the bump peaks within a cell of the mode
    uniform = PointMassFilter(World.default("A"), Grid.standard())
    uniform.reset(BOX)
    assert truth == pytest.approx(uniform.density_at([0.45, 0.0, 0.125]), rel=0.005)


@pytest.mark.parametrize("mode, width, height, match", [
    ([0.45, 0.6, 0.1], 0.01, 1.0, "not inside the prior box"),
    ([0.45, np.nan, 0.1], 0.01, 1.0, "finite"),
    ([0.45, 0.0], 0.01, 1.0, "finite"),
    ([0.45, 0.0, 0.1], 0.0, 1.0, "width"),
    ([0.45, 0.0, 0.1], 0.01, -1.0, "height"),
])
def test_bad_input_is_refused(mode, width, height, match):
    with pytest.raises(ValueError, match=match):
        uniform_with_mode(Grid.standard(), BOX, np.array(mode, dtype=float), width, height)
