"""Geometry of the haptic search task: the wall, sockets A/B/C, the plug's tips, contact features.

Frames and units (docs/architecture.md, "Frames, units, encodings"): SI units; positions are in the
*wall frame*, whose origin is on the wall's front surface at the wall centre, +x out of the wall toward
the teacher, +y to the left as seen by the teacher, +z up. The socket sits at ``World.socket_position``
on the wall; with the default socket at the wall centre the wall frame is the thesis's socket frame
(§4.3, Fig. 4.2).

World model (Fig. 4.4, right): the plug is represented by its three pin tips; the wall is a box and
the socket the solids of :mod:`pbdpomdp.sockets` (boxes and trapezoidal prisms, the authors'
dimensions), which the MuJoCo scene is written from too. The contact feature ỹ = h(φ) is a binary
vector of five bits (§4.3): surface contact (pressing along −x) and edge contact felt toward +y, −y,
+z, −z. Two queries produce it:

* :meth:`World.contact_feature` — geometric: what the plug would feel with its centre at a position.
  A tip over a face of a solid, at most ``band`` outside it, feels the face: the front face sets
  SURFACE, a side face the bits of its outward normal n (EDGE_POS_Y — an obstacle on the tip's +y
  side — for n_y < −1/3, and so on: h(φ)'s rule under the task's 3 N contact force; on a box, the
  face's bit). With ``edge_contact`` also the physical contact off convex edges, which makes the
  feature MuJoCo's collision of the same solids (:mod:`pbdpomdp.envs.kuka.probe`). What
  stops a moving plug and which positions are free (:meth:`World.is_free`, :attr:`World.solids`)
  is the same solids rasterised into boxes at :data:`pbdpomdp.sockets.RESOLUTION` (0.5 mm).
* :func:`feature_from_wrench` — from a 6-axis reading φ = [F, τ] (the force the environment exerts on
  the plug): contact when ‖F‖ ≥ 1 N; each direction bit when the clipped force component passes the
  sigmoid s(f) = 1 / (1 + exp(−a (f − c))) with a = 8, c = 1 N, forces clipped to ±6 N. An obstacle
  on the plug's +y side pushes it toward −y, so EDGE_POS_Y is set by −F_y, and so on.
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from pbdpomdp import _world_kernels as _wk
from pbdpomdp.shapes import Box, Solid, _as_points, as_row, as_rows, rasterise
from pbdpomdp.sockets import RESOLUTION, SOCKET_KINDS, SOCKET_VARIANTS, socket_model

__all__ = [
    "Box",
    "ContactFeature",
    "World",
    "PLUG_TIPS",
    "HOLE_RADIUS",
    "SOCKET_KINDS",
    "feature_from_wrench",
    "feature_probabilities",
]

#: Pin tips of the Type J plug relative to its centre, (3 tips, xyz) in metres
#: (docs/architecture.md, "Frames, units, encodings").
PLUG_TIPS = np.array([[0.0, 0.010, 0.0], [0.0, -0.010, 0.0], [0.0, 0.0, 0.005]])
PLUG_TIPS.setflags(write=False)
#: Radius of the socket's holes, metres; a tip within it (in y, z) of its hole centre is in the hole.
HOLE_RADIUS = 0.0025

# Wrench thresholds of h(φ) (docs/architecture.md, "Task defaults": contact from wrench).
CONTACT_FORCE = 1.0  # N, ‖F‖ at which contact is declared
SIGMOID_SLOPE = 8.0  # a, 1/N
SIGMOID_CENTRE = 1.0  # c, N
FORCE_CLIP = 6.0  # N

_CHUNK = 400_000  # positions per vectorised block in contact_feature (bounds temporary memory)


class ContactFeature(enum.IntFlag):
    """The five bits of the contact feature ỹ (int codes 0..31)."""

    NONE = 0
    SURFACE = 1  # pressing along −x on a front face
    EDGE_POS_Y = 2  # an obstacle touches the plug on its +y side
    EDGE_NEG_Y = 4  # ... on its −y side
    EDGE_POS_Z = 8  # ... on its +z side (above)
    EDGE_NEG_Z = 16  # ... on its −z side (below)


def socket_geometry(kind: str, resolution: float = RESOLUTION) -> tuple[list[Box], float]:
    """Boxes standing for socket ``kind`` (socket frame: centred at the origin on the wall surface) at
    ``resolution`` m, and the x of its hole face: :func:`pbdpomdp.sockets.socket_model` rasterised
    (:func:`pbdpomdp.shapes.rasterise`)."""
    model = socket_model(kind)
    return rasterise(list(model.solids), resolution), model.hole_face_x


@dataclass(frozen=True)
class World:
    """The wall with one socket on it, in the wall frame.

    Parameters
    ----------
    socket : {"A", "B", "C"}
        Which socket is mounted.
    socket_position : (3,) array
        Socket centre on the wall surface (x must be 0), metres. Default: the wall centre.
    wall : Box
        The wall; default 0.8 m wide (y ∈ [−0.4, 0.4]), 0.4 m high, 0.02 m thick, front face at x = 0.
    contact_distance : float
        How close (m) a tip must be to a surface for :meth:`contact_feature` to report contact when no
        ``band`` is given: the physical tolerance of "touching" (default 1 mm).
    edge_contact : bool
        Also feel what a pressed plug feels off convex edges, within ``contact_distance``: the bits of
        the direction from the nearest point (the "physical" rule, which equals MuJoCo's collision of
        the same solids). Off by default: a tip then feels faces only (the box rule of the thesis's
        world model, Fig. 4.4), because a 1 cm filter cell cannot explain the 1 mm grazing contacts the
        physical rule adds where a plug slides past an edge (docs/results.md, 2026-12-24).
    """

    socket: Literal["A", "B", "C"] = "A"
    socket_position: np.ndarray = field(default_factory=lambda: np.zeros(3))
    wall: Box = field(default_factory=lambda: Box([-0.02, -0.4, -0.2], [0.0, 0.4, 0.2]))
    contact_distance: float = 0.001
    edge_contact: bool = False
    socket_boxes: tuple[Box, ...] = field(init=False, repr=False)
    socket_solids: tuple[Solid, ...] = field(init=False, repr=False)
    hole_carrier: Box = field(init=False, repr=False)
    socket_face_x: float = field(init=False, repr=False)
    holes: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if self.socket not in SOCKET_VARIANTS:
            raise ValueError(f"socket must be one of {SOCKET_VARIANTS}, got {self.socket!r}")
        position = np.array(self.socket_position, dtype=float)
        if position.shape != (3,) or not np.all(np.isfinite(position)):
            raise ValueError(f"socket_position must be a finite (3,) array, got {self.socket_position!r}")
        if position[0] != self.wall.upper[0]:
            raise ValueError(f"socket_position x must be on the wall surface ({self.wall.upper[0]}), got {position[0]}")
        if not (np.isfinite(self.contact_distance) and self.contact_distance > 0):
            raise ValueError(f"contact_distance must be positive, got {self.contact_distance}")
        if not isinstance(self.edge_contact, bool):
            raise ValueError(f"edge_contact must be a bool, got {self.edge_contact!r}")
        model = socket_model(self.socket)
        face_x = model.hole_face_x
        solids = tuple(solid.translated(position) for solid in model.solids)
        boxes = tuple(box.translated(position) for box in rasterise(list(model.solids), RESOLUTION))
        footprint_lo = np.min([b.lower for b in boxes], axis=0)
        footprint_hi = np.max([b.upper for b in boxes], axis=0)
        if np.any(footprint_lo[1:] < self.wall.lower[1:]) or np.any(footprint_hi[1:] > self.wall.upper[1:]):
            raise ValueError(f"socket at {position.tolist()} does not fit on the wall {self.wall.to_json()}")
        holes = position + np.array([face_x, 0.0, 0.0]) + PLUG_TIPS
        position.setflags(write=False)
        holes.setflags(write=False)
        object.__setattr__(self, "socket_position", position)
        object.__setattr__(self, "socket_boxes", boxes)
        object.__setattr__(self, "socket_solids", solids)
        object.__setattr__(self, "hole_carrier", self.wall if model.carrier < 0 else solids[model.carrier])
        object.__setattr__(self, "socket_face_x", float(position[0] + face_x))
        object.__setattr__(self, "holes", holes)

    # -- construction -------------------------------------------------------------------------
    @classmethod
    def default(cls, socket: str = "A") -> "World":
        """The thesis's setup: socket ``socket`` at the centre of the 0.8 × 0.4 m wall."""
        return cls(socket=socket)

    def with_socket_at(self, y: float, z: float) -> "World":
        """The same wall with the socket moved to (y, z) on it (metres, wall frame)."""
        return World(
            socket=self.socket,
            socket_position=np.array([self.wall.upper[0], y, z]),
            wall=self.wall,
            contact_distance=self.contact_distance,
            edge_contact=self.edge_contact,
        )

    def with_socket(self, socket: str) -> "World":
        """The same wall and socket position with another socket kind."""
        return World(socket=socket, socket_position=self.socket_position, wall=self.wall,
                     contact_distance=self.contact_distance, edge_contact=self.edge_contact)

    @property
    def contact_reach(self) -> float:
        """How far off a convex edge a tip feels it, m: ``contact_distance`` with ``edge_contact``, else 0."""
        return self.contact_distance if self.edge_contact else 0.0

    @property
    def solids(self) -> tuple[Box, ...]:
        """Every solid body: the wall, then the socket's boxes."""
        return (self.wall,) + self.socket_boxes

    def to_json(self) -> dict:
        """JSON-able description (for study configs and dataset metadata)."""
        return {
            "socket": self.socket,
            "socket_position": self.socket_position.tolist(),
            "wall": self.wall.to_json(),
            "contact_distance": self.contact_distance,
            **({"edge_contact": True} if self.edge_contact else {}),
        }

    @classmethod
    def from_json(cls, data: dict) -> "World":
        """Inverse of :meth:`to_json`."""
        return cls(
            socket=data["socket"],
            socket_position=np.asarray(data["socket_position"], dtype=float),
            wall=Box(data["wall"]["lower"], data["wall"]["upper"]),
            contact_distance=float(data["contact_distance"]),
            edge_contact=bool(data.get("edge_contact", False)),
        )

    def __eq__(self, other: object) -> bool:
        return isinstance(other, World) and self.to_json() == other.to_json()

    def __hash__(self) -> int:
        return hash(repr(self.to_json()))

    # -- queries ------------------------------------------------------------------------------
    def tips(self, positions: np.ndarray) -> np.ndarray:
        """Tip positions (N, 3 tips, 3) of plugs centred at ``positions`` (N, 3)."""
        array, _ = _as_points(positions, "positions")
        return array[:, None, :] + PLUG_TIPS[None, :, :]

    def is_free(self, positions: np.ndarray) -> np.ndarray | bool:
        """Whether no tip of a plug centred at ``positions`` (3,) or (N, 3) is strictly inside a solid."""
        array, single = _as_points(positions, "positions")
        lower, upper = self._corners("solids")
        free = _wk.free_mask(array, PLUG_TIPS, lower, upper)
        return bool(free[0]) if single else free

    def is_free_numpy(self, positions: np.ndarray) -> np.ndarray | bool:
        """NumPy twin of :meth:`is_free` (same result, whole-array operations)."""
        array, single = _as_points(positions, "positions")
        free = np.ones(len(array), dtype=bool)
        for start in range(0, len(array), _CHUNK):
            tips = array[start:start + _CHUNK, None, :] + PLUG_TIPS[None]
            blocked = np.zeros(tips.shape[:2], dtype=bool)
            for box in self.solids:
                blocked |= np.all((tips > box.lower) & (tips < box.upper), axis=2)
            free[start:start + _CHUNK] = ~blocked.any(axis=1)
        return bool(free[0]) if single else free

    def contact_feature(self, positions: np.ndarray, band: float | None = None) -> np.ndarray | int:
        """The feature code (0..31) a plug centred at ``positions`` would feel.

        Parameters
        ----------
        positions : (3,) or (N, 3) array
            Plug centres, metres, wall frame.
        band : float, optional
            Contact tolerance in metres (default ``contact_distance``); estimators pass their grid
            resolution so that a one-cell layer along every surface explains a contact.

        Returns
        -------
        int or (N,) int64 array
        """
        return self._feature(positions, "solids", band)

    def socket_contact(self, positions: np.ndarray, band: float | None = None) -> np.ndarray | bool:
        """Whether the plug touches the socket (its edges or its face): the end of the search phase."""
        feature = self._feature(positions, "socket", band)
        return feature != 0 if np.ndim(feature) else bool(feature)

    def is_connected(self, position: np.ndarray, depth_tolerance: float | None = None) -> bool:
        """Whether every tip is within ``HOLE_RADIUS`` of its hole (in y, z) at the hole face."""
        array, _ = _as_points(position, "position")
        tolerance = self.contact_distance if depth_tolerance is None else depth_tolerance
        tips = array[0] + PLUG_TIPS
        lateral = np.linalg.norm(tips[:, 1:] - self.holes[:, 1:], axis=1)
        at_face = abs(array[0, 0] - self.socket_face_x) <= tolerance
        return bool(at_face and np.all(lateral <= HOLE_RADIUS))

    def contact_feature_numpy(self, positions: np.ndarray, band: float | None = None) -> np.ndarray | int:
        """NumPy twin of :meth:`contact_feature` (same result, whole-array operations)."""
        array, single = _as_points(positions, "positions")
        band = self._check_band(band)
        codes = np.zeros(len(array), dtype=np.int64)
        codes = _wk.contact_codes_numpy(array, PLUG_TIPS, self.pieces("solids"), band, self.contact_reach)
        return int(codes[0]) if single else codes

    def _feature(self, positions: np.ndarray, which: str, band: float | None) -> np.ndarray | int:
        array, single = _as_points(positions, "positions")
        band = self._check_band(band)
        codes = _wk.contact_codes(array, PLUG_TIPS, self.pieces(which), band, self.contact_reach)
        return int(codes[0]) if single else codes

    def _check_band(self, band: float | None) -> float:
        band = self.contact_distance if band is None else float(band)
        if not (np.isfinite(band) and band > 0):
            raise ValueError(f"band must be positive, got {band}")
        return band

    def pieces(self, which: str) -> np.ndarray:
        """The exact solids as rows (P, 8) (:func:`pbdpomdp.shapes.as_row`), wall first, for "solids"
        or the "socket" alone, cached (the world is immutable)."""
        cache = self.__dict__.setdefault("_piece_cache", {})
        if which not in cache:
            solids = ((self.wall,) + self.socket_solids) if which == "solids" else self.socket_solids
            cache[which] = np.ascontiguousarray([as_row(s) for s in solids], dtype=float)
        return cache[which]

    def _corners(self, which: str) -> tuple[np.ndarray, np.ndarray]:
        """Corner arrays (B, 3) of the "solids" or the "socket" boxes, cached (the world is immutable)."""
        cache = self.__dict__.setdefault("_corner_cache", {})
        if which not in cache:
            boxes = self.solids if which == "solids" else self.socket_boxes
            cache[which] = (np.array([b.lower for b in boxes]), np.array([b.upper for b in boxes]))
        return cache[which]


