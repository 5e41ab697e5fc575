"""The wall seen from the front and from above: the axes the path, contact and value figures draw on.

Positions are in the wall frame (+x out of the wall toward the teacher, +y to the teacher's left,
+z up; metres). The *front view* shows the wall as the teacher faces it: y horizontal with +y on the
LEFT (the axis is inverted) and z up. The *top view* looks down from above the teacher's head: y
horizontal with +y on the left again, so it lines up with the front view, and x downward, so the
wall is at the top and the teacher's side at the bottom.
"""
from __future__ import annotations

import numpy as np
from matplotlib.patches import Circle, Rectangle

from pbdpomdp.world import HOLE_RADIUS, Box, World


def _span(lo: float, hi: float, data: np.ndarray | None, margin: float) -> tuple[float, float]:
    """Axis limits covering [lo, hi] and ``data`` (metres), widened by ``margin`` on each side."""
    if data is not None and data.size:
        lo, hi = min(lo, float(data.min())), max(hi, float(data.max()))
    return lo - margin, hi + margin


def front_axes(ax, world: World, start_region: Box | None, data: np.ndarray | None = None,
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


def top_axes(ax, world: World, start_region: Box | None, data: np.ndarray | None = None) -> None:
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
