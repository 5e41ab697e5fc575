"""The point-mass filter's step kernels (estimation/_pmf_step.py) against their NumPy twins, and the
filter's methods and replay, which call them."""
import numpy as np
import pytest

from pbdpomdp.estimation import ACTIVE_THRESHOLD, Grid, PointMassFilter
from pbdpomdp.estimation.models import MotionModel
from pbdpomdp.estimation import _pmf_step as S
from pbdpomdp.io.dataset import Demonstration
from pbdpomdp.world import Box, World

PRIOR = Box((0.0, -0.1, -0.05), (0.08, 0.1, 0.12))


def fresh(threshold=ACTIVE_THRESHOLD, entropy="gaussian"):
    filt = PointMassFilter(World(socket="A"), Grid.standard(0.02), active_threshold=threshold, entropy=entropy)
    filt.reset(PRIOR)
    for feature in range(32):
        filt.fill_table(feature)
    return filt


def copy_state(filt):
    return tuple(a.copy() for a in filt._state())


def assert_states_close(a, b):
    names = ("pdfs", "bbox", "offset", "pressed", "scal", "flags", "cache", "mode", "rng")
    for name, x, y in zip(names, a, b):
        np.testing.assert_allclose(x, y, rtol=1e-9, atol=1e-15, err_msg=name)


def walk(rng, n):
    """Velocities (m/s) that sweep toward and along the wall, and feature codes that change now and then."""
    velocity = rng.normal([-0.02, 0.0, 0.0], 0.02, (n, 3))
    features = np.where(rng.random(n) < 0.7, 0, rng.choice([1, 3, 5, 9, 17], n))
    return velocity, features


@pytest.mark.parametrize("threshold", [0.0, ACTIVE_THRESHOLD])
@pytest.mark.parametrize("entropy", ["gaussian", "exact"])
def test_predict_update_belief_kernels_are_their_numpy_twins(threshold, entropy):
    filt = fresh(threshold, entropy)
    model, params = filt._model(), filt.kernel_params()
    fast, slow = copy_state(filt), copy_state(filt)
    rng = np.random.default_rng(5)
    velocity, features = walk(rng, 120)
    out_fast, out_slow = np.empty(8), np.empty(8)
    statuses = set()
    for v, feature in zip(velocity, features):
        d = v * 0.05
        variance = 1e-4 * float(np.linalg.norm(d))
        S.predict(fast, model, params, *d, variance)
        S.predict_numpy(slow, model, params, *d, variance)
        assert_states_close(fast, slow)
        a, b = S.update(fast, model, params, int(feature)), S.update_numpy(slow, model, params, int(feature))
        assert a == b
        statuses.add(a)
        if a == S.UNEXPLAINED:
            break  # the recovery is Python (scipy), tested with the filter
        assert_states_close(fast, slow)
        assert S.belief(fast, model, params, out_fast) == S.belief_numpy(slow, model, params, out_slow) == S.BELIEF_OK
        np.testing.assert_allclose(out_fast, out_slow, rtol=1e-9, atol=1e-12)
    assert {S.SKIPPED, S.APPLIED} <= statuses


def test_shift_moves_a_cached_belief_with_unblocked_mass():
    filt = fresh()
    model, params = filt._model(), filt.kernel_params()
    state = filt._state()
    out = np.empty(8)
    S.belief(state, model, params, out)
    before = filt._cache.copy()
    held = S.shift(state, model, params, 0, 1)  # +x, away from the wall: nothing is blocked
    assert held == 0.0 and filt._flags[S.CACHE_VALID] == 1
    np.testing.assert_allclose(filt._cache[S.C_MAP:S.C_MAP + 3] - before[S.C_MAP:S.C_MAP + 3], [0.02, 0, 0])
    cached = filt._cache.copy()
    filt._flags[S.CACHE_VALID] = 0
    S.belief(state, model, params, out)  # recomputed from the moved masses: the same belief
    np.testing.assert_allclose(filt._cache, cached, rtol=1e-9, atol=1e-12)


