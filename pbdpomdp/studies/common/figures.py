r"""Figures of the search-phase studies (§4.4-§4.6), drawn with matplotlib into PNG files.

Every function takes the data to draw and an output path, writes one PNG (atomically: rendered in
memory, then written to a temporary file that is renamed over the target) and returns the path. The
figures are built on :class:`matplotlib.figure.Figure` directly, never through ``pyplot``, so no
global state or GUI backend is touched. Nothing is printed.

What each draws (figure numbers of the chapter):

* :func:`distance_boxplot` — distance travelled until the socket's edge, grouped by condition, one
  box per policy (Fig. 4.15, 4.16, 4.20, 4.22, 4.25, 4.26).
* :func:`trajectories` — true plug paths, wall seen from the front and from above (Fig. 4.13, 4.21, 4.23).
* :func:`visit_density` — 2-D histogram of the visited (y, z) per policy (Fig. 4.13, third column).
* :func:`first_contacts` — first wall contacts with fitted 2-sigma ellipses (Fig. 4.14).
* :func:`value_function` — the critic's value :math:`\hat V^\pi` over the most likely state
  :math:`\hat x` (Fig. 4.8; LWR value of Eq. 4.4.3-4.4.4 after fitted policy evaluation, Alg. 1).
* :func:`policy_vector_fields` — the GMR direction field :math:`\mathbb{E}\{\pi_\theta(\dot x | b)\}`
  (Eq. 4.5.1) on the wall plane at fixed entropies, and with the entropy marginalised out (Fig. 4.10).
* :func:`best_worst_demonstrations` — the demonstrations that gain the most and least value (Fig. 4.9).
* :func:`teacher_times` — the teachers' times per group and socket (Fig. 4.6, bottom).

Views. Positions are in the wall frame (+x out of the wall toward the teacher, +y to the teacher's
left, +z up; metres). The *front view* shows the wall as the teacher faces it: y horizontal with +y
on the LEFT (the axis is inverted) and z up. The *top view* looks down from above the teacher's
head: y horizontal with +y on the left again, so it lines up with the front view, and x downward, so
the wall is at the top and the teacher's side at the bottom.

Colours are fixed per policy so that every figure reads the same: GMM orange, Q-EM gold, Greedy blue,
Spiral green, teachers / humans / groups grey, anything else from a cycle (:func:`policy_styles`);
names that share a colour (e.g. "GMM #5" and "GMM #7") are told apart by hatching or line style.
"""
from __future__ import annotations

import io
import logging
import math
import os
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Ellipse, Patch, Rectangle

from pbdpomdp.envs.search import START_REGION
from pbdpomdp.studies.common.report import write_bytes_atomic
from pbdpomdp.world import HOLE_RADIUS, Box, World

__all__ = [
    "POLICY_COLOURS",
    "policy_styles",
    "covariance_ellipse",
    "distance_boxplot",
    "trajectories",
    "visit_density",
    "first_contacts",
    "visit_histogram",
    "best_and_worst",
    "value_function",
    "policy_vector_fields",
    "best_worst_demonstrations",
    "teacher_times",
]

logger = logging.getLogger(__name__)

#: Colours of the named policies (matched on the start of the lower-case name without spaces,
#: hyphens or underscores: "Q-EM #5" is Q-EM).
POLICY_COLOURS = {"qem": "#e6b800", "gmm": "tab:orange", "greedy": "tab:blue", "spiral": "tab:green"}
_HUMAN_WORDS = ("teacher", "human", "group")
_HUMAN_COLOUR = "0.6"
_OTHER_COLOURS = ("tab:purple", "tab:brown", "tab:pink", "tab:cyan", "tab:olive", "tab:red")
_HATCHES = ("", "//", "\\\\", "xx", "..", "oo")
_LINESTYLES = ("-", "--", ":", "-.")
_BEST, _WORST = "tab:red", "tab:blue"
_DPI = 100


