"""Statistics of study results: per-group summaries, pairwise Mann-Whitney U tests with Holm's
correction, and findings of the thesis with their verdicts.

Distances travelled are compared with the two-sided Mann-Whitney U test (scipy.stats.mannwhitneyu);
within one condition the m pairwise p-values are adjusted by Holm's step-down method,
p_(i) ← max_{j ≤ i} min(1, (m − j + 1) p_(j)). A directional finding ("A travels less than B") is
reproduced when A's median is below B's and the one-sided test of that direction has p < α
(α = 0.05 by default).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
from itertools import combinations

import numpy as np
from scipy import stats

__all__ = ["summarise", "holm", "pairwise", "less_than", "Finding", "ALPHA"]

ALPHA = 0.05


def summarise(values: np.ndarray, success: np.ndarray | None = None) -> dict:
    """Median, quartiles, IQR, count and success rate of ``values`` (N,) (success (N,) bool)."""
    values = np.asarray(values, dtype=float)
    if values.ndim != 1 or len(values) == 0:
        raise ValueError("values must be a non-empty 1-D array")
    q1, median, q3 = np.percentile(values, [25, 50, 75])
    out = {"n": int(len(values)), "median": float(median), "q1": float(q1), "q3": float(q3),
           "iqr": float(q3 - q1), "mean": float(values.mean()), "sd": float(values.std(ddof=1)) if len(values) > 1 else 0.0}
    if success is not None:
        out["success_rate"] = float(np.mean(np.asarray(success, dtype=bool)))
    return out


def holm(pvalues: np.ndarray) -> np.ndarray:
    """Holm-adjusted p-values (same order as given)."""
    p = np.asarray(pvalues, dtype=float)
    order = np.argsort(p)
    m = len(p)
    adjusted = np.empty(m)
    running = 0.0
    for rank, index in enumerate(order):
        running = max(running, min(1.0, (m - rank) * p[index]))
        adjusted[index] = running
    return adjusted


def pairwise(groups: dict[str, np.ndarray]) -> list[dict]:
    """Two-sided Mann-Whitney U between every pair of groups, Holm-adjusted within the set."""
    names = list(groups)
    rows = []
    for a, b in combinations(names, 2):
        u, p = stats.mannwhitneyu(groups[a], groups[b], alternative="two-sided")
        rows.append({"a": a, "b": b, "U": float(u), "p": float(p),
                     "median_a": float(np.median(groups[a])), "median_b": float(np.median(groups[b]))})
    if rows:
        for row, adjusted in zip(rows, holm([r["p"] for r in rows])):
            row["p_holm"] = float(adjusted)
    return rows


def less_than(a: np.ndarray, b: np.ndarray) -> float:
    """One-sided Mann-Whitney p-value of "a tends to be smaller than b"."""
    return float(stats.mannwhitneyu(a, b, alternative="less").pvalue)


@dataclass(frozen=True)
class Finding:
    """A finding of the thesis and what our run says of it."""

    study: str
    claim: str
    source: str  # where in the chapter
    verdict: str  # "reproduced" | "not reproduced" | "partly" | "not tested"
    p_value: float | None
    detail: str

    def __post_init__(self) -> None:
        if self.verdict not in ("reproduced", "not reproduced", "partly", "not tested"):
            raise ValueError(f"unknown verdict {self.verdict!r}")

    def to_json(self) -> dict:
        return asdict(self)


def directional_finding(study: str, claim: str, source: str, smaller: np.ndarray, larger: np.ndarray,
                        names: tuple[str, str], alpha: float = ALPHA,
                        success: tuple[np.ndarray, np.ndarray] | None = None) -> Finding:
    """Finding "``names[0]`` travels less than ``names[1]``" tested on the two samples.

    With ``success`` (the runs that reached the goal, per sample), a significant difference where
    either side reached the goal in fewer than half of its runs is only "partly" reproduced: those
    distances are mostly the budget's, censored, and say little about the searches.
    """
    p = less_than(smaller, larger)
    m_small, m_large = float(np.median(smaller)), float(np.median(larger))
    if m_small < m_large and p < alpha:
        verdict = "reproduced"
    elif m_small < m_large:
        verdict = "partly"  # right direction, not significant
    else:
        verdict = "not reproduced"
    detail = f"median {names[0]} {m_small:.3f} m vs {names[1]} {m_large:.3f} m (one-sided MWU p = {p:.3g})"
    if success is not None:
        rates = [float(np.mean(np.asarray(s, dtype=bool))) for s in success]
        detail += f"; reached the goal: {names[0]} {rates[0]:.0%}, {names[1]} {rates[1]:.0%}"
        if min(rates) < 0.5 and verdict == "reproduced":
            verdict = "partly"
            detail += " (mostly censored at the budget)"
    return Finding(study, claim, source, verdict, p, detail)
