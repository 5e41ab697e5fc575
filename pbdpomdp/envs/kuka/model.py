"""MJCF of the KUKA LWR4 with a wrist F/T sensor and plug, facing a wall with socket A, B or C.

The model is generated from Python from the solids of :class:`pbdpomdp.world.World`, i.e. the one
description of each socket in :mod:`pbdpomdp.sockets` (the authors' dimensions): boxes as box geoms,
convex prisms (socket A's round ring, socket B's hexagonal well and disk) as convex meshes, and the
box that carries the holes (socket A's and C's body, for socket B the wall) cut around three square
holes of half-width ``HOLE_RADIUS`` so that the pins can physically enter. The MJCF world frame *is* the wall
frame of docs/architecture.md ("Frames, units, encodings"): origin on the wall's front surface at the
wall centre, +x out of the wall, +y left, +z up; gravity along −z.

Arm (§4.5.1, Fig. 4.11): seven revolute joints on the LWR4's standard Denavit-Hartenberg parameters,
frame i relative to frame i−1 being T_i = Rot_z(q_i) · Trans_z(d_i) · Rot_x(α_i) with

    d = (0.3105, 0, 0.40, 0, 0.39, 0, 0.078) m,   α = (π/2, −π/2, −π/2, π/2, π/2, −π/2, 0),

capsule links with masses (2.7, 2.7, 2.5, 2.5, 1.7, 1.8, 0.3) kg and solid-cylinder inertias, joint
limits ±170° (A1, A3, A5, A7) and ±120° (A2, A4, A6), torque limits (176, 176, 100, 100, 100, 38, 38)
N m (motor actuators with clamped controls), reflected rotor inertia as joint armature and viscous
joint damping. The flange carries the force/torque sensor (MuJoCo ``force`` and ``torque`` sensors on
the site ``ft_sensor``), the plug holder and the plug, whose frame (site ``plug``) is the plug centre of
docs/architecture.md ("Frames, units, encodings"): the pin tips lie at ``PLUG_TIPS`` from it and the
pins extend along +x behind the tips.
At the reference orientation R = I the plug frame is aligned with the wall frame.

Hand-held mode (the simulated teachers, issue 7 item 4): the same sensor, holder and plug on a free
"hand" body instead of the arm; the environment drives it with a Cartesian force law.

Contacts: margin = gap = 0 on every colliding geom (MuJoCo 4 changed the margin/gap semantics;
the pins and holes must not touch before they touch), elliptic friction cones, ``implicitfast``
integration at 1 ms.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import mujoco
import numpy as np

from pbdpomdp.world import HOLE_RADIUS, PLUG_TIPS, Box, World

__all__ = [
    "DH_D",
    "DH_ALPHA",
    "JOINT_LIMITS",
    "TORQUE_LIMITS",
    "LINK_MASSES",
    "ModelConfig",
    "build_mjcf",
    "load_model",
    "hole_face_boxes",
    "static_xml",
]

#: Standard DH offsets d_i (m) and twists α_i (rad) of the LWR4 (§4.5.1).
DH_D = (0.3105, 0.0, 0.40, 0.0, 0.39, 0.0, 0.078)
DH_ALPHA = (math.pi / 2, -math.pi / 2, -math.pi / 2, math.pi / 2, math.pi / 2, -math.pi / 2, 0.0)
#: Joint limits (rad): ±170° for A1, A3, A5, A7 and ±120° for A2, A4, A6.
JOINT_LIMITS = tuple(math.radians(v) for v in (170, 120, 170, 120, 170, 120, 170))
#: Joint torque limits (N m).
TORQUE_LIMITS = (176.0, 176.0, 100.0, 100.0, 100.0, 38.0, 38.0)
#: Link masses (kg), after published LWR4 identification (about 16 kg in all).
LINK_MASSES = (2.7, 2.7, 2.5, 2.5, 1.7, 1.8, 0.3)
_LINK_RADII = (0.060, 0.060, 0.060, 0.055, 0.055, 0.050, 0.040)
_ARMATURE = (0.30, 0.30, 0.20, 0.20, 0.10, 0.05, 0.05)  # kg m², reflected rotor inertia
_DAMPING = (0.5, 0.5, 0.3, 0.3, 0.2, 0.1, 0.1)  # N m s / rad
_BASE_HEIGHT = 0.11  # m, fixed base below joint A1's link

# Tool stack along the plug's +x axis from the pin tips (m).
_SENSOR_HALF = 0.011  # ATI Nano25: 21.6 mm tall; the sensing plane sits at its middle
_HOLDER_LENGTH = 0.180  # the authors' holder: a cylinder 0.18 m long, radius 0.015 m
_HOLDER_RADIUS = 0.015
_HOUSING_LENGTH = 0.035  # the plug's body, 3.5 cm along the pins, 4.0 cm wide (y), 2.0 cm high (z)
_HOUSING_HALF_Y = 0.020
_HOUSING_HALF_Z = 0.010

# Contact classes: the plug collides with the wall/socket; the arm's links collide with the wall only.
_STATIC = 'contype="1" conaffinity="3"'
_PLUG = 'contype="1" conaffinity="1"'
_ARM = 'contype="2" conaffinity="0"'
_VISUAL = 'contype="0" conaffinity="0" group="1"'


@dataclass(frozen=True)
class ModelConfig:
    """Physical parameters of the generated model.

    Parameters
    ----------
    pin_radius : float
        Radius of the three cylindrical pins, m (Type J: 4 mm diameter). The clearance in a hole is
        ``HOLE_RADIUS - pin_radius`` (0.5 mm by default).
    pin_length : float
        Pin length, m.
    hole_depth : float
        Depth of the holes below the hole face, m (limited by how proud the socket is).
    friction : float
        Sliding friction coefficient plug/wall and plug/socket.
    base_offset : (3,) tuple
        Position of the robot's base (the floor of link A1) relative to the socket centre
        ``world.socket_position``, m: the robot stands 0.8 m in front of the socket, 0.5 m below it,
        wherever the socket is on the wall, so the connection phase runs in a comfortable elbow-up
        posture (the plug reaches x ∈ [0, 0.2] m, y, z within ±0.3 m, ±0.15 m of the socket).
    base_yaw : float
        Rotation of the base about +z, rad (0: the arm bends toward −x, i.e. toward the wall).
    timestep : float
        Physics time step, s (the 1 kHz torque loop).
    contact_solref : tuple
        (time constant s, damping ratio) of the plug's contacts; the time constant must be ≥ 2 timesteps.
    contact_solimp : tuple, optional
        MuJoCo impedance (d_min, d_max, width m) of the contacts. MuJoCo's soft contacts are
        mass-normalised, so the heavy arm (about 13 kg at the tip) needs a softer setting than the
        hand for the same compliance: default (0.1, 0.9, 0.001) on the arm, (0.45, 0.9, 0.0005) in
        hand-held mode, i.e. about 0.1 mm of penetration at 3 N. Stiffer contacts make the pins
        chatter while sliding with friction (sub-micron penetration is lost to the step's motion).
    hand_mass : float
        Mass of the teacher's hand body in hand-held mode (behind the sensor, so it is not sensed), kg.
    pin_tip : {"flat", "round"}
        The pins' ends: flat cylinders (default), or rounded — hemispherical ends of the pin's radius
        (capsules), as the pins of real plugs are rounded or chamfered. The clearance in the hole is
        the same; a rounded end pressed onto a hole it is partly over rests on the hole's rim and the
        rim's slope pushes it toward the hole's axis (a flat end drops only when its whole face is
        over the hole, within the 0.5 mm clearance of the axis).
    """

    pin_radius: float = 0.0020
    pin_length: float = 0.017
    hole_depth: float = 0.010
    friction: float = 0.2
    base_offset: tuple[float, float, float] = (0.80, 0.0, -0.50)
    base_yaw: float = 0.0
    timestep: float = 0.001
    contact_solref: tuple[float, float] = (0.02, 1.0)
    contact_solimp: tuple[float, float, float] | None = None
    hand_mass: float = 1.0
    pin_tip: str = "flat"

    def __post_init__(self) -> None:
        if self.pin_tip not in ("flat", "round"):
            raise ValueError(f"ModelConfig.pin_tip must be 'flat' or 'round', got {self.pin_tip!r}")
        for name in ("pin_radius", "pin_length", "hole_depth", "friction", "timestep", "hand_mass"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"ModelConfig.{name} must be positive and finite, got {value!r}")
        if self.pin_radius >= HOLE_RADIUS:
            raise ValueError(
                f"ModelConfig.pin_radius ({self.pin_radius}) must be below HOLE_RADIUS ({HOLE_RADIUS})")
        if self.hole_depth >= self.pin_length:
            raise ValueError(f"ModelConfig.hole_depth ({self.hole_depth}) must be below pin_length")
        if len(self.base_offset) != 3 or not np.all(np.isfinite(self.base_offset)):
            raise ValueError(f"ModelConfig.base_offset must be 3 finite numbers, got {self.base_offset!r}")
        if len(self.contact_solref) != 2 or self.contact_solref[0] < 2 * self.timestep:
            raise ValueError(
                f"ModelConfig.contact_solref time constant must be >= 2 timesteps, got {self.contact_solref!r}")

    def solimp(self, mode: str) -> tuple[float, float, float]:
        """The contact impedance used for ``mode`` ("arm" or "handheld")."""
        if self.contact_solimp is not None:
            return tuple(self.contact_solimp)
        return (0.1, 0.9, 0.001) if mode == "arm" else (0.45, 0.9, 0.0005)

    @property
    def clearance(self) -> float:
        """Radial clearance of a pin in its hole, m."""
        return HOLE_RADIUS - self.pin_radius


# --------------------------------------------------------------------------------------------------
# small XML helpers
def _f(values) -> str:
    return " ".join(f"{float(v):.6g}" for v in np.atleast_1d(values))


def _quat_x(angle: float) -> np.ndarray:
    return np.array([math.cos(angle / 2), math.sin(angle / 2), 0.0, 0.0])


def _box(name: str, lower, upper, cls: str, rgba: str, extra: str = "") -> str:
    lower, upper = np.asarray(lower, float), np.asarray(upper, float)
    return (f'<geom name="{name}" type="box" pos="{_f((lower + upper) / 2)}" size="{_f((upper - lower) / 2)}" '
            f'{cls} rgba="{rgba}" {extra}/>')


def _camera(name: str, pos, target) -> str:
    """A fixed camera at ``pos`` looking at ``target`` (world frame), z up."""
    pos, target = np.asarray(pos, float), np.asarray(target, float)
    forward = (target - pos) / np.linalg.norm(target - pos)
    x_axis = np.cross(forward, [0.0, 0.0, 1.0])
    x_axis /= np.linalg.norm(x_axis)
    y_axis = np.cross(x_axis, forward)
    return f'<camera name="{name}" pos="{_f(pos)}" xyaxes="{_f(x_axis)} {_f(y_axis)}" fovy="45"/>'


def _cylinder_inertia(mass: float, radius: float, length: float, axis: int) -> np.ndarray:
    axial = 0.5 * mass * radius**2
    transverse = mass * (3 * radius**2 + length**2) / 12.0
    inertia = np.full(3, transverse)
    inertia[axis] = axial
    return inertia


# --------------------------------------------------------------------------------------------------
# socket geometry
def _rectangles_around(lo: np.ndarray, hi: np.ndarray, holes: list[tuple[np.ndarray, np.ndarray]]):
    """Decompose the rectangle [lo, hi] (y, z) minus axis-aligned hole rectangles into rectangles.

    A grid over every rectangle edge; solid cells merged along y per row, then identical spans merged
    along z. Returns a list of (lo (2,), hi (2,)).
    """
    ys = sorted({lo[0], hi[0], *[h[0][0] for h in holes], *[h[1][0] for h in holes]})
    zs = sorted({lo[1], hi[1], *[h[0][1] for h in holes], *[h[1][1] for h in holes]})
    ys = [y for y in ys if lo[0] <= y <= hi[0]]
    zs = [z for z in zs if lo[1] <= z <= hi[1]]

    def solid(yc: float, zc: float) -> bool:
        return not any(h[0][0] < yc < h[1][0] and h[0][1] < zc < h[1][1] for h in holes)

    rows = []  # (z0, z1, [(y0, y1), ...])
    for z0, z1 in zip(zs[:-1], zs[1:]):
        spans, start = [], None
        for y0, y1 in zip(ys[:-1], ys[1:]):
            if solid(0.5 * (y0 + y1), 0.5 * (z0 + z1)):
                start = y0 if start is None else start
                end = y1
            elif start is not None:
                spans.append((start, end))
                start = None
        if start is not None:
            spans.append((start, end))
        rows.append([z0, z1, spans])
    merged = []
    for row in rows:
        if merged and merged[-1][2] == row[2] and math.isclose(merged[-1][1], row[0]):
            merged[-1][1] = row[1]
        else:
            merged.append(row)
    return [(np.array([y0, z0]), np.array([y1, z1])) for z0, z1, spans in merged for y0, y1 in spans]


def hole_face_boxes(world: World, hole_depth: float) -> tuple[list[tuple[np.ndarray, np.ndarray]], np.ndarray]:
    """Solid boxes replacing the socket box that carries the hole face, with the holes cut out.

    Parameters
    ----------
    world : World
    hole_depth : float
        Depth of the holes below ``world.socket_face_x``, m (clipped to the socket's body).

    Returns
    -------
    boxes : list of (lower (3,), upper (3,))
        The cut body: a slab of ``hole_depth`` around three square holes of half-width
        ``HOLE_RADIUS`` centred on ``world.holes``, plus the solid remainder behind it.
    hole_bottoms : (3,) array
        x of each hole's bottom, m.
    """
    face_x = world.socket_face_x
    body = _hole_body(world)
    depth = min(hole_depth, face_x - body.lower[0])
    slab_x0 = face_x - depth
    holes = [(h[1:] - HOLE_RADIUS, h[1:] + HOLE_RADIUS) for h in world.holes]
    boxes = []
    for lo, hi in _rectangles_around(body.lower[1:], body.upper[1:], holes):
        boxes.append((np.r_[slab_x0, lo], np.r_[face_x, hi]))
    if slab_x0 - body.lower[0] > 1e-9:
        boxes.append((body.lower.copy(), np.r_[slab_x0, body.upper[1:]]))
    return boxes, np.full(3, slab_x0)


def _hole_body(world: World) -> Box:
    """The box the holes are drilled into (socket A's and C's body; socket B's is the wall)."""
    body = world.hole_carrier
    if not (math.isclose(body.upper[0], world.socket_face_x) and np.all(
            (world.holes[:, 1:] > body.lower[1:]) & (world.holes[:, 1:] < body.upper[1:]))):
        raise ValueError(f"world: the hole carrier does not hold the hole face at x = {world.socket_face_x}")
    return body


def static_xml(world: World, config: ModelConfig, cut_holes: bool = True) -> tuple[str, str]:
    """(mesh assets, geoms) of the wall and the socket, written from ``world``'s solids as they are:
    boxes as boxes, prisms as convex meshes, the hole carrier cut around the holes (solid when not
    ``cut_holes``: the kinematic world has no holes, its plug connects on the face)."""
    white, wood = "0.92 0.92 0.88 1", "0.72 0.55 0.36 1"
    carrier = _hole_body(world)
    wall_cut = carrier is world.wall and cut_holes
    lines, assets = [], []
    if not wall_cut:
        lines.append(_box("wall", world.wall.lower, world.wall.upper, _STATIC, wood))
    face_boxes, _ = hole_face_boxes(world, config.hole_depth) if cut_holes else ([], None)
    if not cut_holes and carrier is not world.wall:
        face_boxes = [(carrier.lower, carrier.upper)]
    for i, (lo, hi) in enumerate(face_boxes):
        name = f"wall_part{i}" if wall_cut else f"socket_face{i}"
        lines.append(_box(name, lo, hi, _STATIC, wood if wall_cut else white, "" if wall_cut else 'class="socket"'))
    for i, solid in enumerate(world.socket_solids):
        if solid is carrier:
            continue
        if isinstance(solid, Box):
            lines.append(_box(f"socket_part{i}", solid.lower, solid.upper, _STATIC, white, 'class="socket"'))
            continue
        assets.append(f'<mesh name="socket_mesh{i}" vertex="{_f(solid.vertices().ravel())}"/>')
        lines.append(f'<geom name="socket_part{i}" type="mesh" mesh="socket_mesh{i}" {_STATIC} '
                     f'class="socket" rgba="{white}"/>')
    return "\n    ".join(assets), "\n      ".join(lines)


# --------------------------------------------------------------------------------------------------
# tool: sensor -> holder -> plug, in the plug frame (x along the pins, away from the tips)
def _tool_xml(config: ModelConfig) -> str:
    pin_x = config.pin_length
    housing_x = pin_x + _HOUSING_LENGTH
    holder_x = housing_x + _HOLDER_LENGTH
    sensor_x = holder_x + _SENSOR_HALF
    pins = []
    for i, tip in enumerate(PLUG_TIPS):
        if config.pin_tip == "round":
            # a capsule whose front cap's pole is the tip (the caps reach pin_radius beyond fromto)
            r = config.pin_radius
            p0, p1 = tip + [r, 0, 0], tip + [pin_x - r, 0, 0]
            pins.append(
                f'<geom name="pin{i}" type="capsule" fromto="{_f(p0)} {_f(p1)}" size="{r}" {_PLUG} '
                f'class="plug" rgba="0.85 0.7 0.2 1" mass="0.004"/>')
            continue
        pos = tip + [0.5 * pin_x, 0, 0]
        pins.append(
            f'<geom name="pin{i}" type="cylinder" pos="{_f(pos)}" zaxis="1 0 0" '
            f'size="{config.pin_radius} {0.5 * pin_x}" {_PLUG} class="plug" rgba="0.85 0.7 0.2 1" mass="0.004"/>')
    housing_centre_z = 0.5 * (PLUG_TIPS[:, 2].max() + PLUG_TIPS[:, 2].min())
    return f"""
        <site name="plug" pos="0 0 0" size="0.003" rgba="1 0 0 1" group="2"/>
        {''.join(pins)}
        <geom name="housing" type="box" pos="{_f([pin_x + 0.5 * _HOUSING_LENGTH, 0, housing_centre_z])}"
              size="{_f([0.5 * _HOUSING_LENGTH, _HOUSING_HALF_Y, _HOUSING_HALF_Z])}" {_PLUG} class="plug"
              rgba="0.15 0.15 0.15 1" mass="0.05"/>
        <geom name="holder" type="cylinder" pos="{_f([housing_x + 0.5 * _HOLDER_LENGTH, 0, 0])}" zaxis="1 0 0"
              size="{_HOLDER_RADIUS} {0.5 * _HOLDER_LENGTH}" {_PLUG} class="plug" rgba="0.2 0.35 0.8 1" mass="0.15"/>
        <geom name="sensor_tool_half" type="cylinder" pos="{_f([holder_x + 0.5 * _SENSOR_HALF, 0, 0])}"
              zaxis="1 0 0" size="0.0125 {0.5 * _SENSOR_HALF}" {_VISUAL} rgba="0.7 0.7 0.7 1" mass="0.03"/>
        <site name="ft_sensor" pos="{_f([sensor_x, 0, 0])}" size="0.004" rgba="0 1 0 1" group="2"/>"""


def tool_length(config: ModelConfig) -> float:
    """Distance from the pin tips to the sensing plane of the F/T sensor, m."""
    return config.pin_length + _HOUSING_LENGTH + _HOLDER_LENGTH + _SENSOR_HALF


# --------------------------------------------------------------------------------------------------
def _arm_xml(config: ModelConfig) -> str:
    """The LWR4 chain (bodies link1..link7) with the tool on the flange."""
    # Physical extent of each link's capsule in its own body frame (before its joint's rotation):
    # DH link i is moved by joint i; links 2, 4, 6 (d = 0) carry the first half of the next segment.
    segments = {
        1: ((0, 0, _BASE_HEIGHT), (0, 0, DH_D[0])),
        2: ((0, 0, 0), (0, DH_D[2] / 2, 0)),  # upper arm lies along +y of link 2's frame
        3: ((0, 0, DH_D[2] / 2), (0, 0, DH_D[2])),
        4: ((0, 0, 0), (0, -DH_D[4] / 2, 0)),  # forearm along −y of link 4's frame
        5: ((0, 0, DH_D[4] / 2), (0, 0, DH_D[4])),
        6: ((0, 0, -0.03), (0, 0, 0.03)),  # wrist housing around joint A6
        7: ((0, 0, 0), (0, 0, DH_D[6] - _SENSOR_HALF)),
    }
    xml, close = [], []
    for i in range(1, 8):
        if i == 1:
            pos, quat = np.zeros(3), np.array([1.0, 0, 0, 0])
        else:
            pos, quat = np.array([0, 0, DH_D[i - 2]]), _quat_x(DH_ALPHA[i - 2])
        p0, p1 = np.array(segments[i][0], float), np.array(segments[i][1], float)
        length = float(np.linalg.norm(p1 - p0))
        axis = int(np.argmax(np.abs(p1 - p0)))
        mass = LINK_MASSES[i - 1]
        radius = _LINK_RADII[i - 1]
        inertia = _cylinder_inertia(mass, radius, max(length, 2 * radius), axis)
        limit = math.degrees(JOINT_LIMITS[i - 1])
        xml.append(f"""
      <body name="link{i}" pos="{_f(pos)}" quat="{_f(quat)}">
        <inertial pos="{_f((p0 + p1) / 2)}" mass="{mass}" diaginertia="{_f(inertia)}"/>
        <joint name="A{i}" type="hinge" axis="0 0 1" range="{-limit:.4f} {limit:.4f}" limited="true"
               armature="{_ARMATURE[i - 1]}" damping="{_DAMPING[i - 1]}"/>
        <geom name="link{i}_geom" type="capsule" fromto="{_f(p0)} {_f(p1)}" size="{radius}" {_ARM}
              rgba="{'0.95 0.55 0.1 1' if i % 2 else '0.9 0.9 0.9 1'}" mass="0"/>""")
        close.append("      </body>")
    # flange (frame 7): sensor's robot half on link 7; the tool body from the sensing plane on.
    # Plug frame in flange coordinates: x = −z7 (pins point along +z7), y = y7, z = x7 : Ry(+90°).
    flange_to_plug = DH_D[6] - _SENSOR_HALF + tool_length(config)
    xml.append(f"""
        <geom name="sensor_robot_half" type="cylinder" pos="0 0 {DH_D[6] - 0.5 * _SENSOR_HALF}"
              size="0.0125 {0.5 * _SENSOR_HALF}" {_VISUAL} rgba="0.7 0.7 0.7 1" mass="0"/>
        <body name="tool" pos="0 0 {flange_to_plug:.6g}" quat="{_f([math.sqrt(0.5), 0, math.sqrt(0.5), 0])}">
          {_tool_xml(config)}
        </body>""")
    return "".join(xml) + "\n" + "\n".join(reversed(close))


def _hand_xml(config: ModelConfig) -> str:
    """A free "hand" body holding the sensor, holder and plug (the simulated teacher's hand)."""
    length = tool_length(config)
    return f"""
    <body name="hand" pos="0.1 0 0">
      <freejoint name="hand_free"/>
      <inertial pos="{length + 0.03:.6g} 0 0" mass="{config.hand_mass}" diaginertia="0.004 0.004 0.004"/>
      <geom name="handle" type="capsule" fromto="{length:.6g} 0 0 {length + 0.09:.6g} 0 0" size="0.018"
            {_VISUAL} rgba="0.85 0.65 0.5 1" mass="0"/>
      <body name="tool" pos="0 0 0">
        {_tool_xml(config)}
      </body>
    </body>"""


def build_mjcf(world: World | str = "A", mode: Literal["arm", "handheld"] = "arm",
               config: ModelConfig | None = None) -> str:
    """The MJCF (XML string) of the robot or the hand-held plug in front of ``world``.

    Parameters
    ----------
    world : World or {"A", "B", "C"}
        The wall and socket (a socket name means ``World.default(name)``).
    mode : {"arm", "handheld"}
        The LWR4 holding the plug, or a free hand-held plug (teachers).
    config : ModelConfig, optional

    Returns
    -------
    str
        MJCF XML; load it with :func:`load_model`.

    Raises
    ------
    ValueError
        Unknown socket name or mode.
    """
    world = _as_world(world)
    if mode not in ("arm", "handheld"):
        raise ValueError(f"mode must be 'arm' or 'handheld', got {mode!r}")
    config = config or ModelConfig()
    wall = world.wall
    base = np.asarray(world.socket_position, float) + np.asarray(config.base_offset, float)
    yaw = config.base_yaw
    floor_z = wall.lower[2] - 0.3 if mode == "handheld" else base[2]
    if mode == "arm":
        robot = f"""
    <body name="base" pos="{_f(base)}" quat="{_f([math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)])}">
      <geom name="base_geom" type="cylinder" pos="0 0 {_BASE_HEIGHT / 2}" size="0.08 {_BASE_HEIGHT / 2}"
            {_VISUAL} rgba="0.95 0.55 0.1 1"/>
      {_arm_xml(config)}
    </body>"""
        actuators = "\n    ".join(
            f'<motor name="tau{i + 1}" joint="A{i + 1}" gear="1" ctrllimited="true" '
            f'ctrlrange="{-TORQUE_LIMITS[i]} {TORQUE_LIMITS[i]}"/>' for i in range(7))
        sensors_joint = "\n    ".join(f'<jointpos name="q{i + 1}" joint="A{i + 1}"/>' for i in range(7))
    else:
        robot = _hand_xml(config)
        actuators = ""
        sensors_joint = ""
    solref = _f(config.contact_solref)
    sc = np.asarray(world.socket_position, float)
    assets, static = static_xml(world, config)
    return f"""<mujoco model="pbdpomdp_kuka_{mode}_{world.socket}">
  <compiler angle="degree" autolimits="true" inertiafromgeom="auto"/>
  <option timestep="{config.timestep}" integrator="implicitfast" cone="elliptic" gravity="0 0 -9.81"/>
  <size memory="4M"/>
  <visual>
    <global offwidth="1280" offheight="960"/>
    <quality shadowsize="2048"/>
  </visual>
  <default>
    <geom margin="0" gap="0" solref="{solref}" solimp="{_f(config.solimp(mode))}" friction="{config.friction} 0.005 0.0001" condim="3"/>
    <default class="socket"/>
    <default class="plug"/>
  </default>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.3 0.32 0.35" rgb2="0.25 0.27 0.3"
             width="256" height="256"/>
    <material name="floor" texture="grid" texrepeat="8 8"/>
    {assets}
  </asset>
  <worldbody>
    <light name="key" pos="1.2 0.6 1.0" dir="-1 -0.5 -0.8" diffuse="0.8 0.8 0.8"/>
    <light name="fill" pos="0.8 -0.8 0.5" dir="-0.6 0.8 -0.3" diffuse="0.4 0.4 0.4"/>
    {_camera("side", sc + [0.55, -1.1, 0.35], sc + [0.3, 0.0, -0.1])}
    {_camera("front", sc + [0.45, -0.25, -0.25], sc + [0.0, 0.0, 0.0])}
    {_camera("close", sc + [0.13, -0.17, -0.07], sc + [0.015, -0.02, 0.0])}
    <geom name="floor" type="plane" pos="0.5 0 {floor_z:.4f}" size="1.5 1.5 0.05" material="floor" {_VISUAL}/>
      {static}
    {robot}
  </worldbody>
  <actuator>
    {actuators}
  </actuator>
  <sensor>
    <force name="ft_force" site="ft_sensor"/>
    <torque name="ft_torque" site="ft_sensor"/>
    {sensors_joint}
  </sensor>
</mujoco>
"""


def _as_world(world: World | str) -> World:
    if isinstance(world, World):
        return world
    if isinstance(world, str):
        return World.default(world)  # raises ValueError naming the socket
    raise ValueError(f"world must be a World or a socket name, got {type(world).__name__}")


def load_model(xml: str, source: str = "<generated MJCF>") -> mujoco.MjModel:
    """Compile MJCF text into an ``MjModel``.

    Raises
    ------
    ValueError
        If MuJoCo fails to compile the model; the message names ``source`` and MuJoCo's error.
    """
    try:
        return mujoco.MjModel.from_xml_string(xml)
    except Exception as error:  # mujoco raises ValueError with the parser's message
        raise ValueError(f"model {source} failed to load: {error}") from error
