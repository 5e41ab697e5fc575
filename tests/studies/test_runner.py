"""The study runner: identical results whatever the workers (joblib, a real Dask LocalCluster),
atomic per-task files, resume after a kill, refusal of foreign stores and unreachable schedulers,
checksummed rollout files (an edited or foreign one is recomputed) and one run per folder (lock)."""
import json
import logging
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from pbdpomdp.studies.common._selftest import noisy_sum
from pbdpomdp.studies.common.runner import FolderInUse, Runner, StoreMismatch, Task, key_name, seed_sequence
from pbdpomdp.studies.common.store_lock import LOCK_NAME

ROOT = Path(__file__).parents[2]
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
    assert json.loads((tmp_path / LOCK_NAME).read_text())["pid"] == proc.pid  # its lock is left behind
    with Runner(workers=2, store=tmp_path) as runner:  # ... and taken over: the kernel dropped its flock
        resumed = runner.run(tasks(40, sleep=0.0), seed=3)
    assert resumed == Runner().run(tasks(40), seed=3)
    assert runner.summary.loaded == len(finished) and not runner.summary.rejected
    assert not (tmp_path / LOCK_NAME).exists()
    for name, text in finished.items():  # files written before the kill are kept as they were
        assert (tmp_path / name).read_text() == text


def rollout_file(store, i):
    return store / f"{key_name(('selftest', 'c', 'p', str(i)))}.json"


def test_edited_rollout_file_is_reported_and_recomputed(tmp_path, caplog):
    fresh = Runner().run(tasks(3), seed=3)
    Runner(store=tmp_path).run(tasks(3), seed=3)
    path = rollout_file(tmp_path, 1)
    record = json.loads(path.read_text())
    record["result"]["value"] += 1.0  # still valid JSON, same key: only the checksum tells
    path.write_text(json.dumps(record))
    runner = Runner(store=tmp_path)
    with caplog.at_level(logging.WARNING):
        assert runner.run(tasks(3), seed=3) == fresh
    assert runner.summary.rejected == {str(path): "its checksum does not match its content (edited?)"}
    assert (runner.summary.loaded, runner.summary.computed) == (2, 1)
    named = [r.getMessage() for r in caplog.records if str(path) in r.getMessage()]
    assert len(named) == 1 and "recomputing it" in named[0] and "\n" not in named[0]
    assert "1 replaced an untrusted rollout file" in caplog.records[-1].getMessage()
    assert json.loads(path.read_text())["result"] == fresh[("selftest", "c", "p", "1")]  # rewritten right
    assert Runner(store=tmp_path).run(tasks(3), seed=3) == fresh