# ----------------------------------------------------------------------------------- helpers
def policy_styles(names: Sequence[str]) -> dict[str, tuple[str, int]]:
    """Colour and variant index of each policy name, ``{name: (colour, variant)}``.

    ``variant`` counts the earlier names with the same colour (0 for the first); it selects a hatch
    (box plots) or a line style (paths) so that same-coloured policies stay distinguishable.
    """
    styles: dict[str, tuple[str, int]] = {}
    used: dict[str, int] = {}
    n_other = 0
    for name in names:
        if name in styles:
            continue
        key = re.sub(r"[\s_\-]", "", str(name).lower())
        colour = next((c for prefix, c in POLICY_COLOURS.items() if key.startswith(prefix)), None)
        if colour is None and any(word in key for word in _HUMAN_WORDS):
            colour = _HUMAN_COLOUR
        if colour is None:
            colour = _OTHER_COLOURS[n_other % len(_OTHER_COLOURS)]
            n_other += 1
        styles[name] = (colour, used.get(colour, 0))
        used[colour] = used.get(colour, 0) + 1
    return styles


def _png_path(path: str | os.PathLike) -> Path:
    try:
        out = Path(path)
    except TypeError:
        raise ValueError(f"path must be a file path, got {path!r}") from None
    if out.suffix.lower() != ".png":
        raise ValueError(f"path must name a .png file, got {str(out)!r}")
    return out


def _figure(figsize: tuple[float, float] | None, default: tuple[float, float]) -> Figure:
    size = default if figsize is None else figsize
    try:
        width, height = (float(v) for v in size)
    except (TypeError, ValueError):
        raise ValueError(f"figsize must be (width, height) in inches, got {figsize!r}") from None
    if not (0 < width <= 50 and 0 < height <= 50):
        raise ValueError(f"figsize must be positive and at most 50 inches, got {figsize!r}")
    return Figure(figsize=(width, height), layout="constrained")


def _save(figure: Figure, path: Path, dpi: int) -> Path:
    if isinstance(dpi, bool) or not isinstance(dpi, (int, np.integer)) or not 10 <= dpi <= 600:
        raise ValueError(f"dpi must be an int in [10, 600], got {dpi!r}")
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=int(dpi))
    return write_bytes_atomic(path, buffer.getvalue())


def _points(values: Any, name: str, width: int | tuple[int, ...], allow_empty: bool = False) -> np.ndarray:
    """A finite (N, width) float array (width may be a tuple of accepted widths)."""
    widths = (width,) if isinstance(width, int) else width
    try:
        array = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a numeric array of shape (N, {widths[0]})") from None
    if allow_empty and array.size == 0:
        return np.empty((0, widths[0]))
    if array.ndim != 2 or array.shape[1] not in widths or len(array) == 0:
        raise ValueError(f"{name} must have shape (N, {' or '.join(map(str, widths))}) with N >= 1, "
                         f"got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} contains NaN or inf")
    return array


def _sample(values: Any, name: str, allow_empty: bool = True) -> np.ndarray:
    """A finite 1-D float array."""
    try:
        array = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a 1-D numeric array") from None
    if array.ndim != 1 or (len(array) == 0 and not allow_empty):
        raise ValueError(f"{name} must be a {'' if allow_empty else 'non-empty '}1-D array, got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} contains NaN or inf")
    return array


def _check_world(world: Any) -> World:
    if not isinstance(world, World):
        raise ValueError(f"world must be a pbdpomdp.world.World, got {type(world).__name__}")
    return world


def _region(start_region: Box | Sequence | None) -> Box | None:
    if start_region is None or isinstance(start_region, Box):
        return start_region
    try:
        lower, upper = start_region
        return Box(lower, upper)
    except (TypeError, ValueError) as error:
        raise ValueError(f"start_region must be a Box or (lower (3,), upper (3,)), got {start_region!r}: {error}") from None


def _path_dict(paths: Any, name: str = "paths") -> dict[str, list[np.ndarray]]:
    if not isinstance(paths, Mapping) or not paths:
        raise ValueError(f"{name} must be a non-empty mapping policy -> list of (T, 3) arrays")
    out = {}
    for policy, items in paths.items():
        if isinstance(items, np.ndarray):
            raise ValueError(f"{name}[{policy!r}] must be a list of (T, 3) arrays, not one array")
        out[str(policy)] = [_points(p, f"{name}[{policy!r}][{i}]", 3) for i, p in enumerate(items)]
    if not any(out.values()):
        raise ValueError(f"{name} holds no path at all")
    return out


