"""ParticleFilter: its kernels against their twins, the shared models, blocking, resampling, recovery, a search."""
import logging

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from pbdpomdp.estimation import ContactLikelihood, Grid, MotionModel, histogram
from pbdpomdp.estimation import _particle_kernels as PK
from pbdpomdp.estimation.particle import ParticleFilter, binned
from pbdpomdp.estimation.scripted import run_script, standard_script
from pbdpomdp.world import PLUG_TIPS, Box, World

START = Box([0.40, -0.40, 0.05], [0.50, 0.40, 0.20])
COARSE = Grid([0.0, -0.45, -0.25], [0.56, 0.45, 0.25], 0.02)
TIPS = np.ascontiguousarray(PLUG_TIPS, dtype=float)
WORLDS = {kind: World.default(kind) for kind in "ABC"}


def near_solids(rng, n, world):
    """Plug centres mostly within a few centimetres of the wall and the socket."""
    centre = world.socket_position
    points = np.concatenate([
        rng.uniform([0.0, -0.45, -0.25], [0.1, 0.45, 0.25], (n // 2, 3)),
        centre + rng.uniform([0.0, -0.07, -0.07], [0.07, 0.07, 0.07], (n - n // 2, 3)),
    ])
    return np.round(points, int(rng.integers(3, 17)))  # rounding puts many points exactly on faces


# -- kernels -----------------------------------------------------------------------------------
@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), kind=st.sampled_from("ABC"), length=st.floats(1e-4, 0.05),
       scale=st.sampled_from([0.0, 1e-3, 0.01]))
def test_move_matches_twin_and_never_enters_a_solid(seed, kind, length, scale):
    world = WORLDS[kind]
    rng = np.random.default_rng(seed)
    points = near_solids(rng, 2000, world)
    points = points[world.is_free(points)]
    step = rng.normal(size=3)
    step *= length / np.linalg.norm(step)
    noise = rng.standard_normal((len(points), 3)).astype(np.float32)
    lower, upper = PK.solid_arrays(world)
    domain = (COARSE.lower, COARSE.upper)
    a, b = points.copy(), points.copy()
    hits_a = PK.move_blocked(a, step, noise, scale, lower, upper, TIPS, *domain, 1e-12)
    hits_b = PK.move_blocked_numpy(b, step, noise, scale, lower, upper, TIPS, *domain, 1e-12)
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)
    assert hits_a == hits_b
    assert np.all(world.is_free(a)), "a particle entered a solid"
    assert np.all(COARSE.contains(a))
    # Nothing moves further than its own step along any axis.
    assert np.all(np.abs(a - points) <= np.abs(step + scale * noise.astype(float)) + 1e-12)


def test_pushing_into_the_wall_stops_at_its_face_and_sliding_along_it_works():
    world = World.default("A")
    lower, upper = PK.solid_arrays(world)
    p = np.array([[0.003, 0.2, 0.1]])
    PK.move_blocked(p, np.array([-0.01, 0.0, 0.0]), np.zeros((1, 3), np.float32), 0.0, lower, upper, TIPS,
                    COARSE.lower, COARSE.upper, 1e-12)
    assert p[0, 0] == pytest.approx(0.0, abs=1e-11) and p[0, 0] > 0 and world.contact_feature(p[0]) == 1
    PK.move_blocked(p, np.array([-0.001, -0.05, 0.0]), np.zeros((1, 3), np.float32), 0.0, lower, upper, TIPS,
                    COARSE.lower, COARSE.upper, 1e-12)
    assert p[0, 1] == pytest.approx(0.15) and world.is_free(p[0])
    # Down to the socket's height, then sliding toward the socket (1 cm proud) stops at its side, where
    # the wall and the socket's edge toward -y are felt.
    for step in ([0.0, 0.0, -0.1], [0.0, -0.2, 0.0]):
        PK.move_blocked(p, np.array(step), np.zeros((1, 3), np.float32), 0.0, lower, upper, TIPS,
                        COARSE.lower, COARSE.upper, 1e-12)
    assert p[0, 1] == pytest.approx(0.0425 + 0.010, abs=1e-9) and p[0, 2] == pytest.approx(0.0)
    assert world.contact_feature(p[0]) == 1 | 4


def test_binned_histogram_equals_the_grid_histogram():
    rng = np.random.default_rng(0)
    grid = Grid.standard()
    points = rng.uniform([0.1, -0.2, -0.1], [0.3, 0.1, 0.05], (5000, 3))
    points[:10] = [0.55, 0.45, 0.25]  # on the grid's upper corner: clipped to the last cell
    weights = rng.random(5000)
    block, lo, subgrid = binned(points, weights, grid)
    full = histogram(points, weights, grid)
    view = tuple(slice(l, l + n) for l, n in zip(lo, block.shape))
    np.testing.assert_allclose(block, full[view], rtol=1e-12, atol=1e-15)
    assert full.sum() == pytest.approx(full[view].sum())
    np.testing.assert_allclose(subgrid.lower, grid.lower + lo * grid.resolution)
    twin, twin_lo = PK.bin_weights_numpy(points, weights, grid.lower, grid.resolution, np.array(grid.shape))
    np.testing.assert_allclose(twin, block, rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(twin_lo, lo)


# -- the filter --------------------------------------------------------------------------------
def test_measurement_model_is_the_contact_likelihood_at_the_particles():
    world = World.default("A")
    f = ParticleFilter(world, 4000, grid=COARSE, miss=0.01)
    f.reset(Box([0.0, -0.1, -0.1], [0.06, 0.1, 0.1]), np.random.default_rng(0))
    model = ContactLikelihood(world, band=0.01, miss=0.01)  # the default band: half the 2 cm cell
    for feature in (0, 1, 2, 4, 8, 16, 1 | 4, 31):
        np.testing.assert_array_equal(f.log_likelihood(feature), model.log_at_points(f.particles, feature))


def test_update_reweights_by_the_likelihood_in_log_space():
    world = World.default("A")
    f = ParticleFilter(world, 2000, grid=COARSE, ess_threshold=0.0)
    f.reset(Box([0.0, -0.3, -0.1], [0.05, 0.3, 0.1]), np.random.default_rng(1))
    prior = f.weights.copy()
    log_lik = f.log_likelihood(1)
    evidence = f.update(1)
    expected = prior * np.exp(log_lik)
    assert evidence == pytest.approx(np.log(expected.sum()))
    np.testing.assert_allclose(f.weights, expected / expected.sum(), rtol=1e-12)
    assert f.update(1) == 0.0  # the same feature from the same place is skipped, as in the PMF


def test_motion_noise_has_the_model_variance_in_free_space():
    world = World.default("A")
    motion = MotionModel(noise_per_metre=1e-3)
    f = ParticleFilter(world, 20_000, grid=COARSE, motion=motion)
    f.reset(Box([0.30, -0.01, 0.0], [0.30 + 1e-9, 0.01, 0.02]), np.random.default_rng(2))
    start = f.particles.copy()
    velocity = np.array([-0.05, 0.0, 0.0])
    for _ in range(100):
        f.predict(velocity, 0.01)  # 5 cm in 100 steps, far from the wall
    displacement = f.particles - start
    np.testing.assert_allclose(displacement.mean(axis=0), [-0.05, 0.0, 0.0], atol=3e-4)
    np.testing.assert_allclose(displacement.var(axis=0), motion.variance(np.array([0.05, 0, 0])), rtol=0.05)


def test_belief_is_computed_before_resampling():
    world = World.default("A")
    prior = Box([0.0, -0.3, -0.1], [0.05, 0.3, 0.1])
    keep = ParticleFilter(world, 3000, grid=COARSE, ess_threshold=0.0)
    always = ParticleFilter(world, 3000, grid=COARSE, ess_threshold=1.0, roughening=0.5)
    keep.reset(prior, np.random.default_rng(3))
    always.reset(prior, np.random.default_rng(3))
    for f in (keep, always):
        f.predict(np.array([-0.01, 0.0, 0.0]), 0.01)
        f.update(1)
    assert always.resamples_ == 1 and keep.resamples_ == 0
    np.testing.assert_array_equal(always.belief().as_vector(), keep.belief().as_vector())
    assert always.hpd_mass(keep.belief().map_position) == keep.hpd_mass(keep.belief().map_position)
    np.testing.assert_allclose(always.weights, 1.0 / 3000)
    # Roughening jitters the copies apart; they stay out of the solids.
    assert len(np.unique(always.particles, axis=0)) == 3000
    assert np.all(world.is_free(always.particles))


@pytest.mark.parametrize("scheme", ["multinomial", "stratified", "systematic", "residual"])
def test_every_scheme_tracks_a_short_search(scheme):
    world = World.default("A")
    start, moves = standard_script()
    path = run_script(world, start, moves[:2])  # approach and slide down along the wall
    f = ParticleFilter(world, 3000, grid=COARSE, resampling=scheme, ess_threshold=0.9)
    f.reset(START, np.random.default_rng(4))
    for v, y in zip(path.velocities, path.features):
        f.predict(v, path.dt)
        f.update(int(y))
    assert f.resamples_ >= 1 and f.recoveries_ == 0
    # In contact the cloud sits on the wall's face: x is known to a fraction of the 1 cm band.
    assert abs(f.belief().mean[0] - path.positions[-1, 0]) < 0.01


def test_unexplained_measurements_are_recovered_and_counted(caplog):
    world = World.default("A")
    f = ParticleFilter(world, 2000, grid=COARSE)
    f.reset(START, np.random.default_rng(5))  # 40 cm from the wall: nothing explains a contact there
    with caplog.at_level(logging.WARNING):
        evidence = f.update(1)
    assert f.recoveries_ == 1 and "unexplained" in caplog.text
    assert np.isfinite(evidence) and np.all(np.isfinite(f.weights)) and f.weights.sum() == pytest.approx(1.0)
    belief = f.belief()
    assert np.all(np.isfinite(belief.as_vector()))
    assert belief.map_position[0] < 0.05  # restarted on the wall's face
    # A code nothing on this grid produces (surface and all four edges at once: no cell of socket C's
    # flat world has it) is ignored, not NaN.
    f = ParticleFilter(World.default("C"), 2000, grid=COARSE)
    f.reset(START, np.random.default_rng(5))
    f.update(1)
    before = f.belief().as_vector()
    with caplog.at_level(logging.WARNING):
        f.update(31)
    assert f.recoveries_ == 2 and "explained by no cell" in caplog.text
    np.testing.assert_array_equal(f.belief().as_vector(), before)


def test_scripted_search_localises_the_plug():
    """The correctness path of the PMF: approach, slide down, slide to the socket's edge, onto the socket."""
    world = World.default("A")
    start, moves = standard_script()
    path = run_script(world, start, moves)
    f = ParticleFilter(world, 5000, grid=Grid.standard(), roughening=0.2)
    f.reset(START, np.random.default_rng(6))
    entropy = []
    for v, y in zip(path.velocities, path.features):
        f.predict(v, path.dt)
        f.update(int(y))
        entropy.append(f.belief().entropy)
    entropy = np.array(entropy)
    first_contact = int(np.argmax(path.features & 1))
    first_edge = int(np.argmax(path.features & 30))
    assert entropy[first_contact + 1] < entropy[first_contact - 1] - 1.0
    assert entropy[first_edge + 1] < entropy[first_edge - 1] and entropy[first_edge + 10] < entropy[first_edge - 1] - 2.0
    # The socket's side edge fixes x and y; z stays ambiguous along the edge (its 8.5 cm height).
    error = f.belief().map_position - path.positions[-1]
    assert np.all(np.abs(error[:2]) < 0.015) and abs(error[2]) < 0.045 and f.recoveries_ == 0


def test_constructor_and_reset_refuse_bad_arguments():
    world = World.default("A")
    for kwargs, name in [({"n_particles": 0}, "n_particles"), ({"n_particles": 2.5}, "n_particles"),
                         ({"resampling": "bootstrap"}, "resampling"), ({"ess_threshold": 1.5}, "ess_threshold"),
                         ({"roughening": -1.0}, "roughening"), ({"entropy": "renyi"}, "entropy"),
                         ({"grid": "standard"}, "grid"), ({"miss": 0.0}, "miss"), ({"band": -0.01}, "band"),
                         ({"recovery_std": 0.0}, "recovery_std"), ({"measurement_length": -1.0}, "measurement_length")]:
        with pytest.raises(ValueError, match=name):
            ParticleFilter(world, **kwargs)
    with pytest.raises(ValueError, match="world"):
        ParticleFilter("world")
    f = ParticleFilter(world, 100, grid=COARSE)
    with pytest.raises(RuntimeError, match="reset"):
        f.belief()
    with pytest.raises(ValueError, match="rng"):
        f.reset(START, None)
    with pytest.raises(ValueError, match="prior pdf"):
        f.reset(np.zeros(COARSE.shape), np.random.default_rng(0))
    with pytest.raises(ValueError, match="prior box"):
        f.reset(Box([-0.1, -0.3, -0.1], [0.05, 0.3, 0.1]), np.random.default_rng(0))  # leaves the grid
    with pytest.raises(ValueError, match="prior box"):
        f.reset(Box([0.001, -0.02, -0.02], [0.009, 0.02, 0.02]), np.random.default_rng(0))  # in the socket
