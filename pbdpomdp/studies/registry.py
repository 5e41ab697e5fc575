"""The registry of the thesis's studies: which exist, in which order ``pbdpomdp study all`` runs them,
and where each one's code is.

Every study module follows one contract, which the CLI (:mod:`pbdpomdp.cli.study`) relies on:

* ``Config`` — a frozen dataclass with the thesis's run counts by default, ``Config.quick()`` for a
  small smoke run and ``config.scaled(factor)`` for every run count times ``factor`` (at least 1);
* ``run(config, runner=None) -> results`` (``runner``, a :class:`~pbdpomdp.studies.common.runner.Runner`,
  is optional in the signature: toy2d has no rollouts to distribute);
* ``results.save(out_dir[, n_jobs]) -> list of paths written`` (results.json, figures, report.md) and
  ``results.findings``, the thesis's claims with their verdicts;
* ``TITLE`` — the title of its report.

``study NAME --seeds N`` (:mod:`pbdpomdp.studies.common.replicates`) runs the study at N root seeds
and matches the findings across them by (study, claim): a claim's text must not depend on the seed
(the data study says "the worst teacher"; which teacher that is goes into the finding's detail).

The modules are imported only when a study is asked for (:attr:`Study.module`), so listing the
studies (``pbdpomdp study --help``) costs no import of numba kernels or MuJoCo.
"""
from __future__ import annotations

import dataclasses
import importlib
import math
from collections.abc import Callable
from dataclasses import dataclass
from types import ModuleType
from typing import Any


@dataclass(frozen=True)
class Study:
    """One registered study: its CLI name and the module that implements it."""

    name: str
    module_name: str
    in_all: bool = True  # run by ``study all``

    @property
    def module(self) -> ModuleType:
        """The study's module (imported on first use)."""
        return importlib.import_module(self.module_name)

    @property
    def config_class(self) -> type:
        """The study's ``Config`` class."""
        return self.module.Config

    @property
    def run(self) -> Callable[..., Any]:
        """The study's ``run(config, runner=None)``."""
        return self.module.run

    @property
    def title(self) -> str:
        """The title of the study's report."""
        return self.module.TITLE

    def quick_config(self) -> Any:
        """The smoke-run config, ``Config.quick()``."""
        return self.config_class.quick()

    def config(self, quick: bool = False, runs: float | None = None, seed: int | None = None) -> Any:
        """The study's config: quick or the thesis's default, every run count scaled by ``runs`` and its
        root seed replaced by ``seed`` if given (the teachers' protocol, learning and rollouts are all
        seeded from it)."""
        config = self.quick_config() if quick else self.config_class()
        if seed is not None:
            if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
                raise ValueError(f"--seed must be a non-negative integer, got {seed!r}")
            config = dataclasses.replace(config, seed=seed)
        if runs is not None:
            if not (math.isfinite(runs) and runs > 0):
                raise ValueError(f"--runs must be positive and finite, got {runs}")
            if not hasattr(config, "scaled"):
                raise ValueError(f"study {self.name} has no run counts to scale")
            config = config.scaled(runs)
        return config


#: The studies in the order ``study all`` runs them: exp1 runs the teachers' socket-A trials, which
#: the teachers study then reports on, simulating only the socket-B ones (and the later studies reuse them).
STUDIES: tuple[Study, ...] = (
    Study("exp1", "pbdpomdp.studies.exp1"),
    Study("teachers", "pbdpomdp.studies.teachers"),
    Study("toy2d", "pbdpomdp.studies.toy2d"),
    Study("exp2", "pbdpomdp.studies.exp2"),
    Study("exp3", "pbdpomdp.studies.exp3"),
    Study("data", "pbdpomdp.studies.data"),
    Study("generalisation", "pbdpomdp.studies.generalisation"),
    Study("connection", "pbdpomdp.studies.connection"),
    # Experiment 1 in twelve cells of modelling choices (~15 min): run on its own, not by ``study all``.
    Study("ablation", "pbdpomdp.studies.ablation", in_all=False),
    # Q-EM improvement rounds from the policies' own searches (~15 min): on its own, not by ``study all``.
    Study("rounds", "pbdpomdp.studies.rounds", in_all=False),
)


def names() -> tuple[str, ...]:
    """The registered studies' names (those of ``study all`` first, in its order)."""
    return tuple(study.name for study in STUDIES)


def all_names() -> tuple[str, ...]:
    """The studies ``study all`` runs, in its order."""
    return tuple(study.name for study in STUDIES if study.in_all)


def get(name: str) -> Study:
    """The registered study called ``name``; a ValueError naming the choices if there is none."""
    for study in STUDIES:
        if study.name == name:
            return study
    raise ValueError(f"unknown study {name!r}; choose from {sorted(names())} or 'all'")
