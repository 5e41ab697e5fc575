"""The estimation layer's shared types: the :class:`Filter` protocol, the :class:`Belief` snapshot, the :class:`Grid`.

A filter tracks the plug position x_t ∈ R³ (wall frame, metres) with the Bayesian recursion of §4.3,

    p(x_t | y_{0:t}, ẋ_{0:t}) ∝ p(ỹ_t | x_t) ∫ p(x_t | x_{t−1}, ẋ_t) p(x_{t−1} | y_{0:t−1}, ẋ_{0:t−1}) dx_{t−1},

and compresses the density to the belief vector b_t = [x̂_t^MAP, H_t] (§4.3, "Belief state").
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from pbdpomdp.world import Box

__all__ = ["Belief", "ENTROPY_KINDS", "Filter", "Grid", "check_velocity", "check_dt", "check_feature",
           "check_filter_options"]

#: How a belief's entropy H may be computed: "gaussian" (of the fitted covariance) or "exact" (of the
#: grid histogram). Defined here, below :mod:`~pbdpomdp.estimation.compress` (which computes them), so
#: that validating a filter's options does not import the module that imports this one.
ENTROPY_KINDS = ("gaussian", "exact")


def _frozen_copy(array: np.ndarray, shape: tuple[int, ...], name: str) -> np.ndarray:
    out = np.array(array, dtype=float)
    if out.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {out.shape}")
    out.setflags(write=False)
    return out


@dataclass(frozen=True)
class Belief:
    """An immutable snapshot of a filter's compressed belief.

    Attributes
    ----------
    map_position : (3,) array
        Most likely plug position x̂^MAP, metres, wall frame.
    entropy : float
        Differential entropy H of the position density, nats (negative when concentrated).
    mean : (3,) array
        Mean of the position density, metres.
    covariance : (3, 3) array
        Covariance of the position density, m².
    """

    map_position: np.ndarray
    entropy: float
    mean: np.ndarray
    covariance: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "map_position", _frozen_copy(self.map_position, (3,), "map_position"))
        object.__setattr__(self, "mean", _frozen_copy(self.mean, (3,), "mean"))
        object.__setattr__(self, "covariance", _frozen_copy(self.covariance, (3, 3), "covariance"))
        object.__setattr__(self, "entropy", float(self.entropy))

    @classmethod
    def _trusted(cls, map_position: np.ndarray, entropy: float, mean: np.ndarray, covariance: np.ndarray) -> "Belief":
        """A Belief of fresh float64 arrays of shapes (3,), (3,), (3, 3) that no one else holds.

        No copies and no checks (the filters' per-step path): the arrays are made read-only in place,
        so the snapshot is as immutable as one built by the constructor.
        """
        self = object.__new__(cls)
        map_position.setflags(write=False)
        mean.setflags(write=False)
        covariance.setflags(write=False)
        self.__dict__.update(map_position=map_position, entropy=float(entropy), mean=mean, covariance=covariance)
        return self

    def _widened_determinant(self, extra_variance: float) -> float:
        """det(Σ + v I) (m⁶) for the covariance Σ and ``extra_variance`` v (m²).

        det(Σ + v I) = v³ + c₂ v² + c₁ v + c₀ with c₂ = tr Σ, c₁ the sum of the principal 2 × 2 minors
        and c₀ = det Σ; the coefficients are computed once per snapshot (in floats: a LAPACK call on a
        3 × 3 matrix costs more than the arithmetic).
        """
        coefficients = self.__dict__.get("_characteristic")
        if coefficients is None:
            (a, b, c), (_, d, e), (_, _, f) = self.covariance.tolist()
            coefficients = (a * (d * f - e * e) - b * (b * f - c * e) + c * (b * e - c * d),
                            (a * d - b * b) + (a * f - c * c) + (d * f - e * e), a + d + f)
            object.__setattr__(self, "_characteristic", coefficients)
        c0, c1, c2 = coefficients
        v = extra_variance
        return ((v + c2) * v + c1) * v + c0

    def as_vector(self) -> np.ndarray:
        """The belief vector b = [x̂^MAP (3), H] of shape (4,) (a fresh array)."""
        out = np.empty(4)
        out[:3] = self.map_position
        out[3] = self.entropy
        return out

    def mahalanobis(self, position: np.ndarray) -> float:
        """Mahalanobis distance of ``position`` (3,) from the mean under the covariance."""
        diff = np.asarray(position, dtype=float) - self.mean
        return float(np.sqrt(diff @ np.linalg.solve(self.covariance, diff)))


@runtime_checkable
class Filter(Protocol):
    """A recursive Bayes filter over the plug position (docs/architecture.md, "Contracts")."""

    def reset(self, prior: Box | np.ndarray, rng: np.random.Generator) -> None:
        """Start from a uniform prior over a box, or from a pdf on the filter's grid."""

    def predict(self, velocity: np.ndarray, dt: float) -> None:
        """Motion update with the measured velocity (3,) in m/s over ``dt`` seconds."""

    def update(self, feature: int) -> float:
        """Measurement update with the contact feature code (0..31); returns the log evidence."""

    def belief(self) -> Belief:
        """The current compressed belief (a frozen snapshot)."""


@dataclass(frozen=True)
class Grid:
    """A regular grid of cubic cells over an axis-aligned box.

    Parameters
    ----------
    lower, upper : (3,) arrays
        Corners of the gridded box, metres. ``upper - lower`` must be a whole number of cells.
    resolution : float
        Cell edge length, metres.
    """

    lower: np.ndarray
    upper: np.ndarray
    resolution: float
    shape: tuple[int, int, int] = field(init=False)

    def __post_init__(self) -> None:
        lower = _frozen_copy(self.lower, (3,), "lower")
        upper = _frozen_copy(self.upper, (3,), "upper")
        resolution = float(self.resolution)
        if not (np.isfinite(resolution) and resolution > 0):
            raise ValueError(f"resolution must be positive and finite, got {self.resolution}")
        if not (np.all(np.isfinite(lower)) and np.all(np.isfinite(upper))) or np.any(upper <= lower):
            raise ValueError(f"grid box must be finite with upper > lower, got {lower} and {upper}")
        counts = (upper - lower) / resolution
        shape = np.rint(counts).astype(int)
        if np.any(np.abs(counts - shape) > 1e-6):
            raise ValueError(f"grid extent {upper - lower} is not a whole number of {resolution} m cells")
        object.__setattr__(self, "lower", lower)
        object.__setattr__(self, "upper", upper)
        object.__setattr__(self, "resolution", resolution)
        object.__setattr__(self, "shape", tuple(int(n) for n in shape))

    @classmethod
    def standard(cls, resolution: float = 0.01) -> "Grid":
        """x ∈ [−0.10, 0.55], y ∈ [−0.45, 0.45], z ∈ [−0.25, 0.25] at 1 cm: 65 × 90 × 50 = 292,500 cells.

        The initial design's box (docs/architecture.md, "Task defaults") starts at the wall's surface
        (x = 0); ours reaches 10 cm behind it, as far as the search world lets the plug go, because a
        plug slid past the wall's edge is pressed behind the wall's plane and feels the wall's side from
        there: a grid that stops at x = 0 could not follow it (the cells inside the wall are solid and
        never hold mass).
        At another ``resolution`` each upper bound is raised to a whole number of cells (at 2 cm,
        x ∈ [−0.10, 0.56]: 33 × 45 × 25 cells).
        """
        lower = np.array([-0.10, -0.45, -0.25])
        counts = np.ceil((np.array([0.55, 0.45, 0.25]) - lower) / resolution - 1e-9)
        return cls(lower, lower + counts * resolution, resolution)

    @classmethod
    def fine(cls) -> "Grid":
        """The standard box at 5 mm: 130 × 180 × 100 = 2,340,000 cells."""
        return cls.standard(0.005)

    @property
    def size(self) -> int:
        """Number of cells."""
        return int(np.prod(self.shape))

    @property
    def cell_volume(self) -> float:
        """Volume of one cell, m³."""
        return self.resolution**3

    def axes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Cell-centre coordinates along x, y and z: arrays of shapes (nx,), (ny,), (nz,)."""
        return tuple(self.lower[a] + (np.arange(n) + 0.5) * self.resolution for a, n in enumerate(self.shape))

    def centres(self) -> np.ndarray:
        """All cell centres, shape (nx, ny, nz, 3), metres."""
        return np.stack(np.meshgrid(*self.axes(), indexing="ij"), axis=-1)

    def contains(self, positions: np.ndarray) -> np.ndarray:
        """Whether positions (..., 3) lie inside the gridded box (closed)."""
        positions = np.asarray(positions, dtype=float)
        return np.all((positions >= self.lower) & (positions <= self.upper), axis=-1)

    def index_of(self, positions: np.ndarray) -> np.ndarray:
        """Integer cell indices (..., 3) of positions (..., 3); positions outside are clipped to the border."""
        positions = np.asarray(positions, dtype=float)
        index = np.floor((positions - self.lower) / self.resolution).astype(np.int64)
        return np.clip(index, 0, np.array(self.shape) - 1)

    def position_of(self, index: np.ndarray) -> np.ndarray:
        """Cell-centre positions (..., 3) of integer indices (..., 3)."""
        return self.lower + (np.asarray(index, dtype=float) + 0.5) * self.resolution

    def box_slices(self, box: Box) -> tuple[slice, slice, slice]:
        """Index slices of the cells whose centres lie in ``box``; ValueError if the box leaves the grid."""
        if np.any(box.lower < self.lower - 1e-12) or np.any(box.upper > self.upper + 1e-12):
            raise ValueError(
                f"prior box {box.to_json()} is not inside the grid [{self.lower.tolist()}, {self.upper.tolist()}]"
            )
        first = np.ceil((box.lower - self.lower) / self.resolution - 0.5 - 1e-9).astype(int)
        last = np.floor((box.upper - self.lower) / self.resolution - 0.5 + 1e-9).astype(int)
        if np.any(last < first):
            raise ValueError(f"prior box {box.to_json()} contains no cell centre of the grid")
        return tuple(slice(int(f), int(l) + 1) for f, l in zip(first, last))

    def to_json(self) -> dict:
        return {"lower": self.lower.tolist(), "upper": self.upper.tolist(), "resolution": self.resolution}

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Grid) and self.to_json() == other.to_json()

    def __hash__(self) -> int:
        return hash(repr(self.to_json()))


def check_velocity(velocity: np.ndarray) -> np.ndarray:
    """Validated copy of a velocity (3,) in m/s; ValueError naming ``velocity`` otherwise."""
    array = np.array(velocity, dtype=float)
    if array.shape != (3,):
        raise ValueError(f"velocity must have shape (3,), got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"velocity must be finite, got {array.tolist()}")
    return array


def check_dt(dt: float) -> float:
    """Validated time step in seconds (finite, non-negative)."""
    try:
        value = float(dt)
    except (TypeError, ValueError):
        raise ValueError(f"dt must be a number of seconds, got {dt!r}") from None
    if not np.isfinite(value) or value < 0:
        raise ValueError(f"dt must be finite and non-negative, got {dt!r}")
    return value


def check_feature(feature: int) -> int:
    """Validated contact feature code in 0..31."""
    if isinstance(feature, (bool, np.bool_)) or not isinstance(feature, (int, np.integer)):
        raise ValueError(f"feature must be an integer code in 0..31, got {feature!r}")
    if not 0 <= int(feature) <= 31:
        raise ValueError(f"feature must be in 0..31, got {feature}")
    return int(feature)


def check_filter_options(entropy: str, recover_threshold: float, recovery_std: float,
                         measurement_length: float | None) -> None:
    """Validate the options every grid-compressed filter shares (ValueError naming the option)."""
    if entropy not in ENTROPY_KINDS:
        raise ValueError(f"entropy must be one of {ENTROPY_KINDS}, got {entropy!r}")
    if not (np.isfinite(recover_threshold) and 0.0 <= recover_threshold < 1.0):
        raise ValueError(f"recover_threshold must be in [0, 1), got {recover_threshold}")
    if not (np.isfinite(recovery_std) and recovery_std > 0):
        raise ValueError(f"recovery_std must be positive, got {recovery_std}")
    if measurement_length is not None and not (np.isfinite(measurement_length) and measurement_length >= 0):
        raise ValueError(f"measurement_length must be non-negative, got {measurement_length}")
