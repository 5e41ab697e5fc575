"""The point-mass filter's step kernels — predict, update, compress — over plain-array state.

:class:`~pbdpomdp.estimation.pmf.PointMassFilter` keeps its state in the arrays below and its methods
call these kernels; the agent's step kernel (:mod:`pbdpomdp.policy._agent_step`) and the studies' fused
rollout compose the same kernels, so each step of the filter has one implementation
(docs/architecture.md, "The kernel rule"). Each kernel has a NumPy twin (``*_numpy``) built on the
NumPy twins of :mod:`pbdpomdp.estimation._kernels`, for the tests.

``state`` — the filter's own arrays, updated in place::

    pdfs    (2, nx, ny, nz) float64   the two mass buffers; flags[WHICH] says which holds the pdf
    bbox    (6,) int64                the active index box (half-open per axis)
    offset  (3,) float64, cells       the sub-cell displacement of the whole density
    pressed (3, 2) bool               [axis, side −/+]: the mass is held by a surface there
    scal    (N_SCAL,) float64         PENDING (cells², per axis), TRAVEL (m since the last applied
                                      reading), TOTAL and EXPLAINED (of the last multiplication),
                                      LAST_DROPPED, DROPPED (mass cropped), LOG_EVIDENCE
    flags   (N_FLAGS,) int64          WHICH, LAST_FEATURE (−1: none), CACHE_VALID, CHANGED,
                                      MODE_VALID (the sticky mode was drawn), SENSED (a contact was read)
    cache   (N_CACHE,) float64        the belief of the masses at zero offset: MAP position (3, m),
                                      mean (3, m), covariance (9, m², row-major), the coefficients of
                                      det(Σ + v I) (3), the exact entropy (nats), the peak cell mass
    mode    (3,) int64                the sticky mode's cell (MODE_STICKY), carried with the mass
    rng     (1,) uint64               the state of the filter's own generator (splitmix64), seeded at
                                      reset from the generator given to it: the sticky mode's draws

``model`` — read-only: ``free`` (nx, ny, nz) bool, ``blocked`` (3, 2, nx, ny, nz) uint8, ``n_blocked``
(nx, ny, nz) uint8 (the :class:`~pbdpomdp.estimation.models.GridLikelihood` tables), ``tables`` (32, nx,
ny, nz) float64 and ``have`` (32,) bool (each feature's cell likelihood, where filled), ``grid_lower``
(3,) m, ``solids_lower``/``solids_upper`` (B, 3) m and ``tips`` (T, 3) m (the world, for the contact
anchoring).

``params`` (N_PARAMS,) float64: RES (m), NOISE_BATCH (cells²), MEASUREMENT_LENGTH (m), EXPLAIN_LEVEL,
RECOVER_THRESHOLD, ACTIVE_THRESHOLD, MAP_RTOL, EXACT (1: exact grid entropy), LOG_CELL_VOLUME,
LOG_MISS5 (log of the evidence floor of a recovered reading), ENTROPY_EXTRA (m² per axis added to the
covariance for the Gaussian entropy only: :class:`~pbdpomdp.estimation.coarse.CoarseEntropyFilter`),
MODE_RULE (MODE_CENTROID, MODE_ARGMAX,
MODE_STICKY), STICKY_KEEP (the sticky mode is kept while its cell holds at least this fraction of the
peak), CONV_VARIANCE (m² per axis; 0: off) and CONV_EVERY (m) of the convolution noise model, OPEN_BORDER
(1: mass moved across the grid's border leaves it; the model's tables are then the open ones).

**Mode rules** (the most likely state x̂ of b = [x̂, H]): MODE_CENTROID — the peak cell, ties broken
toward the tied set's centroid (a flat belief's centre); MODE_ARGMAX — the first peak cell in C order;
MODE_STICKY — the authors' rule (``peg_filter/src/belief_features/mode_feature.cpp``,
``ModeBeliefCompress::arg_max_x``; MATLAB ``argmax_x_bel``): a mode drawn at random, carried with the
mass, kept while its cell holds at least STICKY_KEEP (0.8) of the peak, else drawn again. A draw picks a
cell with probability proportional to its mass among the cells holding at least STICKY_KEEP of the peak
(a flat belief: uniformly over it, as ``argmax_x_bel`` picks a random point when all weights are equal; a
peaked one: at or next to the peak, as the C++ takes the maximum).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from pbdpomdp import _world_kernels as W
from pbdpomdp.estimation import _kernels as K
from pbdpomdp.estimation import _motion_kernels as M
from pbdpomdp.estimation import _pmf_mode as D

# scal
(PENDING, TRAVEL, TOTAL, EXPLAINED, LAST_DROPPED, DROPPED, LOG_EVIDENCE, LEFT, CONV_X, CONV_Y, CONV_Z,
 RESTARTS, N_SCAL) = range(13)
# flags
WHICH, LAST_FEATURE, CACHE_VALID, CHANGED, MODE_VALID, SENSED, N_FLAGS = range(7)
# cache
C_MAP, C_MEAN, C_COV, C_COEF, C_EXACT, C_PEAK, N_CACHE = 0, 3, 6, 15, 18, 19, 20
# params
(RES, NOISE_BATCH, MEASUREMENT_LENGTH, EXPLAIN_LEVEL, RECOVER_THRESHOLD, ACTIVE_THRESHOLD, MAP_RTOL, EXACT,
 LOG_CELL_VOLUME, LOG_MISS5, ENTROPY_EXTRA, MODE_RULE, STICKY_KEEP, CONV_VARIANCE, CONV_EVERY, OPEN_BORDER,
 N_PARAMS) = range(17)
MODE_CENTROID, MODE_ARGMAX, MODE_STICKY = 0, 1, 2
MODE_RULES = ("centroid", "argmax", "sticky")
# update() results
SKIPPED, APPLIED, UNEXPLAINED, NEED_TABLE = 0, 1, 2, 3
# belief() results
BELIEF_OK, NO_MASS, NOT_POSITIVE_DEFINITE = 0, 1, 2

MAX_PASS_VARIANCE = 0.25  # cells² per diffusion pass (a = 1/8), inside the positivity bound a ≤ 1/6
PRESSED_OFFSET = 0.5 - 1e-9  # |offset| of mass pressed against a surface at its cell's boundary
GONE = 1e-9  # mass left after everything but this much left the grid: round-off, a restart
LOG_2PIE_3 = float(3.0 * np.log(2.0 * np.pi * np.e))
#: Contact bits -> (bit, axis, side of the obstacle): the plug is pressed against a face on that side.
CONTACT_SIDES = ((1, 0, -1), (2, 1, 1), (4, 1, -1), (8, 2, 1), (16, 2, -1))
_ANCHOR_BISECTIONS = 24


# -- helpers ------------------------------------------------------------------------------------
@njit(cache=True)
def _changed(flags, pressed):
    """The masses moved or were reweighted: the cached belief and the pressed state are stale."""
    flags[CACHE_VALID] = 0
    pressed[:, :] = False


@njit(cache=True)
def _grow(bbox, shape, params, pad=1):
    """With an active region, the box grown by ``pad`` cells (what a move or a diffusion pass may reach)."""
    if params[ACTIVE_THRESHOLD] > 0:
        bbox[:] = K.expand_bbox(bbox, shape, pad)


@njit(cache=True)
def _shape(pdfs):
    return np.array([pdfs.shape[1], pdfs.shape[2], pdfs.shape[3]], dtype=np.int64)


@njit(cache=True)
def shift(state, model, params, axis, sign, cells=1):
    """Move the masses ``cells`` cells along ``axis`` (``sign`` ±1) in one pass; returns the fraction
    stopped short by surfaces (mass carried across an open border leaves the grid, counted in LEFT).

    When nothing was stopped or left the density moved rigidly, so a cached belief moves with it.
    """
    pdfs, bbox, offset, pressed, scal, flags, cache, mode, rng = state
    which = flags[WHICH]
    valid = flags[CACHE_VALID]
    table = model[1][axis, 1 if sign > 0 else 0]
    n = pdfs.shape[axis + 1]
    if flags[MODE_VALID]:  # the sticky mode moves with its cell's mass (and stays when that leaves)
        for _ in range(cells):
            target = mode[axis] + sign
            if table[mode[0], mode[1], mode[2]] != 0 or not 0 <= target < n:
                break
            mode[axis] = target
    held, left = M.shift_blocked_by(pdfs[which], pdfs[1 - which], table, axis, sign, cells, bbox)
    scal[LEFT] += left
    _changed(flags, pressed)
    flags[WHICH] = 1 - which
    _grow(bbox, _shape(pdfs), params, cells)
    if held == 0.0 and left == 0.0 and valid:
        cache[C_MAP + axis] += sign * cells * params[RES]
        cache[C_MEAN + axis] += sign * cells * params[RES]
        flags[CACHE_VALID] = 1
    return held


@njit(cache=True)
def diffuse(state, model, params, variance):
    """Isotropic diffusion of ``variance`` cells² per axis as 7-point passes, blocked by solids."""
    pdfs, bbox, offset, pressed, scal, flags, cache, mode, rng = state
    _changed(flags, pressed)
    blocked = model[1]
    passes = int(math.ceil(variance / MAX_PASS_VARIANCE))
    a = variance / (2.0 * passes)
    shape = _shape(pdfs)
    for _ in range(passes):
        which = flags[WHICH]
        if params[OPEN_BORDER] != 0.0:  # a fraction a of each border cell's mass leaves per open face
            for axis in range(3):
                for side in range(2):
                    scal[LEFT] += a * M.border_mass(pdfs[which], bbox, axis, side, blocked[axis, side])
        M.diffuse_blocked(pdfs[which], pdfs[1 - which], model[0], model[2], a, bbox)
        flags[WHICH] = 1 - which
        _grow(bbox, shape, params)


# -- predict -----------------------------------------------------------------------------------
@njit(cache=True)
def whole_cells(offset, sign):
    """Whole cells the sub-cell ``offset`` (cells) carries along ``sign``: the shifts that bring it back
    into [−0.5, 0.5)."""
    if sign > 0:
        return int(math.floor(offset - 0.5)) + 1 if offset >= 0.5 else 0
    return int(math.ceil(-0.5 - offset)) if offset < -0.5 else 0


@njit(cache=True)
def predict(state, model, params, dx, dy, dz, variance):
    """Motion update by the displacement (dx, dy, dz) m with noise ``variance`` m² per axis.

    The displacement is added to the sub-cell offset exactly; whole cells are carried as shifts
    (mass stopped by a surface stays at it); the noise is pending until it reaches NOISE_BATCH.
    """
    pdfs, bbox, offset, pressed, scal, flags, cache, mode, rng = state
    res = params[RES]
    shape = _shape(pdfs)
    if (abs(offset[0] + dx / res) > shape[0] + 1 or abs(offset[1] + dy / res) > shape[1] + 1
            or abs(offset[2] + dz / res) > shape[2] + 1):  # refused before any state changes
        raise ValueError("the displacement carries the belief beyond the whole grid")
    left = scal[LEFT]
    offset[0] += dx / res
    offset[1] += dy / res
    offset[2] += dz / res
    scal[TRAVEL] += math.sqrt(dx * dx + dy * dy + dz * dz)
    scal[PENDING] += variance / (res * res)
    if params[CONV_VARIANCE] > 0.0:
        # The authors' motion noise: a fixed-variance kernel after the first contact, every CONV_EVERY
        # metres of travel (point_mass_filter.cpp, motion_update).
        scal[CONV_X] += dx
        scal[CONV_Y] += dy
        scal[CONV_Z] += dz
        cx, cy, cz = scal[CONV_X], scal[CONV_Y], scal[CONV_Z]
        if flags[SENSED] and math.sqrt(cx * cx + cy * cy + cz * cz) >= params[CONV_EVERY]:
            scal[PENDING] += params[CONV_VARIANCE] / (res * res)
            scal[CONV_X], scal[CONV_Y], scal[CONV_Z] = 0.0, 0.0, 0.0
    for axis in range(3):
        for sign in (1, -1):
            side = 1 if sign > 0 else 0
            cells = whole_cells(offset[axis], sign)
            if cells > 0:
                if pressed[axis, side] or shift(state, model, params, axis, sign, cells) > 0.5:
                    # Most of the mass is pressed against a surface and stopped short: it stays at the
                    # surface (the cell's boundary), rather than a cell beyond it.
                    pressed[axis, side] = True
                    offset[axis] = sign * PRESSED_OFFSET
                else:
                    offset[axis] -= sign * cells
    pending = scal[PENDING]
    if pending > 0 and pending >= params[NOISE_BATCH]:
        diffuse(state, model, params, pending)
        scal[PENDING] = 0.0
    lost = scal[LEFT] - left
    if lost > 0.0:  # mass left the grid: the rest renormalised (the masses sum to 1 after each step)
        # (what is left of less than GONE is round-off: all the mass left, and normalise restarts)
        scal[TOTAL] = 1.0 - lost if 1.0 - lost > GONE else 0.0
        normalise(state, model, params, 0)


# -- update --------------------------------------------------------------------------------------
@njit(cache=True)
def update(state, model, params, feature):
    """Measurement update with the feature code ``feature`` (0..31).

    Returns SKIPPED (the same reading from almost the same place: log evidence 0), APPLIED (the pdf
    is reweighted, normalised and anchored; log evidence log Z), NEED_TABLE (the feature's
    likelihood is not in ``tables`` yet: nothing changed) or UNEXPLAINED (no cell holding mass
    explains it: the pdf holds the product, and the caller recovers, sets scal[TOTAL] and calls
    :func:`normalise`).
    """
    pdfs, bbox, offset, pressed, scal, flags, cache, mode, rng = state
    if feature == flags[LAST_FEATURE] and scal[TRAVEL] < params[MEASUREMENT_LENGTH]:
        scal[LOG_EVIDENCE] = 0.0
        return SKIPPED
    tables, have = model[3], model[4]
    if not have[feature]:
        return NEED_TABLE
    flags[CHANGED] = 1 if feature != flags[LAST_FEATURE] else 0
    flags[LAST_FEATURE] = feature
    if feature != 0:
        flags[SENSED] = 1
    scal[TRAVEL] = 0.0
    total, explained = K.multiply_total(pdfs[flags[WHICH]], tables[feature], params[EXPLAIN_LEVEL], bbox)
    scal[TOTAL], scal[EXPLAINED] = total, explained
    if explained < params[RECOVER_THRESHOLD]:
        scal[LOG_EVIDENCE] = max(math.log(explained) if explained > 0 else -np.inf, params[LOG_MISS5])
        return UNEXPLAINED
    scal[LOG_EVIDENCE] = math.log(total)
    normalise(state, model, params, feature)
    return APPLIED


@njit(cache=True)
def normalise(state, model, params, feature):
    """Scale the pdf by 1 / scal[TOTAL] (cropping it with an active region), then anchor the offset on
    the surfaces a changed contact ``feature`` presses against."""
    pdfs, bbox, offset, pressed, scal, flags, cache, mode, rng = state
    _changed(flags, pressed)
    which = flags[WHICH]
    if not scal[TOTAL] > 0.0:
        # All the mass left the grid (the measured motion ruled every cell out): start again from the
        # uniform density over the free cells, counted in scal[RESTARTS].
        free = model[0]
        pdf, other = pdfs[which], pdfs[1 - which]
        count = 0.0
        for i in range(pdf.shape[0]):
            for j in range(pdf.shape[1]):
                for k in range(pdf.shape[2]):
                    count += 1.0 if free[i, j, k] else 0.0
        for i in range(pdf.shape[0]):
            for j in range(pdf.shape[1]):
                for k in range(pdf.shape[2]):
                    pdf[i, j, k] = 1.0 / count if free[i, j, k] else 0.0
                    other[i, j, k] = 0.0
        bbox[0], bbox[1], bbox[2], bbox[3], bbox[4], bbox[5] = 0, pdf.shape[0], 0, pdf.shape[1], 0, pdf.shape[2]
        flags[MODE_VALID] = 0
        scal[RESTARTS] += 1.0
        return
    crop = params[ACTIVE_THRESHOLD] > 0
    old = bbox.copy()
    new, dropped = K.scale_crop(pdfs[which], 1.0 / scal[TOTAL], params[ACTIVE_THRESHOLD], crop, old)
    if crop:
        K.zero_outside(pdfs[1 - which], old, new)
    bbox[:] = new
    scal[LAST_DROPPED] = dropped
    scal[DROPPED] += dropped
    if flags[CHANGED] and feature:
        anchor(state, model, params, feature)


@njit(cache=True)
def _free_at(centre, axis, t, res, model, probe):
    """Is the plug free at ``centre`` moved ``t`` cells along ``axis``?"""
    for a in range(3):
        probe[0, a] = centre[a]
    probe[0, axis] += t * res
    return W.free_mask(probe, model[8], model[6], model[7])[0]


@njit(cache=True)
def anchor(state, model, params, feature):
    """Put the sub-cell offset on the surfaces the contact ``feature`` says the plug is pressed against:
    along each pressed normal, where the surface cuts the most likely cell (bisection on the world's
    free space from the cell's centre — or its far face when the centre is inside the solid — to one
    cell beyond it)."""
    pdfs, bbox, offset, pressed, scal, flags, cache, mode, rng = state
    res = params[RES]
    index = K.map_index(pdfs[flags[WHICH]], bbox, 1e-9)
    lower = model[5]
    centre = np.empty(3)
    for a in range(3):
        centre[a] = lower[a] + (index[a] + 0.5) * res
    probe = np.empty((1, 3))
    for bit, axis, side in CONTACT_SIDES:
        if not feature & bit:
            continue
        if _free_at(centre, axis, side * 1.0, res, model, probe):
            continue  # no surface within a cell: leave the offset as it is
        free_t = 2.0
        for t in (0.0, -0.25, -0.5):
            if _free_at(centre, axis, side * t, res, model, probe):
                free_t = t
                break
        if free_t > 1.0:
            continue  # the plug fits only elsewhere in the cell: leave the offset
        blocked_t = 1.0
        for _ in range(_ANCHOR_BISECTIONS):
            mid = 0.5 * (free_t + blocked_t)
            if _free_at(centre, axis, side * mid, res, model, probe):
                free_t = mid
            else:
                blocked_t = mid
        offset[axis] = min(max(side * free_t, -PRESSED_OFFSET), PRESSED_OFFSET)
        pressed[axis, (side + 1) // 2] = True


# -- compress ----------------------------------------------------------------------------------
@njit(cache=True)
def widened_determinant(cache, v):
    """det(Σ + v I) of the cached covariance, from its characteristic coefficients."""
    return ((v + cache[C_COEF + 2]) * v + cache[C_COEF + 1]) * v + cache[C_COEF]


@njit(cache=True)
def compress_cache(state, model, params):
    """The belief of the masses at zero offset into ``cache`` (§4.3): MAP cell centre, mean, covariance
    of the piecewise-constant density (cell centres' covariance + res²/12 per axis), det(Σ + v I)'s
    coefficients and the exact entropy. BELIEF_OK, NO_MASS or NOT_POSITIVE_DEFINITE."""
    pdfs, bbox, offset, pressed, scal, flags, cache, mode, rng = state
    res = params[RES]
    exact = params[EXACT] != 0.0
    total, mean, cov, plogp, peak, index = K.compress_stats(pdfs[flags[WHICH]], bbox, model[5], res, exact,
                                                            params[MAP_RTOL])
    if not (math.isfinite(total) and total > 0):
        return NO_MASS
    spread = res * res / 12.0
    lower = model[5]
    pdf = pdfs[flags[WHICH]]
    rule = params[MODE_RULE]
    if rule == MODE_ARGMAX:
        D.first_argmax(pdf, bbox, index)
    elif rule == MODE_STICKY:
        keep = params[STICKY_KEEP] * peak
        if not (flags[MODE_VALID] and pdf[mode[0], mode[1], mode[2]] >= keep):
            D.draw_cell(pdf, bbox, keep, D.uniform(rng), mode)
            flags[MODE_VALID] = 1
        for a in range(3):
            index[a] = mode[a]
    cache[C_PEAK] = peak
    for a in range(3):
        cache[C_MAP + a] = lower[a] + (index[a] + 0.5) * res
        cache[C_MEAN + a] = mean[a]
        for c in range(3):
            cache[C_COV + 3 * a + c] = cov[a, c] + (spread if a == c else 0.0)
    k = C_COV
    a_, b_, c_ = cache[k], cache[k + 1], cache[k + 2]
    d_, e_ = cache[k + 4], cache[k + 5]
    f_ = cache[k + 8]
    cache[C_COEF] = a_ * (d_ * f_ - e_ * e_) - b_ * (b_ * f_ - c_ * e_) + c_ * (b_ * e_ - c_ * d_)
    cache[C_COEF + 1] = (a_ * d_ - b_ * b_) + (a_ * f_ - c_ * c_) + (d_ * f_ - e_ * e_)
    cache[C_COEF + 2] = a_ + d_ + f_
    # −Σ (p/T) ln(p/T) = −(Σ p ln p)/T + ln T, plus ln V for the density of a cell.
    cache[C_EXACT] = (-plogp / total + math.log(total) + params[LOG_CELL_VOLUME]) if exact else 0.0
    if not widened_determinant(cache, 0.0) > 0.0:
        return NOT_POSITIVE_DEFINITE
    flags[CACHE_VALID] = 1
    return BELIEF_OK


@njit(cache=True)
def belief(state, model, params, out):
    """The compressed belief b = [x̂^MAP, H] of the displaced, widened density into ``out`` (8,):
    x, y, z (m), H (nats), then the displacement ox, oy, oz (m) and the pending variance (m² per axis)
    it includes. The Gaussian H is ½(3 ln 2πe + ln det(Σ + v I)); the exact one ignores pending noise.
    BELIEF_OK, NO_MASS or NOT_POSITIVE_DEFINITE."""
    pdfs, bbox, offset, pressed, scal, flags, cache, mode, rng = state
    if not flags[CACHE_VALID]:
        status = compress_cache(state, model, params)
        if status != BELIEF_OK:
            return status
    res = params[RES]
    variance = scal[PENDING] * res * res
    if params[EXACT] != 0.0 and params[ENTROPY_EXTRA] == 0.0:
        h = cache[C_EXACT]
    else:
        det = widened_determinant(cache, variance + params[ENTROPY_EXTRA])
        if not det > 0.0:
            return NOT_POSITIVE_DEFINITE
        h = 0.5 * (LOG_2PIE_3 + math.log(det))
    for a in range(3):
        out[4 + a] = offset[a] * res
        out[a] = cache[C_MAP + a] + out[4 + a]
    out[3] = h
    out[7] = variance
    return BELIEF_OK


# -- replay --------------------------------------------------------------------------------------
REPLAY_PREDICT, REPLAY_UPDATE, REPLAY_BELIEF = 0, 1, 2


@njit(cache=True)
def replay(state, model, params, noise_per_metre, velocity, dt, features, out, cursor):
    """The filter over a recorded demonstration: per sample t, predict by ``velocity[t]`` (N, 3) m/s
    over ``dt[t]`` (N,) s (noise q = ``noise_per_metre`` m²/m), update with ``features[t]`` (N,) and the
    belief b_t = [x̂^MAP, H] into ``out[t]`` (N, 4), from ``cursor`` = [t, phase] (updated in place).

    Returns BELIEF_OK at the end, or where Python is needed: NEED_TABLE (fill the table of
    ``features[t]``, resume at REPLAY_UPDATE), UNEXPLAINED (recover, resume at REPLAY_BELIEF), or the
    belief's NO_MASS / NOT_POSITIVE_DEFINITE offset by 10.
    """
    b = np.empty(8)
    n = features.shape[0]
    while cursor[0] < n:
        t = cursor[0]
        if cursor[1] == REPLAY_PREDICT:
            dx, dy, dz = velocity[t, 0] * dt[t], velocity[t, 1] * dt[t], velocity[t, 2] * dt[t]
            predict(state, model, params, dx, dy, dz, noise_per_metre * math.sqrt(dx * dx + dy * dy + dz * dz))
            cursor[1] = REPLAY_UPDATE
        if cursor[1] == REPLAY_UPDATE:
            status = update(state, model, params, features[t])
            if status == NEED_TABLE or status == UNEXPLAINED:
                return status
            cursor[1] = REPLAY_BELIEF
        status = belief(state, model, params, b)
        if status != BELIEF_OK:
            return 10 + status
        for a in range(4):
            out[t, a] = b[a]
        cursor[0] = t + 1
        cursor[1] = REPLAY_PREDICT
    return BELIEF_OK


# -- NumPy twins (tests) ---------------------------------------------------------------------------
def _changed_numpy(flags, pressed):
    flags[CACHE_VALID] = 0
    pressed[...] = False


def shift_numpy(state, model, params, axis, sign, cells=1):
    """NumPy twin of :func:`shift`."""
    pdfs, bbox, offset, pressed, scal, flags, cache, mode, rng = state
    which = int(flags[WHICH])
    valid = flags[CACHE_VALID]
    table = model[1][axis, 1 if sign > 0 else 0]
    if flags[MODE_VALID]:
        for _ in range(cells):
            if table[tuple(mode)] != 0 or not 0 <= mode[axis] + sign < pdfs.shape[axis + 1]:
                break
            mode[axis] += sign
    held, left = M.shift_blocked_by_numpy(pdfs[which], pdfs[1 - which], table, axis, sign, cells, bbox)
    scal[LEFT] += left
    _changed_numpy(flags, pressed)
    flags[WHICH] = 1 - which
    if params[ACTIVE_THRESHOLD] > 0:
        bbox[:] = K.expand_bbox_numpy(bbox, np.array(pdfs.shape[1:]), cells)
    if held == 0.0 and left == 0.0 and valid:
        cache[C_MAP + axis] += sign * cells * params[RES]
        cache[C_MEAN + axis] += sign * cells * params[RES]
        flags[CACHE_VALID] = 1
    return held


def predict_numpy(state, model, params, dx, dy, dz, variance):
    """NumPy twin of :func:`predict`."""
    pdfs, bbox, offset, pressed, scal, flags, cache, mode, rng = state
    res = params[RES]
    if np.any(np.abs(offset + np.array([dx, dy, dz]) / res) > np.array(pdfs.shape[1:]) + 1):
        raise ValueError("the displacement carries the belief beyond the whole grid")
    left = scal[LEFT]
    offset += np.array([dx, dy, dz]) / res
    scal[TRAVEL] += float(np.linalg.norm([dx, dy, dz]))
    scal[PENDING] += variance / res**2
    if params[CONV_VARIANCE] > 0:
        scal[CONV_X:CONV_Z + 1] += (dx, dy, dz)
        if flags[SENSED] and np.linalg.norm(scal[CONV_X:CONV_Z + 1]) >= params[CONV_EVERY]:
            scal[PENDING] += params[CONV_VARIANCE] / res**2
            scal[CONV_X:CONV_Z + 1] = 0.0
    for axis in range(3):
        for sign in (1, -1):
            side = 1 if sign > 0 else 0
            cells = whole_cells(offset[axis], sign)
            if cells > 0:
                if pressed[axis, side] or shift_numpy(state, model, params, axis, sign, cells) > 0.5:
                    pressed[axis, side] = True
                    offset[axis] = sign * PRESSED_OFFSET
                else:
                    offset[axis] -= sign * cells
    pending = scal[PENDING]
    if pending > 0 and pending >= params[NOISE_BATCH]:
        _changed_numpy(flags, pressed)
        passes = int(np.ceil(pending / MAX_PASS_VARIANCE))
        for _ in range(passes):
            which = int(flags[WHICH])
            if params[OPEN_BORDER]:
                for axis in range(3):
                    for side in range(2):
                        scal[LEFT] += pending / (2 * passes) * float(M.border_mass(pdfs[which], bbox, axis, side,
                                                                                     model[1][axis, side]))
            M.diffuse_blocked_numpy(pdfs[which], pdfs[1 - which], model[0], model[2], pending / (2 * passes), bbox)
            flags[WHICH] = 1 - which
            if params[ACTIVE_THRESHOLD] > 0:
                bbox[:] = K.expand_bbox_numpy(bbox, np.array(pdfs.shape[1:]), 1)
        scal[PENDING] = 0.0
    lost = scal[LEFT] - left
    if lost > 0.0:
        _rescale_numpy(state, model, params, 1.0 - lost if 1.0 - lost > GONE else 0.0)


def _rescale_numpy(state, model, params, total):
    """The twin of :func:`normalise` without a feature: scale by 1 / total, crop, both buffers zero outside."""
    pdfs, bbox, offset, pressed, scal, flags, cache, mode, rng = state
    _changed_numpy(flags, pressed)
    which = int(flags[WHICH])
    if not total > 0.0:  # twin of normalise's restart from the uniform density over the free cells
        free = np.asarray(model[0], dtype=float)
        pdfs[which] = free / free.sum()
        pdfs[1 - which] = 0.0
        bbox[:] = (0, pdfs.shape[1], 0, pdfs.shape[2], 0, pdfs.shape[3])
        flags[MODE_VALID] = 0
        scal[RESTARTS] += 1.0
        return
    crop = params[ACTIVE_THRESHOLD] > 0
    old = bbox.copy()
    new, dropped = K.scale_crop_numpy(pdfs[which], 1.0 / total, params[ACTIVE_THRESHOLD], crop, old)
    if crop:
        outside = np.ones(pdfs.shape[1:], dtype=bool)
        outside[new[0]:new[1], new[2]:new[3], new[4]:new[5]] = False
        pdfs[1 - which][outside] = 0.0
    bbox[:] = new
    scal[TOTAL] = total
    scal[LAST_DROPPED] = dropped
    scal[DROPPED] += dropped


def update_numpy(state, model, params, feature):
    """NumPy twin of :func:`update` (and of :func:`normalise` and :func:`anchor` after it)."""
    pdfs, bbox, offset, pressed, scal, flags, cache, mode, rng = state
    if feature == flags[LAST_FEATURE] and scal[TRAVEL] < params[MEASUREMENT_LENGTH]:
        scal[LOG_EVIDENCE] = 0.0
        return SKIPPED
    if not model[4][feature]:
        return NEED_TABLE
    flags[CHANGED] = int(feature != flags[LAST_FEATURE])
    flags[LAST_FEATURE] = feature
    if feature != 0:
        flags[SENSED] = 1
    scal[TRAVEL] = 0.0
    total, explained = K.multiply_total_numpy(pdfs[int(flags[WHICH])], model[3][feature], params[EXPLAIN_LEVEL], bbox)
    scal[TOTAL], scal[EXPLAINED] = total, explained
    if explained < params[RECOVER_THRESHOLD]:
        scal[LOG_EVIDENCE] = max(np.log(explained) if explained > 0 else -np.inf, params[LOG_MISS5])
        return UNEXPLAINED
    scal[LOG_EVIDENCE] = np.log(total)
    _rescale_numpy(state, model, params, total)
    if flags[CHANGED] and feature:
        anchor_numpy(state, model, params, feature)
    return APPLIED


def anchor_numpy(state, model, params, feature):
    """NumPy twin of :func:`anchor` (bisection on :func:`~pbdpomdp._world_kernels.free_mask_numpy`)."""
    pdfs, bbox, offset, pressed, scal, flags, cache, mode, rng = state
    res = params[RES]
    centre = model[5] + (K.map_index_numpy(pdfs[int(flags[WHICH])], bbox, 1e-9) + 0.5) * res

    def free_at(axis, t):
        probe = centre.copy()
        probe[axis] += t * res
        return bool(W.free_mask_numpy(probe[None, :], model[8], model[6], model[7])[0])

    for bit, axis, side in CONTACT_SIDES:
        if not feature & bit or free_at(axis, side * 1.0):
            continue
        free_t = next((t for t in (0.0, -0.25, -0.5) if free_at(axis, side * t)), None)
        if free_t is None:
            continue
        blocked_t = 1.0
        for _ in range(_ANCHOR_BISECTIONS):
            mid = 0.5 * (free_t + blocked_t)
            free_t, blocked_t = (mid, blocked_t) if free_at(axis, side * mid) else (free_t, mid)
        offset[axis] = np.clip(side * free_t, -PRESSED_OFFSET, PRESSED_OFFSET)
        pressed[axis, (side + 1) // 2] = True


def belief_numpy(state, model, params, out):
    """NumPy twin of :func:`belief` (and of :func:`compress_cache`), with slogdet for the entropy."""
    pdfs, bbox, offset, pressed, scal, flags, cache, mode, rng = state
    res = params[RES]
    if not flags[CACHE_VALID]:
        exact = params[EXACT] != 0.0
        pdf = pdfs[int(flags[WHICH])]
        total, mean, cov, plogp, peak, index = K.compress_stats_numpy(pdf, bbox, model[5], res, exact,
                                                                      params[MAP_RTOL])
        if not (np.isfinite(total) and total > 0):
            return NO_MASS
        index = np.array(index)
        view = pdf[bbox[0]:bbox[1], bbox[2]:bbox[3], bbox[4]:bbox[5]]
        if params[MODE_RULE] == MODE_ARGMAX:
            index = np.array(np.unravel_index(int(np.argmax(view)), view.shape)) + np.asarray(bbox)[0::2]
        elif params[MODE_RULE] == MODE_STICKY:
            keep = params[STICKY_KEEP] * peak
            if not (flags[MODE_VALID] and pdf[tuple(mode)] >= keep):
                D.draw_cell_numpy(pdf, bbox, keep, D.uniform_numpy(rng), mode)
                flags[MODE_VALID] = 1
            index = mode.copy()
        cache[C_PEAK] = peak
        cache[C_MAP:C_MAP + 3] = model[5] + (index + 0.5) * res
        cache[C_MEAN:C_MEAN + 3] = mean
        sigma = cov + res**2 / 12.0 * np.eye(3)
        cache[C_COV:C_COV + 9] = sigma.ravel()
        minors = sum(np.linalg.det(sigma[np.ix_(pair, pair)]) for pair in ((0, 1), (0, 2), (1, 2)))
        cache[C_COEF:C_COEF + 3] = np.linalg.det(sigma), minors, np.trace(sigma)  # det(Σ + v I)'s coefficients
        cache[C_EXACT] = (-plogp / total + np.log(total) + params[LOG_CELL_VOLUME]) if exact else 0.0
        flags[CACHE_VALID] = 1
    variance = scal[PENDING] * res**2
    if params[EXACT] != 0.0 and params[ENTROPY_EXTRA] == 0.0:
        h = cache[C_EXACT]
    else:
        widened = variance + params[ENTROPY_EXTRA]
        sign, logdet = np.linalg.slogdet(cache[C_COV:C_COV + 9].reshape(3, 3) + widened * np.eye(3))
        if sign <= 0:
            return NOT_POSITIVE_DEFINITE
        h = 0.5 * (LOG_2PIE_3 + logdet)
    out[4:7] = offset * res
    out[0:3] = cache[C_MAP:C_MAP + 3] + out[4:7]
    out[3] = h
    out[7] = variance
    return BELIEF_OK
