"""numba kernels of the world's geometric queries (with NumPy twins in :mod:`pbdpomdp.world`).

Pure functions over arrays: plug centres ``points`` (N, 3), tip offsets ``tips`` (3, 3), solid boxes
as corner arrays ``lower``/``upper`` (B, 3). The semantics are documented in :mod:`pbdpomdp.world`.
"""
from __future__ import annotations

import numpy as np
from numba import njit

SURFACE, EDGE_POS_Y, EDGE_NEG_Y, EDGE_POS_Z, EDGE_NEG_Z = 1, 2, 4, 8, 16


@njit(cache=True)
def contact_codes(points, tips, lower, upper, band):
    """Feature code (N,) int64 a plug centred at each point would feel against the boxes."""
    n = points.shape[0]
    out = np.zeros(n, dtype=np.int64)
    for p in range(n):
        code = 0
        for t in range(tips.shape[0]):
            x = points[p, 0] + tips[t, 0]
            y = points[p, 1] + tips[t, 1]
            z = points[p, 2] + tips[t, 2]
            for b in range(lower.shape[0]):
                lx, ly, lz = lower[b, 0], lower[b, 1], lower[b, 2]
                ux, uy, uz = upper[b, 0], upper[b, 1], upper[b, 2]
                over_y = ly <= y <= uy
                over_z = lz <= z <= uz
                if over_y and over_z:
                    gap = x - ux
                    if 0.0 <= gap <= band:
                        code |= SURFACE
                if lx <= x < ux:
                    if over_z:
                        gap = ly - y
                        if 0.0 <= gap <= band:
                            code |= EDGE_POS_Y
                        gap = y - uy
                        if 0.0 <= gap <= band:
                            code |= EDGE_NEG_Y
                    if over_y:
                        gap = lz - z
                        if 0.0 <= gap <= band:
                            code |= EDGE_POS_Z
                        gap = z - uz
                        if 0.0 <= gap <= band:
                            code |= EDGE_NEG_Z
        out[p] = code
    return out


@njit(cache=True)
def free_mask(points, tips, lower, upper):
    """(N,) bool: no tip of a plug centred at each point is strictly inside a box."""
    n = points.shape[0]
    out = np.ones(n, dtype=np.bool_)
    for p in range(n):
        for t in range(tips.shape[0]):
            x = points[p, 0] + tips[t, 0]
            y = points[p, 1] + tips[t, 1]
            z = points[p, 2] + tips[t, 2]
            for b in range(lower.shape[0]):
                if (lower[b, 0] < x < upper[b, 0] and lower[b, 1] < y < upper[b, 1]
                        and lower[b, 2] < z < upper[b, 2]):
                    out[p] = False
    return out


def free_mask_numpy(points, tips, lower, upper):
    """NumPy twin of :func:`free_mask`."""
    at = points[:, None, None, :] + tips[None, :, None, :]  # (N, T, 1, 3)
    inside = np.all((lower[None, None] < at) & (at < upper[None, None]), axis=-1)  # (N, T, B)
    return ~inside.any(axis=(1, 2))
