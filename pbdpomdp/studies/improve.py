r"""Improvement rounds: Q-EM refitted on the policy's own searches (§4.4, Alg. 1; §4.7's further rounds).

The chapter does one round of evaluation and improvement: the critic is fitted on the teachers'
demonstrations (Algorithm 1) and Q-EM reweights them once (§4.4.2); its conclusion (§4.7) and
Q-Greedy (§4.6.3, a policy learned from a noisy Greedy's own searches) point at further rounds.
Here a round ``r >= 1`` takes the policy of round ``r - 1`` and

1. **searches** (:func:`collect_round`): ``M`` searches of that policy in the kinematic world, each
   from a true start drawn uniformly over the start region with the prior uniform over it, on the
   runner (joblib workers or a Dask cluster). Search ``i`` of round ``r`` is the task keyed
   ``(*prefix, "round-r", "000i")``: its generator comes from the runner's
   :func:`~pbdpomdp.studies.common.runner.seed_sequence` of that key, so every round and search has
   its own seed whatever the workers. Each search is recorded (velocity, angular velocity, wrench,
   feature, true position at 100 Hz) as a :class:`~pbdpomdp.io.dataset.Demonstration` exactly as the
   noisy Greedy's are for Q-Greedy (:func:`search_demonstrations`): the goal, rewarded, is reaching
   the socket's edge (the end of the search phase), and the beliefs are replayed by the studies'
   point-mass filter under the rollouts' belief model, as the teachers' are;
2. **data** (:class:`RoundData`): the original demonstrations, always, plus the searches of the last
   ``keep_last`` rounds (every round's when None);
3. **refit** (:func:`refit_round`): :func:`~pbdpomdp.policy.learn.learn_policy` ``"qem"`` on all of
   it with the studies' learning settings
   (:func:`~pbdpomdp.studies.common.search.study_learn_config`): the LWR critic by fitted policy
   evaluation, TD errors to weights, weighted EM **warm-started** from round ``r - 1``'s mixture with
   its K (with ``choose_k``, K by BIC among the candidates and the previous K, which starts warm).

Round 0 is the Q-EM of the original demonstrations, the studies' own (:func:`round_zero`, the same
:func:`~pbdpomdp.policy.learn.learn_policy` call as
:func:`~pbdpomdp.studies.common.search.learn_gmm_qem`'s). :func:`run_rounds` chains rounds for one
data set (``pbdpomdp improve``); the ``rounds`` study runs two chains in lockstep.

Limits: the critic evaluates the data's behaviour (off-policy for the teachers' demonstrations, on-
policy for the searches) mixed in one batch; the teachers' reward is at connection, the searches' at
the socket's edge (the search phase's goal). :func:`diagnostics` records how the value estimates and
TD errors drift from round to round.
"""
from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from pbdpomdp.io.dataset import DemoSet, Demonstration
from pbdpomdp.policy.gmm import GaussianMixture
from pbdpomdp.policy.learn import LearnResult, learn_policy
from pbdpomdp.studies.common.runner import Runner, Task, seed_sequence
from pbdpomdp.studies.common.search import (Condition, RolloutSettings, belief_model, local_jobs, search_filter,
                                            search_grid, search_rollout, study_learn_config, EM_SAMPLES,
                                            WEIGHT_RESCALING)
from pbdpomdp.world import World

__all__ = ["RoundConfig", "RoundData", "Round", "search_demonstrations", "round_zero", "collect_round",
           "refit_round", "improve_round", "run_rounds", "diagnostics", "QUANTILES"]

#: Quantiles (%) of the value estimates and TD errors recorded per round.
QUANTILES = (5, 25, 50, 75, 95)
ORIGINAL = "original"


