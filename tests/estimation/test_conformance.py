"""One conformance test over every registered filter (docs/architecture.md, house rule 10).

Seeded determinism, belief shapes, normalisation, inputs not mutated, and bad input refused with a
ValueError naming the argument, leaving the filter exactly as it was.
"""
import numpy as np
import pytest

from pbdpomdp.estimation import Filter, Grid
from pbdpomdp.estimation import registry
from pbdpomdp.world import Box, World

WORLD = World.default("A")
GRID = Grid([0.0, -0.45, -0.25], [0.56, 0.45, 0.25], 0.02)  # 2 cm: small and fast
PRIOR = Box([0.02, -0.30, -0.10], [0.12, 0.30, 0.16])
OPTIONS = {"particle": {"n_particles": 3000}, "pmf-coarse": {"entropy_resolution": 0.04}}
#: A short search: toward the wall, along it, then sideways and up, with the features the world gives.
VELOCITIES = [np.array([-0.05, 0.0, 0.0])] * 30 + [np.array([-0.01, -0.04, -0.02])] * 30 + \
             [np.array([0.0, 0.05, 0.03])] * 10
FEATURES = [0] * 20 + [1] * 40 + [0] * 10


def build(name):
    return registry.make(name, world=WORLD, grid=GRID, **OPTIONS.get(name, {}))


def run(f, seed=0, steps=len(FEATURES)):
    f.reset(PRIOR, np.random.default_rng(seed))
    out = []
    for v, y in zip(VELOCITIES[:steps], FEATURES[:steps]):
        f.predict(v, 0.01)
        evidence = f.update(y)
        out.append(np.append(f.belief().as_vector(), evidence))
    return np.array(out)


def snapshot(f):
    """Everything observable about a filter's state: its belief, its pdf and what the next steps give."""
    belief = f.belief()
    return belief.as_vector(), belief.covariance.copy(), np.array(f.pdf)


def test_registry_lists_every_filter_and_refuses_unknown_names():
    assert registry.names() == ("particle", "pmf", "pmf-active", "pmf-coarse")
    with pytest.raises(ValueError, match="unknown filter name 'kalman'; known: particle, pmf, pmf-active, pmf-coarse"):
        registry.make("kalman", world=WORLD)
    with pytest.raises(ValueError, match="bad options for filter 'pmf'.*world"):
        registry.make("pmf", grid=GRID)
    with pytest.raises(ValueError, match="bad options for filter 'particle'.*wobble"):
        registry.make("particle", world=WORLD, wobble=3)
    with pytest.raises(ValueError, match="already registered"):
        registry.register("pmf", lambda world: None)
    assert registry.make("pmf-active", world=WORLD, grid=GRID).active_threshold > 0
    assert registry.make("pmf", world=WORLD, grid=GRID).active_threshold == 0
    coarse = build("pmf-coarse")  # a PMF whose beliefs report the entropy of 4 cm cells
    assert coarse.extra_variance == pytest.approx((0.04**2 - 0.02**2) / 12)
    run(coarse, steps=10)
    assert coarse.belief().entropy > coarse.filter.belief().entropy
    with pytest.raises(ValueError, match="entropy_resolution"):
        registry.make("pmf-coarse", world=WORLD, grid=GRID)  # the default 1 cm cells are finer than this 2 cm grid


