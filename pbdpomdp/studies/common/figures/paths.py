"""Where the plug went: its true paths in front and top views (Fig. 4.13, 4.21, 4.23) and the
histogram of the visited places on the wall (Fig. 4.13, third column)."""
from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.lines import Line2D
from matplotlib.patches import Patch, Rectangle

from pbdpomdp.envs.search import START_REGION
from pbdpomdp.studies.common.figures.canvas import DPI, new_figure, png_path, save_png
from pbdpomdp.studies.common.figures.checks import as_path_dict, as_points, as_region, as_world
from pbdpomdp.studies.common.figures.style import legend_lines, line_style, policy_styles
from pbdpomdp.studies.common.figures.views import front_axes, top_axes
from pbdpomdp.world import Box, World


def trajectories(paths: Mapping[str, Sequence[np.ndarray]], world: World, path: str | os.PathLike,
                 title: str, *, start_region: Box | Sequence | None = START_REGION,
                 markers: Mapping[str, np.ndarray] | None = None,
                 figsize: tuple[float, float] | None = None, dpi: int = DPI) -> Path:
    """True plug paths seen from the front and from above (Fig. 4.13 row 2, Fig. 4.21, 4.23).

    Parameters
    ----------
    paths : mapping policy -> list of (T, 3) arrays
        True plug-centre positions in the wall frame, metres. Each path starts with a small
        triangle and ends with a dot.
    world : World
        Drawn: the wall outline, the socket's boxes and holes.
    path : path
        The PNG to write.
    title : str
    start_region : Box or (lower (3,), upper (3,)) or None
        The prior's support, drawn as a red dashed rectangle (default: the search world's start
        region); None draws none.
    markers : mapping label -> (3,) array, optional
        Extra labelled points (e.g. ``{"true start": ..., "believed start": ...}``), drawn as black
        markers in both views.

    Returns
    -------
    Path
        ``path``.
    """
    out = png_path(path)
    world = as_world(world)
    data = as_path_dict(paths)
    region = as_region(start_region)
    marks = {str(k): as_points(np.reshape(v, (1, -1)), f"markers[{k!r}]", 3)[0] for k, v in (markers or {}).items()}
    styles = policy_styles(list(data))
    everything = np.concatenate([p for items in data.values() for p in items] + [np.reshape(list(marks.values()), (-1, 3))])
    figure = new_figure(figsize, (12.0, 4.6))
    front, top = figure.subplots(1, 2)
    front_axes(front, world, region, everything[:, [1, 2]])
    top_axes(top, world, region, everything[:, [1, 0]])
    for policy, items in data.items():
        colour, variant = styles[policy]
        alpha = 0.75 if len(items) <= 10 else 0.45
        for p in items:
            for ax, (u, v) in ((front, (1, 2)), (top, (1, 0))):
                ax.plot(p[:, u], p[:, v], color=colour, ls=line_style(variant), lw=0.9, alpha=alpha, zorder=3)
                ax.plot(p[0, u], p[0, v], "^", color=colour, mec="black", mew=0.4, ms=4, zorder=4)
                ax.plot(p[-1, u], p[-1, v], "o", color=colour, mec="black", mew=0.4, ms=3, zorder=4)
    handles = legend_lines(styles, list(data))
    for (label, point), symbol in zip(marks.items(), "soDPX*v<>"):
        for ax, (u, v) in ((front, (1, 2)), (top, (1, 0))):
            ax.plot(point[u], point[v], symbol, color="black", mfc="white", ms=7, mew=1.2, zorder=5)
        handles.append(Line2D([], [], marker=symbol, color="black", mfc="white", ls="", label=label))
    if region is not None:
        handles.append(Patch(fill=False, edgecolor="tab:red", ls="--", label="start region"))
    front.legend(handles=handles, loc="upper right", fontsize="small", framealpha=0.85)
    front.set_title("front (as the teacher faces the wall)")
    top.set_title("top (wall at the top)")
    figure.suptitle(title)
    return save_png(figure, out, dpi)


