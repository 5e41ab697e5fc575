"""The PMF kernels rewritten for speed give, bit for bit, what the code they replaced gave.

``_old_*`` below are the kernels as they were (same numba flags); every output (arrays, boxes, sums)
must be equal, not close, on random grids, boxes and thresholds, with denormals, empty crops and ties.
"""
import numpy as np
import pytest
from numba import njit

from pbdpomdp.estimation import _kernels as K

DENORMAL_FLUSH = K.DENORMAL_FLUSH


@njit(cache=False)
def _old_zero_outside(array, outer, inner):
    for i in range(outer[0], outer[1]):
        for j in range(outer[2], outer[3]):
            for k in range(outer[4], outer[5]):
                if inner[0] <= i < inner[1] and inner[2] <= j < inner[3] and inner[4] <= k < inner[5]:
                    continue
                array[i, j, k] = 0.0


@njit(cache=False)
def _old_scale_crop(pdf, scale, threshold, crop, bbox):
    lo = np.array([bbox[1], bbox[3], bbox[5]])
    hi = np.array([bbox[0] - 1, bbox[2] - 1, bbox[4] - 1])
    dropped = 0.0
    for i in range(bbox[0], bbox[1]):
        for j in range(bbox[2], bbox[3]):
            for k in range(bbox[4], bbox[5]):
                v = pdf[i, j, k] * scale
                if v < DENORMAL_FLUSH:
                    dropped += v
                    v = 0.0
                pdf[i, j, k] = v
                if crop and v >= threshold:
                    if i < lo[0]:
                        lo[0] = i
                    if i > hi[0]:
                        hi[0] = i
                    if j < lo[1]:
                        lo[1] = j
                    if j > hi[1]:
                        hi[1] = j
                    if k < lo[2]:
                        lo[2] = k
                    if k > hi[2]:
                        hi[2] = k
    out = np.empty(6, dtype=np.int64)
    if not crop:
        for a in range(6):
            out[a] = bbox[a]
        return out, dropped
    if hi[0] < lo[0]:
        for a in range(6):
            out[a] = bbox[a]
        return out, dropped
    for a in range(3):
        out[2 * a] = lo[a]
        out[2 * a + 1] = hi[a] + 1
    for i in range(bbox[0], bbox[1]):
        for j in range(bbox[2], bbox[3]):
            for k in range(bbox[4], bbox[5]):
                if out[0] <= i < out[1] and out[2] <= j < out[3] and out[4] <= k < out[5]:
                    continue
                dropped += pdf[i, j, k]
                pdf[i, j, k] = 0.0
    return out, dropped


def _box(rng, shape):
    lo = [int(rng.integers(0, n)) for n in shape]
    hi = [int(rng.integers(l + 1, n + 1)) for l, n in zip(lo, shape)]
    return np.array([lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]], dtype=np.int64)


def _pdf(rng, shape, bbox, kind):
    pdf = rng.random(shape) ** 8  # spread over many decades, so a threshold crops
    pdf[rng.random(shape) < 0.3] = 0.0
    if kind == "denormal":
        pdf[rng.random(shape) < 0.3] = 1e-300
    elif kind == "peaked":
        pdf *= 1e-20
        pdf[tuple(rng.integers(0, n) for n in shape)] = 1.0
    inside = np.zeros(shape, dtype=bool)
    inside[bbox[0]:bbox[1], bbox[2]:bbox[3], bbox[4]:bbox[5]] = True
    return np.ascontiguousarray(pdf * inside)


@pytest.mark.parametrize("kind", ["random", "denormal", "peaked"])
def test_scale_crop_is_the_old_kernel_bit_for_bit(kind):
    rng = np.random.default_rng({"random": 1, "denormal": 2, "peaked": 3}[kind])
    for trial in range(400):
        shape = tuple(int(n) for n in rng.integers(1, 9, size=3))
        bbox = _box(rng, shape)
        pdf = _pdf(rng, shape, bbox, kind)
        crop = bool(rng.random() < 0.8)
        threshold = float(rng.choice([0.0, 1e-13, 1e-6, 0.01, 0.3, 2.0, 1e300]))
        scale = float(rng.choice([0.7, 1.0, 1e-290, 3.0]))
        a, b = pdf.copy(), pdf.copy()
        box_a, drop_a = K.scale_crop(a, scale, threshold, crop, bbox)
        box_b, drop_b = _old_scale_crop(b, scale, threshold, crop, bbox)
        assert np.array_equal(box_a, box_b) and box_a.dtype == box_b.dtype
        assert drop_a == drop_b
        assert np.array_equal(a, b)


def test_zero_outside_is_the_old_kernel():
    rng = np.random.default_rng(4)
    for trial in range(600):
        shape = tuple(int(n) for n in rng.integers(1, 9, size=3))
        outer = _box(rng, shape)
        if rng.random() < 0.5:  # inner inside outer (the filter's case)
            inner = np.array([int(rng.integers(outer[2 * a], outer[2 * a + 1] + 1)) for a in range(3)
                              for _ in range(2)], dtype=np.int64)
            inner[0::2], inner[1::2] = np.minimum(inner[0::2], inner[1::2]), np.maximum(inner[0::2], inner[1::2])
        else:  # anywhere, empty or overlapping
            inner = np.array(rng.integers(-2, 10, size=6), dtype=np.int64)
        a = rng.random(shape)
        b = a.copy()
        K.zero_outside(a, outer, inner)
        _old_zero_outside(b, outer, inner)
        assert np.array_equal(a, b)


@pytest.mark.parametrize("kind", ["random", "peaked", "ties"])
def test_compress_stats_map_index_without_the_third_pass(kind):
    """One tied cell: the index is the tied set's centroid, the cell the third pass finds."""
    rng = np.random.default_rng({"random": 5, "peaked": 6, "ties": 7}[kind])
    lower, res = np.array([-0.02, -0.45, -0.25]), 0.01
    singles = 0
    for trial in range(300):
        shape = tuple(int(n) for n in rng.integers(1, 12, size=3))
        bbox = _box(rng, shape)
        pdf = _pdf(rng, shape, bbox, "peaked" if kind == "peaked" else "random")
        if kind == "ties":
            pdf = np.where(pdf > 0, np.round(pdf, 1), 0.0)
        if pdf.sum() == 0:
            pdf[bbox[0], bbox[2], bbox[4]] = 1.0
        total, mean, cov, plogp, peak, index = K.compress_stats(pdf, bbox, lower, res, False, 1e-9)
        level = (1.0 - 1e-9) * peak
        tied = np.argwhere(pdf >= level)
        singles += len(tied) == 1
        centroid = tied.mean(axis=0)
        assert index.dtype == np.int64
        assert np.array_equal(index, K._nearest_tied(pdf, bbox, level, *centroid))
        assert np.array_equal(index, K.map_index(pdf, bbox, 1e-9))
    assert singles > 0
