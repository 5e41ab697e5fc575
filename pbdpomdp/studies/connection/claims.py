r"""The claims of §4.6.5 tested on the connection study's runs (:func:`findings`).

Findings of §4.6.5 tested (one-sided Gehan test on the censored distances,
:func:`~pbdpomdp.studies.common.stats.directional_finding`, Holm-corrected over the pairs of a claim; variance
by the Brown-Forsythe / Levene test on the connected runs): socket A — Greedy and Q-EM travel less than GMM,
Q-EM's distances vary less than Greedy's; socket B — Greedy travels the least; socket C — GMM and
Q-EM travel less than Greedy; every policy travels less than the (simulated) humans.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats

from pbdpomdp.studies.connection.settings import HUMAN, POLICIES, STUDY
from pbdpomdp.studies.common.stats import ALPHA, Finding, directional_finding, gehan_less_than, holm


# The distance to connect of a run that did not connect is right-censored: it would need more than it
# travelled (from its first socket contact; 0 without one, which says nothing). The comparisons use
# every run with Gehan's test (as the search studies do for searches that never reached the socket),
# so a policy that rarely connects cannot "travel less" on its few lucky runs, and one that never
# connects is tested, not skipped; the variance finding uses the connected runs only.
@dataclass(frozen=True)
class _Censored:
    """Distances (N,) m of a group's runs and whether each connected (N,) bool."""

    distance: np.ndarray
    connected: np.ndarray

    @classmethod
    def of(cls, records: list[dict]) -> "_Censored":
        distance = np.array([r["distance"] if r["distance"] is not None else 0.0 for r in records], dtype=float)
        return cls(distance, np.array([bool(r["connected"]) for r in records], dtype=bool))

    @property
    def observed(self) -> np.ndarray:
        """The connected runs' distances."""
        return self.distance[self.connected]


def _too_few(claim: str, source: str, d: dict, names: tuple[str, ...], connected_each: int = 0) -> Finding | None:
    """"not tested" unless every group has 2 runs, ``connected_each`` connected ones, and the groups
    together 2 connected runs (else the censored comparison says nothing)."""
    groups = [d.get(n) for n in names]
    enough = (all(g is not None and len(g.distance) >= 2 and int(g.connected.sum()) >= connected_each for g in groups)
              and sum(int(g.connected.sum()) for g in groups) >= 2)
    if enough:
        return None
    counts = ", ".join(f"{n} {0 if d.get(n) is None else int(d[n].connected.sum())}" for n in names)
    return Finding(STUDY, claim, source, "not tested", None, f"too few connected runs ({counts})")


def _less(claim: str, source: str, d: dict, a: str, b: str) -> Finding:
    return _too_few(claim, source, d, (a, b)) or directional_finding(
        STUDY, claim, source, d[a].distance, d[b].distance, (a, b), success=(d[a].connected, d[b].connected))


def _all_less(claim: str, source: str, d: dict, pairs: list[tuple[str, str]]) -> Finding:
    """Every (a, b) in ``pairs``: a travels less than b (one-sided Gehan test each, Holm-corrected)."""
    names = tuple(dict.fromkeys(n for pair in pairs for n in pair))
    missing = _too_few(claim, source, d, names)
    if missing or not pairs:
        return missing or Finding(STUDY, claim, source, "not tested", None, "nothing to compare with")
    raw = np.array([gehan_less_than(d[a].distance, d[a].connected, d[b].distance, d[b].connected) for a, b in pairs])
    p = holm(raw)
    right = bool(np.all(raw < 0.5))  # the direction of each test's statistic (medians of censored data mislead)
    verdict = "reproduced" if right and np.all(p < ALPHA) else ("partly" if right else "not reproduced")
    rates = ", ".join(f"{n} {int(d[n].connected.sum())}/{len(d[n].connected)}" for n in names)
    medians = ", ".join(f"{n} {np.median(d[n].observed):.3f} m" for n in names if d[n].connected.any())
    tests = ", ".join(f"{a} < {b}: p = {q:.3g}" for (a, b), q in zip(pairs, p))
    # The largest Holm-adjusted p is a one-sided p of "every pair in the claimed direction".
    return Finding(STUDY, claim, source, verdict, float(np.max(p)),
                   f"connected {rates}; medians of the connected {medians}; {tests} "
                   "(one-sided Gehan test, failures censored at their distance, Holm)", one_sided=True)


def _less_variable(claim: str, source: str, d: dict, a: str, b: str) -> Finding:
    missing = _too_few(claim, source, d, (a, b), connected_each=2)
    if missing:
        return missing
    x, y = d[a].observed, d[b].observed
    p = float(stats.levene(x, y).pvalue)
    sd_a, sd_b = float(np.std(x, ddof=1)), float(np.std(y, ddof=1))
    verdict = "reproduced" if sd_a < sd_b and p < ALPHA else ("partly" if sd_a < sd_b else "not reproduced")
    return Finding(STUDY, claim, source, verdict, p,
                   f"sd of the connected runs {a} {sd_a:.3f} m vs {b} {sd_b:.3f} m (Brown-Forsythe/Levene p = {p:.3g})")


def findings(grouped: dict[str, dict[str, list[dict]]]) -> list[Finding]:
    """The findings of §4.6.5 (Fig. 4.25, 4.26) tested on every run of ``grouped``, the distances of the
    runs that did not connect censored at what they travelled."""
    out = []
    d = {s: {p: _Censored.of(r) for p, r in by_policy.items()} for s, by_policy in grouped.items()}
    source = "§4.6.5, Fig. 4.25c"
    if "A" in d:
        for p in ("Greedy", "Q-EM"):
            if {p, "GMM"} <= set(d["A"]):
                out.append(_less(f"Socket A: {p} travels less than GMM", source, d["A"], p, "GMM"))
        if {"Q-EM", "Greedy"} <= set(d["A"]):
            out.append(_less_variable("Socket A: Q-EM's distances vary less than Greedy's", source, d["A"],
                                      "Q-EM", "Greedy"))
    if "B" in d and "Greedy" in d["B"]:
        others = [p for p in POLICIES if p != "Greedy" and p in d["B"]]
        if others:
            out.append(_all_less("Socket B: Greedy travels the least", source, d["B"],
                                 [("Greedy", o) for o in others]))
    if "C" in d:
        for p in ("GMM", "Q-EM"):
            if {p, "Greedy"} <= set(d["C"]):
                out.append(_less(f"Socket C: {p} travels less than Greedy", source, d["C"], p, "Greedy"))
    for socket, by_policy in d.items():
        if HUMAN not in by_policy:
            continue
        policies = [p for p in POLICIES if p in by_policy]
        if not policies:
            continue
        claim = f"Socket {socket}: every policy travels less than the (simulated) humans"
        out.append(_all_less(claim, "§4.6.5, Fig. 4.25", by_policy, [(p, HUMAN) for p in policies]))
    return out
