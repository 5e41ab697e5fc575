r"""Baseline search policies.

All act on the socket-frame belief ``b = [x_map, H]`` (the socket centre is the origin, the wall
surface is x = 0) and return a unit direction; the controller of :mod:`pbdpomdp.policy.control`
turns it into a velocity.

* :class:`GreedyPolicy` — the chapter's myopic Greedy (§4.6): from the most likely position straight
  for the socket, ``d = -x_map / ||x_map||``, ignoring the uncertainty H.
* :class:`SpiralPolicy` — the industrial blind search (Chhatpar & Branicky 2001; Park et al. 2017;
  §4.2.1): approach the believed socket position until the belief is on the wall, slide on the wall
  to the believed socket position, then trace an Archimedean spiral ``r = p theta / (2 pi)`` around
  it with pitch p (default 2 cm, below every socket face: 6-8.5 cm, so a turn cannot jump over it).
  The direction at radius r is the spiral's tangent, ``(p / 2 pi) e_r + r e_theta`` normalised, plus
  a small -x component that keeps the plug on the wall (on contact the hybrid controller sets x).
* :class:`RandomPolicy` — a persistent random walk of the direction,
  ``d <- normalise(d + sigma xi)``, xi ~ N(0, I).
* :class:`NoisyGreedyDemonstrator` — Greedy plus a temporally correlated (Ornstein-Uhlenbeck)
  perturbation, the explorative teacher of the Q-Greedy data (§4.6.3).

The registry of every policy, ``make(name, **options)``, is :mod:`pbdpomdp.policy.registry`.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from pbdpomdp.policy import _baseline_kernels as BK
from pbdpomdp.policy.base import BasePolicy, PolicyKernel, check_belief, check_current, overrides, unit

__all__ = [
    "GreedyPolicy",
    "NoisyGreedyDemonstrator",
    "RandomPolicy",
    "SpiralPolicy",
]

_MINUS_X = np.array([-1.0, 0.0, 0.0])
_NO_FLOATS = np.zeros(0)
_NO_INTS = np.zeros(0, dtype=np.int64)


def _positive(value: Any, name: str) -> float:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    return float(value)


def _checked(ok: bool, out: np.ndarray) -> np.ndarray:
    if not ok:
        raise ValueError(f"direction must be a finite, non-zero (3,) vector, got {out!r}")
    return out


class GreedyPolicy(BasePolicy):
    """Myopic Greedy: head from the most likely position straight for the socket (deterministic)."""

    def direction(self, b: np.ndarray, current: np.ndarray) -> np.ndarray:
        if overrides(self, GreedyPolicy, "_direction"):
            return super().direction(b, current)
        check_current(current)
        out = np.empty(3)
        return _checked(BK.greedy_direction(check_belief(b), out), out)

    def _direction(self, b: np.ndarray, current: np.ndarray | None) -> np.ndarray:
        out = np.empty(3)
        return _checked(BK.greedy_direction(b, out), out)

    def kernel(self) -> PolicyKernel | None:
        if overrides(self, GreedyPolicy, "_direction", "direction"):
            return None
        return PolicyKernel(BK.KIND_GREEDY, _NO_FLOATS, _NO_INTS, np.zeros(3))


class SpiralPolicy(BasePolicy):
    """Blind spiral search on the wall around the believed socket position.

    Parameters
    ----------
    pitch : float, default 0.02
        Distance between successive turns of the spiral, m.
    wall_tolerance : float, default 0.005
        The belief counts as on the wall when x_map <= this, m.
    press : float, default 0.2
        Weight of the -x component that keeps the plug on the wall while spiralling.

    Attributes
    ----------
    phase_ : {"approach", "centre", "spiral"}
    """

    _PHASES = ("approach", "centre", "spiral")  # by BK.APPROACH, BK.CENTRE, BK.SPIRALLING

    def __init__(self, pitch: float = 0.02, wall_tolerance: float = 0.005, press: float = 0.2) -> None:
        self.pitch = _positive(pitch, "pitch")
        self.wall_tolerance = _positive(wall_tolerance, "wall_tolerance")
        if not (isinstance(press, (int, float)) and 0 <= press <= 1):
            raise ValueError(f"press must be in [0, 1], got {press!r}")
        self.press = float(press)
        self._params = np.array([self.pitch, self.wall_tolerance, self.press])
        self._phase = np.zeros(1, dtype=np.int64)  # the kernel's state: BK.APPROACH

    @property
    def phase_(self) -> str:
        return self._PHASES[int(self._phase[0])]

    @phase_.setter
    def phase_(self, value: str) -> None:
        self._phase[0] = self._PHASES.index(value)

    def _reset(self, rng: np.random.Generator | None) -> None:
        self._phase[0] = BK.APPROACH

    def direction(self, b: np.ndarray, current: np.ndarray) -> np.ndarray:
        if overrides(self, SpiralPolicy, "_direction"):
            return super().direction(b, current)
        check_current(current)
        return self._direction(check_belief(b), None)

    def _direction(self, b: np.ndarray, current: np.ndarray | None) -> np.ndarray:
        out = np.empty(3)
        return _checked(BK.spiral_direction(b, self._params, self._phase, out), out)

    def kernel(self) -> PolicyKernel | None:
        if overrides(self, SpiralPolicy, "_direction", "direction"):
            return None
        return PolicyKernel(BK.KIND_SPIRAL, self._params, self._phase, np.zeros(3))


class RandomPolicy(BasePolicy):
    """Persistent random walk of the search direction.

    Parameters
    ----------
    persistence_noise : float, default 0.3
        sigma of the perturbation added to the current direction at every call.
    """

    def __init__(self, persistence_noise: float = 0.3) -> None:
        self.persistence_noise = _positive(persistence_noise, "persistence_noise")

    def _direction(self, b: np.ndarray, current: np.ndarray | None) -> np.ndarray:
        rng = self._require_rng()
        if current is None:
            return unit(rng.standard_normal(3), fallback=_MINUS_X)
        return unit(current + self.persistence_noise * rng.standard_normal(3), fallback=current)


class NoisyGreedyDemonstrator(BasePolicy):
    """Greedy with an Ornstein-Uhlenbeck perturbation: the explorative teacher of Q-Greedy (§4.6.3).

    ``p <- p - p dt / tau + sigma sqrt(2 dt / tau) xi`` (stationary std ``sigma``) and
    ``d = normalise(greedy + p)``.

    Parameters
    ----------
    sigma : float, default 0.6
        Stationary standard deviation of each perturbation component.
    time_constant : float, default 1.0
        Correlation time tau of the perturbation, s.
    dt : float, default 0.01
        Time between calls, s.
    """

    def __init__(self, sigma: float = 0.6, time_constant: float = 1.0, dt: float = 0.01) -> None:
        self.sigma = _positive(sigma, "sigma")
        self.time_constant = _positive(time_constant, "time_constant")
        self.dt = _positive(dt, "dt")
        a = self.dt / self.time_constant
        self._params = np.array([1.0 - a, self.sigma * math.sqrt(2.0 * a)])  # BK.KEEP, BK.SCALE
        self._perturbation = np.zeros(3)

    def _reset(self, rng: np.random.Generator | None) -> None:
        self._perturbation[:] = self.sigma * rng.standard_normal(3) if rng is not None else 0.0

    def _direction(self, b: np.ndarray, current: np.ndarray | None) -> np.ndarray:
        normal = self._require_rng().standard_normal(3)
        out = np.empty(3)
        return _checked(BK.noisy_greedy_direction(b, self._params, self._perturbation, normal, out), out)

    def direction(self, b: np.ndarray, current: np.ndarray) -> np.ndarray:
        if overrides(self, NoisyGreedyDemonstrator, "_direction"):
            return super().direction(b, current)
        check_current(current)
        return self._direction(check_belief(b), None)

    def kernel(self) -> PolicyKernel | None:
        if overrides(self, NoisyGreedyDemonstrator, "_direction", "direction") or getattr(self, "_rng", None) is None:
            return None
        return PolicyKernel(BK.KIND_NOISY_GREEDY, self._params, _NO_INTS, self._perturbation, normals=True)
