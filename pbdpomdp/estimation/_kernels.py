"""numba kernels of the point-mass filter, each with a plain NumPy twin that a test compares with it.

Conventions (house rule 4): pure functions over C-contiguous float64/bool arrays and scalars, no
objects, no RNG. A pdf is a (nx, ny, nz) array of cell masses; ``free`` marks the cells a plug centre
may occupy. Work is limited to a half-open index box ``bbox = (i0, i1, j0, j1, k0, k1)``; the mass
outside it is zero by the caller's invariant. A step ``(di, dj, dk)`` is a unit vector along one axis.

The measurement model of a cell (``cell_likelihood``) averages a per-point value over the cell's
3 × 3 × 3 points of the corner-aligned half-cell lattice (centre, face and edge centres, corners) with
the trapezoid weights ¼, ½, ¼ per axis, over the points where the plug fits (lattice code 32 = it does
not).

Motion (§4.3, motion model p(x_t | x_{t−1}, ẋ_t)) is applied as
* ``shift_blocked_by``: every cell's mass moves n cells along an axis in one pass, unless a solid or a
  closed border stops it first, where it stays (the plug is stopped by the surface, as in the
  simulator); across an open border it leaves the grid;
* ``diffuse_blocked``: one 7-point diffusion pass (a fraction a to each of the six neighbours,
  variance 2a cells² per axis); the part that would enter a solid or cross a closed border stays in its
  cell, the part sent across an open border leaves. Both conserve the mass that stays.
"""
from __future__ import annotations

import numpy as np
from numba import njit

__all__ = [
    "expand_bbox", "blocked_neighbours", "zero_outside",
    "shift_blocked_by", "shift_blocked_by_numpy",
    "diffuse_blocked", "diffuse_blocked_numpy",
    "multiply_total", "multiply_total_numpy",
    "scale_crop", "scale_crop_numpy",
    "moments", "moments_numpy",
    "map_index", "map_index_numpy",
    "mass_above", "mass_above_numpy",
    "cell_likelihood", "cell_likelihood_numpy",
    "compress_stats", "compress_stats_numpy",
]

DENORMAL_FLUSH = 1e-280  # masses below this are set to zero so that loops never run on denormals


@njit(cache=True)
def expand_bbox(bbox, shape, pad):
    """The index box grown by ``pad`` cells on every side, clipped to the grid ``shape``."""
    out = np.empty(6, dtype=np.int64)
    for a in range(3):
        out[2 * a] = max(bbox[2 * a] - pad, 0)
        out[2 * a + 1] = min(bbox[2 * a + 1] + pad, shape[a])
    return out


# ---------------------------------------------------------------------------------------------
def expand_bbox_numpy(bbox, shape, pad):
    """NumPy twin of :func:`expand_bbox`."""
    bbox = np.asarray(bbox, dtype=np.int64)
    lo = np.maximum(bbox[0::2] - pad, 0)
    hi = np.minimum(bbox[1::2] + pad, np.asarray(shape))
    return np.stack([lo, hi], axis=1).ravel()


def blocked_neighbours(free, di, dj, dk, beyond=None):
    """(nx, ny, nz) uint8: 1 where the cell c + (di, dj, dk) is solid, or off the grid — unless ``beyond``
    ((nx + 2, ny + 2, nz + 2) bool: ``free`` padded with the cells outside the grid) says that cell is
    free (an open border: mass moved across it leaves the grid) (set-up, NumPy)."""
    padded = np.zeros(tuple(n + 2 for n in free.shape), dtype=bool) if beyond is None else beyond.copy()
    padded[1:-1, 1:-1, 1:-1] = free
    nx, ny, nz = free.shape
    target = padded[1 + di:1 + di + nx, 1 + dj:1 + dj + ny, 1 + dk:1 + dk + nz]
    return np.ascontiguousarray(~target).astype(np.uint8)


@njit(cache=True)
def _at(axis, t, p, q):
    """The (i, j, k) index of position ``t`` along ``axis`` on the line (p, q) of the other two axes."""
    if axis == 0:
        return t, p, q
    if axis == 1:
        return p, t, q
    return p, q, t


