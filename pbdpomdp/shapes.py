"""Solid shapes of the task's geometry: axis-aligned boxes and convex prisms along x.

Every solid of the wall and the sockets is a :class:`Box` or a :class:`Trapezoid` — a prism along x
whose (y, z) section is a trapezoid with horizontal top and bottom (the wall frame of
docs/architecture.md: +x out of the wall). Round parts (socket A's ring, socket B's raised disk) are
polygons of ``SECTORS`` sides (a chord error of r (1 − cos(π/64)) = 0.03 mm at r = 22.5 mm), and a
solid with a hole in it is cut into convex trapezoids by :func:`convex_minus_convex`. The same
pieces are

* written into the MuJoCo scene as they are (:mod:`pbdpomdp.envs.kuka.model`: boxes, convex meshes);
* queried exactly for the contact feature (:func:`pbdpomdp._world_kernels.contact_codes`, the
  nearest point of each piece), and rasterised by :func:`rasterise` into axis-aligned boxes at a
  sub-cell ``resolution`` (strips in z, each the exact y-extent of the pieces at the strip's middle)
  for what stops a moving plug and which positions are free (:mod:`pbdpomdp.world`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Box", "Trapezoid", "Solid", "SECTORS", "as_row", "as_rows", "regular_polygon", "convex_minus_convex", "rasterise"]

#: Sides of the polygon standing for a circle.
SECTORS = 64
_EPS = 1e-12


def as_rows(values: np.ndarray, width: int, name: str) -> tuple[np.ndarray, bool]:
    """Validate finite rows of shape (width,) or (N, width); return (N, width) float64 and whether it
    was a single one (the error names ``name``)."""
    array = np.asarray(values, dtype=float)
    single = array.ndim == 1
    if single:
        array = array[None, :]
    if array.ndim != 2 or array.shape[1] != width:
        raise ValueError(f"{name} must have shape ({width},) or (N, {width}), got {np.shape(values)}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} contains NaN or inf")
    return array, single


def _as_points(points: np.ndarray, name: str) -> tuple[np.ndarray, bool]:
    """Positions (3,) or (N, 3) as (N, 3) float64 and whether it was a single one."""
    return as_rows(points, 3, name)


@dataclass(frozen=True)
class Box:
    """An axis-aligned solid box, ``lower`` and ``upper`` corners (3,) in metres."""

    lower: np.ndarray
    upper: np.ndarray

    def __post_init__(self) -> None:
        lower = np.array(self.lower, dtype=float)
        upper = np.array(self.upper, dtype=float)
        if lower.shape != (3,) or upper.shape != (3,):
            raise ValueError(f"Box corners must have shape (3,), got {lower.shape} and {upper.shape}")
        if not (np.all(np.isfinite(lower)) and np.all(np.isfinite(upper))):
            raise ValueError("Box corners must be finite")
        if np.any(upper <= lower):
            raise ValueError(f"Box upper {upper} must exceed lower {lower} on every axis")
        lower.setflags(write=False)
        upper.setflags(write=False)
        object.__setattr__(self, "lower", lower)
        object.__setattr__(self, "upper", upper)

    @property
    def size(self) -> np.ndarray:
        """Edge lengths (3,), metres."""
        return self.upper - self.lower

    @property
    def centre(self) -> np.ndarray:
        """Centre (3,), metres."""
        return 0.5 * (self.lower + self.upper)

    def contains(self, points: np.ndarray) -> np.ndarray | bool:
        """Whether points (3,) or (N, 3) lie in the closed box."""
        array, single = _as_points(points, "points")
        inside = np.all((array >= self.lower) & (array <= self.upper), axis=1)
        return bool(inside[0]) if single else inside

    def translated(self, offset: np.ndarray) -> "Box":
        """The same box moved by ``offset`` (3,)."""
        return Box(self.lower + offset, self.upper + offset)

    def to_json(self) -> dict:
        return {"lower": self.lower.tolist(), "upper": self.upper.tolist()}

    def __eq__(self, other: object) -> bool:
        return (
            isinstance(other, Box)
            and np.array_equal(self.lower, other.lower)
            and np.array_equal(self.upper, other.upper)
        )

    def __hash__(self) -> int:
        return hash((tuple(self.lower), tuple(self.upper)))



def _check_outline(outline: np.ndarray) -> np.ndarray:
    array = np.array(outline, dtype=float)
    if array.ndim != 2 or array.shape[1] != 2 or len(array) < 3:
        raise ValueError(f"outline must have shape (n >= 3, 2), got {np.shape(outline)}")
    if not np.all(np.isfinite(array)):
        raise ValueError("outline must be finite")
    edges = np.roll(array, -1, axis=0) - array
    turns = edges[:, 0] * np.roll(edges, -1, axis=0)[:, 1] - edges[:, 1] * np.roll(edges, -1, axis=0)[:, 0]
    if np.any(turns < -1e-15) or np.sum(turns) <= 0:
        raise ValueError("outline must be a convex polygon listed counter-clockwise in (y, z)")
    return array


@dataclass(frozen=True, eq=False)
class Trapezoid:
    """A solid prism along x whose (y, z) section is a trapezoid with horizontal top and bottom.

    x ∈ [``x0``, ``x1``], z ∈ [``za``, ``zb``]; at height z its y-extent runs linearly from
    [``yl_a``, ``yu_a``] at za to [``yl_b``, ``yu_b``] at zb (m). A triangle has yl = yu at one end;
    a box has both sides vertical. Every piece :func:`convex_minus_convex` makes is one of these.
    """

    x0: float
    x1: float
    za: float
    zb: float
    yl_a: float
    yl_b: float
    yu_a: float
    yu_b: float

    def __post_init__(self) -> None:
        values = [float(getattr(self, name)) for name in self.__dataclass_fields__]
        if not all(math.isfinite(v) for v in values):
            raise ValueError("Trapezoid values must be finite")
        x0, x1, za, zb, yl_a, yl_b, yu_a, yu_b = values
        if not (x1 > x0 and zb > za and yu_a >= yl_a and yu_b >= yl_b and (yu_a > yl_a or yu_b > yl_b)):
            raise ValueError(f"Trapezoid needs x0 < x1, za < zb and a non-empty section, got {values}")
        for name, v in zip(self.__dataclass_fields__, values):
            object.__setattr__(self, name, v)

    @property
    def row(self) -> np.ndarray:
        """(8,) [x0, x1, za, zb, yl_a, yl_b, yu_a, yu_b]: the kernels' encoding (world's ``pieces``)."""
        return np.array([self.x0, self.x1, self.za, self.zb, self.yl_a, self.yl_b, self.yu_a, self.yu_b])

    @property
    def outline(self) -> np.ndarray:
        """The section's corners (3 or 4, 2) in (y, z), counter-clockwise."""
        corners = [(self.yl_a, self.za), (self.yu_a, self.za), (self.yu_b, self.zb), (self.yl_b, self.zb)]
        unique = [c for i, c in enumerate(corners) if all(abs(c[0] - d[0]) > 1e-12 for d in corners[:i]
                                                          if abs(c[1] - d[1]) <= 1e-12)]
        return np.array(unique)

    @property
    def bounds(self) -> Box:
        """The axis-aligned bounding box."""
        return Box([self.x0, min(self.yl_a, self.yl_b), self.za], [self.x1, max(self.yu_a, self.yu_b), self.zb])

    @property
    def is_box(self) -> bool:
        """Whether both sides are vertical (then :attr:`bounds` is the solid)."""
        return self.yl_a == self.yl_b and self.yu_a == self.yu_b

    def translated(self, offset: np.ndarray) -> "Trapezoid":
        """The same solid moved by ``offset`` (3,)."""
        dx, dy, dz = (float(v) for v in np.asarray(offset, dtype=float))
        return Trapezoid(self.x0 + dx, self.x1 + dx, self.za + dz, self.zb + dz,
                         self.yl_a + dy, self.yl_b + dy, self.yu_a + dy, self.yu_b + dy)

    def y_span(self, z: float) -> tuple[float, float] | None:
        """The y-interval (lo, hi) of the section at height ``z``, or None outside [za, zb]."""
        if not (self.za <= z <= self.zb):
            return None
        t = (z - self.za) / (self.zb - self.za)
        return self.yl_a + (self.yl_b - self.yl_a) * t, self.yu_a + (self.yu_b - self.yu_a) * t

    def contains(self, points: np.ndarray) -> np.ndarray:
        """(N,) bool: points (N, 3) inside the closed solid."""
        array = np.atleast_2d(np.asarray(points, dtype=float))
        x, y, z = array[:, 0], array[:, 1], array[:, 2]
        t = (z - self.za) / (self.zb - self.za)
        lo = self.yl_a + (self.yl_b - self.yl_a) * t
        hi = self.yu_a + (self.yu_b - self.yu_a) * t
        return (x >= self.x0) & (x <= self.x1) & (t >= 0) & (t <= 1) & (y >= lo) & (y <= hi)

    def vertices(self) -> np.ndarray:
        """The solid's corners (2n, 3): the section at x0, then at x1 (a convex mesh for MuJoCo)."""
        outline = self.outline
        n = len(outline)
        return np.column_stack([np.r_[np.full(n, self.x0), np.full(n, self.x1)], np.tile(outline, (2, 1))])