def test_anchor_puts_the_offset_on_the_touched_wall():
    filt = fresh(0.0)
    for _ in range(40):  # slide the density into the wall (x = 0)
        filt.predict(np.array([-0.05, 0.0, 0.0]), 0.1)
    filt.update(1)  # surface contact: pressed against the wall (−x side)
    assert filt._pressed[0, 0]
    position = filt.belief().map_position
    assert filt.world.is_free(position) and not filt.world.is_free(position - np.array([2e-6, 0, 0]))


def test_replay_is_the_methods_loop():
    rng = np.random.default_rng(9)
    velocity, features = walk(rng, 300)
    dt = np.full(300, 0.02)
    replayed = fresh().replay(velocity, dt, features)
    filt = fresh()
    rows = []
    for v, d, feature in zip(velocity, dt, features):
        filt.predict(v, d)
        filt.update(int(feature))
        rows.append(filt.belief().as_vector())
    np.testing.assert_allclose(replayed, np.array(rows), rtol=1e-12, atol=1e-12)


def test_replay_recovers_and_demonstrations_use_it():
    """A reading far from the prior (a wall contact 6 cm beyond it): the replay's recovery, as the methods'."""
    velocity = np.zeros((20, 3))
    features = np.zeros(20, dtype=np.int64)
    features[10:] = 1
    prior = Box((0.2, -0.1, -0.05), (0.3, 0.1, 0.12))
    a, b = fresh(), fresh()
    a.reset(prior)
    b.reset(prior)
    replayed = a.replay(velocity, np.full(20, 0.01), features)
    rows = []
    for f in features:
        b.predict(np.zeros(3), 0.01)
        b.update(int(f))
        rows.append(b.belief().as_vector())
    assert a.recoveries_ == b.recoveries_ >= 1
    np.testing.assert_allclose(replayed, np.array(rows), rtol=1e-12, atol=1e-12)
    with pytest.raises(ValueError, match="dt >= 0"):
        a.replay(velocity, np.full(20, -0.01), features)
    assert Demonstration is not None  # the replay is what Demonstration.with_beliefs calls (tests/io)


# -- the belief as the authors computed it: mode rules, open border, their motion noise ------------------
START_REGION = Box((0.40, -0.40, 0.05), (0.50, 0.40, 0.20))


def standard(**options):
    filt = PointMassFilter(World(socket="A"), Grid.standard(), active_threshold=ACTIVE_THRESHOLD, **options)
    filt.reset(START_REGION, np.random.default_rng(3))
    return filt