@njit(cache=True)
def shift_blocked_by(src, dst, blocked, axis, sign, cells, bbox):
    """Shift the mass of ``src`` by ``cells`` (≥ 1) cells along ``axis`` (``sign`` ±1) into ``dst``, in
    one pass whatever ``cells``: each cell's mass moves until it has gone ``cells`` cells or the next
    cell is blocked, where it stays at the surface; mass carried across an open border leaves the grid.

    ``blocked[c]`` is 1 where c's neighbour along the move is solid or a closed border (the motion
    model's table for this axis and direction); ``src`` must be zero on solid cells. ``dst`` is written
    over ``bbox`` grown by ``cells`` cells (clipped). Returns (held, left): the mass stopped short by a
    surface and the mass that left the grid.
    """
    shape = np.array(src.shape)
    region = expand_bbox(bbox, shape, cells)
    for i in range(region[0], region[1]):
        for j in range(region[2], region[3]):
            for k in range(region[4], region[5]):
                dst[i, j, k] = 0.0
    n = shape[axis]
    a1, a2 = (1, 2) if axis == 0 else ((0, 2) if axis == 1 else (0, 1))
    lo, hi = bbox[2 * axis], bbox[2 * axis + 1]
    held = 0.0
    left = 0.0
    for p in range(bbox[2 * a1], bbox[2 * a1 + 1]):
        for q in range(bbox[2 * a2], bbox[2 * a2 + 1]):
            stop = -1  # the nearest blocked position at or ahead of t along the move, -1 if none yet
            if sign > 0:
                for t in range(min(n - 1, hi - 1 + cells), lo - 1, -1):
                    i, j, k = _at(axis, t, p, q)
                    if blocked[i, j, k]:
                        stop = t
                    if t < hi:
                        mass = src[i, j, k]
                        if mass != 0.0:
                            dest = t + cells
                            if stop >= 0 and stop < dest:
                                dest = stop
                                held += mass
                            if dest >= n:
                                left += mass
                            else:
                                i, j, k = _at(axis, dest, p, q)
                                dst[i, j, k] += mass
            else:
                for t in range(max(0, lo - cells), hi):
                    i, j, k = _at(axis, t, p, q)
                    if blocked[i, j, k]:
                        stop = t
                    if t >= lo:
                        mass = src[i, j, k]
                        if mass != 0.0:
                            dest = t - cells
                            if stop >= 0 and stop > dest:
                                dest = stop
                                held += mass
                            if dest < 0:
                                left += mass
                            else:
                                i, j, k = _at(axis, dest, p, q)
                                dst[i, j, k] += mass
    return held, left


def shift_blocked_by_numpy(src, dst, blocked, axis, sign, cells, bbox):
    """NumPy twin of :func:`shift_blocked_by` (every cell's mass walked step by step)."""
    shape = np.array(src.shape)
    region = expand_bbox_numpy(bbox, shape, cells)
    dst[region[0]:region[1], region[2]:region[3], region[4]:region[5]] = 0.0
    inside = np.zeros(src.shape, dtype=bool)
    inside[bbox[0]:bbox[1], bbox[2]:bbox[3], bbox[4]:bbox[5]] = True
    index = np.argwhere(inside & (src != 0.0))
    mass = src[tuple(index.T)]
    position = index.copy()
    moving = np.ones(len(index), dtype=bool)
    gone = np.zeros(len(index), dtype=bool)
    for _ in range(cells):
        stopped = moving & (blocked[tuple(position.T)] != 0)
        moving &= ~stopped
        position[moving, axis] += sign
        off = moving & ((position[:, axis] < 0) | (position[:, axis] >= shape[axis]))
        gone |= off
        moving &= ~off
        position[off, axis] -= sign  # (kept on the grid for the indexing above; its mass is gone)
    held = ~gone & (np.abs(position[:, axis] - index[:, axis]) < cells)
    np.add.at(dst, tuple(position[~gone].T), mass[~gone])
    return float(mass[held].sum()), float(mass[gone].sum())


