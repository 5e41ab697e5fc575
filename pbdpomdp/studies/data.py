"""Importance of data (§4.6.3, Fig. 4.17-4.20): the worst two teachers alone, and Q-Greedy.

* The two teachers who travelled furthest to the socket's edge on socket A (measured on the simulated
  demonstrations, not assumed) each give a GMM and a Q-EM policy learned from their 15 socket-A
  demonstrations only; the four policies search under Experiment 1's conditions.
* Q-Greedy: 150 searches of the noisy Greedy demonstrator (Greedy plus an Ornstein-Uhlenbeck
  perturbation of its direction), each ending when the socket is found (the goal, rewarded), are
  replayed through the point-mass filter and fed to the critic and Q-EM; the Q-Greedy policy is
  compared with Greedy under Experiment 1's conditions.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from pbdpomdp.io.dataset import DemoSet
from pbdpomdp.policy.learn import learn_policy
from pbdpomdp.studies import exp1
from pbdpomdp.studies.common.results import SearchResults, SearchStudyConfig
from pbdpomdp.studies.common.runner import Runner
from pbdpomdp.studies.common.search import (baseline_policies, belief_model, distances, local_jobs, run_conditions,
                                            study_learn_config, successes, teacher_demonstrations)
from pbdpomdp.studies.common.stats import ALPHA, Finding, directional_finding
from pbdpomdp.studies.improve import search_demonstrations
from pbdpomdp.world import World

__all__ = ["Config", "run", "worst_teachers", "q_greedy_demonstrations", "q_greedy_learning"]

STUDY = "data"
TITLE = "Importance of data: the worst teachers and Q-Greedy"


@dataclass(frozen=True)
class Config(SearchStudyConfig):
    """25 searches per policy and condition; ``greedy_searches`` noisy-greedy demonstrations (150)."""

    greedy_searches: int = 150

    @classmethod
    def quick(cls):
        return dataclasses.replace(super().quick(), greedy_searches=4)

    def scaled(self, factor: float):
        return dataclasses.replace(self, runs=max(1, int(round(self.runs * factor))),
                                   greedy_searches=max(2, int(round(self.greedy_searches * factor))))


def worst_teachers(config: SearchStudyConfig, n: int = 2, n_jobs: int = 1) -> list[int]:
    """The ``n`` teachers with the largest median distance to the socket's edge on socket A
    (``n_jobs``: processes for the teachers' protocol if it has not run in this process yet)."""
    demos = teacher_demonstrations(config.seed, config.trials_per_socket, n_jobs,
                                   belief_model(config.settings)).select(socket="A")
    by_teacher: dict[int, list[float]] = {}
    for demo in demos:
        end = demo.edge_at if demo.edge_at is not None else len(demo) - 1
        path = np.asarray(demo.true_position[:end + 1])
        by_teacher.setdefault(int(demo.meta["teacher"]), []).append(float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum()))
    ranked = sorted(by_teacher, key=lambda t: np.median(by_teacher[t]), reverse=True)
    return ranked[:n]


def q_greedy_demonstrations(config: Config, runner: Runner | None) -> DemoSet:
    """The noisy Greedy demonstrator's searches as demonstrations with beliefs (goal: the socket found)."""
    from pbdpomdp.policy import registry as policy_registry

    return search_demonstrations(policy_registry.make("noisy-greedy"), config.greedy_searches, config.settings,
                                 config.seed, runner, (STUDY, "q-greedy-demo", "noisy-greedy"),
                                 meta={"teacher": 0, "source": "noisy-greedy"}, set_meta={"source": "noisy-greedy"})


def q_greedy_learning(config: Config, greedy_demos: DemoSet) -> tuple:
    """The ``learn_policy`` arguments of Q-Greedy: Q-EM of the noisy-greedy demonstrations."""
    return (greedy_demos, "qem", np.random.default_rng(np.random.SeedSequence([config.seed, 4_6_3])),
            study_learn_config(greedy_demos, config.weight_rescaling, config.em_samples), None)


_RANKS = ("worst", "second-worst")