def _span(lo: float, hi: float, data: np.ndarray | None, margin: float) -> tuple[float, float]:
    if data is not None and data.size:
        lo, hi = min(lo, float(data.min())), max(hi, float(data.max()))
    return lo - margin, hi + margin


def _front_axes(ax, world: World, start_region: Box | None, data: np.ndarray | None = None,
                offset: np.ndarray | None = None) -> None:
    """Draw the wall, the socket and the start region seen from the front; +y on the left.

    ``data`` (N, 2) of (y, z) widens the limits; ``offset`` (3,) is subtracted from the geometry
    (to draw in the socket frame).
    """
    shift = np.zeros(3) if offset is None else np.asarray(offset, dtype=float)
    wall_lo, wall_hi = world.wall.lower - shift, world.wall.upper - shift
    ax.add_patch(Rectangle((wall_lo[1], wall_lo[2]), *(wall_hi - wall_lo)[1:], facecolor="0.95",
                           edgecolor="0.3", lw=1.0, zorder=0))
    for box in world.socket_boxes:
        lo, hi = box.lower - shift, box.upper - shift
        ax.add_patch(Rectangle((lo[1], lo[2]), *(hi - lo)[1:], facecolor="0.8", edgecolor="0.35",
                               lw=0.5, zorder=1))
    for hole in world.holes - shift:
        ax.add_patch(Circle((hole[1], hole[2]), HOLE_RADIUS, color="black", zorder=1))
    if start_region is not None:
        lo, hi = start_region.lower - shift, start_region.upper - shift
        ax.add_patch(Rectangle((lo[1], lo[2]), *(hi - lo)[1:], fill=False, edgecolor="tab:red",
                               ls="--", lw=1.0, zorder=1))
    y_lo, y_hi = _span(wall_lo[1], wall_hi[1], None if data is None else data[:, 0], 0.03)
    z_lo, z_hi = _span(wall_lo[2], wall_hi[2], None if data is None else data[:, 1], 0.03)
    ax.set_xlim(y_hi, y_lo)  # inverted: +y on the left, as the teacher sees the wall
    ax.set_ylim(z_lo, z_hi)
    ax.set_aspect("equal")
    ax.set_xlabel("y [m] (+y to the teacher's left)")
    ax.set_ylabel("z [m]")


def _top_axes(ax, world: World, start_region: Box | None, data: np.ndarray | None = None) -> None:
    """Draw the wall, socket and start region seen from above; +y left, x increasing downward.

    ``data`` (N, 2) of (y, x) widens the limits.
    """
    wall = world.wall
    ax.add_patch(Rectangle((wall.lower[1], wall.lower[0]), wall.size[1], wall.size[0], facecolor="0.6",
                           edgecolor="0.3", lw=1.0, zorder=0))
    for box in world.socket_boxes:
        ax.add_patch(Rectangle((box.lower[1], box.lower[0]), box.size[1], box.size[0], facecolor="0.8",
                               edgecolor="0.35", lw=0.5, zorder=1))
    x_hi = float(wall.upper[0]) + 0.05
    if start_region is not None:
        ax.add_patch(Rectangle((start_region.lower[1], start_region.lower[0]), start_region.size[1],
                               start_region.size[0], fill=False, edgecolor="tab:red", ls="--", lw=1.0, zorder=1))
        x_hi = max(x_hi, float(start_region.upper[0]))
    y_lo, y_hi = _span(wall.lower[1], wall.upper[1], None if data is None else data[:, 0], 0.03)
    x_lo, x_top = _span(wall.lower[0], x_hi, None if data is None else data[:, 1], 0.02)
    ax.set_xlim(y_hi, y_lo)
    ax.set_ylim(x_top, x_lo)  # x grows downward: the wall at the top, the teacher below
    ax.set_aspect("equal")
    ax.set_xlabel("y [m] (+y to the teacher's left)")
    ax.set_ylabel("x [m] (distance from the wall)")


def _line_style(variant: int) -> str:
    return _LINESTYLES[variant % len(_LINESTYLES)]


