"""`pbdpomdp teachers` and `pbdpomdp import` end to end (the teachers' protocol is replaced by a stub
returning small synthetic demonstrations, so these tests do not depend on the simulated teachers)."""
from __future__ import annotations

import json
import subprocess
import sys
import types
from pathlib import Path

import numpy as np
import pytest

from pbdpomdp.cli import main
from pbdpomdp.io.dataset import DemoSet
from pbdpomdp.io.rosbag import export_bag
from tests.io.synthetic import make_demo
from tests.io.bags import gap_bag


@pytest.fixture
def protocol(monkeypatch):
    """A stub of pbdpomdp.protocol.run_protocol(seed, trials=..., progress=...) -> DemoSet."""
    calls = []

    def run_protocol(seed, trials_per_socket=15, *, n_jobs=1, progress=None):
        trials = trials_per_socket
        calls.append({"seed": seed, "trials": trials, "n_jobs": n_jobs})
        demos = []
        for i in range(2 * trials):
            demos.append(make_demo(seed + i, steps=40, meta={"teacher": i % 2 + 1, "trial": i,
                                                           "socket": "AB"[i % 2], "success": i != 1}))
            if progress is not None:
                progress(1)
        return DemoSet(demos, {"seed": seed, "source": "stub"})

    module = types.ModuleType("pbdpomdp.protocol")
    module.run_protocol = run_protocol
    monkeypatch.setitem(sys.modules, "pbdpomdp.protocol", module)
    return calls


def test_teachers_npz(protocol, tmp_path, capsys):
    assert main(["teachers", "--out", str(tmp_path / "out"), "--seed", "5", "--trials", "2", "--jobs", "2"]) == 0
    assert protocol == [{"seed": 5, "trials": 2, "n_jobs": 2}]
    demos = DemoSet.load(tmp_path / "out" / "teachers.npz")
    assert len(demos) == 4 and demos.meta == {"seed": 5, "source": "stub"}
    assert "4 demonstrations (3 successful, seed 5)" in capsys.readouterr().out
    assert main(["teachers", "--out", str(tmp_path / "out"), "--trials", "2"]) == 2  # exists: refused
    assert "exists already" in capsys.readouterr().err
    assert main(["teachers", "--out", str(tmp_path / "out"), "--trials", "2", "--overwrite"]) == 0


@pytest.mark.parametrize("fmt", ["ros1", "ros2"])
def test_teachers_bags_then_import_round_trip(protocol, tmp_path, capsys, fmt):
    out = tmp_path / "bags"
    assert main(["teachers", "--out", str(out), "--format", fmt, "--storage", "mcap", "--trials", "1", "--seed", "3"]
                + (["--compress", "lz4"] if fmt == "ros1" else [])) == 0
    index = json.loads((out / "index.json").read_text())
    assert [entry["meta"]["trial"] for entry in index["bags"]] == [0, 1]
    target = tmp_path / "imported.npz"
    assert main(["import", str(out), "--out", str(target)]) == 0
    assert "2 demonstrations with beliefs written" in capsys.readouterr().out
    imported = DemoSet.load(target)
    for i, demo in enumerate(imported):
        original = make_demo(3 + i, steps=40)
        np.testing.assert_array_equal(demo.wrench, original.wrench)
        np.testing.assert_array_equal(demo.velocity, original.velocity)
        np.testing.assert_array_equal(demo.true_position, original.true_position)
        assert demo.belief is not None and demo.belief.shape == (40, 4)
        assert demo.meta["socket"] == "AB"[i] and demo.meta["import"]["velocity_from"] == "twist"
    # the beliefs are the replay of a point-mass filter on each trial's own socket
    from pbdpomdp.estimation import PointMassFilter
    from pbdpomdp.world import World

    # (demonstration i is replayed from seed i: the sticky mode's draws)
    seed = lambda: np.random.default_rng(1)  # noqa: E731
    direct = imported[1].replace(belief=None).with_beliefs(PointMassFilter(World.default("B"), active_threshold=1e-13),
                                                            rng=seed())
    np.testing.assert_allclose(imported[1].belief, direct.belief)
    assert imported.meta["beliefs"]["active_threshold"] == 1e-13
    whole = tmp_path / "whole.npz"
    assert main(["import", str(out), "--out", str(whole), "--active-threshold", "0"]) == 0
    np.testing.assert_allclose(DemoSet.load(whole)[1].belief,
                               direct.with_beliefs(PointMassFilter(World.default("B")), rng=seed()).belief)


def test_import_reports_bad_files_and_writes_the_good_ones(tmp_path, capsys):
    folder = tmp_path / "session"
    folder.mkdir()
    for i in range(2):
        export_bag(make_demo(20 + i, steps=40), folder / f"t{i}.bag")
    (folder / "t9.bag").write_bytes(b"not a bag at all")
    target = tmp_path / "set.npz"
    code = main(["import", str(folder), str(tmp_path / "absent.bag"), "--out", str(target), "--socket", "C"])
    captured = capsys.readouterr()
    assert code == 1
    assert f"{folder / 't9.bag'}: cannot read the bag" in captured.err
    assert "absent.bag does not exist" in captured.err
    assert "2 demonstrations with beliefs written" in captured.out and "2 bag(s) failed" in captured.out
    imported = DemoSet.load(target)
    assert [d.meta["socket"] for d in imported] == ["C", "C"]
    strict = tmp_path / "strict.npz"
    assert imported.meta["beliefs"]["filter"] == "PointMassFilter"
    assert main(["import", str(folder), "--out", str(strict), "--strict"]) == 1
    assert not strict.exists() and "nothing written" in capsys.readouterr().err
    assert main(["import", str(folder / "t9.bag"), "--out", str(strict)]) == 2
    assert not strict.exists()