@dataclass(frozen=True)
class RoundConfig:
    """How the rounds search and refit.

    Attributes
    ----------
    searches : int
        Searches M of the current policy per round.
    keep_last : int or None
        Keep only the searches of the last k rounds in the data set (the original demonstrations are
        always kept); None keeps every round's.
    choose_k : bool
        Re-choose K by BIC each round (among ``LearnConfig.bic_candidates`` and the previous K);
        otherwise K stays the previous round's.
    settings : RolloutSettings
        The searches' world, budget, controller and belief model.
    weight_rescaling, em_samples :
        As in :func:`~pbdpomdp.studies.common.search.study_learn_config`.
    """

    searches: int = 25
    keep_last: int | None = None
    choose_k: bool = False
    settings: RolloutSettings = dataclasses.field(default_factory=RolloutSettings)
    weight_rescaling: str = WEIGHT_RESCALING
    em_samples: int = EM_SAMPLES

    def __post_init__(self) -> None:
        if isinstance(self.searches, bool) or not isinstance(self.searches, int) or self.searches < 1:
            raise ValueError(f"searches must be an int >= 1, got {self.searches!r}")
        if self.keep_last is not None and (isinstance(self.keep_last, bool) or not isinstance(self.keep_last, int)
                                           or self.keep_last < 1):
            raise ValueError(f"keep_last must be None or an int >= 1, got {self.keep_last!r}")
        if not isinstance(self.settings, RolloutSettings):
            raise ValueError("settings must be a RolloutSettings")


@dataclass(frozen=True)
class RoundData:
    """The data set of the rounds: the original demonstrations and the searches of the kept rounds.

    Attributes
    ----------
    original : DemoSet
        With beliefs; always part of the data.
    searches : tuple of (round, DemoSet)
        The kept rounds' searches, oldest first (at most ``keep_last``).
    keep_last : int or None
    """

    original: DemoSet
    searches: tuple[tuple[int, DemoSet], ...] = ()
    keep_last: int | None = None

    def add(self, round_index: int, searches: DemoSet) -> "RoundData":
        """This data with round ``round_index``'s searches added (the oldest dropped beyond ``keep_last``)."""
        kept = (*self.searches, (int(round_index), searches))
        if self.keep_last is not None:
            kept = kept[-self.keep_last:]
        return dataclasses.replace(self, searches=kept)

    def training(self) -> DemoSet:
        """Every demonstration learned from: the original ones, then the kept searches by round."""
        return DemoSet.concatenate([self.original, *(s for _, s in self.searches)], meta=self.original.meta)

    def sources(self) -> list[str]:
        """The source of each demonstration of :meth:`training`: "original" or "round r"."""
        return [ORIGINAL] * len(self.original) + [f"round {r}" for r, s in self.searches for _ in s]

    def sizes(self) -> dict[str, Any]:
        """Demonstrations and samples in the data set, by source."""
        return {"demonstrations": len(self.original) + sum(len(s) for _, s in self.searches),
                "original": len(self.original), "rounds_kept": [r for r, _ in self.searches],
                "searches": sum(len(s) for _, s in self.searches),
                "samples": self.original.total_samples + sum(s.total_samples for _, s in self.searches)}


@dataclass
class Round:
    """One round's outcome: its policy (``result.policy``), critic and weights, its searches and data."""

    index: int
    result: LearnResult
    data: RoundData
    searches: DemoSet | None = None  # the searches that produced it (None for round 0)

    @property
    def policy(self):
        return self.result.policy

    def summary(self) -> dict[str, Any]:
        """JSON-able record: data sizes, the searches' outcome, the fit and :func:`diagnostics`."""
        out: dict[str, Any] = {"round": self.index, "data": self.data.sizes(),
                               "n_components": int(self.policy.model.n_components_),
                               "em": dict(self.policy.metadata.get("em", {})),
                               "critic": dict(self.policy.metadata.get("critic", {}))}
        if self.searches is not None:
            out["searches"] = {"n": len(self.searches),
                               "successes": int(sum(bool(d.meta["success"]) for d in self.searches)),
                               "steps": [len(d) - 1 for d in self.searches]}
        out.update(diagnostics(self.result, self.data.sources()))
        return out


