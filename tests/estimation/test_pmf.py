"""PointMassFilter: the scripted search keeps the truth in the 2-sigma region; entropy falls at contacts;
bad input is refused without changing the state; recovery, active region and read-only outputs."""
import logging

import numpy as np
import pytest

from pbdpomdp.estimation import ACTIVE_THRESHOLD, TWO_SIGMA_MASS, Grid, PointMassFilter
from pbdpomdp.estimation.scripted import run_script, standard_script
from pbdpomdp.world import Box, ContactFeature, World

PRIOR = Box([0.40, -0.40, 0.05], [0.50, 0.40, 0.20])


@pytest.fixture(scope="module")
def world():
    return World.default("A")


@pytest.fixture(scope="module")
def path(world):
    start, moves = standard_script(start_y=0.15, start_z=0.10)
    return run_script(world, start, moves)


def replay(filt, path):
    """Run the filter along the path; return per-step (entropy, hpd mass, feature)."""
    out = []
    for x, v, y in zip(path.positions, path.velocities, path.features):
        filt.predict(v, path.dt)
        filt.update(int(y))
        out.append((filt.belief().entropy, filt.hpd_mass(x), int(y)))
    return np.array(out)


def test_script_reaches_the_holes(world, path):
    assert world.is_connected(path.positions[-1])
    assert path.features.max() > 1  # an edge was felt


@pytest.mark.parametrize("options", [{}, {"active_threshold": ACTIVE_THRESHOLD}])
def test_truth_stays_in_two_sigma_and_entropy_falls_at_contacts(world, path, options):
    filt = PointMassFilter(world, **options)
    filt.reset(PRIOR, np.random.default_rng(0))
    trace = replay(filt, path)
    entropy, hpd, feature = trace[:, 0], trace[:, 1], trace[:, 2].astype(int)
    assert np.all(hpd < TWO_SIGMA_MASS), f"truth outside 2 sigma at steps {np.flatnonzero(hpd >= TWO_SIGMA_MASS)}"
    contact = int(np.argmax(feature & ContactFeature.SURFACE > 0))
    edge = int(np.argmax(feature > ContactFeature.SURFACE))
    assert 0 < contact < edge
    assert entropy[contact] < entropy[contact - 1] - 1.0  # first contact: about 1.9 nats
    assert entropy[edge] < entropy[edge - 1] - 0.5  # first edge
    assert filt.recoveries_ == 0
    if options:
        assert filt.dropped_mass_ / len(path.features) < 1e-6


def test_active_region_drops_less_than_1e6_per_step(world, path):
    filt = PointMassFilter(world, active_threshold=ACTIVE_THRESHOLD, measurement_length=0.0)
    filt.reset(PRIOR, None)
    worst = 0.0
    for v, y in zip(path.velocities[:600], path.features[:600]):
        filt.predict(v, path.dt)
        filt.update(int(y))
        worst = max(worst, filt.last_dropped_)
    assert worst < 1e-6
    box = filt.bbox_
    assert (box[1] - box[0]) * (box[3] - box[2]) * (box[5] - box[4]) < filt.grid.size


def test_motion_shifts_by_sub_cell_amounts_without_smearing(world):
    filt = PointMassFilter(world, motion=None, noise_batch=0.0)
    filt.reset(Box([0.30, 0.0, 0.0], [0.31, 0.01, 0.01]), None)
    start = filt.belief()
    for _ in range(30):  # 30 × 0.3 mm = 9 mm, in sub-cell steps
        filt.predict(np.array([-0.03, 0.0, 0.0]), 0.01)
    moved = filt.belief()
    assert moved.mean[0] == pytest.approx(start.mean[0] - 0.009, abs=1e-9)
    assert moved.map_position[0] == pytest.approx(start.map_position[0] - 0.009, abs=1e-9)
    # noise only from the motion model: q · 9 mm of variance, not numerical smearing
    expected_var = 1e-4 * 0.009 + 0.01**2 / 12
    assert moved.covariance[0, 0] == pytest.approx(expected_var, rel=0.05)


def test_mass_does_not_enter_solids(world):
    filt = PointMassFilter(world)
    filt.reset(Box([0.05, -0.02, -0.02], [0.07, 0.02, 0.02]), None)  # in front of socket A
    for _ in range(400):  # push 0.2 m into the socket
        filt.predict(np.array([-0.05, 0.0, 0.0]), 0.01)
    assert np.all(filt.pdf[~filt.cells_.free] == 0.0)
    assert filt.pdf.sum() == pytest.approx(1.0)
    assert filt.belief().mean[0] > 0.01  # held in front of the socket face


