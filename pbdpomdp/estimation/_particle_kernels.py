"""numba kernels of the particle filter's motion model and belief histogram, each with a NumPy twin.

Geometry as in :mod:`pbdpomdp.world`: solids are axis-aligned boxes ``lower`` (B, 3), ``upper``
(B, 3); the plug is its tips ``tips`` (T, 3) relative to its centre; particles are plug centres
``positions`` (N, 3), metres, wall frame.

* ``move_blocked`` — motion model p(x_t | x_{t−1}, ẋ_t) of §4.3 for every particle: the step
  s = ẋ dt + σ ε (ε ~ N(0, I), drawn by the caller) is applied axis by axis (x, then y, then z, as the
  scripted plug of :mod:`pbdpomdp.estimation.scripted` moves); along each axis it is cut where a tip
  would enter a solid (the swept segment of every tip that is level with a box — strictly inside its
  extent on the two other axes — is stopped ``eps`` short of the face), and the centre is clipped to
  the domain (the filter's grid box, like the point-mass filter's off-grid cells).
* ``bin_weights`` — the weighted histogram of the particles on a grid (the cell of each as
  :meth:`pbdpomdp.estimation.base.Grid.index_of`), restricted to the index box of the occupied cells,
  so the belief's compression costs O(N) rather than O(cells).

House rule 4: pure functions over contiguous float64 arrays and scalars, no objects, no RNG.
"""
from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["move_blocked", "move_blocked_numpy", "bin_weights", "bin_weights_numpy", "solid_arrays"]

def solid_arrays(world) -> tuple[np.ndarray, np.ndarray]:
    """Corners (lower (B, 3), upper (B, 3)) of ``world.solids`` as contiguous float64 arrays."""
    lower = np.ascontiguousarray([box.lower for box in world.solids], dtype=float)
    upper = np.ascontiguousarray([box.upper for box in world.solids], dtype=float)
    return lower, upper


# ---------------------------------------------------------------------------------------------
@njit(cache=True)
def _union(lower, upper):
    """Corners (3,), (3,) of the bounding box of all the boxes."""
    union_lower = lower[0].copy()
    union_upper = upper[0].copy()
    for b in range(1, lower.shape[0]):
        for a in range(3):
            union_lower[a] = min(union_lower[a], lower[b, a])
            union_upper[a] = max(union_upper[a], upper[b, a])
    return union_lower, union_upper


@njit(cache=True)
def _may_hit(ta, allowed, t1, t2, la, ua, l1, u1, l2, u2, eps):
    """Whether a tip's step ``allowed`` along axis a could meet a box (la, ua) × (l1, u1) × (l2, u2).

    Scalars only (so that LLVM inlines it); a necessary condition of the exact test of every box
    inside this one.
    """
    if allowed == 0.0:
        return False
    if not (l1 < t1 < u1 and l2 < t2 < u2):
        return False
    if allowed > 0.0:
        return ta < ua and ta + allowed > la - eps
    return ta > la and ta + allowed < ua + eps


@njit(cache=True)
def move_blocked(positions, step, noise, scale, lower, upper, tips, domain_lower, domain_upper, eps):
    """Move every particle in place by ``step`` (3,) + ``scale`` · ``noise`` (N, 3), stopped by solids.

    ``noise`` is read only when ``scale`` is non-zero. Returns the number of particles stopped by a
    solid on some axis.
    """
    n = positions.shape[0]
    n_boxes = lower.shape[0]
    n_tips = tips.shape[0]
    union_lower, union_upper = _union(lower, upper)
    stopped = 0
    for i in range(n):
        hit = False
        for a in range(3):
            s = step[a]
            if scale != 0.0:
                s += scale * noise[i, a]
            if s == 0.0:
                continue
            b1 = (a + 1) % 3
            b2 = (a + 2) % 3
            allowed = s
            for t in range(n_tips):
                ta = positions[i, a] + tips[t, a]
                t1 = positions[i, b1] + tips[t, b1]
                t2 = positions[i, b2] + tips[t, b2]
                if not _may_hit(ta, allowed, t1, t2, union_lower[a], union_upper[a], union_lower[b1],
                                union_upper[b1], union_lower[b2], union_upper[b2], eps):
                    continue  # the segment misses the bounding box of all solids: no box can stop it
                for b in range(n_boxes):
                    if not (lower[b, b1] < t1 < upper[b, b1] and lower[b, b2] < t2 < upper[b, b2]):
                        continue
                    if allowed > 0.0:
                        if ta < upper[b, a] and ta + allowed > lower[b, a] - eps:
                            limit = lower[b, a] - eps - ta
                            allowed = limit if limit > 0.0 else 0.0
                            hit = True
                    elif allowed < 0.0:
                        if ta > lower[b, a] and ta + allowed < upper[b, a] + eps:
                            limit = upper[b, a] + eps - ta
                            allowed = limit if limit < 0.0 else 0.0
                            hit = True
            x = positions[i, a] + allowed
            if x < domain_lower[a]:
                x = domain_lower[a]
            elif x > domain_upper[a]:
                x = domain_upper[a]
            positions[i, a] = x
        if hit:
            stopped += 1
    return stopped


