"""Experiment 1 (§4.6.1-§4.6.2, Fig. 4.13-4.15a): three true starts, uniform prior over the start region.

Center, Left and Right: the true plug starts 0.45 m from the wall at mid-height of the start region,
facing the socket (y = 0), the wall's left part (y = +0.3) or its right part (y = −0.3); the prior is
uniform over the start region (x ∈ [0.40, 0.50], y ∈ [−0.40, 0.40], z ∈ [0.05, 0.20]). Each policy —
GMM, Q-EM (both from the teachers' socket-A demonstrations), Greedy, Spiral — searches 25 times per
condition; the distance travelled until the socket's edge is compared, and the first contacts with
the wall are kept (Fig. 4.14).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import stats

from pbdpomdp.studies.common import figures
from pbdpomdp.studies.common.results import SearchResults, SearchStudyConfig
from pbdpomdp.studies.common.runner import Runner
from pbdpomdp.studies.common.search import (Condition, baseline_policies, belief_model, distances, learned_policies,
                                            local_jobs, run_conditions, start, successes)
from pbdpomdp.studies.common.stats import ALPHA, Finding, directional_finding
from pbdpomdp.world import World

__all__ = ["Config", "run", "CONDITIONS", "conditions", "findings"]

STUDY = "exp1"
TITLE = "Experiment 1: three start conditions"
CONDITIONS = ("Center", "Left", "Right")


@dataclass(frozen=True)
class Config(SearchStudyConfig):
    """Experiment 1: 25 searches per policy and condition (the thesis's count)."""


def conditions(socket_position: tuple[float, float] = (0.0, 0.0)) -> list[Condition]:
    """Center, Left (+y) and Right (−y) true starts with the uniform start-region prior."""
    return [Condition("Center", start(0.0), socket_position=socket_position),
            Condition("Left", start(0.30), socket_position=socket_position),
            Condition("Right", start(-0.30), socket_position=socket_position)]


def study_policies(config: SearchStudyConfig, runner: Runner | None = None) -> dict[str, Any]:
    """GMM and Q-EM learned as ``config`` says (cached per process), with ``runner``'s local workers."""
    return learned_policies(config.seed, config.trials_per_socket, n_jobs=local_jobs(runner),
                            weight_rescaling=config.weight_rescaling, em_samples=config.em_samples,
                            belief=belief_model(config.settings))


def policies_for(config: SearchStudyConfig, learned: dict[str, Any] | None = None,
                 runner: Runner | None = None) -> dict[str, Any]:
    """GMM and Q-EM (from ``learned``, else learned with ``runner``'s local workers), Greedy, Spiral."""
    learned = learned or study_policies(config, runner)
    return {"GMM": learned["GMM"], "Q-EM": learned["Q-EM"], **baseline_policies()}


def _first_contacts(records: list[dict]) -> np.ndarray:
    points = [r["first_contact"] for r in records if r["first_contact"] is not None]
    return np.array(points, dtype=float).reshape(-1, 3)


def first_contact_findings(grouped: dict, socket_position=(0.0, 0.0), study: str = STUDY) -> list[Finding]:
    """Fig. 4.14: Q-EM's first contacts nearer the socket than GMM's; Greedy's the most spread in y."""
    out = []
    centre = grouped.get("Center", {})
    if {"GMM", "Q-EM", "Greedy"} <= set(centre):
        socket = np.asarray(socket_position, dtype=float)
        near = {p: np.linalg.norm(_first_contacts(centre[p])[:, 1:] - socket, axis=1) for p in ("GMM", "Q-EM")}
        if all(len(v) for v in near.values()):
            out.append(directional_finding(
                study, "Center: Q-EM's first contacts with the wall are closer to the socket than GMM's",
                "§4.6.1, Fig. 4.14", near["Q-EM"], near["GMM"], ("Q-EM", "GMM")))
        y = {p: _first_contacts(centre[p])[:, 1] for p in ("GMM", "Q-EM", "Greedy")}
        if all(len(v) > 2 for v in y.values()):
            p_value = float(stats.levene(y["Greedy"], np.concatenate([y["GMM"], y["Q-EM"]])).pvalue)
            wider = np.std(y["Greedy"]) > max(np.std(y["GMM"]), np.std(y["Q-EM"]))
            verdict = "reproduced" if wider and p_value < ALPHA else ("partly" if wider else "not reproduced")
            out.append(Finding(study, "Center: Greedy's first contacts spread across the wall more than GMM's "
                               "and Q-EM's", "§4.6.1, Fig. 4.14", verdict, p_value,
                               f"sd of y: Greedy {np.std(y['Greedy']):.3f} m, GMM {np.std(y['GMM']):.3f} m, "
                               f"Q-EM {np.std(y['Q-EM']):.3f} m (Levene p = {p_value:.3g})"))
    return out


def findings(grouped: dict, study: str = STUDY) -> list[Finding]:
    """The findings of §4.6.2 about Experiment 1 (and Fig. 4.14), tested on ``grouped``."""
    out = []
    for condition, by_policy in grouped.items():
        d = {p: distances(r) for p, r in by_policy.items()}
        s = {p: successes(r) for p, r in by_policy.items()}
        if {"GMM", "Q-EM"} <= set(d):
            out.append(directional_finding(study, f"{condition}: Q-EM travels less than GMM",
                                           "§4.6.2, Fig. 4.15a", d["Q-EM"], d["GMM"], ("Q-EM", "GMM"), success=(s["Q-EM"], s["GMM"])))
        if condition == "Center" and {"Q-EM", "Greedy"} <= set(d):
            out.append(directional_finding(study, "Center: Q-EM travels less than Greedy",
                                           "§4.6.2", d["Q-EM"], d["Greedy"], ("Q-EM", "Greedy"), success=(s["Q-EM"], s["Greedy"])))
        if condition in ("Left", "Right") and {"GMM", "Q-EM", "Greedy"} <= set(d):
            for p in ("GMM", "Q-EM"):
                out.append(directional_finding(study, f"{condition}: {p} travels less than Greedy",
                                               "§4.6.2", d[p], d["Greedy"], (p, "Greedy"), success=(s[p], s["Greedy"])))
    return out + first_contact_findings(grouped, study=study)


def figure_makers(grouped: dict, world: World, prefix: str = "exp1") -> list:
    """Box plots, trajectories per condition, first contacts."""
    makers = [("Distance travelled until the socket's edge (Fig. 4.15a)", f"{prefix}_distance.png",
               lambda p: figures.distance_boxplot({c: {k: distances(v) for k, v in g.items()} for c, g in grouped.items()},
                                                  p, f"{prefix}: distance to the socket's edge"))]
    for condition, by_policy in grouped.items():
        paths = {k: [np.array(r["path"]) for r in v] for k, v in by_policy.items()}
        makers.append((f"{condition}: trajectories (Fig. 4.13)", f"{prefix}_paths_{condition}.png",
                       lambda p, paths=paths, c=condition: figures.trajectories(paths, world, p, f"{prefix} {c}")))
    for condition in ("Center", "Right"):
        if condition in grouped:
            contacts = {k: _first_contacts(v) for k, v in grouped[condition].items()}
            makers.append((f"{condition}: first contacts with the wall (Fig. 4.14)", f"{prefix}_contacts_{condition}.png",
                           lambda p, contacts=contacts, c=condition: figures.first_contacts(
                               contacts, world, p, title=f"{prefix} {c}: first contact with the wall")))
    return makers


def policy_figure_makers(learned: dict[str, Any], world: World) -> list:
    """The critic's value over the most likely state (Fig. 4.8), the best and worst demonstrations by
    value gained (Fig. 4.9) and the policies' vector fields (Fig. 4.10), when the learning results are
    at hand (``learned["qem_result"]``)."""
    qem, gmm = learned.get("qem_result"), learned.get("gmm_result")
    if qem is None or gmm is None or qem.critic is None:
        return []
    critic = qem.critic
    transitions = qem.data.transitions
    beliefs = np.array(transitions.beliefs, dtype=float)
    beliefs[:, :3] += world.socket_position
    values = np.asarray(critic.values_, dtype=float)
    episodes = np.asarray(transitions.episode)
    maps, gains = [], []
    for e in np.unique(episodes):
        rows = np.flatnonzero(episodes == e)
        maps.append(beliefs[rows, :3])
        gains.append(float(values[rows[-1]] - values[rows[0]]) if len(rows) > 1 else 0.0)
    makers = [
        ("Critic: value over the most likely state, states above a quarter of the maximum (Fig. 4.8)",
         "value_function.png",
         lambda p: figures.value_function(beliefs, values, world, p, threshold=0.25 * float(values.max()))),
        ("GMM (EM) and Q-EM vector fields at two entropies and marginalised (Fig. 4.10)", "vector_fields.png",
         lambda p: figures.policy_vector_fields(gmm.policy.model, p, qem=qem.policy.model, world=world)),
    ]
    if len(maps) >= 2:
        makers.append(("Best and worst demonstrations by value gained, most likely state (Fig. 4.9)",
                       "best_worst.png",
                       lambda p: figures.best_worst_demonstrations(maps, np.array(gains), world, p,
                                                                   k=min(5, len(maps) // 2))))
    return makers


def run(config: Config, runner: Runner | None = None, learned: dict[str, Any] | None = None) -> SearchResults:
    """Run Experiment 1; ``learned`` may supply the GMM and Q-EM policies (else they are learned)."""
    if not isinstance(config, SearchStudyConfig):
        raise ValueError(f"config must be an exp1 Config, got {type(config).__name__}")
    learned = learned or study_policies(config, runner)
    grouped = run_conditions(STUDY, conditions(), policies_for(config, learned, runner), config.runs, config.settings,
                             config.seed, runner, config.to_json())
    world = World(socket=config.settings.socket)
    return SearchResults(STUDY, TITLE, config, grouped, findings(grouped),
                         figure_makers=figure_makers(grouped, world) + policy_figure_makers(learned, world))
