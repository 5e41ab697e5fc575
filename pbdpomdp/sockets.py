"""The sockets and the plug as the authors modelled them: one description for world, filter and MuJoCo.

Each socket is a list of solids (:mod:`pbdpomdp.shapes`: boxes and convex prisms along x) in the
*socket frame* — the wall frame of docs/architecture.md moved to the socket's centre on the wall's
surface — plus the x of the face its holes are in and the solid that carries them. The kinematic
world and the filters (:class:`pbdpomdp.world.World`) query the solids rasterised into boxes at
``RESOLUTION``; the MuJoCo scene (:mod:`pbdpomdp.envs.kuka.model`) is written from the same solids
(boxes and convex meshes), the carrier cut around the holes. Nothing else describes a socket.

Sources (the authors' published models, user gpldecha on GitHub; the choices are written in
docs/architecture.md, "Socket geometry"):

* **A** — ``point-mass-filter`` PMF_3D/geometrical_shapes/socket/socket_A/create_socket_A.m: a cube
  0.01 × 0.085 × 0.085 m on the wall; a round ring of radius 0.0225 m 2 mm proud of its face (the
  MATLAB ring is a circle; here a ring of square section, 2 mm wide inside that radius and 2 mm
  high); holes of radius 0.0025 m at the plug tips' offsets.
* **B** — socket_B/create_socket_B.m and create_surface.m: socket A's cube and a disk of radius
  0.0225 m 2 mm proud, with the six facets of create_surface.m: planes along x over the cube's
  0.01 m that bound a hexagonal well in (y, z) with corners (±0.01, 0.008), (±0.02, −0.002),
  (±0.01, −0.01) m (the file's (−0.02, −0.0012) read as the mirror image of (0.02, −0.002)). The well
  goes through the cube and the disk to the wall: the holes are in the wall at the well's floor, and
  the well's sides hold the pins near the holes (the thesis's "funnel").
* **C** — the authors' C++ model (socket_three.cpp): a box 0.08 × 0.08 × 0.05 m, the holes in its
  flat front face. ``"C_mesh"`` is the mesh of the robot's URDF (models_project/objects/meshes/
  socket_three): a 0.09 × 0.09 × 0.005 m base plate with a 0.045 × 0.045 m block 0.036 m proud
  (0.04 m scaled by the URDF's 0.9 in x).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pbdpomdp.shapes import Box, Solid, convex_minus_convex, regular_polygon

__all__ = ["SocketModel", "socket_model", "SOCKET_KINDS", "SOCKET_VARIANTS", "RESOLUTION", "HEXAGON"]

SOCKET_KINDS = ("A", "B", "C")
#: Every socket :func:`socket_model` builds: the three of the thesis and the alternatives.
SOCKET_VARIANTS = SOCKET_KINDS + ("C_mesh",)
#: Strip height (m) at which the kinematic world and the filters see the non-box solids: below the
#: pins' 0.5 mm clearance and a tenth of the search filter's cell.
RESOLUTION = 0.0005

_CUBE_HALF = 0.0425  # socket A's and B's cube: 0.085 m square
_CUBE_DEPTH = 0.010
_RING_RADIUS = 0.0225  # outer radius of A's ring and of B's disk
_RING_WIDTH = 0.002
_RAISE = 0.002  # A's ring and B's disk stand 2 mm proud of the cube's face
#: Socket B's hexagonal well, counter-clockwise (y, z) corners, m (create_surface.m).
HEXAGON = np.array([[0.01, -0.01], [0.02, -0.002], [0.01, 0.008], [-0.01, 0.008], [-0.02, -0.002], [-0.01, -0.01]])


@dataclass(frozen=True, eq=False)
class SocketModel:
    """One socket in its own frame.

    Attributes
    ----------
    kind : str
    solids : tuple of Box | Prism
        The socket's solid parts, socket frame, m.
    hole_face_x : float
        x of the face the holes open in, m.
    carrier : int
        Index in ``solids`` of the box the holes are drilled into, or −1 for the wall.
    """

    kind: str
    solids: tuple[Solid, ...]
    hole_face_x: float
    carrier: int


def _square(half: float) -> np.ndarray:
    return np.array([[-half, -half], [half, -half], [half, half], [-half, half]])


def socket_model(kind: str) -> SocketModel:
    """The socket ``kind`` ("A", "B", "C" or "C_mesh") as the authors modelled it (module docstring)."""
    cube = Box([0.0, -_CUBE_HALF, -_CUBE_HALF], [_CUBE_DEPTH, _CUBE_HALF, _CUBE_HALF])
    top = _CUBE_DEPTH + _RAISE
    if kind == "A":
        ring = convex_minus_convex(regular_polygon(_RING_RADIUS), regular_polygon(_RING_RADIUS - _RING_WIDTH),
                                   _CUBE_DEPTH, top)
        return SocketModel("A", (cube, *ring), _CUBE_DEPTH, 0)
    if kind == "B":
        body = convex_minus_convex(_square(_CUBE_HALF), HEXAGON, 0.0, _CUBE_DEPTH)
        disk = convex_minus_convex(regular_polygon(_RING_RADIUS), HEXAGON, _CUBE_DEPTH, top)
        return SocketModel("B", (*body, *disk), 0.0, -1)
    if kind == "C":
        return SocketModel("C", (Box([0.0, -0.04, -0.04], [0.05, 0.04, 0.04]),), 0.05, 0)
    if kind == "C_mesh":
        plate = Box([0.0, -0.045, -0.045], [0.005, 0.045, 0.045])
        block = Box([0.005, -0.0225, -0.0225], [0.041, 0.0225, 0.0225])
        return SocketModel("C_mesh", (plate, block), 0.041, 1)
    raise ValueError(f"socket must be one of {SOCKET_VARIANTS}, got {kind!r}")