def _truncated(store):
    text = rollout_file(store, 0).read_text()
    return text[: len(text) // 2]


@pytest.mark.parametrize("content, why", [
    (lambda store: "[]", "it holds an array, not a rollout record"),
    (_truncated, "it is not valid JSON (truncated?)"),
    (lambda store: b"\xff\xfe\x00garbage", "it is not valid JSON (truncated?)"),
    (lambda store: rollout_file(store, 1).read_text(), "it holds another task's result"),  # foreign
    (lambda store: json.dumps({k: v for k, v in json.loads(rollout_file(store, 0).read_text()).items()
                               if k in ("key", "result")}), "it has no checksum"),  # the old format
])
def test_untrusted_rollout_file_is_recomputed(tmp_path, content, why):
    fresh = Runner().run(tasks(2), seed=3)
    Runner(store=tmp_path).run(tasks(2), seed=3)
    bad = content(tmp_path)
    path = rollout_file(tmp_path, 0)
    path.write_bytes(bad) if isinstance(bad, bytes) else path.write_text(bad)
    runner = Runner(store=tmp_path)
    assert runner.run(tasks(2), seed=3) == fresh
    assert list(runner.summary.rejected) == [str(path)] and runner.summary.rejected[str(path)].startswith(why)
    assert runner.summary.computed == 1


def test_rollout_files_of_another_seed_or_config_are_not_reused(tmp_path):
    Runner(store=tmp_path).run(tasks(2), seed=3)
    runner = Runner(store=tmp_path)
    assert runner.run(tasks(2), seed=4) == Runner().run(tasks(2), seed=4)
    assert set(runner.summary.rejected.values()) == {"it was written for another study set-up or seed"}
    other = Runner(store=tmp_path / "other")  # a file copied in from another study's store
    other.open_store("exp1", {"runs": 5})
    other.run(tasks(1), seed=4)
    os.replace(rollout_file(tmp_path / "other", 0), rollout_file(tmp_path, 0))
    runner = Runner(store=tmp_path)
    runner.open_store("exp1", {"runs": 25})
    assert runner.run(tasks(1), seed=4) == Runner().run(tasks(1), seed=4)
    assert list(runner.summary.rejected.values()) == ["it was written for another study set-up or seed"]


def test_a_second_process_on_the_same_store_is_refused(tmp_path):
    script = (
        "import sys; from pathlib import Path\n"
        "from tests.studies.test_runner import tasks\n"
        "from pbdpomdp.studies.common.runner import Runner\n"
        "Runner(workers=1, store=Path(sys.argv[1])).run(tasks(30, sleep=0.05), seed=3)\n"
    )
    first = subprocess.Popen([sys.executable, "-c", script, str(tmp_path)], cwd=str(ROOT))
    deadline = time.time() + 60
    while not list(tmp_path.glob("selftest*.json")) and time.time() < deadline:
        time.sleep(0.02)
    second = Runner(workers=1, store=tmp_path)
    started = time.time()
    with pytest.raises(FolderInUse, match=rf"^{tmp_path} is in use by another pbdpomdp run \(pid {first.pid} "
                                          r"since [0-9-]+ [0-9:]+\); wait for it or choose another --out$"):
        second.run(tasks(30), seed=3)
    assert time.time() - started < 1.0 and second.summary.computed == 0  # refused at once, nothing run
    assert first.wait(timeout=60) == 0
    assert not (tmp_path / LOCK_NAME).exists()  # released on exit
    assert second.run(tasks(30), seed=3) == Runner().run(tasks(30), seed=3)
    assert second.summary.loaded == 30 and second.summary.computed == 0  # every task was done once


def test_a_study_into_a_folder_in_use_is_refused_by_the_cli_at_once(tmp_path, capsys):
    from pbdpomdp.cli import main

    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys; from pbdpomdp.studies.common.store_lock import FolderLock\n"
                               "lock = FolderLock(sys.argv[1]); print('held', flush=True); sys.stdin.read()",
         str(tmp_path)], cwd=str(ROOT), stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline() == "held\n"
        started = time.time()
        assert main(["study", "toy2d", "--quick", "--out", str(tmp_path)]) == 2
        assert time.time() - started < 5.0
        err = capsys.readouterr().err.strip().splitlines()
        assert err == [f"pbdpomdp study: error: {tmp_path} is in use by another pbdpomdp run (pid {holder.pid} "
                       f"since {json.loads((tmp_path / LOCK_NAME).read_text())['since']}); wait for it or choose "
                       "another --out"]
        assert [p.name for p in tmp_path.iterdir()] == [LOCK_NAME]  # nothing written
    finally:
        holder.communicate("")
    assert holder.returncode == 0 and not (tmp_path / LOCK_NAME).exists()


def test_a_stale_lock_is_taken_over_with_a_note(tmp_path, caplog):
    ended = subprocess.Popen(["true"])
    ended.wait()
    (tmp_path / LOCK_NAME).write_text(json.dumps({"pid": ended.pid, "since": "2024-01-02 03:04:05"}))
    with caplog.at_level(logging.WARNING), Runner(store=tmp_path) as runner:
        assert runner.run(tasks(2), seed=3) == Runner().run(tasks(2), seed=3)
        assert json.loads((tmp_path / LOCK_NAME).read_text())["pid"] == os.getpid()
        assert Runner(store=tmp_path).run(tasks(2), seed=3)  # a second runner in this process shares it
    notes = [r.getMessage() for r in caplog.records if "stale lock" in r.getMessage()]
    assert notes == [f"{tmp_path}: taking over a stale lock (pid {ended.pid} since 2024-01-02 03:04:05; "
                     "that run has ended)"]
    assert not (tmp_path / LOCK_NAME).exists()


def test_a_lock_is_released_on_an_exception_and_never_follows_a_symlink(tmp_path):
    def boom(params, rng):
        raise RuntimeError("boom")

    with pytest.raises(RuntimeError, match="boom"), Runner(store=tmp_path) as runner:
        runner.run([Task(("x",), boom)], seed=0)
    assert not (tmp_path / LOCK_NAME).exists()
    (tmp_path / LOCK_NAME).symlink_to(tmp_path / "elsewhere")
    with pytest.raises(ValueError, match="is a symbolic link: refusing to follow it"):
        Runner(store=tmp_path).run(tasks(1), seed=0)
    assert not (tmp_path / "elsewhere").exists()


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
