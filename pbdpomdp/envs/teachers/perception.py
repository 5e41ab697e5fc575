r"""What a simulated teacher feels and believes: perceived hand velocity and two point-mass filters.

A teacher never reads the true position: it acts only on **its own belief**, the point-mass filter
of §4.3,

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
"""
from __future__ import annotations

import math

import numpy as np

from pbdpomdp.envs.teachers.profiles import TeacherProfile
from pbdpomdp.estimation import Belief, Grid, MotionModel, PointMassFilter
from pbdpomdp.world import Box, ContactFeature, World

__all__ = ["Perception", "coarse_grid", "fine_grid"]

#: Bits of the contact feature (:class:`~pbdpomdp.world.ContactFeature`) the teachers reason with.
SURFACE = int(ContactFeature.SURFACE)
#: Edge bit -> the side (y, z) of the plug the obstacle touches.
EDGE_SIDES = {int(ContactFeature.EDGE_POS_Y): (1.0, 0.0), int(ContactFeature.EDGE_NEG_Y): (-1.0, 0.0),
              int(ContactFeature.EDGE_POS_Z): (0.0, 1.0), int(ContactFeature.EDGE_NEG_Z): (0.0, -1.0)}
EDGE_MASK = sum(EDGE_SIDES)
_FINE_RESOLUTION = 0.0025
FINE_HALF_WIDTH = 0.06  # m, fine grid extent around the socket in y and z
NOISE_ROWS = 512  # perceptual noise variates drawn at a time
_BATCH = 16  # steps of perceived motion accumulated per filter update (a feature change flushes at once)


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
    half = np.array([0.0, FINE_HALF_WIDTH, FINE_HALF_WIDTH])
    return Grid(centre - half, centre + half + np.array([depth, 0.0, 0.0]), _FINE_RESOLUTION)


class Perception:
    """The teacher's senses and beliefs: perceived velocity, a coarse and a fine point-mass filter."""

    def __init__(self, world: World, profile: TeacherProfile) -> None:
        self.world = world
        self.profile = profile
        self.coarse_grid = coarse_grid()
        motion = MotionModel(profile.motion_noise)
        # A teacher who finds his belief contradicted spreads it widely at once (5 cm), not in small steps.
        # A person's estimate, not the method's compression: the belief rules from before (centroid mode,
        # the grid's border as a wall), so the teachers' trials stay what they were.
        self.coarse = PointMassFilter(world, self.coarse_grid, motion=motion, active_threshold=1e-8,
                                      mode="centroid", border="wall",
                                      noise_batch=0.25, recovery_std=0.05, measurement_length=0.01)
        self.fine_grid = fine_grid(world)
        self.fine = PointMassFilter(world, self.fine_grid, motion=motion, active_threshold=1e-8, noise_batch=0.25,
                                    mode="centroid", border="wall")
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
            self._noise = self.rng.standard_normal((NOISE_ROWS, 3))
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
            if usable & SURFACE and usable & EDGE_MASK and not self._predicted(self.coarse, usable):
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
            if feature & EDGE_MASK and not cells.explained(feature).any():
                usable = feature & ~EDGE_MASK
                for bit in EDGE_SIDES:
                    if feature & bit and cells.explained((feature & SURFACE) | bit).any():
                        usable = (feature & SURFACE) | bit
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
