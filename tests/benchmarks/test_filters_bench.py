"""A tiny run of the filter benchmark: every figure, table row, verdict and plot is produced (no timing asserted)."""
import json

import numpy as np

from pbdpomdp.benchmarks import filters
from pbdpomdp.world import World


def test_searches_are_seeded_and_reach_the_socket():
    world = World.default("A")
    paths = filters.search_paths(world, 20)
    assert len(paths) == 20 and {family for family, _ in paths} == {"down-across", "across-down", "diagonal"}
    for family, path in paths:
        assert filters.PRIOR.contains(path.positions[0] - path.velocities[0] * path.dt)  # starts in the start region
        assert np.any(path.features & 1) and np.any(path.features & filters.EDGES), family
        assert world.is_connected(path.positions[-1])  # every search ends with the plug in the socket
    again = filters.search_paths(world, 3)
    assert all(np.array_equal(a.positions, b.positions) for (_, a), (_, b) in zip(paths, again))


def test_quick_smoke_run_reports_everything(tmp_path):
    figures = filters.run(quick=True, out_dir=tmp_path, n_paths=1, max_steps=300, workers=1)
    json.dumps(figures, allow_nan=False)  # JSON-able, infinities written as null
    labels = {r["label"] for r in figures["results"]}
    assert labels == {"pmf 2 cm", "pmf 1 cm", "pmf-active 2 cm", "pmf-active 1 cm", "particle 1k", "particle 10k"}
    for r in figures["results"]:
        assert r["steps"] == 300 and r["time_median_ms"] > 0 and r["map_error_median_m"] >= 0
        assert 0 <= r["outside_2sigma_fraction"] <= 1 and r["recoveries"] >= 0
    assert {c["label"] for c in figures["operation_costs"]} == labels
    assert set(figures["slopes"]) == {"pmf", "particle"}
    assert [p["grid"] for p in figures["peers"]] == ["2 cm", "1 cm"]
    assert figures["peers"][0]["stonesoup_predict_ms"] > 0 and figures["peers"][0]["filterpy_ratio"] > 0
    assert [v["particle"] for v in figures["equal_time"]] == ["particle 1k", "particle 10k"]
    table = filters.format_table(figures)
    for label in labels:
        assert label in table
    assert "Stone Soup PointMassPredictor: predict step only" in table
    for plot in figures["plots"]:
        assert (tmp_path / plot.split("/")[-1]).stat().st_size > 1000
