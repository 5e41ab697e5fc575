r"""Ten simulated blindfolded teachers and the demonstration protocol of §4.3.1.

A teacher is a person holding the plug, blindfolded, told that they start somewhere in the start
region and that the socket is at the centre of the wall (§4.3: the prior is assumed known). It never
reads the true position: it acts only on **its own belief**, the point-mass filter of §4.3,

    p(x_t | ỹ_{0:t}, v̂_{0:t}) ∝ p(ỹ_t | x_t) ∫ p(x_t | x_{t−1}, v̂_t) p(x_{t−1} | ...) dx_{t−1},

fed with what it feels: the contact feature ỹ_t = h(φ_t) of the wrench and its *perceived* hand
velocity (proprioception, not the motion capture)

    v̂_t = (1 + g) ⊙ ẋ_t + σ_v ‖ẋ_t‖ ξ_t,   g ~ N(0, σ_g² I) once per trial,  ξ_t ~ N(0, I),

with its own motion noise q in the filter (σ² = q ‖Δx‖, :class:`~pbdpomdp.estimation.MotionModel`),
which may be mis-specified (q below the true proprioceptive error makes an over-confident teacher).
Two filters: a coarse one over the whole task space (1 cm grid reaching back to the wall's back face,
:func:`coarse_grid`, so that a plug slid past an edge of the wall can feel its side) for the search,
and a fine one (2.5 mm, :func:`fine_grid`) over the socket's neighbourhood, started from the coarse
posterior once the teacher believes it touches the socket (half of the coarse mass there); while it
runs the coarse one rests, and restarts from the fine belief's 2-sigma box if the teacher leaves. The
velocity is fed in batches of 0.16 s (a changed feature flushes at once). Two pieces of human
reasoning sit between the senses and the filters: an edge felt while pressing on the wall where the
belief expected none can only be the socket (the coarse belief restarts over the socket's
surroundings), and a reading the grid cannot produce (two edges in a corner narrower than a cell) is
taken for one of its two edges.

Strategies (§4.6, Fig. 4.9, 4.13, 4.17): every teacher walks its hand to the wall, then localises on
it — sliding to the top edge, a side or bottom edge or a corner (felt by losing contact when the plug
slides off, or by the edge's reaction), spiralling or wandering — until its believed standard deviation
in y and z is below its ``confidence``; then it heads for the socket, sliding along the wall at the
socket's height into the socket's side, or lifting off and "jumping" toward the believed socket and
pressing down. Once on the socket it climbs onto its face, feels its features (socket A's ring, socket
B's funnel, the face's edges) until the fine belief is within twice ``precision`` (or it is at the
holes' depth with a looser belief), moves to the believed hole position (hopping over the ring) and
pushes, wiggling (a growing circle); after a failure it feels again, after 12 s without progress it
lifts off and comes down again in front of the socket (Fig. 4.17), after 40 s it searches again.
Guidance uses the most likely position, or on the socket the mean once the belief is unimodal-looking
(spread below 5 mm). Proficiency differs
(speeds, perception, confidence, hesitation pauses, tremor); teachers #5 and #7 are the two worst, as
in the thesis (#5 localises at the top edge and jumps far back from the wall, Fig. 4.17, 4.19).

Protocol (§4.3.1, Fig. 4.5): two groups of five — A (teachers 1-5) start with socket A, B (6-10) with
socket B — 15 trials on the first socket then 15 on the other, each from a uniform random start in the
start region (the disorientation), recorded at 100 Hz until connection or a time limit.
"""
from __future__ import annotations

import logging
import math
from dataclasses import asdict, dataclass, field
from typing import Any, Callable, Generator, Iterable

import numpy as np

from pbdpomdp import __version__
from pbdpomdp.envs.search import START_REGION, SearchConfig, SearchEnv
from pbdpomdp.estimation import Belief, Grid, MotionModel, PointMassFilter
from pbdpomdp.io.dataset import Demonstration, DemoSet
from pbdpomdp.world import Box, World

__all__ = ["TeacherProfile", "Teacher", "PROFILES", "STRATEGIES", "GROUPS", "WORST", "make_teacher", "coarse_grid",
           "fine_grid",
           "teacher_ids", "run_trial", "run_protocol", "protocol_schedule", "TrialSpec", "PROTOCOL_TIME_LIMIT"]

log = logging.getLogger(__name__)

STRATEGIES = ("corner", "side-edge", "top-edge", "top-jump", "jump", "spiral", "wander", "bottom-edge", "direct")
#: Group of each teacher and the socket it starts with (§4.3.1).
GROUPS = {"A": (1, 2, 3, 4, 5), "B": (6, 7, 8, 9, 10)}
#: The two least proficient teachers (as in §4.6.3).
WORST = (5, 7)
#: Seconds before a trial of the protocol is abandoned (the default of :func:`run_protocol`).
PROTOCOL_TIME_LIMIT = 120.0
SOURCE = "simulated-teacher"

_SURFACE = 1
_EDGES = {2: (1.0, 0.0), 4: (-1.0, 0.0), 8: (0.0, 1.0), 16: (0.0, -1.0)}  # edge bit -> obstacle side (y, z)
_EDGE_MASK = 2 | 4 | 8 | 16
_FINE_RESOLUTION = 0.0025
_FINE_HALF_WIDTH = 0.06  # m, fine grid extent around the socket in y and z
_NOISE_ROWS = 512  # perceptual noise variates drawn at a time
_BATCH = 16  # steps of perceived motion accumulated per filter update (a feature change flushes at once)


@dataclass(frozen=True)
class TeacherProfile:
    """A simulated teacher: strategy and proficiency (SI units).

    Parameters
    ----------
    teacher : int
        Identifier 1..10 (or any positive int for custom teachers).
    strategy : str
        One of :data:`STRATEGIES`.
    speed : float
        Hand speed in free space, m/s.
    slide_speed : float
        Speed sliding along the wall, m/s.
    connect_speed : float
        Speed on the socket, m/s.
    press_speed : float
        Speed of the push along −x that keeps the plug on a surface, m/s.
    gain_error : float
        Standard deviation of the per-trial proprioceptive gain error g (relative, per axis).
    velocity_noise : float
        σ_v, per-step perceptual velocity noise relative to the speed.
    motion_noise : float
        q of the teacher's own filter, m² per m travelled (its belief about its own noise).
    heading_noise : float
        Wobble of the hand's direction (relative lateral velocity, an Ornstein–Uhlenbeck process).
    hesitation : float
        Probability of pausing at each decision.
    pause : float
        Mean pause, s.
    confidence : float
        Believed standard deviation in y and z (m) below which localisation is over.
    precision : float
        Believed lateral standard deviation on the socket (m) below which it goes for the holes.
    aim_noise : float
        Standard deviation of the hand's aim at the holes, m (tremor).
    lift : float
        Height above the wall of a jump, m.
    patience : float
        Time spent pressing and wiggling at the believed holes before re-localising, s.
    practice : float
        Relative speed-up per trial (learning over the session).
    reaction : float
        Delay before reacting to a lost contact, s.
    """

    teacher: int
    strategy: str
    speed: float = 0.24
    slide_speed: float = 0.15
    connect_speed: float = 0.025
    press_speed: float = 0.02
    gain_error: float = 0.04
    velocity_noise: float = 0.1
    motion_noise: float = 3e-4
    heading_noise: float = 0.1
    hesitation: float = 0.08
    pause: float = 0.8
    confidence: float = 0.025
    precision: float = 0.004
    aim_noise: float = 0.001
    lift: float = 0.04
    patience: float = 3.0
    practice: float = 0.005
    reaction: float = 0.15

    def __post_init__(self) -> None:
        if isinstance(self.teacher, bool) or not isinstance(self.teacher, (int, np.integer)) or self.teacher < 1:
            raise ValueError(f"teacher must be a positive int, got {self.teacher!r}")
        if self.strategy not in STRATEGIES:
            raise ValueError(f"strategy must be one of {STRATEGIES}, got {self.strategy!r}")
        positive = ("speed", "slide_speed", "connect_speed", "press_speed", "confidence", "precision", "lift",
                    "patience", "pause")
        for name in positive + ("gain_error", "velocity_noise", "motion_noise", "heading_noise", "aim_noise",
                                "practice", "reaction"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float, np.floating)) and math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be a finite non-negative number, got {value!r}")
            if name in positive and value == 0:
                raise ValueError(f"{name} must be positive, got {value!r}")
        if not 0.0 <= self.hesitation <= 1.0:
            raise ValueError(f"hesitation must be a probability in [0, 1], got {self.hesitation!r}")

    def to_json(self) -> dict:
        return asdict(self)


