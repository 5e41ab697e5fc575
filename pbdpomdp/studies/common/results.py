"""Configs and results shared by the search-phase studies: distance tables, pairwise tests, saving.

A study's results hold, per condition and policy, the rollouts' distances to the socket's edge; the
summary gives the median, interquartile range and success rate within the step budget, and the
pairwise two-sided Mann-Whitney U tests with Holm's correction within each condition
(:mod:`pbdpomdp.studies.common.stats`). ``save`` writes results.json, the figures and report.md atomically.
"""
from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pbdpomdp import __version__
from pbdpomdp._atomic import make_dirs, write_text
from pbdpomdp.studies.common.provenance import collect
from pbdpomdp.studies.common.report import markdown_table, write_report
from pbdpomdp.studies.common.search import EM_SAMPLES, RolloutSettings, distances
from pbdpomdp.studies.common.stats import Finding, pairwise, summarise

__all__ = ["SearchStudyConfig", "SearchResults", "distance_table", "pairwise_table", "json_default"]


def json_default(value: Any) -> Any:
    """JSON encoder for numpy values and dataclasses."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if dataclasses.is_dataclass(value):
        return dataclasses.asdict(value)
    raise TypeError(f"cannot encode {type(value).__name__}")


@dataclass(frozen=True)
class SearchStudyConfig:
    """Run counts, seeds and rollout settings of a search-phase study.

    Attributes
    ----------
    seed : int
        Root seed of the study (teachers, learning, every rollout).
    runs : int
        Searches per policy and condition (25 in the thesis).
    trials_per_socket : int
        Teachers' trials per socket for the demonstrations (15 in the thesis).
    settings : RolloutSettings
    weight_rescaling : {"rank", "linear"}
        How the Q-EM policies turn TD errors into weights
        (:func:`pbdpomdp.studies.common.search.study_learn_config`; "linear" is the chapter's map).
    em_samples : int
        About how many policy samples EM fits the mixtures on (30,000; a quick run: 5,000).
    """

    seed: int = 0
    runs: int = 25
    trials_per_socket: int = 15
    settings: RolloutSettings = field(default_factory=RolloutSettings)
    weight_rescaling: str = "rank"
    em_samples: int = EM_SAMPLES

    def __post_init__(self) -> None:
        if not (isinstance(self.seed, int) and self.seed >= 0):
            raise ValueError(f"seed must be a non-negative int, got {self.seed!r}")
        if not (isinstance(self.runs, int) and self.runs >= 1):
            raise ValueError(f"runs must be an int >= 1, got {self.runs!r}")
        if not (isinstance(self.trials_per_socket, int) and 1 <= self.trials_per_socket <= 1000):
            raise ValueError(f"trials_per_socket must be an int in 1..1000, got {self.trials_per_socket!r}")
        if not isinstance(self.settings, RolloutSettings):
            raise ValueError("settings must be a RolloutSettings")
        if self.weight_rescaling not in ("rank", "linear"):
            raise ValueError(f"weight_rescaling must be 'rank' or 'linear', got {self.weight_rescaling!r}")
        if not (isinstance(self.em_samples, int) and self.em_samples >= 100):
            raise ValueError(f"em_samples must be an int >= 100, got {self.em_samples!r}")

    @classmethod
    def quick(cls):
        """A smoke run: few teachers' trials, few searches, short budgets."""
        return cls(runs=2, trials_per_socket=2, settings=RolloutSettings(max_steps=2500), em_samples=5_000)

    def scaled(self, factor: float):
        """The same study with every run count scaled by ``factor`` (at least 1)."""
        return dataclasses.replace(self, runs=max(1, int(round(self.runs * factor))))

    def to_json(self) -> dict:
        return json.loads(json.dumps(dataclasses.asdict(self), default=json_default))


def distance_table(grouped: dict[str, dict[str, list[dict]]]) -> list[dict]:
    """Rows (condition, policy, n, median, IQR, success rate) of grouped rollout results."""
    rows = []
    for condition, by_policy in grouped.items():
        for policy, records in by_policy.items():
            s = summarise(distances(records), np.array([r["success"] for r in records]))
            rows.append({"condition": condition, "policy": policy, "n": s["n"], "median": s["median"],
                         "q1": s["q1"], "q3": s["q3"], "iqr": s["iqr"], "success": s["success_rate"]})
    return rows


def pairwise_table(grouped: dict[str, dict[str, list[dict]]]) -> list[dict]:
    """Pairwise Mann-Whitney rows (Holm within each condition)."""
    rows = []
    for condition, by_policy in grouped.items():
        for row in pairwise({p: distances(r) for p, r in by_policy.items() if len(r) > 0}):
            rows.append({"condition": condition, **row})
    return rows


@dataclass
class SearchResults:
    """Results of a search-phase study (see the module docstring)."""

    study: str
    title: str
    config: SearchStudyConfig
    grouped: dict[str, dict[str, list[dict]]]
    findings: list[Finding]
    sections: list[tuple[str, str]] = field(default_factory=list)
    figure_makers: list[tuple[str, str, Callable[[Path], Path]]] = field(default_factory=list)
    extra: dict = field(default_factory=dict)

    def table(self) -> list[dict]:
        return distance_table(self.grouped)

    def to_json(self) -> dict:
        return {
            "study": self.study, "version": __version__, "config": self.config.to_json(),
            "distances": self.table(), "pairwise": pairwise_table(self.grouped),
            "findings": [f.to_json() for f in self.findings],
            "rollouts": {c: {p: [{k: v for k, v in r.items() if k != "path"} for r in rs]
                             for p, rs in by_policy.items()} for c, by_policy in self.grouped.items()},
            **self.extra,
        }

    def summary_markdown(self) -> str:
        formats = {"median": ".3f", "iqr": ".3f", "success": ".0%"}
        text = markdown_table(self.table(), ["condition", "policy", "n", "median", "iqr", "success"], formats)
        pairs = markdown_table(pairwise_table(self.grouped), ["condition", "a", "b", "median_a", "median_b", "p", "p_holm"],
                               {"median_a": ".3f", "median_b": ".3f", "p": ".3g", "p_holm": ".3g"})
        return ("Distance travelled until the socket's edge [m] (median, interquartile range, success within "
                f"the budget of {self.config.settings.max_steps} steps):\n\n{text}\n\n"
                f"Pairwise two-sided Mann-Whitney U, Holm-corrected within each condition:\n\n{pairs}\n")

    def save(self, out_dir: Path, n_jobs: int = 1, provenance: dict | None = None) -> list[Path]:
        """Write results.json, the figures and report.md into ``out_dir``; returns the files written.

        ``n_jobs`` > 1 renders the figures in that many joblib processes (the same PNG files: each
        figure is drawn from the same data by the same code, only elsewhere). ``provenance``
        (:func:`~pbdpomdp.studies.common.provenance.collect`, default this process's) goes into
        results.json and the report.
        """
        provenance = provenance if provenance is not None else collect()
        if not (isinstance(n_jobs, (int, np.integer)) and not isinstance(n_jobs, bool) and n_jobs >= 1):
            raise ValueError(f"n_jobs must be a positive int, got {n_jobs!r}")
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        written = [write_text(out_dir / "results.json", json.dumps({**self.to_json(), "provenance": provenance},
                                                                   indent=1, default=json_default), root=out_dir)]
        if self.figure_makers:
            make_dirs(out_dir / "figures", root=out_dir)  # a symlinked figures/ is refused, not followed
        targets = [out_dir / "figures" / name for _, name, _ in self.figure_makers]
        makers = [make for _, _, make in self.figure_makers]
        if n_jobs > 1 and len(makers) > 1:
            from joblib import Parallel, delayed

            # Each figure is one single-threaded matplotlib drawing of a few seconds: on their own
            # they leave the other cores idle between two studies' rollouts.
            paths = Parallel(n_jobs=min(n_jobs, len(makers)))(delayed(make)(t) for make, t in zip(makers, targets))
        else:
            paths = [make(t) for make, t in zip(makers, targets)]
        figures = [(caption, figure) for (caption, _, _), figure in zip(self.figure_makers, paths)]
        written.extend(paths)
        sections = [("Distances", self.summary_markdown()), *self.sections]
        written.append(write_report(out_dir, self.title, sections, figures, self.config.to_json(),
                                    self.config.seed, self.findings, provenance=provenance))
        return written
