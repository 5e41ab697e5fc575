"""numba kernel of the studies' search rollout: many steps of agent + world in one compiled loop.

:func:`fused_steps` runs the steps of :func:`pbdpomdp.studies.search.search_rollout` — the agent's
act (:meth:`~pbdpomdp.policy.control.SearchAgent.act`: the point-mass filter's predict, update and
belief, the policy's direction, the §4.5 controller's command) and the kinematic world's step
(:meth:`~pbdpomdp.envs.search.SearchEnv.step`), then the rollout's own bookkeeping (distance, path,
first contact, recording) — in the same floating-point operations, in the same order, as that Python
code: it runs the compiled code of the numba kernels that code calls (:mod:`pbdpomdp.estimation._kernels`,
:mod:`pbdpomdp.policy._kernels`, :mod:`pbdpomdp.envs._contact`, :mod:`pbdpomdp._world_kernels`) at
its address (:func:`_native`) and writes the Python float arithmetic of the rest out again (IEEE
+ - * / sqrt; cos, sin and log are the C library's, as Python's ``math``; Python's ``min``/``max``
keep their choice on ties, see :func:`_pymin`). Its NumPy twin is that Python code itself:
``tests/studies/test_fast_rollout.py`` compares the two, float for float.

It returns to Python (a status code) for what needs Python, and is called again to resume:

* ``NEED_NOISE`` — at the start of a step whose noise row is past the pre-drawn block (the world's
  generator draws the next one);
* ``NEED_TABLE`` — at the start of a step whose feature has no likelihood table in ``tables`` yet (the
  filter's :class:`~pbdpomdp.estimation.models.GridLikelihood` computes it);
* ``RECOVER`` — after the update's multiplication, when no cell holding mass explains the feature
  (the filter's recovery, which uses ``scipy.ndimage``); resumed at ``PHASE_NORMALISE`` with the new
  total in ``fs[F_TOTAL]``;
* ``DIRECTION`` — when the GMM policy's kernel asks for a new mode or a fallback (the policy's
  generator draws it); resumed at ``PHASE_COMMAND`` with the direction in ``direction``;
* ``ERROR`` — an input the Python code rejects with a ValueError (``ist[I_DETAIL]`` says which);
* ``DONE`` — the episode ended (socket contact or step budget).

State layout: the float scalars in ``fs`` (``F_*``), the integers in ``ist`` (``I_*``), the constants
in ``cf`` (``C_*``) and ``ci`` (``K_*``); arrays are the filter's, the world's and the policy's own
(updated in place) or the rollout's outputs. Units as in the Python code: metres, seconds, newtons;
the filter's offset in cells, its pending noise in cells².
"""
from __future__ import annotations

import math

import numba
import numpy as np
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic

from pbdpomdp import _world_kernels as _wk
from pbdpomdp.envs import _contact as C
from pbdpomdp.estimation import _kernels as K
from pbdpomdp.policy import _kernels as PK

# Status codes.
DONE, NEED_NOISE, NEED_TABLE, RECOVER, DIRECTION, ERROR = 0, 1, 2, 3, 4, 5
# Where a step resumes (ist[I_PHASE]).
PHASE_STEP, PHASE_NORMALISE, PHASE_BELIEF, PHASE_COMMAND = 0, 1, 2, 3
# ERROR details (ist[I_DETAIL]).
BAD_OBSERVATION, BAD_TIME, NO_MASS, NOT_POSITIVE_DEFINITE, BAD_DIRECTION, BAD_ACTION = 1, 2, 3, 4, 5, 6
# Policy kinds (ci[K_POLICY]) and their spiral phases.
GMM, GREEDY, SPIRAL, NOISY_GREEDY = 0, 1, 2, 3
APPROACH, CENTRE, SPIRALLING = 0, 1, 2
# Controller modulation (ci[K_MODULATION]).
MOD_DIRECTION, MOD_TANGENTIAL, MOD_EDGES = 0, 1, 2
# Log evidence of the last update (ist[I_EVIDENCE]): skipped (0), applied (log total), recovered.
EVIDENCE_SKIPPED, EVIDENCE_APPLIED, EVIDENCE_RECOVERED = 0, 1, 2

# fs: float scalars.
(F_PENDING, F_TRAVEL, F_LAST_TIME, F_DISTANCE, F_LX, F_LY, F_LZ, F_TOTAL, F_EXPLAINED, F_DROPPED,
 F_LAST_DROPPED, F_BX, F_BY, F_BZ, F_BH, F_OX, F_OY, F_OZ, F_VARIANCE, F_FCX, F_FCY, F_FCZ) = range(22)
N_FS = 22
# ist: integer scalars.
(I_PHASE, I_WHICH, I_LAST_FEATURE, I_HAS_TIME, I_CACHE_VALID, I_TOUCHED, I_AGENT_STEPS, I_ENV_STEPS, I_ROW,
 I_FEATURE, I_SOCKET, I_STEPS, I_PATH, I_FIRST_CONTACT, I_SPIRAL, I_NORMAL, I_EVIDENCE, I_DETAIL, I_CHANGED,
 I_ENDED) = range(20)
