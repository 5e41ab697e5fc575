"""Fig. 4.6 (bottom) of the teachers' statistics (:mod:`pbdpomdp.studies.teachers`), as one PNG.

Box plots of the time to connect once the socket's edge is found and of the time to find it, by
group and socket, and the median distance to the edge per teacher.
"""
from __future__ import annotations

from pathlib import Path

from pbdpomdp._atomic import write_bytes
from pbdpomdp.studies.teachers import Results, known_values

__all__ = ["save_figure"]


def save_figure(results: Results, path: str | Path) -> Path:
    """Box plots like Fig. 4.6 (bottom) and per-teacher distances to the edge, written atomically as PNG."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    trials = results.trials
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.2))
    labels = ["A", "B*", "A*", "B"]
    colours = {"A": "tab:red", "A*": "tab:red", "B": "tab:blue", "B*": "tab:blue"}
    for ax, key, title in ((axes[0], "time_to_connect", "time to connect after the edge [s]"),
                           (axes[1], "time_to_edge", "time to find the socket's edge [s]")):
        data = [known_values([r for r in trials if r["label"] == label], key) for label in labels]
        shown = [(label, d) for label, d in zip(labels, data) if len(d)]
        if shown:
            box = ax.boxplot([d for _, d in shown], patch_artist=True)
            ax.set_xticks(range(1, len(shown) + 1), [f"Group {label}\n(socket {'A' if label in ('A', 'B*') else 'B'})"
                                                    for label, _ in shown])
            for patch, (label, _) in zip(box["boxes"], shown):
                patch.set_facecolor(colours[label])
                patch.set_alpha(0.5)
        ax.set_title(title)
    rows = results.teachers
    axes[2].bar([str(r["teacher"]) for r in rows], [r["distance_median"] or 0 for r in rows],
                color=["tab:red" if r["group"] == "A" else "tab:blue" for r in rows])
    axes[2].set_xlabel("teacher")
    axes[2].set_title("median distance to the socket's edge [m]")
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110)
    plt.close(fig)
    path = Path(path)
    return write_bytes(path, buffer.getvalue())
