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
a cell is the average of this over the sub-samples of the cell where the plug fits, so that a surface
crossing part of a cell explains the measurement in proportion (see :class:`GridLikelihood`).
"""
from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from pbdpomdp.estimation._kernels import blocked_neighbours, cell_likelihood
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
class ConvolutionMotionModel:
    """The authors' motion noise (their C++ point-mass filter, ``point_mass_filter.cpp``, ``motion_update``):
    no noise until the first contact; after it, every ``every`` metres of travel the density is convolved
    with a Gaussian of fixed per-axis ``kernel_variance`` (m²).

    The default 6e-5 m² (sd 7.7 mm) every 3 cm is about 20 times our :class:`MotionModel`'s q = 1e-4
    m²/m over the same 3 cm, as their kernel (``vel_conv_alpha`` = 0.01, up to 11 cells of 2.5 mm) gives
    at the teachers' speeds: an ablation option of the point-mass filter (its kernels apply it).
    Filters without a kernel for it (the particle filter) see no motion noise from it.
    """

    kernel_variance: float = 6e-5
    every: float = 0.03

    def __post_init__(self) -> None:
        for name in ("kernel_variance", "every"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be positive and finite, got {value}")

    def variance(self, displacement: np.ndarray) -> float:
        """Per-step variance (m²): none; the convolution is applied by the point-mass filter's kernel."""
        return 0.0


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
    cell and axis, at ±res/4 from the centre). A cell is *free* (may hold mass) when the plug fits at
    its centre or at one of its sub-samples — not only at its centre, so that a surface that misses
    the cell centres still has a layer of free cells that reaches it: otherwise a surface up to a whole
    cell beyond the last free centre (socket A's sides fall exactly on the 5 mm cell centres) is out of
    the reach of the mass and of the contact band. A cell's likelihood is the average of the
    per-point likelihoods over its 2 × 2 × 2 sub-samples where the plug fits (over all of them if it
    fits at none): its own block, or — for a density carried with a sub-cell offset o — the block
    shifted by round(2 o) half-cells.

    Attributes
    ----------
    free : (nx, ny, nz) bool array, read-only
        Cells holding a feasible plug position (no tip inside a solid) at their centre or a sub-sample.
    blocked : (3, 2, nx, ny, nz) uint8 array, read-only
        ``blocked[axis, 1]`` is 1 where the next cell along +axis is not free or off the grid,
        ``blocked[axis, 0]`` likewise along −axis (for the motion model's blocking).
    n_blocked : (nx, ny, nz) uint8 array, read-only
        Number of each cell's six neighbours that are not free or off the grid.
    blocked_open, n_blocked_open : the same arrays for an open border (a neighbour off the grid does not
        block: mass moved across the grid's border leaves it).
    """

    _CACHE_BYTES = 400e6  # cached (feature, shift) tables: 64 at 1 cm (2.3 MB each), 21 at 5 mm

    def __init__(self, world: World, grid: Grid, band: float, miss: float) -> None:
        self.grid = grid
        self.miss = miss
        centre_free = world.is_free(grid.centres().reshape(-1, 3)).reshape(grid.shape)
        self._codes, self._fits = _lattice(world, Grid(grid.lower, grid.upper, grid.resolution / 2), band)
        fits = self._fits.reshape(grid.shape[0], 2, grid.shape[1], 2, grid.shape[2], 2).any(axis=(1, 3, 5))
        self.free = np.ascontiguousarray(centre_free | fits)
        self.free.setflags(write=False)
        # blocked[axis, 0 | 1][c] = 1 where the cell c ∓/± one step along axis is not free or off the grid.
        self.blocked = np.stack([
            np.stack([_blocked(self.free, axis, -1), _blocked(self.free, axis, +1)]) for axis in range(3)
        ])
        self.blocked.setflags(write=False)
        self.n_blocked = np.ascontiguousarray(self.blocked.sum(axis=(0, 1), dtype=np.uint8))
        self.n_blocked.setflags(write=False)
        # The same with an open border: a neighbour off the grid blocks only where the plug would not fit
        # there (the wall behind a grid that ends at its face); elsewhere the mass leaves the grid.
        beyond = _free_beyond(world, grid, self.free)
        self.blocked_open = np.stack([
            np.stack([_blocked(self.free, axis, -1, beyond), _blocked(self.free, axis, +1, beyond)])
            for axis in range(3)
        ])
        self.blocked_open.setflags(write=False)
        self.n_blocked_open = np.ascontiguousarray(self.blocked_open.sum(axis=(0, 1), dtype=np.uint8))
        self.n_blocked_open.setflags(write=False)
        self._cache: dict[tuple[int, tuple[int, int, int]], np.ndarray] = {}
        self._max_tables = int(min(64, max(4, self._CACHE_BYTES // (8 * grid.size))))

    def for_feature(self, feature: int, shift: tuple[int, int, int] = (0, 0, 0)) -> np.ndarray:
        """Read-only likelihood (nx, ny, nz) of ``feature`` in every cell (zero in cells that are not free).

        ``shift`` (each in −1, 0, 1) moves the evaluated block by half-cells, for a density whose
        sub-cell offset is about shift / 2 cells.
        """
        feature = check_feature(feature)
        key = (feature, tuple(int(s) for s in shift))
        table = self._cache.pop(key, None)
        if table is None:
            if len(key[1]) != 3 or any(s not in (-1, 0, 1) for s in key[1]):
                raise ValueError(f"shift must be three of -1, 0, 1, got {shift}")
            table = self._average(self.miss ** POPCOUNT[np.arange(32) ^ feature].astype(float), key[1])
            table.setflags(write=False)
            while len(self._cache) >= self._max_tables:
                self._cache.pop(next(iter(self._cache)))
        self._cache[key] = table  # most recently used last
        return table

    def feature_tables(self) -> tuple[np.ndarray, np.ndarray]:
        """Every feature's cell likelihood stacked, (32, nx, ny, nz) read-only, and which are filled
        (32,) bool: the step kernels' view (:mod:`pbdpomdp.estimation._pmf_step`). Filled on first use
        of a feature by :meth:`fill_feature_table` (the pages of a table never filled are never touched)."""
        stack = self.__dict__.get("_stack")
        if stack is None:
            tables = np.empty((32, *self.grid.shape))
            tables.setflags(write=False)
            stack = self._stack = (tables, np.zeros(32, dtype=bool))
        return stack

    def fill_feature_table(self, feature: int) -> None:
        """Put :meth:`for_feature` (no shift) of ``feature`` into :meth:`feature_tables`, once."""
        tables, have = self.feature_tables()
        if not have[feature]:
            tables.setflags(write=True)
            tables[feature] = self.for_feature(feature)
            tables.setflags(write=False)
            have[feature] = True

    def explained(self, feature: int) -> np.ndarray:
        """Fraction (nx, ny, nz) of each cell's sub-samples (where the plug fits) whose feature is exactly ``feature``."""
        feature = check_feature(feature)
        return self._average((np.arange(32) == feature).astype(float), (0, 0, 0))

    def _average(self, per_code: np.ndarray, shift: tuple[int, int, int]) -> np.ndarray:
        out = np.empty(self.grid.shape)
        cell_likelihood(self._codes, self._fits, per_code, np.array(shift, dtype=np.int64), self.free, out)
        return out


_SLAB = 16  # lattice planes per slab when evaluating the world (bounds the memory of the points)


def _lattice(world: World, half: Grid, band: float) -> tuple[np.ndarray, np.ndarray]:
    """Feature codes (uint8) and whether the plug fits (bool) at the centres of the half-spacing grid."""
    axes = half.axes()
    codes = np.empty(half.shape, dtype=np.uint8)
    fits = np.empty(half.shape, dtype=bool)
    for start in range(0, half.shape[0], _SLAB):
        xs = axes[0][start:start + _SLAB]
        points = np.stack(np.meshgrid(xs, axes[1], axes[2], indexing="ij"), axis=-1).reshape(-1, 3)
        shape = (len(xs), half.shape[1], half.shape[2])
        codes[start:start + len(xs)] = world.contact_feature(points, band=band).astype(np.uint8).reshape(shape)
        fits[start:start + len(xs)] = world.is_free(points).reshape(shape)
    return codes, fits


def _blocked(free: np.ndarray, axis: int, sign: int, beyond: np.ndarray | None = None) -> np.ndarray:
    step = [0, 0, 0]
    step[axis] = sign
    return blocked_neighbours(free, *step, beyond)


def _free_beyond(world: World, grid: Grid, free: np.ndarray) -> np.ndarray:
    """(nx + 2, ny + 2, nz + 2) bool: ``free`` padded with one shell of cells outside the grid, each free
    when the plug fits at its centre or at one of its eight half-spacing sub-points (the rule of
    ``free`` inside the grid)."""
    padded = np.zeros(tuple(n + 2 for n in grid.shape), dtype=bool)
    padded[1:-1, 1:-1, 1:-1] = free
    res = grid.resolution
    axes = [grid.lower[a] + (np.arange(-1, n + 1) + 0.5) * res for a, n in enumerate(grid.shape)]
    shell = np.ones(padded.shape, dtype=bool)
    shell[1:-1, 1:-1, 1:-1] = False
    index = np.argwhere(shell)
    centres = np.stack([axes[a][index[:, a]] for a in range(3)], axis=1)
    offsets = np.array([[0.0, 0.0, 0.0]] + [[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    points = (centres[:, None, :] + 0.25 * res * offsets[None]).reshape(-1, 3)
    fits = np.asarray(world.is_free(points)).reshape(len(index), len(offsets)).any(axis=1)
    padded[tuple(index.T)] = fits
    return padded


@functools.lru_cache(maxsize=8)
def _grid_likelihood(world: World, grid: Grid, band: float, miss: float) -> GridLikelihood:
    return GridLikelihood(world, grid, band, miss)