@njit(cache=True)
def border_mass(pdf, bbox, axis, side, blocked):
    """Mass in the grid's border plane ``side`` (0: index 0, 1: the last) of ``axis``, within ``bbox``,
    of the cells whose neighbour across that border is open (``blocked`` = the motion's table along
    that direction is 0): the mass a move across the border takes off the grid (0 when the box does not
    reach that border)."""
    n = pdf.shape[axis]
    plane = 0 if side == 0 else n - 1
    if not (bbox[2 * axis] <= plane < bbox[2 * axis + 1]):
        return 0.0
    lo = np.empty(3, dtype=np.int64)
    hi = np.empty(3, dtype=np.int64)
    for a in range(3):
        lo[a], hi[a] = bbox[2 * a], bbox[2 * a + 1]
    lo[axis], hi[axis] = plane, plane + 1
    total = 0.0
    for i in range(lo[0], hi[0]):
        for j in range(lo[1], hi[1]):
            for k in range(lo[2], hi[2]):
                if blocked[i, j, k] == 0:
                    total += pdf[i, j, k]
    return total


# ---------------------------------------------------------------------------------------------
@njit(cache=True)
def diffuse_blocked(src, dst, free, n_blocked, a, bbox):
    """One 7-point diffusion pass: each cell sends a fraction ``a`` of its mass to each of its six
    neighbours and keeps 1 − 6a (0 ≤ a ≤ 1/6), so the variance grows by 2a cells² per axis.

    Mass that would enter a solid cell or leave the grid stays in its source cell: ``n_blocked[c]`` is
    the number of c's six neighbours that are solid or off the grid. ``dst`` is written over ``bbox``
    grown by one cell; ``src`` must be zero on solid cells.
    """
    nx, ny, nz = src.shape
    region = expand_bbox(bbox, np.array([nx, ny, nz]), 1)
    centre = 1.0 - 6.0 * a
    k0, k1 = region[4], region[5]
    for i in range(region[0], region[1]):
        for j in range(region[2], region[3]):
            # Neighbours off the grid are read as zero: hoist the i/j tests out of the k loop.
            im = i - 1 if i > 0 else -1
            ip = i + 1 if i < nx - 1 else -1
            jm = j - 1 if j > 0 else -1
            jp = j + 1 if j < ny - 1 else -1
            for k in range(k0, k1):
                incoming = 0.0
                if k > 0:
                    incoming += src[i, j, k - 1]
                if k < nz - 1:
                    incoming += src[i, j, k + 1]
                if im >= 0:
                    incoming += src[im, j, k]
                if ip >= 0:
                    incoming += src[ip, j, k]
                if jm >= 0:
                    incoming += src[i, jm, k]
                if jp >= 0:
                    incoming += src[i, jp, k]
                kept = centre + a * n_blocked[i, j, k]
                dst[i, j, k] = src[i, j, k] * kept + a * incoming * free[i, j, k]


def diffuse_blocked_numpy(src, dst, free, n_blocked, a, bbox):
    """NumPy twin of :func:`diffuse_blocked` (a scatter of every cell's mass to itself and its free
    neighbours on the grid; what goes to an open neighbour off the grid leaves it)."""
    shape = np.array(src.shape)
    region = expand_bbox_numpy(bbox, shape, 1)
    dst[region[0]:region[1], region[2]:region[3], region[4]:region[5]] = 0.0
    inside = np.zeros(src.shape, dtype=bool)
    inside[bbox[0]:bbox[1], bbox[2]:bbox[3], bbox[4]:bbox[5]] = True
    index = np.argwhere(inside & (src != 0.0))
    mass = src[tuple(index.T)]
    for step in np.concatenate([np.eye(3, dtype=int), -np.eye(3, dtype=int)]):
        target = index + step
        valid = np.all((target >= 0) & (target < shape), axis=1)
        valid[valid] = free[tuple(target[valid].T)]
        np.add.at(dst, tuple(target[valid].T), a * mass[valid])
    np.add.at(dst, tuple(index.T), (1.0 - 6.0 * a + a * n_blocked[tuple(index.T)]) * mass)


@njit(cache=True)
def zero_outside(array, outer, inner):
    """Zero the cells of index box ``outer`` that are not in index box ``inner``.

    A row (i, j) that crosses ``inner`` is zeroed on its two ends only: the cells inside ``inner``
    (most of them: the active region rarely shrinks much) are not visited.
    """
    for i in range(outer[0], outer[1]):
        row_i = inner[0] <= i < inner[1]
        for j in range(outer[2], outer[3]):
            if row_i and inner[2] <= j < inner[3]:
                for k in range(outer[4], min(inner[4], outer[5])):
                    array[i, j, k] = 0.0
                for k in range(max(inner[5], outer[4]), outer[5]):
                    array[i, j, k] = 0.0
            else:
                for k in range(outer[4], outer[5]):
                    array[i, j, k] = 0.0


