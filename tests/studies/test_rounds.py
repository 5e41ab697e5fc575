"""Improvement rounds: the data bookkeeping (sizes, keep_last), seeds per round and search, determinism
on 1 and 2 workers, the study's stop rule and findings, and `pbdpomdp improve`'s bad input. The
original demonstrations are synthetic (tests/policy/test_rounds.py) and the searches short."""
import dataclasses
import json

import numpy as np
import pytest

from pbdpomdp.cli import main
from pbdpomdp.io.dataset import DemoSet
from pbdpomdp.studies import registry, rounds as study
from pbdpomdp.studies.common.runner import Runner
from pbdpomdp.studies.common.search import RolloutSettings
from pbdpomdp.studies.common.stats import Finding
from pbdpomdp.studies.improve import RoundConfig, RoundData, collect_round, round_zero, run_rounds
from tests.policy.test_rounds import synthetic_demos

SHORT = RolloutSettings(max_steps=150, min_speed=0.05, max_speed=0.1)
CONFIG = RoundConfig(searches=3, settings=SHORT, em_samples=500)


@pytest.fixture(scope="module")
def original():
    return synthetic_demos(6)


@pytest.fixture(scope="module")
def chain(original):
    return run_rounds(original, 2, CONFIG, 7, Runner(workers=1))


def test_the_data_set_grows_by_each_rounds_searches_and_keep_last_drops_the_oldest(original):
    extra = [synthetic_demos(3, seed=s) for s in (1, 2, 3)]
    data = RoundData(original)
    kept = RoundData(original, keep_last=2)
    for index, searches in enumerate(extra, 1):
        data, kept = data.add(index, searches), kept.add(index, searches)
    assert data.sizes()["demonstrations"] == 6 + 9 and data.sizes()["rounds_kept"] == [1, 2, 3]
    assert kept.sizes()["demonstrations"] == 6 + 6 and kept.sizes()["rounds_kept"] == [2, 3]
    assert kept.sizes()["samples"] == original.total_samples + extra[1].total_samples + extra[2].total_samples
    training = kept.training()
    assert len(training) == 12 and training[0] == original[0] and training[6] == extra[1][0]
    assert kept.sources() == ["original"] * 6 + ["round 2"] * 3 + ["round 3"] * 3


def test_each_round_adds_its_searches_and_refits_warm(chain, original):
    assert [r.index for r in chain] == [0, 1, 2]
    assert [len(r.data.training()) for r in chain] == [6, 9, 12]
    for previous, current in zip(chain, chain[1:]):
        assert len(current.searches) == CONFIG.searches
        assert current.policy.model.n_components_ == previous.policy.model.n_components_  # K kept without BIC
        assert current.policy.metadata["em"]["warm_start"]
        searches = current.searches
        assert all(d.belief is not None and d.belief.shape == (len(d), 4) for d in searches)
        assert all(d.meta["source"] == f"round {current.index}" for d in searches)
        assert all((d.connected_at is not None) == d.meta["success"] for d in searches)
    summary = chain[2].summary()
    assert summary["data"]["demonstrations"] == 12 and summary["searches"]["n"] == 3
    assert set(summary["weights"]) <= {"original", "round 1", "round 2"} and "original" in summary["weights"]
    assert summary["value"]["q5"] <= summary["value"]["q50"] <= summary["value"]["q95"]


def test_every_round_and_search_has_its_own_seed(chain):
    starts = [tuple(d.true_position[0]) for r in chain[1:] for d in r.searches]
    assert len(set(starts)) == len(starts) == 6  # the true starts are drawn from each task's own generator
    # The same round from the same policy and seed is the same searches; another seed, others.
    again, _ = collect_round(chain[0], CONFIG, 7, Runner(workers=1))
    other, _ = collect_round(chain[0], CONFIG, 8, Runner(workers=1))
    assert again == chain[1].searches and other != chain[1].searches


