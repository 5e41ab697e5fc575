"""Improvement rounds (§4.4, §4.6.3, §4.7): Q-EM refitted on its own searches, round after round.

Two chains of rounds (:mod:`pbdpomdp.studies.improve`), run in lockstep:

* **Teachers**: round 0 is the studies' Q-EM of the simulated teachers' socket-A demonstrations
  (Experiment 1's, the same cached policy);
* **Q-Greedy**: round 0 is the data study's Q-Greedy, Q-EM of the noisy Greedy's searches (§4.6.3).

Each round adds ``searches`` (25) searches of the previous round's policy from starts drawn over the
start region to its chain's data and refits Q-EM warm-started from the previous mixture. After every
round (0 included) the round's policy searches under Experiment 1's three conditions (``runs`` = 25
each) and on Experiment 3's grid (``grid_runs`` = 150 starts, one search each); these evaluation
searches are never learned from.

**Stop rule** (documented, applied): the grid is the held-out set (fixed starts, never learned from;
the rounds learn from random starts). After round r >= 1 its grid distances are compared with round
r-1's by the one-sided Gehan test (failures censored at their distance) of "round r travels more
than round r-1"; if p < 0.05 the chain stops: no further round, and its result is round r-1. A round
that is no worse, or not significantly worse, goes on.

Findings, per chain: round r travels less than round r-1 (Experiment 1's conditions pooled, and the
grid; one-sided Gehan test, Holm over the chain's rounds), and whether the rounds fix the conditions
where one round fails: the chain's kept round travels less than round 0 from Left and from Right
(one-sided Gehan test). Every round's
policy is saved in ``policies/`` (the library's policy format), so any round can be rerun or rendered.
"""
from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pbdpomdp._atomic import make_dirs, write_text
from pbdpomdp.policy.learn import learn_policy
from pbdpomdp.studies import data as data_study
from pbdpomdp.studies import exp1, exp3
from pbdpomdp.studies.common.figures.rounds import critic_drift, round_progress
from pbdpomdp.studies.common.report import markdown_table
from pbdpomdp.studies.common.results import SearchResults, SearchStudyConfig, json_default
from pbdpomdp.studies.common.runner import Runner
from pbdpomdp.studies.common.search import (Condition, RolloutSettings, belief_model, condition_json, distances,
                                            learned_policies, local_jobs, rollout_tasks, successes,
                                            teacher_demonstrations)
from pbdpomdp.studies.common.stats import ALPHA, Finding, directional_finding, gehan_less_than, holm
from pbdpomdp.studies.improve import Round, RoundConfig, collect_round, refit_round, round_zero

__all__ = ["Config", "run", "CHAINS", "stop_test", "holm_findings"]

STUDY = "rounds"
TITLE = "Improvement rounds: Q-EM from the policy's own searches"
CHAINS = ("Teachers", "Q-Greedy")
EXP1 = "Exp 1"  # Experiment 1's three conditions pooled
GRID = "Grid"
SOURCE = "§4.4.2, §4.7"