def test_unexplained_measurement_recovers_and_logs(world, caplog):
    filt = PointMassFilter(world)
    filt.reset(PRIOR, None)  # 0.4 m from the wall
    with caplog.at_level(logging.INFO):
        log_evidence = filt.update(int(ContactFeature.SURFACE))  # contact: impossible from the prior
    assert filt.recoveries_ == 1 and "unexplained" in caplog.text
    assert np.isfinite(log_evidence) and log_evidence < np.log(1e-2)
    pdf = filt.pdf
    assert np.all(np.isfinite(pdf)) and pdf.sum() == pytest.approx(1.0)
    assert filt.belief().map_position[0] < 0.02  # now believed at a surface


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda f: f.predict(np.array([np.nan, 0, 0]), 0.01), "velocity"),
        (lambda f: f.predict(np.array([np.inf, 0, 0]), 0.01), "velocity"),
        (lambda f: f.predict(np.zeros(2), 0.01), "velocity"),
        (lambda f: f.predict(np.zeros(3), -0.01), "dt"),
        (lambda f: f.predict(np.zeros(3), float("nan")), "dt"),
        (lambda f: f.update(32), "feature"),
        (lambda f: f.update(-1), "feature"),
        (lambda f: f.update(1.5), "feature"),
        (lambda f: f.reset(Box([0.4, -0.5, 0.0], [0.5, 0.4, 0.2]), None), "prior box"),
        (lambda f: f.reset(np.ones((3, 3, 3)), None), "prior pdf"),
        (lambda f: f.reset(-np.ones(Grid.standard().shape), None), "prior pdf"),
    ],
)
def test_bad_input_is_refused_and_state_unchanged(world, call, match):
    filt = PointMassFilter(world)
    filt.reset(PRIOR, None)
    filt.predict(np.array([-0.01, 0.002, 0.0]), 0.5)
    before_pdf, before = filt.pdf, filt.belief()
    with pytest.raises(ValueError, match=match):
        call(filt)
    np.testing.assert_array_equal(filt.pdf, before_pdf)
    np.testing.assert_array_equal(filt.belief().as_vector(), before.as_vector())


def test_outputs_are_snapshots_and_inputs_untouched(world):
    filt = PointMassFilter(world)
    filt.reset(PRIOR, None)
    velocity = np.array([-0.05, 0.01, 0.0])
    pdf = filt.pdf
    with pytest.raises(ValueError):
        pdf[0, 0, 0] = 1.0
    belief = filt.belief()
    filt.predict(velocity, 1.0)
    filt.update(0)
    assert velocity.tolist() == [-0.05, 0.01, 0.0]
    assert belief.mean[0] == pytest.approx(filt.belief().mean[0] + 0.05, abs=0.01)  # old snapshot kept


def test_deterministic(world, path):
    beliefs = []
    for _ in range(2):
        filt = PointMassFilter(world)
        filt.reset(PRIOR, np.random.default_rng(5))
        for v, y in zip(path.velocities[:950], path.features[:950]):
            filt.predict(v, path.dt)
            filt.update(int(y))
        beliefs.append(filt.belief().as_vector())
    np.testing.assert_array_equal(beliefs[0], beliefs[1])


def test_use_before_reset_is_an_error(world):
    with pytest.raises(RuntimeError, match="reset"):
        PointMassFilter(world).belief()


def test_a_motion_model_subclass_sets_the_pending_noise(world):
    from pbdpomdp.estimation.models import MotionModel

    class Doubled(MotionModel):
        def variance(self, displacement):
            return 2.0 * super().variance(displacement)

    grid = Grid.standard(0.02)
    filters = [PointMassFilter(world, grid, motion=m, noise_batch=0.9) for m in (MotionModel(), Doubled())]
    widening = []
    for filt in filters:
        filt.reset(PRIOR)
        before = filt.belief().covariance
        filt.predict(np.array([-0.05, 0.01, 0.0]), 0.01)
        widening.append(np.diag(filt.belief().covariance - before))
    step = np.linalg.norm([-0.05e-2, 0.01e-2, 0.0])
    np.testing.assert_allclose(widening[0], 1e-4 * step, rtol=1e-6)
    np.testing.assert_allclose(widening[1], 2.0 * widening[0], rtol=1e-9)