#: A solid of the geometry: an axis-aligned box or a trapezoidal prism along x.
Solid = Box | Trapezoid


def as_row(solid: Solid) -> np.ndarray:
    """The kernels' (8,) encoding of a box or trapezoid (:attr:`Trapezoid.row`)."""
    if isinstance(solid, Box):
        (x0, y0, z0), (x1, y1, z1) = solid.lower, solid.upper
        return np.array([x0, x1, z0, z1, y0, y0, y1, y1], dtype=float)
    return solid.row


def regular_polygon(radius: float, sides: int = SECTORS, centre=(0.0, 0.0)) -> np.ndarray:
    """Counter-clockwise vertices (sides, 2) of a regular polygon inscribed in a circle, (y, z) m."""
    angles = 2 * np.pi * np.arange(sides) / sides
    return np.column_stack([centre[0] + radius * np.cos(angles), centre[1] + radius * np.sin(angles)])


def _chain_y(outline: np.ndarray, z: float, side: int) -> float:
    """The y where the horizontal line at ``z`` meets the convex ``outline``'s left (side < 0) or right
    boundary (the outermost point on an edge that lies along the line)."""
    ys = []
    for (y0, z0), (y1, z1) in zip(outline, np.roll(outline, -1, axis=0)):
        if min(z0, z1) - _EPS <= z <= max(z0, z1) + _EPS:
            ys += [y0, y1] if abs(z1 - z0) < _EPS else [y0 + (y1 - y0) * (z - z0) / (z1 - z0)]
    return min(ys) if side < 0 else max(ys)