def test_import_topic_flags_and_transform(tmp_path, capsys):
    from tests.io.test_rosbag_import import FOREIGN, MOCAP_ROTATION, MOCAP_TRANSLATION, POSE, TRUTH, WRENCH, foreign_bag

    path, tw, _ = foreign_bag(tmp_path / "lab.bag")
    transform = tmp_path / "mocap.json"
    transform.write_text(json.dumps({"rotation": MOCAP_ROTATION.as_matrix().tolist(),
                                     "translation": MOCAP_TRANSLATION.tolist()}))
    target = tmp_path / "lab.npz"
    assert main(["import", str(path), "--out", str(target)]) == 2
    assert "no wrench topic '/ft_sensor/wrench'; topics present" in capsys.readouterr().err
    args = ["import", str(path), "--out", str(target), "--wrench-topic", WRENCH, "--pose-topic", POSE,
            "--transform", str(transform), "--no-beliefs"]
    assert main(args) == 0
    assert "beliefs" not in DemoSet.load(target).meta
    assert main(args[:-1] + ["--overwrite"]) == 0  # with beliefs: the bag names no socket, so A is used and said
    assert "no socket in its metadata; beliefs computed for socket A" in capsys.readouterr().err
    assert main(args + ["--overwrite"]) == 0
    demo = DemoSet.load(target)[0]
    assert demo.belief is None and len(demo) == len(tw)
    assert np.abs(demo.true_position - TRUTH.position(tw)).max() < 6e-4
    assert demo.meta["import"]["transform"] == FOREIGN.transform.tolist()
    assert main(args[:-1] + ["--twist-topic", "/nothing", "--overwrite"]) == 2
    assert "no twist topic '/nothing'" in capsys.readouterr().err
    assert main(["import", str(path), "--out", str(tmp_path / "x.txt")]) == 2
    assert "--out must be a .npz file" in capsys.readouterr().err


# -- time, confinement and files that are not what they are named -------------------------------
def test_import_splits_a_paused_recording_and_on_gap_chooses(tmp_path, capsys):
    path, _ = gap_bag(tmp_path / "paused.bag", 60.0, twist=True)  # the twist times 60 s would be 2 m
    out = tmp_path / "paused.npz"
    assert main(["import", str(path), "--out", str(out), "--socket", "A"]) == 0
    captured = capsys.readouterr()
    assert "2 demonstrations with beliefs written" in captured.out
    demos = DemoSet.load(out)
    assert [d.meta["import"]["part"]["index"] for d in demos] == [0, 1]
    assert all(d.meta["import"]["velocity_from"] == "twist" and np.diff(d.time).max() < 0.005 for d in demos)
    assert main(["import", str(path), "--out", str(tmp_path / "cut.npz"), "--on-gap", "cut", "--no-beliefs"]) == 0
    assert len(DemoSet.load(tmp_path / "cut.npz")) == 1
    capsys.readouterr()
    refused = tmp_path / "refused.npz"
    assert main(["import", str(path), "--out", str(refused), "--on-gap", "error", "--no-beliefs"]) == 2
    err = capsys.readouterr().err
    assert "clock jumps forward by 60 s at t = 1.5 s on /ft_sensor/wrench" in err and not refused.exists()


def test_import_with_beliefs_of_a_clock_jumping_by_1e6_s_takes_seconds(tmp_path):
    path, _ = gap_bag(tmp_path / "jump.bag", 1e6, twist=True)  # a twist of 3.6 cm/s times 1e6 s: 36 km
    out = tmp_path / "jump.npz"
    done = subprocess.run([sys.executable, "-m", "pbdpomdp", "import", str(path), "--out", str(out), "--socket", "A"],
                          capture_output=True, text=True, timeout=120,  # seconds, not a hang (it was > 10 min)
                          cwd=Path(__file__).resolve().parents[2])
    assert done.returncode == 0, done.stderr
    assert "clock jumps forward by 1e+06 s at t = 1.5 s on /ft_sensor/wrench" in done.stderr
    assert "2 demonstrations with beliefs written" in done.stdout
    demos = DemoSet.load(out)
    assert [d.meta["import"]["part"]["index"] for d in demos] == [0, 1]
    assert all(np.all(np.isfinite(d.belief)) and np.diff(d.time).max() < 0.005 for d in demos)


def test_import_refuses_index_entries_outside_the_folder(tmp_path, capsys):
    folder = tmp_path / "session"
    folder.mkdir()
    export_bag(make_demo(30, steps=40), folder / "t0.bag")
    export_bag(make_demo(31, steps=40), tmp_path / "secret.bag")
    (folder / "index.json").write_text(json.dumps({"bags": [{"file": "t0.bag"}, {"file": "../secret.bag"},
                                                            {"file": str(tmp_path / "secret.bag")}]}))
    target = tmp_path / "set.npz"
    assert main(["import", str(folder), "--out", str(target), "--no-beliefs"]) == 1
    captured = capsys.readouterr()
    lines = [line for line in captured.err.splitlines() if "refused" in line]
    assert lines == [
        f"pbdpomdp import: {folder / 'index.json'}: bag index entry 1 '../secret.bag' refused: a '..' component; "
        f"the entries must name bags inside {folder}",
        f"pbdpomdp import: {folder / 'index.json'}: bag index entry 2 {str(tmp_path / 'secret.bag')!r} refused: an "
        f"absolute path; the entries must name bags inside {folder}",
    ]
    assert "Traceback" not in captured.err
    assert [d.meta["import"]["file"] for d in DemoSet.load(target)] == [str(folder / "t0.bag")]

