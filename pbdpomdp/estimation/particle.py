"""The particle filter (sequential importance resampling) over the plug position (§4.3).

The same models as the point-mass filter (:mod:`pbdpomdp.estimation.models`), so that the two differ
only in how they represent p(x_t | y_{0:t}, ẋ_{0:t}): N particles x^i with log weights ℓ^i.

* predict — motion model p(x_t | x_{t−1}, ẋ_t): every particle moves by ẋ_t dt + w^i,
  w^i ~ N(0, q ‖ẋ_t dt‖ I) (:class:`~pbdpomdp.estimation.models.MotionModel`), and motion into a
  solid is stopped at its surface; the particles stay inside the grid box (the PMF's domain). See
  :func:`pbdpomdp.estimation._particle_kernels.move_blocked`.
* update — measurement model p(ỹ | x) = ε^{hamming(ỹ, h(x))} evaluated from the world's geometry at
  every particle (:meth:`~pbdpomdp.estimation.models.ContactLikelihood.log_at_points`): ℓ^i ← ℓ^i + log p(ỹ_t | x^i) − log Z with log Z = logsumexp(ℓ + log p) the
  returned log evidence (weights stay normalised in log space). As in the PMF, the same feature read
  again before the plug has moved ``measurement_length`` is skipped (log evidence 0).
  When the effective sample size ESS = 1 / Σ w_i² falls below ``ess_threshold`` · N the particles
  are resampled (multinomial, stratified, systematic or residual; :mod:`._resample_kernels`) and, with
  ``roughening`` K > 0, jittered by N(0, (K E_a N^{−1/3})²) per axis, E_a the cloud's extent along
  axis a (Gordon, Salmond and Smith 1993), the jitter stopped by solids like motion.
* recovery — when the particles that explain ỹ exactly hold less than ``recover_threshold`` of the
  weight, the measurement is unexplained: the cloud is spread by N(0, σ² I), σ = ``recovery_std``,
  doubling, until some weight explains ỹ, else restarted from the grid cells that explain it (as the
  PMF does); each recovery is logged and counted in ``recoveries_``.
* belief — the compression of the PMF (§4.3, "Belief state"): the weighted particles are binned on
  ``grid`` (:func:`~pbdpomdp.estimation.compress.histogram`) and compressed with
  :func:`~pbdpomdp.estimation.compress.compress` (MAP cell, entropy H = ½ ln((2πe)³ det Σ) by default).
  A belief is computed from the weighted particles before they are resampled.

Randomness comes only from the generator given to :meth:`ParticleFilter.reset`; a call refused with
``ValueError`` draws nothing and changes nothing.
"""
from __future__ import annotations

import logging
from typing import Literal

import numpy as np

from pbdpomdp.estimation import _particle_kernels as PK
from pbdpomdp.estimation import _resample_kernels as RK
from pbdpomdp.estimation.base import Belief, Grid, check_dt, check_feature, check_filter_options, check_velocity
from pbdpomdp.estimation.compress import compress
from pbdpomdp.estimation.models import ContactLikelihood, MotionModel
from pbdpomdp.world import PLUG_TIPS, Box, World

__all__ = ["ParticleFilter", "resample", "RESAMPLING_SCHEMES"]

log = logging.getLogger(__name__)

RESAMPLING_SCHEMES = RK.SCHEMES
_KERNELS = {"multinomial": RK.multinomial, "stratified": RK.stratified, "residual": RK.residual}
_SURFACE_EPS = 1e-12  # m: a stopped tip rests this far in front of the face (never strictly inside)
_PRIOR_ATTEMPTS = 64  # rejection rounds when sampling a box prior among solids