@pytest.mark.parametrize("name", registry.names())
def test_protocol_shapes_and_normalisation(name):
    f = build(name)
    assert isinstance(f, Filter)
    trace = run(f)
    assert trace.shape == (len(FEATURES), 5) and np.all(np.isfinite(trace))
    belief = f.belief()
    assert belief.map_position.shape == (3,) and belief.mean.shape == (3,) and belief.covariance.shape == (3, 3)
    assert isinstance(belief.entropy, float) and belief.as_vector().shape == (4,)
    np.testing.assert_allclose(belief.covariance, belief.covariance.T)
    assert np.all(np.linalg.eigvalsh(belief.covariance) > 0)
    pdf = f.pdf
    assert pdf.shape == GRID.shape and np.all(pdf >= 0) and pdf.sum() == pytest.approx(1.0, abs=1e-9)
    # The density integrates to one over the grid and the 2-sigma query is a probability.
    centres = GRID.centres().reshape(-1, 3)[::97]
    assert all(f.density_at(c) >= 0 for c in centres)
    assert 0.0 <= f.hpd_mass(belief.map_position) <= 1.0
    assert f.density_at(belief.map_position) * GRID.cell_volume == pytest.approx(pdf.max(), rel=1e-9)
    # A belief is a snapshot: later steps do not change it.
    before = belief.as_vector()
    f.predict(np.array([0.0, 0.05, 0.0]), 0.01)
    f.update(0)
    np.testing.assert_array_equal(belief.as_vector(), before)


@pytest.mark.parametrize("name", registry.names())
def test_seeded_determinism(name):
    np.testing.assert_array_equal(run(build(name), seed=3), run(build(name), seed=3))
    # A reset restarts the same filter object exactly.
    f = build(name)
    first = run(f, seed=4)
    np.testing.assert_array_equal(run(f, seed=4), first)


@pytest.mark.parametrize("name", registry.names())
def test_inputs_are_not_mutated(name):
    f = build(name)
    prior = np.zeros(GRID.shape)
    prior[2:6, 10:30, 10:18] = 1.0
    prior_copy = prior.copy()
    f.reset(prior, np.random.default_rng(0))
    assert np.array_equal(prior, prior_copy)
    belief = f.belief().as_vector()
    prior[...] = 7.0  # the filter holds its own copy
    np.testing.assert_array_equal(f.belief().as_vector(), belief)
    velocity = np.array([-0.03, 0.01, 0.0])
    velocity_copy = velocity.copy()
    for feature in (0, 1, 1, 0):
        f.predict(velocity, 0.01)
        f.update(feature)
    assert np.array_equal(velocity, velocity_copy)
    # What the filter hands out cannot be written into.
    with pytest.raises(ValueError):
        f.pdf[0, 0, 0] = 1.0
    with pytest.raises(ValueError):
        f.belief().map_position[0] = 1.0


BAD_CALLS = [
    ("predict", (np.array([np.nan, 0.0, 0.0]), 0.01), "velocity"),
    ("predict", (np.array([0.0, np.inf, 0.0]), 0.01), "velocity"),
    ("predict", (np.zeros(2), 0.01), "velocity"),
    ("predict", (np.zeros((3, 1)), 0.01), "velocity"),
    ("predict", (np.zeros(3), -0.01), "dt"),
    ("predict", (np.zeros(3), np.nan), "dt"),
    ("update", (32,), "feature"),
    ("update", (-1,), "feature"),
    ("update", (1.5,), "feature"),
    ("update", (True,), "feature"),
    ("reset", (Box([0.40, -0.50, 0.05], [0.50, 0.40, 0.20]), None), "prior"),
    ("reset", (np.zeros((3, 3, 3)), None), "prior"),
    ("reset", (np.full(GRID.shape, np.nan), None), "prior"),
]


@pytest.mark.parametrize("name", registry.names())
def test_bad_input_is_refused_and_leaves_the_state_unchanged(name):
    f, twin = build(name), build(name)
    for g in (f, twin):  # the same history up to here
        run(g, seed=5, steps=40)
    for method, args, argument in BAD_CALLS:
        if method == "reset":
            args = (args[0], np.random.default_rng(9))
        before = snapshot(f)
        with pytest.raises(ValueError, match=argument):
            getattr(f, method)(*args)
        after = snapshot(f)
        for a, b in zip(before, after):
            np.testing.assert_array_equal(a, b, err_msg=f"{method}{args} changed the state")
    # The refused calls drew no random numbers and left no trace: both filters go on identically.
    for v, y in zip(VELOCITIES[40:], FEATURES[40:]):
        for g in (f, twin):
            g.predict(v, 0.01)
        assert f.update(y) == twin.update(y)
        np.testing.assert_array_equal(f.belief().as_vector(), twin.belief().as_vector())
