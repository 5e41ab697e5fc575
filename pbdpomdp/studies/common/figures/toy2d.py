"""Fig. 4.7 of the 2-D example (:mod:`pbdpomdp.studies.toy2d`), drawn with matplotlib into one image.

The scene (obstacles, start, goal, the straight segment between them), the demonstrations, the
critic's value, each mixture's position marginal with its GMR rollouts, and box plots of the
rollouts' path lengths and deviations from the straight path.
"""
from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from pbdpomdp._atomic import write_bytes
from pbdpomdp.policy.gmm import GaussianMixture
from pbdpomdp.studies.toy2d import GOAL, OBSTACLES, POSITION, START, Toy2DResults

__all__ = ["save_figure"]


def _draw_scene(ax) -> None:
    from matplotlib.patches import Circle

    for cx, cy, r in OBSTACLES:
        ax.add_patch(Circle((cx, cy), r, facecolor="0.6", edgecolor="0.3", zorder=3))
    ax.plot(*zip(START, GOAL), color="0.4", lw=0.8, ls=":", zorder=2)
    ax.plot(*START, "o", mfc="white", mec="black", ms=9, zorder=5)
    ax.plot(*GOAL, "*", color="orange", mec="black", ms=14, zorder=5)
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])


def _marginal_density(model: GaussianMixture, grid: np.ndarray) -> np.ndarray:
    return np.exp(model.marginal(POSITION).score_samples(grid))


def save_figure(results: Toy2DResults, path: str | Path) -> Path:
    """Draw Fig. 4.7's four panels plus the rollouts' path lengths and deviations; writes ``path``.

    Returns the path written (PNG, or any format matplotlib infers from the suffix).
    """
    from matplotlib.figure import Figure

    path = Path(path)
    figure = Figure(figsize=(13, 8.5), layout="constrained")
    axes = figure.subplots(2, 3)
    u = np.linspace(0, 1, 161)
    gx, gy = np.meshgrid(u, u)
    grid = np.column_stack([gx.ravel(), gy.ravel()])

    ax = axes[0, 0]
    _draw_scene(ax)
    colours = {1: "tab:blue", 2: "tab:red"}
    for demo, teacher in zip(results.demos, results.teachers):
        ax.plot(demo[:, 0], demo[:, 1], color=colours[teacher], lw=1.2, zorder=4)
    ax.set_title("Demonstrations (teacher 1 blue, teacher 2 red)")

    ax = axes[0, 1]
    value = results.critic.predict(grid).reshape(gx.shape)
    image = ax.contourf(gx, gy, value, levels=20, cmap="viridis", zorder=1)
    figure.colorbar(image, ax=ax, shrink=0.8, label="V(x)")
    _draw_scene(ax)
    ax.set_title(f"Policy evaluation: LWR value, gamma={results.config.gamma}")

    for ax, name, title in ((axes[1, 0], "gmm", "GMM (EM) + GMR rollouts"), (axes[1, 1], "qem", "Q-EM + GMR rollouts")):
        model = results.gmm if name == "gmm" else results.qem
        density = _marginal_density(model, grid).reshape(gx.shape)
        ax.contour(gx, gy, density, levels=8, colors="tab:blue", linewidths=0.7, zorder=1)
        _draw_scene(ax)
        for rollout_path in results.paths[name]:
            ax.plot(rollout_path[:, 0], rollout_path[:, 1], color="tab:orange", lw=0.9, alpha=0.8, zorder=4)
        ax.set_title(f"{title}: median length {results.median_length[name]:.2f}")

    ax = axes[0, 2]
    ax.boxplot([results.lengths["gmm"], results.lengths["qem"]], tick_labels=["GMM", "Q-EM"])
    ax.axhline(results.straight_length, color="0.4", ls=":", label="straight path")
    ax.set_ylabel("path length")
    ax.set_title(f"Rollout path lengths (Mann-Whitney p = {results.p_value:.2g})", fontsize="medium")
    ax.legend(loc="upper right")

    ax = axes[1, 2]
    ax.boxplot([results.deviations["gmm"], results.deviations["qem"]], tick_labels=["GMM", "Q-EM"])
    ax.set_ylabel("mean distance from the straight path")
    ax.set_title("Deviation from the optimal path")
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=110)
    return write_bytes(path, buffer.getvalue())  # atomic; a symlinked target is refused
