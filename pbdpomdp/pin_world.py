"""The box world in the configuration space of round pins (:class:`PinWorld`, :func:`pin_world`).

Why beside :mod:`pbdpomdp.world` and not in :mod:`pbdpomdp.estimation.models`: a PinWorld *is* a
:class:`~pbdpomdp.world.World` (the same geometry queries ``is_free``, ``contact_feature``,
``to_json`` ... on socket boxes grown by the pins' radius), taken as it is by whatever takes a
World. The estimation models (:class:`~pbdpomdp.estimation.models.ContactLikelihood`,
:class:`~pbdpomdp.estimation.models.MotionModel`) are the filters' probability laws built *over* a
World; they depend on this layer, and this module depends on :mod:`pbdpomdp.world` only. The
connection study (:mod:`pbdpomdp.studies.connection`) gives its filter this world, so that the
filter's point tips touch a grown side exactly when the robot's round pins touch the real one.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pbdpomdp.shapes import Solid, Trapezoid
from pbdpomdp.world import HOLE_RADIUS, Box, World

__all__ = ["PinWorld", "pin_world"]


@dataclass(frozen=True, eq=False)
class PinWorld(World):
    """The world model in the configuration space of round pins: the socket's solids (and the boxes
    standing for them) grown by ``pin_radius`` in y and z (not in x: the pins' ends are flat), so that the model's point tips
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
        object.__setattr__(self, "socket_solids", tuple(_grown(s, r) for s in self.socket_solids))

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


def _grown(solid: Solid, r: float) -> Solid:
    """``solid`` grown by ``r`` in y and z: a box on every side; a trapezoid's top and bottom moved out
    by r and its slanted sides by r along their normals (the lines continued to the new top and bottom)."""
    if r == 0:
        return solid
    if isinstance(solid, Box):
        grow = np.array([0.0, r, r])
        return Box(solid.lower - grow, solid.upper + grow)
    height = solid.zb - solid.za
    sides = []
    for ya, yb, sign in ((solid.yl_a, solid.yl_b, -1.0), (solid.yu_a, solid.yu_b, 1.0)):
        slope = (yb - ya) / height  # dy/dz along the side
        shift = sign * r * math.hypot(1.0, slope)  # horizontal shift for a normal offset of r
        sides.append((ya + shift - slope * r, yb + shift + slope * r))
    (yl_a, yl_b), (yu_a, yu_b) = sides
    return Trapezoid(solid.x0, solid.x1, solid.za - r, solid.zb + r, yl_a, yl_b, max(yu_a, yl_a), max(yu_b, yl_b))


def pin_world(world: World, pin_radius: float, hole_capture: bool = False) -> World:
    """``world`` as seen by a filter of point tips standing for pins of ``pin_radius`` m (0 and no
    ``hole_capture``: itself)."""
    if pin_radius == 0 and not hole_capture:
        return world
    return PinWorld(socket=world.socket, socket_position=world.socket_position, wall=world.wall,
                    contact_distance=world.contact_distance, edge_contact=world.edge_contact,
                    pin_radius=pin_radius, hole_capture=hole_capture)
