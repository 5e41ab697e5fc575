r"""The connection study's names, how a rollout runs (:class:`ConnectionSettings`) and the study's :class:`Config`.

Choices of this study (all in :class:`ConnectionSettings`). The robot first presses the plug onto
the wall for ``settle_time`` (it starts on the wall, as in Fig. 4.24; the environment tares its
sensor in free space). The controller (``ConnectionSettings.controller``, a
:class:`~pbdpomdp.policy.control.ControllerConfig`: :data:`STUDY_CONTROLLER` by default) applies
Eq. 4.5.4 on a surface to the tangential part of the direction only (``modulation="tangential"``:
the whole direction's −x part would be turned into the edge it climbs), complies above 8 N by
backing off along the sensed lateral force (``over_limit="comply"``: stopping leaves the impedance
reference inside the obstacle and the plug jammed), and on a surface moves at the speed ν along it
(``tangent_floor``: x being force-controlled; otherwise a direction toward the socket frame's origin,
which lies under the face, slides at a fraction of ν, on socket C's 5 cm-proud face at a fifth).
The filter: a 2 mm grid, the socket's sides grown by the pins' 2 mm radius
(:class:`~pbdpomdp.pin_world.PinWorld`, the configuration space of the pins), ε = 0.1, and no
re-spreading of the belief on a reading no cell explains (``filter_recover_threshold = 0``): on the
robot friction along an edge gives ~1 N along the motion, the threshold of h(φ)'s edge bits, and each
such bit made the PMF re-spread its belief by centimetres. A run whose plug stays within 2 mm for 8 s
ends there as a failure (``stall_time``). Physics at 2 ms (five steps per control step) halves the cost. Socket A's
raised ring is the box world's square frame in MuJoCo too (:class:`~pbdpomdp.envs.kuka.ModelConfig`
``ring``), so the filter can explain its contacts. The belief policies see the entropy the
studies' 1 cm grid would give (``registry.make("pmf-coarse")``,
:class:`~pbdpomdp.estimation.coarse.CoarseEntropyFilter`): the finer grid's lower entropies lie
outside the data they were learned from. The GMM and Q-EM policies are learned once and
kept in the output folder (``policies/*.npz``, no pickle) for later runs with the same seed and trials.
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pbdpomdp.pin_world import pin_world
from pbdpomdp.policy.control import ControllerConfig
from pbdpomdp.studies.common.results import SearchStudyConfig
from pbdpomdp.studies.common.search import RolloutSettings
from pbdpomdp.world import HOLE_RADIUS, Box, World

STUDY = "connection"
SOCKETS = ("A", "B", "C")
POLICIES = ("GMM", "Q-EM", "Greedy", "Spiral")
HUMAN = "Human"
_CONTROL_DT = 0.01  # s, the environments' control step
#: The robot's angular commands of the orientation ablation (ConnectionSettings.orientation).
ORIENTATIONS = ("pi_theta2", "held", "unbounded")

#: The study's controller (the module docstring says why ``tangential``, ``comply`` and the tangent
#: floor): β1, β2 = 0.5, 1 cm/s (the robot moved at about 1 cm/s) and K_p = 0.1 /s of Eq. 4.5.5, the
#: policy layer's 8 N force limit (the environment itself stops the lateral push and the rotation above
#: 8 N), and ``lift_priority``: while Eq. 4.5.4 lifts the plug over an edge the regulation toward 3 N
#: does not cancel the lift (pushing an edge at the 5 N of a quarter turn, the sensed F_x falls to ~1 N
#: and the regulation's −4 mm/s matched the lift: the plug stayed jammed). Other fields: the defaults.
STUDY_CONTROLLER = ControllerConfig(min_speed=0.005, max_speed=0.01, speed_gain=0.1, force_limit=8.0,
                                    over_limit="comply", modulation="tangential", tangent_floor=0.3,
                                    lift_priority=True)
#: The settings' fields before they held a ControllerConfig (results.json of earlier versions).
_FLAT_CONTROLLER_FIELDS = ("min_speed", "max_speed", "speed_gain", "force_limit", "over_limit", "modulation",
                           "tangent_floor", "lift_priority")


@dataclass(frozen=True)
class ConnectionSettings:
    """How a connection-phase rollout runs (SI units; positions relative to the socket centre).

    Attributes
    ----------
    start_offset : (3,) tuple
        True plug-centre start minus the socket centre, m (in front of the wall, right of the socket).
    prior_half_width : (2,) tuple
        Half-widths in x and y of the prior box around the true start, m.
    prior_z : (2,) tuple
        The prior's z range about the socket centre, m (the belief spread uniformly along z).
    settle_time : float
        Seconds the robot first presses the plug onto the wall (−x at ``controller.max_speed``, the
        hybrid law holding 3 N once in contact) while the filter already runs; then the policy takes
        over. The robot starts on the wall as in Fig. 4.24 (the environment tares its sensor in free
        space).
    time_limit : float
        Simulated seconds a robot search may take, settling included (then it has failed).
    teacher_time_limit : float
        Simulated seconds of a teacher's trial.
    grid_resolution : float
        Cell size of the point-mass filter's grid, m: 2 mm (the connection needs the pins within
        ~0.7 mm of the holes; on the 5 mm grid of an earlier version the belief was off by 5-10 mm
        at the socket; the cost per step stays that of the studies' 1 cm grid on the smaller box).
    grid_lower, grid_upper : (3,) tuples
        The grid's box relative to the socket centre, m (its extent must be whole cells): the
        connection region, 6 cm deep (socket C's face is 5 cm proud), 20 cm wide, 16 cm high.
    filter_band : float
        Contact band of the filter's measurement model, m: half a cell (the PMF's default), the
        sides being grown by the pins' radius (``filter_pin_radius``) so that a point tip touches
        them when a robot's pin touches the real ones. A wider band (the 4.5 mm of an earlier
        version, which stood for the pins' radius) makes the cells in front of the wall and the faces
        insist on a contact a plug 3-4 mm off them does not feel.
    filter_pin_radius : float
        The filter's world model is :class:`~pbdpomdp.pin_world.PinWorld` with this pin radius (the
        robot's pins: ModelConfig.pin_radius, 2 mm); 0: the box world with point tips.
    filter_hole_capture : bool
        The filter's world does not report the face where every tip is within the hole radius of its
        hole's axis (:meth:`~pbdpomdp.pin_world.PinWorld.captured`): there the domed pins slide in,
        so a plug that keeps feeling the face is not there. True (the study's choice) gives the filter
        the negative information a person has when the plug does not go in; False: the face is solid
        over the holes.
    filter_miss : float
        ε of the measurement model (likelihood factor per disagreeing feature bit): 0.1, not the
        kinematic studies' 1e-3, because on the robot a bit disagrees for physical reasons the box
        world does not model (friction along an edge, the pins' radius, soft contacts 0.2 mm deep).
    policy_entropy_resolution : float
        The entropy H the belief policies see is that of the filter's covariance widened by the
        within-cell variance of cells this size, (r_p² − r²)/12 per axis with r the filter's cell
        (:class:`~pbdpomdp.estimation.coarse.CoarseEntropyFilter`): the GMM and Q-EM policies were
        learned on beliefs of the kinematic studies' 1 cm grid, whose H never goes below about −13.3
        nats, while the finer grid this study localises on reaches −16 and more, far outside the
        training data (GMR then follows the nearest component: the policy leaves the socket). 0: the
        filter's own H.
    filter_recover_threshold : float
        The PMF's ``recover_threshold``: 0 (the study's choice) never re-spreads the belief on a reading
        no cell holding mass explains; the reading then multiplies every cell by about the same ε and
        changes little. On the robot such readings are mostly friction: sliding along an edge pushed
        at the ~5 N of Eq. 4.5.4's quarter turn, μ = 0.2 gives ~1 N along the motion, the threshold of
        h(φ)'s edge bits; with the PMF's default (1e-12) each of them re-spread the belief by 2 cm or
        more (tens of recoveries per run, the belief lost).
    controller : ControllerConfig
        The §4.5 control law's gains and limits (:data:`STUDY_CONTROLLER`); its ``max_speed`` also
        presses the plug onto the wall while settling.
    insertion_radius : float
        π_θ2 acts (:func:`~pbdpomdp.studies.connection.rollouts._inserting`) while the plug presses on a
        surface believed within this distance (y, z) of the holes' centre, at the face or in the holes'
        mouth, m: the hole radius (2.5 mm), within which the domed pins are captured by the rims — the
        pins engaged or about to be, where the thesis runs π_θ2. (Earlier versions: 15 mm, the whole
        region around the holes, where π_θ2 tilted the plug off the socket's face.)
    orientation : {"pi_theta2", "held", "unbounded"}
        The angular command of the robot's searches (the orientation ablation): "pi_theta2", the
        study's — π_θ2 where the pins are engaged, its reference tilt within ``max_tilt``, the hold
        restoring R_r = I elsewhere; "held" — R_r = I throughout (no π_θ2); "unbounded" — π_θ2
        without the bound (with ``insertion_radius = 0.015`` the behaviour of earlier versions).
    max_tilt : float
        Bound on the reference orientation's tilt while π_θ2 turns, rad: 3° = 0.0524 rad, about what
        the 0.5 mm clearance allows a pin over ~10 mm in its hole (atan(0.5 / 10));
        :mod:`pbdpomdp.envs.kuka.orientation` says why.
    rotation_gain : float
        k_R of the orientation hold, 1/s.
    physics_timestep : float
        MuJoCo step (and torque-loop period), s. The environment's default is 1 ms (ten physics
        steps per 10 ms control step); the study uses 2 ms (five) to halve the cost of a rollout so
        that the whole study fits its time budget (the contacts' time constant, 20 ms, stays above
        two steps).
    pin_tip : {"round", "flat"}
        The pins' ends (ModelConfig.pin_tip): "round", domed like the pins of real mains plugs (a
        hemisphere of the 2 mm pin radius), the study's choice; "flat", the cylinders of the earlier
        version. The clearance in the holes is 0.5 mm either way. Flat ends enter only when every pin
        is within ~0.6 mm of its hole's axis, which the belief (1-4 mm off at the holes) almost never
        delivers: pressed and slid across the face, they pass over the holes. Domed ends pressed at
        3 N onto holes whose rims they overlap — each tip within the 2.5 mm hole radius of its axis —
        rest on the rims, and the rims' slope pushes them onto the axis and in. That is also what
        "connected" means in the kinematic world the GMM and Q-EM policies were learned in (every tip
        within the hole radius at the face), so the robot's physics and the policies' training now
        agree on what reaching the holes is; the holes are not widened.
    spiral_pitch : float
        Pitch of the connection phase's spiral search, m (:func:`connection_spiral`): 3 mm, below the
        4-5 mm band a turn sweeps with domed pins.
    teacher_beside_socket : bool
        The teachers are told where they start (Teacher.reset ``beside_socket``): on the wall beside
        the socket at about its height, as the robot's prior says; they slide toward the socket at its
        believed height instead of first running their whole-wall strategy (sliding to the wall's top
        or side edge 0.2-0.4 m away, or around it: the hand-held plug has no workspace limit).
    edge_persistence : int
        Samples an edge bit must last before a teacher takes it for an edge
        (:class:`~pbdpomdp.envs.kuka.features.FeltFeature`).
    felt_friction : float
        Ratio below which the weaker of two lateral edge forces is taken by a teacher for the drag of
        sliding along the stronger one's edge (:class:`~pbdpomdp.envs.kuka.features.FeltFeature`): twice
        the model's μ = 0.2.
    stall_time : float
        A rollout whose plug has moved less than ``stall_distance`` over the last ``stall_time``
        simulated seconds (after settling) ends there as a failure ("stalled"; counted, not dropped):
        it would not connect in the time left, and the physics costs the same whether it moves or not.
    stall_distance : float
        See ``stall_time``, m.
    path_stride : int
        Keep every n-th position of a path.
    wrench_stride : int
        Keep every n-th contact sample of a teacher's socket-A trial for π_θ2.
    wrench_components : int
        Gaussians of π_θ2.
    """

    start_offset: tuple[float, float, float] = (0.006, -0.075, 0.0)
    prior_half_width: tuple[float, float] = (0.004, 0.01)
    prior_z: tuple[float, float] = (-0.06, 0.06)
    settle_time: float = 1.0
    time_limit: float = 45.0
    teacher_time_limit: float = 45.0
    grid_resolution: float = 0.002
    grid_lower: tuple[float, float, float] = (-0.002, -0.1, -0.08)
    grid_upper: tuple[float, float, float] = (0.06, 0.1, 0.08)
    filter_band: float = 0.001
    filter_pin_radius: float = 0.002
    filter_hole_capture: bool = True
    filter_miss: float = 0.1
    filter_recover_threshold: float = 0.0
    policy_entropy_resolution: float = 0.01
    controller: ControllerConfig = STUDY_CONTROLLER
    insertion_radius: float = HOLE_RADIUS
    orientation: str = "pi_theta2"
    max_tilt: float = math.radians(3.0)
    rotation_gain: float = 2.0
    physics_timestep: float = 0.002
    pin_tip: str = "round"
    spiral_pitch: float = 0.003
    teacher_beside_socket: bool = True
    edge_persistence: int = 4
    felt_friction: float = 0.4
    stall_time: float = 8.0
    stall_distance: float = 0.002
    path_stride: int = 10
    wrench_stride: int = 5
    wrench_components: int = 5

    def __post_init__(self) -> None:
        for name, size in (("start_offset", 3), ("prior_half_width", 2), ("prior_z", 2), ("grid_lower", 3),
                           ("grid_upper", 3)):
            value = np.asarray(getattr(self, name), dtype=float)
            if value.shape != (size,) or not np.all(np.isfinite(value)):
                raise ValueError(f"{name} must be {size} finite numbers, got {getattr(self, name)!r}")
            object.__setattr__(self, name, tuple(float(v) for v in value))
        if not (isinstance(self.settle_time, (int, float)) and 0 <= self.settle_time < self.time_limit):
            raise ValueError(f"settle_time must be in [0, time_limit), got {self.settle_time!r}")
        if not isinstance(self.controller, ControllerConfig):
            raise ValueError(f"controller must be a ControllerConfig, got {type(self.controller).__name__}")
        for name in ("time_limit", "teacher_time_limit", "grid_resolution", "filter_band", "insertion_radius",
                     "rotation_gain", "physics_timestep", "stall_time",
                     "stall_distance"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive finite number, got {value!r}")
        for name in ("path_stride", "wrench_stride", "wrench_components"):
            value = getattr(self, name)
            if not (isinstance(value, int) and not isinstance(value, bool) and value >= 1):
                raise ValueError(f"{name} must be an int >= 1, got {value!r}")
        if min(self.prior_half_width) <= 0 or self.prior_z[1] <= self.prior_z[0]:
            raise ValueError(f"prior_half_width must be positive and prior_z increasing, got "
                             f"{self.prior_half_width!r}, {self.prior_z!r}")
        if not (isinstance(self.spiral_pitch, (int, float)) and 0 < self.spiral_pitch < 0.05):
            raise ValueError(f"spiral_pitch must be in (0, 0.05) m, got {self.spiral_pitch!r}")
        if not (isinstance(self.edge_persistence, int) and not isinstance(self.edge_persistence, bool)
                and 1 <= self.edge_persistence <= 100):
            raise ValueError(f"edge_persistence must be an int in 1..100 samples, got {self.edge_persistence!r}")
        if not (isinstance(self.felt_friction, (int, float)) and 0 <= self.felt_friction < 1):
            raise ValueError(f"felt_friction must be in [0, 1), got {self.felt_friction!r}")
        if not isinstance(self.teacher_beside_socket, bool):
            raise ValueError(f"teacher_beside_socket must be a bool, got {self.teacher_beside_socket!r}")
        if self.orientation not in ORIENTATIONS:
            raise ValueError(f"orientation must be one of {ORIENTATIONS}, got {self.orientation!r}")
        if not (isinstance(self.max_tilt, (int, float)) and 0 < self.max_tilt < math.pi / 2):
            raise ValueError(f"max_tilt must be in (0, π/2) rad, got {self.max_tilt!r}")
        if self.pin_tip not in ("flat", "round"):
            raise ValueError(f"pin_tip must be 'flat' or 'round', got {self.pin_tip!r}")
        if not (isinstance(self.policy_entropy_resolution, (int, float))
                and 0 <= self.policy_entropy_resolution < 1 and math.isfinite(self.policy_entropy_resolution)):
            raise ValueError(f"policy_entropy_resolution must be in [0, 1) m, got {self.policy_entropy_resolution!r}")
        if not (isinstance(self.filter_recover_threshold, (int, float)) and 0 <= self.filter_recover_threshold < 1):
            raise ValueError(f"filter_recover_threshold must be in [0, 1), got {self.filter_recover_threshold!r}")
        if not (isinstance(self.filter_pin_radius, (int, float)) and 0 <= self.filter_pin_radius < 0.01):
            raise ValueError(f"filter_pin_radius must be in [0, 0.01) m, got {self.filter_pin_radius!r}")
        if not 0 < self.filter_miss < 1:
            raise ValueError(f"filter_miss must be in (0, 1), got {self.filter_miss!r}")
        if self.start_offset[0] <= 0.002:
            raise ValueError(f"start_offset x must be more than 2 mm in front of the wall, got {self.start_offset[0]}")
        if self.physics_timestep > _CONTROL_DT / 2:
            raise ValueError(f"physics_timestep must be at most {_CONTROL_DT / 2} s, got {self.physics_timestep}")
        extent = (np.array(self.grid_upper) - np.array(self.grid_lower)) / self.grid_resolution
        if np.any(extent < 1) or np.any(np.abs(extent - np.rint(extent)) > 1e-6):
            raise ValueError(f"the grid box {self.grid_lower}..{self.grid_upper} must be a whole number of "
                             f"{self.grid_resolution} m cells")

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> "ConnectionSettings":
        """Inverse of the settings' JSON (``dataclasses.asdict``, as in results.json's ``config.connection``).

        Also reads the layout of earlier versions, whose controller fields (``min_speed``, ``max_speed``,
        ``speed_gain``, ``force_limit``, ``over_limit``, ``modulation``, ``tangent_floor``,
        ``lift_priority``) stood in the settings themselves: they set those of :data:`STUDY_CONTROLLER`;
        and settings without ``orientation`` (before the orientation ablation) ran π_θ2 unbounded.
        """
        data = dict(data)
        if data and "orientation" not in data:
            data["orientation"] = "unbounded"
        flat = {name: data.pop(name) for name in _FLAT_CONTROLLER_FIELDS if name in data}
        controller = data.pop("controller", None)
        if controller is not None and flat:
            raise ValueError(f"settings hold both a controller and the flat controller fields {sorted(flat)}")
        if controller is None:
            controller = dataclasses.replace(STUDY_CONTROLLER, **flat)
        elif not isinstance(controller, ControllerConfig):
            controller = ControllerConfig(**controller)
        tuples = {name: tuple(data[name]) for name in ("start_offset", "prior_half_width", "prior_z", "grid_lower",
                                                       "grid_upper") if name in data}
        return cls(**{**data, **tuples, "controller": controller})

    # -- derived objects ------------------------------------------------------------------------
    def start(self, world: World) -> np.ndarray:
        """The true start (3,) in the wall frame, m."""
        return world.socket_position + np.array(self.start_offset)

    def prior(self, world: World) -> Box:
        """The filter's prior box (wall frame): narrow in x and y around the start, spread along z."""
        start = self.start(world)
        hx, hy = self.prior_half_width
        z0 = world.socket_position[2]
        return Box([max(start[0] - hx, 0.0005), start[1] - hy, z0 + self.prior_z[0]],
                   [start[0] + hx, start[1] + hy, z0 + self.prior_z[1]])

    def grid(self, world: World):
        """The point-mass filter's grid around the socket."""
        from pbdpomdp.estimation import Grid

        offset = world.socket_position
        return Grid(offset + np.array(self.grid_lower), offset + np.array(self.grid_upper), self.grid_resolution)

    def filter(self, world: World):
        """The point-mass filter (active region) on :meth:`grid` with the study's measurement model,
        its entropy matched to the policies' training grid (``"pmf-coarse"``, a
        :class:`~pbdpomdp.estimation.coarse.CoarseEntropyFilter`; a plain PMF when
        ``policy_entropy_resolution`` is not above the grid's)."""
        from pbdpomdp.estimation import ACTIVE_THRESHOLD
        from pbdpomdp.estimation import registry as filter_registry

        options = {"grid": self.grid(world), "band": self.filter_band, "miss": self.filter_miss,
                   "active_threshold": ACTIVE_THRESHOLD, "recover_threshold": self.filter_recover_threshold}
        filter_world = pin_world(world, self.filter_pin_radius, self.filter_hole_capture)
        if self.policy_entropy_resolution <= self.grid_resolution:
            return filter_registry.make("pmf", world=filter_world, **options)
        return filter_registry.make("pmf-coarse", world=filter_world,
                                    entropy_resolution=self.policy_entropy_resolution, **options)

    def search_controller(self):
        """The §4.5 controller (:class:`~pbdpomdp.policy.control.SearchController`) of :attr:`controller`."""
        from pbdpomdp.policy.control import SearchController

        return SearchController(self.controller)

    def model_config(self):
        from pbdpomdp.envs.kuka import ModelConfig

        return ModelConfig(timestep=self.physics_timestep, pin_tip=self.pin_tip)