N_IST = 20
# cf: float constants.
(C_RES, C_RES2, C_NOISE_PER_METRE, C_NOISE_BATCH, C_MEASUREMENT_LENGTH, C_EXPLAIN_LEVEL, C_RECOVER_THRESHOLD,
 C_ACTIVE_THRESHOLD, C_MAP_RTOL, C_LOG_2PIE_3, C_PRESSED_OFFSET, C_SOCKET_X, C_SOCKET_Y, C_SOCKET_Z,
 C_FORCE_SCALE, C_FORCE_TARGET, C_FORCE_GAIN, C_FORCE_LIMIT, C_SPEED_GAIN, C_MIN_SPEED, C_MAX_SPEED,
 C_ENV_DT, C_MODE_THRESHOLD, C_PITCH, C_WALL_TOLERANCE, C_PRESS, C_NOISY_KEEP, C_NOISY_SCALE,
 C_MAX_PASS_VARIANCE) = range(29)
N_CF = 29
# ci: integer constants.
(K_POLICY, K_MODULATE, K_MODULATION, K_HOLD_CONTACT, K_CROP, K_MAX_STEPS, K_PATH_STRIDE, K_RECORD) = range(8)
N_CI = 8


def _native(dispatcher, restype):
    """An intrinsic ``call(address, args)`` that calls ``dispatcher``'s compiled native function at
    ``address`` (:func:`native_address`) with the tuple ``args``, and returns its result (of numba type
    ``restype``, which :func:`native_address` checks: a cached loop must not call a kernel whose
    result has changed since it was compiled; numba's cache does not see a callee change).

    The fused loop calls the estimation, world and policy kernels this way rather than as numba
    functions: a numba call links the callee's code into the caller and optimises it again there, and
    the fast-math reductions (``multiply_total``, ``compress_stats``) then vectorise in another order
    (the last bits of a covariance differed); at the address runs the very machine code their Python
    callers run. It also keeps that code out of this module's compilation.
    """
    @intrinsic
    def call(typingctx, address, args):
        if not (isinstance(address, types.Integer) and isinstance(args, types.BaseTuple)):
            return None
        argtys = tuple(args)
        resolved = typingctx.resolve_function_type(types.Dispatcher(dispatcher), argtys, {})
        if resolved is None or resolved.return_type != restype:
            raise TypeError(f"{dispatcher.__name__}{argtys} returns {resolved and resolved.return_type}, not {restype}")

        def codegen(context, builder, signature, llargs):
            conv = context.call_conv
            function = builder.inttoptr(llargs[0], conv.get_function_type(restype, argtys).as_pointer())
            values = [builder.extract_value(llargs[1], i) for i in range(len(argtys))]
            status, result = conv.call_function(builder, function, restype, argtys, values)
            with cgutils.if_unlikely(builder, status.is_error):
                conv.return_status_propagate(builder, status)
            return result

        return restype(address, args), codegen

    return call


_F64 = types.float64
_INDEX = types.Array(types.int64, 1, "C")
#: The kernels the loop calls at their addresses (``addresses[A_*]``), in that order, and their results.
KERNELS = (K.shift_blocked, K.diffuse_blocked, K.multiply_total, K.scale_crop, K.zero_outside, K.compress_stats,
           K.map_index, C.advance, PK.gmr_direction, _wk.free_mask)
RESULTS = (_F64, types.none, types.UniTuple(_F64, 2), types.Tuple((_INDEX, _F64)), types.none,
           types.Tuple((_F64, types.Array(_F64, 1, "C"), types.Array(_F64, 2, "C"), _F64, _F64, _INDEX)), _INDEX,
           types.UniTuple(types.int64, 4), types.int64, types.Array(types.boolean, 1, "C"))
(A_SHIFT_BLOCKED, A_DIFFUSE_BLOCKED, A_MULTIPLY_TOTAL, A_SCALE_CROP, A_ZERO_OUTSIDE, A_COMPRESS_STATS, A_MAP_INDEX,
 A_ADVANCE, A_GMR_DIRECTION, A_FREE_MASK) = range(len(KERNELS))
N_KERNELS = len(KERNELS)
#: ``cache``: the filter's cached belief at zero offset — MAP position (3, m), mean (3, m), covariance
#: (3 x 3 row-major, m²) and the coefficients (c0, c1, c2) of det(covariance + v I).
CACHE_MAP, CACHE_MEAN, CACHE_COV, CACHE_C, N_CACHE = 0, 3, 6, 15, 18
#: ``recording`` columns: time (s), velocity (3, m/s), angular velocity (3, rad/s), wrench (6, N and N m),
#: feature, true position (3, m).
REC_TIME, REC_VELOCITY, REC_ANGULAR, REC_WRENCH, REC_FEATURE, REC_POSITION, N_REC = 0, 1, 4, 7, 13, 14, 17
(_shift_blocked, _diffuse_blocked, _multiply_total, _scale_crop, _zero_outside, _compress_stats, _map_index, _advance,
 _gmr_direction, _free_mask) = (_native(kernel, result) for kernel, result in zip(KERNELS, RESULTS))