def findings(grouped: dict, worst: list[int]) -> list[Finding]:
    """The findings of §4.6.3 on ``grouped``; ``worst``: the worst teachers, the worst first."""
    out = []
    for condition, by_policy in grouped.items():
        d = {p: distances(r) for p, r in by_policy.items()}
        s = {p: successes(r) for p, r in by_policy.items()}
        for rank, teacher in zip(_RANKS, worst):
            g, q = f"GMM #{teacher}", f"Q-EM #{teacher}"
            if {g, q} <= set(d):
                # Named by rank, not by number: another seed may find other worst teachers, and the
                # replicates' findings are matched by their claim (the number is in the detail).
                finding = directional_finding(STUDY, f"{condition}: Q-EM of the {rank} teacher travels less than "
                                              "that teacher's GMM", "§4.6.3, Fig. 4.20", d[q], d[g], (q, g),
                                              success=(s[q], s[g]))
                out.append(dataclasses.replace(finding, detail=f"teacher #{teacher}: {finding.detail}"))
        if {"Q-Greedy", "Greedy"} <= set(d):
            from scipy import stats

            p = float(stats.mannwhitneyu(d["Q-Greedy"], d["Greedy"], alternative="two-sided").pvalue)
            out.append(Finding(STUDY, f"{condition}: Q-Greedy is no better than Greedy (no difference)",
                               "§4.6.3", "reproduced" if p >= ALPHA or np.median(d["Q-Greedy"]) >= np.median(d["Greedy"])
                               else "not reproduced", p,
                               f"median Q-Greedy {np.median(d['Q-Greedy']):.3f} m vs Greedy {np.median(d['Greedy']):.3f} m "
                               f"(two-sided MWU p = {p:.3g})"))
    return out


def learning_jobs(config: Config, worst: list[int], greedy_demos: DemoSet) -> list[tuple[str, tuple]]:
    """(policy name, learn_policy arguments) of the study's five policies: GMM and Q-EM of each worst
    teacher (exactly as :func:`~pbdpomdp.studies.common.search.learned_policies` learns them) and Q-Greedy,
    the longest first."""
    demos = teacher_demonstrations(config.seed, config.trials_per_socket,
                                   belief=belief_model(config.settings)).select(socket="A")
    teacher_config = study_learn_config(demos, config.weight_rescaling, config.em_samples)
    jobs = [("Q-Greedy", q_greedy_learning(config, greedy_demos))]
    by_teacher = {t: np.random.default_rng(np.random.SeedSequence([config.seed, 46])).spawn(2) for t in worst}
    for method, name, index in (("qem", "Q-EM", 1), ("gmm", "GMM", 0)):
        jobs += [(f"{name} #{t}", (demos, method, by_teacher[t][index], teacher_config, (t,))) for t in worst]
    return jobs


def _learn(demos: DemoSet, method: str, rng: np.random.Generator, config, teachers):
    return learn_policy(demos, method, rng=rng, config=config, teachers=teachers).policy


def run(config: Config, runner: Runner | None = None) -> SearchResults:
    worst = worst_teachers(config, n_jobs=local_jobs(runner))
    demos = q_greedy_demonstrations(config, runner)
    # The five policies learned at once on the local workers (each from its own generator: the
    # policies of a serial run), so the single-threaded critics overlap each other and the EMs.
    jobs = learning_jobs(config, worst, demos)
    n_jobs = local_jobs(runner)
    if n_jobs > 1:
        from joblib import Parallel, delayed

        learned = Parallel(n_jobs=min(n_jobs, len(jobs)))(delayed(_learn)(*arguments) for _, arguments in jobs)
    else:
        learned = [_learn(*arguments) for _, arguments in jobs]
    by_name = {name: policy for (name, _), policy in zip(jobs, learned)}
    policies: dict[str, Any] = {}
    for teacher in worst:
        policies[f"GMM #{teacher}"] = by_name[f"GMM #{teacher}"]
        policies[f"Q-EM #{teacher}"] = by_name[f"Q-EM #{teacher}"]
    policies["Q-Greedy"] = by_name["Q-Greedy"]
    policies["Greedy"] = baseline_policies()["Greedy"]
    grouped = run_conditions(STUDY, exp1.conditions(), policies, config.runs, config.settings, config.seed,
                             runner, config.to_json())
    world = World(socket=config.settings.socket)
    makers = exp1.figure_makers(grouped, world, prefix=STUDY)
    makers = [m for m in makers if "contacts" not in m[1]]
    extra = {"worst_teachers": worst, "q_greedy_demonstrations": len(demos),
             "q_greedy_successes": int(sum(d.meta["success"] for d in demos))}
    results = SearchResults(STUDY, TITLE, config, grouped,
                            findings(grouped, worst), figure_makers=makers, extra=extra)
    results.sections.append(("Data", f"Worst two teachers by median distance to the socket's edge on socket A: "
                                     f"{', '.join(f'#{t}' for t in worst)}. Q-Greedy learned from {len(demos)} noisy-greedy "
                                     f"searches ({extra['q_greedy_successes']} found the socket)."))
    return results
