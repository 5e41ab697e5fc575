"""numba kernels of the kinematic search world, each with a plain NumPy twin that a test compares with it.

Conventions (house rule 4): pure functions over C-contiguous float64 arrays and scalars, no objects,
no RNG (the caller passes pre-drawn standard normal variates). What stops the plug are axis-aligned
boxes given as ``lower`` and ``upper`` (B, 3) arrays (``World.solids``: the wall, then the socket's
solids rasterised); what it feels are the exact solids as ``pieces`` (P, 8) rows (``World._pieces``),
the wall first and the socket's from ``first_socket`` on in both; the plug is its ``tips`` (3, 3) offsets from its centre
(:data:`pbdpomdp.world.PLUG_TIPS`).

Contact resolution (the authors' simulator, §4.6): a commanded displacement is applied axis by axis
(x, then y, then z). Along each axis the step is cut where the first tip would cross a face of a box
it lies over (strictly inside the box's extent on the other two axes), ``margin`` short of the face,
so a plug pushed into a surface stops on it and a plug pushed diagonally slides along it. The centre
is also kept ``margin`` inside a workspace box (so that a workspace bound on the plane of a face never
leaves a tip exactly on that plane, where the open-box rule would let it slide under a raised box). The result never has a tip strictly inside a solid, which is
:meth:`pbdpomdp.world.World.is_free`.

Contact codes: the world's own kernel, as :meth:`pbdpomdp.world.World.contact_feature` (all solids)
and :meth:`World.socket_contact` (the socket's boxes); :func:`wrench_feature` is
:func:`pbdpomdp.world.feature_from_wrench` for a single wrench, in the same floating-point operations.

Wrench synthesis (:func:`advance`): the environment's force on the plug, wall frame,

* normal force F_x: a hybrid controller holds ``hold`` newtons (3 N) along −x while the plug touches a
  front face and the command does not pull away (v_x ≤ 0); the held force rises as a first-order lag
  (time constant ``tau``) from the impact, and vanishes when the contact is lost;
* lateral forces F_y, F_z at edges: while the plug touches a side face and the command pushes into it
  with speed s, the reaction is F = F_max tanh(k s / F_max) away from the obstacle (proportional to the
  pushing speed, saturating at F_max), with the same lag (rise and decay), released at once when the
  command moves away from the face;
* friction −μ F_x v_t / (‖v_t‖ + v_ε) against the sliding velocity v_t (y, z) on a front face;
* torques τ = r × F with r = (−lever, 0, z_c) from the sensor to the tips' centroid;
* the reading adds white noise and a tared bias that drifts as an Ornstein–Uhlenbeck process
  (b ← e^{−Δt/T} b + σ_b √(1 − e^{−2Δt/T}) ξ).

The measured velocity is the true displacement over Δt plus white tracking noise; the angular velocity
is white noise (the plug does not rotate in this world).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from pbdpomdp import _world_kernels as _wk

__all__ = [
    "resolve_move", "resolve_move_numpy",
    "contact_codes",
    "wrench_feature", "wrench_feature_numpy",
    "connected", "connected_numpy",
    "advance", "advance_numpy",
    "PARAMETERS", "N_NOISE", "N_STATE", "N_OUT",
]

#: Names of the entries of the ``params`` array of :func:`advance`, in order.
PARAMETERS = (
    "dt", "hold", "tau", "lateral_gain", "lateral_max", "friction", "slip_speed", "lever", "centroid_z",
    "band", "margin", "force_noise", "torque_noise", "bias_time", "force_bias", "torque_bias",
    "velocity_noise", "angular_noise", "max_speed", "face_x", "hole_radius", "depth_tolerance",
    "first_socket", "reach",
)
_P = {name: i for i, name in enumerate(PARAMETERS)}
#: Standard normal variates consumed per step: wrench noise (6), bias innovation (6), velocity (3), angular (3).
N_NOISE = 18
#: State entries: position (3), lagged contact forces [F_n, F_y, F_z] (3), sensor bias (6).
N_STATE = 12
#: Output entries: wrench (6), measured velocity (3), angular velocity (3).
N_OUT = 12

SURFACE, POS_Y, NEG_Y, POS_Z, NEG_Z = 1, 2, 4, 8, 16
_CONTACT_FORCE, _SLOPE, _CENTRE, _CLIP = 1.0, 8.0, 1.0, 6.0  # as pbdpomdp.world (h(φ))


# ---------------------------------------------------------------------------------------------
@njit(cache=True)
def resolve_move(position, displacement, lower, upper, tips, work_lower, work_upper, margin, out, blocked):
    """Move a plug centred at ``position`` (3,) by ``displacement`` (3,), stopping at surfaces.

    Writes the new centre to ``out`` (3,) and, per axis, ``blocked[a]`` = sign of the displacement where
    a solid cut it, else 0 (float64 (3,)). Returns nothing.
    """
    for a in range(3):
        out[a] = position[a]
    for a in range(3):
        d = displacement[a]
        blocked[a] = 0.0
        if d == 0.0:
            continue
        target = min(max(out[a] + d, work_lower[a] + margin), work_upper[a] - margin)
        allowed = target - out[a]
        b1 = (a + 1) % 3
        b2 = (a + 2) % 3
        cut = False
        for i in range(tips.shape[0]):
            t = out[a] + tips[i, a]
            u1 = out[b1] + tips[i, b1]
            u2 = out[b2] + tips[i, b2]
            for k in range(lower.shape[0]):
                if not (lower[k, b1] < u1 < upper[k, b1] and lower[k, b2] < u2 < upper[k, b2]):
                    continue
                if d > 0.0:
                    face = lower[k, a]
                    if t <= face and t + allowed > face:
                        allowed = max(face - margin - t, 0.0)
                        cut = True
                else:
                    face = upper[k, a]
                    if t >= face and t + allowed < face:
                        allowed = min(face + margin - t, 0.0)
                        cut = True
        out[a] += allowed
        if cut:
            blocked[a] = 1.0 if d > 0.0 else -1.0


def resolve_move_numpy(position, displacement, lower, upper, tips, work_lower, work_upper, margin, out, blocked):
    """NumPy twin of :func:`resolve_move` (vectorised over tips and boxes)."""
    out[:] = position
    for a in range(3):
        d = displacement[a]
        blocked[a] = 0.0
        if d == 0.0:
            continue
        others = [(a + 1) % 3, (a + 2) % 3]
        allowed = min(max(out[a] + d, work_lower[a] + margin), work_upper[a] - margin) - out[a]
        t = out[a] + tips[:, a][:, None]  # (tips, 1)
        u = out[others] + tips[:, others]  # (tips, 2)
        over = np.all((lower[None, :, others] < u[:, None, :]) & (u[:, None, :] < upper[None, :, others]), axis=2)
        if d > 0.0:
            face = lower[None, :, a]
            crossing = over & (t <= face) & (t + allowed > face)
            if crossing.any():
                allowed = max(float(np.min((face - margin - t)[crossing])), 0.0)
                blocked[a] = 1.0
        else:
            face = upper[None, :, a]
            crossing = over & (t >= face) & (t + allowed < face)
            if crossing.any():
                allowed = min(float(np.max((face + margin - t)[crossing])), 0.0)
                blocked[a] = -1.0
        out[a] += allowed


# ---------------------------------------------------------------------------------------------
@njit(cache=True)
def contact_codes(position, pieces, tips, band, reach, first_socket):
    """(code over all solids, code over pieces[first_socket:]) a plug centred at ``position`` (3,) feels.

    The world's own kernel (:func:`pbdpomdp._world_kernels.contact_codes`, the rules of
    :meth:`World.contact_feature`) on the exact solids ``pieces`` (P, 8), wall first.
    """
    point = position.reshape(1, 3)
    every = _wk.contact_codes(point, tips, pieces, band, reach)[0]
    socket = _wk.contact_codes(point, tips, pieces[first_socket:], band, reach)[0]
    return every, socket


# ---------------------------------------------------------------------------------------------
@njit(cache=True)
def _sigmoid_bit(f):
    f = min(max(f, -_CLIP), _CLIP)
    return 1.0 / (1.0 + math.exp(-_SLOPE * (f - _CENTRE))) > 0.5


@njit(cache=True)
def wrench_feature(wrench):
    """h(φ) of one wrench (6,): the code 0..31 of :func:`pbdpomdp.world.feature_from_wrench`."""
    fx, fy, fz = wrench[0], wrench[1], wrench[2]
    if math.sqrt(fx * fx + fy * fy + fz * fz) < _CONTACT_FORCE:
        return 0
    code = 0
    if _sigmoid_bit(fx):
        code |= SURFACE
    if _sigmoid_bit(-fy):
        code |= POS_Y
    if _sigmoid_bit(fy):
        code |= NEG_Y
    if _sigmoid_bit(-fz):
        code |= POS_Z
    if _sigmoid_bit(fz):
        code |= NEG_Z
    return code


def wrench_feature_numpy(wrench):
    """NumPy twin of :func:`wrench_feature` (vectorised over the five bits)."""
    force = np.asarray(wrench, dtype=float)[:3]
    if np.sqrt(np.sum(force**2)) < _CONTACT_FORCE:
        return 0
    f = np.clip(force, -_CLIP, _CLIP)
    directed = np.array([f[0], -f[1], f[1], -f[2], f[2]])
    bits = 1.0 / (1.0 + np.exp(-_SLOPE * (directed - _CENTRE))) > 0.5
    return int(np.sum(bits * (1 << np.arange(5))))


# ---------------------------------------------------------------------------------------------
@njit(cache=True)
def connected(position, holes, tips, face_x, hole_radius, tolerance):
    """Whether every tip is within ``hole_radius`` of its hole in (y, z) with the centre at the face."""
    if abs(position[0] - face_x) > tolerance:
        return False
    for i in range(tips.shape[0]):
        dy = position[1] + tips[i, 1] - holes[i, 1]
        dz = position[2] + tips[i, 2] - holes[i, 2]
        if math.sqrt(dy * dy + dz * dz) > hole_radius:
            return False
    return True


def connected_numpy(position, holes, tips, face_x, hole_radius, tolerance):
    """NumPy twin of :func:`connected`."""
    lateral = np.linalg.norm(np.asarray(position)[1:] + tips[:, 1:] - holes[:, 1:], axis=1)
    return bool(abs(position[0] - face_x) <= tolerance and np.all(lateral <= hole_radius))


# ---------------------------------------------------------------------------------------------
@njit(cache=True)
def _lagged(current, target, touching, alpha):
    if not touching:
        return 0.0
    return current + alpha * (target - current)


@njit(cache=True)
def _touching(command, touch_pos, touch_neg):
    """A side contact persists unless the command moves away from the only side touched."""
    if touch_pos and not touch_neg:
        return command >= 0.0
    if touch_neg and not touch_pos:
        return command <= 0.0
    return touch_pos and touch_neg


@njit(cache=True)
def _lateral_target(command, touch_pos, touch_neg, gain, f_max):
    """Reaction along one lateral axis: an obstacle on the + side pushed into gives a − force."""
    if touch_pos and command > 0.0:
        return -f_max * math.tanh(gain * command / f_max)
    if touch_neg and command < 0.0:
        return f_max * math.tanh(-gain * command / f_max)
    return 0.0


@njit(cache=True)
def advance(state, command, lower, upper, pieces, tips, work, holes, params, noise, out):
    """One step of the search world.

    Parameters
    ----------
    state : (12,) array, updated in place
        [position (3) m, lagged forces F_n, F_y, F_z (3) N, sensor bias (6) N / N m].
    command : (3,) array
        Commanded linear velocity, m/s (its norm is clipped to ``max_speed``).
    lower, upper : (B, 3) arrays
        Solid boxes, wall first: the solids rasterised (what stops the plug).
    pieces : (P, 8) array
        The exact solids, wall first (what the plug feels; ``World.pieces("solids")``).
    tips : (3, 3) array
        Tip offsets from the plug centre, m.
    work : (2, 3) array
        Workspace box [lower, upper] the centre stays in, m.
    holes : (3, 3) array
        Hole centres, m.
    params : (len(PARAMETERS),) array
        See :data:`PARAMETERS`.
    noise : (18,) array
        Standard normal variates for this step.
    out : (12,) array, written
        [wrench (6) N / N m, measured velocity (3) m/s, angular velocity (3) rad/s].

    Returns
    -------
    (feature, geometric code, socket code, connected) : tuple of int
        feature = h(wrench); -1 for the feature when ``command`` is not finite (nothing is changed).
    """
    for a in range(3):
        if not math.isfinite(command[a]):
            return -1, 0, 0, 0
    dt = params[0]
    speed = math.sqrt(command[0] ** 2 + command[1] ** 2 + command[2] ** 2)
    scale = 1.0
    if speed > params[18]:
        scale = params[18] / speed
    v = np.empty(3)
    for a in range(3):
        v[a] = command[a] * scale
    old = state[0:3].copy()
    displacement = v * dt
    new = np.empty(3)
    blocked = np.empty(3)
    resolve_move(old, displacement, lower, upper, tips, work[0], work[1], params[10], new, blocked)
    first_socket = int(params[22])
    code, socket = contact_codes(new, pieces, tips, params[9], params[23], first_socket)
    alpha = 1.0 - math.exp(-dt / params[2])
    gain, f_max = params[3], params[4]
    pressing = (code & SURFACE) != 0 and v[0] <= 0.0  # moving away (v_x > 0) releases the contact
    state[3] = _lagged(state[3], params[1], pressing, alpha)
    pos, neg = (code & POS_Y) != 0, (code & NEG_Y) != 0
    state[4] = _lagged(state[4], _lateral_target(v[1], pos, neg, gain, f_max), _touching(v[1], pos, neg), alpha)
    pos, neg = (code & POS_Z) != 0, (code & NEG_Z) != 0
    state[5] = _lagged(state[5], _lateral_target(v[2], pos, neg, gain, f_max), _touching(v[2], pos, neg), alpha)
    # Friction against sliding on a front face.
    vy = (new[1] - old[1]) / dt
    vz = (new[2] - old[2]) / dt
    slip = math.sqrt(vy * vy + vz * vz)
    friction = params[5] * state[3] / (slip + params[6])
    fx = state[3]
    fy = state[4] - friction * vy
    fz = state[5] - friction * vz
    lever, zc = params[7], params[8]
    clean = (fx, fy, fz, -zc * fy, zc * fx + lever * fz, -lever * fy)
    decay = math.exp(-dt / params[13])
    innovation = math.sqrt(max(1.0 - decay * decay, 0.0))
    for j in range(6):
        stationary = params[14] if j < 3 else params[15]
        white = params[11] if j < 3 else params[12]
        state[6 + j] = decay * state[6 + j] + stationary * innovation * noise[6 + j]
        out[j] = clean[j] + state[6 + j] + white * noise[j]
    for a in range(3):
        out[6 + a] = (new[a] - old[a]) / dt + params[16] * noise[12 + a]
        out[9 + a] = params[17] * noise[15 + a]
        state[a] = new[a]
    feature = wrench_feature(out[0:6])
    is_connected = connected(new, holes, tips, params[19], params[20], params[21])
    return feature, code, socket, int(is_connected)


def advance_numpy(state, command, lower, upper, pieces, tips, work, holes, params, noise, out):
    """NumPy twin of :func:`advance`, built on the NumPy twins of the pieces (the contact codes are the
    world's kernel, which the world's own tests compare with its NumPy twin)."""
    command = np.asarray(command, dtype=float)
    if not np.all(np.isfinite(command)):
        return -1, 0, 0, 0
    p = dict(zip(PARAMETERS, params))
    dt = p["dt"]
    speed = float(np.linalg.norm(command))
    v = command * (p["max_speed"] / speed if speed > p["max_speed"] else 1.0)
    old = state[0:3].copy()
    new, blocked = np.empty(3), np.empty(3)
    resolve_move_numpy(old, v * dt, lower, upper, tips, work[0], work[1], p["margin"], new, blocked)
    code, socket = contact_codes(np.ascontiguousarray(new), pieces, tips, p["band"], p["reach"], int(p["first_socket"]))
    alpha = 1.0 - np.exp(-dt / p["tau"])
    bit = {name: bool(code & value) for name, value in
           (("s", SURFACE), ("py", POS_Y), ("ny", NEG_Y), ("pz", POS_Z), ("nz", NEG_Z))}

    def lateral(c, pos, neg):
        if pos and c > 0:
            return -p["lateral_max"] * np.tanh(p["lateral_gain"] * c / p["lateral_max"])
        if neg and c < 0:
            return p["lateral_max"] * np.tanh(-p["lateral_gain"] * c / p["lateral_max"])
        return 0.0

    def touching(c, pos, neg):
        return (pos and neg) or (pos and c >= 0) or (neg and c <= 0)

    targets = np.array([p["hold"], lateral(v[1], bit["py"], bit["ny"]), lateral(v[2], bit["pz"], bit["nz"])])
    touching = np.array([bit["s"] and v[0] <= 0, touching(v[1], bit["py"], bit["ny"]),
                         touching(v[2], bit["pz"], bit["nz"])])
    state[3:6] = np.where(touching, state[3:6] + alpha * (targets - state[3:6]), 0.0)
    slide = (new[1:] - old[1:]) / dt
    friction = p["friction"] * state[3] / (np.linalg.norm(slide) + p["slip_speed"])
    force = np.array([state[3], state[4] - friction * slide[0], state[5] - friction * slide[1]])
    r = np.array([-p["lever"], 0.0, p["centroid_z"]])
    clean = np.concatenate([force, np.cross(r, force)])
    decay = np.exp(-dt / p["bias_time"])
    stationary = np.repeat([p["force_bias"], p["torque_bias"]], 3)
    white = np.repeat([p["force_noise"], p["torque_noise"]], 3)
    state[6:12] = decay * state[6:12] + stationary * np.sqrt(max(1 - decay**2, 0.0)) * noise[6:12]
    out[0:6] = clean + state[6:12] + white * noise[0:6]
    out[6:9] = (new - old) / dt + p["velocity_noise"] * noise[12:15]
    out[9:12] = p["angular_noise"] * noise[15:18]
    state[0:3] = new
    feature = wrench_feature_numpy(out[0:6])
    is_connected = connected_numpy(new, holes, tips, p["face_x"], p["hole_radius"], p["depth_tolerance"])
    return feature, code, socket, int(is_connected)