#: The ten teachers of the protocol. Group A = 1-5, group B = 6-10; #5 and #7 are the worst two.
PROFILES: dict[int, TeacherProfile] = {p.teacher: p for p in (
    TeacherProfile(1, "corner", speed=0.30, slide_speed=0.22, gain_error=0.03, motion_noise=4e-4, hesitation=0.05),
    TeacherProfile(2, "side-edge", speed=0.28, slide_speed=0.20, gain_error=0.04),
    TeacherProfile(3, "top-edge", speed=0.26, slide_speed=0.18, gain_error=0.04, hesitation=0.12),
    TeacherProfile(4, "jump", speed=0.28, slide_speed=0.20, gain_error=0.03, lift=0.03),
    TeacherProfile(5, "top-jump", speed=0.14, slide_speed=0.09, connect_speed=0.018, gain_error=0.12,
                   velocity_noise=0.3, motion_noise=1e-4, heading_noise=0.45, hesitation=0.3, pause=1.5,
                   confidence=0.04, lift=0.15, precision=0.004, aim_noise=0.0012, patience=4.0),
    TeacherProfile(6, "spiral", speed=0.26, slide_speed=0.18, gain_error=0.04),
    TeacherProfile(7, "wander", speed=0.14, slide_speed=0.09, connect_speed=0.018, gain_error=0.10,
                   velocity_noise=0.25, motion_noise=1e-4, heading_noise=0.45, hesitation=0.3, pause=1.5,
                   confidence=0.04, precision=0.004, aim_noise=0.0012, patience=4.0),
    TeacherProfile(8, "bottom-edge", speed=0.26, slide_speed=0.18, gain_error=0.05, hesitation=0.12),
    TeacherProfile(9, "direct", speed=0.28, slide_speed=0.20, gain_error=0.03, motion_noise=4e-4),
    TeacherProfile(10, "corner", speed=0.26, slide_speed=0.18, gain_error=0.035, hesitation=0.1),
)}


def teacher_ids() -> tuple[int, ...]:
    """The registered teacher identifiers."""
    return tuple(sorted(PROFILES))


def make_teacher(teacher: int | TeacherProfile, **overrides: Any) -> "Teacher":
    """The registered teacher ``teacher`` (1..10), optionally with some profile fields changed."""
    if isinstance(teacher, TeacherProfile):
        profile = teacher
    else:
        if isinstance(teacher, bool) or not isinstance(teacher, (int, np.integer)) or int(teacher) not in PROFILES:
            raise ValueError(f"teacher must be one of {teacher_ids()}, got {teacher!r}")
        profile = PROFILES[int(teacher)]
    if overrides:
        unknown = sorted(set(overrides) - set(TeacherProfile.__dataclass_fields__))
        if unknown:
            raise ValueError(f"unknown teacher profile field(s) {unknown}")
        profile = TeacherProfile(**{**profile.to_json(), **overrides})
    return Teacher(profile)


def _unit(vector: np.ndarray) -> np.ndarray:
    norm = float(np.linalg.norm(vector))
    return vector / norm if norm > 1e-12 else np.zeros_like(vector)


def coarse_grid() -> Grid:
    """The teachers' search grid: Grid.standard's box at 1 cm, extended back to the wall's back face.

    The extension (x ∈ [−0.02, 0]) holds the positions beyond the wall's edges, level with the wall,
    where its side faces are felt; on :meth:`Grid.standard` (x ≥ 0) no cell explains a wall-edge
    contact. It stops at the back face, so that no belief mass can pass behind the wall.
    """
    return Grid(np.array([-0.02, -0.45, -0.25]), np.array([0.55, 0.45, 0.25]), 0.01)


def fine_grid(world: World) -> Grid:
    """The fine grid around the socket: ±6 cm in y and z, x from the wall to 2.5 cm above the socket."""
    top = max(float(b.upper[0]) for b in world.socket_boxes)
    depth = math.ceil((top + 0.025) / _FINE_RESOLUTION - 1e-9) * _FINE_RESOLUTION
    centre = world.socket_position
    half = np.array([0.0, _FINE_HALF_WIDTH, _FINE_HALF_WIDTH])
    return Grid(centre - half, centre + half + np.array([depth, 0.0, 0.0]), _FINE_RESOLUTION)


