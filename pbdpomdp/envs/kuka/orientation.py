r"""The robot's angular command (§4.5.1): hold the reference orientation, or follow π_θ2 while inserting
(:class:`OrientationHold`).

During the search the reference orientation R_r = I is held,

    ω = −k_R · angleaxis(R̂_r)                     (§4.5.1: ω_t = angleaxis(Rᵀ R^r)),

with R̂_r the reference commanded so far (R̂_r ← exp([ω]× Δt) R̂_r, as the environment integrates its
reference); during the insertion ω is sampled from a wrench policy, ω ~ π_θ2(ω | φ) (§4.5.1, §4.4).
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from .env import CONTROL_TIMESTEP, MAX_ANGULAR_SPEED

__all__ = ["OrientationHold"]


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
    """

    def __init__(self, gain: float, wrench_policy: Any, rng: np.random.Generator,
                 dt: float = CONTROL_TIMESTEP) -> None:
        self.gain = gain
        self.wrench_policy = wrench_policy
        self.rng = rng
        self.dt = dt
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

    def omega(self, inserting: bool, wrench: np.ndarray) -> np.ndarray:
        """ω (3,) rad/s for this control step, bounded like the environment's command (±1 rad/s per
        axis): π_θ2's sample given the wrench (6,) while ``inserting``, else the hold; R̂_r advances by it."""
        if inserting and self.wrench_policy is not None:
            omega = np.asarray(self.wrench_policy.sample(wrench, self.rng), dtype=float)
            self.insertion_steps += 1
        elif self.quaternion[0] == 1.0:
            return np.zeros(3)  # at the reference: nothing to turn
        else:
            omega = -self.gain * self.rotvec()
        omega = np.clip(np.nan_to_num(omega), -MAX_ANGULAR_SPEED, MAX_ANGULAR_SPEED)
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
