"""The demonstrations that gain the most and the least value, drawn in front and top views (Fig. 4.9)."""
from __future__ import annotations

import logging
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.lines import Line2D

from pbdpomdp.envs.search import START_REGION
from pbdpomdp.studies.common.figures.canvas import DPI, new_figure, png_path, save_png
from pbdpomdp.studies.common.figures.checks import as_points, as_region, as_sample, as_world
from pbdpomdp.studies.common.figures.views import front_axes, top_axes
from pbdpomdp.world import Box, World

logger = logging.getLogger(__name__)
_BEST, _WORST = "tab:red", "tab:blue"


def best_and_worst(scores: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Indices of the ``k`` highest and the ``k`` lowest ``scores`` (N,), best first and worst first.

    Ties keep the given order (stable sort). When ``2 k > N`` the count is lowered to ``N // 2`` (logged),
    so that no index is in both; N must be at least 2.
    """
    scores = as_sample(scores, "scores", allow_empty=False)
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
                              figsize: tuple[float, float] | None = None, dpi: int = DPI) -> Path:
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
    out = png_path(path)
    world = as_world(world)
    if isinstance(demos, np.ndarray) and demos.ndim != 1:
        raise ValueError("demos must be a sequence of (T, 3) arrays, not one array")
    trajectories_ = [as_points(d, f"demos[{i}]", 3) for i, d in enumerate(demos)]
    scores = as_sample(scores, "scores", allow_empty=False)
    if len(scores) != len(trajectories_):
        raise ValueError(f"scores has {len(scores)} entries but there are {len(trajectories_)} demos")
    best, worst = best_and_worst(scores, k)
    k = len(best)
    region = as_region(start_region)
    chosen = np.concatenate([trajectories_[i] for i in np.concatenate([best, worst])])
    figure = new_figure(figsize, (12.0, 4.6))
    front, top = figure.subplots(1, 2)
    front_axes(front, world, region, chosen[:, [1, 2]])
    top_axes(top, world, region, chosen[:, [1, 0]])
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
    return save_png(figure, out, dpi)
