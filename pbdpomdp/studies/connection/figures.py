"""The connection study's figures: distance box plots (Fig. 4.25, 4.26) and the searches' paths (Fig. 4.23)."""
from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from pbdpomdp.studies.common import figures
from pbdpomdp.studies.common.figures import canvas
from pbdpomdp.studies.connection.results import connected_distances
from pbdpomdp.studies.connection.settings import HUMAN, ConnectionSettings
from pbdpomdp.world import Box, World

log = logging.getLogger(__name__)


def _distance_groups(grouped: dict, by_group: bool) -> dict[str, dict[str, np.ndarray]]:
    out = {}
    for socket, by_policy in grouped.items():
        row = {}
        if HUMAN in by_policy:
            humans = by_policy[HUMAN]
            if by_group:
                for g in ("A", "B"):
                    row[f"Human group {g}"] = connected_distances([r for r in humans if r.get("group") == g])
            else:
                row[HUMAN] = connected_distances(humans)
        for policy, records in by_policy.items():
            if policy != HUMAN:
                row[policy] = connected_distances(records)
        out[f"socket {socket}"] = row
    return out


def socket_trajectories(paths: dict[str, list[np.ndarray]], world: World, path: Path, title: str,
                        prior: Box | None = None, window: float = 0.09) -> Path:
    """The true paths near the socket, seen from the front, one panel per policy (Fig. 4.23).

    Parameters
    ----------
    paths : mapping policy -> list of (T, 3) arrays
        True plug-centre positions, wall frame, m.
    world : World
        Its socket's boxes and holes are drawn.
    path : Path
        The PNG to write.
    title : str
    prior : Box, optional
        The prior's support (drawn dashed).
    window : float
        Half-width of the view around the socket centre, m.
    """
    from matplotlib.patches import Circle, Rectangle

    from pbdpomdp.world import HOLE_RADIUS

    names = [n for n in paths]
    figure = canvas.new_figure(None, (3.2 * max(len(names), 1) + 0.4, 3.6))
    axes = figure.subplots(1, max(len(names), 1), squeeze=False)[0]
    styles = figures.policy_styles(names)
    centre = world.socket_position
    for ax, name in zip(axes, names):
        for box in world.socket_boxes:
            ax.add_patch(Rectangle((box.lower[1], box.lower[2]), *(box.size[1:]), facecolor="0.85",
                                   edgecolor="0.4", lw=0.5, zorder=0))
        for hole in world.holes:
            ax.add_patch(Circle((hole[1], hole[2]), HOLE_RADIUS, color="black", zorder=1))
        if prior is not None:
            ax.add_patch(Rectangle((prior.lower[1], prior.lower[2]), *(prior.size[1:]), fill=False,
                                   edgecolor="tab:red", ls="--", lw=0.8, zorder=1))
        colour, _ = styles[name]
        for p in paths[name]:
            p = np.asarray(p, dtype=float).reshape(-1, 3)
            ax.plot(p[:, 1], p[:, 2], color=colour, lw=0.8, alpha=0.6, zorder=2)
            ax.plot(p[-1, 1], p[-1, 2], "o", color=colour, mec="black", mew=0.3, ms=2.5, zorder=3)
        ax.set_xlim(centre[1] + window, centre[1] - window)  # +y on the left, as the teacher sees it
        ax.set_ylim(centre[2] - window, centre[2] + window)
        ax.set_aspect("equal")
        ax.set_title(f"{name} ({len(paths[name])})", fontsize=9)
        ax.set_xlabel("y [m]")
    axes[0].set_ylabel("z [m]")
    figure.suptitle(title)
    return canvas.save_png(figure, canvas.png_path(path), canvas.DPI)


def figure_makers(grouped: dict, settings: ConnectionSettings) -> list:
    makers = []
    if not any(len(d) for row in _distance_groups(grouped, False).values() for d in row.values()):
        log.warning("connection: no run connected, no distance box plots")
    else:
        makers += [
        ("Distance from the socket's edge to connection, policies and simulated humans (Fig. 4.26)",
         "connection_distance.png",
         lambda p: figures.distance_boxplot(_distance_groups(grouped, False), p,
                                            "connection: distance from the socket's edge to connection",
                                            ylabel="distance [m]")),
        ("The same with the teachers by group (A started with socket A, B with socket B; Fig. 4.25)",
         "connection_distance_groups.png",
         lambda p: figures.distance_boxplot(_distance_groups(grouped, True), p,
                                            "connection: distance to connect, teachers by group",
                                            ylabel="distance [m]")),
        ]
    for socket in grouped:
        world = World.default(socket)
        paths = {p: [np.array(r["path"]) for r in records] for p, records in grouped[socket].items() if p != HUMAN}
        if socket == "A" or len(grouped) == 1:
            makers.append((f"Socket {socket}: the robot's searches (Fig. 4.23)", f"connection_paths_{socket}.png",
                           lambda p, paths=paths, world=world, s=socket: socket_trajectories(
                               paths, world, p, f"socket {s}: true paths of the searches",
                               prior=settings.prior(world))))
    return makers
