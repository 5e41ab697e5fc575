"""The connection filter's world model: the pins' configuration space (:class:`PinWorld`, :func:`pin_world`)
and the belief entropy the policies were trained on (:class:`CoarseEntropyFilter`)."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from pbdpomdp.estimation.base import shortcut
from pbdpomdp.world import HOLE_RADIUS, Box, World


@dataclass(frozen=True, eq=False)
class PinWorld(World):
    """The world model in the configuration space of round pins: the socket's boxes grown by
    ``pin_radius`` in y and z (not in x: the pins' ends are flat), so that the model's point tips
    touch a grown side exactly when a robot's pin of that radius touches the real one.

    The filter's contact band, its anchoring of a new contact at the touched surface and its free
    cells then agree with the robot: with point tips against the real boxes every sideways contact
    came 2 mm early, and each one moved the belief 2 mm toward the socket's centre (the belief of a
    plug resting against socket A's ring was 4-5 mm off at the holes). Equality and hashing include
    ``pin_radius`` (``to_json``), so caches keyed on the world keep the two apart.
    """

    pin_radius: float = 0.002
    hole_capture: bool = False

    def __post_init__(self) -> None:
        super().__post_init__()
        r = float(self.pin_radius)
        if not (math.isfinite(r) and 0 <= r < 0.01):
            raise ValueError(f"pin_radius must be in [0, 0.01) m, got {self.pin_radius!r}")
        if not isinstance(self.hole_capture, bool):
            raise ValueError(f"hole_capture must be a bool, got {self.hole_capture!r}")
        grow = np.array([0.0, r, r])
        object.__setattr__(self, "socket_boxes", tuple(Box(b.lower - grow, b.upper + grow) for b in self.socket_boxes))

    def to_json(self) -> dict:
        return {**super().to_json(), "pin_radius": float(self.pin_radius), "hole_capture": self.hole_capture}

    def contact_feature(self, positions: np.ndarray, band: float | None = None) -> np.ndarray | int:
        """:meth:`World.contact_feature`; with ``hole_capture``, nothing is felt where the plug rests
        on the hole face with every tip within ``HOLE_RADIUS`` of its hole's axis (see
        :meth:`captured`)."""
        return self._uncaptured(super().contact_feature(positions, band), positions, band)

    def contact_feature_numpy(self, positions: np.ndarray, band: float | None = None) -> np.ndarray | int:
        """NumPy twin of :meth:`contact_feature`."""
        return self._uncaptured(super().contact_feature_numpy(positions, band), positions, band)

    def captured(self, positions: np.ndarray, band: float | None = None) -> np.ndarray:
        """(N,) bool: plug centres on the hole face (within ``band`` above it) whose tips are all
        within ``HOLE_RADIUS`` of their holes' axes, i.e. the centre within it of the socket's
        centre in (y, z), the holes being at the tips' offsets.

        There the robot's domed pins, pressed at 3 N, rest on the holes' rims and slide in (the run
        connects within a few tenths of a second): a plug that keeps reading the face's surface
        contact is not there. Without this the filter's face is solid over the holes, and a belief
        resting on the holes while the plug presses on the face 3 mm beside them never moves (Greedy
        then stops at its belief for good)."""
        array = np.atleast_2d(np.asarray(positions, dtype=float))
        band = self._check_band(band)
        height = array[:, 0] - self.socket_face_x
        lateral = np.hypot(array[:, 1] - self.socket_position[1], array[:, 2] - self.socket_position[2])
        return (height >= -band) & (height <= band) & (lateral <= HOLE_RADIUS)

    def _uncaptured(self, codes, positions: np.ndarray, band: float | None):
        if not self.hole_capture:
            return codes
        captured = self.captured(positions, band)
        if np.ndim(codes) == 0:
            return 0 if captured[0] else codes
        return np.where(captured, 0, codes)


def pin_world(world: World, pin_radius: float, hole_capture: bool = False) -> World:
    """``world`` as seen by a filter of point tips standing for pins of ``pin_radius`` m (0 and no
    ``hole_capture``: itself)."""
    if pin_radius == 0 and not hole_capture:
        return world
    return PinWorld(socket=world.socket, socket_position=world.socket_position, wall=world.wall,
                    contact_distance=world.contact_distance, pin_radius=pin_radius, hole_capture=hole_capture)


class CoarseEntropyFilter:
    """A filter whose beliefs report the entropy of their covariance widened by ``extra_variance``.

    H = ½ ln((2πe)³ det(Σ + v I)) with Σ the wrapped filter's covariance (which holds its own cells'
    variance r²/12) and v = ``extra_variance`` m²: the entropy a filter on coarser cells would give,
    so that a policy learned on such beliefs sees its training range. Position, mean and covariance
    are the wrapped filter's; reset, predict and update are passed through (Filter protocol).

    Parameters
    ----------
    filter : Filter
    extra_variance : float
        v, m² per axis (non-negative).
    """

    _LOG_2PIE3 = 3.0 * math.log(2.0 * math.pi * math.e)

    def __init__(self, filter: Any, extra_variance: float) -> None:
        if not (math.isfinite(extra_variance) and extra_variance >= 0):
            raise ValueError(f"extra_variance must be a non-negative number of m², got {extra_variance!r}")
        self.filter = filter
        self.extra_variance = float(extra_variance)
        # The wrapped filter's per-step shortcuts (SearchAgent calls ours once per control step), else
        # its public methods.
        self._inner_predict = shortcut(filter, "predict", "_predict_unchecked")
        self._inner_update = shortcut(filter, "update", "_update_unchecked") or filter.update
        floats = shortcut(filter, "belief", "_belief_floats")
        self._inner_floats = (floats, filter._belief_from) if floats is not None else None

    def __getattr__(self, name: str) -> Any:  # recoveries_, grid, pdf ... of the wrapped filter
        if name in ("filter", "_inner_predict", "_inner_update", "_inner_floats"):
            raise AttributeError(name)
        return getattr(self.filter, name)

    def reset(self, prior: Any, rng: np.random.Generator) -> None:
        self.filter.reset(prior, rng)

    def predict(self, velocity: np.ndarray, dt: float) -> None:
        self.filter.predict(velocity, dt)

    def _predict_unchecked(self, velocity: np.ndarray, dt: float) -> None:
        """:meth:`predict` for a validated finite float (3,) ``velocity`` and ``dt`` >= 0 after a reset."""
        if self._inner_predict is None:
            self.filter.predict(velocity.copy(), dt)  # a copy: the caller's array is not handed out
        else:
            self._inner_predict(velocity, dt)

    def update(self, feature: int) -> float:
        return self.filter.update(feature)

    def _update_unchecked(self, feature: int) -> float:
        """:meth:`update` for a validated int code 0..31 after a reset."""
        return self._inner_update(feature)

    def belief(self):
        from pbdpomdp.estimation import Belief

        b = self.filter.belief()
        return Belief(b.map_position, self._entropy(b), b.mean, b.covariance)

    def _belief_floats(self) -> tuple[float, float, float, float, tuple]:
        """:meth:`belief`'s [x̂^MAP, H] as floats and what :meth:`_belief_from` builds it from (the per-step
        path of SearchAgent): the same floats, without validating a new Belief at every step."""
        if self._inner_floats is None:
            b = self.filter.belief()
            x, y, z = b.map_position.tolist()
        else:
            floats, build = self._inner_floats
            x, y, z, _, parts = floats()
            b = build(parts)  # the wrapped filter's belief(), from the parts of the same state
        h = self._entropy(b)
        return x, y, z, h, (b, h)

    def _belief_from(self, parts: tuple):
        """The Belief :meth:`belief` returned when :meth:`_belief_floats` gave ``parts``."""
        from pbdpomdp.estimation import Belief

        b, h = parts
        return Belief(b.map_position, h, b.mean, b.covariance)

    def _entropy(self, b) -> float:
        """½ ln((2πe)³ det(Σ + v I)) of the wrapped filter's belief ``b`` (its own entropy if not positive)."""
        v = self.extra_variance
        (a, d, e), (_, b_, f), (_, _, c) = b.covariance.tolist()  # symmetric: a d e / d b f / e f c
        a, b_, c = a + v, b_ + v, c + v
        det = a * (b_ * c - f * f) - d * (d * c - f * e) + e * (d * f - b_ * e)
        return 0.5 * (self._LOG_2PIE3 + math.log(det)) if det > 0 else b.entropy