def feature_probabilities(wrench: np.ndarray) -> np.ndarray:
    """Soft feature bits s (N, 5) or (5,) in [0, 1] from wrenches φ (N, 6) or (6,), N and N m.

    Bit order as :class:`ContactFeature`: surface (+F_x), edge +y (−F_y), edge −y (+F_y),
    edge +z (−F_z), edge −z (+F_z); each s = sigmoid(a (clip(f, ±6 N) − c)), zero without contact.
    """
    array, single = as_rows(wrench, 6, "wrench")
    force = np.clip(array[:, :3], -FORCE_CLIP, FORCE_CLIP)
    directed = np.stack([force[:, 0], -force[:, 1], force[:, 1], -force[:, 2], force[:, 2]], axis=1)
    soft = 1.0 / (1.0 + np.exp(-SIGMOID_SLOPE * (directed - SIGMOID_CENTRE)))
    in_contact = np.linalg.norm(array[:, :3], axis=1) >= CONTACT_FORCE
    soft *= in_contact[:, None]
    return soft[0] if single else soft


#: Half-width of the band around a threshold (‖F‖² = 1 N², clipped directed force = c) inside which
#: :func:`_single_feature_code` leaves the reading to the vector path (well above any rounding there).
_THRESHOLD_MARGIN = 1e-6