def test_rounds_are_the_same_on_one_and_two_workers(chain, original):
    two = run_rounds(original, 2, CONFIG, 7, Runner(workers=2))
    for a, b in zip(chain, two):
        assert a.searches == b.searches
        np.testing.assert_array_equal(a.policy.model.means_, b.policy.model.means_)
        np.testing.assert_array_equal(a.policy.model.covariances_, b.policy.model.covariances_)


def test_round_config_and_study_config_refuse_bad_counts():
    with pytest.raises(ValueError, match="searches"):
        RoundConfig(searches=0)
    with pytest.raises(ValueError, match="keep_last"):
        RoundConfig(keep_last=0)
    with pytest.raises(ValueError, match="rounds"):
        study.Config(rounds=0)
    entry = registry.get("rounds")
    assert "rounds" in registry.names() and "rounds" not in registry.all_names()
    quick, full = entry.quick_config(), entry.config_class()
    assert (full.rounds, full.searches, full.runs, full.grid_runs) == (5, 25, 25, 150)
    assert quick.rounds < full.rounds and quick.searches < full.searches
    assert full.scaled(0.2).searches == 5 and full.scaled(0.2).rounds == 5


def _finding(p, verdict="reproduced"):
    return Finding("rounds", "c", "s", verdict, p, "d")


def test_holm_over_the_rounds_adjusts_the_p_values_and_the_verdicts():
    out = study.holm_findings([_finding(0.01), _finding(0.04), _finding(0.3, "not reproduced")])
    assert [f.p_value for f in out] == pytest.approx([0.03, 0.08, 0.3])
    assert [f.verdict for f in out] == ["reproduced", "partly", "not reproduced"]


def _record(distance, success):
    return {"distance": distance, "success": success}


def test_the_stop_test_flags_a_round_that_travels_more():
    short = [_record(0.5 + 0.01 * i, True) for i in range(20)]
    long = [_record(1.5 + 0.01 * i, i % 2 == 0) for i in range(20)]
    assert study.stop_test(short, long) < 0.001  # worse: stop
    assert study.stop_test(long, short) > 0.999
    assert study.stop_test(short, short) == pytest.approx(0.5, abs=0.1)


def test_the_study_applies_the_stop_rule(monkeypatch, tmp_path, original, chain):
    config = dataclasses.replace(study.Config.quick(), settings=SHORT, rounds=3, searches=2, runs=1, grid_runs=2,
                                 em_samples=500)
    rc = config.round_config()
    first = {name: round_zero(original, rc, 0, ("rounds", name), chain[0].result) for name in study.CHAINS}
    monkeypatch.setattr(study, "_first_rounds", lambda config, runner: dict(first))
    calls = []

    def stop_on_teachers_round_two(previous, current):
        calls.append(1)
        return 0.01 if len(calls) == 3 else 0.5  # round 2 of the first chain (Teachers) is "worse"

    monkeypatch.setattr(study, "stop_test", stop_on_teachers_round_two)
    results = study.run(config, Runner(workers=1))
    assert [r.index for r in results.history["Teachers"]] == [0, 1, 2]
    assert [r.index for r in results.history["Q-Greedy"]] == [0, 1, 2, 3]
    stops = results.extra["stop_rule"]
    assert stops["Teachers"]["stopped_after"] == 2 and stops["Teachers"]["kept"] == 1
    assert stops["Q-Greedy"]["stopped_after"] is None and stops["Q-Greedy"]["kept"] == 3
    claims = [f.claim for f in results.findings]
    assert "Teachers, Grid: round 2 travels less than round 1" in claims
    assert not any(c.startswith("Teachers") and "round 3" in c for c in claims)
    fixes = {f.claim: f for f in results.findings if "fix it" in f.claim}
    assert len(fixes) == 4 and all("(the kept round travels less than round 0)" in c for c in fixes)
    assert "r1 " in fixes["Teachers, Left: the rounds fix it (the kept round travels less than round 0)"].detail
    assert "r3 " in fixes["Q-Greedy, Right: the rounds fix it (the kept round travels less than round 0)"].detail
    assert set(results.grouped) == {"Center", "Left", "Right", "Grid"}
    assert len(results.grouped["Grid"]["Q-Greedy r3"]) == 2 and len(results.grouped["Left"]["Teachers r2"]) == 1
    results.save(tmp_path)
    assert sorted(p.name for p in (tmp_path / "policies").iterdir()) == [
        *(f"q-greedy-r{i}.npz" for i in range(4)), *(f"teachers-r{i}.npz" for i in range(3))]
    assert all((tmp_path / "figures" / name).stat().st_size > 10_000 for name in ("rounds_progress.png", "rounds_critic.png"))
    report = (tmp_path / "report.md").read_text()
    assert "stopped after round 2" in report and "Teachers | 2 |" in report


