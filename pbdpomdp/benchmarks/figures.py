"""Plots of ``pbdpomdp bench filters`` (:mod:`pbdpomdp.benchmarks.filters`), drawn with matplotlib as PNG.

Cost against size (log-log, slopes in the legend) and accuracy against time per step, for every
filter of the benchmark.
"""
from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from pbdpomdp._atomic import make_dirs, write_bytes
from pbdpomdp.benchmarks.filters import log_log_slope

__all__ = ["save_plots", "PLOT_NAMES"]

#: The files :func:`save_plots` writes into its folder (the CLI checks them before the benchmark runs).
PLOT_NAMES = ("filters_scaling.png", "filters_accuracy.png")


def _save(fig, path: Path) -> None:
    """``fig`` as a 120-dpi PNG at ``path``, written atomically (a symlinked target is refused)."""
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=120)
    write_bytes(path, buffer.getvalue())


def save_plots(figures: dict, out_dir: Path) -> list[Path]:
    """Time per step against size (log-log, slopes in the legend) and accuracy against time, as PNG."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    make_dirs(out_dir)
    results, costs = figures["results"], figures["operation_costs"]
    fig = Figure(figsize=(11, 4.5))
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 2)
    for ax, unit in zip(axes, ("cells", "particles")):
        for name, marker in (("pmf", "o"), ("pmf-active", "s"), ("particle", "^")):
            rows = [c for c in costs if c["filter"] == name and c["unit"] == unit]
            steps = [r for r in results if r["filter"] == name and r["unit"] == unit]
            if not rows:
                continue
            sizes = [r["size"] for r in rows]
            full = [r["predict_ms"] + r["update_ms"] for r in rows]
            ax.loglog(sizes, full, marker + "-", label=f"{name}: full predict + update (slope {log_log_slope(sizes, full):.2f})")
            ax.loglog([r["size"] for r in steps], [r["time_mean_ms"] for r in steps], marker + "--",
                      label=f"{name}: mean step as used (slope {log_log_slope([r['size'] for r in steps], [r['time_mean_ms'] for r in steps]):.2f})")
        ax.set_xlabel(unit)
        ax.set_ylabel("time (ms)")
        ax.legend(fontsize=7)
        ax.grid(True, which="both", alpha=0.3)
    fig.suptitle("Cost against size (log-log)")
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    scaling = out_dir / PLOT_NAMES[0]
    _save(fig, scaling)

    fig = Figure(figsize=(15, 4.5))
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 3)
    for ax, key, ylabel in ((axes[0], "map_error_median_m", "median MAP error (m)"),
                            (axes[1], "map_error_after_edge_median_m", "median MAP error after the first edge (m)"),
                            (axes[2], "nll_median", "median NLL of the truth (nats)")):
        for name, marker in (("pmf", "o"), ("pmf-active", "s"), ("particle", "^")):
            rows = [r for r in results if r["filter"] == name and r[key] is not None and np.isfinite(r[key])]
            ax.semilogx([r["time_mean_ms"] for r in rows], [r[key] for r in rows], marker + "-", label=name)
            for r in rows:
                ax.annotate(r["label"].split(" ", 1)[1], (r["time_mean_ms"], r[key]), fontsize=7)
        ax.set_xlabel("mean time per step (ms)")
        ax.set_ylabel(ylabel)
        ax.legend(fontsize=8)
        ax.grid(True, which="both", alpha=0.3)
    fig.suptitle("Accuracy against time per step")
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    accuracy = out_dir / PLOT_NAMES[1]
    _save(fig, accuracy)
    return [scaling, accuracy]
