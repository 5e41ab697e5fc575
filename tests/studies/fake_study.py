"""A study of the registry's contract that costs nothing: two "policies" whose distances are gamma
draws (A's half of B's on average), run through the Runner, for the tests of ``study --seeds``."""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from pbdpomdp.studies.common.results import SearchResults, SearchStudyConfig
from pbdpomdp.studies.common.runner import Runner, Task
from pbdpomdp.studies.common.search import distances, group_results, successes
from pbdpomdp.studies.common.stats import directional_finding

STUDY = "fake"
TITLE = "A fake study"


@dataclass(frozen=True)
class Config(SearchStudyConfig):
    runs: int = 8

    @classmethod
    def quick(cls):
        return dataclasses.replace(super().quick(), runs=6)


def draw(params: dict, rng: np.random.Generator) -> dict:
    return {"distance": float(rng.gamma(2.0, params["scale"])), "success": bool(rng.random() < 0.8)}


def run(config: Config, runner: Runner | None = None) -> SearchResults:
    runner = runner or Runner()
    runner.open_store(STUDY, config.to_json())
    tasks = [Task((STUDY, "Center", policy, f"{i:04d}"), draw, {"scale": scale})
             for policy, scale in (("A", 0.5), ("B", 1.0)) for i in range(config.runs)]
    grouped = group_results(runner.run(tasks, config.seed))
    d = {p: distances(r) for p, r in grouped["Center"].items()}
    s = {p: successes(r) for p, r in grouped["Center"].items()}
    findings = [directional_finding(STUDY, "Center: A travels less than B", "test", d["A"], d["B"], ("A", "B"),
                                    success=(s["A"], s["B"]))]
    return SearchResults(STUDY, TITLE, config, grouped, findings)
