"""Compression of a position density to the belief vector b = [x̂^MAP, H] (§4.3, "Belief state").

x̂^MAP = argmax_x p(x | y_{0:t}, ẋ_{0:t}) is the centre of the most probable cell (deterministic under
ties: the tied cell nearest the tied set's centroid). The entropy H is, by default, that of the
Gaussian with the density's covariance Σ (the authors' choice),

    H = ½ ln((2πe)³ det Σ),                                                 (docs/architecture.md)

where Σ is the covariance of the piecewise-constant grid density: the covariance of the cell centres
plus res²/12 per axis for the spread inside a cell (so a one-cell belief has a finite entropy,
about −13.3 nats at 1 cm). The option ``entropy="exact"`` gives the exact differential entropy of the
piecewise-constant density, H = −Σ_i p_i ln p_i + ln V_cell.

The same compression serves particle filters through :func:`histogram` (particles binned on a grid).
"""
from __future__ import annotations

import math
from typing import Literal

import numpy as np

from pbdpomdp.estimation import _kernels as K
from pbdpomdp.estimation.base import Belief, Grid

__all__ = ["compress", "gaussian_entropy", "histogram", "hpd_mass", "full_bbox", "displaced", "TWO_SIGMA_MASS", "ENTROPY_KINDS"]

#: Probability mass of the 2-sigma region of a Gaussian (in one dimension): 95.45 %.
TWO_SIGMA_MASS = 0.9545
ENTROPY_KINDS = ("gaussian", "exact")
MAP_RTOL = 1e-9  # cells within this relative tolerance of the maximum are tied


def full_bbox(grid: Grid) -> np.ndarray:
    """The index box covering the whole grid, (6,) int64."""
    return np.array([0, grid.shape[0], 0, grid.shape[1], 0, grid.shape[2]], dtype=np.int64)


#: 3 ln(2 pi e): H = (this + ln det Σ) / 2 for a 3-D Gaussian.
_LOG_2PIE_3 = float(3.0 * np.log(2.0 * np.pi * np.e))
_EYE3 = np.eye(3)
_EYE3.setflags(write=False)


def gaussian_entropy(covariance: np.ndarray) -> float:
    """Entropy (nats) of a 3-D Gaussian with ``covariance`` (3, 3)."""
    sign, logdet = np.linalg.slogdet(np.asarray(covariance, dtype=float))
    if sign <= 0:
        raise ValueError("covariance must be positive definite")
    return 0.5 * (_LOG_2PIE_3 + logdet)


def _widened_entropy(belief: Belief, extra_variance: float) -> float:
    """Entropy of the Gaussian with covariance Σ + v I of ``belief``: ½(3 ln 2πe + ln det(Σ + v I))."""
    det = belief._widened_determinant(extra_variance)
    if not det > 0.0:
        raise ValueError("covariance must be positive definite")
    return 0.5 * (_LOG_2PIE_3 + math.log(det))


