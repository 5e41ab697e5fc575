"""Every numba kernel agrees with its NumPy twin to 1e-10 on random grids, masses and boxes."""
import numpy as np
from hypothesis import given, settings, strategies as st

from pbdpomdp.estimation import _kernels as K


@st.composite
def grids(draw):
    shape = tuple(draw(st.integers(2, 7)) for _ in range(3))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    free = rng.random(shape) > 0.25
    pdf = rng.random(shape) * free
    pdf[rng.random(shape) < 0.2] = 0.0
    lo = [int(rng.integers(0, n)) for n in shape]
    hi = [int(rng.integers(l + 1, n + 1)) for l, n in zip(lo, shape)]
    bbox = np.array([lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]], dtype=np.int64)
    inside = np.zeros(shape, dtype=bool)
    inside[bbox[0]:bbox[1], bbox[2]:bbox[3], bbox[4]:bbox[5]] = True
    pdf = np.ascontiguousarray(pdf * inside)  # the caller's invariant: no mass outside bbox
    return pdf, free, bbox, rng


STEPS = [(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1)]


@settings(max_examples=80, deadline=None)
@given(grids(), st.sampled_from(STEPS), st.integers(1, 9), st.booleans())
def test_shift_by_n_cells_matches_twin_and_conserves_mass(case, step, cells, open_border):
    """n cells in one pass: the kernel is its twin (a step-by-step walk), the mass is kept or counted as
    left, nothing lands on a solid cell, and n = 1 on a closed border is the one-cell shift (a cell's
    mass moves to its neighbour unless that is solid or off the grid)."""
    pdf, free, bbox, rng = case
    beyond = None
    if open_border:
        beyond = rng.random(tuple(n + 2 for n in pdf.shape)) > 0.5
    blocked = K.blocked_neighbours(free, *step, beyond)
    axis, sign = int(np.flatnonzero(step)[0]), int(sum(step))
    a, b = np.zeros_like(pdf), np.zeros_like(pdf)
    held_a, left_a = K.shift_blocked_by(pdf, a, blocked, axis, sign, cells, bbox)
    held_b, left_b = K.shift_blocked_by_numpy(pdf, b, blocked, axis, sign, cells, bbox)
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-10)
    assert abs(held_a - held_b) < 1e-10 and abs(left_a - left_b) < 1e-10
    assert abs(a.sum() + left_a - pdf.sum()) < 1e-10
    assert np.all(a[~free] == 0.0)
    if not open_border:
        assert left_a == 0.0
        if cells == 1:
            expected = np.where(blocked == 1, pdf, 0.0)
            moved = np.where(blocked == 1, 0.0, pdf)
            expected += np.roll(moved, sign, axis=axis)  # (nothing wraps: off-grid targets are blocked)
            np.testing.assert_allclose(a, expected, rtol=0, atol=1e-15)


@settings(max_examples=60, deadline=None)
@given(grids(), st.floats(0.0, 1.0 / 6.0))
def test_diffuse_matches_twin_and_conserves_mass(case, a_value):
    pdf, free, bbox, _ = case
    n_blocked = sum(K.blocked_neighbours(free, *s) for s in STEPS).astype(np.uint8)
    a, b = np.zeros_like(pdf), np.zeros_like(pdf)
    K.diffuse_blocked(pdf, a, free, n_blocked, a_value, bbox)
    K.diffuse_blocked_numpy(pdf, b, free, n_blocked, a_value, bbox)
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-10)
    assert abs(a.sum() - pdf.sum()) < 1e-10
    assert np.all(a >= 0) and np.all(a[~free] == 0.0)


@settings(max_examples=60, deadline=None)
@given(grids())
def test_multiply_total_matches_twin(case):
    pdf, free, bbox, rng = case
    likelihood = rng.random(pdf.shape)
    a, b = pdf.copy(), pdf.copy()
    ta = K.multiply_total(a, likelihood, 0.5, bbox)
    tb = K.multiply_total_numpy(b, likelihood, 0.5, bbox)
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-10)
    np.testing.assert_allclose(ta, tb, rtol=0, atol=1e-10)


