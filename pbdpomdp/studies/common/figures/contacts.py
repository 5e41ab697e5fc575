"""First contacts with the wall, per policy, with fitted covariance ellipses (Fig. 4.14)."""
from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.lines import Line2D
from matplotlib.patches import Ellipse

from pbdpomdp.envs.search import START_REGION
from pbdpomdp.studies.common.figures.canvas import DPI, new_figure, png_path, save_png
from pbdpomdp.studies.common.figures.checks import as_points, as_region, as_world
from pbdpomdp.studies.common.figures.style import line_style, policy_styles
from pbdpomdp.studies.common.figures.views import front_axes
from pbdpomdp.world import Box, World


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
    points = as_points(points, "points", 2)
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
                   figsize: tuple[float, float] | None = None, dpi: int = DPI) -> Path:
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
    out = png_path(path)
    world = as_world(world)
    if not isinstance(contacts, Mapping) or not contacts:
        raise ValueError("contacts must be a non-empty mapping policy -> (N, 3) array")
    data = {str(k): as_points(v, f"contacts[{k!r}]", 3, allow_empty=True) for k, v in contacts.items()}
    if not any(len(v) for v in data.values()):
        raise ValueError("contacts holds no contact at all")
    if not (math.isfinite(n_sigma) and n_sigma > 0):
        raise ValueError(f"n_sigma must be positive, got {n_sigma!r}")
    styles = policy_styles(list(data))
    figure = new_figure(figsize, (9.0, 5.0))
    ax = figure.add_subplot()
    front_axes(ax, world, as_region(start_region), np.concatenate(list(data.values()))[:, [1, 2]])
    handles = []
    for policy, points in data.items():
        colour, variant = styles[policy]
        ax.scatter(points[:, 1], points[:, 2], s=14, color=colour, edgecolors="black", linewidths=0.3, zorder=3)
        label = f"{policy} (n = {len(points)})"
        if len(points) >= 2:
            centre, width, height, angle = covariance_ellipse(points[:, 1:3], n_sigma)
            ax.add_patch(Ellipse(centre, width, height, angle=angle, fill=False, edgecolor=colour,
                                 ls=line_style(variant), lw=2.0, zorder=4))
            ax.plot(*centre, "+", color=colour, ms=9, mew=2, zorder=4)
        handles.append(Line2D([], [], color=colour, ls=line_style(variant), marker="o", mec="black", mew=0.3,
                              label=label))
    ax.legend(handles=handles, loc="upper right", fontsize="small", framealpha=0.85,
              title=f"ellipses: {n_sigma:g} sigma", title_fontsize="small")
    ax.set_title(title)
    return save_png(figure, out, dpi)
