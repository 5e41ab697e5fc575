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
  recovers: it widens the density by a blur (``recovery_std``, ×4 each try) until 1 % of the mass
  explains ỹ, else restarts from the cells that explain ỹ; each recovery is counted, the first five of
  an episode logged and the rest summed up in one line at its end (:meth:`PointMassFilter.log_summary`).
* the grid's border — open by default (``border="open"``): mass the measured motion carries across it
  leaves the grid (counted in ``left_mass_``) and the rest is renormalised; a plug at the border of the
  search world's workspace is stopped and measures no motion, so that mass stood for positions the
  measurement rules out. ``border="wall"`` (before) kept it at the border, where it piled up (a 6 cm
  sideways move of the uniform prior left the border column at twice the interior density).
* compression — b = [x̂, H] with H the entropy of the Gaussian of the density's covariance and x̂ by the
  ``mode`` rule: "sticky" (default, the authors' ``ModeBeliefCompress``: drawn at random with the
  filter's own generator, carried with the mass, kept while its cell holds ≥ 0.8 of the peak, else
  drawn again), "centroid" (the peak cell nearest the tied set's centroid: a flat belief's centre) or
  "argmax" (the first peak cell). See :mod:`pbdpomdp.estimation._pmf_step`.
* motion noise — :class:`~pbdpomdp.estimation.models.MotionModel` (q‖ẋ dt‖, above) or the authors'
  :class:`~pbdpomdp.estimation.models.ConvolutionMotionModel` (a fixed kernel every 3 cm after the
  first contact), an ablation.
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
from pbdpomdp.estimation import _pmf_step as S
from pbdpomdp.estimation.base import Belief, Grid, check_dt, check_filter_options, check_feature, check_velocity
from pbdpomdp.estimation.compress import MAP_RTOL, full_bbox, hpd_mass
from pbdpomdp.estimation.models import ContactLikelihood, ConvolutionMotionModel, MotionModel
from pbdpomdp.kernel_rule import overrides
from pbdpomdp.world import PLUG_TIPS
from pbdpomdp.world import Box, World

_TIPS = np.ascontiguousarray(PLUG_TIPS, dtype=np.float64)

__all__ = ["PointMassFilter", "ACTIVE_THRESHOLD"]

log = logging.getLogger(__name__)

#: Default τ of the active-region variant ("pmf-active").
ACTIVE_THRESHOLD = 1e-13
_RECOVERY_TARGET = 0.01  # prior mass that must explain a measurement after a recovery's spreading
LOGGED_RECOVERIES = 5  # recoveries logged per episode; the rest are counted (PointMassFilter.log_summary)