def native_address(index: int, args: tuple) -> int:
    """Where ``KERNELS[index]`` is compiled for the types of ``args`` (compiled, or loaded from its
    cache, if it was not yet): the address of its native function, which its Python calls run."""
    dispatcher = KERNELS[index]
    signature = tuple(numba.typeof(a) for a in args)
    dispatcher.compile(signature)
    result = dispatcher.overloads[signature]
    if result.signature.return_type != RESULTS[index]:
        raise RuntimeError(f"{dispatcher.__name__} now returns {result.signature.return_type}, not {RESULTS[index]}: "
                           f"update pbdpomdp/studies/_rollout_kernels.py (its cached loop expects the old result)")
    return result.library.get_pointer_to_function(result.fndesc.llvm_func_name)


#: The helpers: compiled and cached like the kernel, but called only from numba (no CPython or C
#: wrapper, which would cost compile time for nothing). Split as they are, the module compiles in
#: about 7 s on a quiet machine; inlined into one function it took several times longer (numba's
#: passes grow faster than the code).
_inner = njit(cache=True, no_cpython_wrapper=True, no_cfunc_wrapper=True)

_SURFACE = 1
_EDGES = 2 | 4 | 8 | 16
#: The filter's contact bits -> (bit, axis, side of the obstacle), as pbdpomdp.estimation.pmf._CONTACT_SIDES.
_CONTACT_SIDES = ((1, 0, -1), (2, 1, 1), (4, 1, -1), (8, 2, 1), (16, 2, -1))


@_inner
def _pymax(a, b):
    """Python's ``max(a, b)``: ``b`` only when it is greater (a tie keeps ``a``, e.g. its sign of zero)."""
    return b if b > a else a


@_inner
def _pymin(a, b):
    """Python's ``min(a, b)``: ``b`` only when it is less."""
    return b if b < a else a


@_inner
def _unit3(x, y, z):
    """pbdpomdp.policy.baselines._unit3_floats: (x, y, z) / its norm, or -x when the norm is ~0."""
    norm = math.sqrt(x * x + y * y + z * z)
    if norm > 1e-12:
        return x / norm, y / norm, z / norm
    return -1.0, 0.0, 0.0


@_inner
def _normalise3(v, out):
    """BasePolicy's final normalisation of ``v`` (3,) into ``out``; False for a zero vector (NaN in Python)."""
    x, y, z = v[0], v[1], v[2]
    norm = math.sqrt(x * x + y * y + z * z)
    if norm == 0.0:
        return False
    out[0] = x / norm
    out[1] = y / norm
    out[2] = z / norm
    return True


@_inner
def _characteristic(cache):
    """Belief._widened_determinant's coefficients (c0, c1, c2) of det(cov + v I) of the cached covariance."""
    k = CACHE_COV
    a, b, cc = cache[k], cache[k + 1], cache[k + 2]
    d, e = cache[k + 4], cache[k + 5]
    f = cache[k + 8]
    cache[CACHE_C] = a * (d * f - e * e) - b * (b * f - cc * e) + cc * (b * e - cc * d)
    cache[CACHE_C + 1] = (a * d - b * b) + (a * f - cc * cc) + (d * f - e * e)
    cache[CACHE_C + 2] = a + d + f


@_inner
def _widened(cache, v):
    """det(cov + v I) of the cached covariance from its coefficients (as Belief._widened_determinant)."""
    return ((v + cache[CACHE_C + 2]) * v + cache[CACHE_C + 1]) * v + cache[CACHE_C]


@_inner
def _modulated(dx, dy, dz, fy, fz, force_scale):
    """pbdpomdp.policy.control._modulated: Eq. 4.5.4's rotation of (dx, dy, dz) by the lateral force."""
    c_y = _pymin(_pymax(fy / force_scale, -1.0), 1.0)
    c_z = _pymin(_pymax(fz / force_scale, -1.0), 1.0)
    angle_z = c_y * math.pi / 2
    angle_y = -c_z * math.pi / 2
    cz, sz = math.cos(angle_z), math.sin(angle_z)
    ux, uy = cz * dx - sz * dy, sz * dx + cz * dy
    cy, sy = math.cos(angle_y), math.sin(angle_y)
    return cy * ux + sy * dz, uy, cy * dz - sy * ux


