r"""The critic's value :math:`\hat V^\pi` over the most likely state :math:`\hat x` (Fig. 4.8; the LWR
value of Eq. 4.4.3-4.4.4 after fitted policy evaluation, Alg. 1)."""
from __future__ import annotations

import logging
import math
import os
from pathlib import Path

import numpy as np

from pbdpomdp.studies.common.figures.canvas import DPI, new_figure, png_path, save_png
from pbdpomdp.studies.common.figures.checks import as_points, as_sample, as_world
from pbdpomdp.studies.common.figures.views import front_axes, top_axes
from pbdpomdp.world import World

logger = logging.getLogger(__name__)


def value_function(beliefs: np.ndarray, values: np.ndarray, world: World, path: str | os.PathLike,
                   threshold: float | None = None, *, max_points: int = 20000,
                   title: str = "Value over the most likely state",
                   figsize: tuple[float, float] | None = None, dpi: int = DPI) -> Path:
    r"""The value :math:`\hat V^\pi(\hat x)` over the most likely state (Fig. 4.8).

    Three panels: a 3-D scatter of :math:`\hat x` coloured by value with the wall's front face and
    the socket outlined and the teachers' heading (-x) as a red arrow, and the front and top
    projections (higher values drawn over lower ones).

    Parameters
    ----------
    beliefs : (N, 4) or (N, 3) array
        Beliefs ``[x_map (3), H]`` (or just the positions) in the wall frame, metres; the entropy
        column is not used. (Socket-frame beliefs: add ``world.socket_position`` first.)
    values : (N,) array
        The critic's value at each belief.
    world : World
    path : path
        The PNG to write.
    threshold : float, optional
        Draw only the beliefs whose value exceeds it (the thesis: 0.25). When none does the panels
        are left empty with a note (and a warning is logged) rather than failing.
    max_points : int
        At most this many points are drawn (evenly spaced in the given order, deterministic).

    Returns
    -------
    Path
        ``path``.
    """
    out = png_path(path)
    world = as_world(world)
    beliefs = as_points(beliefs, "beliefs", (4, 3))
    values = as_sample(values, "values", allow_empty=False)
    if len(values) != len(beliefs):
        raise ValueError(f"values has {len(values)} entries but beliefs has {len(beliefs)} rows")
    if threshold is not None and not math.isfinite(threshold):
        raise ValueError(f"threshold must be finite or None, got {threshold!r}")
    if isinstance(max_points, bool) or not isinstance(max_points, (int, np.integer)) or max_points < 1:
        raise ValueError(f"max_points must be a positive int, got {max_points!r}")
    keep = np.flatnonzero(values > threshold) if threshold is not None else np.arange(len(values))
    if len(keep) > max_points:
        keep = keep[np.linspace(0, len(keep) - 1, max_points).round().astype(int)]
    keep = keep[np.argsort(values[keep], kind="stable")]
    position, value = beliefs[keep, :3], values[keep]
    if len(keep):
        vmin, vmax = float(value.min()), float(value.max())
    else:
        logger.warning("value_function: no belief has a value above %s; drawing empty panels", threshold)
        vmin, vmax = 0.0, 1.0
    if vmax <= vmin:
        vmax = vmin + 1.0
    figure = new_figure(figsize, (15.0, 4.8))
    grid = figure.add_gridspec(1, 3, width_ratios=[1.2, 1.0, 1.0])
    ax3 = figure.add_subplot(grid[0, 0], projection="3d")
    wall = world.wall
    y0, y1, z0, z1 = wall.lower[1], wall.upper[1], wall.lower[2], wall.upper[2]
    x_face = float(wall.upper[0])
    ax3.plot([x_face] * 5, [y0, y1, y1, y0, y0], [z0, z0, z1, z1, z0], color="0.3", lw=1.0)
    socket = world.socket_boxes[0]
    sy0, sy1, sz0, sz1 = socket.lower[1], socket.upper[1], socket.lower[2], socket.upper[2]
    ax3.plot([socket.upper[0]] * 5, [sy0, sy1, sy1, sy0, sy0], [sz0, sz0, sz1, sz1, sz0], color="black", lw=1.2)
    ax3.quiver(0.45, 0.0, 0.1, -0.15, 0.0, 0.0, color="tab:red", lw=2, arrow_length_ratio=0.3)
    scatter = ax3.scatter(position[:, 0], position[:, 1], position[:, 2], c=value, cmap="viridis",
                          vmin=vmin, vmax=vmax, s=4, depthshade=False)
    ax3.set_ylim(y1, y0)  # +y to the left as seen from the teacher's side (the frame is left-handed)
    ax3.set_xlabel("x [m]")
    ax3.set_ylabel("y [m]")
    ax3.set_zlabel("z [m]")
    ax3.view_init(elev=20, azim=25)  # looking from the teacher's side, +y to the left
    front = figure.add_subplot(grid[0, 1])
    front_axes(front, world, None, position[:, [1, 2]] if len(keep) else None)
    front.scatter(position[:, 1], position[:, 2], c=value, cmap="viridis", vmin=vmin, vmax=vmax, s=4, zorder=3)
    front.set_title("front")
    top = figure.add_subplot(grid[0, 2])
    top_axes(top, world, None, position[:, [1, 0]] if len(keep) else None)
    top.scatter(position[:, 1], position[:, 0], c=value, cmap="viridis", vmin=vmin, vmax=vmax, s=4, zorder=3)
    top.set_title("top")
    if not len(keep):
        for ax in (front, top):
            ax.text(0.5, 0.5, f"no belief with V > {threshold:g}", transform=ax.transAxes, ha="center")
    figure.colorbar(scatter, ax=[front, top], shrink=0.8, label="V")
    shown = f", V > {threshold:g}" if threshold is not None else ""
    figure.suptitle(f"{title} ({len(keep)} of {len(values)} beliefs{shown})")
    return save_png(figure, out, dpi)