@dataclass(frozen=True)
class Config(SearchStudyConfig):
    """``rounds`` (5) rounds of ``searches`` (25) searches per chain; after each, ``runs`` (25) searches
    per Experiment-1 condition and ``grid_runs`` (150) on Experiment 3's grid; ``greedy_searches``
    (150) noisy-greedy searches for Q-Greedy; ``keep_last`` and ``choose_k`` as in
    :class:`~pbdpomdp.studies.improve.RoundConfig`."""

    rounds: int = 5
    searches: int = 25
    grid_runs: int = 150
    greedy_searches: int = 150
    keep_last: int | None = None
    choose_k: bool = False

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in ("rounds", "searches", "grid_runs", "greedy_searches"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be an int >= 1, got {value!r}")
        self.round_config()  # keep_last and choose_k checked there

    @classmethod
    def quick(cls):
        return cls(runs=1, trials_per_socket=1, settings=RolloutSettings(max_steps=1500), em_samples=2_000,
                   rounds=2, searches=2, grid_runs=3, greedy_searches=3)

    def scaled(self, factor: float):
        def scale(n: int) -> int:
            return max(1, int(round(n * factor)))
        return dataclasses.replace(self, runs=scale(self.runs), searches=scale(self.searches),
                                   grid_runs=scale(self.grid_runs), greedy_searches=scale(self.greedy_searches))

    def round_config(self) -> RoundConfig:
        return RoundConfig(searches=self.searches, keep_last=self.keep_last, choose_k=self.choose_k,
                           settings=self.settings, weight_rescaling=self.weight_rescaling, em_samples=self.em_samples)


def _slug(chain: str) -> str:
    return chain.lower().replace(" ", "-")


def _name(chain: str, index: int) -> str:
    return f"{chain} r{index}"


def conditions(config: Config) -> tuple[list[Condition], list[Condition]]:
    """Experiment 1's three conditions and Experiment 3's grid starts."""
    grid = [Condition(f"start-{i:03d}", tuple(s)) for i, s in enumerate(exp3.grid_starts(config.grid_runs))]
    return exp1.conditions(), grid


def _evaluate(rounds: dict[str, Round], config: Config, runner: Runner) -> dict[str, dict[str, list[dict]]]:
    """Each chain's round policy under Experiment 1's conditions and on the grid: {condition: {name: records}}."""
    centre, grid = conditions(config)
    policies = {_name(chain, r.index): r.policy for chain, r in rounds.items()}
    tasks = (rollout_tasks(STUDY, centre, policies, config.runs, config.settings)
             + rollout_tasks(STUDY, grid, policies, 1, config.settings))
    grouped: dict[str, dict[str, list[dict]]] = {}
    for (_, condition, policy, _), result in runner.run(tasks, config.seed).items():
        where = GRID if condition.startswith("start-") else condition
        grouped.setdefault(where, {}).setdefault(policy, []).append(result)
    return grouped


def stop_test(previous: list[dict], current: list[dict]) -> float:
    """p-value of "the current round travels more than the previous" (one-sided Gehan test)."""
    return gehan_less_than(distances(previous), successes(previous), distances(current), successes(current))


def holm_findings(findings: list[Finding]) -> list[Finding]:
    """The findings with their p-values Holm-adjusted as one family (verdicts recomputed at ALPHA)."""
    if not findings:
        return []
    adjusted = holm(np.array([f.p_value for f in findings]))
    out = []
    for f, p in zip(findings, adjusted):
        right_way = f.verdict != "not reproduced"
        verdict = "reproduced" if right_way and p < ALPHA else ("partly" if right_way else "not reproduced")
        out.append(dataclasses.replace(f, verdict=verdict, p_value=float(p),
                                       detail=f"{f.detail}; Holm over {len(findings)} rounds: p = {p:.3g}"))
    return out


def _pooled(grouped: dict, name: str) -> list[dict]:
    return [r for condition in exp1.CONDITIONS for r in grouped[condition][name]]


def findings(grouped: dict, done: dict[str, int], kept: dict[str, int] | None = None) -> list[Finding]:
    """Round r against round r-1 (pooled Experiment 1, grid; Holm over rounds) up to ``done[chain]``, the
    chain's last round evaluated; the chain's kept round (``kept[chain]``, by the stop rule; default
    the last) against round 0 from Left and Right."""
    kept = kept or done
    out = []
    for chain, last in done.items():
        for where in (EXP1, GRID):
            family = []
            for r in range(1, last + 1):
                a, b = _name(chain, r), _name(chain, r - 1)
                cur = _pooled(grouped, a) if where == EXP1 else grouped[GRID][a]
                prev = _pooled(grouped, b) if where == EXP1 else grouped[GRID][b]
                family.append(directional_finding(STUDY, f"{chain}, {where}: round {r} travels less than round {r - 1}",
                                                  SOURCE, distances(cur), distances(prev), (f"r{r}", f"r{r - 1}"),
                                                  success=(successes(cur), successes(prev))))
            out.extend(holm_findings(family))
        final = kept[chain]
        for condition in ("Left", "Right"):
            claim = f"{chain}, {condition}: the rounds fix it (the kept round travels less than round 0)"
            if final == 0:
                out.append(Finding(STUDY, claim, "§4.6.2, §4.7", "not tested", None,
                                   "the stop rule kept round 0: no improved round to compare"))
                continue
            cur, first = grouped[condition][_name(chain, final)], grouped[condition][_name(chain, 0)]
            out.append(directional_finding(STUDY, claim, "§4.6.2, §4.7", distances(cur), distances(first),
                                           (f"r{final}", "r0"), success=(successes(cur), successes(first))))
    return out


def _round_rows(history: dict[str, list[Round]], grouped: dict) -> list[dict]:
    rows = []
    for chain, rounds in history.items():
        for r in rounds:
            name, s = _name(chain, r.index), r.summary()
            row = {"chain": chain, "round": r.index, "demos": s["data"]["demonstrations"],
                   "samples": s["data"]["samples"], "K": s["n_components"], "EM iters": s["em"].get("n_iter"),
                   "searches ok": (f"{s['searches']['successes']}/{s['searches']['n']}" if "searches" in s else "-")}
            for where in (*exp1.CONDITIONS, GRID):
                records = grouped[where][name]
                row[f"{where} median"] = float(np.median(distances(records)))
                row[f"{where} ok"] = float(np.mean(successes(records)))
            rows.append(row)
    return rows


def _critic_rows(history: dict[str, list[Round]]) -> list[dict]:
    rows = []
    for chain, rounds in history.items():
        for r in rounds:
            s = r.summary()
            weights = s.get("weights", {})
            rows.append({"chain": chain, "round": r.index, "V median": s["value"]["q50"], "V q95": s["value"]["q95"],
                         "V mean": s["value"]["mean"], "TD q5": s["td"]["q5"], "TD q95": s["td"]["q95"],
                         "weight original": weights.get("original", {}).get("mean"),
                         "weight newest": (weights.get(f"round {r.index}", {}).get("mean") if r.index else None),
                         "sweeps": s["critic"].get("sweeps")})
    return rows


@dataclass
class RoundsResults(SearchResults):
    """Search results plus every round's policy and summary (written by :meth:`save`)."""

    history: dict[str, list[Round]] = dataclasses.field(default_factory=dict)

    def summary_markdown(self) -> str:
        formats = {f"{w} {k}": (".3f" if k == "median" else ".0%") for w in (*exp1.CONDITIONS, GRID)
                   for k in ("median", "ok")}
        rows = _round_rows(self.history, self.grouped)
        columns = ["chain", "round", "demos", "samples", "K", "EM iters", "searches ok",
                   *(f"{w} {k}" for w in (*exp1.CONDITIONS, GRID) for k in ("median", "ok"))]
        return ("Median distance until the socket's edge [m] (failures at their distance) and success within the "
                f"budget of {self.config.settings.max_steps} steps, after each round:\n\n"
                f"{markdown_table(rows, columns, formats)}\n")

    def save(self, out_dir: Path, *args: Any, **kwargs: Any) -> list[Path]:
        """results.json, figures, report.md, ``policies/<chain>-r<k>.npz`` and ``rounds.json``."""
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        folder = make_dirs(out_dir / "policies", root=out_dir)  # a symlinked policies/ is refused
        written = []
        for chain, rounds in self.history.items():
            for r in rounds:
                path = folder / f"{_slug(chain)}-r{r.index}.npz"
                r.policy.metadata.update(study=STUDY, chain=chain, round=r.index, seed=self.config.seed)
                r.policy.save(path)
                written.append(path)
        summaries = {chain: [r.summary() for r in rounds] for chain, rounds in self.history.items()}
        written.append(write_text(out_dir / "rounds.json", json.dumps(
            {"summaries": summaries, **self.extra}, indent=1, default=json_default), root=out_dir))
        return written + super().save(out_dir, *args, **kwargs)


def _first_rounds(config: Config, runner: Runner) -> dict[str, Round]:
    """Round 0 of each chain: the studies' Q-EM of the teachers, the data study's Q-Greedy."""
    jobs, belief, rc = local_jobs(runner), belief_model(config.settings), config.round_config()
    teachers = teacher_demonstrations(config.seed, config.trials_per_socket, jobs, belief).select(socket="A")
    learned = learned_policies(config.seed, config.trials_per_socket, n_jobs=jobs,
                               weight_rescaling=config.weight_rescaling, em_samples=config.em_samples, belief=belief)
    greedy = data_study.q_greedy_demonstrations(config, runner)
    demos, method, rng, learn_config, _ = data_study.q_greedy_learning(config, greedy)
    q_greedy = learn_policy(demos, method, rng=rng, config=learn_config)
    return {"Teachers": round_zero(teachers, rc, config.seed, (STUDY, "teachers"), learned["qem_result"]),
            "Q-Greedy": round_zero(greedy, rc, config.seed, (STUDY, "q-greedy"), q_greedy)}


def run(config: Config, runner: Runner | None = None) -> RoundsResults:
    """Both chains' rounds in lockstep, each round evaluated, the stop rule applied."""
    if not isinstance(config, Config):
        raise ValueError(f"config must be a rounds Config, got {type(config).__name__}")
    runner = runner or Runner()
    centre, grid = conditions(config)
    runner.open_store(STUDY, {**config.to_json(), "conditions": [condition_json(c) for c in centre + grid]})
    rc = config.round_config()
    current = _first_rounds(config, runner)
    history = {chain: [r] for chain, r in current.items()}
    grouped: dict[str, dict[str, list[dict]]] = {}

    def evaluate(rounds: dict[str, Round]) -> None:
        for where, by_policy in _evaluate(rounds, config, runner).items():
            grouped.setdefault(where, {}).update(by_policy)

    evaluate(current)
    stops: dict[str, dict[str, Any]] = {chain: {"stopped_after": None, "kept": None, "p_worse": []} for chain in CHAINS}
    active = list(CHAINS)
    for index in range(1, config.rounds + 1):
        if not active:
            break
        collected = {c: collect_round(current[c], rc, config.seed, runner, (STUDY, _slug(c))) for c in active}
        jobs = min(local_jobs(runner), len(active))
        arguments = [(current[c].index + 1, current[c].policy.model, *collected[c], rc, config.seed,
                      (STUDY, _slug(c))) for c in active]
        if jobs > 1:  # the chains' critics and EMs side by side (each from its own seeds: the serial result)
            from joblib import Parallel, delayed

            refitted = Parallel(n_jobs=jobs)(delayed(refit_round)(*a) for a in arguments)
        else:
            refitted = [refit_round(*a) for a in arguments]
        current.update(zip(active, refitted))
        evaluate({c: current[c] for c in active})
        for chain in list(active):
            history[chain].append(current[chain])
            p = stop_test(grouped[GRID][_name(chain, index - 1)], grouped[GRID][_name(chain, index)])
            stops[chain]["p_worse"].append(p)
            if p < ALPHA:
                stops[chain].update(stopped_after=index, kept=index - 1)
                active.remove(chain)
    for chain in CHAINS:
        if stops[chain]["kept"] is None:
            stops[chain]["kept"] = history[chain][-1].index
    done = {chain: history[chain][-1].index for chain in CHAINS}
    kept = {chain: stops[chain]["kept"] for chain in CHAINS}
    results = RoundsResults(STUDY, TITLE, config, grouped, findings(grouped, done, kept),
                            figure_makers=_figures(history, grouped), extra={"stop_rule": stops}, history=history)
    results.sections.extend(_sections(history, stops, config))
    return results


def _figures(history: dict[str, list[Round]], grouped: dict) -> list:
    table = {chain: {where: [(distances(grouped[where][_name(chain, r.index)]),
                              successes(grouped[where][_name(chain, r.index)])) for r in rounds]
                     for where in (*exp1.CONDITIONS, GRID)} for chain, rounds in history.items()}
    summaries = {chain: [r.summary() for r in rounds] for chain, rounds in history.items()}
    return [("Distance (median, 95 % interval) and success (95 % Wilson interval) against the round",
             "rounds_progress.png", lambda p: round_progress(table, p, "Improvement rounds")),
            ("The critic across rounds: V(b_t), TD errors and the mean Q-EM weight by data source",
             "rounds_critic.png", lambda p: critic_drift(summaries, p))]


def _sections(history: dict[str, list[Round]], stops: dict, config: Config) -> list[tuple[str, str]]:
    critic = markdown_table(_critic_rows(history), ["chain", "round", "V median", "V q95", "V mean", "TD q5", "TD q95",
                                                    "weight original", "weight newest", "sweeps"],
                            {k: ".3g" for k in ("V median", "V q95", "V mean", "TD q5", "TD q95", "weight original",
                                                "weight newest")})
    lines = []
    for chain, s in stops.items():
        ps = ", ".join(f"r{i + 1}: {p:.3g}" for i, p in enumerate(s["p_worse"])) or "none"
        state = (f"stopped after round {s['stopped_after']}: round {s['stopped_after']} travels more than round "
                 f"{s['kept']} on the grid" if s["stopped_after"] else f"ran all {len(s['p_worse'])} rounds")
        lines.append(f"- {chain}: {state}; the chain's policy is round {s['kept']}. p of \"round r travels more "
                     f"than round r-1\" on the grid: {ps}.")
    rule = ("Held out: Experiment 3's grid of fixed starts, never learned from (the rounds learn from random "
            "starts over the start region). After round r >= 1, the one-sided Gehan test (failures censored at "
            f"their distance) of \"round r travels more than round r-1\" on the grid; p < {ALPHA} stops the chain, "
            "which keeps round r-1.\n\n" + "\n".join(lines))
    limits = ("The critic is refitted on one batch mixing the original demonstrations (another behaviour: "
              "off-policy data) and the rounds' searches (on-policy), with one reward for both (100 at the goal: "
              "the teachers' connection, the searches' socket edge). V(b_t) is the discounted value of whatever "
              "behaviour produced each sample, so the TD errors of two sources are not on one footing; the table "
              "gives how V and the TD errors drift and whether the weights (by rank: uniform on [0, 1] overall) "
              "favour the newest searches (mean above 0.5) or the original data.\n\n" + critic)
    choice = "re-chosen by BIC each round" if config.choose_k else "fixed to round 0's"
    keep = "every round's searches" if config.keep_last is None else f"the searches of the last {config.keep_last} rounds"
    data = (f"Each round adds {config.searches} searches of the previous policy (starts drawn over the start region) "
            f"to its chain's data; the data set is the original demonstrations plus {keep}. K "
            f"{choice}; EM warm-started from the "
            "previous round's mixture. Policies: `policies/<chain>-r<k>.npz`; per-round summaries: `rounds.json`.")
    return [("Rounds", data), ("Stop rule", rule), ("Honest limits: value estimates and TD weights", limits)]
