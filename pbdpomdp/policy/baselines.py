r"""Baseline search policies and the registry of every policy (ARCHITECTURE house rule 10).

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

``make_policy(name, **options)`` builds any registered policy, including ``"gmm"``
(:class:`~pbdpomdp.policy.control.GMMPolicy`, from ``model=`` or ``path=``).
"""
from __future__ import annotations

import math
from typing import Any, Callable

import numpy as np

from pbdpomdp.policy.base import BasePolicy, unit

__all__ = [
    "GreedyPolicy",
    "NoisyGreedyDemonstrator",
    "RandomPolicy",
    "SpiralPolicy",
    "make_policy",
    "policy_names",
    "register_policy",
]

_MINUS_X = np.array([-1.0, 0.0, 0.0])


def _positive(value: Any, name: str) -> float:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    return float(value)


def _unit3_floats(x: float, y: float, z: float) -> tuple[float, float, float]:
    """(x, y, z) / its norm, or -x when the norm is ~0."""
    norm = math.sqrt(x * x + y * y + z * z)
    if norm > 1e-12:
        return x / norm, y / norm, z / norm
    return -1.0, 0.0, 0.0


def _normalised3(x: float, y: float, z: float) -> np.ndarray:
    """BasePolicy's normalisation of the direction (x, y, z) as a fresh (3,) array: the same quotients."""
    norm = math.sqrt(x * x + y * y + z * z)
    if norm != 0.0:
        return np.array([x / norm, y / norm, z / norm])
    return BasePolicy._normalise_array(np.array([x, y, z]))


def _greedy(b: np.ndarray) -> np.ndarray:
    x, y, z, _ = b.tolist()
    return np.array(_unit3_floats(-x, -y, -z))


class GreedyPolicy(BasePolicy):
    """Myopic Greedy: head from the most likely position straight for the socket (deterministic)."""

    def _direction(self, b: np.ndarray, current: np.ndarray | None) -> np.ndarray:
        return _greedy(b)

    def _direction_unchecked(self, b: np.ndarray, current: np.ndarray) -> np.ndarray:
        """BasePolicy's normalised ``_greedy(b)`` in floats (the same quotients; ``current`` is unused)."""
        if type(self)._direction is not GreedyPolicy._direction:  # a subclass with a direction of its own
            return BasePolicy._direction_unchecked(self, b, current)
        x, y, z, _ = b.tolist()
        return _normalised3(*_unit3_floats(-x, -y, -z))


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

    def __init__(self, pitch: float = 0.02, wall_tolerance: float = 0.005, press: float = 0.2) -> None:
        self.pitch = _positive(pitch, "pitch")
        self.wall_tolerance = _positive(wall_tolerance, "wall_tolerance")
        if not (isinstance(press, (int, float)) and 0 <= press <= 1):
            raise ValueError(f"press must be in [0, 1], got {press!r}")
        self.press = float(press)
        self.phase_ = "approach"

    def _reset(self, rng: np.random.Generator | None) -> None:
        self.phase_ = "approach"

    def _direction(self, b: np.ndarray, current: np.ndarray | None) -> np.ndarray:
        return np.array(self._direction_floats(*b.tolist()))

    def _direction_unchecked(self, b: np.ndarray, current: np.ndarray) -> np.ndarray:
        """BasePolicy's normalised ``_direction(b)`` in floats (the same quotients; ``current`` is unused)."""
        if type(self)._direction is not SpiralPolicy._direction:  # a subclass with a direction of its own
            return BasePolicy._direction_unchecked(self, b, current)
        return _normalised3(*self._direction_floats(*b.tolist()))

    def _direction_floats(self, x: float, y: float, z: float, _h: float = 0.0) -> tuple[float, float, float]:
        """The unit direction for the belief [x, y, z, H] as floats (advances ``phase_``)."""
        on_wall = x <= self.wall_tolerance
        radius = math.sqrt(y * y + z * z)
        if self.phase_ == "approach":
            if not on_wall:
                return _unit3_floats(-x, -y, -z)
            self.phase_ = "centre"
        if self.phase_ == "centre":
            if radius > 0.5 * self.pitch:
                return _unit3_floats(-self.press, -(y / radius), -(z / radius))
            self.phase_ = "spiral"
        if radius < 1e-9:
            ry, rz = 1.0, 0.0
        else:
            ry, rz = y / radius, z / radius
        ty, tz = -rz, ry  # tangential: counter-clockwise seen from the teacher
        a = self.pitch / (2.0 * math.pi)
        c = max(radius, a)
        sy, sz = a * ry + c * ty, a * rz + c * tz
        norm = math.sqrt(sy * sy + sz * sz)
        return _unit3_floats(-self.press, sy / norm, sz / norm)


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
        self._perturbation = np.zeros(3)

    def _reset(self, rng: np.random.Generator | None) -> None:
        self._perturbation = self.sigma * rng.standard_normal(3) if rng is not None else np.zeros(3)

    def _direction(self, b: np.ndarray, current: np.ndarray | None) -> np.ndarray:
        rng = self._require_rng()
        a = self.dt / self.time_constant
        self._perturbation = (1.0 - a) * self._perturbation + self.sigma * math.sqrt(2.0 * a) * rng.standard_normal(3)
        greedy = _greedy(b)
        return unit(greedy + self._perturbation, fallback=greedy)


def _make_gmm(model: Any = None, path: Any = None, **options: Any) -> BasePolicy:
    """``GMMPolicy(model, **options)``, or the policy saved at ``path`` (options override its settings)."""
    from pbdpomdp.policy.control import GMMPolicy

    if (model is None) == (path is None):
        raise ValueError("the 'gmm' policy needs exactly one of model=GaussianMixture or path=POLICY.npz")
    if path is None:
        return GMMPolicy(model, **options)
    saved = GMMPolicy.load(path)
    settings = dict(velocity_indices=saved.velocity_indices, belief_indices=saved.belief_indices,
                    mode_threshold=saved.mode_threshold, metadata=saved.metadata)
    return GMMPolicy(saved.model, **{**settings, **options})


_REGISTRY: dict[str, Callable[..., Any]] = {
    "greedy": GreedyPolicy,
    "spiral": SpiralPolicy,
    "random": RandomPolicy,
    "noisy-greedy": NoisyGreedyDemonstrator,
    "gmm": _make_gmm,
}


def register_policy(name: str, factory: Callable[..., Any]) -> None:
    """Register ``factory(**options) -> Policy`` under ``name`` (ValueError if taken)."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"name must be a non-empty string, got {name!r}")
    if name in _REGISTRY:
        raise ValueError(f"policy name {name!r} is already registered")
    if not callable(factory):
        raise ValueError(f"factory for {name!r} must be callable")
    _REGISTRY[name] = factory


def policy_names() -> tuple[str, ...]:
    """Every registered policy name."""
    return tuple(sorted(_REGISTRY))


def make_policy(name: str, **options: Any) -> Any:
    """Build the policy registered as ``name`` with ``options`` (the class's constructor arguments).

    ``make_policy("spiral", pitch=0.01)``; ``make_policy("gmm", path="policy.npz")``.
    """
    if name not in _REGISTRY:
        raise ValueError(f"unknown policy name {name!r}; known: {', '.join(policy_names())}")
    try:
        return _REGISTRY[name](**options)
    except TypeError as error:
        raise ValueError(f"bad options for policy {name!r}: {error}") from None