def resample(weights: np.ndarray, rng: np.random.Generator, scheme: str = "systematic",
             n: int | None = None) -> np.ndarray:
    """Ancestor indices (n,) int64 drawn from ``weights`` (N,) with a resampling ``scheme``.

    Parameters
    ----------
    weights : (N,) array
        Non-negative, finite, at least one positive; need not be normalised (any float dtype).
    rng : numpy.random.Generator
        Source of the uniforms (one for "systematic", n for the others).
    scheme : {"multinomial", "stratified", "systematic", "residual"}
    n : int, optional
        Number of indices (default N).
    """
    if scheme not in RESAMPLING_SCHEMES:
        raise ValueError(f"scheme must be one of {RESAMPLING_SCHEMES}, got {scheme!r}")
    if not isinstance(rng, np.random.Generator):
        raise ValueError(f"rng must be a numpy Generator, got {type(rng).__name__}")
    w = np.ascontiguousarray(weights, dtype=np.float64)
    if w.ndim != 1 or len(w) == 0:
        raise ValueError(f"weights must be a non-empty 1-D array, got shape {w.shape}")
    if not np.all(np.isfinite(w)) or np.any(w < 0) or not np.any(w > 0):
        raise ValueError("weights must be finite and non-negative with at least one positive")
    n = len(w) if n is None else int(n)
    if n < 1:
        raise ValueError(f"n must be positive, got {n}")
    uniforms = rng.random(RK.uniform_count(scheme, n))
    if scheme == "systematic":
        return RK.systematic(w, float(uniforms[0]), n)
    return _KERNELS[scheme](w, uniforms)


