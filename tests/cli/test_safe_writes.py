"""Every command checks its flags before any work (issue 16): a bad --out, --workers, --runs or
--scheduler is one line on stderr and return code 2, and nothing is written; an existing output is
replaced only with --overwrite. Bags are real (written by export_bags, read by rosbags)."""
from __future__ import annotations

import json
import os
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

import pytest

from pbdpomdp.cli import main
from pbdpomdp.io.dataset import DemoSet
from pbdpomdp.io.rosbag import export_bags
from tests.io.synthetic import make_demo

TOO_MANY = str(4 * len(os.sched_getaffinity(0)) + 1)  # one more than 4 x the cores
ROOT = Path(__file__).resolve().parents[2]


def _one_line_error(capsys, *needles):
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err and "error" in lines[0]
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


def _tree(folder):
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    folder = tmp_path_factory.mktemp("bags")
    export_bags([make_demo(i, steps=30, meta={"socket": "A"}) for i in range(2)], folder)
    return folder


@pytest.fixture
def no_import(monkeypatch):
    """Fails the test if the bags are read (the checks must come first)."""
    import pbdpomdp.io.rosbag as rosbag

    def forbidden(*args, **kwargs):
        raise AssertionError("the bags were imported before the flags were checked")

    monkeypatch.setattr(rosbag, "import_bags", forbidden)


@pytest.fixture
def protocol(monkeypatch):
    """Fails the test if the teachers' protocol is simulated (the checks must come first)."""
    import pbdpomdp.cli.data as data

    def forbidden(*args, **kwargs):
        raise AssertionError("the protocol ran before the flags were checked")

    monkeypatch.setattr(data, "_run_protocol", forbidden)


def _unwritable(tmp_path):
    """A folder this process cannot create files in (chmod 0555; /sys when running as root)."""
    folder = tmp_path / "readonly"
    folder.mkdir()
    folder.chmod(0o555)
    if os.access(folder, os.W_OK):  # root ignores the mode bits
        folder.chmod(0o755)
        if not (os.path.isdir("/sys") and not os.access("/sys", os.W_OK) or _sys_refuses()):
            pytest.skip("no unwritable folder available")
        return type(tmp_path)("/sys")
    return folder


def _sys_refuses() -> bool:
    try:
        with open("/sys/pbdpomdp-probe", "wb"):
            return False
    except OSError:
        return True


# -- import -------------------------------------------------------------------------------------
def test_import_replaces_an_existing_file_only_with_overwrite(bags, tmp_path, capsys):
    out = tmp_path / "demos.npz"
    out.write_bytes(b"precious")
    assert main(["import", str(bags), "--out", str(out), "--no-beliefs"]) == 2
    _one_line_error(capsys, str(out), "--overwrite")
    assert out.read_bytes() == b"precious"
    previous = os.umask(0o022)
    try:
        assert main(["import", str(bags), "--out", str(out), "--no-beliefs", "--overwrite"]) == 0
    finally:
        os.umask(previous)
    assert len(DemoSet.load(out)) == 2
    assert out.stat().st_mode & 0o777 == 0o644  # the umask's mode, not mkstemp's 0600


@pytest.mark.parametrize("case", ["directory", "parent is a file", "read-only folder", "symlink"])
def test_import_checks_out_before_reading_any_bag(bags, tmp_path, capsys, no_import, case):
    if case == "directory":
        out = tmp_path / "demos.npz"
        out.mkdir()
        needle = "is a directory"
    elif case == "parent is a file":
        (tmp_path / "file").write_text("x")
        out = tmp_path / "file" / "demos.npz"
        needle = "is a file"
    elif case == "read-only folder":
        out = _unwritable(tmp_path) / "demos.npz"
        needle = "not writable"
    else:
        (tmp_path / "elsewhere.npz").write_text("x")
        out = tmp_path / "demos.npz"
        out.symlink_to(tmp_path / "elsewhere.npz")
        needle = "symbolic link"
    before = _tree(tmp_path)
    assert main(["import", str(bags), "--out", str(out)]) == 2
    _one_line_error(capsys, "--out", needle)
    assert _tree(tmp_path) == before


