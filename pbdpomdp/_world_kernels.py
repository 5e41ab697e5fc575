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


#: A bit is set when the unit vector u toward the tip (a face's outward normal, or from the nearest
#: point of an edge) has a component above this on its axis: the rule of h(φ) under the task's 3 N
#: contact force along u (a bit where 3 N · |u_axis| passes the sigmoid's centre c = 1 N).
DIRECTION_THRESHOLD = 1.0 / 3.0


@njit(cache=True)
def _direction_bits(ux, uy, uz, limit):
    """Feature bits of a contact whose direction toward the tip is (ux, uy, uz), ``limit`` = 1/3 · |u|."""
    code = 0
    if ux > limit:
        code |= SURFACE
    if uy < -limit:
        code |= EDGE_POS_Y
    if uy > limit:
        code |= EDGE_NEG_Y
    if uz < -limit:
        code |= EDGE_POS_Z
    if uz > limit:
        code |= EDGE_NEG_Z
    return code


@njit(cache=True)
def _edge(piece, e):
    """Edge ``e`` (0..3) of ``piece``'s section, counter-clockwise from (yl_a, za): its start (py, pz),
    its vector (ey, ez) and squared length."""
    vy = (piece[4], piece[6], piece[7], piece[5])
    vz = (piece[2], piece[2], piece[3], piece[3])
    py, pz = vy[e], vz[e]
    ey, ez = vy[(e + 1) % 4] - py, vz[(e + 1) % 4] - pz
    return py, pz, ey, ez, ey * ey + ez * ez


@njit(cache=True)
def _face_bits(x, y, z, piece, band):
    """Faces of ``piece`` the tip lies over, at most ``band`` outside: the front face (x = x1, over the
    closed section) sets SURFACE; a side face (x0 <= x < x1, along the closed edge) its normal's bits."""
    x0, x1 = piece[0], piece[1]
    level = x0 <= x < x1
    inside = True
    code = 0
    for e in range(4):
        py, pz, ey, ez, length2 = _edge(piece, e)
        if length2 == 0.0:
            continue
        cross = ey * (z - pz) - ez * (y - py)
        if cross < 0.0:
            inside = False
        if not level:
            continue
        along = (y - py) * ey + (z - pz) * ez
        if along < 0.0 or along > length2:
            continue
        length = math.sqrt(length2)
        gap = -cross / length  # outward distance from the side's plane
        if 0.0 <= gap <= band:
            code |= _direction_bits(0.0, ez / length, -ey / length, DIRECTION_THRESHOLD)
    front = x - x1
    if inside and 0.0 <= front <= band:
        code |= SURFACE
    return code


@njit(cache=True)
def _section_offset(y, z, piece):
    """(dy, dz, ny, nz): the offset of (y, z) from the nearest point of ``piece``'s section (zero
    inside it), and the sum of the outward unit normals of the edges (y, z) lies on."""
    inside = True
    ny = 0.0
    nz = 0.0
    best = np.inf
    by = 0.0
    bz = 0.0
    for e in range(4):
        py, pz, ey, ez, length2 = _edge(piece, e)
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
def _nearest_bits(x, y, z, piece, reach):
    """Bits of the direction from ``piece``'s nearest point to the tip, when within ``reach``; a tip on
    the surface takes the outward normals of the faces it lies on; inside: nothing."""
    x0, x1 = piece[0], piece[1]
    dx = x - min(max(x, x0), x1)
    dy, dz, ny, nz = _section_offset(y, z, piece)
    dist2 = dx * dx + dy * dy + dz * dz
    if dist2 > reach * reach:
        return 0
    if dist2 == 0.0:
        dx = (1.0 if x == x1 else 0.0) - (1.0 if x == x0 else 0.0)
        if x0 < x < x1:
            dy, dz = ny, nz
        dist2 = dx * dx + dy * dy + dz * dz
        if dist2 == 0.0:
            return 0
    return _direction_bits(dx, dy, dz, DIRECTION_THRESHOLD * math.sqrt(dist2))


@njit(cache=True)
def contact_codes(points, tips, pieces, band, reach):
    """Feature code (N,) int64 a plug centred at each point would feel against the solids.

    ``pieces`` (P, 8): every solid as [x0, x1, za, zb, yl_a, yl_b, yu_a, yu_b], a prism along x whose
    section is a trapezoid with corners (yl_a, za), (yu_a, za), (yu_b, zb), (yl_b, zb)
    (:func:`pbdpomdp.shapes.as_row`). Per tip and solid, two parts of one rule:

    * faces, within ``band`` (the tolerance: the world's contact distance, or a filter's cell, so that
      a one-cell layer along every surface explains a contact): a tip over the front face sets
      SURFACE; level with the solid and over a side face, the bits of its outward normal n —
      EDGE_POS_Y (the obstacle on the tip's +y side) for n_y < −1/3, and so on;
    * the physical contact, within ``reach`` (0: off; the world's contact distance with
      ``World.edge_contact``): the bits of the unit vector from the solid's nearest point to the tip,
      by the same 1/3 rule — off a convex edge a plug pressed there feels both faces' directions, as
      MuJoCo's collision reports.
    """
    n = points.shape[0]
    out = np.zeros(n, dtype=np.int64)
    margin = 2.0 * max(band, reach)  # cheap rejection, wide enough that rounding never decides it
    for p in range(n):
        code = 0
        for t in range(tips.shape[0]):
            x = points[p, 0] + tips[t, 0]
            y = points[p, 1] + tips[t, 1]
            z = points[p, 2] + tips[t, 2]
            for k in range(pieces.shape[0]):
                if (x < pieces[k, 0] - margin or x > pieces[k, 1] + margin or z < pieces[k, 2] - margin
                        or z > pieces[k, 3] + margin or y < min(pieces[k, 4], pieces[k, 5]) - margin
                        or y > max(pieces[k, 6], pieces[k, 7]) + margin):
                    continue
                code |= _face_bits(x, y, z, pieces[k], band)
                if reach > 0.0:
                    code |= _nearest_bits(x, y, z, pieces[k], reach)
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