def search_demonstrations(policy: Any, n: int, settings: RolloutSettings, seed: int, runner: Runner | None,
                          key: Sequence[str], meta: dict | None = None, set_meta: dict | None = None,
                          replay_seed: int = 0) -> DemoSet:
    """``n`` searches of ``policy`` recorded as demonstrations with beliefs (goal: the socket's edge).

    Search ``i`` is the task ``(*key, f"{i:04d}")`` from a true start drawn over the start region (prior
    uniform over it), run on ``runner``'s workers or cluster without its store (recordings are arrays).
    Demonstration ``i`` carries ``meta`` plus its socket, trial ``i``, success and socket position;
    its beliefs are replayed by :func:`~pbdpomdp.studies.common.search.search_filter` under
    ``settings``' belief model, demonstration ``i`` seeded from ``SeedSequence(replay_seed)``'s i-th child.
    """
    condition = Condition("start-region", None)
    tasks = [Task((*key, f"{i:04d}"), search_rollout,
                  {"policy": policy, "settings": settings, "record": True, "condition": condition})
             for i in range(n)]
    plain = Runner(workers=runner.workers, scheduler=runner.scheduler) if runner else Runner()
    demos = []
    for index, (_, result) in enumerate(plain.run(tasks, seed).items()):
        r = result["recording"]
        last = len(r["time"]) - 1
        reached = bool(result["success"])
        demos.append(Demonstration(
            time=r["time"], velocity=r["velocity"], angular_velocity=r["angular_velocity"], wrench=r["wrench"],
            feature=r["feature"].astype(int), belief=None, true_position=r["true_position"],
            meta={**(meta or {}), "socket": settings.socket, "trial": index, "success": reached,
                  "socket_position": [0.0, *condition.socket_position]},
            edge_at=last if reached else None, connected_at=last if reached else None))
    pmf = search_filter(World.default(settings.socket), search_grid(settings.grid_resolution), belief_model(settings))
    return DemoSet(demos, meta=set_meta or {}).with_beliefs(pmf, seed=replay_seed, n_jobs=local_jobs(plain))


def _learn(demos: DemoSet, rng: np.random.Generator, config: RoundConfig, n_components: int | None,
           init=None) -> LearnResult:
    """Q-EM on ``demos`` with the studies' settings (K fixed to ``n_components`` unless None: BIC)."""
    learn_config = dataclasses.replace(study_learn_config(demos, config.weight_rescaling, config.em_samples),
                                       n_components=n_components)
    if init is not None and n_components is None:  # BIC: the previous K is a candidate, and starts warm
        k = int(init.n_components_)
        learn_config = dataclasses.replace(learn_config,
                                           bic_candidates=tuple(sorted({*learn_config.bic_candidates, k})))
    return learn_policy(demos, "qem", rng=rng, config=learn_config, init=init)


def _learn_rng(seed: int, prefix: Sequence[str], index: int) -> np.random.Generator:
    return np.random.default_rng(seed_sequence(seed, (*prefix, f"round-{index}", "learn")))


def round_zero(demos: DemoSet, config: RoundConfig, seed: int, prefix: Sequence[str] = ("improve",),
               result: LearnResult | None = None) -> Round:
    """Round 0: the Q-EM of the original ``demos`` (K by BIC), or ``result`` if it is at hand (the
    studies' cached Q-EM of the same demonstrations)."""
    if result is None:
        result = _learn(demos, _learn_rng(seed, prefix, 0), config, None)
    return Round(0, result, RoundData(demos, keep_last=config.keep_last))