@pytest.mark.parametrize("value", ["0", "-2", TOO_MANY])
def test_import_workers_bounds(bags, tmp_path, capsys, no_import, value):
    assert main(["import", str(bags), "--out", str(tmp_path / "d.npz"), "--workers", value]) == 2
    _one_line_error(capsys, "--workers", "-1 (all cores)")
    assert _tree(tmp_path) == []


@pytest.mark.parametrize("value", ["nan", "inf", "-1e-13", "1"])
def test_import_active_threshold_is_checked_before_reading_any_bag(bags, tmp_path, capsys, no_import, value):
    assert main(["import", str(bags), "--out", str(tmp_path / "d.npz"), f"--active-threshold={value}"]) == 2
    _one_line_error(capsys, "--active-threshold must be in [0, 1)")
    assert _tree(tmp_path) == []


def test_import_workers_minus_one_means_all_cores(bags, tmp_path):
    assert main(["import", str(bags), "--out", str(tmp_path / "d.npz"), "--workers", "-1", "--no-beliefs"]) == 0


# -- study --------------------------------------------------------------------------------------
@pytest.mark.parametrize("runs", ["inf", "nan", "0", "-1", "-inf"])
def test_study_runs_must_be_positive_and_finite(tmp_path, capsys, runs):
    assert main(["study", "exp1", f"--runs={runs}", "--out", str(tmp_path / "s")]) == 2
    _one_line_error(capsys, "--runs")
    assert _tree(tmp_path) == []


@pytest.mark.parametrize("value", ["0", "-3", TOO_MANY, "1000"])
def test_study_workers_bounds(tmp_path, capsys, value):
    assert main(["study", "exp1", "--workers", value, "--out", str(tmp_path / "s")]) == 2
    _one_line_error(capsys, "--workers")
    assert _tree(tmp_path) == []


def test_study_out_must_be_a_writable_folder(tmp_path, capsys):
    (tmp_path / "file").write_text("x")
    assert main(["study", "exp1", "--quick", "--out", str(tmp_path / "file")]) == 2
    _one_line_error(capsys, "--out", "is a file")
    assert main(["study", "exp1", "--quick", "--out", str(_unwritable(tmp_path) / "s")]) == 2
    _one_line_error(capsys, "--out", "not writable")


def test_study_keeps_a_finished_report_unless_overwrite(tmp_path, capsys):
    out = tmp_path / "s"
    out.mkdir()
    (out / "report.md").write_text("finished")
    assert main(["study", "exp1", "--quick", "--out", str(out)]) == 2
    _one_line_error(capsys, "finished study", "--overwrite")
    assert _tree(tmp_path) == ["s", "s/report.md"]


def test_an_unreachable_scheduler_is_reported_at_once(tmp_path, capsys):
    with socket.socket() as probe:  # a port nobody listens on
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    started = time.monotonic()
    assert main(["study", "exp1", "--quick", "--scheduler", f"tcp://127.0.0.1:{port}", "--out", str(tmp_path / "s")]) == 2
    assert time.monotonic() - started < 5  # before any learning (was ~17 s)
    _one_line_error(capsys, "--scheduler", "cannot reach")
    assert _tree(tmp_path) == []


# -- demo, teachers, learn, bench ---------------------------------------------------------------
@pytest.mark.parametrize("value", ["0", TOO_MANY])
def test_demo_workers_bounds(tmp_path, capsys, value):
    assert main(["demo", "--workers", value, "--out", str(tmp_path / "d")]) == 2
    _one_line_error(capsys, "--workers")
    assert _tree(tmp_path) == []


def test_demo_keeps_an_earlier_demo_unless_overwrite(tmp_path, capsys):
    (tmp_path / "demo.json").write_text("{}")
    assert main(["demo", "--quick", "--out", str(tmp_path)]) == 2
    _one_line_error(capsys, "earlier demo", "--overwrite")
    assert _tree(tmp_path) == ["demo.json"]


def test_demo_runs_inf_is_refused(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["demo", "--runs", "inf"])
    assert exit_.value.code == 2
    _one_line_error(capsys, "--runs", "must be a positive integer, got inf")  # no usage block either


@pytest.mark.parametrize("argv, needle", [(["import", "b", "--out", "d.npz", "--workers", "many"], "invalid int"),
                                          (["study", "exp1", "--runs", "lots"], "invalid float")])