class ParticleFilter:
    """SIR particle filter implementing the :class:`~pbdpomdp.estimation.base.Filter` protocol.

    Parameters
    ----------
    world : World
        Geometry of the motion blocking and of the measurement model.
    n_particles : int
        N, number of particles.
    grid : Grid, optional
        Grid of the belief compression and the particles' domain (default :meth:`Grid.standard`).
    motion : MotionModel, optional
        Motion noise (default q = 1e-4 m²/m, as the PMF).
    band : float, optional
        Contact band of the measurement model, metres (default: half the grid resolution, as the PMF).
    miss : float
        Likelihood factor ε per disagreeing feature bit.
    resampling : {"multinomial", "stratified", "systematic", "residual"}
    ess_threshold : float
        Resample when ESS < ``ess_threshold`` · N (0: never, 1: after every applied update).
    roughening : float
        K of the post-resampling jitter (0: none).
    entropy : {"gaussian", "exact"}
        Entropy of the compressed belief (see :mod:`pbdpomdp.estimation.compress`).
    recover_threshold : float
        Weight of the explaining particles below which a measurement counts as unexplained.
    recovery_std : float
        First spread (metres) tried when recovering.
    measurement_length : float, optional
        Travel (metres) after which a repeated feature counts as a new measurement (default: half a
        grid cell, as the PMF); 0 applies every measurement.
    """

    def __init__(
        self,
        world: World,
        n_particles: int = 10_000,
        *,
        grid: Grid | None = None,
        motion: MotionModel | None = None,
        band: float | None = None,
        miss: float = 1e-3,
        resampling: str = "systematic",
        ess_threshold: float = 0.5,
        roughening: float = 0.0,
        entropy: Literal["gaussian", "exact"] = "gaussian",
        recover_threshold: float = 1e-12,
        recovery_std: float = 0.02,
        measurement_length: float | None = None,
    ) -> None:
        if not isinstance(world, World):
            raise ValueError(f"world must be a World, got {type(world).__name__}")
        if isinstance(n_particles, (bool, np.bool_)) or not isinstance(n_particles, (int, np.integer)) \
                or n_particles < 1:
            raise ValueError(f"n_particles must be a positive integer, got {n_particles!r}")
        if grid is not None and not isinstance(grid, Grid):
            raise ValueError(f"grid must be a Grid, got {type(grid).__name__}")
        if resampling not in RESAMPLING_SCHEMES:
            raise ValueError(f"resampling must be one of {RESAMPLING_SCHEMES}, got {resampling!r}")
        check_filter_options(entropy, recover_threshold, recovery_std, measurement_length)
        if not (np.isfinite(ess_threshold) and 0.0 <= ess_threshold <= 1.0):
            raise ValueError(f"ess_threshold must be in [0, 1], got {ess_threshold}")
        if not (np.isfinite(roughening) and roughening >= 0.0):
            raise ValueError(f"roughening must be finite and non-negative, got {roughening}")
        self.world = world
        self.n_particles = int(n_particles)
        self.grid = Grid.standard() if grid is None else grid
        self.motion = MotionModel() if motion is None else motion
        self.likelihood = ContactLikelihood(world, 0.5 * self.grid.resolution if band is None else band, miss)
        self.resampling = resampling
        self.ess_threshold = float(ess_threshold)
        self.roughening = float(roughening)
        self.entropy = entropy
        self.recover_threshold = float(recover_threshold)
        self.recovery_std = float(recovery_std)
        self.measurement_length = 0.5 * self.grid.resolution if measurement_length is None \
            else float(measurement_length)
        self._lower, self._upper = PK.solid_arrays(world)
        self._tips = np.ascontiguousarray(PLUG_TIPS, dtype=float)
        self._particles: np.ndarray | None = None

    # -- protocol -----------------------------------------------------------------------------
    def reset(self, prior: Box | np.ndarray, rng: np.random.Generator) -> None:
        """Draw N particles from a uniform density over the free part of a box, or from a pdf on the grid.

        Parameters
        ----------
        prior : Box or (nx, ny, nz) array
            A box inside the grid, or non-negative cell masses on ``grid`` (uniform inside each cell;
            a draw that falls into a solid is moved to its cell's centre).
        rng : numpy.random.Generator
            The filter's only source of randomness, kept until the next reset.
        """
        if not isinstance(rng, np.random.Generator):
            raise ValueError(f"rng must be a numpy Generator, got {type(rng).__name__}")
        if isinstance(prior, Box):
            if not (self.grid.contains(prior.lower) and self.grid.contains(prior.upper)):
                raise ValueError(f"prior box {prior.to_json()} is not inside the grid "
                                 f"[{self.grid.lower.tolist()}, {self.grid.upper.tolist()}]")
            particles = self._sample_box(prior, rng)
        else:
            particles = self._sample_pdf(self._check_pdf(prior), rng)
        self.rng_ = rng
        self._particles = particles
        self._log_weights = np.full(self.n_particles, -np.log(self.n_particles))
        self._noise = np.empty((self.n_particles, 3), dtype=np.float32)  # N(0, 1) draws; float32 halves their cost
        self._cache = None  # (histogram block, its first index, its sub-grid, belief) of the weighted particles
        self._travel = np.inf  # distance since the last applied measurement: the first one applies
        self._last_feature = -1
        self.recoveries_ = 0
        self.resamples_ = 0
        self.log_evidence_ = 0.0
        self.ess_ = float(self.n_particles)
        self.stopped_ = 0

    def predict(self, velocity: np.ndarray, dt: float) -> None:
        """Motion update with measured velocity (3,) m/s over ``dt`` s."""
        velocity = check_velocity(velocity)
        dt = check_dt(dt)
        self._require_reset()
        displacement = velocity * dt
        variance = self.motion.variance(displacement)
        self._travel += float(np.linalg.norm(displacement))
        if variance == 0.0 and not np.any(displacement):
            return
        if variance > 0.0:
            self.rng_.standard_normal(out=self._noise, dtype=np.float32)
        self.stopped_ = self._move(self._particles, displacement, np.sqrt(variance))
        self._cache = None

    def update(self, feature: int) -> float:
        """Measurement update with feature code ``feature``; returns log p(ỹ_t | ỹ_{0:t−1}, ẋ_{0:t})."""
        feature = check_feature(feature)
        self._require_reset()
        if feature == self._last_feature and self._travel < self.measurement_length:
            self.log_evidence_ = 0.0  # the same reading from (almost) the same place: skip it
            return 0.0
        self._last_feature = feature
        self._travel = 0.0
        log_likelihood = self.likelihood.log_at_points(self._particles, feature)
        weights = np.exp(self._log_weights)
        explained = float(weights[log_likelihood == 0.0].sum())  # the particles where h(x) = ỹ exactly
        if explained < self.recover_threshold:
            changed = self._recover(feature)
            log_evidence = float(np.log(max(explained, self.likelihood.miss**5)))
        else:
            log_evidence = self._reweight(log_likelihood)
            changed = True
        self.log_evidence_ = log_evidence
        if not changed:  # an ignored measurement leaves everything as it was
            return log_evidence
        self._cache = None
        weights = np.exp(self._log_weights)
        self.ess_ = float(1.0 / np.sum(weights * weights))
        if self.ess_ < self.ess_threshold * self.n_particles:
            self._cache = self._compress()  # the belief of the weighted particles, before resampling
            self._resample(weights)
        return log_evidence

    def belief(self) -> Belief:
        """Compressed belief [x̂^MAP, H] with mean and covariance (a frozen snapshot)."""
        return self._compressed()[3]

    # -- inspection ---------------------------------------------------------------------------
    @property
    def particles(self) -> np.ndarray:
        """Particle positions (N, 3), metres: a read-only copy."""
        self._require_reset()
        return _read_only(self._particles.copy())

    @property
    def weights(self) -> np.ndarray:
        """Normalised particle weights (N,): a read-only copy."""
        self._require_reset()
        out = np.exp(self._log_weights)
        return _read_only(out / out.sum())

    @property
    def pdf(self) -> np.ndarray:
        """The weighted particles binned on ``grid`` (nx, ny, nz), summing to 1: a read-only copy."""
        block, lo, _, _ = self._compressed()
        out = np.zeros(self.grid.shape)
        out[tuple(slice(l, l + n) for l, n in zip(lo, block.shape))] = block
        return _read_only(out)

    def log_likelihood(self, feature: int) -> np.ndarray:
        """log p(``feature`` | x^i) (N,) at the current particles (the measurement model, no update)."""
        self._require_reset()
        return self.likelihood.log_at_points(self._particles, feature)

    def density_at(self, position: np.ndarray) -> float:
        """Histogram density (1/m³) of the belief at ``position`` (3,); 0 outside the grid."""
        return self._mass_at(position) / self.grid.cell_volume

    def hpd_mass(self, position: np.ndarray) -> float:
        """Mass of the cells more probable than ``position``'s; below 0.9545 means inside the 2σ region.

        As :func:`pbdpomdp.estimation.compress.hpd_mass` on the histogram; 1 outside the grid.
        """
        level = self._mass_at(position)
        block = self._compressed()[0]
        if not bool(self.grid.contains(position)):
            return 1.0
        return min(float(block[block > level].sum()), 1.0)

    # -- internals ----------------------------------------------------------------------------
    def _require_reset(self) -> None:
        if self._particles is None:
            raise RuntimeError("call reset(prior, rng) before using the filter")

    def _move(self, particles: np.ndarray, displacement: np.ndarray, std: float) -> int:
        return PK.move_blocked(particles, displacement, self._noise, std, self._lower, self._upper,
                               self._tips, self.grid.lower, self.grid.upper, _SURFACE_EPS)

    def _reweight(self, log_likelihood: np.ndarray) -> float:
        """ℓ ← ℓ + log p(ỹ | x) − log Z; returns log Z."""
        log_weights = self._log_weights + log_likelihood
        log_z = _logsumexp(log_weights)
        self._log_weights = log_weights - log_z
        return log_z

    def _mass_at(self, position: np.ndarray) -> float:
        """Histogram mass of the grid cell holding ``position`` (0 outside the grid or the occupied box)."""
        position = _check_position(position)
        block, lo, _, _ = self._compressed()
        if not bool(self.grid.contains(position)):
            return 0.0
        index = self.grid.index_of(position) - lo
        if np.any(index < 0) or np.any(index >= block.shape):
            return 0.0
        return float(block[tuple(index)])

    def _compressed(self) -> tuple[np.ndarray, np.ndarray, Grid, Belief]:
        self._require_reset()
        if self._cache is None:
            self._cache = self._compress()
        return self._cache

    def _compress(self) -> tuple[np.ndarray, np.ndarray, Grid, Belief]:
        """(histogram block, its first cell index (3,), its sub-grid, belief) of the weighted particles."""
        block, lo, subgrid = binned(self._particles, np.exp(self._log_weights), self.grid)
        return block, lo, subgrid, compress(block, subgrid, entropy=self.entropy)

    def _resample(self, weights: np.ndarray) -> None:
        index = resample(weights, self.rng_, self.resampling)
        self._particles = np.ascontiguousarray(self._particles[index])
        self._log_weights = np.full(self.n_particles, -np.log(self.n_particles))
        self.resamples_ += 1
        if self.roughening > 0.0:
            extent = self._particles.max(axis=0) - self._particles.min(axis=0)
            std = self.roughening * extent * self.n_particles ** (-1.0 / 3.0)
            self.rng_.standard_normal(out=self._noise, dtype=np.float32)
            self._noise *= std.astype(np.float32)  # per-axis spread; unit scale in the kernel
            self._move(self._particles, np.zeros(3), 1.0)

    def _recover(self, feature: int) -> bool:
        """Spread the cloud until ``feature`` is explained (else restart from it) and reweight.

        Returns False when no cell of the grid explains ``feature`` and the measurement is ignored.
        """
        self.recoveries_ += 1
        weights = np.exp(self._log_weights)
        std = self.recovery_std
        diagonal = float(np.linalg.norm(self.grid.upper - self.grid.lower))
        while std <= diagonal:
            candidate = self._particles.copy()
            self.rng_.standard_normal(out=self._noise, dtype=np.float32)
            self._move(candidate, np.zeros(3), std)
            log_likelihood = self.likelihood.log_at_points(candidate, feature)
            if weights[log_likelihood == 0.0].sum() >= self.recover_threshold:
                log.warning("feature %d unexplained by the particles: recovered by spreading them by %.3f m",
                            feature, std)
                self._particles = candidate
                self._reweight(log_likelihood)
                return True
            std *= 2.0
        explains = self.likelihood.on_grid(self.grid).explained(feature)
        if explains.sum() > 0:
            log.warning("feature %d unexplained by the particles: restarted from the cells that explain it", feature)
            self._particles = self._sample_pdf(explains, self.rng_)
            self._log_weights = np.full(self.n_particles, -np.log(self.n_particles))
            self._reweight(self.likelihood.log_at_points(self._particles, feature))
            return True
        log.warning("feature %d is explained by no cell of the grid: measurement ignored", feature)
        return False

    def _check_pdf(self, prior: np.ndarray) -> np.ndarray:
        array = np.asarray(prior, dtype=float)
        if array.shape != self.grid.shape:
            raise ValueError(f"prior pdf must have the grid's shape {self.grid.shape}, got {array.shape}")
        if not np.all(np.isfinite(array)) or np.any(array < 0):
            raise ValueError("prior pdf must be finite and non-negative")
        free = self.world.is_free(self.grid.centres().reshape(-1, 3)).reshape(self.grid.shape)
        masses = array * free
        if masses.sum() <= 0:
            raise ValueError("prior pdf has no mass on free cells")
        return masses

    def _sample_pdf(self, masses: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """N particles from cell masses (free cells only), uniform inside each cell."""
        cells = RK.multinomial(np.ascontiguousarray(masses.ravel()), rng.random(self.n_particles))
        centres = self.grid.position_of(np.stack(np.unravel_index(cells, self.grid.shape), axis=1))
        res = self.grid.resolution
        particles = centres + rng.uniform(-0.5 * res, 0.5 * res, size=(self.n_particles, 3))
        blocked = ~self.world.is_free(particles)
        particles[blocked] = centres[blocked]  # a free cell's centre is a free position
        return np.ascontiguousarray(particles)

    def _sample_box(self, box: Box, rng: np.random.Generator) -> np.ndarray:
        """N particles uniform over the free positions of ``box`` (rejection sampling)."""
        particles = rng.uniform(box.lower, box.upper, size=(self.n_particles, 3))
        for _ in range(_PRIOR_ATTEMPTS):
            blocked = ~self.world.is_free(particles)
            if not blocked.any():
                return np.ascontiguousarray(particles)
            particles[blocked] = rng.uniform(box.lower, box.upper, size=(int(blocked.sum()), 3))
        raise ValueError(f"prior box {box.to_json()} holds (almost) no free position")


def binned(positions: np.ndarray, weights: np.ndarray, grid: Grid) -> tuple[np.ndarray, np.ndarray, Grid]:
    """:func:`~pbdpomdp.estimation.compress.histogram` restricted to the cells the points occupy.

    Returns the normalised block of masses (mx, my, mz), the grid index (3,) of its first cell and the
    sub-grid it covers; the block equals the histogram on ``grid`` over that index box (the same cell
    of every point as ``grid.index_of``), at a cost that grows with the points, not the grid.
    """
    block, lo = PK.bin_weights(np.ascontiguousarray(positions, dtype=float), np.ascontiguousarray(weights, dtype=float),
                               grid.lower, grid.resolution, np.array(grid.shape, dtype=np.int64))
    res = grid.resolution
    subgrid = Grid(grid.lower + lo * res, grid.lower + (lo + np.array(block.shape)) * res, res)
    return block, lo, subgrid


def _read_only(array: np.ndarray) -> np.ndarray:
    array.setflags(write=False)
    return array


def _logsumexp(values: np.ndarray) -> float:
    peak = float(values.max())
    return peak + float(np.log(np.sum(np.exp(values - peak))))


def _check_position(position: np.ndarray) -> np.ndarray:
    array = np.asarray(position, dtype=float)
    if array.shape != (3,) or not np.all(np.isfinite(array)):
        raise ValueError(f"position must be a finite (3,) array, got {np.asarray(position).tolist()}")
    return array