def _legend_lines(styles: Mapping[str, tuple[str, int]], names: Sequence[str]) -> list[Line2D]:
    return [Line2D([], [], color=styles[n][0], ls=_line_style(styles[n][1]), lw=2, label=n) for n in names]


# ------------------------------------------------------------------------------ box plots
def _boxes(ax, groups: Mapping[str, Mapping[str, np.ndarray]], where: str) -> None:
    """Grouped box plots: one cluster per condition, one box per policy (consistent styles)."""
    if not isinstance(groups, Mapping) or not groups:
        raise ValueError(f"{where} must be a non-empty mapping condition -> {{policy: values}}")
    checked: dict[str, dict[str, np.ndarray]] = {}
    for condition, by_policy in groups.items():
        if not isinstance(by_policy, Mapping):
            raise ValueError(f"{where}[{condition!r}] must be a mapping policy -> values")
        checked[str(condition)] = {str(p): _sample(v, f"{where}[{condition!r}][{p!r}]") for p, v in by_policy.items()}
    policies = list(dict.fromkeys(p for by_policy in checked.values() for p in by_policy))
    if not any(len(v) for by_policy in checked.values() for v in by_policy.values()):
        raise ValueError(f"{where} holds no value at all")
    styles = policy_styles(policies)
    n = len(policies)
    width = 0.8 / n
    centres = np.arange(len(checked), dtype=float)
    for c, by_policy in zip(centres, checked.values()):
        for j, policy in enumerate(policies):
            values = by_policy.get(policy)
            if values is None or len(values) == 0:
                continue
            position = c - 0.4 + width * (j + 0.5)
            parts = ax.boxplot([values], positions=[position], widths=0.85 * width, patch_artist=True,
                               manage_ticks=False, flierprops={"markersize": 3, "marker": "o"},
                               medianprops={"color": "black", "lw": 1.3})
            colour, variant = styles[policy]
            for box in parts["boxes"]:
                box.set_facecolor(colour)
                box.set_edgecolor("0.15")
                box.set_hatch(_HATCHES[variant % len(_HATCHES)])
    ax.set_xticks(centres, list(checked))
    ax.set_xlim(-0.6, len(checked) - 0.4)
    handles = [Patch(facecolor=styles[p][0], edgecolor="0.15", hatch=_HATCHES[styles[p][1] % len(_HATCHES)],
                     label=p) for p in policies]
    ax.legend(handles=handles, loc="best", fontsize="small", framealpha=0.85)
    ax.grid(axis="y", alpha=0.3)


def distance_boxplot(groups: Mapping[str, Mapping[str, np.ndarray]], path: str | os.PathLike, title: str,
                     ylabel: str = "distance to the socket's edge [m]", *,
                     figsize: tuple[float, float] | None = None, dpi: int = _DPI) -> Path:
    """Grouped box plots of distances (Fig. 4.15, 4.16, 4.20, 4.22, 4.25).

    Parameters
    ----------
    groups : mapping condition -> mapping policy -> (N,) array
        Distances (m) per condition and policy; the clusters follow the conditions' order and the
        boxes inside a cluster the order in which policies first appear. A missing or empty entry
        leaves a gap. Values must be finite.
    path : path
        The PNG to write.
    title, ylabel : str
        Figure title and y-axis label.
    figsize : (width, height), optional
        Inches; default (1.6 + 1.9 per condition, 4.5). The PNG is ``figsize * dpi`` pixels.
    dpi : int

    Returns
    -------
    Path
        ``path``.
    """
    path = _png_path(path)
    n_conditions = len(groups) if isinstance(groups, Mapping) else 1
    figure = _figure(figsize, (1.6 + 1.9 * max(n_conditions, 1), 4.5))
    ax = figure.add_subplot()
    _boxes(ax, groups, "groups")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    return _save(figure, path, dpi)


