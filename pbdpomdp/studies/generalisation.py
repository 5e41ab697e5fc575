"""Generalisation to a new socket location (§4.6.4, Fig. 4.21-4.22).

The socket is moved to the wall's upper-right corner (as seen by the teacher: −y, +z; its centre at
y = −0.30, z = +0.13, so its face stays on the wall); the GMM and Q-EM policies, learned in the socket
frame on the centred socket, are translated with it. Experiment 1's conditions are run, plus Fixed:
the belief's most likely state is fixed at the start region's centre, its extent uniform over the
start region (Fig. 4.21), while the true plug starts to the right (y = −0.30).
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

__all__ = ["Config", "run", "SOCKET_POSITION", "conditions"]

STUDY = "generalisation"
TITLE = "Generalisation: the socket in the upper-right corner"
SOCKET_POSITION = (-0.30, 0.13)


@dataclass(frozen=True)
class Config(SearchStudyConfig):
    """25 searches per policy and condition."""


def conditions() -> list[Condition]:
    fixed = Condition("Fixed", start(-0.30), believed=start(0.0), socket_position=SOCKET_POSITION)
    return [*exp1.conditions(SOCKET_POSITION), fixed]


def findings(grouped: dict) -> list[Finding]:
    out = []
    for condition, by_policy in grouped.items():
        d = {p: distances(r) for p, r in by_policy.items()}
        s = {p: successes(r) for p, r in by_policy.items()}
        if not {"GMM", "Q-EM", "Greedy"} <= set(d):
            continue
        for policy in ("GMM", "Q-EM"):
            if condition in ("Fixed", "Right"):
                out.append(directional_finding(STUDY, f"{condition}: {policy} travels less than Greedy",
                                               "§4.6.4, Fig. 4.22", d[policy], d["Greedy"], (policy, "Greedy"), success=(s[policy], s["Greedy"])))
            elif condition in ("Center", "Left"):
                out.append(directional_finding(STUDY, f"{condition}: Greedy travels less than {policy}",
                                               "§4.6.4, §4.7", d["Greedy"], d[policy], ("Greedy", policy), success=(s["Greedy"], s[policy])))
    return out


def run(config: Config, runner: Runner | None = None, learned: dict[str, Any] | None = None) -> SearchResults:
    grouped = run_conditions(STUDY, conditions(), exp1.policies_for(config, learned, runner), config.runs, config.settings,
                             config.seed, runner, config.to_json())
    world = World(socket=config.settings.socket).with_socket_at(*SOCKET_POSITION)
    makers = [m for m in exp1.figure_makers(grouped, world, prefix=STUDY) if "contacts" not in m[1]]
    return SearchResults(STUDY, TITLE, config, grouped,
                         findings(grouped), figure_makers=makers)