def convex_minus_convex(outer: np.ndarray, inner: np.ndarray | None, x0: float, x1: float) -> list[Solid]:
    """Convex pieces of (convex polygon ``outer`` minus convex polygon ``inner``) extruded over [x0, x1].

    Trapezoidal decomposition: horizontal cuts through every vertex of both polygons; between two
    cuts each side of the hole is bounded by two straight segments, i.e. a convex trapezoid.
    Rectangular pieces come out as :class:`Box`. ``inner`` must lie strictly inside ``outer``.
    """
    outer = _check_outline(outer)
    inner = None if inner is None else _check_outline(inner)
    levels = set(outer[:, 1].tolist())
    if inner is not None:
        levels |= set(inner[:, 1].tolist())
    levels = sorted(levels)
    pieces: list[Solid] = []
    for za, zb in zip(levels[:-1], levels[1:]):
        if zb - za < 1e-12:
            continue
        mid = 0.5 * (za + zb)
        hole = inner is not None and inner[:, 1].min() < mid < inner[:, 1].max()
        if not hole:
            spans = [((_chain_y(outer, za, -1), _chain_y(outer, zb, -1)), (_chain_y(outer, za, 1), _chain_y(outer, zb, 1)))]
        else:
            spans = [((_chain_y(outer, za, -1), _chain_y(outer, zb, -1)), (_chain_y(inner, za, -1), _chain_y(inner, zb, -1))),
                     ((_chain_y(inner, za, 1), _chain_y(inner, zb, 1)), (_chain_y(outer, za, 1), _chain_y(outer, zb, 1)))]
        for (left_a, left_b), (right_a, right_b) in spans:
            piece = Trapezoid(x0, x1, za, zb, left_a, left_b, right_a, right_b)
            pieces.append(piece.bounds if piece.is_box else piece)
    return pieces


def rasterise(solids: list[Solid], resolution: float) -> list[Box]:
    """Axis-aligned boxes whose union stands for ``solids`` at ``resolution`` m.

    Boxes stay as they are. The trapezoids are grouped by their x interval; each group's z range is cut
    into equal strips no taller than ``resolution`` (the range's ends exact), and in each strip the
    union of the prisms' y-extents at the strip's middle becomes boxes; strips with the same
    intervals as the one below are merged. A surface is thus placed within ``resolution`` / 2 times
    its slope of the true one.
    """
    if not (math.isfinite(resolution) and resolution > 0):
        raise ValueError(f"resolution must be positive, got {resolution}")
    boxes = [s for s in solids if isinstance(s, Box)]
    groups: dict[tuple[float, float], list[Trapezoid]] = {}
    for s in solids:
        if isinstance(s, Trapezoid):
            groups.setdefault((s.x0, s.x1), []).append(s)
    for (x0, x1), prisms in sorted(groups.items()):
        z_lo = min(p.za for p in prisms)
        z_hi = max(p.zb for p in prisms)
        count = max(1, math.ceil((z_hi - z_lo) / resolution - 1e-9))
        edges = np.linspace(z_lo, z_hi, count + 1)
        rows: list[list] = []  # [z_a, z_b, intervals]
        for za, zb in zip(edges[:-1], edges[1:]):
            mid = 0.5 * (za + zb)
            spans = sorted(span for p in prisms if (span := p.y_span(mid)) is not None)
            merged: list[list[float]] = []
            for lo, hi in spans:
                if merged and lo <= merged[-1][1] + 1e-12:
                    merged[-1][1] = max(merged[-1][1], hi)
                else:
                    merged.append([lo, hi])
            intervals = [tuple(m) for m in merged if m[1] - m[0] > 1e-12]
            if rows and rows[-1][2] == intervals:
                rows[-1][1] = zb
            else:
                rows.append([za, zb, intervals])
        for za, zb, intervals in rows:
            boxes += [Box([x0, lo, za], [x1, hi, zb]) for lo, hi in intervals]
    return boxes