@_inner
def _command(dx, dy, dz, out6, feature, px, py, pz, touched, cf, ci, command):
    """SearchController._command_floats into ``command`` (3,) m/s for the options search_rollout sets
    (``modulation``, ``hold_contact``; ``over_limit="stop"``, no tangent floor nor lift priority);
    returns the new ``touched_``."""
    fx, fy, fz = out6[0], out6[1], out6[2]
    surface = (feature & _SURFACE) != 0
    if ci[K_HOLD_CONTACT]:
        touched = touched or surface
        surface = surface or touched
    if ci[K_MODULATE]:
        scale_f = cf[C_FORCE_SCALE]
        if surface and ci[K_MODULATION] == MOD_EDGES:
            if feature & _EDGES:
                dx, dy, dz = _modulated(0.0, dy, dz, fy, fz, scale_f)
            else:
                dx = 0.0
        elif surface and ci[K_MODULATION] == MOD_TANGENTIAL:
            dx, dy, dz = _modulated(0.0, dy, dz, fy, fz, scale_f)
        else:
            dx, dy, dz = _modulated(dx, dy, dz, fy, fz, scale_f)
    max_speed = cf[C_MAX_SPEED]
    nu = _pymin(_pymax(cf[C_SPEED_GAIN] * math.sqrt(px * px + py * py + pz * pz), cf[C_MIN_SPEED]), max_speed)
    regulation = _pymin(_pymax(-cf[C_FORCE_GAIN] * (cf[C_FORCE_TARGET] - fx), -max_speed), max_speed)
    if math.sqrt(fx * fx + fy * fy + fz * fz) > cf[C_FORCE_LIMIT]:
        command[0], command[1], command[2] = _pymax(regulation, 0.0), 0.0, 0.0
    elif surface:
        if ci[K_HOLD_CONTACT]:
            regulation = _pymin(regulation, 0.0)
        command[0], command[1], command[2] = regulation + nu * _pymax(dx, 0.0), nu * dy, nu * dz
    else:
        command[0], command[1], command[2] = nu * dx, nu * dy, nu * dz
    return touched


@_inner
def _spiral(x, y, z, phase, cf, out):
    """SpiralPolicy._direction_floats into ``out`` (3,); returns the new phase."""
    on_wall = x <= cf[C_WALL_TOLERANCE]
    radius = math.sqrt(y * y + z * z)
    pitch, press = cf[C_PITCH], cf[C_PRESS]
    if phase == APPROACH:
        if not on_wall:
            out[0], out[1], out[2] = _unit3(-x, -y, -z)
            return phase
        phase = CENTRE
    if phase == CENTRE:
        if radius > 0.5 * pitch:
            out[0], out[1], out[2] = _unit3(-press, -(y / radius), -(z / radius))
            return phase
        phase = SPIRALLING
    if radius < 1e-9:
        ry, rz = 1.0, 0.0
    else:
        ry, rz = y / radius, z / radius
    ty, tz = -rz, ry
    a = pitch / (2.0 * math.pi)
    c = _pymax(radius, a)
    sy, sz = a * ry + c * ty, a * rz + c * tz
    norm = math.sqrt(sy * sy + sz * sz)
    out[0], out[1], out[2] = _unit3(-press, sy / norm, sz / norm)
    return phase


@_inner
def _free_at(centre, axis, t, res, lower, upper, tips, probe, addresses):
    """PointMassFilter._anchor's free_at: is the plug free at ``centre`` moved ``t`` cells along ``axis``?"""
    for a in range(3):
        probe[0, a] = centre[a]
    probe[0, axis] += t * res
    return _free_mask(addresses[A_FREE_MASK], (probe, tips, lower, upper))[0]


