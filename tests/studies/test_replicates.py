"""`study --seeds N`: the findings over replicates (known answers on synthetic replicates), replicates
run through the CLI (the same for 1 and 2 workers, different between seeds, read back when finished),
and the provenance in every results file and report (resumed under other provenance: said so)."""
import json
import logging
import shutil
import subprocess

import numpy as np
import pytest
from scipy import stats

from pbdpomdp.cli import main
from pbdpomdp.cli.study import run_replicates
from pbdpomdp.studies import registry
from pbdpomdp.studies.common import provenance
from pbdpomdp.studies.common.replicates import (Replicate, aggregate, aggregate_markdown, combine_one_sided,
                                                replicate_seeds)
from pbdpomdp.studies.common.stats import Finding

CLAIM = "Center: Q-EM travels less than GMM"


def finding(verdict, p, effect=None, claim=CLAIM, one_sided=True):
    return Finding("exp1", claim, "§4.6.2", verdict, p, "", one_sided=one_sided, effect=effect)


# -- the aggregation, on synthetic replicates ---------------------------------------------------
def five_replicates():
    ps = [0.001, 0.85, 0.0004, 0.03, 0.2]
    verdicts = ["reproduced", "not reproduced", "reproduced", "reproduced", "partly"]
    effects = [-0.3, 0.1, -0.5, -0.2, -0.05]
    spread = [Finding("exp1", "Center: Greedy spreads more", "Fig. 4.14", "reproduced" if i % 2 else "not reproduced",
                      0.01, "Levene") for i in range(5)]  # two-sided: not combined
    return [Replicate(seed, (finding(v, p, e), spread[seed - 10]))
            for seed, v, p, e in zip(range(10, 15), verdicts, ps, effects)], ps


def test_three_of_five_reproduced_with_stouffers_combined_p_and_the_effects_spread():
    replicates, ps = five_replicates()
    qem, spread = aggregate(replicates[::-1])  # the order given does not matter: seed order
    assert qem.seeds == (10, 11, 12, 13, 14) and qem.p_values == tuple(ps)
    assert (qem.reproduced, qem.tested, qem.n) == (3, 5, 5)
    expected = stats.combine_pvalues(ps, method="stouffer").pvalue
    assert qem.combined_p == pytest.approx(expected, rel=1e-12)
    z = sum(stats.norm.isf(p) for p in ps) / np.sqrt(5)  # by hand too
    assert qem.combined_p == pytest.approx(stats.norm.sf(z), rel=1e-12)
    assert qem.effect == {"median": -0.2, "min": -0.5, "max": 0.1}
    assert (spread.reproduced, spread.combined_p, spread.effect) == (2, None, None)
    text = aggregate_markdown([qem, spread])
    assert "| 3 of 5 seeds |" in text and "| 2 of 5 seeds |" in text
    assert f"| {qem.combined_p:.2g} |" in text and "-0.200 (-0.500..+0.100)" in text
    assert "10: yes 0.001, 11: no 0.85" in text


def test_stouffer_does_not_let_one_tiny_p_outvote_four_contrary_seeds():
    ps = [1e-6, 0.9, 0.9, 0.9, 0.9]
    assert stats.combine_pvalues(ps, method="fisher").pvalue < 0.05  # Fisher would call it a finding
    assert combine_one_sided(ps) > 0.05


def test_a_p_of_exactly_zero_or_one_combines_to_a_number():
    assert 0.0 <= combine_one_sided([0.0, 1.0]) <= 1.0
    assert combine_one_sided([0.0, 0.0]) < 1e-20
    with pytest.raises(ValueError):
        combine_one_sided([1.5])


def test_a_finding_missing_in_a_seed_counts_as_not_tested_there():
    replicates = [Replicate(0, (finding("reproduced", 0.01),)), Replicate(1, ()),
                  Replicate(2, (finding("not tested", None),))]
    (only,) = aggregate(replicates)
    assert only.verdicts == ("reproduced", None, "not tested") and (only.reproduced, only.tested) == (1, 1)
    assert only.combined_p == pytest.approx(0.01)
    assert "1 of 3 seeds (tested in 1)" in aggregate_markdown([only])


