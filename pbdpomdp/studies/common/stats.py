"""Statistics of study results: per-group summaries, pairwise Mann-Whitney U tests with Holm's
correction, and findings of the thesis with their verdicts.

Distances travelled are compared with the two-sided Mann-Whitney U test (scipy.stats.mannwhitneyu);
within one condition the m pairwise p-values are adjusted by Holm's step-down method,
p_(i) ← max_{j ≤ i} min(1, (m − j + 1) p_(j)). A directional finding ("A travels less than B") is
reproduced when A's median is below B's and the one-sided test of that direction has p < α
(α = 0.05 by default).

A search that used up its step budget has a right-censored distance: it would have travelled at
least that far. When the runs' successes are given, a finding is tested with Gehan's generalised
Wilcoxon test (Gehan 1965, with Mantel's permutation variance), the Mann-Whitney test for censored
samples: a pair of searches counts only where its order is certain (a success shorter than the other
search's distance, successful or not); two failures, or a success longer than a failure's distance,
are undetermined. With no censoring it is the Mann-Whitney test (normal approximation).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
from itertools import combinations

import numpy as np
from scipy import stats

__all__ = ["summarise", "holm", "pairwise", "less_than", "gehan_less_than", "Finding", "ALPHA", "VERDICTS"]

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


def gehan_less_than(a: np.ndarray, a_observed: np.ndarray, b: np.ndarray, b_observed: np.ndarray) -> float:
    """One-sided p-value of "a tends to be smaller than b" for right-censored samples (Gehan's test).

    Parameters
    ----------
    a, b : (n,), (m,) arrays
        Distances (m): observed where ``*_observed`` is True, else lower bounds (censored).
    a_observed, b_observed : (n,), (m,) bool arrays

    Returns
    -------
    float
        ``1 - Phi(W / sqrt(Var W))`` with W = sum over a of the Gehan scores (the number of pooled
        samples certainly larger minus those certainly smaller); 0.5 when no pair is determined.
    """
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    a_observed, b_observed = np.asarray(a_observed, dtype=bool), np.asarray(b_observed, dtype=bool)
    if a.shape != a_observed.shape or b.shape != b_observed.shape or a.ndim != 1 or b.ndim != 1:
        raise ValueError("each sample needs one observed flag per distance (1-D arrays)")
    if a.size == 0 or b.size == 0 or not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        raise ValueError("the samples must be non-empty and finite")
    t = np.concatenate([a, b])
    observed = np.concatenate([a_observed, b_observed])
    # certainly[k, l]: sample k is certainly smaller than sample l (k observed and below l's value).
    certainly = observed[:, None] & (t[:, None] < t[None, :])
    scores = certainly.sum(axis=1) - certainly.sum(axis=0)
    n, m = a.size, b.size
    total = n + m
    variance = n * m / (total * (total - 1.0)) * float(np.sum(scores.astype(float) ** 2))
    if variance <= 0.0:
        return 0.5
    w = float(scores[:n].sum())
    return float(stats.norm.sf(w / np.sqrt(variance)))


VERDICTS = ("reproduced", "not reproduced", "partly", "not tested")


@dataclass(frozen=True)
class Finding:
    """A finding of the thesis and what our run says of it.

    ``one_sided``: ``p_value`` is a one-sided p of the claim's direction (what replicates can be
    combined on, :mod:`.replicates`); ``effect``: the claim's effect where it has one, for "A travels
    less than B" median(A) − median(B) in m (negative: the claimed direction)."""

    study: str
    claim: str
    source: str  # where in the chapter
    verdict: str  # one of VERDICTS
    p_value: float | None
    detail: str
    one_sided: bool = False
    effect: float | None = None

    def __post_init__(self) -> None:
        if self.verdict not in VERDICTS:
            raise ValueError(f"unknown verdict {self.verdict!r}")

    def to_json(self) -> dict:
        return asdict(self)

    @classmethod
    def from_json(cls, data: dict) -> "Finding":
        """Inverse of :meth:`to_json` (a results.json written before ``one_sided`` and ``effect``
        existed reads back without them)."""
        names = ("study", "claim", "source", "verdict", "p_value", "detail", "one_sided", "effect")
        if not isinstance(data, dict) or not {"study", "claim", "verdict"} <= set(data):
            raise ValueError(f"not a finding record: {data!r:.80}")
        return cls(**{"source": "", "p_value": None, "detail": "",
                      **{k: v for k, v in data.items() if k in names}})


def directional_finding(study: str, claim: str, source: str, smaller: np.ndarray, larger: np.ndarray,
                        names: tuple[str, str], alpha: float = ALPHA,
                        success: tuple[np.ndarray, np.ndarray] | None = None) -> Finding:
    """Finding "``names[0]`` travels less than ``names[1]``" tested on the two samples.

    Without ``success``: the one-sided Mann-Whitney test, and the direction of the medians. With
    ``success`` (the runs that reached the goal, per sample; the others' distances are censored at
    the budget): Gehan's test (:func:`gehan_less_than`), and the direction of its statistic — the
    medians of censored samples are lower bounds and can point the wrong way (a policy that fails
    early, slowly, "travels less"). Reproduced when the direction holds and p < ``alpha``; "partly"
    when only the direction holds; else not reproduced.
    """
    m_small, m_large = float(np.median(smaller)), float(np.median(larger))
    if success is None:
        p = less_than(smaller, larger)
        right_way = m_small < m_large
        test = "one-sided MWU"
    else:
        ok = [np.asarray(s, dtype=bool) for s in success]
        p = gehan_less_than(smaller, ok[0], larger, ok[1])
        right_way = p < 0.5
        test = "one-sided Gehan test, failures censored at their distance"
    if right_way and p < alpha:
        verdict = "reproduced"
    elif right_way:
        verdict = "partly"  # right direction, not significant
    else:
        verdict = "not reproduced"
    detail = f"median {names[0]} {m_small:.3f} m vs {names[1]} {m_large:.3f} m ({test}: p = {p:.3g})"
    if success is not None:
        rates = [float(np.mean(s)) for s in ok]
        detail += f"; reached the goal: {names[0]} {rates[0]:.0%}, {names[1]} {rates[1]:.0%}"
    return Finding(study, claim, source, verdict, p, detail, one_sided=True, effect=m_small - m_large)