def test_a_value_of_the_wrong_type_is_one_line(capsys, argv, needle):
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    assert exit_.value.code == 2
    _one_line_error(capsys, needle, f"see pbdpomdp {argv[0]} --help")


@pytest.mark.parametrize("value", ["0", TOO_MANY])
def test_teachers_jobs_bounds(protocol, tmp_path, capsys, value):
    assert main(["teachers", "--out", str(tmp_path / "t"), "--jobs", value]) == 2
    _one_line_error(capsys, "--jobs")
    assert _tree(tmp_path) == []


@pytest.mark.parametrize("fmt, existing", [("npz", "teachers.npz"), ("ros1", "index.json")])
def test_teachers_refuses_existing_output_before_simulating(protocol, tmp_path, capsys, fmt, existing):
    (tmp_path / existing).write_text("precious")
    assert main(["teachers", "--out", str(tmp_path), "--format", fmt, "--trials", "1"]) == 2
    _one_line_error(capsys, "--overwrite")
    assert (tmp_path / existing).read_text() == "precious"


def test_teachers_out_is_a_file(protocol, tmp_path, capsys):
    (tmp_path / "t").write_text("x")
    assert main(["teachers", "--out", str(tmp_path / "t")]) == 2
    _one_line_error(capsys, "--out", "is a file")


def test_learn_checks_out_before_loading(tmp_path, capsys):
    (tmp_path / "policy.npz").mkdir()
    # the data file does not even exist: the --out check comes first
    assert main(["learn", str(tmp_path / "none.npz"), "--policy", "gmm", "--out", str(tmp_path / "policy.npz")]) == 2
    _one_line_error(capsys, "--out", "is a directory")


def test_bench_json_needs_overwrite(tmp_path, capsys):
    target = tmp_path / "figures.json"
    target.write_text("precious")
    assert main(["bench", "pmf", "--quick", "--json", str(target)]) == 2
    _one_line_error(capsys, "--json", "--overwrite")
    assert target.read_text() == "precious"


@pytest.mark.parametrize("value", ["0", TOO_MANY])
def test_bench_workers_bounds(tmp_path, capsys, value):
    assert main(["bench", "filters", "--quick", "--workers", value, "--json", str(tmp_path / "f.json")]) == 2
    _one_line_error(capsys, "--workers")
    assert _tree(tmp_path) == []


def test_bench_pmf_has_no_workers(capsys):
    assert main(["bench", "pmf", "--quick", "--workers", "2"]) == 2
    _one_line_error(capsys, "--workers", "bench pmf runs in this process only")


def test_bench_filters_keeps_earlier_plots_unless_overwrite(tmp_path, capsys):
    (tmp_path / "filters_scaling.png").write_bytes(b"precious")
    assert main(["bench", "filters", "--quick", "--json", str(tmp_path / "f.json")]) == 2
    _one_line_error(capsys, "filters_scaling.png", "--overwrite")
    assert _tree(tmp_path) == ["filters_scaling.png"]


def test_study_workers_minus_one_means_all_cores(tmp_path, capsys):
    # -1 passes the --workers check (import takes it too): the error is the next flag's
    assert main(["study", "exp1", "--workers", "-1", "--runs", "inf", "--out", str(tmp_path / "s")]) == 2
    assert "--workers" not in _one_line_error(capsys, "--runs")


# -- bad files --------------------------------------------------------------------------------
@pytest.mark.parametrize("content, needle", [
    ("npy", "a single .npy array, not an .npz archive"),
    ("[]", "it is text"),
    ("", "empty"),
    ("binary", "not an .npz (zip) archive"),
])
def test_learn_reports_a_file_that_is_not_an_npz(tmp_path, capsys, content, needle):
    data = tmp_path / "demos.npz"
    if content == "npy":
        np.save(tmp_path / "demos.npy", np.zeros((4, 3)))
        (tmp_path / "demos.npy").rename(data)  # a .npy renamed .npz (was: TypeError traceback)
    elif content == "binary":
        data.write_bytes(bytes(range(200, 256)))
    else:
        data.write_text(content)
    assert main(["learn", str(data), "--policy", "gmm", "--out", str(tmp_path / "p.npz")]) == 2
    _one_line_error(capsys, str(data), "DemoSet file", needle)
    assert not (tmp_path / "p.npz").exists()


