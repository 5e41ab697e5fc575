"""How a simulated teacher searches and connects: :class:`Teacher`, a strategy on top of the hand's moves.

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
"""
from __future__ import annotations

import math
from typing import Any, Generator

import numpy as np

from pbdpomdp.envs.search import START_REGION
from pbdpomdp.envs.teachers.motion import HandMotion, unit
from pbdpomdp.envs.teachers.perception import FINE_HALF_WIDTH, Perception
from pbdpomdp.envs.teachers.profiles import PROFILES, TeacherProfile, teacher_ids
from pbdpomdp.estimation import Belief
from pbdpomdp.world import Box, World

__all__ = ["Teacher", "make_teacher"]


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


class Teacher(HandMotion):
    """A simulated blindfolded teacher acting on its own belief (see the package and module docstrings).

    Use: ``teacher.reset(world, rng, trial=k)`` at the start of a trial, then ``command =
    teacher.act(observation)`` at every step with the environment's observation (only its
    ``velocity`` and ``feature`` are read).
    """

    def __init__(self, profile: TeacherProfile) -> None:
        if not isinstance(profile, TeacherProfile):
            raise ValueError(f"profile must be a TeacherProfile, got {type(profile).__name__}")
        self.profile = profile
        self._perceptions: dict[World, Perception] = {}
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
            self._perceptions[world] = Perception(world, self.profile)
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

    # -- search patterns ----------------------------------------------------------------------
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

    def _found(self, event: str) -> bool:
        """Whether a slide's event means the socket was found."""
        return event == "socket" or (event == "edge" and self._at_socket())

    def _to_edge(self, direction: tuple[float, float]) -> Generator:
        """Slide to an edge of the wall in ``direction``: "socket" if the socket was met on the way,
        "lost" at the edge (slid off it and felt it), else the slide's event.

        Sliding off another edge (the hand drifted) is recovered from and the slide goes on.
        """
        self.activity = "to-edge"
        heading = unit(np.array(direction, dtype=float))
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
            if np.any(np.abs(belief[1:] - self._socket_yz) > FINE_HALF_WIDTH - 0.003):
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

    def _reposition(self, speed: float) -> Generator:
        """Lift off the socket, move to in front of its believed centre, and press down onto it again."""
        yield from self._lift(self._socket_top + 0.015 - float(self._believed(fine=True)[0]), 2.0 * speed)
        yield from self._over_to(self._socket_yz + self.rng.normal(0.0, 0.005, 2), 2.0 * speed)

    def _climb(self, speed: float) -> Generator:
        """From the wall beside the socket onto its face: lift over it, move 2.5 cm in, press down."""
        yield from self._lift(self._socket_top + 0.008, 2.0 * speed)
        here = self._believed_yz(fine=True)
        inward = self._socket_yz - here
        yield from self._over_to(here + unit(inward) * min(0.025, float(np.linalg.norm(inward))), 2.0 * speed,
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
            direction = rotation @ (unit(-offset) if np.linalg.norm(offset) > 0.002 else np.array([0.0, 1.0]))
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