class _Perception:
    """The teacher's senses and beliefs: perceived velocity, a coarse and a fine point-mass filter."""

    def __init__(self, world: World, profile: TeacherProfile) -> None:
        self.world = world
        self.profile = profile
        self.coarse_grid = coarse_grid()
        motion = MotionModel(profile.motion_noise)
        # A teacher who finds his belief contradicted spreads it widely at once (5 cm), not in small steps.
        self.coarse = PointMassFilter(world, self.coarse_grid, motion=motion, active_threshold=1e-8,
                                      noise_batch=0.25, recovery_std=0.05, measurement_length=0.01)
        self.fine_grid = fine_grid(world)
        self.fine = PointMassFilter(world, self.fine_grid, motion=motion, active_threshold=1e-8, noise_batch=0.25)
        centres = self.fine_grid.centres().reshape(-1, 3)
        self._fine_centres = centres
        lower = np.min([b.lower for b in world.socket_boxes], axis=0)
        upper = np.max([b.upper for b in world.socket_boxes], axis=0)
        reach = np.array([0.0, 0.015, 0.015])
        #: Where a plug centre touching the socket can be (its footprint and a tip's reach around it).
        self.socket_region = Box(np.maximum(lower - reach, self.coarse_grid.lower) * [0, 1, 1],
                                 np.minimum(upper + reach + [0.01, 0, 0], self.coarse_grid.upper))
        self._explainable: dict[tuple[int, int], int] = {}
        self._coarse_centres = self.coarse_grid.axes()

    def reset(self, prior: Box, rng: np.random.Generator, dt: float) -> None:
        self.rng = rng
        self.dt = dt
        self.gain = 1.0 + rng.normal(0.0, self.profile.gain_error, 3)
        self._noise = np.zeros((0, 3))  # perceptual noise, drawn in blocks
        self._row = 0
        self.coarse.reset(prior)
        self.fine_on = False
        self.odometry = np.zeros(3)  # perceived displacement since the reset, m
        self._pending = np.zeros(3)
        self._count = 0
        self._feature = -1
        self._coarse_cache: Belief | None = None
        self._fine_cache: Belief | None = None
        self._fine_recoveries = 0

    def sense(self, velocity: np.ndarray, feature: int) -> None:
        """One sample: the measured hand velocity (3,) m/s (perceived with error) and the feature."""
        speed = math.sqrt(float(velocity @ velocity))
        if self._row >= len(self._noise):
            self._noise = self.rng.standard_normal((_NOISE_ROWS, 3))
            self._row = 0
        perceived = self.gain * velocity + (self.profile.velocity_noise * speed) * self._noise[self._row]
        self._row += 1
        step = perceived * self.dt
        self.odometry += step
        self._pending += step
        self._count += 1
        if self._count >= _BATCH or feature != self._feature:
            self._flush(feature)

    def _flush(self, feature: int) -> None:
        if self._count == 0 and feature == self._feature:
            return
        span = max(self._count, 1) * self.dt
        velocity = self._pending / span
        if self.fine_on:  # on the socket: the fine belief only (the coarse one is restarted from it after)
            self.fine.predict(velocity, span)
            self.fine.update(self._usable(self.fine, feature))
        else:
            self.coarse.predict(velocity, span)
            usable = self._usable(self.coarse, feature)
            if usable & _SURFACE and usable & _EDGE_MASK and not self._predicted(self.coarse, usable):
                # An edge felt while pressing on the wall, where the belief expected none: only the
                # socket has edges on the wall, so the teacher knows at once that this is the socket.
                self.coarse.reset(self.socket_region)
            self.coarse.update(usable)
        self._pending[:] = 0.0
        self._count = 0
        self._feature = feature
        self._coarse_cache = None
        self._fine_cache = None

    @staticmethod
    def _predicted(filter: PointMassFilter, feature: int) -> bool:
        """Whether some of the filter's belief mass explains ``feature`` (at the model's tolerance)."""
        likelihood = filter.cells_.for_feature(feature)
        return bool(np.any((filter.pdf > 1e-12) & (likelihood > filter.likelihood.miss * (1 + 1e-9))))

    def _usable(self, filter: PointMassFilter, feature: int) -> int:
        """``feature``, or — when no cell of the filter's grid could produce it (two edges at once in a
        corner narrower than a cell) — the explainable reading with the surface bit and one of its edges.

        A person feeling an inner corner takes it for one of its two walls; without this the filter
        would try (and fail) to recover from a reading its world model cannot produce.
        """
        key = (id(filter), feature)
        if key not in self._explainable:
            cells = filter.likelihood.on_grid(filter.grid)
            usable = feature
            if feature & _EDGE_MASK and not cells.explained(feature).any():
                usable = feature & ~_EDGE_MASK
                for bit in _EDGES:
                    if feature & bit and cells.explained((feature & _SURFACE) | bit).any():
                        usable = (feature & _SURFACE) | bit
                        break
            self._explainable[key] = usable
        return self._explainable[key]

    def belief(self) -> Belief:
        """The coarse belief, up to date."""
        self._flush(self._feature)
        if self._coarse_cache is None:
            self._coarse_cache = self.coarse.belief()
        return self._coarse_cache

    def fine_belief(self) -> Belief:
        """The fine belief around the socket, up to date."""
        self._flush(self._feature)
        if self._fine_cache is None:
            self._fine_cache = self.fine.belief()
        return self._fine_cache

    def start_fine(self, threshold: float) -> bool:
        """Start the fine filter from the coarse posterior if at least ``threshold`` of it is near the socket."""
        self._flush(self._feature)
        pdf = self.coarse.pdf
        source = self._fine_centres - self.coarse.offset
        inside = self.coarse_grid.contains(source)
        index = self.coarse_grid.index_of(source)
        values = pdf[index[:, 0], index[:, 1], index[:, 2]] * inside
        # the coarse mass whose position (cell centre + offset) lies in the fine box, half a coarse cell wide
        margin = 0.5 * self.coarse_grid.resolution
        near = tuple(
            slice(int(np.searchsorted(axis, lo - margin)), int(np.searchsorted(axis, hi + margin, side="right")))
            for axis, lo, hi in zip(self._coarse_axes(), self.fine_grid.lower, self.fine_grid.upper)
        )
        if float(pdf[near].sum()) < threshold:
            return False
        prior = values.reshape(self.fine_grid.shape)
        try:
            self.fine.reset(prior)
        except ValueError:  # no mass on the fine grid's free cells
            return False
        self.fine.update(self._usable(self.fine, max(self._feature, 0)))
        self.fine_on = True
        self._fine_cache = None
        self._fine_recoveries = self.fine.recoveries_
        return True

    def _coarse_axes(self) -> tuple[np.ndarray, ...]:
        """Physical positions of the coarse cells along x, y, z (centres plus the density's offset)."""
        return tuple(a + o for a, o in zip(self._coarse_centres, self.coarse.offset))

    def fine_consistent(self) -> bool:
        """False once the fine filter had to recover (its belief contradicted what was felt)."""
        return self.fine_on and self.fine.recoveries_ == self._fine_recoveries

    def stop_fine(self) -> None:
        """Leave the socket: the coarse belief restarts uniform over the fine belief's 2-sigma box."""
        if self.fine_on:
            belief = self.fine_belief()
            half = np.maximum(2.0 * np.sqrt(np.diag(belief.covariance)), 0.01)
            grid = self.coarse_grid
            lower = np.clip(belief.mean - half, grid.lower, grid.upper - grid.resolution)
            upper = np.clip(belief.mean + half, lower + grid.resolution, grid.upper)
            try:
                self.coarse.reset(Box(lower, upper))
            except ValueError:  # no free cell there
                self.coarse.reset(self.socket_region)
        self.fine_on = False
        self._fine_cache = None
        self._coarse_cache = None


