"""Step kernel of the search controller's law (§4.5, Eq. 4.5.4-4.5.5 and the hybrid force law), every
option of :class:`~pbdpomdp.policy.control.ControllerConfig` included, with its NumPy twin.

:meth:`SearchController.command <pbdpomdp.policy.control.SearchController.command>` calls
:func:`command`, and so does the agent's step kernel (:mod:`pbdpomdp.policy._agent_step`): one
implementation (docs/architecture.md, "The kernel rule").

``params`` (N_PARAMS,) float64, from ``ControllerConfig`` (SI units): FORCE_SCALE (N), FORCE_TARGET
(N), FORCE_GAIN ((m/s)/N), FORCE_LIMIT (N), SPEED_GAIN (1/s), MIN_SPEED, MAX_SPEED (m/s), MODULATE
(0/1), MODULATION (MOD_DIRECTION, MOD_TANGENTIAL, MOD_EDGES), COMPLY (0: over_limit "stop", 1:
"comply"), TANGENT_FLOOR, HOLD_CONTACT (0/1), LIFT_PRIORITY (0/1). ``state`` (1,) int64: TOUCHED, a
surface was touched since the reset (``hold_contact``).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

(FORCE_SCALE, FORCE_TARGET, FORCE_GAIN, FORCE_LIMIT, SPEED_GAIN, MIN_SPEED, MAX_SPEED, MODULATE, MODULATION,
 COMPLY, TANGENT_FLOOR, HOLD_CONTACT, LIFT_PRIORITY, N_PARAMS) = range(14)
MOD_DIRECTION, MOD_TANGENTIAL, MOD_EDGES = 0, 1, 2
TOUCHED = 0
SURFACE = 1
EDGES = 2 | 4 | 8 | 16


@njit(cache=True)
def modulated(dx, dy, dz, fy, fz, force_scale):
    """Eq. 4.5.4: R_y(−c(F_z) π/2) R_z(c(F_y) π/2) (dx, dy, dz), c(F) = clip(F / force_scale, −1, 1)."""
    c_y = min(max(fy / force_scale, -1.0), 1.0)
    c_z = min(max(fz / force_scale, -1.0), 1.0)
    angle_z, angle_y = c_y * math.pi / 2, -c_z * math.pi / 2
    cz, sz = math.cos(angle_z), math.sin(angle_z)
    ux, uy = cz * dx - sz * dy, sz * dx + cz * dy  # R_z first
    cy, sy = math.cos(angle_y), math.sin(angle_y)
    return cy * ux + sy * dz, uy, cy * dz - sy * ux


@njit(cache=True)
def speed(params, x, y, z):
    """ν of Eq. 4.5.5 for the believed socket-frame position (x, y, z) m: clip(K_p ‖x̂‖, β₁, β₂), m/s."""
    return min(max(params[SPEED_GAIN] * math.sqrt(x * x + y * y + z * z), params[MIN_SPEED]), params[MAX_SPEED])


@njit(cache=True)
def command(direction, wrench, feature, position, params, state, out):
    """The velocity command (3,) m/s (wall frame) into ``out`` for the policy's unit ``direction`` (3,),
    the sensed ``wrench`` (6,) [N, N m], the contact ``feature`` code and the believed socket-frame
    ``position`` (3,) m; ``state`` is updated in place."""
    dx, dy, dz = direction[0], direction[1], direction[2]
    fx, fy, fz = wrench[0], wrench[1], wrench[2]
    surface = (feature & SURFACE) != 0
    if params[HOLD_CONTACT] != 0.0:
        if surface:
            state[TOUCHED] = 1
        surface = surface or state[TOUCHED] != 0
    if params[MODULATE] != 0.0:
        scale_f, mode = params[FORCE_SCALE], params[MODULATION]
        if surface and mode == MOD_EDGES:
            if feature & EDGES:
                dx, dy, dz = modulated(0.0, dy, dz, fy, fz, scale_f)
            else:
                dx = 0.0
        elif surface and mode == MOD_TANGENTIAL:
            dx, dy, dz = modulated(0.0, dy, dz, fy, fz, scale_f)
        else:
            dx, dy, dz = modulated(dx, dy, dz, fy, fz, scale_f)
    nu = speed(params, position[0], position[1], position[2])
    max_speed = params[MAX_SPEED]
    regulation = min(max(-params[FORCE_GAIN] * (params[FORCE_TARGET] - fx), -max_speed), max_speed)
    if math.sqrt(fx * fx + fy * fy + fz * fz) > params[FORCE_LIMIT]:
        if params[COMPLY] == 0.0:
            out[0], out[1], out[2] = max(regulation, 0.0), 0.0, 0.0
            return
        # comply: keep the tangential part that does not push against the lateral force, back off along it
        lateral = math.sqrt(fy * fy + fz * fz)
        if lateral > 1e-9:
            uy, uz = fy / lateral, fz / lateral
            push = dy * uy + dz * uz
            if push < 0.0:
                dy, dz = dy - push * uy, dz - push * uz
            dy, dz = dy + uy, dz + uz
        out[0], out[1], out[2] = max(regulation, 0.0) + nu * max(dx, 0.0), nu * dy, nu * dz
        return
    if surface:
        if params[HOLD_CONTACT] != 0.0:
            regulation = min(regulation, 0.0)  # only press: see ControllerConfig.hold_contact
        scale = nu
        if params[TANGENT_FLOOR] > 0.0:
            scale = nu / max(math.sqrt(dy * dy + dz * dz), params[TANGENT_FLOOR])
        if params[LIFT_PRIORITY] != 0.0 and dx > 0.0:
            out[0], out[1], out[2] = max(regulation, 0.0) + nu * dx, scale * dy, scale * dz
        else:
            out[0], out[1], out[2] = regulation + nu * max(dx, 0.0), scale * dy, scale * dz
        return
    out[0], out[1], out[2] = nu * dx, nu * dy, nu * dz


def command_numpy(direction, wrench, feature, position, params, state, out):
    """NumPy twin of :func:`command` (rotation matrices for Eq. 4.5.4)."""
    d = np.array(direction, dtype=float)
    force = np.asarray(wrench[:3], dtype=float)
    surface = bool(feature & SURFACE)
    if params[HOLD_CONTACT]:
        state[TOUCHED] = int(state[TOUCHED] or surface)
        surface = surface or bool(state[TOUCHED])

    def rotate(v):
        c = np.clip(force[1:] / params[FORCE_SCALE], -1.0, 1.0) * np.pi / 2
        az, ay = c[0], -c[1]
        rz = np.array([[np.cos(az), -np.sin(az), 0], [np.sin(az), np.cos(az), 0], [0, 0, 1]])
        ry = np.array([[np.cos(ay), 0, np.sin(ay)], [0, 1, 0], [-np.sin(ay), 0, np.cos(ay)]])
        return ry @ (rz @ v)

    if params[MODULATE]:
        tangential = np.array([0.0, d[1], d[2]])
        if surface and params[MODULATION] == MOD_EDGES:
            d = rotate(tangential) if feature & EDGES else tangential
        elif surface and params[MODULATION] == MOD_TANGENTIAL:
            d = rotate(tangential)
        else:
            d = rotate(d)
    nu = float(np.clip(params[SPEED_GAIN] * np.linalg.norm(position), params[MIN_SPEED], params[MAX_SPEED]))
    regulation = float(np.clip(-params[FORCE_GAIN] * (params[FORCE_TARGET] - force[0]), -params[MAX_SPEED],
                               params[MAX_SPEED]))
    if np.linalg.norm(force) > params[FORCE_LIMIT]:
        if not params[COMPLY]:
            out[:] = (max(regulation, 0.0), 0.0, 0.0)
            return
        lateral = force[1:]
        if np.linalg.norm(lateral) > 1e-9:
            u = lateral / np.linalg.norm(lateral)
            t = d[1:] - min(float(d[1:] @ u), 0.0) * u + u
        else:
            t = d[1:]
        out[:] = (max(regulation, 0.0) + nu * max(d[0], 0.0), *(nu * t))
        return
    if surface:
        if params[HOLD_CONTACT]:
            regulation = min(regulation, 0.0)
        scale = nu / max(np.linalg.norm(d[1:]), params[TANGENT_FLOOR]) if params[TANGENT_FLOOR] > 0 else nu
        lift = params[LIFT_PRIORITY] and d[0] > 0
        x = max(regulation, 0.0) + nu * d[0] if lift else regulation + nu * max(d[0], 0.0)
        out[:] = (x, scale * d[1], scale * d[2])
        return
    out[:] = nu * d