def test_replicates_need_distinct_seeds_and_a_positive_count():
    with pytest.raises(ValueError, match="distinct"):
        aggregate([Replicate(0, ()), Replicate(0, ())])
    assert replicate_seeds(3, 4) == [3, 4, 5, 6]
    for n in (0, -1, 1.5, True):
        with pytest.raises(ValueError, match="--seeds"):
            replicate_seeds(0, n)


# -- provenance ---------------------------------------------------------------------------------
def test_provenance_has_its_keys_and_null_without_git_or_a_library(monkeypatch):
    record = provenance.collect()
    assert set(record) == {*provenance.KEYS, "resumed_from"}
    assert set(record["libraries"]) == set(provenance.LIBRARIES) and record["libraries"]["numpy"] == np.__version__
    assert record["numba_target"] and record["cpu"]

    def no_git(*args, **kwargs):
        raise FileNotFoundError("git")

    monkeypatch.setattr(subprocess, "run", no_git)
    assert provenance._git() == (None, None)
    assert provenance._version("no-such-distribution-pbdpomdp") is None


def test_differences_name_what_changed():
    now = provenance.collect()
    old = {**now, "commit": "0123456789abcdef", "cpu": "Other CPU",
           "libraries": {**now["libraries"], "numpy": "1.0"}}
    changed = provenance.differences(old, now)
    assert changed == {"commit": "0123456789abcdef", "numpy": "1.0", "cpu": "Other CPU"}
    assert provenance.describe(changed) == "commit 0123456789ab, numpy 1.0, CPU Other CPU"
    assert provenance.differences(now, now) == {}
    assert "not recorded" in provenance.describe(provenance.differences(None, now))


# -- replicates through the CLI -----------------------------------------------------------------
@pytest.fixture
def fake(monkeypatch):
    monkeypatch.setattr(registry, "STUDIES", registry.STUDIES + (registry.Study("fake", "tests.studies.fake_study"),))
    return "fake"


def run(fake, out, workers=1, seeds=3, seed=None):
    return run_replicates([fake], {fake: out}, seeds, quick=True, workers=workers, progress=False, seed=seed)


def strip(data):
    """results.json without what depends on the machine (provenance)."""
    data = {k: v for k, v in data.items() if k != "provenance"}
    if "replicates" in data:
        data["replicates"] = [{k: v for k, v in r.items() if k != "provenance"} for r in data["replicates"]]
    return data


def read(path):
    return json.loads(path.read_text())


def test_a_replicate_is_the_same_on_one_or_two_workers_and_seeds_really_differ(fake, tmp_path):
    run(fake, tmp_path / "one", workers=1)
    run(fake, tmp_path / "two", workers=2)
    for name in ("seed-0/results.json", "seed-2/results.json", "results.json"):
        assert strip(read(tmp_path / "one" / name)) == strip(read(tmp_path / "two" / name))
    tables = [[row["median"] for row in read(tmp_path / "one" / f"seed-{s}" / "results.json")["distances"]]
              for s in range(3)]
    assert len({tuple(t) for t in tables}) == 3  # three seeds, three draws
    data = read(tmp_path / "one" / "results.json")
    assert data["seeds"] == [0, 1, 2] and [r["folder"] for r in data["replicates"]] == ["seed-0", "seed-1", "seed-2"]
    (found,) = data["findings"]
    assert [r["seed"] for r in found["replicates"]] == [0, 1, 2] and found["n"] == 3
    report = (tmp_path / "one" / "report.md").read_text()
    assert f"| {found['reproduced']} of 3 seeds |" in report
    for path in (tmp_path / "one" / "results.json", tmp_path / "one" / "seed-1" / "results.json"):
        assert set(read(path)["provenance"]) == {*provenance.KEYS, "resumed_from"}
    assert "- CPU: " in (tmp_path / "one" / "seed-1" / "report.md").read_text() and "- commit: " in report


