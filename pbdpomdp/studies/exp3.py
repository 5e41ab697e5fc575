"""Experiment 3 (§4.6.1-§4.6.2, Fig. 4.13 right, Fig. 4.16): true starts on a regular grid, uniform prior.

150 true starts on a regular 3 × 10 × 5 grid over the start region (x, y, z), one search per start and
policy, the prior uniform over the start region. The simulated teachers' own distances to the
socket's edge on socket A (group A, who started with it, and group B*, who came to it second) stand
beside the policies', as the humans do in Fig. 4.16; the visited locations are histogrammed on the
wall (Fig. 4.13, third column).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from pbdpomdp.studies import exp1
from pbdpomdp.studies.common import figures
from pbdpomdp.studies.common.results import SearchResults, SearchStudyConfig
from pbdpomdp.studies.common.runner import Runner
from pbdpomdp.studies.common.search import (START_BOX, Condition, RolloutSettings, belief_model, distances,
                                            run_conditions, successes, teacher_demonstrations)
from pbdpomdp.studies.common.stats import Finding, directional_finding
from pbdpomdp.world import World

__all__ = ["Config", "run", "grid_starts", "teacher_distances", "teacher_reached"]

STUDY = "exp3"
TITLE = "Experiment 3: a grid of true starts"
GRID_SHAPE = (3, 10, 5)


@dataclass(frozen=True)
class Config(SearchStudyConfig):
    """Experiment 3: ``runs`` is the number of grid starts (150 in the thesis), one search each."""

    runs: int = 150

    @classmethod
    def quick(cls):
        return cls(runs=4, trials_per_socket=2, settings=RolloutSettings(max_steps=2500))


def grid_starts(n: int) -> np.ndarray:
    """``n`` starts (n, 3) spread evenly over the 150-point regular grid of the start region."""
    axes = [START_BOX.lower[a] + (np.arange(k) + 0.5) * (START_BOX.size[a] / k) for a, k in enumerate(GRID_SHAPE)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    index = np.unique(np.round(np.linspace(0, len(grid) - 1, min(n, len(grid)))).astype(int))
    return grid[index]


def teacher_distances(config: SearchStudyConfig) -> dict[str, np.ndarray]:
    """Distances (m) the simulated teachers travelled to the socket's edge on socket A, by group
    (a trial that never reached the edge: its whole distance, a lower bound — see :func:`teacher_reached`)."""
    return {k: np.array([d for d, _ in v]) for k, v in _teacher_trials(config).items()}


def teacher_reached(config: SearchStudyConfig) -> dict[str, np.ndarray]:
    """Whether each of :func:`teacher_distances`' trials reached the socket's edge (bool arrays)."""
    return {k: np.array([r for _, r in v], dtype=bool) for k, v in _teacher_trials(config).items()}


def _teacher_trials(config: SearchStudyConfig) -> dict[str, list[tuple[float, bool]]]:
    demos = teacher_demonstrations(config.seed, config.trials_per_socket,
                                   belief=belief_model(config.settings)).select(socket="A")
    out: dict[str, list[tuple[float, bool]]] = {"Teachers A": [], "Teachers B*": []}
    for demo in demos:
        if demo.true_position is None:
            continue
        end = demo.edge_at if demo.edge_at is not None else len(demo) - 1
        path = np.asarray(demo.true_position[:end + 1])
        label = "Teachers A" if demo.meta.get("group") == "A" else "Teachers B*"
        out[label].append((float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum()), demo.edge_at is not None))
    return {k: v for k, v in out.items() if v}


def _regroup(grouped: dict) -> dict:
    """The per-start conditions gathered into one "Grid" condition."""
    merged: dict[str, list[dict]] = {}
    for by_policy in grouped.values():
        for policy, records in by_policy.items():
            merged.setdefault(policy, []).extend(records)
    return {"Grid": merged}


def findings(grouped: dict, teachers: dict[str, np.ndarray],
             teachers_reached: dict[str, np.ndarray] | None = None) -> list[Finding]:
    """Experiment 3's findings; with ``teachers_reached`` the comparisons with the teachers treat
    every search that did not reach the socket (policy or teacher) as censored (Gehan's test)."""
    d = {p: distances(r) for p, r in grouped["Grid"].items()}
    s = {p: successes(r) for p, r in grouped["Grid"].items()}
    out = []
    if {"GMM", "Q-EM"} <= set(d):
        out.append(directional_finding(STUDY, "Q-EM travels less than GMM", "§4.6.2, Fig. 4.16",
                                       d["Q-EM"], d["GMM"], ("Q-EM", "GMM"), success=(s["Q-EM"], s["GMM"])))
    if teachers:
        humans = np.concatenate(list(teachers.values()))
        reached = None if teachers_reached is None else np.concatenate([teachers_reached[k] for k in teachers])
        for policy in ("GMM", "Q-EM", "Greedy"):
            if policy in d:
                out.append(directional_finding(STUDY, f"{policy} travels less than the simulated teachers",
                                               "§4.6.2, Fig. 4.16", d[policy], humans, (policy, "teachers"),
                                               success=None if reached is None else (s[policy], reached)))
        if "Q-EM" in d:
            iqr = {k: float(np.subtract(*np.percentile(v, [75, 25]))) for k, v in {**d, "teachers": humans}.items()}
            less = all(iqr[p] < iqr["teachers"] for p in ("GMM", "Q-EM", "Greedy") if p in iqr)
            out.append(Finding(STUDY, "the policies' distances vary less than the teachers'", "§4.6.2, Fig. 4.16",
                               "reproduced" if less else "not reproduced", None,
                               "IQR [m]: " + ", ".join(f"{k} {v:.3f}" for k, v in iqr.items())))
    return out


def run(config: Config, runner: Runner | None = None, learned: dict[str, Any] | None = None) -> SearchResults:
    conditions = [Condition(f"start-{i:03d}", tuple(s)) for i, s in enumerate(grid_starts(config.runs))]
    one_each = dataclasses.replace(config, runs=1)
    per_start = run_conditions(STUDY, conditions, exp1.policies_for(config, learned, runner), 1, config.settings,
                               config.seed, runner, config.to_json())
    grouped = _regroup(per_start)
    teachers = teacher_distances(one_each)
    world = World(socket=config.settings.socket)
    by_policy = {p: distances(r) for p, r in grouped["Grid"].items()}
    paths = {p: [np.array(r["path"]) for r in rs] for p, rs in grouped["Grid"].items()}
    makers = [
        ("Distance travelled until the socket's edge, policies and simulated teachers (Fig. 4.16)", "exp3_distance.png",
         lambda p: figures.distance_boxplot({"Grid": {**by_policy, **teachers}}, p, "exp3: distance to the socket's edge")),
        ("Visited locations on the wall (Fig. 4.13, third column)", "exp3_visits.png",
         lambda p: figures.visit_density(paths, world, p)),
    ]
    extra = {"teachers": {k: v.tolist() for k, v in teachers.items()}}
    results = SearchResults(STUDY, TITLE, config, grouped,
                            findings(grouped, teachers, teacher_reached(one_each)), figure_makers=makers, extra=extra)
    teacher_rows = [{"group": k, "n": len(v), "median": float(np.median(v)),
                     "iqr": float(np.subtract(*np.percentile(v, [75, 25])))} for k, v in teachers.items()]
    from pbdpomdp.studies.common.report import markdown_table
    results.sections.append(("Simulated teachers on socket A", markdown_table(
        teacher_rows, ["group", "n", "median", "iqr"], {"median": ".3f", "iqr": ".3f"})))
    return results
