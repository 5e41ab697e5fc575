r"""The GMR policy's direction field :math:`\mathbb{E}\{\pi_\theta(\dot x | b)\}` (Eq. 4.5.1) on the
wall plane at fixed entropies, and with the entropy marginalised out (Fig. 4.10)."""
from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from pbdpomdp.studies.common.figures.canvas import DPI, new_figure, png_path, save_png
from pbdpomdp.studies.common.figures.checks import as_world
from pbdpomdp.studies.common.figures.style import POLICY_COLOURS
from pbdpomdp.studies.common.figures.views import front_axes
from pbdpomdp.world import World


def _gmr_field(model, inputs: Sequence[int], outputs: Sequence[int], queries: np.ndarray) -> np.ndarray:
    """E[outputs | inputs = queries], (N, len(outputs)), columns in the order of ``outputs``."""
    expectation = model.regress(list(inputs), queries)
    remaining = [i for i in range(model.n_features_in_) if i not in inputs]
    return expectation[:, [remaining.index(o) for o in outputs]]


def _marginal_field(model, position_inputs: Sequence[int], outputs: Sequence[int], queries: np.ndarray) -> np.ndarray:
    """The GMR field with every dimension but the outputs and the position inputs marginalised out."""
    keep = sorted(set(outputs) | set(position_inputs))
    marginal = model.marginal(keep)
    return _gmr_field(marginal, [keep.index(i) for i in position_inputs], [keep.index(o) for o in outputs], queries)


def _check_indices(model, name: str, input_indices: Sequence[int], output_indices: Sequence[int]) -> None:
    d = getattr(model, "n_features_in_", None)
    if d is None or not hasattr(model, "regress") or not hasattr(model, "marginal"):
        raise ValueError(f"{name} must be a fitted pbdpomdp.policy.gmm.GaussianMixture")
    every = list(input_indices) + list(output_indices)
    if len(set(every)) != len(every) or not all(0 <= i < d for i in every):
        raise ValueError(f"input_indices {tuple(input_indices)} and output_indices {tuple(output_indices)} must be "
                         f"distinct indices in [0, {d}) for {name}")


def _int_tuple(values: Sequence[int], name: str, length: int) -> tuple[int, ...]:
    try:
        out = tuple(int(v) for v in values)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a sequence of {length} ints, got {values!r}") from None
    if len(out) != length or any(o != v for o, v in zip(out, values)):
        raise ValueError(f"{name} must be a sequence of {length} ints, got {values!r}")
    return out


def _quiver(ax, grid_y: np.ndarray, grid_z: np.ndarray, direction: np.ndarray, colour: str, spacing: float,
            label: str | None = None, width: float = 0.0035, edge: str | None = None) -> None:
    """Arrows of the in-plane part (y, z) of the unit 3-D direction; full length = 0.9 grid spacing."""
    norm = np.linalg.norm(direction, axis=1, keepdims=True)
    unit = np.divide(direction, norm, out=np.zeros_like(direction), where=norm > 1e-12)
    ax.quiver(grid_y.ravel(), grid_z.ravel(), unit[:, 1], unit[:, 2], color=colour, angles="xy",
              scale_units="xy", scale=1.0 / (0.9 * spacing), width=width, zorder=3, label=label,
              edgecolor=edge or colour, linewidth=0.4 if edge else 0.0)


