"""The study runner: identical results whatever the workers (joblib, a real Dask LocalCluster),
atomic per-task files, resume after a kill, refusal of foreign stores and unreachable schedulers."""
import json
import subprocess
import sys
import time

import numpy as np
import pytest

from pbdpomdp.studies.common._selftest import noisy_sum
from pbdpomdp.studies.common.runner import Runner, StoreMismatch, Task, key_name, seed_sequence
from pbdpomdp.studies.common.stats import holm, pairwise, summarise


def tasks(n=12, sleep=0.0):
    return [Task(("selftest", "c", "p", str(i)), noisy_sum, {"n": 5, "sleep": sleep}) for i in range(n)]


def test_seed_depends_on_key_and_seed_only():
    a = seed_sequence(7, ("s", "c", "p", "1")).generate_state(4)
    assert np.array_equal(a, seed_sequence(7, ("s", "c", "p", "1")).generate_state(4))
    assert not np.array_equal(a, seed_sequence(7, ("s", "c", "p", "2")).generate_state(4))
    assert not np.array_equal(a, seed_sequence(8, ("s", "c", "p", "1")).generate_state(4))


def test_same_results_with_one_or_two_processes(tmp_path):
    one = Runner(workers=1).run(tasks(), seed=3)
    two = Runner(workers=2, store=tmp_path).run(tasks(), seed=3)
    assert one == two and len(one) == 12
    assert len(list(tmp_path.glob("selftest*.json"))) == 12


def test_same_results_on_a_dask_local_cluster():
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        on_cluster = Runner(scheduler=cluster.scheduler_address).run(tasks(), seed=3)
    assert on_cluster == Runner().run(tasks(), seed=3)


def test_unreachable_scheduler_is_a_clear_error():
    with pytest.raises(ValueError, match="cannot reach the Dask scheduler"):
        Runner(scheduler="tcp://127.0.0.1:9").run(tasks(2), seed=0)
    with pytest.raises(ValueError, match="scheduler"):
        Runner(scheduler="localhost:8786")


def test_store_of_another_config_or_version_is_refused(tmp_path):
    runner = Runner(store=tmp_path)
    runner.open_store("exp1", {"runs": 25})
    runner.open_store("exp1", {"runs": 25})  # same: fine
    with pytest.raises(StoreMismatch, match="another study or config"):
        runner.open_store("exp1", {"runs": 5})
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    manifest["version"] = "0.0.0"
    (tmp_path / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(StoreMismatch, match="made by pbdpomdp 0.0.0"):
        runner.open_store("exp1", {"runs": 25})


def test_half_written_result_is_never_read_back(tmp_path):
    runner = Runner(store=tmp_path)
    key = ("selftest", "c", "p", "0")
    (tmp_path / f"{key_name(key)}.json").write_text('{"key": ["selftest", "c", "p", "0"], "res')
    results = runner.run(tasks(1), seed=3)
    assert results == Runner().run(tasks(1), seed=3)


def test_killed_run_resumes_and_loses_nothing(tmp_path):
    script = (
        "import sys; from pathlib import Path\n"
        "from tests.studies.test_runner import tasks\n"
        "from pbdpomdp.studies.common.runner import Runner\n"
        "Runner(workers=1, store=Path(sys.argv[1])).run(tasks(40, sleep=0.05), seed=3)\n"
    )
    proc = subprocess.Popen([sys.executable, "-c", script, str(tmp_path)], cwd=str(__import__("pathlib").Path(__file__).parents[2]))
    deadline = time.time() + 60
    while len(list(tmp_path.glob("selftest*.json"))) < 5 and time.time() < deadline:
        time.sleep(0.02)
    proc.kill()
    proc.wait()
    finished = {p.name: p.read_text() for p in tmp_path.glob("selftest*.json")}
    assert 5 <= len(finished) < 40, "the run should have been killed part-way"
    resumed = Runner(workers=2, store=tmp_path).run(tasks(40, sleep=0.0), seed=3)
    assert resumed == Runner().run(tasks(40), seed=3)
    for name, text in finished.items():  # files written before the kill are kept as they were
        assert (tmp_path / name).read_text() == text


def test_statistics():
    s = summarise(np.array([1.0, 2.0, 3.0, 4.0]), np.array([1, 1, 0, 1]))
    assert s["median"] == 2.5 and s["iqr"] == pytest.approx(1.5) and s["success_rate"] == 0.75
    np.testing.assert_allclose(holm([0.01, 0.04, 0.03]), [0.03, 0.06, 0.06])
    rng = np.random.default_rng(0)
    rows = pairwise({"a": rng.normal(0, 1, 30), "b": rng.normal(3, 1, 30), "c": rng.normal(0, 1, 30)})
    by_pair = {(r["a"], r["b"]): r for r in rows}
    assert by_pair[("a", "b")]["p_holm"] < 1e-6 and by_pair[("a", "c")]["p_holm"] > 0.05


def test_findings_on_censored_distances_use_gehans_test():
    from pbdpomdp.studies.common.stats import directional_finding

    small, large = np.linspace(1.0, 1.2, 20), np.linspace(2.0, 2.2, 20)
    assert directional_finding("s", "a < b", "§", small, large, ("a", "b")).verdict == "reproduced"
    ok = np.ones(20, dtype=bool)
    assert directional_finding("s", "a < b", "§", small, large, ("a", "b"), success=(ok, ok)).verdict == "reproduced"
    # b mostly failed after travelling farther than any search of a: a is certainly shorter.
    mostly_failed = np.arange(20) < 5
    censored = directional_finding("s", "a < b", "§", small, large, ("a", "b"), success=(ok, mostly_failed))
    assert censored.verdict == "reproduced" and "Gehan" in censored.detail and "25%" in censored.detail
    # a failed every time, early: its smaller median is a lower bound and proves nothing.
    early_failures = directional_finding("s", "a < b", "§", np.full(20, 0.8), large, ("a", "b"),
                                         success=(~ok, ok))
    assert early_failures.verdict == "not reproduced" and early_failures.p_value == 0.5


def test_gehan_is_mann_whitney_without_censoring_and_refuses_bad_input():
    from scipy import stats as scipy_stats

    from pbdpomdp.studies.common.stats import gehan_less_than

    rng = np.random.default_rng(1)
    a, b = rng.normal(0.0, 1.0, 25), rng.normal(0.5, 1.0, 30)
    ones_a, ones_b = np.ones(25, dtype=bool), np.ones(30, dtype=bool)
    expected = scipy_stats.mannwhitneyu(a, b, alternative="less", method="asymptotic", use_continuity=False).pvalue
    assert gehan_less_than(a, ones_a, b, ones_b) == pytest.approx(expected, rel=1e-9)
    # By hand: a = [1, 1.5] reached the goal, b = [2 (failed there), 3]: Gehan scores [3, 1, -2, -2],
    # W = 4, Var = 2 * 2 / (4 * 3) * 18 = 6.
    p = gehan_less_than(np.array([1.0, 1.5]), np.array([True, True]), np.array([2.0, 3.0]), np.array([False, True]))
    assert p == pytest.approx(scipy_stats.norm.sf(4.0 / np.sqrt(6.0)))
    with pytest.raises(ValueError, match="observed flag"):
        gehan_less_than(a, ones_a[:3], b, ones_b)
    with pytest.raises(ValueError, match="finite"):
        gehan_less_than(np.array([np.nan]), np.ones(1, dtype=bool), b, ones_b)