def teacher_times(table: Mapping[str, np.ndarray], path: str | os.PathLike, *,
                  title: str = "Time to connect once the socket is localised", ylabel: str = "time [s]",
                  figsize: tuple[float, float] | None = None, dpi: int = _DPI) -> Path:
    """Box plot of the teachers' times per group / socket (Fig. 4.6, bottom).

    Parameters
    ----------
    table : mapping label -> (N,) array
        Times (s) per group, e.g. ``{"Group A": ..., "Group A*": ..., "Group B": ..., "Group B*": ...}``
        (the asterisk: the group after changing sockets). Labels starting with "Group A" are red and
        "Group B" blue, as in the thesis; others take a cycle of colours.
    path : path
        The PNG to write.

    Returns
    -------
    Path
        ``path``.
    """
    path = _png_path(path)
    if not isinstance(table, Mapping) or not table:
        raise ValueError("table must be a non-empty mapping label -> times")
    data = {str(k): _sample(v, f"table[{k!r}]") for k, v in table.items()}
    if not any(len(v) for v in data.values()):
        raise ValueError("table holds no time at all")
    figure = _figure(figsize, (1.5 + 1.2 * len(data), 4.2))
    ax = figure.add_subplot()
    n_other = 0
    for i, (label, values) in enumerate(data.items()):
        if len(values) == 0:
            continue
        key = label.lower().replace(" ", "")
        if key.startswith("groupa"):
            colour = "tab:red"
        elif key.startswith("groupb"):
            colour = "tab:blue"
        else:
            colour = _OTHER_COLOURS[n_other % len(_OTHER_COLOURS)]
            n_other += 1
        parts = ax.boxplot([values], positions=[i], widths=0.6, patch_artist=True, manage_ticks=False,
                           medianprops={"color": "black"}, flierprops={"markersize": 3})
        parts["boxes"][0].set_facecolor(colour)
        parts["boxes"][0].set_alpha(0.75)
    ax.set_xticks(np.arange(len(data)), list(data))
    ax.set_xlim(-0.6, len(data) - 0.4)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(axis="y", alpha=0.3)
    return _save(figure, path, dpi)


# ---------------------------------------------------------------------------------- paths
def trajectories(paths: Mapping[str, Sequence[np.ndarray]], world: World, path: str | os.PathLike,
                 title: str, *, start_region: Box | Sequence | None = START_REGION,
                 markers: Mapping[str, np.ndarray] | None = None,
                 figsize: tuple[float, float] | None = None, dpi: int = _DPI) -> Path:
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
    out = _png_path(path)
    world = _check_world(world)
    data = _path_dict(paths)
    region = _region(start_region)
    marks = {str(k): _points(np.reshape(v, (1, -1)), f"markers[{k!r}]", 3)[0] for k, v in (markers or {}).items()}
    styles = policy_styles(list(data))
    everything = np.concatenate([p for items in data.values() for p in items] + [np.reshape(list(marks.values()), (-1, 3))])
    figure = _figure(figsize, (12.0, 4.6))
    front, top = figure.subplots(1, 2)
    _front_axes(front, world, region, everything[:, [1, 2]])
    _top_axes(top, world, region, everything[:, [1, 0]])
    for policy, items in data.items():
        colour, variant = styles[policy]
        alpha = 0.75 if len(items) <= 10 else 0.45
        for p in items:
            for ax, (u, v) in ((front, (1, 2)), (top, (1, 0))):
                ax.plot(p[:, u], p[:, v], color=colour, ls=_line_style(variant), lw=0.9, alpha=alpha, zorder=3)
                ax.plot(p[0, u], p[0, v], "^", color=colour, mec="black", mew=0.4, ms=4, zorder=4)
                ax.plot(p[-1, u], p[-1, v], "o", color=colour, mec="black", mew=0.4, ms=3, zorder=4)
    handles = _legend_lines(styles, list(data))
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
    return _save(figure, out, dpi)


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
    world = _check_world(world)
    if isinstance(cell, bool) or not (isinstance(cell, (int, float)) and math.isfinite(cell) and 0.001 <= cell <= 0.2):
        raise ValueError(f"cell must be a size in [0.001, 0.2] m, got {cell!r}")
    if max_distance is not None and not (isinstance(max_distance, (int, float)) and math.isfinite(max_distance)
                                         and max_distance >= 0):
        raise ValueError(f"max_distance must be None or a non-negative distance, got {max_distance!r}")
    if isinstance(paths, np.ndarray):
        raise ValueError("paths must be a sequence of (T, 3) arrays, not one array")
    items = [_points(p, f"paths[{i}]", 3) for i, p in enumerate(paths)]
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
                  figsize: tuple[float, float] | None = None, dpi: int = _DPI) -> Path:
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
    out = _png_path(path)
    world = _check_world(world)
    data = _path_dict(paths)
    histograms = {policy: visit_histogram(items, world, cell=cell, max_distance=max_distance)
                  for policy, items in data.items()}
    y_edges, z_edges = next(iter(histograms.values()))[1:]
    histograms = {policy: h[0] for policy, h in histograms.items()}
    vmax = max(float(h.max()) for h in histograms.values()) or 1.0
    n = len(histograms)
    columns = min(n, 3)
    rows = math.ceil(n / columns)
    figure = _figure(figsize, (4.6 * columns + 0.8, 2.7 * rows + 0.6))
    axes = np.atleast_1d(figure.subplots(rows, columns, squeeze=False)).ravel()
    image = None
    for ax, (policy, histogram) in zip(axes, histograms.items()):
        _front_axes(ax, world, None)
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
    return _save(figure, out, dpi)