# ---------------------------------------------------------------------------------------------
@njit(cache=True)
def multiply_total(pdf, likelihood, explain_level, bbox):
    """Multiply ``pdf`` by ``likelihood`` in place over ``bbox``.

    Returns (new total mass, prior mass of the cells whose likelihood exceeds ``explain_level``): strict
    IEEE sums in C order (no fast math, so the result does not depend on where the kernel is compiled;
    the loop is memory-bound, and fast math gained ~15 % here).
    """
    total = 0.0
    explained = 0.0
    for i in range(bbox[0], bbox[1]):
        for j in range(bbox[2], bbox[3]):
            for k in range(bbox[4], bbox[5]):
                p = pdf[i, j, k]
                lik = likelihood[i, j, k]
                explained += p * (lik > explain_level)  # branch-free, so the loop vectorises
                v = p * lik
                pdf[i, j, k] = v
                total += v
    return total, explained


def multiply_total_numpy(pdf, likelihood, explain_level, bbox):
    """NumPy twin of :func:`multiply_total`."""
    view = (slice(bbox[0], bbox[1]), slice(bbox[2], bbox[3]), slice(bbox[4], bbox[5]))
    explained = float(pdf[view][likelihood[view] > explain_level].sum())
    pdf[view] *= likelihood[view]
    return float(pdf[view].sum()), explained


# ---------------------------------------------------------------------------------------------
@njit(cache=True)
def scale_crop(pdf, scale, threshold, crop, bbox):
    """Scale ``pdf`` over ``bbox`` by ``scale``; flush denormals; optionally crop the active region.

    With ``crop``, the new index box is the bounding box of the cells holding at least ``threshold``
    and every cell of ``bbox`` outside it is zeroed. Returns (new bbox (6,) int64, dropped mass).
    The cells are visited (and the dropped mass summed) in C order; the box is tracked per row in
    scalars, and the zeroing pass visits only the cells outside the new box.
    """
    lo0, lo1, lo2 = bbox[1], bbox[3], bbox[5]
    hi0, hi1, hi2 = bbox[0] - 1, bbox[2] - 1, bbox[4] - 1
    dropped = 0.0
    for i in range(bbox[0], bbox[1]):
        for j in range(bbox[2], bbox[3]):
            first = bbox[5]
            last = bbox[4] - 1
            for k in range(bbox[4], bbox[5]):
                v = pdf[i, j, k] * scale
                if v < DENORMAL_FLUSH:
                    dropped += v
                    v = 0.0
                pdf[i, j, k] = v
                if v >= threshold:
                    if k < first:
                        first = k
                    last = k
            if crop and last >= first:
                if i < lo0:
                    lo0 = i
                hi0 = i
                if j < lo1:
                    lo1 = j
                if j > hi1:
                    hi1 = j
                if first < lo2:
                    lo2 = first
                if last > hi2:
                    hi2 = last
    out = np.empty(6, dtype=np.int64)
    if not crop or hi0 < lo0:  # no crop, or nothing above threshold: keep the box as it is
        for a in range(6):
            out[a] = bbox[a]
        return out, dropped
    out[0], out[1], out[2], out[3], out[4], out[5] = lo0, hi0 + 1, lo1, hi1 + 1, lo2, hi2 + 1
    for i in range(bbox[0], bbox[1]):
        row_i = out[0] <= i < out[1]
        for j in range(bbox[2], bbox[3]):
            if row_i and out[2] <= j < out[3]:
                for k in range(bbox[4], out[4]):
                    dropped += pdf[i, j, k]
                    pdf[i, j, k] = 0.0
                for k in range(out[5], bbox[5]):
                    dropped += pdf[i, j, k]
                    pdf[i, j, k] = 0.0
            else:
                for k in range(bbox[4], bbox[5]):
                    dropped += pdf[i, j, k]
                    pdf[i, j, k] = 0.0
    return out, dropped