@dataclass(frozen=True)
class Config(SearchStudyConfig):
    """The connection study: 25 searches per policy and socket, teachers' trials on the robot's sensor.

    Attributes (besides :class:`~pbdpomdp.studies.common.results.SearchStudyConfig`'s ``seed``, ``runs``
    and ``trials_per_socket`` — the kinematic protocol the GMM and Q-EM policies are learned from;
    its ``settings`` are not used here)
    ----------
    sockets : tuple of {"A", "B", "C"}
    policies : tuple of {"GMM", "Q-EM", "Greedy", "Spiral"}
    teachers : tuple of int
        The simulated teachers whose trials are recorded on the robot's sensor.
    teacher_trials : int
        Trials per teacher and socket (from the study's start and prior). The socket-A trials also
        train π_θ2; 0 records none (then no human column, and ω only holds the orientation unless a
        wrench policy is given to :func:`run`).
    connection : ConnectionSettings
    """

    sockets: tuple[str, ...] = SOCKETS
    policies: tuple[str, ...] = POLICIES
    teachers: tuple[int, ...] = tuple(range(1, 11))
    teacher_trials: int = 1
    connection: ConnectionSettings = field(default_factory=ConnectionSettings)

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "sockets", tuple(self.sockets))
        object.__setattr__(self, "policies", tuple(self.policies))
        object.__setattr__(self, "teachers", tuple(int(t) for t in self.teachers))
        if not self.sockets or any(s not in SOCKETS for s in self.sockets) or len(set(self.sockets)) != len(self.sockets):
            raise ValueError(f"sockets must be distinct names among {SOCKETS}, got {self.sockets!r}")
        if any(p not in POLICIES for p in self.policies) or len(set(self.policies)) != len(self.policies):
            raise ValueError(f"policies must be distinct names among {POLICIES}, got {self.policies!r}")
        from pbdpomdp.envs.teachers import teacher_ids

        if any(t not in teacher_ids() for t in self.teachers):
            raise ValueError(f"teachers must be among {teacher_ids()}, got {self.teachers!r}")
        if not (isinstance(self.teacher_trials, int) and not isinstance(self.teacher_trials, bool)
                and 0 <= self.teacher_trials <= 100):
            raise ValueError(f"teacher_trials must be an int in 0..100, got {self.teacher_trials!r}")
        if not isinstance(self.connection, ConnectionSettings):
            raise ValueError("connection must be a ConnectionSettings")

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> "Config":
        """Inverse of :meth:`to_json` (results.json's ``config``, the store's manifest); reads the
        connection settings of earlier versions too (:meth:`ConnectionSettings.from_json`)."""
        data = dict(data)
        tuples = {name: tuple(data[name]) for name in ("sockets", "policies", "teachers") if name in data}
        nested = {}
        if "settings" in data:
            nested["settings"] = RolloutSettings(**data["settings"])
        if "connection" in data:
            nested["connection"] = ConnectionSettings.from_json(data["connection"])
        return cls(**{**data, **tuples, **nested})

    @classmethod
    def quick(cls) -> "Config":
        """A smoke run: one search per policy and socket, two teachers, short time limits."""
        return cls(runs=1, trials_per_socket=2, teachers=(1, 6), teacher_trials=1, em_samples=5_000,
                   connection=ConnectionSettings(time_limit=4.0, teacher_time_limit=4.0))

    def scaled(self, factor: float) -> "Config":
        """The same study with the searches and the teachers' trials scaled by ``factor`` (at least 1)."""
        if not (isinstance(factor, (int, float)) and math.isfinite(factor) and factor > 0):
            raise ValueError(f"factor must be positive, got {factor!r}")
        trials = 0 if self.teacher_trials == 0 else max(1, int(round(self.teacher_trials * factor)))
        return dataclasses.replace(self, runs=max(1, int(round(self.runs * factor))), teacher_trials=trials)