def visit_histogram(paths: Sequence[np.ndarray], world: World, *, cell: float = 0.02,
                    max_distance: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fraction of the samples of ``paths`` in each (y, z) cell of the wall (what :func:`visit_density` draws).

    Parameters
    ----------
    paths : sequence of (T, 3) arrays
        Positions in the wall frame, metres.
    world : World
        Its wall's (y, z) extent is the histogram's range (samples beyond it are not counted).
    cell : float
        Cell size, metres (the wall is split into ``round(size / cell)`` cells per axis).
    max_distance : float, optional
        Count only samples with ``x <= wall front + max_distance``; None counts all.

    Returns
    -------
    fraction : (n_y, n_z) array
        Samples per cell divided by the number of samples counted (all zeros if none).
    y_edges : (n_y + 1,) array
    z_edges : (n_z + 1,) array
    """
    world = as_world(world)
    if isinstance(cell, bool) or not (isinstance(cell, (int, float)) and math.isfinite(cell) and 0.001 <= cell <= 0.2):
        raise ValueError(f"cell must be a size in [0.001, 0.2] m, got {cell!r}")
    if max_distance is not None and not (isinstance(max_distance, (int, float)) and math.isfinite(max_distance)
                                         and max_distance >= 0):
        raise ValueError(f"max_distance must be None or a non-negative distance, got {max_distance!r}")
    if isinstance(paths, np.ndarray):
        raise ValueError("paths must be a sequence of (T, 3) arrays, not one array")
    items = [as_points(p, f"paths[{i}]", 3) for i, p in enumerate(paths)]
    wall = world.wall
    y_edges = np.linspace(wall.lower[1], wall.upper[1], max(1, round(wall.size[1] / cell)) + 1)
    z_edges = np.linspace(wall.lower[2], wall.upper[2], max(1, round(wall.size[2] / cell)) + 1)
    samples = np.concatenate(items) if items else np.empty((0, 3))
    if max_distance is not None:
        samples = samples[samples[:, 0] <= wall.upper[0] + max_distance]
    counts, _, _ = np.histogram2d(samples[:, 1], samples[:, 2], bins=(y_edges, z_edges))
    return counts / max(len(samples), 1), y_edges, z_edges


def visit_density(paths: Mapping[str, Sequence[np.ndarray]], world: World, path: str | os.PathLike, *,
                  cell: float = 0.02, max_distance: float | None = None, title: str | None = None,
                  figsize: tuple[float, float] | None = None, dpi: int = DPI) -> Path:
    """Where on the wall the plug went: a 2-D histogram of visited (y, z) per policy (Fig. 4.13).

    Parameters
    ----------
    paths : mapping policy -> list of (T, 3) arrays
        True positions in the wall frame, metres; every sample counts once (equal time steps, so
        the histogram is time spent per cell).
    world : World
        Its wall sets the histogram's extent; the socket is outlined.
    path : path
        The PNG to write.
    cell : float
        Histogram cell size, metres.
    max_distance : float, optional
        Only count samples within this distance of the wall's front face (x <= max_distance), e.g.
        0.01 for the places touched; None counts every sample projected onto the wall.
    title : str, optional

    Returns
    -------
    Path
        ``path``. Each panel shows the fraction of that policy's samples per cell, on one colour
        scale shared by all panels.
    """
    out = png_path(path)
    world = as_world(world)
    data = as_path_dict(paths)
    histograms = {policy: visit_histogram(items, world, cell=cell, max_distance=max_distance)
                  for policy, items in data.items()}
    y_edges, z_edges = next(iter(histograms.values()))[1:]
    histograms = {policy: h[0] for policy, h in histograms.items()}
    vmax = max(float(h.max()) for h in histograms.values()) or 1.0
    n = len(histograms)
    columns = min(n, 3)
    rows = math.ceil(n / columns)
    figure = new_figure(figsize, (4.6 * columns + 0.8, 2.7 * rows + 0.6))
    axes = np.atleast_1d(figure.subplots(rows, columns, squeeze=False)).ravel()
    image = None
    for ax, (policy, histogram) in zip(axes, histograms.items()):
        front_axes(ax, world, None)
        masked = np.ma.masked_equal(histogram.T, 0.0)
        image = ax.pcolormesh(y_edges, z_edges, masked, cmap="viridis", vmin=0.0, vmax=vmax, zorder=2)
        for box in world.socket_boxes[:1]:
            ax.add_patch(Rectangle((box.lower[1], box.lower[2]), *box.size[1:], fill=False,
                                   edgecolor="white", lw=1.0, zorder=3))
        ax.set_title(f"{policy} ({sum(len(p) for p in data[policy])} samples)")
    for ax in axes[n:]:
        ax.set_visible(False)
    figure.colorbar(image, ax=list(axes[:n]), shrink=0.85, label="fraction of samples per cell")
    if title:
        figure.suptitle(title)
    return save_png(figure, out, dpi)
