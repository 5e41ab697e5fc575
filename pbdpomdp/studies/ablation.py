"""Ablation: Experiment 1's findings under each modelling choice of the belief and of the learning.

Which modelling choice decides which finding? Experiment 1 (:mod:`pbdpomdp.studies.exp1`: Center,
Left, Right; GMM, Q-EM, Greedy, Spiral; the first contacts of Fig. 4.14) is rerun, 25 searches per
policy and condition, in every cell of

* the filter's **mode rule** (:class:`~pbdpomdp.estimation.pmf.PointMassFilter` ``mode``): "sticky"
  (the authors' rule), "centroid" (ours before), "argmax";
* the **motion noise**: "ours" (q = 1e-4 m²/m) or "authors" (their C++ filter's fixed kernel every 3
  cm after the first contact, :class:`~pbdpomdp.estimation.models.ConvolutionMotionModel`);
* the Q-EM **weight rescaling**: "rank" or "linear" (the chapter's map).

The belief choices apply to the rollouts and to the replay of the demonstrations the policies are
learned from, so each cell learns its own GMM and Q-EM. The defaults of the other studies — sticky,
ours, rank — were fixed from the thesis and the authors' code before any of these outcomes were
seen (sticky: the authors' code; our noise: the odometry model of §4.3, the authors' kernel being a
heuristic of their implementation; rank: the TD errors' heavy tails, see
:func:`~pbdpomdp.studies.common.search.study_learn_config`); no choice is tuned to the thesis's answer.
The report's table gives each finding's verdict per cell, and which factor, changed alone, flips it.
"""
from __future__ import annotations

import dataclasses
import itertools
from dataclasses import dataclass

from pbdpomdp.studies import exp1
from pbdpomdp.studies.common.report import markdown_table
from pbdpomdp.studies.common.results import SearchResults, SearchStudyConfig
from pbdpomdp.studies.common.runner import Runner
from pbdpomdp.studies.common.search import BELIEF_MODES, MOTION_NOISES, RolloutSettings, run_conditions
from pbdpomdp.studies.common.stats import Finding
from pbdpomdp.world import World

__all__ = ["Config", "run", "cells", "decisive_factors"]

STUDY = "ablation"
TITLE = "Ablation: Experiment 1 under the belief's and the learning's modelling choices"
RESCALINGS = ("rank", "linear")
FACTORS = ("mode", "noise", "rescaling")


@dataclass(frozen=True)
class Config(SearchStudyConfig):
    """The ablation's cells (every combination of ``modes`` × ``noises`` × ``rescalings``) at
    Experiment 1's counts."""

    modes: tuple[str, ...] = BELIEF_MODES
    noises: tuple[str, ...] = MOTION_NOISES
    rescalings: tuple[str, ...] = RESCALINGS

    def __post_init__(self) -> None:
        super().__post_init__()
        for name, allowed in (("modes", BELIEF_MODES), ("noises", MOTION_NOISES), ("rescalings", RESCALINGS)):
            values = tuple(getattr(self, name))
            if not values or any(v not in allowed for v in values):
                raise ValueError(f"{name} must be a non-empty subset of {allowed}, got {values!r}")
            object.__setattr__(self, name, values)

    @classmethod
    def quick(cls):
        """A smoke run: two cells, few teachers' trials and searches."""
        return cls(runs=2, trials_per_socket=2, settings=RolloutSettings(max_steps=2500), em_samples=5_000,
                   modes=("sticky", "centroid"), noises=("ours",), rescalings=("rank",))


def cells(config: Config) -> list[tuple[str, str, str]]:
    """The (mode, noise, rescaling) cells in report order."""
    return list(itertools.product(config.modes, config.noises, config.rescalings))


def cell_config(config: Config, cell: tuple[str, str, str]) -> SearchStudyConfig:
    """Experiment 1's config of one cell."""
    mode, noise, rescaling = cell
    settings = dataclasses.replace(config.settings, belief_mode=mode, motion_noise=noise)
    return SearchStudyConfig(seed=config.seed, runs=config.runs, trials_per_socket=config.trials_per_socket,
                             settings=settings, weight_rescaling=rescaling, em_samples=config.em_samples)


