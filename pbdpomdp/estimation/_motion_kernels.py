"""numba kernels of the point-mass filter's motion (§4.3, p(x_t | x_{t−1}, ẋ_t)), each with its NumPy
twin that a test compares with it; the conventions of :mod:`pbdpomdp.estimation._kernels`.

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

from pbdpomdp.estimation._kernels import expand_bbox, expand_bbox_numpy

__all__ = [
    "blocked_neighbours", "shift_blocked_by", "shift_blocked_by_numpy", "border_mass",
    "diffuse_blocked", "diffuse_blocked_numpy",
]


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
