"""Scripted plug paths from the world model alone, for testing and benchmarking filters.

A script is a list of :class:`Move` (a direction, followed until a feature bit is felt or a distance
is covered). The plug is moved kinematically: a step that would put a tip inside a solid is cut at
the surface (bisection along the blocked axis), so that a plug pushed against the wall slides along
it in contact, as in the authors' simulator. The measured velocity is the true displacement over dt
and the feature is :meth:`World.contact_feature` at the true position (no sensor noise).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pbdpomdp.world import World

__all__ = ["Move", "ScriptedPath", "run_script", "standard_script"]


@dataclass(frozen=True)
class Move:
    """Follow ``direction`` (3,) until ``feature & until`` is non-zero or ``distance`` m is covered."""

    direction: tuple[float, float, float]
    until: int = 0
    distance: float = np.inf

    def __post_init__(self) -> None:
        d = np.asarray(self.direction, dtype=float)
        if d.shape != (3,) or not np.all(np.isfinite(d)) or np.linalg.norm(d) == 0:
            raise ValueError(f"direction must be a non-zero finite (3,) vector, got {self.direction}")
        if self.until == 0 and not np.isfinite(self.distance):
            raise ValueError("a move needs a feature to stop at (until) or a finite distance")


@dataclass(frozen=True)
class ScriptedPath:
    """A path sampled every ``dt``: true positions (T, 3), measured velocities (T, 3), features (T,)."""

    positions: np.ndarray
    velocities: np.ndarray
    features: np.ndarray
    dt: float


def _step(world: World, x: np.ndarray, displacement: np.ndarray) -> np.ndarray:
    """Move by ``displacement`` axis by axis, stopping at the surface of any solid in the way."""
    x = x.copy()
    for axis in range(3):
        target = x.copy()
        target[axis] += displacement[axis]
        if world.is_free(target):
            x = target
            continue
        lo, hi = 0.0, 1.0  # fraction of the axis step that is free / blocked
        for _ in range(30):
            mid = 0.5 * (lo + hi)
            probe = x.copy()
            probe[axis] += mid * displacement[axis]
            if world.is_free(probe):
                lo = mid
            else:
                hi = mid
        x[axis] += lo * displacement[axis]
    return x


def run_script(world: World, start: np.ndarray, moves: list[Move], *, speed: float = 0.05,
               dt: float = 0.01, max_steps: int = 100_000) -> ScriptedPath:
    """Run ``moves`` from ``start`` (3,) at ``speed`` m/s sampled every ``dt`` s."""
    x = np.array(start, dtype=float)
    if not world.is_free(x):
        raise ValueError(f"start {x.tolist()} is inside a solid")
    positions, velocities, features = [], [], []
    for move in moves:
        direction = np.asarray(move.direction, dtype=float)
        direction = direction / np.linalg.norm(direction)
        travelled = 0.0
        while travelled < move.distance and len(positions) < max_steps:
            new = _step(world, x, direction * speed * dt)
            travelled += speed * dt
            feature = world.contact_feature(new)
            velocities.append((new - x) / dt)
            positions.append(new)
            features.append(feature)
            x = new
            if feature & move.until:
                break
    return ScriptedPath(np.array(positions), np.array(velocities), np.array(features, dtype=np.int64), dt)


def standard_script(start_y: float = 0.15, start_z: float = 0.10) -> tuple[np.ndarray, list[Move]]:
    """Approach the wall, slide down to the socket's height, slide to its edge, go onto it and connect.

    For socket A at the wall centre; the start must be left of the socket (start_y > 0.06).
    """
    start = np.array([0.45, start_y, start_z])
    moves = [
        Move((-1.0, 0.0, 0.0), until=1),  # approach until surface contact
        Move((-0.2, 0.0, -1.0), distance=start_z),  # slide down, pressing, to the socket's height
        Move((-0.2, -1.0, 0.0), until=2 | 4 | 8 | 16),  # slide right to the socket's edge
        Move((1.0, 0.0, 0.0), distance=0.02),  # lift off
        Move((0.0, -1.0, 0.0), distance=0.0526),  # over the holes (the edge is felt at y ≈ 0.0526)
        Move((-1.0, 0.0, 0.0), until=1),  # down onto the socket face
    ]
    return start, moves