@_inner
def _anchor(pdf, bbox, feature, grid_lower, res, lower, upper, tips, pressed_offset, offset, pressed, addresses):
    """PointMassFilter._anchor: put the offset on the surfaces the contact ``feature`` presses against."""
    index = _map_index(addresses[A_MAP_INDEX], (pdf, bbox, 1e-9))
    centre = np.empty(3)
    for a in range(3):
        centre[a] = grid_lower[a] + (float(index[a]) + 0.5) * res
    probe = np.empty((1, 3))
    for bit, axis, side in _CONTACT_SIDES:
        if not feature & bit:
            continue
        if _free_at(centre, axis, side * 1.0, res, lower, upper, tips, probe, addresses):
            continue
        found = False
        free_t = 0.0
        for t in (0.0, -0.25, -0.5):
            if _free_at(centre, axis, side * t, res, lower, upper, tips, probe, addresses):
                free_t = t
                found = True
                break
        if not found:
            continue
        blocked_t = 1.0
        for _ in range(24):
            mid = 0.5 * (free_t + blocked_t)
            if _free_at(centre, axis, side * mid, res, lower, upper, tips, probe, addresses):
                free_t = mid
            else:
                blocked_t = mid
        value = side * free_t
        if value < -pressed_offset:
            value = -pressed_offset
        elif value > pressed_offset:
            value = pressed_offset
        offset[axis] = value
        pressed[axis, (side + 1) // 2] = True


@_inner
def _set_bbox(bbox, new):
    """``bbox[:] = new`` (6,) int64."""
    for a in range(6):
        bbox[a] = new[a]


@_inner
def _changed(ist, pressed):
    """PointMassFilter._changed: the cached belief and the pressed state are stale."""
    ist[I_CACHE_VALID] = 0
    for a in range(3):
        pressed[a, 0] = False
        pressed[a, 1] = False


@_inner
def _buffers(pdf0, pdf1, ist):
    """(pdf, buffer): which of the filter's two mass buffers holds the pdf (``ist[I_WHICH]``)."""
    if ist[I_WHICH] == 0:
        return pdf0, pdf1
    return pdf1, pdf0


@_inner
def _swapped(bbox, shape, ist, crop):
    """After a pass from the pdf into the buffer: they swap roles, and the active box grows by a cell."""
    ist[I_WHICH] = 1 - ist[I_WHICH]
    if crop:
        for a in range(3):  # expand_bbox(bbox, shape, 1)
            bbox[2 * a] = max(bbox[2 * a] - 1, 0)
            bbox[2 * a + 1] = min(bbox[2 * a + 1] + 1, shape[a])


@_inner
def _shift(pdf0, pdf1, free, blocked, bbox, shape, axis, sign, pressed, cache, ist, cf, ci, addresses):
    """PointMassFilter._shift: the masses one cell along ``axis`` (``sign`` ±1); returns the blocked mass."""
    pdf, buf = _buffers(pdf0, pdf1, ist)
    di = sign if axis == 0 else 0
    dj = sign if axis == 1 else 0
    dk = sign if axis == 2 else 0
    cached = ist[I_CACHE_VALID] != 0
    held = _shift_blocked(addresses[A_SHIFT_BLOCKED],
                          (pdf, buf, free, blocked[axis, 1 if sign > 0 else 0], di, dj, dk, bbox))
    _changed(ist, pressed)
    _swapped(bbox, shape, ist, ci[K_CROP] != 0)
    if held == 0.0 and cached:  # moved rigidly: the cached belief moves with it (displaced())
        for a in range(3):
            move = sign * cf[C_RES] if a == axis else 0.0
            cache[CACHE_MAP + a] = cache[CACHE_MAP + a] + move
            cache[CACHE_MEAN + a] = cache[CACHE_MEAN + a] + move
        for a in range(9):
            cache[CACHE_COV + a] = cache[CACHE_COV + a] + 0.0
        _characteristic(cache)
        ist[I_CACHE_VALID] = 1
    return held


@_inner
def _predict(pdf0, pdf1, free, blocked, n_blocked, bbox, shape, offset, pressed, cache, velocity, dt, fs, ist, cf, ci,
             addresses):
    """PointMassFilter._predict_unchecked (with _carry and _diffuse) for the measured ``velocity`` (3,) m/s."""
    res = cf[C_RES]
    dx, dy, dz = velocity[0] * dt, velocity[1] * dt, velocity[2] * dt
    ox = offset[0] + dx / res
    oy = offset[1] + dy / res
    oz = offset[2] + dz / res
    offset[0], offset[1], offset[2] = ox, oy, oz
    step = math.sqrt(dx * dx + dy * dy + dz * dz)
    fs[F_TRAVEL] += step
    fs[F_PENDING] += cf[C_NOISE_PER_METRE] * step / cf[C_RES2]
    if not (-0.5 <= ox < 0.5 and -0.5 <= oy < 0.5 and -0.5 <= oz < 0.5):
        for axis in range(3):  # _carry
            for sign in (1, -1):
                side = 1 if sign > 0 else 0
                while (offset[axis] >= 0.5) if sign > 0 else (offset[axis] < -0.5):
                    if pressed[axis, side] or _shift(pdf0, pdf1, free, blocked, bbox, shape, axis, sign, pressed,
                                                     cache, ist, cf, ci, addresses) > 0.5:
                        # Most of the mass is pressed against a surface: it stays at the surface.
                        pressed[axis, side] = True
                        offset[axis] = sign * cf[C_PRESSED_OFFSET]
                        break
                    offset[axis] -= sign
    pending = fs[F_PENDING]
    if pending > 0 and pending >= cf[C_NOISE_BATCH]:  # _diffuse
        _changed(ist, pressed)
        passes = int(math.ceil(pending / cf[C_MAX_PASS_VARIANCE]))
        a = pending / (2.0 * passes)
        for _ in range(passes):
            pdf, buf = _buffers(pdf0, pdf1, ist)
            _diffuse_blocked(addresses[A_DIFFUSE_BLOCKED], (pdf, buf, free, n_blocked, a, bbox))
            _swapped(bbox, shape, ist, ci[K_CROP] != 0)
        fs[F_PENDING] = 0.0


@_inner
def _normalise(pdf0, pdf1, bbox, offset, pressed, feature, grid_lower, solids_lower, solids_upper, tips, fs, ist,
               cf, ci, addresses):
    """PointMassFilter._normalise(fs[F_TOTAL]), then _anchor for a changed contact feature."""
    pdf, buf = _buffers(pdf0, pdf1, ist)
    crop = ci[K_CROP] != 0
    _changed(ist, pressed)
    old = bbox.copy()
    new, dropped = _scale_crop(addresses[A_SCALE_CROP], (pdf, 1.0 / fs[F_TOTAL], cf[C_ACTIVE_THRESHOLD], crop, old))
    if crop:
        _zero_outside(addresses[A_ZERO_OUTSIDE], (buf, old, new))
    _set_bbox(bbox, new)
    fs[F_LAST_DROPPED] = dropped
    fs[F_DROPPED] += dropped
    if ist[I_CHANGED] and feature:
        _anchor(pdf, bbox, feature, grid_lower, cf[C_RES], solids_lower, solids_upper, tips, cf[C_PRESSED_OFFSET],
                offset, pressed, addresses)


@_inner
def _belief(pdf0, pdf1, bbox, offset, cache, grid_lower, b, fs, ist, cf, addresses):
    """PointMassFilter._belief_floats (compress() when the masses changed) into ``fs[F_BX:F_VARIANCE+1]``,
    and the socket-frame belief ``b`` (4,) the policy sees; 0, or an ERROR detail."""
    res, res2 = cf[C_RES], cf[C_RES2]
    if not ist[I_CACHE_VALID]:
        pdf, _ = _buffers(pdf0, pdf1, ist)
        total, mean, cov, _, _, index = _compress_stats(addresses[A_COMPRESS_STATS],
                                                        (pdf, bbox, grid_lower, res, False, cf[C_MAP_RTOL]))
        if not (math.isfinite(total) and total > 0):
            return NO_MASS
        spread = res2 / 12.0 + 0.0
        for a in range(3):
            cache[CACHE_MAP + a] = grid_lower[a] + (float(index[a]) + 0.5) * res
            cache[CACHE_MEAN + a] = mean[a]
            for c in range(3):
                cache[CACHE_COV + 3 * a + c] = cov[a, c] + (spread if a == c else spread * 0.0)
        _characteristic(cache)
        if not _widened(cache, 0.0) > 0.0:
            return NOT_POSITIVE_DEFINITE
        ist[I_CACHE_VALID] = 1
    ox, oy, oz = offset[0] * res, offset[1] * res, offset[2] * res
    variance = fs[F_PENDING] * res2
    det = _widened(cache, variance)
    if not det > 0.0:
        return NOT_POSITIVE_DEFINITE
    h = 0.5 * (cf[C_LOG_2PIE_3] + math.log(det))
    x, y, z = cache[CACHE_MAP] + ox, cache[CACHE_MAP + 1] + oy, cache[CACHE_MAP + 2] + oz
    fs[F_BX], fs[F_BY], fs[F_BZ], fs[F_BH] = x, y, z, h
    fs[F_OX], fs[F_OY], fs[F_OZ], fs[F_VARIANCE] = ox, oy, oz, variance
    b[0], b[1], b[2], b[3] = x - cf[C_SOCKET_X], y - cf[C_SOCKET_Y], z - cf[C_SOCKET_Z], h
    return 0


@_inner
def _direction(b, current, direction, mean_in, prec_chol_in, log_const, mean_out, gain, weights, means, alpha,
               normals, perturbation, ist, cf, ci, addresses):
    """The policy's direction for ``b`` into ``direction`` (3,): DONE, DIRECTION (the GMM kernel's status
    in ``ist[I_DETAIL]``: Python continues) or ERROR."""
    kind = ci[K_POLICY]
    if kind == GMM:
        status = _gmr_direction(addresses[A_GMR_DIRECTION], (b, current, cf[C_MODE_THRESHOLD], mean_in,
                                                             prec_chol_in, log_const, mean_out, gain, weights, means,
                                                             alpha, direction))
        if status != PK.DIRECTION_DONE:
            ist[I_DETAIL] = status
            return DIRECTION
        return DONE
    if kind == GREEDY:
        direction[0], direction[1], direction[2] = _unit3(-b[0], -b[1], -b[2])
    elif kind == SPIRAL:
        ist[I_SPIRAL] = _spiral(b[0], b[1], b[2], ist[I_SPIRAL], cf, direction)
    else:  # NoisyGreedyDemonstrator._direction, then BasePolicy's normalisation
        row = ist[I_NORMAL]
        ist[I_NORMAL] = row + 1
        gx, gy, gz = _unit3(-b[0], -b[1], -b[2])
        for a in range(3):
            perturbation[a] = cf[C_NOISY_KEEP] * perturbation[a] + cf[C_NOISY_SCALE] * normals[row, a]
        vx, vy, vz = gx + perturbation[0], gy + perturbation[1], gz + perturbation[2]
        norm = math.sqrt(vx * vx + vy * vy + vz * vz)
        if norm > 1e-12:
            direction[0], direction[1], direction[2] = vx / norm, vy / norm, vz / norm
        else:
            direction[0], direction[1], direction[2] = gx, gy, gz
    if not _normalise3(direction, direction):
        ist[I_DETAIL] = BAD_DIRECTION
        return ERROR
    return DONE


@_inner
def _act_world(direction, current, b, state, out, command, noise, env_lower, env_upper, env_tips, work, holes,
               env_params, path, fs, ist, cf, ci, addresses):
    """The rest of a step once the direction is known: the controller's command, the world's step and
    search_rollout's bookkeeping. 1 when the episode ended, 0 to go on, -1 for an ERROR."""
    for a in range(3):
        if not math.isfinite(direction[a]):
            ist[I_DETAIL] = BAD_DIRECTION
            return -1
        current[a] = direction[a]
    ist[I_AGENT_STEPS] += 1
    touched = _command(direction[0], direction[1], direction[2], out, ist[I_FEATURE], b[0], b[1], b[2],
                       ist[I_TOUCHED] != 0, cf, ci, command)
    ist[I_TOUCHED] = 1 if touched else 0
    # SearchEnv.step
    feature, _, socket, connected = _advance(addresses[A_ADVANCE], (state, command, env_lower, env_upper, env_tips,
                                                                    work, holes, env_params, noise[ist[I_ROW]], out))
    if feature < 0:
        ist[I_DETAIL] = BAD_ACTION
        return -1
    ist[I_ROW] += 1
    ist[I_ENV_STEPS] += 1
    ist[I_FEATURE] = feature
    ist[I_SOCKET] = 1 if socket != 0 else 0
    # search_rollout's bookkeeping
    ist[I_STEPS] += 1
    x, y, z = state[0], state[1], state[2]
    dx, dy, dz = x - fs[F_LX], y - fs[F_LY], z - fs[F_LZ]
    fs[F_DISTANCE] += math.sqrt(dx * dx + dy * dy + dz * dz)
    fs[F_LX], fs[F_LY], fs[F_LZ] = x, y, z
    if ist[I_FIRST_CONTACT] == 0 and feature & _SURFACE:
        fs[F_FCX], fs[F_FCY], fs[F_FCZ] = x, y, z
        ist[I_FIRST_CONTACT] = 1
    if ist[I_STEPS] % ci[K_PATH_STRIDE] == 0:
        n = ist[I_PATH]
        path[n, 0], path[n, 1], path[n, 2] = x, y, z
        ist[I_PATH] = n + 1
    if socket != 0 or connected != 0 or ist[I_ENV_STEPS] >= ci[K_MAX_STEPS]:
        ist[I_ENDED] = 1
        return 1
    return 0


@_inner
def _record(state, out, ist, cf, recording):
    """Row ``ist[I_STEPS]`` of the recorded observations (search_rollout's ``params["record"]``)."""
    row = recording[ist[I_STEPS]]
    row[REC_TIME] = float(ist[I_ENV_STEPS]) * cf[C_ENV_DT]
    for a in range(3):
        row[REC_VELOCITY + a] = out[6 + a]
        row[REC_ANGULAR + a] = out[9 + a]
        row[REC_POSITION + a] = state[a]
    for a in range(6):
        row[REC_WRENCH + a] = out[a]
    row[REC_FEATURE] = float(ist[I_FEATURE])


@njit(cache=True)
def fused_steps(pdf0, pdf1, free, blocked, n_blocked, tables, have, bbox, offset, pressed,
                cache, grid_lower, solids_lower, solids_upper, tips,
                state, out, command, noise, env_lower, env_upper, env_tips, work, holes, env_params,
                mean_in, prec_chol_in, log_const, mean_out, gain, weights, means, alpha,
                b, current, direction, normals, perturbation,
                path, recording, fs, ist, cf, ci, addresses):
    """Run rollout steps from ``ist[I_PHASE]`` until the episode ends or Python is needed; a status code.

    Parameters
    ----------
    pdf0, pdf1 : (nx, ny, nz) float64
        The filter's two mass buffers; ``ist[I_WHICH]`` says which holds the pdf (0: ``pdf0``).
    free : (nx, ny, nz) bool; blocked : (3, 2, nx, ny, nz) uint8; n_blocked : (nx, ny, nz) uint8
        The filter's GridLikelihood tables.
    tables : (32, nx, ny, nz) float64; have : (32,) bool
        Cell likelihood of each feature code, where ``have``.
    bbox : (6,) int64
        The filter's active index box (updated in place).
    offset : (3,) float64, cells; pressed : (3, 2) bool
        The filter's sub-cell offset and pressed state (its own arrays, updated in place).
    cache : (N_CACHE,) float64
        The filter's cached belief at zero offset (``CACHE_*``; valid when ``ist[I_CACHE_VALID]``).
    grid_lower : (3,) m
        The grid's lower corner.
    solids_lower, solids_upper : (B, 3) m; tips : (3, 3) m
        The filter's world (for the contact anchoring) and the plug's tips.
    state : (12,); out : (12,); command : (3,); noise : (R, 18)
        The world's state, last output, command buffer and pre-drawn noise (row ``ist[I_ROW]``).
    env_lower, env_upper, env_tips, work, holes, env_params
        The world's arrays for :func:`pbdpomdp.envs._contact.advance`.
    mean_in, prec_chol_in, log_const, mean_out, gain : GMM conditioning (K, ...) arrays
        A GMMPolicy's kernel parameters (empty for the other policies).
    weights, means, alpha : (K,), (K, 3), (K,) float64
        The GMMPolicy's kernel buffers.
    b : (4,) float64
        The socket-frame belief the policy sees (written).
    current, direction : (3,) float64
        The direction followed (the previous one) and the new one.
    normals : (N, 3) float64; perturbation : (3,) float64
        The noisy Greedy's pre-drawn standard normals (row ``ist[I_NORMAL]``) and its perturbation.
    path : (P, 3) m
        The rollout's path (``ist[I_PATH]`` rows; its first surface contact in ``fs[F_FCX:F_FCZ + 1]``).
    recording : (S, N_REC) float64
        Recorded observations (``ci[K_RECORD]``; columns ``REC_*``), one row per observation.
    fs, ist : (N_FS,) float64, (N_IST,) int64
        Scalar state (see the ``F_*`` and ``I_*`` indices).
    cf, ci : (N_CF,) float64, (N_CI,) int64
        Constants (see the ``C_*`` and ``K_*`` indices).
    addresses : (N_KERNELS,) int64
        Where each kernel of :data:`KERNELS` is compiled (:func:`native_address`).

    Returns
    -------
    int
        A status code (module docstring).
    """
    shape = np.array([pdf0.shape[0], pdf0.shape[1], pdf0.shape[2]], dtype=np.int64)
    phase = ist[I_PHASE]
    while True:
        feature = ist[I_FEATURE]
        if phase == PHASE_STEP:
            # SearchAgent.act: the observation's checks, the time step, the filter's predict and update.
            for a in range(9):
                if not math.isfinite(out[a]):
                    ist[I_DETAIL] = BAD_OBSERVATION
                    return ERROR
            if ist[I_ROW] >= noise.shape[0]:
                return NEED_NOISE
            if not have[feature]:
                return NEED_TABLE
            if ci[K_RECORD]:
                _record(state, out, ist, cf, recording)
            time = float(ist[I_ENV_STEPS]) * cf[C_ENV_DT]
            if ist[I_HAS_TIME]:
                dt = time - fs[F_LAST_TIME]
                if not (dt > 0 and math.isfinite(dt)):
                    ist[I_DETAIL] = BAD_TIME
                    return ERROR
                _predict(pdf0, pdf1, free, blocked, n_blocked, bbox, shape, offset, pressed, cache, out[6:9], dt, fs,
                         ist, cf, ci, addresses)
            ist[I_HAS_TIME] = 1
            fs[F_LAST_TIME] = time
            # PointMassFilter._update_unchecked
            if feature == ist[I_LAST_FEATURE] and fs[F_TRAVEL] < cf[C_MEASUREMENT_LENGTH]:
                ist[I_EVIDENCE] = EVIDENCE_SKIPPED  # the same reading from (almost) the same place
                phase = PHASE_BELIEF
            else:
                ist[I_CHANGED] = 1 if feature != ist[I_LAST_FEATURE] else 0
                ist[I_LAST_FEATURE] = feature
                fs[F_TRAVEL] = 0.0
                pdf, _ = _buffers(pdf0, pdf1, ist)
                total, explained = _multiply_total(addresses[A_MULTIPLY_TOTAL],
                                                   (pdf, tables[feature], cf[C_EXPLAIN_LEVEL], bbox))
                fs[F_TOTAL], fs[F_EXPLAINED] = total, explained
                if explained < cf[C_RECOVER_THRESHOLD]:
                    ist[I_EVIDENCE] = EVIDENCE_RECOVERED
                    ist[I_PHASE] = PHASE_NORMALISE
                    return RECOVER
                ist[I_EVIDENCE] = EVIDENCE_APPLIED
                phase = PHASE_NORMALISE
        if phase == PHASE_NORMALISE:
            _normalise(pdf0, pdf1, bbox, offset, pressed, feature, grid_lower, solids_lower, solids_upper, tips, fs,
                       ist, cf, ci, addresses)
            phase = PHASE_BELIEF
        if phase == PHASE_BELIEF:
            detail = _belief(pdf0, pdf1, bbox, offset, cache, grid_lower, b, fs, ist, cf, addresses)
            if detail:
                ist[I_DETAIL] = detail
                return ERROR
            status = _direction(b, current, direction, mean_in, prec_chol_in, log_const, mean_out, gain, weights,
                                means, alpha, normals, perturbation, ist, cf, ci, addresses)
            if status != DONE:
                ist[I_PHASE] = PHASE_COMMAND
                return status
        # PHASE_COMMAND: the direction is known.
        outcome = _act_world(direction, current, b, state, out, command, noise, env_lower, env_upper, env_tips, work,
                             holes, env_params, path, fs, ist, cf, ci, addresses)
        phase = ist[I_PHASE] = PHASE_STEP
        if outcome < 0:
            return ERROR
        if outcome > 0:
            if ci[K_RECORD]:
                _record(state, out, ist, cf, recording)
            return DONE
