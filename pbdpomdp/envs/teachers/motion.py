"""How a simulated teacher's hand moves: velocity commands and the motion primitives its strategies use.

:class:`HandMotion` is the base of :class:`~pbdpomdp.envs.teachers.strategies.Teacher`. Its primitives
are generators of commanded velocities (3,) m/s, one per step, that read only the teacher's own
senses (the last contact feature) and beliefs (:class:`~pbdpomdp.envs.teachers.perception.Perception`):
walking to the wall, sliding on it (pressing along −x) until an event, recovering after sliding off
an edge, pressing down, lifting off, jumping and hopping over edges. The hand's heading wobbles (an
Ornstein–Uhlenbeck process) and it hesitates now and then.
"""
from __future__ import annotations

import math
from typing import Generator

import numpy as np

from pbdpomdp.envs.teachers.perception import EDGE_MASK, EDGE_SIDES, NOISE_ROWS, SURFACE, Perception
from pbdpomdp.envs.teachers.profiles import TeacherProfile
from pbdpomdp.world import World

__all__ = ["HandMotion", "unit"]


def unit(vector: np.ndarray) -> np.ndarray:
    """``vector`` normalised (zeros if it is (nearly) zero)."""
    norm = float(np.linalg.norm(vector))
    return vector / norm if norm > 1e-12 else np.zeros_like(vector)


class HandMotion:
    """The hand's motion primitives, on the state that :meth:`Teacher.reset
    <pbdpomdp.envs.teachers.strategies.Teacher.reset>` sets up for a trial.

    That state: ``profile`` (:class:`~pbdpomdp.envs.teachers.profiles.TeacherProfile`), ``world``,
    ``perception`` (:class:`~pbdpomdp.envs.teachers.perception.Perception`), ``rng``, ``dt`` (s),
    ``feature`` / ``previous`` (the contact features felt at this and the previous step), ``steps``,
    ``_pace`` (the trial's relative speed), the wobble's state, ``_lost_steps``, ``_last_inward`` and
    the socket's geometry (``_socket_top``, ``_socket_yz`` (2,) m).
    """

    profile: TeacherProfile
    world: World
    perception: Perception
    rng: np.random.Generator
    dt: float

    # -- low-level motion ---------------------------------------------------------------------
    def _wobbled(self, lateral: np.ndarray, speed: float) -> np.ndarray:
        """Lateral velocity (2,) with the hand's heading wobble (OU, correlation 0.5 s)."""
        if self._wobble_row >= len(self._wobble_noise):
            self._wobble_noise = self.rng.standard_normal((NOISE_ROWS, 2)) * math.sqrt(2 * self.dt / 0.5)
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
        for bit, side in EDGE_SIDES.items():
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
            vx = -0.3 * p.press_speed if self.feature & SURFACE else 0.0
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
        direction = unit(np.array([-1.0, aim[0], aim[1]]))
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
                direction = unit(np.array([-1.0, 0.0, -0.1]))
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
        heading = unit(np.asarray(direction, dtype=float)) if direction is not None else np.zeros(2)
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
            if (self.feature & ~self.previous & EDGE_MASK) and not self.perception.fine_on and self._at_socket():
                return "socket"
            if not self.feature & SURFACE:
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
            return unit(self._socket_yz - self._believed_yz(fine=True)) if np.any(heading) else -heading
        here = self._believed_yz()
        lower, upper = self.world.wall.lower[1:], self.world.wall.upper[1:]
        inward = np.zeros(2)
        for axis in range(2):
            if here[axis] > upper[axis] - 0.015:
                inward[axis] -= 1.0
            elif here[axis] < lower[axis] + 0.015:
                inward[axis] += 1.0
        return unit(inward) if np.any(inward) else -heading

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
            if self._edge_against(inward) or self.feature & SURFACE:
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
        while self.perception.odometry[0] - lifted < lift and not self.feature & SURFACE:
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
            centre = unit(goal - self._believed_yz(fine))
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

    def _at_socket(self) -> bool:
        """Whether the teacher believes it touches the socket (and starts its fine filter)."""
        return self.perception.start_fine(0.5)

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
            yield self._command(0.0, unit(delta) * speed, speed)
        yield from self._press_down(np.zeros(2), speed)

    def _hop(self, speed: float, target: np.ndarray) -> Generator:
        """Lift over an edge in the way (6 mm; beside the socket, over its face), move over toward
        ``target`` (up to 3 cm), press down."""
        yield from self._lift(max(0.006, self._socket_top + 0.006 - float(self._believed(fine=True)[0])),
                              2.0 * speed)
        here = self._believed_yz(fine=True)
        toward = np.asarray(target) - here
        yield from self._over_to(here + unit(toward) * min(0.03, float(np.linalg.norm(toward))), 1.5 * speed)