def compress(
    pdf: np.ndarray,
    grid: Grid,
    *,
    bbox: np.ndarray | None = None,
    offset: np.ndarray | None = None,
    extra_variance: float = 0.0,
    entropy: Literal["gaussian", "exact"] = "gaussian",
) -> Belief:
    """Belief of a grid pdf.

    Parameters
    ----------
    pdf : (nx, ny, nz) array
        Non-negative cell masses (need not be normalised); zero outside ``bbox``.
    grid : Grid
    bbox : (6,) int array, optional
        Index box holding all the mass (default: the whole grid).
    offset : (3,) array, optional
        Sub-cell displacement (metres) of the whole pdf relative to the grid, added to positions.
    extra_variance : float
        Per-axis variance (m²) not yet applied to the pdf (pending motion noise), added to Σ.
    entropy : {"gaussian", "exact"}
    """
    if entropy not in ENTROPY_KINDS:
        raise ValueError(f"entropy must be one of {ENTROPY_KINDS}, got {entropy!r}")
    bbox = full_bbox(grid) if bbox is None else np.asarray(bbox, dtype=np.int64)
    if offset is not None:
        offset = np.asarray(offset, dtype=float)
        if offset.shape != (3,):
            raise ValueError(f"offset must have shape (3,), got {offset.shape}")
    total, mean, cov, plogp, _, index = K.compress_stats(pdf, bbox, grid.lower, grid.resolution,
                                                         entropy == "exact", MAP_RTOL)
    if not (math.isfinite(total) and total > 0):
        raise ValueError("pdf has no mass to compress")
    cov = np.ascontiguousarray(cov + (grid.resolution**2 / 12.0 + float(extra_variance)) * _EYE3, dtype=np.float64)
    map_position = grid.position_of(index)
    mean = np.array(mean, dtype=np.float64)
    if offset is not None:
        map_position = map_position + offset
        mean = mean + offset
    if entropy == "gaussian":
        # det Σ from the covariance's characteristic polynomial, kept with the belief for displaced().
        belief = Belief._trusted(map_position, 0.0, mean, cov)
        object.__setattr__(belief, "entropy", _widened_entropy(belief, 0.0))
        return belief
    # −Σ (p/T) ln(p/T) = −(Σ p ln p)/T + ln T, plus ln V for the density of a cell.
    return Belief._trusted(map_position, -plogp / total + np.log(total) + np.log(grid.cell_volume), mean, cov)


def displaced(belief: Belief, offset: np.ndarray, extra_variance: float, entropy: str) -> Belief:
    """``belief`` of a pdf moved by ``offset`` (3,) m and widened by ``extra_variance`` m² per axis.

    The exact grid entropy is left as it is (it does not see pending noise); the Gaussian one is
    recomputed from the widened covariance, through the characteristic polynomial of
    ``belief.covariance`` (its coefficients computed once per belief): det(Σ + v I) = v³ + c₂ v² + c₁ v + c₀.
    """
    extra_variance = float(extra_variance)
    covariance = belief.covariance + extra_variance * _EYE3
    h = _widened_entropy(belief, extra_variance) if entropy == "gaussian" else belief.entropy
    if type(offset) is not np.ndarray or offset.dtype != np.float64:
        offset = np.asarray(offset, dtype=float)
    if offset.shape != (3,):
        raise ValueError(f"offset must have shape (3,), got {offset.shape}")
    return Belief._trusted(belief.map_position + offset, h, belief.mean + offset, covariance)


def hpd_mass(pdf: np.ndarray, grid: Grid, position: np.ndarray, *, bbox: np.ndarray | None = None,
             offset: np.ndarray | None = None) -> float:
    """Mass of the cells more probable than the one holding ``position`` (normalised pdf).

    ``position`` lies inside the highest-density region of mass m iff the result is below m; inside
    the 2-sigma region iff it is below :data:`TWO_SIGMA_MASS`. Valid for multi-modal densities.
    A position outside the grid returns 1.
    """
    position = np.asarray(position, dtype=float) - (np.zeros(3) if offset is None else offset)
    if not bool(grid.contains(position)):
        return 1.0
    bbox = full_bbox(grid) if bbox is None else np.asarray(bbox, dtype=np.int64)
    index = tuple(grid.index_of(position))
    above, total = K.mass_above(pdf, bbox, float(pdf[index]))
    return above / total


def histogram(positions: np.ndarray, weights: np.ndarray, grid: Grid) -> np.ndarray:
    """Weighted histogram (nx, ny, nz) of points (N, 3) on ``grid``, normalised to sum 1.

    Points outside the grid are counted in the nearest border cell.
    """
    positions = np.asarray(positions, dtype=float)
    weights = np.asarray(weights, dtype=float)
    if positions.ndim != 2 or positions.shape[1] != 3 or weights.shape != (len(positions),):
        raise ValueError(f"positions (N, 3) and weights (N,) expected, got {positions.shape} and {weights.shape}")
    index = grid.index_of(positions)
    flat = np.ravel_multi_index(tuple(index.T), grid.shape)
    counts = np.bincount(flat, weights=weights, minlength=grid.size)
    total = counts.sum()
    if not (np.isfinite(total) and total > 0):
        raise ValueError("weights must be finite with a positive sum")
    return (counts / total).reshape(grid.shape)
