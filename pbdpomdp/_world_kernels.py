"""numba kernels of the world's geometric queries (with NumPy twins in :mod:`pbdpomdp.world`).

Pure functions over arrays: plug centres ``points`` (N, 3), tip offsets ``tips`` (3, 3), solid boxes
as corner arrays ``lower``/``upper`` (B, 3) (what stops a plug: the solids rasterised), and the exact
solids as ``pieces`` (P, 8) rows (what the plug feels). The semantics are documented in :mod:`pbdpomdp.world`.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

SURFACE, EDGE_POS_Y, EDGE_NEG_Y, EDGE_POS_Z, EDGE_NEG_Z = 1, 2, 4, 8, 16


#: A bit is set when the unit vector from the nearest surface point to the tip has a component above
#: this along its axis: the rule of h(φ) under the task's 3 N contact force (c / 3 N with c = 1 N).
DIRECTION_THRESHOLD = 1.0 / 3.0


@njit(cache=True)
def _section_offset(y, z, piece):
    """(dy, dz, ny, nz): the offset of (y, z) from the nearest point of ``piece``'s trapezoidal section
    (zero inside it), and the sum of the outward unit normals of the edges (y, z) lies on."""
    za, zb = piece[2], piece[3]
    vy = (piece[4], piece[6], piece[7], piece[5])  # corners counter-clockwise: (yl_a, za), (yu_a, za),
    vz = (za, za, zb, zb)                          # (yu_b, zb), (yl_b, zb)
    inside = True
    ny = 0.0
    nz = 0.0
    best = np.inf
    by = 0.0
    bz = 0.0
    for e in range(4):
        py, pz = vy[e], vz[e]
        qy, qz = vy[(e + 1) % 4], vz[(e + 1) % 4]
        ey, ez = qy - py, qz - pz
        length2 = ey * ey + ez * ez
        if length2 == 0.0:
            continue
        if ey * (z - pz) - ez * (y - py) < 0.0:
            inside = False
        t = ((y - py) * ey + (z - pz) * ez) / length2
        t = min(max(t, 0.0), 1.0)
        cy, cz = py + t * ey, pz + t * ez
        d2 = (y - cy) * (y - cy) + (z - cz) * (z - cz)
        if d2 == 0.0:
            length = math.sqrt(length2)
            ny += ez / length
            nz -= ey / length
        if d2 < best:
            best = d2
            by, bz = y - cy, z - cz
    if inside:
        return 0.0, 0.0, ny, nz
    return by, bz, ny, nz


@njit(cache=True)
def contact_codes(points, tips, pieces, band):
    """Feature code (N,) int64 a plug centred at each point would feel against the solids.

    ``pieces`` (P, 8): every solid as [x0, x1, za, zb, yl_a, yl_b, yu_a, yu_b] (a prism along x with a
    trapezoidal section; :func:`pbdpomdp.shapes.as_row`). Per tip and solid within ``band`` of it: the
    unit vector u from the solid's nearest point to the tip sets SURFACE for u_x > 1/3, EDGE_POS_Y (the
    obstacle on the +y side) for u_y < −1/3, EDGE_NEG_Y for u_y > 1/3, and likewise in z
    (:data:`DIRECTION_THRESHOLD`). A tip on the surface takes the outward normals of the faces it lies
    on; a tip strictly inside a solid feels nothing of it.
    """
    n = points.shape[0]
    out = np.zeros(n, dtype=np.int64)
    band2 = band * band
    for p in range(n):
        code = 0
        for t in range(tips.shape[0]):
            x = points[p, 0] + tips[t, 0]
            y = points[p, 1] + tips[t, 1]
            z = points[p, 2] + tips[t, 2]
            for k in range(pieces.shape[0]):
                x0, x1 = pieces[k, 0], pieces[k, 1]
                dx = x - min(max(x, x0), x1)
                # cheap rejection, with a margin so that rounding never decides (dist2 below does)
                reach = 2.0 * band
                if dx * dx > band2 or z < pieces[k, 2] - reach or z > pieces[k, 3] + reach:
                    continue
                if y < min(pieces[k, 4], pieces[k, 5]) - reach or y > max(pieces[k, 6], pieces[k, 7]) + reach:
                    continue
                dy, dz, ny, nz = _section_offset(y, z, pieces[k])
                dist2 = dx * dx + dy * dy + dz * dz
                if dist2 > band2:
                    continue
                if dist2 == 0.0:  # on the solid's surface or inside it
                    dx = (1.0 if x == x1 else 0.0) - (1.0 if x == x0 else 0.0)
                    if x0 < x < x1:
                        dy, dz = ny, nz
                    dist2 = dx * dx + dy * dy + dz * dz
                    if dist2 == 0.0:
                        continue
                limit = DIRECTION_THRESHOLD * math.sqrt(dist2)
                if dx > limit:
                    code |= SURFACE
                if dy < -limit:
                    code |= EDGE_POS_Y
                if dy > limit:
                    code |= EDGE_NEG_Y
                if dz < -limit:
                    code |= EDGE_POS_Z
                if dz > limit:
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


def contact_codes_numpy(points, tips, pieces, band):
    """NumPy twin of :func:`contact_codes` (the same operations, vectorised over points, tips, pieces)."""
    out = np.zeros(len(points), dtype=np.int64)
    chunk = max(1, 400_000 // (4 * max(len(pieces), 1)))  # temporaries are (chunk, tips, pieces)
    x0, x1, za, zb = (pieces[:, i] for i in range(4))
    vy = np.stack([pieces[:, 4], pieces[:, 6], pieces[:, 7], pieces[:, 5]], axis=1)  # (P, 4)
    vz = np.stack([za, za, zb, zb], axis=1)
    for start in range(0, len(points), chunk):
        at = points[start:start + chunk, None, None, :] + tips[None, :, None, :]  # (n, T, 1, 3)
        x, y, z = at[..., 0], at[..., 1], at[..., 2]
        dx = x - np.minimum(np.maximum(x, x0), x1)
        inside = np.ones(np.broadcast(x, x0).shape, dtype=bool)
        ny = np.zeros(inside.shape)
        nz = np.zeros(inside.shape)
        best = np.full(inside.shape, np.inf)
        by = np.zeros(inside.shape)
        bz = np.zeros(inside.shape)
        with np.errstate(invalid="ignore", divide="ignore"):
            for e in range(4):
                py, pz = vy[:, e], vz[:, e]
                ey, ez = vy[:, (e + 1) % 4] - py, vz[:, (e + 1) % 4] - pz
                length2 = ey * ey + ez * ez
                real = length2 != 0.0
                cross = ey * (z - pz) - ez * (y - py)
                inside &= ~(real & (cross < 0.0))
                length = np.sqrt(length2)
                t = np.minimum(np.maximum(((y - py) * ey + (z - pz) * ez) / length2, 0.0), 1.0)
                cy, cz = py + t * ey, pz + t * ez
                d2 = (y - cy) * (y - cy) + (z - cz) * (z - cz)
                on = real & (d2 == 0.0)
                ny = ny + np.where(on, ez / length, 0.0)
                nz = nz - np.where(on, ey / length, 0.0)
                closer = real & (d2 < best)
                best = np.where(closer, d2, best)
                by = np.where(closer, y - cy, by)
                bz = np.where(closer, z - cz, bz)
        dy = np.where(inside, 0.0, by)
        dz = np.where(inside, 0.0, bz)
        dist2 = dx * dx + dy * dy + dz * dz
        on_surface = dist2 == 0.0
        face_dx = (x == x1).astype(float) - (x == x0).astype(float)
        strictly = (x0 < x) & (x < x1)
        dx = np.where(on_surface, face_dx, dx)
        dy = np.where(on_surface, np.where(strictly, ny, dy), dy)
        dz = np.where(on_surface, np.where(strictly, nz, dz), dz)
        near = (dist2 <= band * band) & ~(on_surface & (dx * dx + dy * dy + dz * dz == 0.0))
        dist2 = np.where(on_surface, dx * dx + dy * dy + dz * dz, dist2)
        limit = DIRECTION_THRESHOLD * np.sqrt(dist2)
        bits = np.zeros(dist2.shape, dtype=np.int64)
        for bit, d, sign in ((SURFACE, dx, 1), (EDGE_POS_Y, dy, -1), (EDGE_NEG_Y, dy, 1),
                             (EDGE_POS_Z, dz, -1), (EDGE_NEG_Z, dz, 1)):
            bits |= np.where(near & (sign * d > limit), bit, 0)
        out[start:start + chunk] = np.bitwise_or.reduce(bits.reshape(len(bits), -1), axis=1)
    return out