def _single_feature_code(wrench: np.ndarray) -> int | None:
    """h(φ) of ONE wrench (6,) in Python floats; None when a value lies near a threshold.

    Away from the thresholds the code cannot depend on rounding: ‖F‖ ≥ 1 ⟺ ‖F‖² ≥ 1 and
    sigmoid(a (d − c)) > 0.5 ⟺ d > c (exp(−a (d − c)) is then at least a·margin away from 1), so the
    bits equal those of :func:`feature_probabilities` exactly; within ``_THRESHOLD_MARGIN`` of one the
    caller uses the vector path (the same floats as before). Raises ValueError on NaN / inf.
    """
    values = wrench.tolist()
    for v in values:
        if not math.isfinite(v):
            raise ValueError("wrench contains NaN or inf")
    fx, fy, fz = values[0], values[1], values[2]
    square = fx * fx + fy * fy + fz * fz
    if abs(square - CONTACT_FORCE * CONTACT_FORCE) <= _THRESHOLD_MARGIN:
        return None
    if square < CONTACT_FORCE * CONTACT_FORCE:
        return 0
    code = 0
    for bit, f in ((1, fx), (2, -fy), (4, fy), (8, -fz), (16, fz)):
        gap = min(max(f, -FORCE_CLIP), FORCE_CLIP) - SIGMOID_CENTRE
        if abs(gap) <= _THRESHOLD_MARGIN:
            return None
        if gap > 0.0:
            code |= bit
    return code


def feature_from_wrench(wrench: np.ndarray) -> np.ndarray | int:
    """The feature code h(φ) (0..31) of wrench readings φ (6,) or (N, 6): soft bits above 0.5."""
    if type(wrench) is np.ndarray and wrench.shape == (6,) and wrench.dtype == np.float64:
        code = _single_feature_code(wrench)  # one reading (the simulators' per-step call): no arrays
        if code is not None:
            return code
    bits = feature_probabilities(wrench) > 0.5
    codes = (bits * (1 << np.arange(5))).sum(axis=-1).astype(np.int64)
    return int(codes) if np.ndim(codes) == 0 else codes