@settings(max_examples=60, deadline=None)
@given(grids(), st.booleans(), st.floats(1e-6, 0.5))
def test_scale_crop_matches_twin(case, crop, threshold):
    pdf, free, bbox, _ = case
    a, b = pdf.copy(), pdf.copy()
    box_a, drop_a = K.scale_crop(a, 0.7, threshold, crop, bbox)
    box_b, drop_b = K.scale_crop_numpy(b, 0.7, threshold, crop, bbox)
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-10)
    np.testing.assert_array_equal(box_a, box_b)
    assert abs(drop_a - drop_b) < 1e-10
    assert abs(a.sum() + drop_a - 0.7 * pdf.sum()) < 1e-10


@settings(max_examples=60, deadline=None)
@given(grids(), st.booleans())
def test_moments_match_twin(case, with_plogp):
    pdf, free, bbox, _ = case
    if pdf.sum() == 0:
        pdf[bbox[0], bbox[2], bbox[4]] = 1.0
    lower, res = np.array([0.1, -0.2, 0.3]), 0.01
    got = K.moments(pdf, bbox, lower, res, with_plogp)
    want = K.moments_numpy(pdf, bbox, lower, res, with_plogp)
    for g, w in zip(got, want):
        np.testing.assert_allclose(g, w, rtol=1e-9, atol=1e-10)


@settings(max_examples=60, deadline=None)
@given(grids())
def test_map_index_and_mass_above_match_twins(case):
    pdf, free, bbox, rng = case
    if pdf.sum() == 0:
        pdf[bbox[0], bbox[2], bbox[4]] = 1.0
    if rng.random() < 0.5:  # make ties
        pdf = np.where(pdf > 0, np.round(pdf, 1), 0.0)
        if pdf.sum() == 0:
            pdf[bbox[0], bbox[2], bbox[4]] = 1.0
    np.testing.assert_array_equal(K.map_index(pdf, bbox, 1e-9), K.map_index_numpy(pdf, bbox, 1e-9))
    level = float(rng.random() * pdf.max())
    np.testing.assert_allclose(K.mass_above(pdf, bbox, level), K.mass_above_numpy(pdf, bbox, level), atol=1e-10)
    assert K.mass_above(pdf, bbox, -1.0)[0] == K.mass_above(pdf, bbox, -1.0)[1]


def test_map_of_a_uniform_box_is_its_centre():
    pdf = np.zeros((9, 9, 9))
    pdf[2:7, 1:8, 3:6] = 1.0
    bbox = np.array([0, 9, 0, 9, 0, 9])
    np.testing.assert_array_equal(K.map_index(pdf, bbox, 1e-9), [4, 4, 4])


def test_zero_outside_keeps_inner_box_only():
    array = np.ones((4, 4, 4))
    K.zero_outside(array, np.array([0, 4, 0, 4, 0, 4]), np.array([1, 3, 1, 3, 1, 3]))
    assert array.sum() == 8 and array[1:3, 1:3, 1:3].sum() == 8


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from([(0, 0, 0), (1, 0, -1), (-1, 1, 0), (1, 1, 1)]))
def test_cell_likelihood_matches_twin(seed, shift):
    rng = np.random.default_rng(seed)
    shape = tuple(int(n) for n in rng.integers(1, 5, size=3))
    codes = rng.integers(0, 32, size=tuple(2 * n for n in shape)).astype(np.uint8)
    fits = rng.random(codes.shape) < 0.6
    free = rng.random(shape) < 0.8
    per_code = rng.random(32)
    fast, twin = np.empty(shape), np.empty(shape)
    K.cell_likelihood(codes, fits, per_code, np.array(shift, dtype=np.int64), free, fast)
    K.cell_likelihood_numpy(codes, fits, per_code, shift, free, twin)
    np.testing.assert_allclose(fast, twin, rtol=1e-12, atol=1e-15)
    assert np.all(fast[~free] == 0.0)