def test_the_root_seed_shifts_every_replicate(fake, tmp_path):
    run(fake, tmp_path / "a", seeds=2, seed=1)
    run(fake, tmp_path / "b", seeds=1, seed=2)
    assert sorted(p.name for p in (tmp_path / "a").glob("seed-*")) == ["seed-1", "seed-2"]
    assert strip(read(tmp_path / "a" / "seed-2" / "results.json")) == strip(read(tmp_path / "b" / "seed-2" / "results.json"))


def test_a_finished_seed_is_read_back_and_other_provenance_is_reported(fake, tmp_path, capsys, caplog):
    out = tmp_path / "out"
    run(fake, out, seeds=2)
    # seed 0: finished under another commit and CPU -> read back, said so
    path = out / "seed-0" / "results.json"
    data = read(path)
    data["provenance"] = {**data["provenance"], "commit": "feedfacecafe0000", "cpu": "Some Other CPU"}
    path.write_text(json.dumps(data))
    before = (out / "seed-0" / "report.md").stat().st_mtime_ns
    # seed 1: killed before its report, its rollouts written under another numba target -> resumed, said so
    (out / "seed-1" / "report.md").unlink()
    manifest = out / "seed-1" / "rollouts" / "manifest.json"
    stored = read(manifest)
    stored["provenance"] = [{**stored["provenance"][0], "numba_target": "pentium4"}]
    manifest.write_text(json.dumps(stored))
    with caplog.at_level(logging.WARNING):
        run(fake, out, seeds=2)
    assert (out / "seed-0" / "report.md").stat().st_mtime_ns == before  # not rerun
    err = capsys.readouterr().err
    assert "written under other provenance: commit feedfacecafe, CPU Some Other CPU" in err
    assert "resumed from results written under other provenance: numba target pentium4" in caplog.text
    report = (out / "report.md").read_text()
    assert "commit feedfacecafe, CPU Some Other CPU" in report and "numba target pentium4" in report
    assert "numba target pentium4" in (out / "seed-1" / "report.md").read_text()
    history = read(manifest)["provenance"]
    assert [h["numba_target"] for h in history] == ["pentium4", provenance.collect()["numba_target"]]


def test_a_finished_seed_of_another_config_is_refused(fake, tmp_path):
    run(fake, tmp_path, seeds=1)
    path = tmp_path / "seed-0" / "results.json"
    path.write_text(json.dumps({**read(path), "config": {"runs": 99}}))
    with pytest.raises(ValueError, match="another pbdpomdp version or config"):
        run(fake, tmp_path, seeds=1)


def test_cli_seeds_errors_are_one_line(tmp_path, capsys):
    assert main(["study", "exp1", "--seeds", "0", "--out", str(tmp_path / "x")]) == 2
    assert "--seeds must be a positive integer" in capsys.readouterr().err
    (tmp_path / "done").mkdir()
    (tmp_path / "done" / "report.md").write_text("# done\n")
    assert main(["study", "exp1", "--seeds", "2", "--out", str(tmp_path / "done")]) == 2
    assert "--overwrite" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_toy2d_seeds_on_the_command_line(tmp_path, capsys):
    out = tmp_path / "toy"
    assert main(["study", "toy2d", "--quick", "--seeds", "2", "--seed", "4", "--out", str(out)]) == 0
    data = read(out / "results.json")
    assert data["seeds"] == [4, 5] and {f["n"] for f in data["findings"]} == {2}
    lengths = [read(out / f"seed-{s}" / "summary.json")["qem"]["median_length"] for s in (4, 5)]
    assert lengths[0] != lengths[1]
    assert "provenance" in read(out / "seed-5" / "summary.json")
    shutil.rmtree(out / "seed-5")  # a lost seed is rerun, the finished one read back
    assert main(["study", "toy2d", "--quick", "--seeds", "2", "--seed", "4", "--out", str(out), "--overwrite"]) == 0
    assert read(out / "seed-5" / "summary.json")["qem"]["median_length"] == lengths[1]
    assert "toy2d seed 4: finished" in capsys.readouterr().err