def scale_crop_numpy(pdf, scale, threshold, crop, bbox):
    """NumPy twin of :func:`scale_crop`."""
    view = (slice(bbox[0], bbox[1]), slice(bbox[2], bbox[3]), slice(bbox[4], bbox[5]))
    block = pdf[view] * scale
    small = block < DENORMAL_FLUSH
    dropped = float(block[small].sum())
    block[small] = 0.0
    pdf[view] = block
    bbox = np.asarray(bbox, dtype=np.int64)
    if not crop:
        return bbox.copy(), dropped
    index = np.argwhere(block >= threshold)
    if len(index) == 0:
        return bbox.copy(), dropped
    lo = index.min(axis=0) + bbox[0::2]
    hi = index.max(axis=0) + 1 + bbox[0::2]
    out = np.stack([lo, hi], axis=1).ravel().astype(np.int64)
    keep = np.zeros(pdf.shape, dtype=bool)
    keep[out[0]:out[1], out[2]:out[3], out[4]:out[5]] = True
    outside = np.zeros(pdf.shape, dtype=bool)
    outside[view] = True
    outside &= ~keep
    dropped += float(pdf[outside].sum())
    pdf[outside] = 0.0
    return out, dropped


# ---------------------------------------------------------------------------------------------
@njit(cache=True)
def moments(pdf, bbox, lower, resolution, with_plogp):
    """Mass-weighted moments of cell centres over ``bbox``.

    Returns (total, mean (3,), covariance (3, 3) of the cell centres, sum of p log p (0 unless
    ``with_plogp``), max mass), with the mean and covariance of the normalised masses (two passes).
    """
    total = 0.0
    s = np.zeros(3)
    plogp = 0.0
    peak = 0.0
    for i in range(bbox[0], bbox[1]):
        x = lower[0] + (i + 0.5) * resolution
        for j in range(bbox[2], bbox[3]):
            y = lower[1] + (j + 0.5) * resolution
            for k in range(bbox[4], bbox[5]):
                p = pdf[i, j, k]
                if p == 0.0:
                    continue
                z = lower[2] + (k + 0.5) * resolution
                total += p
                s[0] += p * x
                s[1] += p * y
                s[2] += p * z
                if with_plogp:
                    plogp += p * np.log(p)
                if p > peak:
                    peak = p
    mean = s / total
    cov = np.zeros((3, 3))
    for i in range(bbox[0], bbox[1]):
        dx = lower[0] + (i + 0.5) * resolution - mean[0]
        for j in range(bbox[2], bbox[3]):
            dy = lower[1] + (j + 0.5) * resolution - mean[1]
            for k in range(bbox[4], bbox[5]):
                p = pdf[i, j, k]
                if p == 0.0:
                    continue
                dz = lower[2] + (k + 0.5) * resolution - mean[2]
                cov[0, 0] += p * dx * dx
                cov[0, 1] += p * dx * dy
                cov[0, 2] += p * dx * dz
                cov[1, 1] += p * dy * dy
                cov[1, 2] += p * dy * dz
                cov[2, 2] += p * dz * dz
    cov /= total
    cov[1, 0] = cov[0, 1]
    cov[2, 0] = cov[0, 2]
    cov[2, 1] = cov[1, 2]
    return total, mean, cov, plogp, peak


