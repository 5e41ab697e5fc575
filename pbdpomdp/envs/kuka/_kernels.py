"""numba kernel of the 1 kHz torque loop, with its plain NumPy twin (a test compares them).

One call is one torque-loop step of :mod:`pbdpomdp.envs.kuka.control` fused into a single function
(house rule 4: contiguous float64 arrays and scalars in, results written to output arrays, no objects,
no RNG — the caller draws the sensor noise):

1. twist ν = J q̇;
2. sensed wrench ON the plug, wall frame: φ = −R_s (s − s₀) + ε;  low-pass φ̄ ← φ̄ + α (φ − φ̄);
3. reference (hybrid law, §4.5.1): ν_r = command; above ``stop_force`` drop the rotation and the lateral
   part pushing against φ̄; in contact (latched once F̄_x ≥ ``contact_force``) and unless the command
   moves away from the wall (ẋ_x > 0: retreat, or climb an edge after the force modulation of
   Eq. 4.5.4), ν_r,x = clip(k_f (F̄_x − F*), ±v_f); p_r ← p_r + ν_r dt (kept within ``leash`` of p);
   R_r ← exp([ω_r]× dt) R_r;
4. τ = Jᵀ(−K e − D (ν − ν_r)) + b + (I − P)(−k_n (q − q_n) − d_n q̇), P = Jᵀ(J Jᵀ + λ² I)⁻¹ J given.

``params`` = [target_force, contact_force, stop_force, force_gain, max_force_velocity, leash, alpha, dt,
enabled, use_posture, null_stiffness, null_damping]; ``flags`` = [in_contact, stopped] (0/1, in-out).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["impedance_substep", "impedance_substep_numpy", "mean_rows", "mean_rows_numpy", "PARAM_NAMES"]

PARAM_NAMES = ("target_force", "contact_force", "stop_force", "force_gain", "max_force_velocity", "leash",
               "alpha", "dt", "enabled", "use_posture", "null_stiffness", "null_damping")


@njit(cache=True)
def impedance_substep(jac, qvel, qpos, bias, site_pos, site_mat, raw, tare, sensor_mat, noise, command,
                      stiffness, damping, posture, projector, params, filtered, ref_pos, ref_rot, flags,
                      tau, phi, twist, ref_twist):
    """One torque-loop step (see the module docstring); writes tau (n,), phi (6,), twist (6,), ref_twist (6,)
    and updates filtered (6,), ref_pos (3,), ref_rot (3, 3), flags (2,) in place."""
    n = qvel.shape[0]
    for i in range(6):
        acc = 0.0
        for j in range(n):
            acc += jac[i, j] * qvel[j]
        twist[i] = acc
    # sensor
    for i in range(3):
        f = 0.0
        t = 0.0
        for j in range(3):
            f += sensor_mat[i, j] * (raw[j] - tare[j])
            t += sensor_mat[i, j] * (raw[3 + j] - tare[3 + j])
        phi[i] = -f + noise[i]
        phi[3 + i] = -t + noise[3 + i]
    alpha = params[6]
    for i in range(6):
        filtered[i] += alpha * (phi[i] - filtered[i])
    # reference
    for i in range(6):
        ref_twist[i] = command[i]
    fx, fy, fz = filtered[0], filtered[1], filtered[2]
    norm = math.sqrt(fx * fx + fy * fy + fz * fz)
    stopped = norm > params[2]
    flags[1] = 1.0 if stopped else 0.0
    if stopped:
        push = ref_twist[1] * fy + ref_twist[2] * fz
        if push < 0.0:
            lat2 = fy * fy + fz * fz
            ref_twist[1] -= push / lat2 * fy
            ref_twist[2] -= push / lat2 * fz
        ref_twist[3] = 0.0
        ref_twist[4] = 0.0
        ref_twist[5] = 0.0
    if params[8] > 0.5:
        if flags[0] < 0.5 and fx >= params[1]:
            flags[0] = 1.0
        if flags[0] > 0.5 and ref_twist[0] <= 0.0:
            rate = params[3] * (fx - params[0])
            ref_twist[0] = min(max(rate, -params[4]), params[4])
    dt = params[7]
    dist2 = 0.0
    for i in range(3):
        ref_pos[i] += ref_twist[i] * dt
        dist2 += (ref_pos[i] - site_pos[i]) ** 2
    dist = math.sqrt(dist2)
    if dist > params[5]:
        scale = params[5] / dist
        for i in range(3):
            ref_pos[i] = site_pos[i] + (ref_pos[i] - site_pos[i]) * scale
    wx, wy, wz = ref_twist[3] * dt, ref_twist[4] * dt, ref_twist[5] * dt
    angle = math.sqrt(wx * wx + wy * wy + wz * wz)
    if angle > 1e-12:
        kx, ky, kz = wx / angle, wy / angle, wz / angle
        s, c = math.sin(angle), 1.0 - math.cos(angle)
        rot = np.empty((3, 3))
        rot[0, 0] = 1.0 - c * (ky * ky + kz * kz)
        rot[0, 1] = -s * kz + c * kx * ky
        rot[0, 2] = s * ky + c * kx * kz
        rot[1, 0] = s * kz + c * kx * ky
        rot[1, 1] = 1.0 - c * (kx * kx + kz * kz)
        rot[1, 2] = -s * kx + c * ky * kz
        rot[2, 0] = -s * ky + c * kx * kz
        rot[2, 1] = s * kx + c * ky * kz
        rot[2, 2] = 1.0 - c * (kx * kx + ky * ky)
        new = np.zeros((3, 3))
        for i in range(3):
            for j in range(3):
                for k in range(3):
                    new[i, j] += rot[i, k] * ref_rot[k, j]
        for i in range(3):
            for j in range(3):
                ref_rot[i, j] = new[i, j]
    # impedance: e = R_r Rᵀ
    e = np.zeros((3, 3))
    for i in range(3):
        for j in range(3):
            for k in range(3):
                e[i, j] += ref_rot[i, k] * site_mat[j, k]
    wrench = np.empty(6)
    err = np.empty(6)
    for i in range(3):
        err[i] = site_pos[i] - ref_pos[i]
    err[3] = -0.5 * (e[2, 1] - e[1, 2])
    err[4] = -0.5 * (e[0, 2] - e[2, 0])
    err[5] = -0.5 * (e[1, 0] - e[0, 1])
    for i in range(6):
        wrench[i] = -stiffness[i] * err[i] - damping[i] * (twist[i] - ref_twist[i])
    for j in range(n):
        acc = bias[j]
        for i in range(6):
            acc += jac[i, j] * wrench[i]
        tau[j] = acc
    if params[9] > 0.5:
        null = np.empty(n)
        for j in range(n):
            null[j] = -params[10] * (qpos[j] - posture[j]) - params[11] * qvel[j]
        for j in range(n):
            acc = null[j]
            for k in range(n):
                acc -= projector[j, k] * null[k]
            tau[j] += acc


def impedance_substep_numpy(jac, qvel, qpos, bias, site_pos, site_mat, raw, tare, sensor_mat, noise, command,
                            stiffness, damping, posture, projector, params, filtered, ref_pos, ref_rot, flags,
                            tau, phi, twist, ref_twist):
    """NumPy twin of :func:`impedance_substep` (same arguments and effects)."""
    twist[:] = jac @ qvel
    reading = raw - tare
    phi[:3] = -(sensor_mat @ reading[:3]) + noise[:3]
    phi[3:] = -(sensor_mat @ reading[3:]) + noise[3:]
    filtered += params[6] * (phi - filtered)
    ref_twist[:] = command
    force = filtered[:3]
    stopped = np.linalg.norm(force) > params[2]
    flags[1] = float(stopped)
    if stopped:
        lateral = np.array([0.0, force[1], force[2]])
        push = ref_twist[:3] @ lateral
        if push < 0.0:
            ref_twist[:3] -= push / (lateral @ lateral) * lateral
        ref_twist[3:] = 0.0
    if params[8] > 0.5:
        if flags[0] < 0.5 and force[0] >= params[1]:
            flags[0] = 1.0
        if flags[0] > 0.5 and ref_twist[0] <= 0.0:
            ref_twist[0] = np.clip(params[3] * (force[0] - params[0]), -params[4], params[4])
    ref_pos += ref_twist[:3] * params[7]
    offset = ref_pos - site_pos
    dist = np.linalg.norm(offset)
    if dist > params[5]:
        ref_pos[:] = site_pos + offset * (params[5] / dist)
    w = ref_twist[3:] * params[7]
    angle = np.linalg.norm(w)
    if angle > 1e-12:
        k = w / angle
        cross = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
        rot = np.eye(3) + np.sin(angle) * cross + (1.0 - np.cos(angle)) * (cross @ cross)
        ref_rot[:] = rot @ ref_rot
    e = ref_rot @ site_mat.T
    err = np.concatenate([site_pos - ref_pos, -0.5 * np.array([e[2, 1] - e[1, 2], e[0, 2] - e[2, 0],
                                                              e[1, 0] - e[0, 1]])])
    wrench = -stiffness * err - damping * (twist - ref_twist)
    tau[:] = jac.T @ wrench + bias
    if params[9] > 0.5:
        null = -params[10] * (qpos - posture) - params[11] * qvel
        tau += null - projector @ null


@njit(cache=True, error_model="numpy")
def mean_rows(rows, out):
    """out (m,) = the mean of rows (n, m), in the floats of ``out[:] = 0; out += rows[k] (k = 0..n-1); out /= n``
    (summed in row order from +0.0, then divided by n: the per-substep accumulation of a control step)."""
    n, m = rows.shape
    for i in range(m):
        acc = 0.0
        for k in range(n):
            acc += rows[k, i]
        out[i] = acc / n


def mean_rows_numpy(rows, out):
    """NumPy twin of :func:`mean_rows` (same arguments and effect)."""
    out[:] = 0.0
    for row in rows:
        out += row
    out /= len(rows)