def test_a_policy_file_that_is_an_npy_is_named(tmp_path):
    from pbdpomdp.policy.gmm import GaussianMixture

    np.save(tmp_path / "p.npy", np.zeros(3))
    (tmp_path / "p.npy").rename(tmp_path / "p.npz")
    with pytest.raises(ValueError, match="p.npz is not a readable mixture file .* single .npy array"):
        GaussianMixture.load(tmp_path / "p.npz")


def test_import_transform_npy_that_is_an_npz(bags, tmp_path, capsys):
    np.savez(tmp_path / "t.npz", matrix=np.eye(4))
    (tmp_path / "t.npz").rename(tmp_path / "t.npy")
    assert main(["import", str(bags), "--out", str(tmp_path / "d.npz"), "--transform", str(tmp_path / "t.npy"),
                 "--no-beliefs"]) == 2
    _one_line_error(capsys, "--transform", "an .npz archive, not a single .npy array")
    assert not (tmp_path / "d.npz").exists()


# -- a study store with a bad rollout file and planted symlinks, through the real command -----
def _cli(*args: str) -> subprocess.CompletedProcess:
    """``pbdpomdp ARGS`` in a fresh process (its real stderr and exit code)."""
    env = dict(os.environ, MPLBACKEND="Agg")
    return subprocess.run([sys.executable, "-m", "pbdpomdp", *args], cwd=str(ROOT), env=env,
                          capture_output=True, text=True, timeout=600)


#: The cheapest study that keeps a rollout store: 4 teachers, 1 trial per socket (~20 s on 2 cores).
STUDY = ("study", "teachers", "--quick", "--runs", "0.5")


@pytest.fixture(scope="module")
def finished_study(tmp_path_factory):
    out = tmp_path_factory.mktemp("study") / "s"
    done = _cli(*STUDY, "--out", str(out))
    assert done.returncode == 0, done.stderr
    return out


def _copy(study: Path, tmp_path: Path) -> Path:
    out = tmp_path / "s"
    shutil.copytree(study, out, symlinks=True)
    return out


def _errors(stderr: str) -> list[str]:
    assert "Traceback" not in stderr, stderr
    return [line for line in stderr.splitlines() if "error:" in line]


def test_a_rollout_file_holding_an_empty_array_is_named_and_recomputed(finished_study, tmp_path):
    out = _copy(finished_study, tmp_path)
    rollout = sorted((out / "rollouts").glob("teachers__*.json"))[0]
    rollout.write_text("[]")  # was: AttributeError traceback
    done = _cli(*STUDY, "--out", str(out), "--overwrite")
    assert done.returncode == 0 and _errors(done.stderr) == [], done.stderr
    warned = [line for line in done.stderr.splitlines() if str(rollout) in line]
    assert len(warned) == 1 and "it holds an array, not a rollout record; recomputing it" in warned[0]
    record = json.loads(rollout.read_text())
    assert isinstance(record, dict) and "sha256" in record  # recomputed and stored again


def test_a_study_does_not_write_through_planted_symlinks(finished_study, tmp_path):
    out = _copy(finished_study, tmp_path)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (out / "results.json.tmp").symlink_to(elsewhere / "planted.json")  # the old fixed temporary name
    shutil.rmtree(out / "figures")
    (out / "figures").symlink_to(elsewhere, target_is_directory=True)
    done = _cli(*STUDY, "--out", str(out), "--overwrite")
    assert done.returncode == 2
    (error,) = _errors(done.stderr)
    assert f"{out / 'figures'} is a symbolic link inside the output folder" in error
    assert _tree(elsewhere) == []  # nothing written outside --out
    (out / "figures").unlink()
    done = _cli(*STUDY, "--out", str(out), "--overwrite")
    assert done.returncode == 0 and _errors(done.stderr) == [], done.stderr
    assert (out / "figures" / "teachers.png").is_file() and _tree(elsewhere) == []
    assert (out / "results.json.tmp").is_symlink()  # left alone, never opened