def test_cell_likelihood_averages_only_where_the_plug_fits():
    codes = np.zeros((2, 2, 2), dtype=np.uint8)
    codes[1] = 1
    per_code = np.zeros(32)
    per_code[1] = 1.0
    out = np.empty((1, 1, 1))
    fits = np.ones((2, 2, 2), dtype=bool)
    K.cell_likelihood(codes, fits, per_code, np.zeros(3, dtype=np.int64), np.ones((1, 1, 1), dtype=bool), out)
    assert out[0, 0, 0] == 0.5
    fits[0] = False  # the plug fits only on the code-1 half
    K.cell_likelihood(codes, fits, per_code, np.zeros(3, dtype=np.int64), np.ones((1, 1, 1), dtype=bool), out)
    assert out[0, 0, 0] == 1.0
    fits[...] = False  # fits nowhere: the plain mean
    K.cell_likelihood(codes, fits, per_code, np.zeros(3, dtype=np.int64), np.ones((1, 1, 1), dtype=bool), out)
    assert out[0, 0, 0] == 0.5


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.booleans(), st.sampled_from(["random", "ties", "near-ties", "many-ties"]))
def test_compress_stats_is_moments_and_map_index(seed, with_plogp, kind):
    rng = np.random.default_rng(seed)
    shape = (7, 6, 5) if kind != "many-ties" else (20, 18, 16)
    pdf = rng.random(shape) * (rng.random(shape) < 0.7)
    if kind == "ties":
        pdf[rng.random(shape) < 0.2] = pdf.max()
    elif kind == "near-ties":  # the maximum rises by less than the tolerance: earlier ties must drop out
        top = pdf.max() * 2
        pdf[1, 1, 1], pdf[5, 4, 3], pdf[6, 5, 4] = top, top * (1 + 0.5e-9), top * (1 + 1.5e-9)
    elif kind == "many-ties":  # more tied cells than the first pass remembers
        pdf[...] = 1.0
    bbox = np.array([1, shape[0], 0, shape[1] - 1, 1, shape[2]], dtype=np.int64)
    lower, res = np.array([-0.1, 0.2, 0.0]), 0.01
    got = K.compress_stats(pdf, bbox, lower, res, with_plogp, 1e-9)
    moments = K.moments(pdf, bbox, lower, res, with_plogp)
    for a, b in zip(got[:5], moments):
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-15)  # the same sums, reordered
    twin = K.compress_stats_numpy(pdf, bbox, lower, res, with_plogp, 1e-9)
    np.testing.assert_allclose(got[2], twin[2], rtol=1e-9, atol=1e-15)
    # The MAP: a tied cell nearest the tied set's centroid. Under fast math compress_stats divides the
    # index sums by the count as a product with its reciprocal, so of two cells equidistant from the
    # centroid (a symmetric tied set) it may take the other one than map_index: the same cell whenever
    # the nearest is unique, one of the equidistant nearest otherwise.
    nearest = _nearest_tied_cells(pdf, bbox, 1e-9)
    for index in (got[5], K.map_index(pdf, bbox, 1e-9), twin[5]):
        assert tuple(int(v) for v in index) in nearest
    if len(nearest) == 1:
        np.testing.assert_array_equal(got[5], K.map_index(pdf, bbox, 1e-9))
        np.testing.assert_array_equal(got[5], twin[5])


def _nearest_tied_cells(pdf, bbox, rtol):
    """The tied cells (mass >= (1 - rtol) max over bbox) nearest the tied set's centroid, to round-off."""
    view = tuple(slice(bbox[2 * a], bbox[2 * a + 1]) for a in range(3))
    block = pdf[view]
    tied = np.argwhere(block >= (1.0 - rtol) * block.max()) + np.asarray(bbox)[0::2]
    d = ((tied - tied.mean(axis=0)) ** 2).sum(axis=1)
    return {tuple(int(v) for v in t) for t in tied[d <= d.min() * (1 + 1e-9) + 1e-12]}
