"""Experiment 2 (§4.6.1-§4.6.2, Fig. 4.13 middle, Fig. 4.15b): believed and true starts far apart.

"Both the true position and most likely state are fixed" (Fig. 4.15b): the prior stays uniform over
the start region (the red cube of Fig. 4.13), with its most likely state placed at the believed start
(:func:`~pbdpomdp.estimation.priors.uniform_with_mode`). Case 1: believed facing the wall's left edge
(y = +0.35), the true plug facing the socket (y = 0). Case 2: believed facing the right edge
(y = −0.35), the true plug facing the left edge (y = +0.35). Both at the start region's centre depth
and height; 25 searches per policy and case.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from pbdpomdp.studies import exp1
from pbdpomdp.studies.common.results import SearchResults, SearchStudyConfig
from pbdpomdp.studies.common.runner import Runner
from pbdpomdp.studies.common.search import successes, Condition, distances, run_conditions, start
from pbdpomdp.studies.common.stats import Finding, directional_finding
from pbdpomdp.world import World

__all__ = ["Config", "run", "conditions", "findings"]

STUDY = "exp2"
TITLE = "Experiment 2: belief and truth apart"


@dataclass(frozen=True)
class Config(SearchStudyConfig):
    """Experiment 2: 25 searches per policy and case."""


def conditions() -> list[Condition]:
    return [
        Condition("Case 1", start(0.0), believed=start(0.35)),
        Condition("Case 2", start(0.35), believed=start(-0.35)),
    ]


def findings(grouped: dict) -> list[Finding]:
    out = []
    for case, by_policy in grouped.items():
        d = {p: distances(r) for p, r in by_policy.items()}
        s = {p: successes(r) for p, r in by_policy.items()}
        if {"GMM", "Q-EM"} <= set(d):
            out.append(directional_finding(STUDY, f"{case}: Q-EM travels less than GMM", "§4.6.2, Fig. 4.15b",
                                           d["Q-EM"], d["GMM"], ("Q-EM", "GMM"), success=(s["Q-EM"], s["GMM"])))
    if {"Case 1", "Case 2"} <= set(grouped) and "Q-EM" in grouped["Case 1"] and "Q-EM" in grouped["Case 2"]:
        out.append(directional_finding(STUDY, "Q-EM travels less in Case 2 (true start at an edge) than in Case 1",
                                       "§4.6.2", distances(grouped["Case 2"]["Q-EM"]),
                                       distances(grouped["Case 1"]["Q-EM"]), ("Case 2", "Case 1"),
                                       success=(successes(grouped["Case 2"]["Q-EM"]),
                                                successes(grouped["Case 1"]["Q-EM"]))))
    return out


def run(config: Config, runner: Runner | None = None, learned: dict[str, Any] | None = None) -> SearchResults:
    grouped = run_conditions(STUDY, conditions(), exp1.policies_for(config, learned, runner), config.runs, config.settings,
                             config.seed, runner, config.to_json())
    world = World(socket=config.settings.socket)
    makers = exp1.figure_makers(grouped, world, prefix=STUDY)
    return SearchResults(STUDY, TITLE, config, grouped, findings(grouped),
                         figure_makers=[m for m in makers if "contacts" not in m[1]])