def _blur(pdf: np.ndarray, bbox: np.ndarray, sigma: float, out: np.ndarray) -> None:
    """``out`` = ``pdf`` blurred by about a Gaussian of standard deviation ``sigma`` cells per axis: three
    passes of box filters of odd widths w (variance (w² − 1) / 12 each) whose variances sum to at least
    σ² and at most (2σ + 2) / 3 cells² more (zero beyond the grid).

    A box pass costs O(cells) whatever its width (a running sum), so a recovery's wide blurs cost no
    more than its narrow ones (an exact Gaussian of σ = 64 cells took 0.3 s on the standard grid). Only
    ``bbox`` grown by the blur's reach is filtered: ``pdf`` is zero outside ``bbox``.
    """
    target = sigma * sigma
    base = 2 * int((math.sqrt(4.0 * target + 1.0) - 1.0) // 2) + 1  # the widest odd w with 3 passes ≤ σ²
    widths = [base, base, base]
    for i in range(3):  # widen one pass at a time until the variance reaches σ²
        if sum((w * w - 1) / 12.0 for w in widths) >= target:
            break
        widths[i] += 2
    reach = sum(w // 2 for w in widths) + 1
    view = tuple(slice(max(int(bbox[2 * a]) - reach, 0), min(int(bbox[2 * a + 1]) + reach, n))
                 for a, n in enumerate(pdf.shape))
    blurred = pdf[view]
    for axis in range(3):
        for width in widths:
            if width > 1:
                blurred = ndimage.uniform_filter1d(blurred, width, axis=axis, mode="constant")
    out[...] = 0.0
    out[view] = np.maximum(blurred, 0.0)  # (the running sums' round-off can dip a hair below zero)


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
    mode : {"sticky", "centroid", "argmax"}
        How the most likely state of the compressed belief is chosen (:mod:`~pbdpomdp.estimation._pmf_step`,
        "Mode rules"): "sticky" (default) is the authors' rule — drawn at random (the filter's generator,
        seeded from the one given to :meth:`reset`), carried with the mass, kept while its cell holds at
        least ``sticky_keep`` of the peak; "centroid" breaks ties toward the tied set's centre (a flat
        belief's centre: the default before); "argmax" takes the first peak cell.
    sticky_keep : float
        The sticky mode's keep fraction (0.8, the authors').
    border : {"open", "wall"}
        "open" (default): mass moved across the grid's border leaves the grid (it stood for positions the
        measured motion rules out), counted in ``left_mass_``; "wall": the border blocks the mass as a
        surface that cannot be felt would (the default before: mass piled up along it).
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
        mode: str = "sticky",
        sticky_keep: float = 0.8,
        border: str = "open",
    ) -> None:
        if not isinstance(world, World):
            raise ValueError(f"world must be a World, got {type(world).__name__}")
        check_filter_options(entropy, recover_threshold, recovery_std, measurement_length)
        for name, value in (("active_threshold", active_threshold), ("noise_batch", noise_batch)):
            if not (np.isfinite(value) and 0.0 <= value < 1.0):
                raise ValueError(f"{name} must be in [0, 1), got {value}")
        if mode not in S.MODE_RULES:
            raise ValueError(f"mode must be one of {S.MODE_RULES}, got {mode!r}")
        if not (isinstance(sticky_keep, (int, float)) and 0.0 < sticky_keep <= 1.0):
            raise ValueError(f"sticky_keep must be in (0, 1], got {sticky_keep!r}")
        if border not in ("open", "wall"):
            raise ValueError(f"border must be 'open' or 'wall', got {border!r}")
        self.mode, self.sticky_keep, self.border = mode, float(sticky_keep), border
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
        self._pdfs: np.ndarray | None = None
        self._pressed = np.zeros((3, 2), dtype=bool)

    # -- protocol -----------------------------------------------------------------------------
    def reset(self, prior: Box | np.ndarray, rng: np.random.Generator | None = None) -> None:
        """Start from a uniform density over the free cells of a box, or from a pdf on the grid.

        ``rng`` seeds the sticky mode's draws (a fixed seed without one); the rest is deterministic.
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
        # The state the step kernels (pbdpomdp.estimation._pmf_step) work on, in place.
        self._pdfs = np.zeros((2, *self.grid.shape))
        self._pdfs[0] = pdf / pdf.sum()
        self.bbox_ = full_bbox(self.grid)
        self._offset = np.zeros(3)  # cells
        self._pressed = np.zeros((3, 2), dtype=bool)  # [axis, side −/+]: mass held by a surface
        self._scal = np.zeros(S.N_SCAL)
        self._flags = np.zeros(S.N_FLAGS, dtype=np.int64)
        self._cache = np.zeros(S.N_CACHE)
        self._mode = np.zeros(3, dtype=np.int64)
        # The sticky mode's draws come from the filter's own generator, seeded from the one given.
        seed = 0x5EED if rng is None else int(rng.integers(0, 2**63 - 1))
        self._rng = np.array([seed], dtype=np.uint64)
        self._scal[S.TRAVEL] = np.inf  # distance since the last applied measurement: the first one applies
        self._flags[S.LAST_FEATURE] = -1
        self._scal[S.TOTAL] = 1.0
        S.normalise(self._state(), self._model(), self.kernel_params(), 0)
        if getattr(self, "recoveries_", 0):
            self.log_summary()  # of the episode that ends here
        self.recoveries_ = 0
        self.ignored_ = 0  # readings no cell of the grid can explain
        self._ignored_warned = False
        self._summary_logged = False
        self._scal[S.LOG_EVIDENCE] = 0.0

    def predict(self, velocity: np.ndarray, dt: float) -> None:
        """Motion update with measured velocity (3,) m/s over ``dt`` s."""
        velocity = check_velocity(velocity)
        dt = check_dt(dt)
        self._require_reset()
        displacement = velocity * dt
        dx, dy, dz = displacement.tolist()
        motion = self.motion
        if type(motion) is MotionModel:
            variance = motion.noise_per_metre * math.sqrt(dx * dx + dy * dy + dz * dz)
        else:  # (the convolution model's noise is applied by the kernel itself)
            variance = float(motion.variance(displacement))
        try:  # the kernel refuses a move beyond the whole grid before it changes anything
            S.predict(self._state(), self._model(), self.kernel_params(), dx, dy, dz, variance)
        except ValueError:
            extent = (self.grid.upper - self.grid.lower).tolist()
            raise ValueError(f"the displacement {displacement.tolist()} m (velocity × dt = {dt:g} s) carries the "
                             f"belief beyond the whole grid ({extent} m): split the interval or reset") from None

    def update(self, feature: int) -> float:
        """Measurement update with feature code ``feature``; returns log p(ỹ_t | ỹ_{0:t−1}, ẋ_{0:t})."""
        feature = check_feature(feature)
        self._require_reset()
        state, model, params = self._state(), self._model(), self.kernel_params()
        status = S.update(state, model, params, feature)
        if status == S.NEED_TABLE:
            self.fill_table(feature)
            status = S.update(state, model, params, feature)
        if status == S.UNEXPLAINED:
            self.recover(feature)
        return self.log_evidence_

    def belief(self) -> Belief:
        """Compressed belief [x̂^MAP, H] with mean and covariance (a frozen snapshot)."""
        self._require_reset()
        out = np.empty(8)
        status = S.belief(self._state(), self._model(), self.kernel_params(), out)
        if status == S.NO_MASS:
            raise ValueError("pdf has no mass to compress")
        if status == S.NOT_POSITIVE_DEFINITE:
            raise ValueError("covariance must be positive definite")
        return self.belief_of(out)

    def belief_of(self, out: np.ndarray, cache: np.ndarray | None = None) -> Belief:
        """The :class:`Belief` of a :func:`~pbdpomdp.estimation._pmf_step.belief` output ``out`` (8,) and
        the filter's ``cache`` it was computed from (default: the current one): [x̂^MAP, H], mean and
        covariance, displaced and widened as it says."""
        cache = self._cache if cache is None else cache
        displacement, variance = out[4:7], float(out[7])
        covariance = cache[S.C_COV:S.C_COV + 9].reshape(3, 3) + variance * np.eye(3)
        return Belief._trusted(out[0:3].copy(), float(out[3]), cache[S.C_MEAN:S.C_MEAN + 3] + displacement, covariance)

    def replay(self, velocity: np.ndarray, dt: np.ndarray, features: np.ndarray,
               kernel: tuple | None = None) -> np.ndarray | None:
        """Beliefs (N, 4) [x̂^MAP, H] of the filter run over a recording — per sample predict(velocity[t]
        (N, 3) m/s, dt[t] (N,) s), update(features[t] (N,)), belief() — in one kernel loop
        (:func:`~pbdpomdp.estimation._pmf_step.replay`); None when the filter has no kernel (the caller
        then calls the methods). Inputs are validated as the methods would. ``kernel``: this filter's
        :meth:`kernel` unless given (a wrapper's, with its own parameters)."""
        kernel = self.kernel() if kernel is None else kernel
        if kernel is None:
            return None
        velocity = np.ascontiguousarray(velocity, dtype=np.float64)
        dt = np.ascontiguousarray(dt, dtype=np.float64)
        features = np.ascontiguousarray(features, dtype=np.int64)
        n = len(features)
        if velocity.shape != (n, 3) or dt.shape != (n,) or not (np.all(np.isfinite(velocity)) and np.all(np.isfinite(dt))):
            raise ValueError(f"replay needs finite velocity (N, 3) and dt (N,) for N = {n} features")
        if np.any(dt < 0) or np.any((features < 0) | (features > 31)):
            raise ValueError("replay needs dt >= 0 and feature codes in 0..31")
        extent = self.grid.upper - self.grid.lower
        beyond = np.flatnonzero(np.any(np.abs(velocity * dt[:, None]) > extent, axis=1))
        if len(beyond):
            raise ValueError(f"sample {beyond[0]}: the displacement velocity × dt carries the belief beyond the "
                             f"whole grid ({extent.tolist()} m): split the recording there")
        (state, model, params), noise = kernel
        out, cursor = np.empty((n, 4)), np.zeros(2, dtype=np.int64)
        while True:
            status = S.replay(state, model, params, noise, velocity, dt, features, out, cursor)
            if status == S.BELIEF_OK:
                self.log_summary()
                return out
            feature = int(features[cursor[0]])
            if status == S.NEED_TABLE:
                self.fill_table(feature)
            elif status == S.UNEXPLAINED:
                self.recover(feature)
                cursor[1] = S.REPLAY_BELIEF
            else:
                raise ValueError("pdf has no mass to compress" if status - 10 == S.NO_MASS
                                 else "covariance must be positive definite")

    # -- the kernels' view --------------------------------------------------------------------
    def kernel(self) -> tuple[tuple, float] | None:
        """((state, model, params), q): the arguments of the step kernels of
        :mod:`~pbdpomdp.estimation._pmf_step` and the motion noise (m²/m), or None when the filter's
        class redefines a step or its motion model has no kernel form (the agent then calls the
        methods)."""
        noise = self.kernel_noise_per_metre()
        if (noise is None or self._pdfs is None
                or overrides(self, PointMassFilter, "predict", "update", "belief", "recover", "fill_table")):
            return None
        return (self._state(), self._model(), self.kernel_params()), noise

    def kernel_params(self) -> np.ndarray:
        """The step kernels' constants (N_PARAMS,) (:mod:`pbdpomdp.estimation._pmf_step`)."""
        params = np.zeros(S.N_PARAMS)
        params[S.RES] = self.grid.resolution
        params[S.NOISE_BATCH] = self.noise_batch
        params[S.MEASUREMENT_LENGTH] = self.measurement_length
        params[S.EXPLAIN_LEVEL] = self.likelihood.miss * (1 + 1e-9)
        params[S.RECOVER_THRESHOLD] = self.recover_threshold
        params[S.ACTIVE_THRESHOLD] = self.active_threshold
        params[S.MAP_RTOL] = MAP_RTOL
        params[S.EXACT] = 1.0 if self.entropy == "exact" else 0.0
        params[S.LOG_CELL_VOLUME] = math.log(self.grid.cell_volume)
        params[S.LOG_MISS5] = 5.0 * math.log(self.likelihood.miss)
        params[S.MODE_RULE] = S.MODE_RULES.index(self.mode)
        params[S.STICKY_KEEP] = self.sticky_keep
        if type(self.motion) is ConvolutionMotionModel:
            params[S.CONV_VARIANCE], params[S.CONV_EVERY] = self.motion.kernel_variance, self.motion.every
        params[S.OPEN_BORDER] = 1.0 if self.border == "open" else 0.0
        return params

    def kernel_noise_per_metre(self) -> float | None:
        """q (m²/m) of the motion noise for the step kernels, or None when the motion model has no kernel
        form (then the agent runs the Python loop)."""
        if type(self.motion) is ConvolutionMotionModel:
            return 0.0  # no per-metre noise: the kernel convolves every `every` metres after a contact
        return self.motion.noise_per_metre if type(self.motion) is MotionModel else None

    def _state(self) -> tuple:
        return (self._pdfs, self.bbox_, self._offset, self._pressed, self._scal, self._flags, self._cache, self._mode,
                self._rng)

    def _model(self) -> tuple:
        cells = self.cells_
        tables, have = cells.feature_tables()
        lower, upper = self.world._corners("solids")
        if self.border == "open":
            blocked, n_blocked = cells.blocked_open, cells.n_blocked_open
        else:
            blocked, n_blocked = cells.blocked, cells.n_blocked
        return (cells.free, blocked, n_blocked, tables, have, self.grid.lower, lower, upper, _TIPS)

    def fill_table(self, feature: int) -> None:
        """Compute (or take from the likelihood's cache) the cell likelihood of ``feature`` for the step
        kernels (what they return NEED_TABLE for)."""
        self.cells_.fill_feature_table(feature)

    def cache_snapshot(self) -> np.ndarray:
        """A copy of the kernels' cached belief at zero offset (what :meth:`belief_of` reads)."""
        return self._cache.copy()

    # -- state, by name -----------------------------------------------------------------------
    @property
    def _pdf(self) -> np.ndarray:
        """The buffer holding the masses (a view of the state)."""
        return self._pdfs[self._flags[S.WHICH]]

    @property
    def _buffer(self) -> np.ndarray:
        return self._pdfs[1 - self._flags[S.WHICH]]

    @property
    def _pending(self) -> float:
        """Motion noise not yet applied to the grid, cells² per axis."""
        return float(self._scal[S.PENDING])

    @property
    def log_evidence_(self) -> float:
        """log p(ỹ_t | ỹ_{0:t−1}) of the last update (0 when it was skipped)."""
        return float(self._scal[S.LOG_EVIDENCE])

    @property
    def dropped_mass_(self) -> float:
        """Mass cropped by the active region since the reset."""
        return float(self._scal[S.DROPPED])

    @property
    def restarts_(self) -> int:
        """Restarts from the uniform density since the reset: all the mass had left the grid."""
        return int(self._scal[S.RESTARTS])

    @property
    def left_mass_(self) -> float:
        """Mass moved across the grid's open border since the reset (before renormalisation)."""
        return float(self._scal[S.LEFT])

    @property
    def mode_cell_(self) -> np.ndarray | None:
        """The sticky mode's cell index (3,), or None before it was drawn (or for another mode rule)."""
        return self._mode.copy() if self._flags[S.MODE_VALID] else None

    @property
    def last_dropped_(self) -> float:
        """Mass cropped by the last normalisation."""
        return float(self._scal[S.LAST_DROPPED])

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
        if self._pdfs is None:
            raise RuntimeError("call reset(prior, rng) before using the filter")

    def recover(self, feature: int) -> None:
        """Finish an update the kernel found UNEXPLAINED (no cell holding mass explains ``feature``):
        re-spread the prior by a widening Gaussian blur until 1 % of its mass explains the reading, else
        restart from the cells that explain it, else ignore the reading; then normalise and anchor.
        Each recovery is counted and logged (the blur uses scipy.ndimage: Python, rarely run)."""
        self.recoveries_ += 1
        self.fill_table(feature)
        likelihood = self.cells_.feature_tables()[0][feature]
        explain_level = self.likelihood.miss * (1 + 1e-9)
        pdf, bbox = self._pdf, self.bbox_
        # Undo the in-place multiplication (the likelihood is positive on every free cell).
        view = tuple(slice(bbox[2 * a], bbox[2 * a + 1]) for a in range(3))
        safe = np.where(likelihood[view] > 0, likelihood[view], 1.0)
        pdf[view] /= safe
        prior = pdf.copy()
        prior_bbox = bbox.copy()
        self._flags[S.CACHE_VALID] = 0
        self._pressed[...] = False
        self._scal[S.TOTAL] = self._respread(feature, likelihood, explain_level, prior, prior_bbox)
        S.normalise(self._state(), self._model(), self.kernel_params(), feature)

    def _respread(self, feature: int, likelihood: np.ndarray, explain_level: float, prior: np.ndarray,
                  prior_bbox: np.ndarray) -> float:
        """The recovery's new unnormalised pdf (in place) and its total."""
        pdf, res = self._pdf, self.grid.resolution
        std = self.recovery_std
        diagonal = float(np.linalg.norm(self.grid.upper - self.grid.lower))
        while std <= diagonal:  # at most ⌈log4(diagonal / recovery_std)⌉ + 1 blurs: 3 on the standard grid
            # A wide Gaussian blur (not blocked by solids, which are then emptied): a rare, coarse step.
            _blur(prior, prior_bbox, std / res, pdf)
            pdf *= self.cells_.free
            self.bbox_[:] = full_bbox(self.grid)
            total, explained = K.multiply_total(pdf, likelihood, explain_level, self.bbox_)
            if explained >= _RECOVERY_TARGET:
                self._log_recovery("feature %d unexplained by the belief: recovered by spreading it by %.3f m",
                                   feature, std)
                return total
            self._restore(prior, prior_bbox)
            std *= 4.0
        explains = self.cells_.explained(feature)
        if explains.sum() > 0:
            self._log_recovery("feature %d unexplained by the belief: restarted from the cells that explain it",
                               feature)
            pdf[...] = explains * likelihood
            self.bbox_[:] = full_bbox(self.grid)
            return float(pdf.sum())
        # Warn once per episode (a repeated impossible reading would flood the log), then debug.
        level = logging.DEBUG if self._ignored_warned else logging.WARNING
        log.log(level, "feature %d is explained by no cell of the grid: measurement ignored", feature)
        self._ignored_warned = True
        self.ignored_ += 1
        self._restore(prior, prior_bbox)
        return float(pdf.sum())

    def _log_recovery(self, message: str, *args) -> None:
        """Log the first LOGGED_RECOVERIES recoveries of an episode; count the rest (:meth:`log_summary`)."""
        if self.recoveries_ <= LOGGED_RECOVERIES:
            log.info(message + ("" if self.recoveries_ < LOGGED_RECOVERIES else " (further recoveries of this "
                                "episode are counted, not logged)"), *args)

    def log_summary(self) -> None:
        """Log, once, how many recoveries of this episode were not logged (called at the next reset and at
        the end of a replay)."""
        unlogged = self.recoveries_ - LOGGED_RECOVERIES
        if unlogged > 0 and not self._summary_logged:
            log.info("%d further recoveries not logged (%d in this episode, %d readings ignored)", unlogged,
                     self.recoveries_, self.ignored_)
            self._summary_logged = True

    def _restore(self, pdf: np.ndarray, bbox: np.ndarray) -> None:
        self._pdf[...] = pdf
        self._buffer[...] = 0.0
        self.bbox_[:] = bbox