def _direction_bits_numpy(ux, uy, uz, limit, mask):
    bits = np.zeros(np.shape(mask), dtype=np.int64)
    for bit, d, sign in ((SURFACE, ux, 1), (EDGE_POS_Y, uy, -1), (EDGE_NEG_Y, uy, 1), (EDGE_POS_Z, uz, -1),
                         (EDGE_NEG_Z, uz, 1)):
        bits |= np.where(mask & (sign * d > limit), bit, 0)
    return bits


def contact_codes_numpy(points, tips, pieces, band, reach):
    """NumPy twin of :func:`contact_codes` (the same operations, vectorised over points, tips, pieces)."""
    out = np.zeros(len(points), dtype=np.int64)
    chunk = max(1, 400_000 // (4 * max(len(pieces), 1)))  # temporaries are (chunk, tips, pieces)
    x0, x1, za, zb = (pieces[:, i] for i in range(4))
    vy = np.stack([pieces[:, 4], pieces[:, 6], pieces[:, 7], pieces[:, 5]], axis=1)  # (P, 4)
    vz = np.stack([za, za, zb, zb], axis=1)
    for start in range(0, len(points), chunk):
        at = points[start:start + chunk, None, None, :] + tips[None, :, None, :]  # (n, T, 1, 3)
        x, y, z = at[..., 0], at[..., 1], at[..., 2]
        shape = np.broadcast(x, x0).shape
        level = (x0 <= x) & (x < x1)
        inside = np.ones(shape, dtype=bool)
        bits = np.zeros(shape, dtype=np.int64)
        ny_on, nz_on = np.zeros(shape), np.zeros(shape)
        best, by, bz = np.full(shape, np.inf), np.zeros(shape), np.zeros(shape)
        with np.errstate(invalid="ignore", divide="ignore"):
            for e in range(4):
                py, pz = vy[:, e], vz[:, e]
                ey, ez = vy[:, (e + 1) % 4] - py, vz[:, (e + 1) % 4] - pz
                length2 = ey * ey + ez * ez
                real = length2 != 0.0
                cross = ey * (z - pz) - ez * (y - py)
                inside &= ~(real & (cross < 0.0))
                along = (y - py) * ey + (z - pz) * ez
                length = np.sqrt(length2)
                gap = -cross / length
                side = level & real & (along >= 0.0) & (along <= length2) & (gap >= 0.0) & (gap <= band)
                bits |= _direction_bits_numpy(0.0, ez / length, -ey / length, DIRECTION_THRESHOLD, side)
                t = np.minimum(np.maximum(along / length2, 0.0), 1.0)
                cy, cz = py + t * ey, pz + t * ez
                d2 = (y - cy) * (y - cy) + (z - cz) * (z - cz)
                on = real & (d2 == 0.0)
                ny_on = ny_on + np.where(on, ez / length, 0.0)
                nz_on = nz_on - np.where(on, ey / length, 0.0)
                closer = real & (d2 < best)
                best = np.where(closer, d2, best)
                by = np.where(closer, y - cy, by)
                bz = np.where(closer, z - cz, bz)
        front = x - x1
        bits |= np.where(inside & (front >= 0.0) & (front <= band), SURFACE, 0)
        # the physical contact within reach: the direction from the nearest point
        dx = x - np.minimum(np.maximum(x, x0), x1)
        dy = np.where(inside, 0.0, by)
        dz = np.where(inside, 0.0, bz)
        dist2 = dx * dx + dy * dy + dz * dz
        within = (dist2 <= reach * reach) & (reach > 0.0)
        on_surface = dist2 == 0.0
        strictly = (x0 < x) & (x < x1)
        dx = np.where(on_surface, (x == x1).astype(float) - (x == x0).astype(float), dx)
        dy = np.where(on_surface & strictly, ny_on, dy)
        dz = np.where(on_surface & strictly, nz_on, dz)
        dist2 = np.where(on_surface, dx * dx + dy * dy + dz * dz, dist2)
        bits |= _direction_bits_numpy(dx, dy, dz, DIRECTION_THRESHOLD * np.sqrt(dist2), within & (dist2 > 0.0))
        out[start:start + chunk] = np.bitwise_or.reduce(bits.reshape(len(bits), -1), axis=1)
    return out