def collect_round(previous: Round, config: RoundConfig, seed: int, runner: Runner | None,
                  prefix: Sequence[str] = ("improve",)) -> tuple[DemoSet, RoundData]:
    """Round ``previous.index + 1``'s searches by ``previous``'s policy, and the data set with them."""
    index = previous.index + 1
    key = (*prefix, f"round-{index}")
    replay_seed = int(seed_sequence(seed, (*key, "replay")).generate_state(1)[0])
    searches = search_demonstrations(previous.policy, config.searches, config.settings, seed, runner, key,
                                     meta={"source": f"round {index}"}, set_meta={"source": f"round {index}"},
                                     replay_seed=replay_seed)
    return searches, previous.data.add(index, searches)


def refit_round(index: int, model: GaussianMixture, searches: DemoSet, data: RoundData, config: RoundConfig,
                seed: int, prefix: Sequence[str] = ("improve",)) -> Round:
    """Round ``index``: Q-EM on ``data`` (with ``searches``, that round's) warm-started from ``model``, the
    previous round's mixture (the arguments are what the refit needs: cheap to send to a worker)."""
    result = _learn(data.training(), _learn_rng(seed, prefix, index), config,
                    None if config.choose_k else int(model.n_components_), init=model)
    return Round(index, result, data, searches)


def improve_round(previous: Round, config: RoundConfig, seed: int, runner: Runner | None,
                  prefix: Sequence[str] = ("improve",)) -> Round:
    """One round from ``previous``: its policy's searches, the data set, the warm-started refit."""
    searches, data = collect_round(previous, config, seed, runner, prefix)
    return refit_round(previous.index + 1, previous.policy.model, searches, data, config, seed, prefix)


def run_rounds(demos: DemoSet, rounds: int, config: RoundConfig, seed: int, runner: Runner | None = None,
               prefix: Sequence[str] = ("improve",), first: LearnResult | None = None,
               on_round: Callable[[Round], None] | None = None) -> list[Round]:
    """Round 0 (:func:`round_zero`) and ``rounds`` improvement rounds; every round, in order.

    ``on_round`` is called with each round as it is done (the CLI saves its policy there)."""
    if isinstance(rounds, bool) or not isinstance(rounds, int) or rounds < 0:
        raise ValueError(f"rounds must be an int >= 0, got {rounds!r}")
    done = [round_zero(demos, config, seed, prefix, first)]
    if on_round:
        on_round(done[-1])
    for _ in range(rounds):
        done.append(improve_round(done[-1], config, seed, runner, prefix))
        if on_round:
            on_round(done[-1])
    return done


def _quantiles(values: np.ndarray) -> dict[str, float]:
    q = np.percentile(values, QUANTILES)
    return {**{f"q{p}": float(v) for p, v in zip(QUANTILES, q)}, "mean": float(np.mean(values))}


def diagnostics(result: LearnResult, sources: Sequence[str]) -> dict[str, Any]:
    """How the critic sees the round's data (the honest limits of on-policy rounds).

    ``value``: quantiles of V(b_t) over every transition, and the mean value of each source's first
    beliefs (the starts); ``td``: quantiles of the TD errors; ``weights``: the mean Q-EM weight of each
    source's policy samples (1/2 everywhere: no preference; rank weights are uniform overall).
    ``sources`` names the source of each demonstration learned from (:meth:`RoundData.sources`)."""
    critic, data = result.critic, result.data
    if critic is None:
        return {}
    episode_source = np.array([sources[i] for i in data.demonstration])
    transition_source = episode_source[data.transitions.episode]
    first = np.r_[True, data.transitions.episode[1:] != data.transitions.episode[:-1]]
    sample_source = transition_source[data.sample_transition]
    names = list(dict.fromkeys(episode_source))
    values = np.asarray(critic.values_)
    return {
        "value": {**_quantiles(values),
                  "start_mean": {s: float(values[first & (transition_source == s)].mean()) for s in names}},
        "td": _quantiles(critic.td_errors()),
        "weights": {s: {"mean": float(result.weights[sample_source == s].mean()),
                        "samples": int(np.count_nonzero(sample_source == s))}
                    for s in names if np.any(sample_source == s)},
    }