# ------------------------------------------------------------------------------- contacts
def covariance_ellipse(points: np.ndarray, n_sigma: float = 2.0) -> tuple[np.ndarray, float, float, float]:
    """The ``n_sigma`` ellipse of a Gaussian fitted to 2-D points.

    Parameters
    ----------
    points : (N, 2) array, N >= 2
    n_sigma : float

    Returns
    -------
    centre : (2,) array
        The sample mean.
    width, height : float
        Full axis lengths ``2 n_sigma sqrt(lambda)`` along the major and minor eigenvectors of the
        sample covariance (ddof 1).
    angle : float
        Angle of the major axis from the first coordinate axis, degrees in (-90, 90].
    """
    points = _points(points, "points", 2)
    if len(points) < 2:
        raise ValueError("points must hold at least 2 points to fit a covariance")
    if not (math.isfinite(n_sigma) and n_sigma > 0):
        raise ValueError(f"n_sigma must be positive, got {n_sigma!r}")
    centre = points.mean(axis=0)
    eigenvalues, eigenvectors = np.linalg.eigh(np.cov(points.T))
    eigenvalues = np.clip(eigenvalues, 0.0, None)
    major = eigenvectors[:, 1]
    angle = math.degrees(math.atan2(major[1], major[0]))
    if angle <= -90.0:
        angle += 180.0
    elif angle > 90.0:
        angle -= 180.0
    return (centre, 2 * n_sigma * math.sqrt(eigenvalues[1]), 2 * n_sigma * math.sqrt(eigenvalues[0]), angle)


def first_contacts(contacts: Mapping[str, np.ndarray], world: World, path: str | os.PathLike, *,
                   title: str = "First contact with the wall", n_sigma: float = 2.0,
                   start_region: Box | Sequence | None = START_REGION,
                   figsize: tuple[float, float] | None = None, dpi: int = _DPI) -> Path:
    """First wall-contact positions per policy, with fitted ``n_sigma`` ellipses (Fig. 4.14).

    Parameters
    ----------
    contacts : mapping policy -> (N, 3) array
        First contact positions (plug centre) in the wall frame, metres; drawn in the front view.
        A policy with fewer than two contacts gets no ellipse; an empty array is allowed.
    world : World
    path : path
        The PNG to write.
    n_sigma : float
        Ellipse size in standard deviations (the thesis: 2).
    start_region : Box or (lower, upper) or None
        Drawn dashed (its (y, z) extent); None for none.

    Returns
    -------
    Path
        ``path``.
    """
    out = _png_path(path)
    world = _check_world(world)
    if not isinstance(contacts, Mapping) or not contacts:
        raise ValueError("contacts must be a non-empty mapping policy -> (N, 3) array")
    data = {str(k): _points(v, f"contacts[{k!r}]", 3, allow_empty=True) for k, v in contacts.items()}
    if not any(len(v) for v in data.values()):
        raise ValueError("contacts holds no contact at all")
    if not (math.isfinite(n_sigma) and n_sigma > 0):
        raise ValueError(f"n_sigma must be positive, got {n_sigma!r}")
    styles = policy_styles(list(data))
    figure = _figure(figsize, (9.0, 5.0))
    ax = figure.add_subplot()
    _front_axes(ax, world, _region(start_region), np.concatenate(list(data.values()))[:, [1, 2]])
    handles = []
    for policy, points in data.items():
        colour, variant = styles[policy]
        ax.scatter(points[:, 1], points[:, 2], s=14, color=colour, edgecolors="black", linewidths=0.3, zorder=3)
        label = f"{policy} (n = {len(points)})"
        if len(points) >= 2:
            centre, width, height, angle = covariance_ellipse(points[:, 1:3], n_sigma)
            ax.add_patch(Ellipse(centre, width, height, angle=angle, fill=False, edgecolor=colour,
                                 ls=_line_style(variant), lw=2.0, zorder=4))
            ax.plot(*centre, "+", color=colour, ms=9, mew=2, zorder=4)
        handles.append(Line2D([], [], color=colour, ls=_line_style(variant), marker="o", mec="black", mew=0.3,
                              label=label))
    ax.legend(handles=handles, loc="upper right", fontsize="small", framealpha=0.85,
              title=f"ellipses: {n_sigma:g} sigma", title_fontsize="small")
    ax.set_title(title)
    return _save(figure, out, dpi)


