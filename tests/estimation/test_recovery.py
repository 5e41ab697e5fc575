"""Recoveries of the point-mass filter are bounded and their log is rate-limited with a count."""
import logging

import numpy as np

from pbdpomdp.estimation import Grid, PointMassFilter
from pbdpomdp.estimation import pmf as pmf_module
from pbdpomdp.world import Box, World

START = Box((0.4, -0.4, 0.05), (0.5, 0.4, 0.2))


def contradictory(filt, n, seed=1):
    """n steps toward the wall with random contact features: most contradict the belief."""
    rng = np.random.default_rng(seed)
    for _ in range(n):
        filt.predict(np.array([-0.01, 0.0, 0.0]), 0.01)
        filt.update(int(rng.choice([1, 3, 5, 9, 17, 31])))


def test_300_contradictory_features_log_a_few_lines_and_a_count(caplog):
    filt = PointMassFilter(World.default("A"), Grid.standard())
    filt.reset(START, np.random.default_rng(0))
    with caplog.at_level(logging.INFO, logger="pbdpomdp.estimation.pmf"):
        contradictory(filt, 300)
        assert filt.recoveries_ > 20  # (52 with this seed)
        assert np.all(np.isfinite(filt.belief().as_vector()))
        during = [r.getMessage() for r in caplog.records]
        recoveries = filt.recoveries_
        filt.reset(START)  # the episode ends: one line sums up what was not logged
    # The first five recoveries of the episode (some of them readings no cell explains, warned once).
    assert len(during) <= pmf_module.LOGGED_RECOVERIES + 1
    summary = caplog.records[-1].getMessage()
    assert summary.startswith(f"{recoveries - pmf_module.LOGGED_RECOVERIES} further recoveries not logged "
                              f"({recoveries} in this episode")


def test_a_recovery_tries_at_most_three_widths_on_the_standard_grid(monkeypatch):
    widths = []
    real_blur = pmf_module._blur
    monkeypatch.setattr(pmf_module, "_blur", lambda *a: widths.append(a[2]) or real_blur(*a))
    filt = PointMassFilter(World.default("A"), Grid.standard())
    filt.reset(START, np.random.default_rng(0))
    contradictory(filt, 300)
    assert 0 < len(widths) <= 3 * filt.recoveries_
    res = Grid.standard().resolution
    assert sorted(set(np.round(np.array(widths) * res, 6))) == [0.02, 0.08, 0.32]


def test_the_blur_spreads_like_the_gaussian_it_stands_for():
    """Three box passes: the variance of a blurred point mass is at least σ² and at most (2σ + 2) / 3
    cells² more, and the mass stays (inside the grid)."""
    shape = (101, 101, 101)
    for sigma in (0.3, 1.0, 4.0, 9.5, 12.0):
        point = np.zeros(shape)
        point[50, 50, 50] = 1.0
        out = np.empty(shape)
        pmf_module._blur(point, np.array([50, 51, 50, 51, 50, 51]), sigma, out)
        assert abs(out.sum() - 1.0) < 1e-12 and out.min() >= 0.0
        x = np.arange(101) - 50
        variance = float((out.sum(axis=(1, 2)) * x**2).sum())
        assert sigma**2 - 1e-9 <= variance <= sigma**2 + (2 * sigma + 2) / 3