def policy_vector_fields(gmm, path: str | os.PathLike, entropies: Sequence[float] = (-10.0, -5.2), qem=None,
                         plane_x: float = 0.0, input_indices: Sequence[int] = (3, 4, 5, 6), *,
                         output_indices: Sequence[int] = (0, 1, 2), world: World | None = None,
                         arrows: tuple[int, int] = (25, 13), title: str | None = None,
                         figsize: tuple[float, float] | None = None, dpi: int = DPI) -> Path:
    r"""The GMR policy's direction field on the wall plane (Fig. 4.10).

    The policy is the Gaussian mixture regression :math:`\mathbb{E}\{\pi_\theta(\dot x | b)\}` of
    Eq. 4.5.1 with :math:`b = [\hat x, H]`. On a grid of (y, z) at ``x = plane_x`` the top row shows the
    field of ``gmm`` at each entropy in ``entropies`` over the input likelihood
    :math:`\pi_\theta(\hat x, H)` (blue shading, normalised per panel: where the policy has data);
    the bottom panel conditions on the position alone, with H marginalised out
    (:math:`\pi_\theta(\dot x | \hat x)` from the marginal over outputs and position), GMM in orange
    and, if given, Q-EM in gold. An arrow shows the (y, z) part of the unit velocity direction: a
    full-length arrow moves along the wall, a short one mostly toward or away from it. The (multi-
    modal) conditional's expectation is drawn, not the direction-favouring rule of Eq. 4.5.2-4.5.3,
    which depends on the current heading.

    Parameters
    ----------
    gmm : GaussianMixture
        Fitted on rows ``[xdot (3), x_map (3), H (1)]`` (or any layout given by the indices), in the
        socket frame.
    path : path
        The PNG to write.
    entropies : sequence of float
        Entropy levels H (nats) of the top panels (the thesis: -10 and -5.2).
    qem : GaussianMixture, optional
        The Q-EM policy, overlaid in the marginalised panel.
    plane_x : float
        Distance of the plane from the wall surface, metres (0: on the wall).
    input_indices : 4 ints
        Columns of ``[x, y, z, H]`` in the mixture.
    output_indices : 3 ints
        Columns of ``[xdot, ydot, zdot]``.
    world : World, optional
        Sets the plane's extent (the wall, in the socket frame) and the outline drawn; default
        :meth:`World.default`.
    arrows : (n_y, n_z)
        Arrow grid size.

    Returns
    -------
    Path
        ``path``.
    """
    out = png_path(path)
    inputs = _int_tuple(input_indices, "input_indices", 4)
    outputs = _int_tuple(output_indices, "output_indices", 3)
    _check_indices(gmm, "gmm", inputs, outputs)
    if qem is not None:
        _check_indices(qem, "qem", inputs, outputs)
    try:
        levels = [float(h) for h in entropies]
    except (TypeError, ValueError):
        raise ValueError(f"entropies must be a sequence of numbers, got {entropies!r}") from None
    if not levels or not all(math.isfinite(h) for h in levels) or len(levels) > 4:
        raise ValueError(f"entropies must hold 1 to 4 finite entropy levels, got {entropies!r}")
    if not (isinstance(plane_x, (int, float)) and math.isfinite(plane_x)):
        raise ValueError(f"plane_x must be a finite distance, got {plane_x!r}")
    n_y, n_z = _int_tuple(arrows, "arrows", 2)
    if not (2 <= n_y <= 200 and 2 <= n_z <= 200):
        raise ValueError(f"arrows must be between 2 and 200 per axis, got {arrows!r}")
    world = World.default() if world is None else as_world(world)
    shift = world.socket_position
    wall_lo, wall_hi = world.wall.lower - shift, world.wall.upper - shift
    ys = np.linspace(wall_lo[1], wall_hi[1], n_y)
    zs = np.linspace(wall_lo[2], wall_hi[2], n_z)
    spacing = min(ys[1] - ys[0], zs[1] - zs[0])
    grid_y, grid_z = np.meshgrid(ys, zs)
    position = np.column_stack([np.full(grid_y.size, float(plane_x)), grid_y.ravel(), grid_z.ravel()])
    fine_y, fine_z = np.meshgrid(np.linspace(wall_lo[1], wall_hi[1], 161), np.linspace(wall_lo[2], wall_hi[2], 81))
    fine = np.column_stack([np.full(fine_y.size, float(plane_x)), fine_y.ravel(), fine_z.ravel()])
    input_density = gmm.marginal(list(inputs))

    n_top = len(levels)
    mosaic = [[f"h{i}" for i in range(n_top)], ["marginal"] * n_top]
    figure = new_figure(figsize, (6.0 * n_top if n_top > 1 else 8.0, 7.5))
    axes = figure.subplot_mosaic(mosaic)
    for i, level in enumerate(levels):
        ax = axes[f"h{i}"]
        front_axes(ax, world, None, offset=shift)
        log_density = input_density.score_samples(np.column_stack([fine, np.full(len(fine), level)]))
        shade = np.exp(log_density - log_density.max()).reshape(fine_y.shape)
        ax.pcolormesh(fine_y, fine_z, shade, cmap="Blues", vmin=0.0, vmax=1.0, shading="auto", zorder=0.5, alpha=0.8)
        direction = _gmr_field(gmm, inputs, outputs, np.column_stack([position, np.full(len(position), level)]))
        _quiver(ax, grid_y, grid_z, direction, POLICY_COLOURS["gmm"], spacing)
        ax.set_title(f"GMM, H = {level:g}")
    ax = axes["marginal"]
    front_axes(ax, world, None, offset=shift)
    _quiver(ax, grid_y, grid_z, _marginal_field(gmm, inputs[:3], outputs, position), POLICY_COLOURS["gmm"], spacing,
            label="GMM", width=0.006 if qem is not None else 0.0035)
    if qem is not None:  # drawn thinner, outlined, over the GMM's arrows
        _quiver(ax, grid_y, grid_z, _marginal_field(qem, inputs[:3], outputs, position), POLICY_COLOURS["qem"],
                spacing, label="Q-EM", width=0.0028, edge="0.2")
    ax.legend(loc="upper right", fontsize="small", framealpha=0.85)
    ax.set_title("entropy marginalised out" + (": GMM and Q-EM" if qem is not None else ": GMM"))
    for ax in axes.values():
        ax.set_xlabel("y [m] (socket frame, +y to the teacher's left)")
    figure.suptitle(title or f"Policy direction field on the plane x = {plane_x:g} m")
    return save_png(figure, out, dpi)