# ---------------------------------------------------------------------------------- value
def value_function(beliefs: np.ndarray, values: np.ndarray, world: World, path: str | os.PathLike,
                   threshold: float | None = None, *, max_points: int = 20000,
                   title: str = "Value over the most likely state",
                   figsize: tuple[float, float] | None = None, dpi: int = _DPI) -> Path:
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
    out = _png_path(path)
    world = _check_world(world)
    beliefs = _points(beliefs, "beliefs", (4, 3))
    values = _sample(values, "values", allow_empty=False)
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
    figure = _figure(figsize, (15.0, 4.8))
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
    _front_axes(front, world, None, position[:, [1, 2]] if len(keep) else None)
    front.scatter(position[:, 1], position[:, 2], c=value, cmap="viridis", vmin=vmin, vmax=vmax, s=4, zorder=3)
    front.set_title("front")
    top = figure.add_subplot(grid[0, 2])
    _top_axes(top, world, None, position[:, [1, 0]] if len(keep) else None)
    top.scatter(position[:, 1], position[:, 0], c=value, cmap="viridis", vmin=vmin, vmax=vmax, s=4, zorder=3)
    top.set_title("top")
    if not len(keep):
        for ax in (front, top):
            ax.text(0.5, 0.5, f"no belief with V > {threshold:g}", transform=ax.transAxes, ha="center")
    figure.colorbar(scatter, ax=[front, top], shrink=0.8, label="V")
    shown = f", V > {threshold:g}" if threshold is not None else ""
    figure.suptitle(f"{title} ({len(keep)} of {len(values)} beliefs{shown})")
    return _save(figure, out, dpi)


# ---------------------------------------------------------------------------- vector fields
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
                         figsize: tuple[float, float] | None = None, dpi: int = _DPI) -> Path:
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
    out = _png_path(path)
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
    world = World.default() if world is None else _check_world(world)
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
    figure = _figure(figsize, (6.0 * n_top if n_top > 1 else 8.0, 7.5))
    axes = figure.subplot_mosaic(mosaic)
    for i, level in enumerate(levels):
        ax = axes[f"h{i}"]
        _front_axes(ax, world, None, offset=shift)
        log_density = input_density.score_samples(np.column_stack([fine, np.full(len(fine), level)]))
        shade = np.exp(log_density - log_density.max()).reshape(fine_y.shape)
        ax.pcolormesh(fine_y, fine_z, shade, cmap="Blues", vmin=0.0, vmax=1.0, shading="auto", zorder=0.5, alpha=0.8)
        direction = _gmr_field(gmm, inputs, outputs, np.column_stack([position, np.full(len(position), level)]))
        _quiver(ax, grid_y, grid_z, direction, POLICY_COLOURS["gmm"], spacing)
        ax.set_title(f"GMM, H = {level:g}")
    ax = axes["marginal"]
    _front_axes(ax, world, None, offset=shift)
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
    return _save(figure, out, dpi)


