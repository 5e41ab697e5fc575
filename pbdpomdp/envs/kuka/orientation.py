r"""The robot's angular command (§4.5.1): hold the reference orientation, or follow π_θ2 while inserting
(:class:`OrientationHold`).

During the search the reference orientation R_r = I is held,

    ω = −k_R · angleaxis(R̂_r)                     (§4.5.1: ω_t = angleaxis(Rᵀ R^r)),

with R̂_r the reference commanded so far (R̂_r ← exp([ω]× Δt) R̂_r, as the environment integrates its
reference); during the insertion ω is sampled from a wrench policy, ω ~ π_θ2(ω | φ) (§4.5.1, §4.4),
and the tilt of R̂_r it may build is bounded by ``max_tilt`` (π_θ2's step is shortened along its own
direction so that angle(R̂_r) ≤ max_tilt; a step back toward I is never shortened). Why a bound: π_θ2
is there to free jammed pins (§4.4, after Kronander et al. 2015), which takes turns of the order of
what the clearance allows — a 0.5 mm radial clearance over ~10 mm of pin in the hole is
atan(0.5 / 10) ≈ 3° — while its learned ω, integrated over seconds of contact, tilted the plug by
tens of degrees and levered the pins out of the holes.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from .env import CONTROL_TIMESTEP, MAX_ANGULAR_SPEED

__all__ = ["OrientationHold", "quaternion_of", "tilt_angle"]


def quaternion_of(rotation: np.ndarray) -> tuple[float, float, float, float]:
    """The unit quaternion (w, x, y, z), w ≥ 0, of a rotation matrix (3, 3)."""
    r = np.asarray(rotation, dtype=float)
    trace = r[0, 0] + r[1, 1] + r[2, 2]
    if trace > 0:
        s = 2.0 * math.sqrt(1.0 + trace)
        q = (0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s)
    else:  # the largest diagonal element keeps the division well conditioned
        i = int(np.argmax(np.diag(r)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(max(1.0 + r[i, i] - r[j, j] - r[k, k], 1e-300))
        v = [0.0, 0.0, 0.0]
        v[i] = 0.25 * s
        v[j] = (r[j, i] + r[i, j]) / s
        v[k] = (r[k, i] + r[i, k]) / s
        q = ((r[k, j] - r[j, k]) / s, *v)
    n = math.sqrt(sum(c * c for c in q))
    q = tuple(c / n for c in q)
    return q if q[0] >= 0 else tuple(-c for c in q)


def tilt_angle(rotation: np.ndarray) -> float:
    """The angle (rad, in [0, π]) of a rotation matrix (3, 3): how far it turns from I."""
    r = np.asarray(rotation, dtype=float)
    return math.acos(min(1.0, max(-1.0, 0.5 * (r[0, 0] + r[1, 1] + r[2, 2] - 1.0))))


class OrientationHold:
    """The angular command: hold R_r = I (ω = −k angleaxis(R̂_r)), or sample π_θ2 during insertion.

    R̂_r is kept as a unit quaternion (w, x, y, z) and updated by left-multiplication with
    exp(ω Δt / 2) (ω in the wall frame, as the environment integrates its reference).

    Parameters
    ----------
    gain : float
        k_R, 1/s.
    wrench_policy : object with ``sample(wrench, rng) -> (3,)`` or None
        π_θ2 (:class:`~pbdpomdp.policy.wrench.WrenchPolicy`); None: the orientation is held throughout.
    rng : np.random.Generator
        Draws π_θ2's samples.
    dt : float
        The control step Δt, s (the environments' 10 ms).
    max_tilt : float or None
        Bound on angle(R̂_r) while π_θ2 turns, rad (the module docstring says why a few degrees);
        None: unbounded.

    Attributes
    ----------
    insertion_steps : int
        Control steps on which π_θ2 was sampled.
    """

    def __init__(self, gain: float, wrench_policy: Any, rng: np.random.Generator,
                 dt: float = CONTROL_TIMESTEP, max_tilt: float | None = None) -> None:
        if max_tilt is not None and not (isinstance(max_tilt, (int, float)) and 0 < max_tilt < math.pi):
            raise ValueError(f"max_tilt must be in (0, π) rad or None, got {max_tilt!r}")
        self.gain = gain
        self.wrench_policy = wrench_policy
        self.rng = rng
        self.dt = dt
        self.max_tilt = None if max_tilt is None else float(max_tilt)
        self.quaternion = (1.0, 0.0, 0.0, 0.0)
        self.insertion_steps = 0

    def rotvec(self) -> np.ndarray:
        """angleaxis(R̂_r) (3,), rad."""
        w, x, y, z = self.quaternion
        norm = math.sqrt(x * x + y * y + z * z)
        if norm < 1e-12:
            return np.zeros(3)
        if w < 0:  # the shorter way round
            w, x, y, z = -w, -x, -y, -z
        angle = 2.0 * math.atan2(norm, w)
        return np.array([x, y, z]) * (angle / norm)

    def sync(self, rotation: np.ndarray) -> None:
        """Take R̂_r from the robot's own reference rotation (3, 3): its controller drops the rotation
        above its force limit, so the integral of the commands alone can drift from it."""
        q = quaternion_of(rotation)
        self.quaternion = (1.0, 0.0, 0.0, 0.0) if q[0] > 1.0 - 1e-15 else q

    def _bounded(self, omega: np.ndarray) -> np.ndarray:
        """π_θ2's ω (3,) shortened so that one step keeps angle(R̂_r) ≤ max_tilt.

        With R̂_r = (w0, v0), w0 ≥ 0, and the step exp(φ u) (u = ω/|ω|, φ ∈ [0, |ω| Δt / 2]) the new
        scalar part is w(φ) = w0 cos φ − (u·v0) sin φ = R cos(φ + α), R = hypot(w0, u·v0),
        α = atan2(u·v0, w0); the tilt stays within the bound while w(φ) ≥ cos(max_tilt / 2)."""
        speed = float(np.linalg.norm(omega))
        if self.max_tilt is None or speed == 0.0:
            return omega
        w0, x0, y0, z0 = self.quaternion
        if w0 < 0:
            w0, x0, y0, z0 = -w0, -x0, -y0, -z0
        u = omega / speed
        d = float(u[0] * x0 + u[1] * y0 + u[2] * z0)
        full = 0.5 * self.dt * speed
        floor = math.cos(0.5 * self.max_tilt)
        if w0 * math.cos(full) - d * math.sin(full) >= floor:
            return omega
        radius = math.hypot(w0, d)
        allowed = math.acos(min(1.0, floor / radius)) - math.atan2(d, w0)
        return omega * min(1.0, max(0.0, allowed / full * (1.0 - 1e-9)))

    def omega(self, inserting: bool, wrench: np.ndarray) -> np.ndarray:
        """ω (3,) rad/s for this control step, bounded like the environment's command (±1 rad/s per
        axis): π_θ2's sample given the wrench (6,) while ``inserting`` (its tilt within ``max_tilt``),
        else the hold; R̂_r advances by it."""
        if inserting and self.wrench_policy is not None:
            omega = np.asarray(self.wrench_policy.sample(wrench, self.rng), dtype=float)
            omega = self._bounded(np.clip(np.nan_to_num(omega), -MAX_ANGULAR_SPEED, MAX_ANGULAR_SPEED))
            self.insertion_steps += 1
        elif self.quaternion[0] == 1.0:
            return np.zeros(3)  # at the reference: nothing to turn
        else:
            omega = np.clip(-self.gain * self.rotvec(), -MAX_ANGULAR_SPEED, MAX_ANGULAR_SPEED)
        speed = float(np.linalg.norm(omega))
        half = 0.5 * self.dt * speed  # exp(ω Δt / 2) = (cos(θ/2), sin(θ/2) ω / |ω|), θ = |ω| Δt
        c = math.cos(half)
        sx, sy, sz = (math.sin(half) / speed * omega).tolist() if speed > 0 else (0.0, 0.0, 0.0)
        w, x, y, z = self.quaternion
        q = (c * w - sx * x - sy * y - sz * z, c * x + sx * w + sy * z - sz * y,
             c * y - sx * z + sy * w + sz * x, c * z + sx * y - sy * x + sz * w)
        n = math.sqrt(sum(v * v for v in q))
        self.quaternion = tuple(v / n for v in q)
        if abs(self.quaternion[0]) > 1.0 - 1e-15:
            self.quaternion = (1.0, 0.0, 0.0, 0.0)
        return omega
