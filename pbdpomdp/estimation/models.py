"""Motion and measurement models shared by every filter (so that filters differ only in representation).

Motion model p(x_t | x_{t−1}, ẋ_t) (§4.3): x_t = x_{t−1} + ẋ_t dt + w_t with isotropic Gaussian noise
w_t ~ N(0, σ_t² I) whose variance grows in proportion to the distance moved,
σ_t² = q ‖ẋ_t dt‖ ("motion noise proportional to velocity"). Because the variance is proportional to
the distance rather than to the step, the accumulated noise after a path of length L is q L whatever
the sampling rate. Mass (or particles) may not enter solid bodies: motion into a solid is stopped at
its surface.

Measurement model p(ỹ | x) (§4.3, Fig. 4.4 right): the five bits of the feature the world would produce
at x (:meth:`pbdpomdp.world.World.contact_feature` with a contact band) are compared with the measured
ones, each disagreeing bit costing a factor ε (``miss``): p(ỹ | x) = ε^{hamming(ỹ, h(x))}. It is high
where the world explains the measurement and low, never zero, elsewhere. On a grid, the likelihood of
a cell is the average of this over sub-samples of the cell, so that a surface crossing part of a cell
explains the measurement in proportion (see :class:`GridLikelihood`).
"""
from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from pbdpomdp.estimation._kernels import blocked_neighbours
from pbdpomdp.estimation.base import Grid, check_feature
from pbdpomdp.world import World

__all__ = ["MotionModel", "ContactLikelihood", "GridLikelihood", "POPCOUNT"]

#: Number of set bits of every 5-bit code.
POPCOUNT = np.array([bin(code).count("1") for code in range(32)], dtype=np.int64)


@dataclass(frozen=True)
class MotionModel:
    """Odometry with noise variance proportional to the distance moved.

    Parameters
    ----------
    noise_per_metre : float
        q in σ² = q ‖Δx‖, m² of variance per metre travelled (per axis). Default 1e-4: a standard
        deviation of 1 cm after 1 m of travel.
    """

    noise_per_metre: float = 1e-4

    def __post_init__(self) -> None:
        if not (np.isfinite(self.noise_per_metre) and self.noise_per_metre >= 0):
            raise ValueError(f"noise_per_metre must be finite and non-negative, got {self.noise_per_metre}")

    def variance(self, displacement: np.ndarray) -> float:
        """Per-axis noise variance (m²) of one step with displacement (3,) metres."""
        return self.noise_per_metre * float(np.linalg.norm(displacement))


@dataclass(frozen=True)
class ContactLikelihood:
    """p(ỹ | x) from the world's geometry.

    Parameters
    ----------
    world : World
    band : float
        Contact tolerance in metres passed to :meth:`World.contact_feature`: a plug centre within
        ``band`` of a surface explains a contact there.
    miss : float
        ε, the likelihood factor of each disagreeing feature bit (0 < ε < 1).
    """

    world: World
    band: float = 0.01
    miss: float = 1e-3

    def __post_init__(self) -> None:
        if not (np.isfinite(self.band) and self.band > 0):
            raise ValueError(f"band must be positive, got {self.band}")
        if not 0.0 < self.miss < 1.0:
            raise ValueError(f"miss must be in (0, 1), got {self.miss}")

    def at_points(self, positions: np.ndarray, feature: int) -> np.ndarray:
        """Likelihood (N,) of ``feature`` at plug centres ``positions`` (N, 3), from the geometry."""
        feature = check_feature(feature)
        codes = np.atleast_1d(self.world.contact_feature(positions, band=self.band))
        return self.miss ** POPCOUNT[codes ^ feature].astype(float)

    def log_at_points(self, positions: np.ndarray, feature: int) -> np.ndarray:
        """log p(ỹ | x) (N,) at ``positions`` (N, 3)."""
        feature = check_feature(feature)
        codes = np.atleast_1d(self.world.contact_feature(positions, band=self.band))
        return POPCOUNT[codes ^ feature] * np.log(self.miss)

    def on_grid(self, grid: Grid) -> "GridLikelihood":
        """The cell likelihoods on ``grid`` (cached per world, grid, band and miss)."""
        return _grid_likelihood(self.world, grid, self.band, self.miss)


