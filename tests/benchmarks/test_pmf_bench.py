"""A tiny run of the PMF benchmark: it produces every figure it reports (no timing asserted)."""
from pbdpomdp.benchmarks import pmf
from pbdpomdp.estimation import Grid
from pbdpomdp.world import World


def test_bench_grid_reports_all_methods():
    figures = pmf.bench_grid(Grid.standard(0.02), "coarse", steps=30, peer_steps=2, world=World.default())
    for key in ("ours_as_used", "ours_every_step", "filterpy_discrete_bayes", "scipy_ndimage_separable"):
        assert figures[key]["median_ms"] > 0 and figures[key]["steps"] > 0
    assert figures["cells"] == Grid.standard(0.02).size
    table = pmf.format_table({"grids": [figures]})
    assert "filterpy.discrete_bayes" in table