def move_blocked_numpy(positions, step, noise, scale, lower, upper, tips, domain_lower, domain_upper, eps):
    """NumPy twin of :func:`move_blocked` (the same rule, vectorised over the particles)."""
    hit = np.zeros(len(positions), dtype=bool)
    for a in range(3):
        s = np.full(len(positions), float(step[a]))
        if scale != 0.0:
            s = s + scale * noise[:, a].astype(np.float64)  # float64 products, as in the kernel
        b1, b2 = (a + 1) % 3, (a + 2) % 3
        allowed = s.copy()
        for t in range(len(tips)):
            ta = positions[:, a] + tips[t, a]
            t1 = positions[:, b1] + tips[t, b1]
            t2 = positions[:, b2] + tips[t, b2]
            for b in range(len(lower)):
                level = (lower[b, b1] < t1) & (t1 < upper[b, b1]) & (lower[b, b2] < t2) & (t2 < upper[b, b2])
                forward = level & (allowed > 0.0) & (ta < upper[b, a]) & (ta + allowed > lower[b, a] - eps)
                backward = level & (allowed < 0.0) & (ta > lower[b, a]) & (ta + allowed < upper[b, a] + eps)
                allowed = np.where(forward, np.maximum(lower[b, a] - eps - ta, 0.0), allowed)
                allowed = np.where(backward, np.minimum(upper[b, a] + eps - ta, 0.0), allowed)
                hit |= forward | backward
        moved = s != 0.0
        positions[moved, a] = np.clip(positions[moved, a] + allowed[moved], domain_lower[a], domain_upper[a])
    return int(hit.sum())


# ---------------------------------------------------------------------------------------------
@njit(cache=True)
def bin_weights(positions, weights, lower, resolution, shape):
    """Normalised weighted histogram of ``positions`` (N, 3) on the grid (``lower`` (3,), ``resolution``,
    ``shape`` (3,)), over the index box of the occupied cells.

    Returns (block (mx, my, mz) summing to 1, index (3,) int64 of its first cell). A cell index is
    floor((x − lower) / resolution) clipped to the grid, as ``Grid.index_of``.
    """
    n = positions.shape[0]
    index = np.empty((n, 3), dtype=np.int64)
    lo = np.empty(3, dtype=np.int64)
    hi = np.empty(3, dtype=np.int64)
    for a in range(3):
        lo[a] = shape[a]
        hi[a] = -1
    for i in range(n):
        for a in range(3):
            k = np.int64(np.floor((positions[i, a] - lower[a]) / resolution))
            if k < 0:
                k = 0
            elif k > shape[a] - 1:
                k = shape[a] - 1
            index[i, a] = k
            if k < lo[a]:
                lo[a] = k
            if k > hi[a]:
                hi[a] = k
    block = np.zeros((hi[0] - lo[0] + 1, hi[1] - lo[1] + 1, hi[2] - lo[2] + 1))
    for i in range(n):
        block[index[i, 0] - lo[0], index[i, 1] - lo[1], index[i, 2] - lo[2]] += weights[i]
    block /= block.sum()
    return block, lo


def bin_weights_numpy(positions, weights, lower, resolution, shape):
    """NumPy twin of :func:`bin_weights` (np.bincount over the cells, as ``compress.histogram``)."""
    index = np.clip(np.floor((positions - lower) / resolution).astype(np.int64), 0, np.asarray(shape) - 1)
    lo = index.min(axis=0)
    block_shape = tuple(int(n) for n in index.max(axis=0) - lo + 1)
    flat = np.ravel_multi_index(tuple((index - lo).T), block_shape)
    block = np.bincount(flat, weights=weights, minlength=int(np.prod(block_shape))).reshape(block_shape)
    return block / block.sum(), lo