class GridLikelihood:
    """Cell likelihoods of every feature code on one grid, computed lazily and cached.

    The world's feature is evaluated once on a lattice of half the grid spacing (two sub-samples per
    cell and axis, at ±res/4 from the centre). A cell's likelihood is the average of the per-point
    likelihoods of a 2 × 2 × 2 block of this lattice: its own block, or — for a density carried with
    a sub-cell offset o — the block shifted by round(2 o) half-cells, so the measurement model is
    evaluated where the mass actually is, within a quarter of a cell.

    Attributes
    ----------
    free : (nx, ny, nz) bool array, read-only
        Cells whose centre is a feasible plug position (no tip inside a solid).
    blocked : (3, 2, nx, ny, nz) uint8 array, read-only
        ``blocked[axis, 1]`` is 1 where the next cell along +axis is solid or off the grid,
        ``blocked[axis, 0]`` likewise along −axis (for the motion model's blocking).
    n_blocked : (nx, ny, nz) uint8 array, read-only
        Number of each cell's six neighbours that are solid or off the grid.
    """

    _MAX_TABLES = 64  # cached (feature, shift) tables; 2 MB each on the standard grid

    def __init__(self, world: World, grid: Grid, band: float, miss: float) -> None:
        self.grid = grid
        self.miss = miss
        centres = grid.centres().reshape(-1, 3)
        self.free = np.ascontiguousarray(world.is_free(centres).reshape(grid.shape))
        self.free.setflags(write=False)
        # blocked[axis, 0 | 1][c] = 1 where the cell c ∓/± one step along axis is solid or off the grid.
        self.blocked = np.stack([
            np.stack([_blocked(self.free, axis, -1), _blocked(self.free, axis, +1)]) for axis in range(3)
        ])
        self.blocked.setflags(write=False)
        self.n_blocked = np.ascontiguousarray(self.blocked.sum(axis=(0, 1), dtype=np.uint8))
        self.n_blocked.setflags(write=False)
        half = Grid(grid.lower, grid.upper, grid.resolution / 2)
        self._codes = world.contact_feature(half.centres().reshape(-1, 3), band=band).astype(np.uint8)
        self._codes = self._codes.reshape(half.shape)
        self._cache: dict[tuple[int, tuple[int, int, int]], np.ndarray] = {}

    def for_feature(self, feature: int, shift: tuple[int, int, int] = (0, 0, 0)) -> np.ndarray:
        """Read-only likelihood (nx, ny, nz) of ``feature`` in every cell (zero in solid cells).

        ``shift`` (each in −1, 0, 1) moves the evaluated block by half-cells, for a density whose
        sub-cell offset is about shift / 2 cells.
        """
        feature = check_feature(feature)
        key = (feature, tuple(int(s) for s in shift))
        table = self._cache.pop(key, None)
        if table is None:
            per_code = self.miss ** POPCOUNT[np.arange(32) ^ feature].astype(float)
            table = _block_average(per_code[self._codes], key[1], self.grid.shape)
            table = np.ascontiguousarray(np.where(self.free, table, 0.0))
            table.setflags(write=False)
            if len(self._cache) >= self._MAX_TABLES:
                self._cache.pop(next(iter(self._cache)))
        self._cache[key] = table  # most recently used last
        return table

    def explained(self, feature: int) -> np.ndarray:
        """Fraction (nx, ny, nz) of each cell's sub-samples whose feature is exactly ``feature``."""
        feature = check_feature(feature)
        exact = (self._codes == feature).astype(float)
        return _block_average(exact, (0, 0, 0), self.grid.shape) * self.free


def _block_average(lattice: np.ndarray, shift: tuple[int, int, int], shape: tuple[int, int, int]) -> np.ndarray:
    """Mean of the 2 × 2 × 2 blocks of a half-cell ``lattice`` (2nx, 2ny, 2nz), moved by ``shift`` half-cells."""
    padded = np.pad(lattice, 1, mode="edge")
    total = np.zeros(shape)
    nx, ny, nz = shape
    for dx in (0, 1):
        for dy in (0, 1):
            for dz in (0, 1):
                x0, y0, z0 = 1 + shift[0] + dx, 1 + shift[1] + dy, 1 + shift[2] + dz
                total += padded[x0:x0 + 2 * nx:2, y0:y0 + 2 * ny:2, z0:z0 + 2 * nz:2]
    return total / 8.0


def _blocked(free: np.ndarray, axis: int, sign: int) -> np.ndarray:
    step = [0, 0, 0]
    step[axis] = sign
    return blocked_neighbours(free, *step)


@functools.lru_cache(maxsize=8)
def _grid_likelihood(world: World, grid: Grid, band: float, miss: float) -> GridLikelihood:
    return GridLikelihood(world, grid, band, miss)
