"""Box plots: distances travelled until the socket's edge, by condition and policy (Fig. 4.15,
4.16, 4.20, 4.22, 4.25, 4.26), and the teachers' times by group and socket (Fig. 4.6, bottom)."""
from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np
from matplotlib.patches import Patch

from pbdpomdp.studies.common.figures.canvas import DPI, new_figure, png_path, save_png
from pbdpomdp.studies.common.figures.checks import as_sample
from pbdpomdp.studies.common.figures.style import HATCHES, OTHER_COLOURS, policy_styles


def _boxes(ax, groups: Mapping[str, Mapping[str, np.ndarray]], where: str) -> None:
    """Grouped box plots: one cluster per condition, one box per policy (consistent styles)."""
    if not isinstance(groups, Mapping) or not groups:
        raise ValueError(f"{where} must be a non-empty mapping condition -> {{policy: values}}")
    checked: dict[str, dict[str, np.ndarray]] = {}
    for condition, by_policy in groups.items():
        if not isinstance(by_policy, Mapping):
            raise ValueError(f"{where}[{condition!r}] must be a mapping policy -> values")
        checked[str(condition)] = {str(p): as_sample(v, f"{where}[{condition!r}][{p!r}]") for p, v in by_policy.items()}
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
                box.set_hatch(HATCHES[variant % len(HATCHES)])
    ax.set_xticks(centres, list(checked))
    ax.set_xlim(-0.6, len(checked) - 0.4)
    handles = [Patch(facecolor=styles[p][0], edgecolor="0.15", hatch=HATCHES[styles[p][1] % len(HATCHES)],
                     label=p) for p in policies]
    ax.legend(handles=handles, loc="best", fontsize="small", framealpha=0.85)
    ax.grid(axis="y", alpha=0.3)


def distance_boxplot(groups: Mapping[str, Mapping[str, np.ndarray]], path: str | os.PathLike, title: str,
                     ylabel: str = "distance to the socket's edge [m]", *,
                     figsize: tuple[float, float] | None = None, dpi: int = DPI) -> Path:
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
    path = png_path(path)
    n_conditions = len(groups) if isinstance(groups, Mapping) else 1
    figure = new_figure(figsize, (1.6 + 1.9 * max(n_conditions, 1), 4.5))
    ax = figure.add_subplot()
    _boxes(ax, groups, "groups")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    return save_png(figure, path, dpi)


def teacher_times(table: Mapping[str, np.ndarray], path: str | os.PathLike, *,
                  title: str = "Time to connect once the socket is localised", ylabel: str = "time [s]",
                  figsize: tuple[float, float] | None = None, dpi: int = DPI) -> Path:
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
    path = png_path(path)
    if not isinstance(table, Mapping) or not table:
        raise ValueError("table must be a non-empty mapping label -> times")
    data = {str(k): as_sample(v, f"table[{k!r}]") for k, v in table.items()}
    if not any(len(v) for v in data.values()):
        raise ValueError("table holds no time at all")
    figure = new_figure(figsize, (1.5 + 1.2 * len(data), 4.2))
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
            colour = OTHER_COLOURS[n_other % len(OTHER_COLOURS)]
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
    return save_png(figure, path, dpi)