def label(cell: tuple[str, str, str]) -> str:
    return "/".join(cell)


def decisive_factors(verdicts: dict[tuple[str, str, str], str]) -> dict[str, int]:
    """For each factor, how many pairs of cells that differ in that factor alone have a finding
    reproduced in one and not reproduced in the other ("partly" counts as neither)."""
    out = {}
    for index, factor in enumerate(FACTORS):
        flips = 0
        for a, b in itertools.combinations(verdicts, 2):
            differs = [i for i in range(3) if a[i] != b[i]]
            if differs == [index] and {verdicts[a], verdicts[b]} == {"reproduced", "not reproduced"}:
                flips += 1
        out[factor] = flips
    return out


def cell_store_runner(runner: Runner | None, study: str) -> Runner | None:
    """The runner for one cell: the same workers or cluster, its rollouts in ``STORE/study`` (a store
    holds one study and config, and every cell has its own), so a killed ablation resumes cell by cell."""
    if runner is None or runner.store is None:
        return runner
    return runner.substore(study)


def _claim(finding: Finding) -> str:
    return finding.claim


def run(config: Config, runner: Runner | None = None, learned: dict | None = None) -> SearchResults:
    """Run Experiment 1 in every cell; the findings of every cell and the table of which choice decides.
    ``learned``: GMM and Q-EM for every cell instead of each cell's own (tests; the belief choices then
    change only the rollouts)."""
    if not isinstance(config, Config):
        raise ValueError(f"config must be an ablation Config, got {type(config).__name__}")
    grouped: dict = {}
    first: dict = {}
    findings: list[Finding] = []
    by_claim: dict[str, dict[tuple[str, str, str], Finding]] = {}
    for cell in cells(config):
        study = f"{STUDY}-{'-'.join(cell)}"
        sub = cell_config(config, cell)
        cell_runner = cell_store_runner(runner, study)
        policies = exp1.policies_for(sub, learned or exp1.study_policies(sub, cell_runner), cell_runner)
        cell_grouped = run_conditions(study, exp1.conditions(), policies, sub.runs,
                                      sub.settings, sub.seed, cell_runner, sub.to_json())
        first = first or cell_grouped
        for condition, by_policy in cell_grouped.items():
            grouped[f"{label(cell)}: {condition}"] = by_policy
        for finding in exp1.findings(cell_grouped, study=study):
            by_claim.setdefault(_claim(finding), {})[cell] = finding
            findings.append(dataclasses.replace(finding, claim=f"[{label(cell)}] {finding.claim}"))
    rows = []
    for claim, per_cell in by_claim.items():
        row = {"finding": claim}
        for cell in cells(config):
            f = per_cell.get(cell)
            row[label(cell)] = "—" if f is None else (f"{f.verdict} (p = {f.p_value:.2g})" if f.p_value is not None
                                                      else f.verdict)
        flips = decisive_factors({c: f.verdict for c, f in per_cell.items()})
        row["flipped by"] = ", ".join(f"{k} ({v})" for k, v in flips.items() if v) or "none"
        rows.append(row)
    columns = ["finding", *(label(c) for c in cells(config)), "flipped by"]
    table = markdown_table(rows, columns, {})
    section = ("Which choice decides which finding",
               "Each finding's verdict per cell (mode rule / motion noise / weight rescaling); *flipped by*: "
               "the factors that, changed alone, turn a finding from reproduced to not reproduced (the number "
               "of such cell pairs). Defaults of the other studies: sticky / ours / rank, fixed before these "
               f"outcomes were seen.\n\n{table}\n")
    world = World(socket=config.settings.socket)
    makers = exp1.figure_makers(first, world, prefix="ablation")  # the first cell's (the defaults')
    return SearchResults(STUDY, TITLE, config, grouped, findings, sections=[section], figure_makers=makers,
                         extra={"ablation": rows})
