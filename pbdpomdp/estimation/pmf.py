"""The point-mass filter (PMF): a grid Bayes filter over the plug position (§4.3, Bergman 1999).

State: cell masses p_i on a :class:`~pbdpomdp.estimation.base.Grid` plus a sub-cell offset o (cells) of
the whole density. Recursion, per measured velocity ẋ_t and feature ỹ_t:

* predict — the displacement ẋ_t dt is added to o exactly; whenever o leaves [−½, ½) on an axis the
  masses move one whole cell along it (a cell whose target is solid or off the grid keeps its mass:
  the plug is stopped by the surface). So the shift is sub-cell and carried, not rounded away, and
  moving never smears the density (no numerical diffusion). Mass stopped by a surface sits at that
  surface: when most of it is held by a shift, the offset stays on the cell boundary instead of
  wrapping a cell beyond; and a new contact puts the offset along the contact normal where the
  touched surface cuts the most likely cell (a contact means the plug is at the surface). The motion noise N(0, q‖ẋ dt‖ I) of
  :class:`~pbdpomdp.estimation.models.MotionModel` is accumulated and applied as 7-point diffusion
  passes (variance 2a cells² per axis each, blocked by solids) once the pending variance reaches
  ``noise_batch`` cells²; until then it is added to the belief's covariance, so beliefs never miss it.
* update — p_i ← p_i L_i(ỹ) / Z with the cell likelihood L of
  :class:`~pbdpomdp.estimation.models.GridLikelihood` (cached per feature code): the mean over the
  cell's sub-samples where the plug fits (the offset is not used: the cell's extent stands for where
  its mass may be); log Z is the returned evidence. A cell holds mass when the plug fits at its
  centre or at one of its sub-samples, so every surface has a layer of cells that reaches it and
  explains touching it, wherever the grid falls (with free centres only, a surface could lie a whole
  cell beyond the last free centre: out of reach of the offset and of the contact band).
  Successive readings at 100 Hz are far from independent: the same feature read again before the
  plug has moved ``measurement_length`` (default half a cell) carries no new information and is
  skipped (log evidence 0); a changed feature is always applied.
  When no cell holding mass explains ỹ (their prior mass is below ``recover_threshold``), the filter
  recovers: it widens the density by diffusion (``recovery_std``, doubling) until 1 % of the mass
  explains ỹ, else restarts from the cells that explain ỹ; each recovery is logged and counted.
* optional active region — with ``active_threshold`` τ > 0 the work is limited to the bounding box of
  the cells holding at least τ, and the mass outside it (every such cell holds less than τ) is dropped;
  with τ = 1e-13 at most 2.5e-8 per update on the standard grid. The authors cropped their grid alike.
"""
from __future__ import annotations

import logging
import math
from typing import Literal

import numpy as np
from scipy import ndimage

from pbdpomdp.estimation import _kernels as K
from pbdpomdp.estimation.base import Belief, Grid, check_dt, check_filter_options, check_feature, check_velocity
from pbdpomdp.estimation.compress import _widened_entropy, compress, displaced, full_bbox, hpd_mass
from pbdpomdp.estimation.models import ContactLikelihood, MotionModel
from pbdpomdp.world import Box, World

__all__ = ["PointMassFilter", "ACTIVE_THRESHOLD"]

log = logging.getLogger(__name__)

#: Default τ of the active-region variant ("pmf-active").
ACTIVE_THRESHOLD = 1e-13
_MAX_PASS_VARIANCE = 0.25  # cells² per diffusion pass (a = 1/8), inside the positivity bound a ≤ 1/6
_STEPS = ((1, 0, 0), (0, 1, 0), (0, 0, 1))
_RECOVERY_TARGET = 0.01  # prior mass that must explain a measurement after a recovery's spreading
_PRESSED_OFFSET = 0.5 - 1e-9  # |offset| of mass pressed against a surface at its cell's boundary
# Contact bits -> (axis, side of the obstacle): the plug is pressed against a face on that side.
_CONTACT_SIDES = ((1, 0, -1), (2, 1, +1), (4, 1, -1), (8, 2, +1), (16, 2, -1))