def test_the_study_saves_every_rounds_policy(tmp_path, chain):
    results = study.RoundsResults("rounds", study.TITLE, study.Config.quick(), {}, [], history={"Teachers": chain})
    results.figure_makers, results.sections = [], []
    results.summary_markdown = lambda: ""
    written = results.save(tmp_path)
    from pbdpomdp.policy.control import GMMPolicy

    for r in chain:
        loaded = GMMPolicy.load(tmp_path / "policies" / f"teachers-r{r.index}.npz")
        np.testing.assert_array_equal(loaded.model.means_, r.policy.model.means_)
        assert loaded.metadata["round"] == r.index and loaded.metadata["chain"] == "Teachers"
    summaries = json.loads((tmp_path / "rounds.json").read_text())["summaries"]["Teachers"]
    assert [s["round"] for s in summaries] == [0, 1, 2] and tmp_path / "report.md" in written


def _improve(*args):
    return main(["improve", *map(str, args)])


def test_improve_writes_each_rounds_policy_and_a_summary(tmp_path, original, capsys):
    data = original.save(tmp_path / "data.npz")
    out = tmp_path / "out"
    assert _improve(data, "--rounds", 1, "--searches", 2, "--out", out, "--seed", 3) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert [d["round"] for d in summary["done"]] == [0, 1] and summary["searches"] == 2
    assert {p.name for p in out.iterdir()} == {"round-0.npz", "round-1.npz", "summary.json"}
    assert "round 1: K=" in capsys.readouterr().out


@pytest.mark.parametrize("args, message", [
    (["--rounds", "0", "--searches", "1"], "--rounds must be an integer >= 1"),
    (["--rounds", "1", "--searches", "0"], "--searches must be an integer >= 1"),
    (["--rounds", "1", "--searches", "1", "--keep-last", "0"], "--keep-last must be an integer >= 1"),
    (["--rounds", "1", "--searches", "1", "--workers", "999"], "--workers must be between"),
])
def test_improve_refuses_bad_flags_in_one_line(tmp_path, original, capsys, args, message):
    data = original.save(tmp_path / "data.npz")
    assert main(["improve", str(data), "--out", str(tmp_path / "out"), *args]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1 and not (tmp_path / "out").exists()


def test_improve_refuses_bad_data_in_one_line(tmp_path, original, capsys):
    no_beliefs = DemoSet([d.replace(belief=None) for d in original]).save(tmp_path / "raw.npz")
    text = tmp_path / "notes.npz"
    text.write_text("not a DemoSet")
    for data, message in ((tmp_path / "missing.npz", "is not a file"), (no_beliefs, "has no beliefs"),
                          (text, "not a readable DemoSet")):
        assert _improve(data, "--rounds", 1, "--searches", 1, "--out", tmp_path / "out") == 2
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1 and "Traceback" not in err
        assert not (tmp_path / "out").exists()
    done = tmp_path / "done"
    done.mkdir()
    (done / "summary.json").write_text("{}")
    assert _improve(tmp_path / "raw.npz", "--rounds", 1, "--searches", 1, "--out", done) == 2
    assert "pass --overwrite" in capsys.readouterr().err