class Teacher:
    """A simulated blindfolded teacher acting on its own belief (see the module docstring).

    Use: ``teacher.reset(world, rng, trial=k)`` at the start of a trial, then ``command =
    teacher.act(observation)`` at every step with the environment's observation (only its
    ``velocity`` and ``feature`` are read).
    """

    def __init__(self, profile: TeacherProfile) -> None:
        if not isinstance(profile, TeacherProfile):
            raise ValueError(f"profile must be a TeacherProfile, got {type(profile).__name__}")
        self.profile = profile
        self._perceptions: dict[World, _Perception] = {}
        self._plan: Generator[np.ndarray, None, None] | None = None

    # -- public API ---------------------------------------------------------------------------
    def reset(self, world: World, rng: np.random.Generator, *, trial: int = 0, prior: Box | None = None,
              dt: float = 0.01, beside_socket: bool = False) -> None:
        """Start a trial in ``world`` (the teacher knows the wall and the socket), belief = ``prior``.

        ``beside_socket`` (opt-in; default False, the protocol of §4.3.1): the teacher is told that
        the plug starts on the wall beside the socket at about its height (the connection study's
        start, Fig. 4.24), so after touching the wall it slides toward the socket at its believed
        height (:meth:`_sweep`) instead of first localising on the wall's edges with its strategy
        (which from there takes the plug to the wall's far edges, 0.3-0.4 m away).
        """
        if not isinstance(world, World):
            raise ValueError(f"world must be a World, got {type(world).__name__}")
        if not isinstance(rng, np.random.Generator):
            raise ValueError(f"rng must be a numpy Generator, got {type(rng).__name__}")
        if world not in self._perceptions:
            self._perceptions[world] = _Perception(world, self.profile)
        self.world = world
        self.perception = self._perceptions[world]
        self.perception.reset(Box(*START_REGION) if prior is None else prior, rng, dt)
        self.rng = rng
        self.dt = dt
        p = self.profile
        # Day-to-day variability and practice over the session.
        self._pace = float(np.exp(rng.normal(0.0, 0.12))) * (1.0 + p.practice * trial)
        self._wobble = np.zeros(2)
        self._wobble_noise = np.zeros((0, 2))
        self._wobble_row = 0
        self.feature = 0
        self.previous = 0
        self.phase = "approach"
        self.activity = ""
        self.steps = 0
        self._lost_steps = 0
        self._last_inward = np.zeros(2)
        top = max(float(b.upper[0]) for b in world.socket_boxes)
        self._socket_top = top
        self._socket_yz = world.socket_position[1:].copy()
        self._hole = np.array([world.socket_face_x, *world.socket_position[1:]])
        self._half = float(max(b.upper[1] for b in world.socket_boxes) - world.socket_position[1])
        self._beside_socket = bool(beside_socket)
        self._plan = self._session()

    def act(self, observation: dict) -> np.ndarray:
        """The commanded velocity (3,) m/s after sensing ``observation`` (its velocity and feature)."""
        if self._plan is None:
            raise RuntimeError("call reset(world, rng) before act()")
        self.previous = self.feature
        self.feature = int(observation["feature"])
        self.perception.sense(np.asarray(observation["velocity"], dtype=float), self.feature)
        self.steps += 1
        return next(self._plan)

    @property
    def belief(self) -> Belief:
        """The teacher's coarse belief (a frozen snapshot)."""
        return self.perception.belief()

    # -- low-level motion ---------------------------------------------------------------------
    def _wobbled(self, lateral: np.ndarray, speed: float) -> np.ndarray:
        """Lateral velocity (2,) with the hand's heading wobble (OU, correlation 0.5 s)."""
        if self._wobble_row >= len(self._wobble_noise):
            self._wobble_noise = self.rng.standard_normal((_NOISE_ROWS, 2)) * math.sqrt(2 * self.dt / 0.5)
            self._wobble_row = 0
        self._wobble *= 1.0 - self.dt / 0.5
        self._wobble += self._wobble_noise[self._wobble_row]
        self._wobble_row += 1
        return lateral + (self.profile.heading_noise * speed) * self._wobble

    def _command(self, vx: float, lateral: np.ndarray, speed: float) -> np.ndarray:
        lat = self._wobbled(lateral, speed)
        return np.array([vx, lat[0], lat[1]])

    def _edge_against(self, direction: np.ndarray) -> bool:
        """Whether an edge is felt on the side the hand moves toward."""
        for bit, side in _EDGES.items():
            if self.feature & bit and side[0] * direction[0] + side[1] * direction[1] > 0.3:
                return True
        return False

    def _pause(self) -> Generator:
        """Hesitation: with probability ``hesitation``, stay (pressing lightly) for an exponential time."""
        self.activity = "pause"
        p = self.profile
        if self.rng.random() >= p.hesitation:
            return
        for _ in range(int(self.rng.exponential(p.pause) / self.dt)):
            vx = -0.3 * p.press_speed if self.feature & _SURFACE else 0.0
            yield np.array([vx, 0.0, 0.0])

    def _believed(self, fine: bool = False) -> np.ndarray:
        """Where the teacher believes the plug is (3,): the most likely position, or — on the socket with
        a unimodal-looking belief (spread below 5 mm) — the mean, which is finer than a cell."""
        if fine:
            belief = self.perception.fine_belief()
            if np.sqrt(np.max(np.diag(belief.covariance))) < 0.005:
                return belief.mean.copy()
            return belief.map_position.copy()
        return self.perception.belief().map_position.copy()

    def _believed_yz(self, fine: bool = False) -> np.ndarray:
        return self._believed(fine)[1:]

    def _spread(self, fine: bool = False) -> np.ndarray:
        """Believed standard deviations (3,) m."""
        b = self.perception.fine_belief() if fine else self.perception.belief()
        return np.sqrt(np.diag(b.covariance))

    # -- options ------------------------------------------------------------------------------
    def _approach(self, aim: np.ndarray) -> Generator:
        """Walk the hand to the wall along (−1, aim) until a contact is felt."""
        p = self.profile
        speed = p.speed * self._pace
        direction = _unit(np.array([-1.0, aim[0], aim[1]]))
        reach = self._believed()[0] + 0.05  # beyond this the wall should have been felt
        start = self.perception.odometry[0]
        while not self.feature:
            overshoot = start - self.perception.odometry[0] - reach
            if overshoot > 0:
                # Missed the wall (passed over or beside it): straight back, then lower, and again.
                # (rising a little: a hand that went over the top clears it rather than catch behind it)
                back = self.perception.odometry[0] + overshoot + 0.1
                for _ in range(int(5.0 / self.dt)):
                    if self.perception.odometry[0] >= back or self.feature:
                        break
                    yield np.array([speed, 0.0, 0.3 * speed])
                for _ in range(int(1.0 / self.dt)):
                    yield np.array([0.0, 0.0, -0.1])
                direction = _unit(np.array([-1.0, 0.0, -0.1]))
                start, reach = self.perception.odometry[0], 0.2
            v = direction * speed
            yield self._command(v[0], v[1:], speed)
        # the impact: a short stop
        for _ in range(int(0.2 / self.dt)):
            yield np.array([-p.press_speed, 0.0, 0.0])

    def _slide(self, direction: np.ndarray | None = None, *, target: np.ndarray | None = None,
               distance: float = np.inf, speed: float | None = None, fine: bool = False,
               tolerance: float = 0.01, timeout: float = 30.0) -> Generator:
        """Slide on the surface (pressing) along ``direction`` (y, z) or toward a believed ``target`` (y, z).

        Returns "edge" (an edge felt ahead), "socket" (during the search: an edge felt on the way that
        the teacher takes for the socket), "lost" (slid off an edge, recovered), "dropped" (on the
        socket: lost the contact and pressed down onto the next surface), "arrived" (target
        within ``tolerance`` in belief) or "distance" (``distance`` covered by perceived odometry).
        """
        p = self.profile
        speed = (p.slide_speed * self._pace) if speed is None else speed
        start = self.perception.odometry[1:].copy()
        here, read_at = None, -1
        heading = _unit(np.asarray(direction, dtype=float)) if direction is not None else np.zeros(2)
        for _ in range(int(timeout / self.dt)):
            if target is not None:
                if self.steps - read_at >= 10 or here is None:
                    here = self._believed_yz(fine) - self.perception.odometry[1:]
                    read_at = self.steps
                delta = np.asarray(target) - (here + self.perception.odometry[1:])
                gap = float(np.linalg.norm(delta))
                if gap < tolerance:
                    return "arrived"
                heading = delta / gap
                v = min(speed, max(2.0 * gap, 0.2 * speed))
            else:
                v = speed
            if self._edge_against(heading):
                return "edge"
            if (self.feature & ~self.previous & _EDGE_MASK) and not self.perception.fine_on and self._at_socket():
                return "socket"
            if not self.feature & _SURFACE:
                self._lost_steps += 1
                if self._lost_steps * self.dt > p.reaction:
                    self._lost_steps = 0
                    if fine:  # on the socket: dropped into the funnel or off a face; press on down
                        yield from self._press_down(np.zeros(2), 2.0 * p.press_speed)
                        return "dropped"
                    yield from self._recover(heading)
                    return "lost"
            else:
                self._lost_steps = 0
            if float(np.linalg.norm(self.perception.odometry[1:] - start)) >= distance:
                return "distance"
            yield self._command(-p.press_speed, heading * v, v)
        return "timeout"

    def _inward(self, heading: np.ndarray) -> np.ndarray:
        """Direction (y, z) back onto the wall: away from the wall edges the belief is near or beyond
        (on the socket: back toward its centre)."""
        if self.perception.fine_on:
            return _unit(self._socket_yz - self._believed_yz(fine=True)) if np.any(heading) else -heading
        here = self._believed_yz()
        lower, upper = self.world.wall.lower[1:], self.world.wall.upper[1:]
        inward = np.zeros(2)
        for axis in range(2):
            if here[axis] > upper[axis] - 0.015:
                inward[axis] -= 1.0
            elif here[axis] < lower[axis] + 0.015:
                inward[axis] += 1.0
        return _unit(inward) if np.any(inward) else -heading

    def _recover(self, heading: np.ndarray) -> Generator:
        """After sliding off an edge: come back at the same depth to feel the edge's side (a lateral
        force), then lift over it (2.5 cm, or over the socket's face beside it), move 2.5 cm back
        over the wall and press onto it again."""
        self.activity = "recover"
        p = self.profile
        speed = 0.5 * p.slide_speed * self._pace
        back = p.slide_speed * self._pace * p.reaction + 0.015  # how far it overshot, and a margin
        inward = self._inward(heading)
        self._last_inward = inward
        start = self.perception.odometry.copy()
        for _ in range(int(3.0 / self.dt)):
            if self._edge_against(inward) or self.feature & _SURFACE:
                break
            if float((self.perception.odometry - start)[1:] @ inward) >= back:
                break
            yield self._command(0.0, speed * inward, 0.01)
        for _ in range(int(0.5 / self.dt)):  # keep pushing on the edge a moment, feeling it
            if not self._edge_against(inward) or self.rng.random() < 0.05:
                break
            yield np.array([0.0, *(0.02 * inward)])
        lift = 0.025
        if self.perception.fine_on:  # beside the socket: lift over its face
            lift = max(lift, self._socket_top + 0.006 - float(self._believed(fine=True)[0]))
        lifted = self.perception.odometry[0]
        while self.perception.odometry[0] - lifted < lift and not self.feature & _SURFACE:
            yield np.array([speed, *(0.005 * inward)])
        start = self.perception.odometry[1:].copy()
        for _ in range(int(2.0 / self.dt)):
            if float((self.perception.odometry[1:] - start) @ inward) >= 0.025:
                break
            yield np.array([0.0, *(speed * inward)])
        yield from self._press_down(0.005 * inward, speed)

    def _press_down(self, lateral: np.ndarray, speed: float = 0.03) -> Generator:
        """Move along −x (with a small ``lateral`` (y, z) velocity) until a contact is felt.

        If the hand goes 4 cm past the wall's plane (in belief) without feeling anything (it passed
        over an edge), it comes back 5 cm and moves 3 cm toward the wall's centre (on the socket: the
        socket's centre) before trying again.
        """
        self.activity = "press"
        fine = self.perception.fine_on
        for _ in range(5):
            start = self.perception.odometry[0]
            reach = max(float(self._believed(fine)[0]), 0.0) + 0.04
            while start - self.perception.odometry[0] < reach:
                if self.feature:
                    return
                yield np.array([-speed, *lateral])
            for _ in range(int(0.05 / speed / self.dt)):
                yield np.array([speed, 0.0, 0.0])
            goal = self._socket_yz if fine else self.world.wall.centre[1:]
            centre = _unit(goal - self._believed_yz(fine))
            for _ in range(int(0.03 / 0.05 / self.dt)):
                yield np.array([0.0, *(0.05 * centre)])

    def _jump(self, target: np.ndarray, height: float, fine: bool = False) -> Generator:
        """Lift off to ``height`` above the wall (belief), fly to above ``target`` (y, z), press down."""
        self.activity = "jump"
        p = self.profile
        speed = p.speed * self._pace
        x0 = self._believed(fine)[0]
        lifted = self.perception.odometry[0]
        while self.perception.odometry[0] - lifted < height - x0 + 0.002:
            yield self._command(0.7 * speed, np.zeros(2), 0.2 * speed)
        here = self._believed_yz(fine) - self.perception.odometry[1:]
        for _ in range(int(20.0 / self.dt)):
            delta = np.asarray(target) - (here + self.perception.odometry[1:])
            gap = float(np.linalg.norm(delta))
            if gap < 0.01:
                break
            v = min(speed, max(2.0 * gap, 0.03))
            yield self._command(0.0, delta / gap * v, v)
        yield from self._press_down(np.zeros(2), 0.6 * speed)
        return "landed" if self.feature else "timeout"

    def _spiral(self, leg: float = 0.04) -> Generator:
        """A square spiral on the wall (legs L, L, 2L, 2L, ...) until an edge or a lost contact."""
        self.activity = "spiral"
        directions = [np.array(d) for d in ((0.0, 1.0), (1.0, 0.0), (0.0, -1.0), (-1.0, 0.0))]
        start = int(self.rng.integers(4))
        for k in range(40):
            length = leg * (k // 2 + 1)
            event = yield from self._slide(directions[(start + k) % 4], distance=length)
            if event in ("edge", "lost", "socket"):
                return event
        return "distance"

    def _wander(self) -> Generator:
        """Random slides on the wall until an edge or a lost contact."""
        self.activity = "wander"
        for _ in range(20):
            angle = self.rng.uniform(0, 2 * np.pi)
            event = yield from self._slide(np.array([math.cos(angle), math.sin(angle)]),
                                           distance=float(self.rng.uniform(0.05, 0.25)))
            yield from self._pause()
            if event in ("edge", "lost", "socket"):
                return event
        return "distance"

    # -- the search ---------------------------------------------------------------------------
    def _localised(self) -> bool:
        spread = self._spread()
        return bool(spread[1] < self.profile.confidence and spread[2] < self.profile.confidence)

    def _at_socket(self) -> bool:
        """Whether the teacher believes it touches the socket (and starts its fine filter)."""
        return self.perception.start_fine(0.5)

    def _found(self, event: str) -> bool:
        """Whether a slide's event means the socket was found."""
        return event == "socket" or (event == "edge" and self._at_socket())

    def _to_edge(self, direction: tuple[float, float]) -> Generator:
        """Slide to an edge of the wall in ``direction``: "socket" if the socket was met on the way,
        "lost" at the edge (slid off it and felt it), else the slide's event.

        Sliding off another edge (the hand drifted) is recovered from and the slide goes on.
        """
        self.activity = "to-edge"
        heading = _unit(np.array(direction, dtype=float))
        event = "distance"
        for _ in range(4):
            event = yield from self._slide(heading, distance=1.2)
            if self._found(event):
                return "socket"
            if event != "lost" or float(self._last_inward @ heading) < -0.5:
                return event
        return event

    def _side(self) -> float:
        """+1 when the plug is believed left (+y) of the socket, else −1."""
        return 1.0 if self._believed_yz()[0] >= self._socket_yz[0] else -1.0

    def _sweep(self) -> Generator:
        """Slide to the socket's height, then across toward it until its side is felt (True).

        When the believed height is uncertain the sweep zig-zags over ± twice its standard deviation
        (up to 6 cm). A sweep that slides off a side edge turns back (now localised in y); one that
        covers the distance without meeting the socket shifts its height (a raster) and sweeps back.
        """
        self.activity = "sweep"
        p = self.profile
        z0 = self._socket_yz[1]
        heights = (0.0, 0.03, -0.03, 0.06, -0.06, 0.0)
        direction = -self._side()
        for k in range(len(heights)):
            here = self._believed_yz()
            target = np.array([here[0], z0 + heights[k] + self.rng.normal(0.0, 0.005)])
            event = yield from self._slide(target=target, tolerance=0.008)
            if self._found(event):
                return True
            yield from self._pause()
            here = self._believed_yz()
            gap = abs(here[0] - self._socket_yz[0])
            if k == 0 or gap > self._half + 0.02:
                direction = -self._side()
            length = gap + self._half + 0.15
            speed = p.slide_speed * self._pace
            amplitude = float(np.clip(2.0 * self._spread()[2] - (self._half - 0.01), 0.0, 0.06))
            if amplitude < 0.01:
                event = yield from self._slide(np.array([direction, 0.0]), distance=length, speed=speed)
            else:  # zig-zag legs at 45 degrees, the first from the middle
                sign = self.rng.choice([-1.0, 1.0])
                covered, leg = 0.0, amplitude
                while covered < length:
                    event = yield from self._slide(np.array([direction, sign]), distance=leg * math.sqrt(2),
                                                   speed=speed)
                    if event != "distance":
                        break
                    covered += leg
                    leg, sign = 2.0 * amplitude, -sign
            if self._found(event):
                return True
            if event == "lost":
                direction = -direction
        return False

    def _jump_to_socket(self) -> Generator:
        """Lift off the wall, fly to in front of the believed socket, press down (True if on it)."""
        event = yield from self._jump(self._socket_yz.copy(), self.profile.lift)
        return event == "landed" and self._at_socket()

    def _explore(self) -> Generator:
        """The strategy's way of finding the socket from the first contact with the wall (True if found)."""
        s = self.profile.strategy
        rng = self.rng
        if s in ("corner", "top-edge", "top-jump", "jump"):
            event = yield from self._to_edge((0.0, 1.0))
            if event == "socket":
                return True
            yield from self._recover_offset((0.0, -1.0))
        if s == "bottom-edge":
            event = yield from self._to_edge((0.0, -1.0))
            if event == "socket":
                return True
            yield from self._recover_offset((0.0, 1.0))
        if s in ("corner", "side-edge", "jump") or (s == "top-jump" and rng.random() < 0.6):
            side = -1.0 if s == "jump" else self._side()
            keep_off = 0.0 if s == "side-edge" else -0.06
            yield from self._pause()
            event = yield from self._to_edge((side, keep_off))
            if event == "socket":
                return True
        if s == "spiral":
            for _ in range(4):
                event = yield from self._spiral()
                if self._found(event):
                    return True
                if event in ("edge", "lost"):
                    break
        if s == "wander":
            for _ in range(6):
                event = yield from self._wander()
                if self._found(event):
                    return True
                if self._localised():
                    break
        yield from self._pause()
        if s in ("jump", "top-jump"):
            found = yield from self._jump_to_socket()
            if found:
                return True
        found = yield from self._sweep()
        return found

    def _recover_offset(self, direction: tuple[float, float], distance: float = 0.03) -> Generator:
        """Slide ``distance`` away from an edge just felt, so that later slides along it stay on the wall."""
        yield from self._slide(np.array(direction, dtype=float), distance=distance)

    def _session(self) -> Generator:
        """The whole trial: approach, explore, connect; search again after a failed connection."""
        s = self.profile.strategy
        if s in ("top-edge", "top-jump"):
            aim = np.array([0.0, -0.03])
        elif s == "direct":
            aim = np.array([0.0, -0.25])
        else:
            aim = self.rng.normal([0.0, -0.08], 0.04)
        if self._beside_socket:
            aim = np.zeros(2)  # straight onto the wall where it is
        yield from self._approach(aim)
        while True:
            self.phase = "search"
            found = (yield from self._sweep()) if self._beside_socket else (yield from self._explore())
            while found:
                self.phase = "connect"
                yield from self._connect()
                self.perception.stop_fine()
                self.phase = "search"
                found = yield from self._sweep()

    # -- the connection -----------------------------------------------------------------------
    def _connect(self) -> Generator:
        """On the socket: climb onto its face, localise the holes, go there and push; wiggle, retry."""
        p = self.profile
        speed = p.connect_speed * self._pace
        started = self.steps
        failures, just_failed = 0, False
        best, best_at = np.inf, self.steps
        while self.steps - started < 40.0 / self.dt:
            if not self.perception.fine_consistent():
                return
            belief = self._believed(fine=True)
            if np.any(np.abs(belief[1:] - self._socket_yz) > _FINE_HALF_WIDTH - 0.003):
                return  # believed off the socket's neighbourhood: search again
            yield from self._pause()
            if belief[0] < self.world.socket_face_x - 0.003:
                self.activity = "climb"
                yield from self._climb(speed)
                continue
            spread = self._spread(fine=True)
            if max(spread[1:]) < 0.8 * best:
                best, best_at = max(spread[1:]), self.steps
            elif (self.steps - best_at) * self.dt > 12.0:
                # no progress for a while: start again from in front of the socket (Fig. 4.17)
                self.activity = "reposition"
                yield from self._reposition(speed)
                best, best_at = np.inf, self.steps
                continue
            # At the holes' depth (down in socket B's funnel, or on a flat face) a loose belief will do:
            # push and wiggle there.
            deep = abs(belief[0] - self.world.socket_face_x) < 0.0015 and max(spread[1:]) < 4.0 * p.precision
            if (max(spread[1], spread[2]) > 2.0 * p.precision and not deep) or just_failed:
                # uncertain, or the holes were not where believed: feel a feature before trying again
                self.activity = "feel"
                yield from self._feel(spread, speed)
                just_failed = False
                continue
            self.activity = "insert"
            yield from self._insert(speed)
            failures += 1
            just_failed = True

    def _lift(self, height: float, speed: float) -> Generator:
        """Move the hand ``height`` m away from the wall (perceived)."""
        lifted = self.perception.odometry[0]
        while self.perception.odometry[0] - lifted < height:
            yield self._command(speed, np.zeros(2), 0.1 * speed)

    def _over_to(self, goal: np.ndarray, speed: float, timeout: float = 4.0) -> Generator:
        """Off the surface, move to the believed ``goal`` (y, z) (dead reckoning from the belief at the
        start), lifting 5 mm more whenever an edge is in the way; then press down."""
        here = self._believed_yz(fine=True) - self.perception.odometry[1:]
        for _ in range(int(timeout / self.dt)):
            delta = goal - (here + self.perception.odometry[1:])
            if np.linalg.norm(delta) < 0.002:
                break
            if self._edge_against(delta):  # still below the top of what is in the way
                yield from self._lift(0.005, speed)
            yield self._command(0.0, _unit(delta) * speed, speed)
        yield from self._press_down(np.zeros(2), speed)

    def _reposition(self, speed: float) -> Generator:
        """Lift off the socket, move to in front of its believed centre, and press down onto it again."""
        yield from self._lift(self._socket_top + 0.015 - float(self._believed(fine=True)[0]), 2.0 * speed)
        yield from self._over_to(self._socket_yz + self.rng.normal(0.0, 0.005, 2), 2.0 * speed)

    def _climb(self, speed: float) -> Generator:
        """From the wall beside the socket onto its face: lift over it, move 2.5 cm in, press down."""
        yield from self._lift(self._socket_top + 0.008, 2.0 * speed)
        here = self._believed_yz(fine=True)
        inward = self._socket_yz - here
        yield from self._over_to(here + _unit(inward) * min(0.025, float(np.linalg.norm(inward))), 2.0 * speed,
                                 timeout=5.0)

    def _feel(self, spread: np.ndarray, speed: float) -> Generator:
        """Slide across the socket toward its believed centre and 3 cm past it, to feel a feature: from
        outside, socket A's ring or socket B's funnel lies across the way; from inside, their far wall;
        on socket C, the far edge of the face. Half the time the slide goes along the least certain
        axis only, and a quarter of the time 1-4 cm in a random direction (a person does not repeat one
        move forever). An edge in the way toward the centre is felt, then hopped over."""
        offset = self._believed_yz(fine=True) - self._socket_yz
        if self.rng.random() < 0.25:  # now and then somewhere else: a person does not repeat one move forever
            angle = self.rng.uniform(0.0, 2.0 * np.pi)
            direction = np.array([math.cos(angle), math.sin(angle)])
            distance = float(self.rng.uniform(0.01, 0.04))
        elif self.rng.random() < 0.5:
            axis = int(np.argmax(spread[1:]))
            direction = np.zeros(2)
            direction[axis] = -np.sign(offset[axis]) if abs(offset[axis]) > 0.002 else self.rng.choice([-1.0, 1.0])
            distance = abs(float(offset[axis])) + 0.03
        else:
            angle = self.rng.normal(0.0, 0.3)
            rotation = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
            direction = rotation @ (_unit(-offset) if np.linalg.norm(offset) > 0.002 else np.array([0.0, 1.0]))
            distance = float(np.linalg.norm(offset)) + 0.03
        event = yield from self._slide(direction, distance=distance, speed=speed, fine=True)
        if event == "edge":
            for _ in range(int(0.3 / self.dt)):  # feel it a moment
                yield self._command(-self.profile.press_speed, direction * 0.3 * speed, speed)
            offset = self._believed_yz(fine=True) - self._socket_yz
            if float(offset @ direction) < -0.008:  # the centre lies beyond the edge: hop over
                yield from self._hop(speed, self._socket_yz.copy())

    def _insert(self, speed: float) -> Generator:
        """Move to the believed holes (hopping over edges), push, then wiggle for ``patience`` seconds."""
        p = self.profile
        aim = self._socket_yz + self.rng.normal(0.0, p.aim_noise, 2)
        for _ in range(3):
            event = yield from self._slide(target=aim, speed=speed, fine=True, tolerance=0.0008, timeout=8.0)
            if event != "edge":
                break
            yield from self._hop(speed, aim)
        # push and wiggle: a circle growing from 0.5 to 3 mm around the believed holes
        here = self._believed_yz(fine=True) - self.perception.odometry[1:]
        steps = int(p.patience / self.dt)
        for k in range(steps):
            radius = 0.0005 + 0.0025 * k / steps
            angle = 2 * np.pi * k * self.dt / 0.8
            goal = aim + radius * np.array([math.cos(angle), math.sin(angle)])
            delta = goal - (here + self.perception.odometry[1:])
            yield np.array([-p.press_speed, *(np.clip(delta / 0.05, -0.02, 0.02))])

    def _hop(self, speed: float, target: np.ndarray) -> Generator:
        """Lift over an edge in the way (6 mm; beside the socket, over its face), move over toward
        ``target`` (up to 3 cm), press down."""
        yield from self._lift(max(0.006, self._socket_top + 0.006 - float(self._believed(fine=True)[0])),
                              2.0 * speed)
        here = self._believed_yz(fine=True)
        toward = np.asarray(target) - here
        yield from self._over_to(here + _unit(toward) * min(0.03, float(np.linalg.norm(toward))), 1.5 * speed)


# -- trials and the protocol -------------------------------------------------------------------
@dataclass(frozen=True)
class TrialSpec:
    """One trial of the protocol: who, with which socket, when in the session."""

    teacher: int
    group: str
    socket: str
    trial: int  # 1..2 × trials_per_socket, in session order
    block: int  # 1 (first socket) or 2


def protocol_schedule(trials_per_socket: int = 15, teachers: Iterable[int] = tuple(range(1, 11))) -> list[TrialSpec]:
    """The trials of §4.3.1: group A starts with socket A, group B with socket B, then they swap."""
    if isinstance(trials_per_socket, bool) or not isinstance(trials_per_socket, (int, np.integer)) \
            or trials_per_socket < 1:
        raise ValueError(f"trials_per_socket must be a positive int, got {trials_per_socket!r}")
    teachers = tuple(int(t) for t in teachers)
    unknown = [t for t in teachers if t not in PROFILES]
    if unknown or not teachers:
        raise ValueError(f"teachers must be among {teacher_ids()}, got {list(teachers)}")
    specs = []
    for t in teachers:
        group = "A" if t in GROUPS["A"] else "B"
        order = ("A", "B") if group == "A" else ("B", "A")
        for block, socket in enumerate(order, start=1):
            for k in range(trials_per_socket):
                specs.append(TrialSpec(t, group, socket, (block - 1) * trials_per_socket + k + 1, block))
    return specs


def run_trial(teacher: Teacher, spec: TrialSpec, seed: np.random.SeedSequence, *,
              time_limit: float = PROTOCOL_TIME_LIMIT,
              env_options: dict | None = None) -> Demonstration:
    """Simulate one trial and record it at 100 Hz as a :class:`Demonstration`.

    The start is drawn uniformly from the start region; the environment (``termination="connect"``)
    and the teacher get independent streams of ``seed``.
    """
    env_seed, teacher_seed, start_seed = seed.spawn(3)
    options = dict(env_options or {})
    config = SearchConfig(socket=spec.socket, start=None, termination="connect",
                          max_steps=max(int(round(time_limit / 0.01)), 1), **options)
    start = np.random.default_rng(start_seed).uniform(*np.array(config.start_region))
    env = SearchEnv(config, seed=np.random.default_rng(env_seed))
    teacher.reset(env.world, np.random.default_rng(teacher_seed), trial=spec.trial - 1, dt=config.dt)
    ts = env.reset(start=start)
    keys = ("velocity", "angular_velocity", "wrench", "true_position")
    rows = {k: [ts.observation[k]] for k in keys}
    features, times = [ts.observation["feature"]], [ts.observation["time"]]
    edge_at = 0 if ts.observation["socket_edge"] else None
    while not ts.last():
        ts = env.step(teacher.act(ts.observation))
        obs = ts.observation
        for k in keys:
            rows[k].append(obs[k])
        features.append(obs["feature"])
        times.append(obs["time"])
        if edge_at is None and obs["socket_edge"]:
            edge_at = len(times) - 1
    connected = bool(ts.observation["connected"])
    meta = {
        "teacher": spec.teacher, "group": spec.group, "socket": spec.socket, "trial": spec.trial,
        "block": spec.block, "success": connected, "source": SOURCE, "strategy": teacher.profile.strategy,
        "start": start.tolist(), "socket_position": env.world.socket_position.tolist(),
    }
    return Demonstration(
        time=np.array(times), velocity=np.array(rows["velocity"]), angular_velocity=np.array(rows["angular_velocity"]),
        wrench=np.array(rows["wrench"]), feature=np.array(features, dtype=np.int64),
        true_position=np.array(rows["true_position"]), meta=meta, edge_at=edge_at,
        connected_at=len(times) - 1 if connected else None,
    )


def _trial_seed(seed: int, spec: TrialSpec) -> np.random.SeedSequence:
    return np.random.SeedSequence(int(seed), spawn_key=(spec.teacher, spec.trial))


def _run_teacher(seed: int, specs: list[TrialSpec], time_limit: float, env_options: dict | None,
                 overrides: dict | None) -> list[Demonstration]:
    teacher = make_teacher(specs[0].teacher, **(overrides or {}))
    return [run_trial(teacher, spec, _trial_seed(seed, spec), time_limit=time_limit, env_options=env_options)
            for spec in specs]


_CHUNK = 3  # trials of one teacher per worker task


def run_protocol(seed: int = 0, trials_per_socket: int = 15, *, teachers: Iterable[int] = tuple(range(1, 11)),
                 time_limit: float = PROTOCOL_TIME_LIMIT, n_jobs: int = 1, env_options: dict | None = None,
                 overrides: dict[int, dict] | None = None, blocks: Iterable[int] = (1, 2),
                 trial_numbers: Iterable[int] | None = None,
                 progress: Callable[[int], Any] | None = None) -> DemoSet:
    """The demonstration protocol of §4.3.1 with the simulated teachers.

    Parameters
    ----------
    seed : int
        Root seed; trial (teacher t, trial k) is seeded by ``SeedSequence(seed, spawn_key=(t, k))``, so
        the result does not depend on ``n_jobs``.
    trials_per_socket : int
        Trials on each socket (15 in the thesis: 300 demonstrations in all).
    teachers : iterable of int
        Which teachers take part (default all ten).
    time_limit : float
        Seconds before a trial is abandoned (then ``success`` is False).
    n_jobs : int
        joblib worker processes (tasks of a few trials of one teacher, the slowest teachers first).
    env_options : dict, optional
        Extra :class:`~pbdpomdp.envs.search.SearchConfig` fields (noise levels ...).
    overrides : dict, optional
        Per-teacher profile changes, ``{teacher: {field: value}}``.
    blocks : iterable of int
        Which socket blocks to run (1: the first socket, 2: the other).
    trial_numbers : iterable of int, optional
        Which trials (numbers 1..2 × trials_per_socket in session order) to run; default all. A part
        of the protocol gives the same demonstrations as the whole one.
    progress : callable, optional
        Called with the number of trials just finished (e.g. a tqdm bar's ``update``).

    Returns
    -------
    DemoSet
        The demonstrations in schedule order, with the protocol in its metadata.
    """
    if not (isinstance(seed, (int, np.integer)) and not isinstance(seed, bool) and seed >= 0):
        raise ValueError(f"seed must be a non-negative int, got {seed!r}")
    if not (math.isfinite(time_limit) and time_limit > 0):
        raise ValueError(f"time_limit must be positive, got {time_limit!r}")
    if isinstance(n_jobs, bool) or not isinstance(n_jobs, (int, np.integer)) or n_jobs == 0:
        raise ValueError(f"n_jobs must be a non-zero int, got {n_jobs!r}")
    overrides = dict(overrides or {})
    blocks = tuple(int(b) for b in blocks)
    if not blocks or any(b not in (1, 2) for b in blocks):
        raise ValueError(f"blocks must be among (1, 2), got {blocks}")
    wanted = None if trial_numbers is None else {int(k) for k in trial_numbers}
    schedule = [s for s in protocol_schedule(trials_per_socket, teachers)
                if s.block in blocks and (wanted is None or s.trial in wanted)]
    if not schedule:
        raise ValueError(f"no trial of the protocol is selected (blocks {blocks}, trials {sorted(wanted or [])})")
    tasks: list[list[TrialSpec]] = []
    for spec in schedule:
        last = tasks[-1] if tasks else None
        if last and (last[0].teacher, last[0].block) == (spec.teacher, spec.block) and len(last) < _CHUNK:
            last.append(spec)
        else:
            tasks.append([spec])
    tasks.sort(key=lambda task: task[0].teacher not in WORST)  # the slowest first: the workers end together
    arguments = [(int(seed), task, float(time_limit), env_options, overrides.get(task[0].teacher)) for task in tasks]
    if n_jobs == 1:
        results = (_run_teacher(*a) for a in arguments)
    else:
        from joblib import Parallel, delayed

        results = Parallel(n_jobs=n_jobs, return_as="generator_unordered")(delayed(_run_teacher)(*a) for a in arguments)
    done = {}
    for chunk in results:
        done.update({(d.meta["teacher"], d.meta["trial"]): d for d in chunk})
        if progress is not None:
            progress(len(chunk))
    demos = [done[(s.teacher, s.trial)] for s in schedule]
    meta = {
        "protocol": "pbdpomdp.envs.teachers.run_protocol", "seed": int(seed),
        "trials_per_socket": int(trials_per_socket), "teachers": sorted({s.teacher for s in schedule}),
        "blocks": list(blocks),
        "time_limit": float(time_limit), "groups": {k: list(v) for k, v in GROUPS.items()},
        "start_region": [list(c) for c in START_REGION], "source": SOURCE, "version": __version__,
        "env_options": dict(env_options or {}),
        "profiles": {str(t): make_teacher(t, **overrides.get(t, {})).profile.to_json()
                     for t in sorted({s.teacher for s in schedule})},
    }
    return DemoSet(demos, meta)