def _blur(pdf: np.ndarray, bbox: np.ndarray, sigma: float, out: np.ndarray) -> None:
    """``out[...] = ndimage.gaussian_filter(pdf, sigma, mode="constant", truncate=3.0)`` for a ``pdf`` that
    is zero outside the index box ``bbox``, filtering only that box grown by the filter's radius.

    The same floats: every output cell of the grown box sees the same input values (zeros beyond the
    box, as beyond the grid in the constant mode) in every axis pass, and the cells beyond it are
    exactly zero in the whole-grid filter.
    """
    radius = int(3.0 * float(sigma) + 0.5) + 1  # gaussian_filter1d's int(truncate * sd + 0.5), and a cell
    view = tuple(slice(max(int(bbox[2 * a]) - radius, 0), min(int(bbox[2 * a + 1]) + radius, n))
                 for a, n in enumerate(pdf.shape))
    out[...] = 0.0
    out[view] = ndimage.gaussian_filter(pdf[view], sigma, mode="constant", truncate=3.0)


class PointMassFilter:
    """Grid Bayes filter implementing the :class:`~pbdpomdp.estimation.base.Filter` protocol.

    Parameters
    ----------
    world : World
        Geometry for the measurement model and the solid cells.
    grid : Grid, optional
        Default :meth:`Grid.standard` (1 cm, 247,500 cells).
    motion : MotionModel, optional
        Motion noise (default q = 1e-4 m²/m).
    band : float, optional
        Contact band of the measurement model, metres (default: half the grid resolution, so the
        layer of cells along a surface explains contact and no contact equally).
    miss : float
        Likelihood factor ε per disagreeing feature bit.
    entropy : {"gaussian", "exact"}
        Entropy of the compressed belief (see :mod:`pbdpomdp.estimation.compress`).
    active_threshold : float
        τ of the active region; 0 (default) processes the whole grid at every step.
    noise_batch : float
        Pending noise variance (cells²) at which it is applied to the grid; 0 applies it every step.
    recover_threshold : float
        Prior mass of the explaining cells below which a measurement counts as unexplained.
    recovery_std : float
        First diffusion standard deviation (metres) tried when recovering.
    measurement_length : float, optional
        Travel (metres) after which a repeated feature counts as a new measurement (default: half a
        cell); 0 applies every measurement.
    """

    def __init__(
        self,
        world: World,
        grid: Grid | None = None,
        *,
        motion: MotionModel | None = None,
        band: float | None = None,
        miss: float = 1e-3,
        entropy: Literal["gaussian", "exact"] = "gaussian",
        active_threshold: float = 0.0,
        noise_batch: float = 0.02,
        recover_threshold: float = 1e-12,
        recovery_std: float = 0.02,
        measurement_length: float | None = None,
    ) -> None:
        if not isinstance(world, World):
            raise ValueError(f"world must be a World, got {type(world).__name__}")
        check_filter_options(entropy, recover_threshold, recovery_std, measurement_length)
        for name, value in (("active_threshold", active_threshold), ("noise_batch", noise_batch)):
            if not (np.isfinite(value) and 0.0 <= value < 1.0):
                raise ValueError(f"{name} must be in [0, 1), got {value}")
        self.world = world
        self.grid = Grid.standard() if grid is None else grid
        self.motion = MotionModel() if motion is None else motion
        self.likelihood = ContactLikelihood(world, 0.5 * self.grid.resolution if band is None else band, miss)
        self.measurement_length = 0.5 * self.grid.resolution if measurement_length is None else float(measurement_length)
        self.entropy = entropy
        self.active_threshold = float(active_threshold)
        self.noise_batch = float(noise_batch)
        self.recover_threshold = float(recover_threshold)
        self.recovery_std = float(recovery_std)
        self._pdf: np.ndarray | None = None
        self._pressed = np.zeros((3, 2), dtype=bool)
        self._cached = None  # belief of the masses at zero offset, until they change

    # -- protocol -----------------------------------------------------------------------------
    def reset(self, prior: Box | np.ndarray, rng: np.random.Generator | None = None) -> None:
        """Start from a uniform density over the free cells of a box, or from a pdf on the grid.

        ``rng`` is accepted for the protocol; the PMF is deterministic.
        """
        if rng is not None and not isinstance(rng, np.random.Generator):
            raise ValueError(f"rng must be a numpy Generator, got {type(rng).__name__}")
        cells = self.likelihood.on_grid(self.grid)
        pdf = np.zeros(self.grid.shape)
        if isinstance(prior, Box):
            view = self.grid.box_slices(prior)
            pdf[view] = cells.free[view]
            if pdf.sum() == 0:
                raise ValueError(f"prior box {prior.to_json()} holds no free cell")
        else:
            array = np.asarray(prior, dtype=float)
            if array.shape != self.grid.shape:
                raise ValueError(f"prior pdf must have the grid's shape {self.grid.shape}, got {array.shape}")
            if not np.all(np.isfinite(array)) or np.any(array < 0):
                raise ValueError("prior pdf must be finite and non-negative")
            pdf = array * cells.free
            if pdf.sum() <= 0:
                raise ValueError("prior pdf has no mass on free cells")
        self.cells_ = cells
        self._pdf = np.ascontiguousarray(pdf / pdf.sum())
        self._buffer = np.zeros_like(self._pdf)
        self._offset = np.zeros(3)  # cells
        self._pressed = np.zeros((3, 2), dtype=bool)  # [axis, side −/+]: mass held by a surface
        self._pending = 0.0  # cells², per axis
        self.bbox_ = full_bbox(self.grid)
        self.dropped_mass_ = 0.0
        self._normalise(1.0)
        self.recoveries_ = 0
        self.ignored_ = 0  # readings no cell of the grid can explain
        self._ignored_warned = False
        self.log_evidence_ = 0.0
        self._travel = np.inf  # distance since the last applied measurement: the first one applies
        self._last_feature = -1

    def predict(self, velocity: np.ndarray, dt: float) -> None:
        """Motion update with measured velocity (3,) m/s over ``dt`` s."""
        velocity = check_velocity(velocity)
        dt = check_dt(dt)
        self._require_reset()
        self._predict_unchecked(velocity, dt)

    def _predict_unchecked(self, velocity: np.ndarray, dt: float) -> None:
        """:meth:`predict` for a validated finite float (3,) ``velocity`` and ``dt`` >= 0 after a reset.

        The per-step path of :class:`~pbdpomdp.policy.control.SearchAgent`: 3-vector arithmetic in
        floats; the whole-cell shifts and the noise passes run only when they are due.
        """
        vx, vy, vz = velocity.tolist()
        dx, dy, dz = vx * dt, vy * dt, vz * dt
        res = self.grid.resolution
        offset = self._offset
        ox, oy, oz = offset.tolist()
        ox += dx / res
        oy += dy / res
        oz += dz / res
        offset[0], offset[1], offset[2] = ox, oy, oz
        step = math.sqrt(dx * dx + dy * dy + dz * dz)
        self._travel += step
        motion = self.motion
        if type(motion) is MotionModel:
            variance = motion.noise_per_metre * step
        else:
            variance = motion.variance(np.array([dx, dy, dz]))
        self._pending += variance / res**2
        if not (-0.5 <= ox < 0.5 and -0.5 <= oy < 0.5 and -0.5 <= oz < 0.5):
            self._carry()
        if self._pending > 0 and self._pending >= self.noise_batch:
            self._diffuse(self._pending)
            self._pending = 0.0

    def _carry(self) -> None:
        """Move the masses by whole cells while the sub-cell offset is outside [−½, ½) on an axis."""
        for axis in range(3):
            for sign in (+1, -1):
                while (self._offset[axis] >= 0.5) if sign > 0 else (self._offset[axis] < -0.5):
                    if self._pressed[axis, (sign + 1) // 2] or self._shift(axis, sign) > 0.5:
                        # Most of the mass is pressed against a surface and did not move: it stays at
                        # the surface (the cell's boundary), rather than a cell beyond it.
                        self._pressed[axis, (sign + 1) // 2] = True
                        self._offset[axis] = sign * _PRESSED_OFFSET
                        break
                    self._offset[axis] -= sign

    def update(self, feature: int) -> float:
        """Measurement update with feature code ``feature``; returns log p(ỹ_t | ỹ_{0:t−1}, ẋ_{0:t})."""
        feature = check_feature(feature)
        self._require_reset()
        return self._update_unchecked(feature)

    def _update_unchecked(self, feature: int) -> float:
        """:meth:`update` for a validated int code 0..31 after a reset (SearchAgent's per-step path)."""
        if feature == self._last_feature and self._travel < self.measurement_length:
            # The same reading from (almost) the same place is the same information: skip it.
            self.log_evidence_ = 0.0
            return 0.0
        changed = feature != self._last_feature
        self._last_feature = feature
        self._travel = 0.0
        likelihood = self.cells_.for_feature(feature)
        explain_level = self.likelihood.miss * (1 + 1e-9)
        total, explained = K.multiply_total(self._pdf, likelihood, explain_level, self.bbox_)
        if explained < self.recover_threshold:
            total = self._recover(feature, likelihood, explain_level)
            log_evidence = float(np.log(max(explained, self.likelihood.miss**5)))
        else:
            log_evidence = float(np.log(total))
        self._normalise(total)
        if changed and feature:
            self._anchor(feature)
        self.log_evidence_ = log_evidence
        return log_evidence

    def belief(self) -> Belief:
        """Compressed belief [x̂^MAP, H] with mean and covariance (a frozen snapshot)."""
        self._require_reset()
        res = self.grid.resolution
        if self._cached is None:  # the masses changed since the last belief
            self._cached = compress(self._pdf, self.grid, bbox=self.bbox_, entropy=self.entropy)
        return displaced(self._cached, self._offset * res, self._pending * res**2, self.entropy)

    def _belief_floats(self) -> tuple[float, float, float, float, tuple]:
        """:meth:`belief`'s [x̂^MAP, H] as floats after a reset, and what :meth:`_belief_from` builds that
        belief from (the per-step path of SearchAgent and of the demonstrations' replay).

        The same floats as ``belief()``: the offset times the resolution and the map position plus it,
        one IEEE operation each, and the widened entropy of :func:`~pbdpomdp.estimation.compress.displaced`.
        """
        res = self.grid.resolution
        cached = self._cached
        if cached is None:  # the masses changed since the last belief
            cached = self._cached = compress(self._pdf, self.grid, bbox=self.bbox_, entropy=self.entropy)
        ox, oy, oz = self._offset.tolist()
        ox, oy, oz = ox * res, oy * res, oz * res
        variance = self._pending * res**2
        x, y, z = cached.map_position.tolist()
        h = _widened_entropy(cached, variance) if self.entropy == "gaussian" else cached.entropy
        return x + ox, y + oy, z + oz, h, (cached, ox, oy, oz, variance)

    def _belief_from(self, parts: tuple) -> Belief:
        """The Belief ``belief()`` returned when :meth:`_belief_floats` gave ``parts``."""
        cached, ox, oy, oz, variance = parts
        return displaced(cached, np.array([ox, oy, oz]), variance, self.entropy)

    # -- inspection ---------------------------------------------------------------------------
    @property
    def pdf(self) -> np.ndarray:
        """Cell masses (nx, ny, nz), summing to 1: a read-only copy (divide by cell volume for density)."""
        self._require_reset()
        out = self._pdf.copy()
        out.setflags(write=False)
        return out

    @property
    def offset(self) -> np.ndarray:
        """Sub-cell displacement of the density relative to the grid, metres (3,)."""
        self._require_reset()
        return self._offset * self.grid.resolution

    def density_at(self, position: np.ndarray) -> float:
        """Posterior density (1/m³) at ``position`` (3,); 0 outside the grid."""
        self._require_reset()
        position = np.asarray(position, dtype=float) - self.offset
        if not bool(self.grid.contains(position)):
            return 0.0
        return float(self._pdf[tuple(self.grid.index_of(position))]) / self.grid.cell_volume

    def hpd_mass(self, position: np.ndarray) -> float:
        """Mass of the cells more probable than ``position``'s; below 0.9545 means inside the 2σ region."""
        self._require_reset()
        return hpd_mass(self._pdf, self.grid, position, bbox=self.bbox_, offset=self.offset)

    # -- internals ----------------------------------------------------------------------------
    def _require_reset(self) -> None:
        if self._pdf is None:
            raise RuntimeError("call reset(prior, rng) before using the filter")

    def _normalise(self, total: float) -> None:
        """Scale the pdf to sum 1 and, with an active region, crop it (both buffers stay zero outside)."""
        self._changed()
        crop = self.active_threshold > 0
        old = self.bbox_
        self.bbox_, dropped = K.scale_crop(self._pdf, 1.0 / total, self.active_threshold, crop, old)
        if crop:
            K.zero_outside(self._buffer, old, self.bbox_)
        self.last_dropped_ = float(dropped)
        self.dropped_mass_ += self.last_dropped_

    def _grow(self, pad: int) -> None:
        if self.active_threshold > 0:
            self.bbox_ = K.expand_bbox(self.bbox_, np.array(self.grid.shape), pad)

    def _shift(self, axis: int, sign: int) -> float:
        """Move the masses one cell along ``axis``; returns the fraction that was blocked.

        When nothing was blocked the density moved rigidly, so a cached belief is moved with it
        instead of being recomputed.
        """
        di, dj, dk = (sign * s for s in _STEPS[axis])
        blocked = self.cells_.blocked[axis, 1 if sign > 0 else 0]
        cached = self._cached
        held = K.shift_blocked(self._pdf, self._buffer, self.cells_.free, blocked, di, dj, dk, self.bbox_)
        self._changed()
        self._pdf, self._buffer = self._buffer, self._pdf
        self._grow(1)
        if held == 0.0 and cached is not None:
            step = np.zeros(3)
            step[axis] = sign * self.grid.resolution
            self._cached = displaced(cached, step, 0.0, self.entropy)
        return held

    def _changed(self) -> None:
        """The masses moved or were reweighted: the cached belief and the pressed state are stale."""
        self._cached = None
        self._pressed[...] = False

    def _anchor(self, feature: int) -> None:
        """Put the sub-cell offset on the surfaces a contact says the plug is pressed against.

        A contact means the plug is at a surface, so the offset along its normal is set to where that
        surface cuts the most likely cell (found by bisection on the world's free space, from the
        cell's centre — or its far face when the centre is inside the solid — to one cell beyond
        its centre).
        """
        index = K.map_index(self._pdf, self.bbox_, 1e-9)
        centre = self.grid.position_of(index)
        res = self.grid.resolution

        def free_at(axis: int, t: float) -> bool:
            probe = centre.copy()
            probe[axis] += t * res
            return bool(self.world.is_free(probe))

        for bit, axis, side in _CONTACT_SIDES:
            if not feature & bit:
                continue
            if free_at(axis, side * 1.0):
                continue  # no surface within a cell: leave the offset as it is
            free_t = next((t for t in (0.0, -0.25, -0.5) if free_at(axis, side * t)), None)
            if free_t is None:
                continue  # the plug fits only elsewhere in the cell: leave the offset
            blocked_t = 1.0
            for _ in range(24):
                mid = 0.5 * (free_t + blocked_t)
                if free_at(axis, side * mid):
                    free_t = mid
                else:
                    blocked_t = mid
            self._offset[axis] = float(np.clip(side * free_t, -_PRESSED_OFFSET, _PRESSED_OFFSET))
            self._pressed[axis, (side + 1) // 2] = True

    def _diffuse(self, variance: float) -> None:
        """Apply isotropic diffusion of ``variance`` cells² per axis as 3-tap passes."""
        self._changed()
        passes = int(np.ceil(variance / _MAX_PASS_VARIANCE))
        a = variance / (2.0 * passes)
        for _ in range(passes):
            K.diffuse_blocked(self._pdf, self._buffer, self.cells_.free, self.cells_.n_blocked, a, self.bbox_)
            self._pdf, self._buffer = self._buffer, self._pdf
            self._grow(1)

    def _recover(self, feature: int, likelihood: np.ndarray, explain_level: float) -> float:
        """Re-spread the prior until ``feature`` is explained; returns the new unnormalised total."""
        self.recoveries_ += 1
        # Undo the in-place multiplication (the likelihood is positive on every free cell).
        view = tuple(slice(self.bbox_[2 * a], self.bbox_[2 * a + 1]) for a in range(3))
        safe = np.where(likelihood[view] > 0, likelihood[view], 1.0)
        self._pdf[view] /= safe
        prior = self._pdf.copy()
        prior_bbox = self.bbox_.copy()
        res = self.grid.resolution
        std = self.recovery_std
        diagonal = float(np.linalg.norm(self.grid.upper - self.grid.lower))
        while std <= diagonal:
            # A wide Gaussian blur (not blocked by solids, which are then emptied): a rare, coarse step.
            _blur(prior, prior_bbox, std / res, self._pdf)
            self._pdf *= self.cells_.free
            self.bbox_ = full_bbox(self.grid)
            self._changed()
            total, explained = K.multiply_total(self._pdf, likelihood, explain_level, self.bbox_)
            if explained >= _RECOVERY_TARGET:
                log.info("feature %d unexplained by the belief: recovered by spreading it by %.3f m", feature, std)
                return total
            self._restore(prior, prior_bbox)
            std *= 2.0
        explains = self.cells_.explained(feature)
        if explains.sum() > 0:
            log.info("feature %d unexplained by the belief: restarted from the cells that explain it", feature)
            self._pdf[...] = explains * likelihood
            self.bbox_ = full_bbox(self.grid)
            return float(self._pdf.sum())
        # Warn once per episode (a repeated impossible reading would flood the log), then debug.
        level = logging.DEBUG if self._ignored_warned else logging.WARNING
        log.log(level, "feature %d is explained by no cell of the grid: measurement ignored", feature)
        self._ignored_warned = True
        self.ignored_ += 1
        self._restore(prior, prior_bbox)
        return float(self._pdf.sum())

    def _restore(self, pdf: np.ndarray, bbox: np.ndarray) -> None:
        self._pdf[...] = pdf
        self._buffer[...] = 0.0
        self.bbox_ = bbox.copy()