def moments_numpy(pdf, bbox, lower, resolution, with_plogp):
    """NumPy twin of :func:`moments`."""
    view = (slice(bbox[0], bbox[1]), slice(bbox[2], bbox[3]), slice(bbox[4], bbox[5]))
    block = pdf[view]
    axes = [lower[a] + (np.arange(bbox[2 * a], bbox[2 * a + 1]) + 0.5) * resolution for a in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    p = block.ravel()
    total = p.sum()
    mean = p @ grid / total
    diff = grid - mean
    cov = (diff * p[:, None]).T @ diff / total
    positive = p[p > 0]
    plogp = float(np.sum(positive * np.log(positive))) if with_plogp else 0.0
    return float(total), mean, cov, plogp, float(p.max(initial=0.0))


# ---------------------------------------------------------------------------------------------
@njit(cache=True)
def map_index(pdf, bbox, rtol):
    """Index (3,) of the most likely cell, deterministic under ties.

    The tied set is every cell with mass ≥ (1 − rtol) · max; the MAP is the tied cell nearest to the
    tied set's centroid (in index space), the first in C order among equals. For a uniform box this is
    its centre rather than a corner.
    """
    peak = 0.0
    for i in range(bbox[0], bbox[1]):
        for j in range(bbox[2], bbox[3]):
            for k in range(bbox[4], bbox[5]):
                if pdf[i, j, k] > peak:
                    peak = pdf[i, j, k]
    level = (1.0 - rtol) * peak
    count = 0.0
    c = np.zeros(3)
    for i in range(bbox[0], bbox[1]):
        for j in range(bbox[2], bbox[3]):
            for k in range(bbox[4], bbox[5]):
                if pdf[i, j, k] >= level:
                    count += 1.0
                    c[0] += i
                    c[1] += j
                    c[2] += k
    c /= count
    return _nearest_tied(pdf, bbox, level, c[0], c[1], c[2])


def map_index_numpy(pdf, bbox, rtol):
    """NumPy twin of :func:`map_index`."""
    view = (slice(bbox[0], bbox[1]), slice(bbox[2], bbox[3]), slice(bbox[4], bbox[5]))
    block = pdf[view]
    tied = np.argwhere(block >= (1.0 - rtol) * block.max()) + np.asarray(bbox)[0::2]  # C order, grid indices
    centroid = tied.sum(axis=0) / len(tied)
    diff = tied - centroid  # in grid indices, as the kernel, so that equal distances round alike
    d = (diff[:, 0] ** 2 + diff[:, 1] ** 2) + diff[:, 2] ** 2
    return tied[int(np.argmin(d))]


# ---------------------------------------------------------------------------------------------
@njit(cache=True)
def _nearest_tied(pdf, bbox, level, c0, c1, c2):
    """Index (3,) of the first cell (C order) of mass ≥ ``level`` nearest (c0, c1, c2), in strict IEEE arithmetic."""
    best = np.array([bbox[0], bbox[2], bbox[4]])
    best_d = np.inf
    for i in range(bbox[0], bbox[1]):
        for j in range(bbox[2], bbox[3]):
            for k in range(bbox[4], bbox[5]):
                if pdf[i, j, k] >= level:
                    d = (i - c0) ** 2 + (j - c1) ** 2 + (k - c2) ** 2
                    if d < best_d:
                        best_d = d
                        best[0] = i
                        best[1] = j
                        best[2] = k
    return best


@njit(cache=True)
def compress_stats(pdf, bbox, lower, resolution, with_plogp, rtol):
    """:func:`moments` and :func:`map_index` of ``pdf`` over ``bbox`` in three passes.

    Returns (total, mean (3,), covariance (3, 3), sum of p log p, max mass, MAP index (3,)): the
    moments of :func:`moments` (to round-off) and the index of :func:`map_index`. Strict IEEE
    arithmetic (no fast math: the result must not depend on where the kernel is compiled or inlined);
    the sums along z run in four interleaved lanes, a fixed order that the compiler vectorises. Pass 1:
    total, first moments, maximum; pass 2: covariance; pass 3: the tied set's count and index sums
    (integers); pass 4: the tied cell nearest the tied set's centroid (skipped when only one is tied).
    """
    i0, i1, j0, j1, k0, k1 = bbox[0], bbox[1], bbox[2], bbox[3], bbox[4], bbox[5]
    n4 = k0 + ((k1 - k0) // 4) * 4
    z = np.empty(max(k1, 1))
    for k in range(k0, k1):
        z[k] = lower[2] + (k + 0.5) * resolution
    total = 0.0
    s0 = 0.0
    s1 = 0.0
    s2 = 0.0
    peak = 0.0
    plogp = 0.0
    for i in range(i0, i1):
        x = lower[0] + (i + 0.5) * resolution
        for j in range(j0, j1):
            y = lower[1] + (j + 0.5) * resolution
            row = pdf[i, j]
            a0, a1, a2, a3 = 0.0, 0.0, 0.0, 0.0
            b0, b1, b2, b3 = 0.0, 0.0, 0.0, 0.0
            m0, m1, m2, m3 = 0.0, 0.0, 0.0, 0.0
            for k in range(k0, n4, 4):
                p0, p1, p2, p3 = row[k], row[k + 1], row[k + 2], row[k + 3]
                a0 += p0
                a1 += p1
                a2 += p2
                a3 += p3
                b0 += p0 * z[k]
                b1 += p1 * z[k + 1]
                b2 += p2 * z[k + 2]
                b3 += p3 * z[k + 3]
                m0 = max(m0, p0)
                m1 = max(m1, p1)
                m2 = max(m2, p2)
                m3 = max(m3, p3)
            for k in range(n4, k1):
                p = row[k]
                a0 += p
                b0 += p * z[k]
                m0 = max(m0, p)
            r = (a0 + a1) + (a2 + a3)
            total += r
            s0 += r * x
            s1 += r * y
            s2 += (b0 + b1) + (b2 + b3)
            peak = max(peak, max(max(m0, m1), max(m2, m3)))
    if with_plogp:
        for i in range(i0, i1):
            for j in range(j0, j1):
                for k in range(k0, k1):
                    p = pdf[i, j, k]
                    if p > 0.0:
                        plogp += p * np.log(p)
    mean = np.empty(3)
    mean[0] = s0 / total
    mean[1] = s1 / total
    mean[2] = s2 / total
    m0_, m1_, m2_ = mean[0], mean[1], mean[2]
    for k in range(k0, k1):
        z[k] -= m2_
    v00 = 0.0
    v01 = 0.0
    v02 = 0.0
    v11 = 0.0
    v12 = 0.0
    v22 = 0.0
    for i in range(i0, i1):
        dx = lower[0] + (i + 0.5) * resolution - m0_
        for j in range(j0, j1):
            dy = lower[1] + (j + 0.5) * resolution - m1_
            row = pdf[i, j]
            a0, a1, a2, a3 = 0.0, 0.0, 0.0, 0.0  # mass
            b0, b1, b2, b3 = 0.0, 0.0, 0.0, 0.0  # mass dz
            q0, q1, q2, q3 = 0.0, 0.0, 0.0, 0.0  # mass dz²
            for k in range(k0, n4, 4):
                p0, p1, p2, p3 = row[k], row[k + 1], row[k + 2], row[k + 3]
                d0, d1, d2, d3 = z[k], z[k + 1], z[k + 2], z[k + 3]
                a0 += p0
                a1 += p1
                a2 += p2
                a3 += p3
                b0 += p0 * d0
                b1 += p1 * d1
                b2 += p2 * d2
                b3 += p3 * d3
                q0 += p0 * d0 * d0
                q1 += p1 * d1 * d1
                q2 += p2 * d2 * d2
                q3 += p3 * d3 * d3
            for k in range(n4, k1):
                p = row[k]
                d = z[k]
                a0 += p
                b0 += p * d
                q0 += p * d * d
            r = (a0 + a1) + (a2 + a3)
            rz = (b0 + b1) + (b2 + b3)
            v00 += r * dx * dx
            v01 += r * dx * dy
            v02 += rz * dx
            v11 += r * dy * dy
            v12 += rz * dy
            v22 += (q0 + q1) + (q2 + q3)
    cov = np.empty((3, 3))
    cov[0, 0] = v00 / total
    cov[0, 1] = v01 / total
    cov[0, 2] = v02 / total
    cov[1, 1] = v11 / total
    cov[1, 2] = v12 / total
    cov[2, 2] = v22 / total
    cov[1, 0] = cov[0, 1]
    cov[2, 0] = cov[0, 2]
    cov[2, 1] = cov[1, 2]
    # The tied set (mass >= (1 - rtol) max): its size and index sums, in integers (exact in any order).
    level = (1.0 - rtol) * peak
    count = 0
    c0 = 0
    c1 = 0
    c2 = 0
    for i in range(i0, i1):
        for j in range(j0, j1):
            row = pdf[i, j]
            tied = 0
            tk = 0
            for k in range(k0, k1):
                e = 1 if row[k] >= level else 0
                tied += e
                tk += e * k
            count += tied
            c0 += tied * i
            c1 += tied * j
            c2 += tk
    if count == 1:  # one tied cell (the usual case): it is the centroid
        best = np.empty(3, dtype=np.int64)
        best[0] = c0
        best[1] = c1
        best[2] = c2
    else:
        best = _nearest_tied(pdf, bbox, level, c0 / count, c1 / count, c2 / count)
    return total, mean, cov, plogp, peak, best


def compress_stats_numpy(pdf, bbox, lower, resolution, with_plogp, rtol):
    """NumPy twin of :func:`compress_stats`: :func:`moments_numpy` and :func:`map_index_numpy`."""
    total, mean, cov, plogp, peak = moments_numpy(pdf, bbox, lower, resolution, with_plogp)
    return total, mean, cov, plogp, peak, map_index_numpy(pdf, bbox, rtol)


# ---------------------------------------------------------------------------------------------
@njit(cache=True)
def mass_above(pdf, bbox, level):
    """(mass of the cells of ``bbox`` whose mass exceeds ``level``, total mass of ``bbox``), in one pass
    (for highest-density regions)."""
    above = 0.0
    total = 0.0
    for i in range(bbox[0], bbox[1]):
        for j in range(bbox[2], bbox[3]):
            for k in range(bbox[4], bbox[5]):
                p = pdf[i, j, k]
                total += p
                above += p * (p > level)  # branch-free
    return above, total


def mass_above_numpy(pdf, bbox, level):
    """NumPy twin of :func:`mass_above`."""
    view = (slice(bbox[0], bbox[1]), slice(bbox[2], bbox[3]), slice(bbox[4], bbox[5]))
    block = pdf[view]
    return float(block[block > level].sum()), float(block.sum())


# ---------------------------------------------------------------------------------------------
@njit(cache=True)
def cell_likelihood(codes, fits, per_code, shift, free, out):
    """Mean of ``per_code[code]`` over the 2 × 2 × 2 sub-samples of each free cell where the plug fits.

    ``codes`` (2nx, 2ny, 2nz) uint8: the feature code on the lattice of half the grid spacing (two
    sub-samples per cell and axis, at ±res/4 from the centre); ``fits`` (same shape, bool): the plug
    fits there. Cell (i, j, k) averages the sub-samples (2i + a + s0, 2j + b + s1, 2k + c + s2),
    a, b, c in {0, 1}, for ``shift`` (s0, s1, s2) half-cells, clipped to the lattice, over those that
    fit (over all of them when none does); ``out`` is 0 on cells that are not ``free``.
    """
    nx, ny, nz = out.shape
    mx, my, mz = codes.shape
    for i in range(nx):
        for j in range(ny):
            for k in range(nz):
                if not free[i, j, k]:
                    out[i, j, k] = 0.0
                    continue
                num = 0.0
                den = 0.0
                everything = 0.0
                for a in range(2):
                    p = min(max(2 * i + a + shift[0], 0), mx - 1)
                    for b in range(2):
                        q = min(max(2 * j + b + shift[1], 0), my - 1)
                        for c in range(2):
                            r = min(max(2 * k + c + shift[2], 0), mz - 1)
                            value = per_code[codes[p, q, r]]
                            everything += value
                            if fits[p, q, r]:
                                num += value
                                den += 1.0
                out[i, j, k] = num / den if den > 0.0 else everything / 8.0


def cell_likelihood_numpy(codes, fits, per_code, shift, free, out):
    """NumPy twin of :func:`cell_likelihood` (sums of the eight strided views of the edge-padded lattice)."""
    values = np.asarray(per_code)[codes]
    weights = fits.astype(float)
    nx, ny, nz = out.shape

    def block_sum(lattice):
        padded = np.pad(lattice, 1, mode="edge")
        total = np.zeros(out.shape)
        for a in (0, 1):
            for b in (0, 1):
                for c in (0, 1):
                    x0, y0, z0 = 1 + shift[0] + a, 1 + shift[1] + b, 1 + shift[2] + c
                    total += padded[x0:x0 + 2 * nx:2, y0:y0 + 2 * ny:2, z0:z0 + 2 * nz:2]
        return total

    num, den, everything = block_sum(values * weights), block_sum(weights), block_sum(values)
    mean = np.where(den > 0, num / np.where(den > 0, den, 1.0), everything / 8.0)
    out[...] = np.where(free, mean, 0.0)