def flatness(filt):
    """The mean mass of the highest y column holding mass over the mean mass of the middle column (1: a
    flat belief; the wall border's pile-up doubles the border column)."""
    pdf = filt.pdf
    columns = pdf.sum(axis=(0, 2))
    held = np.flatnonzero(columns > 1e-6 * columns.max())
    return columns[held[-1]] / columns[held[len(held) // 2]]


@pytest.mark.parametrize("border, flat", [("open", True), ("wall", False)])
def test_a_flat_belief_moved_sideways_stays_flat_with_an_open_border(border, flat):
    filt = standard(border=border, mode="centroid")
    for _ in range(60):  # 6 cm toward +y: the start region's edge (0.40) crosses the grid's (0.45)
        filt.predict(np.array([0.0, 0.1, 0.0]), 0.01)
        filt.update(0)
    if flat:
        assert flatness(filt) < 1.05 and filt.left_mass_ > 0.01
        assert abs(filt.belief().map_position[1] - 0.06) < 0.02  # the flat belief's centre, moved
    else:
        assert flatness(filt) > 1.9 and filt.left_mass_ == 0.0  # the border column piles up (1.99x)
        assert filt.belief().map_position[1] > 0.4
    assert abs(filt.pdf.sum() - 1.0) < 1e-9


def test_the_sticky_mode_is_drawn_from_the_generator_carried_and_redrawn():
    modes = []
    for seed in (1, 1, 2):
        filt = PointMassFilter(World(socket="A"), Grid.standard(), active_threshold=ACTIVE_THRESHOLD)
        filt.reset(START_REGION, np.random.default_rng(seed))
        modes.append(filt.belief().map_position)
    np.testing.assert_array_equal(modes[0], modes[1])  # the same seed, the same mode
    assert not np.array_equal(modes[0], modes[2])  # another seed, another mode of the flat belief
    inside = (START_REGION.lower[1] < modes[0][1] < START_REGION.upper[1])
    assert inside and abs(modes[0][1]) > 0.01 or abs(modes[2][1]) > 0.01  # not pinned to the centre
    filt = standard()
    filt.belief()
    first = filt.mode_cell_
    filt.predict(np.array([0.0, 0.0, 0.1]), 0.1)  # one cell up: the mode moves with its mass
    filt.update(0)
    np.testing.assert_array_equal(filt.mode_cell_, first + [0, 0, 1])
    assert np.allclose(filt.belief().map_position, filt.grid.position_of(first + [0, 0, 1]) + filt.offset)
    # A reading its cell explains badly (a contact where the mode is in free space) redraws it.
    for _ in range(80):
        filt.predict(np.array([-0.06, 0.0, 0.0]), 0.1)
        filt.update(0)
    filt.update(1)  # pressed on the wall: only the wall's layer of cells keeps its mass
    after = filt.mode_cell_
    pdf = filt.pdf
    assert pdf[tuple(after)] >= 0.8 * pdf.max()


def test_a_no_contact_reading_removes_the_mass_in_the_contact_band():
    filt = standard(mode="centroid")
    for _ in range(45):  # slide the start region onto the wall: part of it in the contact band
        filt.predict(np.array([-0.1, 0.0, 0.0]), 0.1)
    likelihood = filt.cells_.for_feature(0)
    band = likelihood < 0.6  # the wall's layer: half or more of each cell's sub-samples touch it
    before = filt.pdf
    assert before[band].sum() > 0.5  # the mass slid onto the wall sits in that layer
    filt.update(0)  # no contact felt: the touching sub-samples' share of it goes (factor ε = 1e-3)
    after = filt.pdf
    evidence = float((before * likelihood).sum())
    np.testing.assert_allclose(after[band], before[band] * likelihood[band] / evidence, rtol=1e-9, atol=1e-18)
    assert after[band].sum() < 0.75 * before[band].sum()


def test_the_convolution_motion_model_adds_its_variance_after_a_contact_every_3_cm():
    from pbdpomdp.estimation.models import ConvolutionMotionModel

    filt = standard(motion=ConvolutionMotionModel(kernel_variance=1e-4, every=0.03), mode="centroid")
    spread = lambda: float(filt.belief().covariance[0, 0])  # noqa: E731  (x: 10 cm wide, off the walls)
    before = spread()
    for _ in range(10):  # 4 cm down before any contact: no noise
        filt.predict(np.array([0.0, 0.0, -0.04]), 0.1)
        filt.update(0)
    assert spread() == pytest.approx(before, rel=1e-9)
    filt._flags[S.SENSED] = 1  # as after a contact reading
    filt.predict(np.array([0.0, 0.0, -0.04]), 0.1)  # 4.4 cm travelled (as the C++ counts): convolved (1e-4 m²)
    assert spread() == pytest.approx(before + 1e-4, rel=0.01)
    for _ in range(7):  # 2.8 cm more: not yet again
        filt.predict(np.array([0.0, 0.0, -0.04]), 0.1)
    assert spread() == pytest.approx(before + 1e-4, rel=0.01)
    filt.predict(np.array([0.0, 0.0, -0.04]), 0.1)  # 3.2 cm: the second convolution
    assert spread() == pytest.approx(before + 2e-4, rel=0.01)


def test_the_open_border_keeps_the_mass_against_a_wall_behind_it_and_the_twins_agree():
    """A grid that ends at the wall's face (x = 0): pushing into the wall keeps every bit of the mass (the
    cells beyond that border are solid), while a sideways move across the free +y border takes mass off
    the grid; kernel and NumPy twin agree step by step on both."""
    world = World.default("A")
    grid = Grid([0.0, -0.1, -0.08], [0.06, 0.1, 0.08], 0.004)
    filt = PointMassFilter(world, grid, mode="centroid")
    filt.reset(Box([0.004, 0.03, -0.03], [0.012, 0.07, 0.03]))
    model, params = filt._model(), filt.kernel_params()
    fast, slow = copy_state(filt), copy_state(filt)
    for step in range(60):
        d = np.array([-0.002, 0.0 if step < 20 else 0.001, 0.0])
        S.predict(fast, model, params, *d, 1e-4 * float(np.linalg.norm(d)))
        S.predict_numpy(slow, model, params, *d, 1e-4 * float(np.linalg.norm(d)))
        assert_states_close(fast, slow)
        if step == 19:  # pressed into the wall for 4 cm: nothing left through the x border
            assert fast[4][S.LEFT] < 1e-12 and abs(fast[0][fast[5][S.WHICH]].sum() - 1.0) < 1e-12
    assert fast[4][S.LEFT] > 0.05  # then 4 cm toward +y: the +y border (y = 0.1) let mass out
    assert abs(fast[0][fast[5][S.WHICH]].sum() - 1.0) < 1e-9 and fast[4][S.RESTARTS] == 0


@pytest.mark.parametrize("dt", [1e4, 1e5, 1e6])
def test_a_huge_dt_is_one_pass_per_axis_or_a_clear_refusal(dt):
    """predict(v, dt) carries the whole cells of v·dt in one pass per axis: a 10 cm move in one call moves
    a free-space density rigidly by 10 cm (what 20 calls of 5 mm do); beyond the whole grid it refuses."""
    grid = Grid([0.05, -0.2, -0.2], [0.3, 0.2, 0.2], 0.01)
    box = Box([0.1, -0.05, -0.05], [0.15, 0.0, 0.0])
    one, many = (PointMassFilter(World.default("A"), grid, mode="centroid", motion=MotionModel(0.0)) for _ in "ab")
    one.reset(box)
    many.reset(box)
    one.predict(np.array([0.0, 0.1 / dt, 0.0]), dt)
    for _ in range(20):
        many.predict(np.array([0.0, 0.5, 0.0]), 0.01)
    np.testing.assert_allclose(one.pdf, many.pdf, rtol=0, atol=1e-15)
    assert one.belief().mean[1] == pytest.approx(box.lower[1] / 2 + box.upper[1] / 2 + 0.1, abs=1e-9)
    with pytest.raises(ValueError, match="beyond the whole grid"):
        one.predict(np.array([0.0, 1.0 / dt, 0.0]), dt)  # 1 m: more than the grid's 0.4 m


def test_a_move_of_many_cells_into_the_wall_stops_at_it_and_the_twins_agree():
    """A 6 cm move toward the wall in one call: the mass stops at the wall's face (pressed), the kernel and
    its twin agree, and the sticky mode is carried to the face with it."""
    grid = Grid([0.0, -0.1, -0.1], [0.1, 0.1, 0.1], 0.01)
    filt = PointMassFilter(World.default("A"), grid, motion=MotionModel(0.0))
    filt.reset(Box([0.03, 0.06, -0.02], [0.06, 0.09, 0.02]), np.random.default_rng(3))  # beside the socket
    filt.belief()  # draws the sticky mode
    model, params = filt._model(), filt.kernel_params()
    fast, slow = copy_state(filt), copy_state(filt)
    S.predict(fast, model, params, -0.06, 0.0, 0.0, 0.0)
    S.predict_numpy(slow, model, params, -0.06, 0.0, 0.0, 0.0)
    assert_states_close(fast, slow)
    pdf = fast[0][fast[5][S.WHICH]]
    assert abs(pdf.sum() - 1.0) < 1e-12 and pdf[0].sum() == pytest.approx(1.0)  # all in the first column
    assert fast[3][0, 0] and fast[7][0] == 0  # pressed at the wall, and the mode with it
