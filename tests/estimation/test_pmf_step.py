"""The point-mass filter's step kernels (estimation/_pmf_step.py) against their NumPy twins, and the
filter's methods and replay, which call them."""
import numpy as np
import pytest

from pbdpomdp.estimation import ACTIVE_THRESHOLD, Grid, PointMassFilter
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
    names = ("pdfs", "bbox", "offset", "pressed", "scal", "flags", "cache")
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
