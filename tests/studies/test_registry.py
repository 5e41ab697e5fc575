"""Tests of pbdpomdp.studies.registry: every registered study has what `pbdpomdp study` needs, and
the CLI offers exactly the registered studies."""
from __future__ import annotations

import inspect
import typing

import pytest

from pbdpomdp.studies import registry


def test_names_are_unique_and_in_the_order_study_all_runs_them():
    names = registry.names()
    assert len(set(names)) == len(names) == len(registry.STUDIES)
    # exp1 simulates the teachers' protocol that the teachers study then reports on.
    assert names.index("exp1") < names.index("teachers")
    assert set(names) == {"exp1", "exp2", "exp3", "data", "generalisation", "teachers", "toy2d", "connection",
                          "ablation", "rounds"}
    # `study all` runs every study but the ablation (a study of our modelling choices, not the thesis's)
    # and the improvement rounds (the thesis's next step, ~15 min).
    assert registry.all_names() == tuple(n for n in names if n not in ("ablation", "rounds"))


@pytest.mark.parametrize("name", registry.names())
def test_every_study_has_what_the_cli_needs(name):
    study = registry.get(name)
    assert study.name == name and study.module.__name__ == study.module_name
    assert getattr(study.module, "STUDY", name) == name  # the name its rollout keys and results use
    assert isinstance(study.title, str) and study.title.strip()
    default, quick = study.config_class(), study.quick_config()
    assert type(default) is type(quick) is study.config_class
    assert default != quick  # a smoke run is smaller than the thesis's
    assert type(study.config(runs=0.5)) is study.config_class  # --runs scales its run counts
    assert study.config(quick=True) == quick
    parameters = list(inspect.signature(study.run).parameters)
    assert parameters[0] == "config"
    results_type = typing.get_type_hints(study.run)["return"]
    assert callable(getattr(results_type, "save", None))
    assert "findings" in {*vars(results_type), *getattr(results_type, "__dataclass_fields__", {})}


def test_run_counts_must_be_positive():
    with pytest.raises(ValueError, match="--runs must be positive"):
        registry.get("toy2d").config(runs=0)


def test_an_unknown_study_is_a_value_error_naming_the_choices():
    with pytest.raises(ValueError, match="unknown study 'nonsense'; choose from .*'exp1'"):
        registry.get("nonsense")


def test_study_help_lists_exactly_the_registered_studies(capsys):
    from pbdpomdp.cli import main

    with pytest.raises(SystemExit) as exit_:
        main(["study", "--help"])
    assert exit_.value.code == 0
    usage = capsys.readouterr().out
    choices = usage[usage.index("{") + 1:usage.index("}")].split(",")
    assert choices == sorted(registry.names()) + ["all"]
