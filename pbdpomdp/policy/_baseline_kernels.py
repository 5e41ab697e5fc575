"""Step kernels of the baseline policies (Greedy, Spiral, noisy Greedy) over plain-array state.

Each takes the socket-frame belief ``b`` (4,) [x, y, z (m), H (nats)] and writes the unit direction
into ``out`` (3,), including the final normalisation of :class:`~pbdpomdp.policy.base.BasePolicy`; it
returns False when that direction is not finite or zero. The policies' ``direction`` methods call
them, and so does the agent's step kernel (:mod:`pbdpomdp.policy._agent_step`): one implementation
(docs/architecture.md, "The kernel rule"). ``*_numpy`` are their NumPy twins, for the tests.

State and parameters:

* Spiral — ``params`` (3,) [pitch (m), wall_tolerance (m), press]; ``state`` (1,) int64: the phase
  (APPROACH, CENTRE, SPIRALLING), advanced in place.
* noisy Greedy — ``params`` (2,) [keep = 1 − dt/τ, scale = σ √(2 dt/τ)]; ``perturbation`` (3,),
  advanced in place by one Ornstein-Uhlenbeck step with the standard normal triple ``normal`` (3,).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

#: Policy kinds of :class:`~pbdpomdp.policy.base.PolicyKernel` (the agent's step kernel dispatches on them).
KIND_GREEDY, KIND_SPIRAL, KIND_NOISY_GREEDY, KIND_GMM = 1, 2, 3, 4
APPROACH, CENTRE, SPIRALLING = 0, 1, 2
PITCH, WALL_TOLERANCE, PRESS = 0, 1, 2
KEEP, SCALE = 0, 1


@njit(cache=True)
def unit3(x, y, z):
    """(x, y, z) / its norm, or −x when the norm is ~0."""
    norm = math.sqrt(x * x + y * y + z * z)
    if norm > 1e-12:
        return x / norm, y / norm, z / norm
    return -1.0, 0.0, 0.0


@njit(cache=True)
def finish(x, y, z, out):
    """The policies' final normalisation into ``out``; False for a zero or non-finite vector."""
    norm = math.sqrt(x * x + y * y + z * z)
    if not (norm > 0.0 and math.isfinite(norm)):
        return False
    out[0], out[1], out[2] = x / norm, y / norm, z / norm
    return True


@njit(cache=True)
def greedy_direction(b, out):
    """Greedy (§4.6): from the most likely position straight for the socket, −x̂ / ‖x̂‖."""
    x, y, z = unit3(-b[0], -b[1], -b[2])
    return finish(x, y, z, out)


@njit(cache=True)
def spiral_direction(b, params, state, out):
    """Spiral search (Chhatpar & Branicky 2001): approach until the belief is on the wall, slide to the
    believed socket, then follow the Archimedean spiral r = p θ / 2π around it (its tangent
    (p / 2π) e_r + r e_θ, counter-clockwise seen from the teacher) with a −x press."""
    x, y, z = b[0], b[1], b[2]
    pitch, press = params[PITCH], params[PRESS]
    radius = math.sqrt(y * y + z * z)
    if state[0] == APPROACH:
        if not x <= params[WALL_TOLERANCE]:
            dx, dy, dz = unit3(-x, -y, -z)
            return finish(dx, dy, dz, out)
        state[0] = CENTRE
    if state[0] == CENTRE:
        if radius > 0.5 * pitch:
            dx, dy, dz = unit3(-press, -(y / radius), -(z / radius))
            return finish(dx, dy, dz, out)
        state[0] = SPIRALLING
    if radius < 1e-9:
        ry, rz = 1.0, 0.0
    else:
        ry, rz = y / radius, z / radius
    ty, tz = -rz, ry
    a = pitch / (2.0 * math.pi)
    c = max(radius, a)
    sy, sz = a * ry + c * ty, a * rz + c * tz
    norm = math.sqrt(sy * sy + sz * sz)
    dx, dy, dz = unit3(-press, sy / norm, sz / norm)
    return finish(dx, dy, dz, out)


@njit(cache=True)
def noisy_greedy_direction(b, params, perturbation, normal, out):
    """Greedy plus an Ornstein-Uhlenbeck perturbation p ← keep p + scale ξ (§4.6.3's explorative teacher):
    normalise(greedy + p), or greedy when that sum is ~0."""
    gx, gy, gz = unit3(-b[0], -b[1], -b[2])
    for a in range(3):
        perturbation[a] = params[KEEP] * perturbation[a] + params[SCALE] * normal[a]
    vx, vy, vz = gx + perturbation[0], gy + perturbation[1], gz + perturbation[2]
    norm = math.sqrt(vx * vx + vy * vy + vz * vz)
    if norm > 1e-12:
        return finish(vx / norm, vy / norm, vz / norm, out)
    return finish(gx, gy, gz, out)


# -- NumPy twins (tests) ---------------------------------------------------------------------------
def _unit_numpy(v):
    norm = float(np.linalg.norm(v))
    return v / norm if norm > 1e-12 else np.array([-1.0, 0.0, 0.0])


def _finish_numpy(v, out):
    norm = float(np.linalg.norm(v))
    if not (norm > 0 and np.isfinite(norm)):
        return False
    out[:] = v / norm
    return True


def greedy_direction_numpy(b, out):
    """NumPy twin of :func:`greedy_direction`."""
    return _finish_numpy(_unit_numpy(-np.asarray(b[:3], dtype=float)), out)


def spiral_direction_numpy(b, params, state, out):
    """NumPy twin of :func:`spiral_direction`."""
    position = np.asarray(b[:3], dtype=float)
    radial = position[1:]
    radius = float(np.linalg.norm(radial))
    if state[0] == APPROACH:
        if not position[0] <= params[WALL_TOLERANCE]:
            return _finish_numpy(_unit_numpy(-position), out)
        state[0] = CENTRE
    if state[0] == CENTRE:
        if radius > 0.5 * params[PITCH]:
            return _finish_numpy(_unit_numpy(np.array([-params[PRESS], *(-radial / radius)])), out)
        state[0] = SPIRALLING
    e_r = radial / radius if radius >= 1e-9 else np.array([1.0, 0.0])
    e_theta = np.array([-e_r[1], e_r[0]])
    a = params[PITCH] / (2 * np.pi)
    tangent = a * e_r + max(radius, a) * e_theta
    return _finish_numpy(_unit_numpy(np.array([-params[PRESS], *(tangent / np.linalg.norm(tangent))])), out)


def noisy_greedy_direction_numpy(b, params, perturbation, normal, out):
    """NumPy twin of :func:`noisy_greedy_direction`."""
    greedy = _unit_numpy(-np.asarray(b[:3], dtype=float))
    perturbation[:] = params[KEEP] * perturbation + params[SCALE] * np.asarray(normal)
    total = greedy + perturbation
    norm = float(np.linalg.norm(total))
    return _finish_numpy(total / norm if norm > 1e-12 else greedy, out)
