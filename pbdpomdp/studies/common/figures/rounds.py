"""Figures of the improvement rounds (:mod:`pbdpomdp.studies.rounds`): the searches' distance and
success against the round, and how the critic's value estimates and TD errors drift."""
from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from scipy import stats

from pbdpomdp.studies.common.figures.canvas import DPI, new_figure, png_path, save_png

__all__ = ["median_interval", "wilson_interval", "round_progress", "critic_drift"]

_CONDITION_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown")


def median_interval(values: np.ndarray, level: float = 0.95) -> tuple[float, float]:
    """Distribution-free interval of the median (order statistics, binomial): (low, high), m."""
    x = np.sort(np.asarray(values, dtype=float))
    n = x.size
    if n == 0:
        raise ValueError("values must not be empty")
    # Ranks l and n + 1 - l (1-based), l the smallest with P(B <= l) >= (1 - level) / 2, B ~ Bin(n, 1/2):
    # the number of samples below the median is then in [l, n - l] with probability >= level.
    rank = int(stats.binom.ppf((1 - level) / 2, n, 0.5))
    return float(x[max(rank - 1, 0)]), float(x[min(n - rank, n - 1)])


def wilson_interval(successes: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a success rate (low, high)."""
    if n <= 0:
        raise ValueError("n must be positive")
    z = float(stats.norm.ppf(0.5 + level / 2))
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return float(max(0.0, centre - half)), float(min(1.0, centre + half))


def _columns(path, by_chain: Mapping, rows: int, height: float):
    """The PNG path, the chains, and a figure of ``rows`` x one column per chain (shared x per column)."""
    out = png_path(path)
    chains = list(by_chain)
    if not chains:
        raise ValueError("there must be at least one chain to draw")
    figure = new_figure(None, (5.0 * len(chains), height))
    return out, chains, figure, figure.subplots(rows, len(chains), squeeze=False, sharex="col")


def round_progress(table: Mapping[str, Mapping[str, Sequence[tuple[np.ndarray, np.ndarray]]]],
                   path: str | os.PathLike, title: str, *, dpi: int = DPI) -> Path:
    """Median distance (95 % order-statistic interval) and success rate (95 % Wilson interval) against
    the round, one column per chain, one line per condition.

    ``table[chain][condition]`` is the list, by round, of (distances (n,) m, successes (n,) bool)."""
    out, chains, figure, axes = _columns(path, table, 2, 6.5)
    for column, chain in enumerate(chains):
        top, bottom = axes[0, column], axes[1, column]
        conditions = list(table[chain])
        for j, condition in enumerate(conditions):
            rounds = table[chain][condition]
            x = np.arange(len(rounds)) + (j - (len(conditions) - 1) / 2) * 0.06
            colour = _CONDITION_COLOURS[j % len(_CONDITION_COLOURS)]
            med = np.array([np.median(d) for d, _ in rounds])
            ci = np.array([median_interval(d) for d, _ in rounds]).reshape(-1, 2)
            top.errorbar(x, med, yerr=np.abs(ci.T - med), marker="o", capsize=3, color=colour, label=condition)
            rate = np.array([np.mean(s) for _, s in rounds])
            wi = np.array([wilson_interval(int(np.sum(s)), len(s)) for _, s in rounds]).reshape(-1, 2)
            bottom.errorbar(x, rate, yerr=np.abs(wi.T - rate), marker="s", capsize=3, color=colour, label=condition)
        top.set_title(f"{chain}")
        top.set_ylabel("median distance [m] (failures: their distance)")
        bottom.set_ylabel("reached the socket's edge")
        bottom.set_ylim(-0.03, 1.03)
        bottom.set_xlabel("round")
        n_rounds = max(len(v) for v in table[chain].values())
        bottom.set_xticks(range(n_rounds))
        for ax in (top, bottom):
            ax.grid(alpha=0.3)
        top.legend(fontsize="small", loc="best")
    figure.suptitle(title)
    return save_png(figure, out, dpi)


def critic_drift(summaries: Mapping[str, Sequence[Mapping]], path: str | os.PathLike, *, dpi: int = DPI) -> Path:
    """Per chain (columns): the critic's V(b_t) and TD errors over the round's data (median, 25-75 % and
    5-95 % bands) and the mean Q-EM weight of each data source, against the round.

    ``summaries[chain]`` is the list of :meth:`pbdpomdp.studies.improve.Round.summary` by round."""
    out, chains, figure, axes = _columns(path, summaries, 3, 8.5)
    for column, chain in enumerate(chains):
        rows = [s for s in summaries[chain] if "value" in s]
        x = np.array([s["round"] for s in rows])
        for ax, key, label in ((axes[0, column], "value", "value V(b_t)"), (axes[1, column], "td", "TD error δ_t")):
            q = {k: np.array([s[key][k] for s in rows]) for k in ("q5", "q25", "q50", "q75", "q95")}
            ax.fill_between(x, q["q5"], q["q95"], color="tab:blue", alpha=0.15, label="5-95 %")
            ax.fill_between(x, q["q25"], q["q75"], color="tab:blue", alpha=0.35, label="25-75 %")
            ax.plot(x, q["q50"], "o-", color="tab:blue", label="median")
            ax.plot(x, [s[key]["mean"] for s in rows], "x--", color="black", label="mean")
            ax.set_ylabel(label)
            ax.grid(alpha=0.3)
        axes[0, column].set_title(chain)
        axes[0, column].legend(fontsize="small", loc="best")
        weights = axes[2, column]
        sources = list(dict.fromkeys(name for s in rows for name in s["weights"]))
        for j, source in enumerate(sources):
            points = [(s["round"], s["weights"][source]["mean"]) for s in rows if source in s["weights"]]
            px, py = zip(*points)
            weights.plot(px, py, "o-", color=_CONDITION_COLOURS[j % len(_CONDITION_COLOURS)], label=source)
        weights.axhline(0.5, color="0.5", lw=0.8, ls=":")
        weights.set_ylabel("mean Q-EM weight of the samples")
        weights.set_xlabel("round")
        weights.set_xticks(x)
        weights.grid(alpha=0.3)
        weights.legend(fontsize="x-small", loc="best", ncol=2)
    figure.suptitle("The critic across rounds: value estimates, TD errors and Q-EM weights by data source")
    return save_png(figure, out, dpi)
