"""The ten simulated teachers' parameters (§4.3.1): strategy and proficiency of each, and their groups.

:class:`TeacherProfile` holds what distinguishes one simulated teacher from another (speeds, perception
errors, confidence, hesitation, tremor); :data:`PROFILES` registers the ten of the protocol, group A
(1-5) and group B (6-10), with #5 and #7 the two least proficient, as in the thesis (§4.6.3).
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

__all__ = ["TeacherProfile", "PROFILES", "STRATEGIES", "GROUPS", "WORST", "teacher_ids"]

#: How a teacher localises on the wall and heads for the socket (:mod:`~pbdpomdp.envs.teachers.strategies`).
STRATEGIES = ("corner", "side-edge", "top-edge", "top-jump", "jump", "spiral", "wander", "bottom-edge", "direct")
#: Group of each teacher and the socket it starts with (§4.3.1).
GROUPS = {"A": (1, 2, 3, 4, 5), "B": (6, 7, 8, 9, 10)}
#: The two least proficient teachers (as in §4.6.3).
WORST = (5, 7)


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