# --------------------------------------------------------------------------- demonstrations
def best_and_worst(scores: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Indices of the ``k`` highest and the ``k`` lowest ``scores`` (N,), best first and worst first.

    Ties keep the given order (stable sort). When ``2 k > N`` the count is lowered to ``N // 2`` (logged),
    so that no index is in both; N must be at least 2.
    """
    scores = _sample(scores, "scores", allow_empty=False)
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1:
        raise ValueError(f"k must be a positive int, got {k!r}")
    if len(scores) < 2:
        raise ValueError(f"scores must hold at least 2 entries to pick best and worst, got {len(scores)}")
    if 2 * k > len(scores):
        logger.info("best_and_worst: k lowered from %d to %d (%d scores)", k, len(scores) // 2, len(scores))
        k = len(scores) // 2
    best = np.argsort(-scores, kind="stable")[:k]
    worst = np.argsort(scores, kind="stable")[:k]
    return best, worst


def best_worst_demonstrations(demos: Sequence[np.ndarray], scores: np.ndarray, world: World,
                              path: str | os.PathLike, k: int = 5, *,
                              start_region: Box | Sequence | None = START_REGION,
                              title: str = "Best (red) and worst (blue) demonstrations by value gained",
                              figsize: tuple[float, float] | None = None, dpi: int = _DPI) -> Path:
    """The ``k`` demonstrations of highest score in red and the ``k`` of lowest in blue (Fig. 4.9).

    Parameters
    ----------
    demos : sequence of (T, 3) arrays
        The demonstrations' positions (true positions, or the most likely states) in the wall frame,
        metres.
    scores : (N,) array
        One score per demonstration, e.g. the value gained ``V(b_T) - V(b_0)``; ties keep the
        given order.
    world : World
    path : path
        The PNG to write.
    k : int
        How many of each. When ``2 k`` exceeds the number of demonstrations, ``k`` is lowered to
        half of it (logged) so that no demonstration is both.

    Returns
    -------
    Path
        ``path``.
    """
    out = _png_path(path)
    world = _check_world(world)
    if isinstance(demos, np.ndarray) and demos.ndim != 1:
        raise ValueError("demos must be a sequence of (T, 3) arrays, not one array")
    trajectories_ = [_points(d, f"demos[{i}]", 3) for i, d in enumerate(demos)]
    scores = _sample(scores, "scores", allow_empty=False)
    if len(scores) != len(trajectories_):
        raise ValueError(f"scores has {len(scores)} entries but there are {len(trajectories_)} demos")
    best, worst = best_and_worst(scores, k)
    k = len(best)
    region = _region(start_region)
    chosen = np.concatenate([trajectories_[i] for i in np.concatenate([best, worst])])
    figure = _figure(figsize, (12.0, 4.6))
    front, top = figure.subplots(1, 2)
    _front_axes(front, world, region, chosen[:, [1, 2]])
    _top_axes(top, world, region, chosen[:, [1, 0]])
    for indices, colour in ((worst, _WORST), (best, _BEST)):
        for i in indices:
            p = trajectories_[i]
            for ax, (u, v) in ((front, (1, 2)), (top, (1, 0))):
                ax.plot(p[:, u], p[:, v], color=colour, lw=1.1, alpha=0.85, zorder=3)
                ax.plot(p[0, u], p[0, v], "^", color=colour, mec="black", mew=0.4, ms=5, zorder=4)
    if region is not None:
        y_mid = float(region.centre[1])
        top.annotate("", xy=(y_mid, region.lower[0] - 0.08), xytext=(y_mid, region.upper[0]),
                     arrowprops={"color": "tab:red", "width": 2.5, "headwidth": 9}, zorder=5)
    handles = [Line2D([], [], color=_BEST, lw=2, label=f"best {k} (scores {scores[best].min():.3g} .. {scores[best].max():.3g})"),
               Line2D([], [], color=_WORST, lw=2, label=f"worst {k} (scores {scores[worst].min():.3g} .. {scores[worst].max():.3g})")]
    front.legend(handles=handles, loc="upper right", fontsize="small", framealpha=0.85)
    front.set_title("front")
    top.set_title("top (arrow: the teacher's heading)")
    figure.suptitle(title)
    return _save(figure, out, dpi)
