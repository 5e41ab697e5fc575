"""The atomic-write helper (pbdpomdp._atomic) and the writers routed through it: a symlink planted in
an output folder is refused, never written through; the user's umask sets the mode; an exception
mid-write leaves the old file (or none) and no temporary file."""
from __future__ import annotations

import os

import numpy as np
import pytest

from pbdpomdp._atomic import (UnsafePathError, make_dirs, move_into_place, open_atomic, staging_dir, write_bytes,
                              write_text)
from pbdpomdp.io.dataset import DemoSet
from pbdpomdp.policy.gmm import GaussianMixture
from pbdpomdp.studies.common.figures.canvas import new_figure, save_png
from pbdpomdp.studies.common.results import SearchResults, SearchStudyConfig
from tests.io.synthetic import make_demo


@pytest.fixture
def umask():
    """Set the process umask for one test (restored after)."""
    previous = os.umask(0o022)
    os.umask(previous)

    def set_(mask: int) -> None:
        os.umask(mask)

    yield set_
    os.umask(previous)


@pytest.fixture
def outside(tmp_path):
    """A folder outside the output folder, and the output folder ``out``."""
    (tmp_path / "outside").mkdir()
    (tmp_path / "out").mkdir()
    return tmp_path / "outside", tmp_path / "out"


def _names(folder):
    return sorted(p.name for p in folder.iterdir())


def test_a_symlinked_target_is_refused_and_its_target_untouched(outside):
    elsewhere, out = outside
    (elsewhere / "victim.txt").write_text("keep")
    (out / "results.json").symlink_to(elsewhere / "victim.txt")
    with pytest.raises(UnsafePathError, match="symbolic link"):
        write_text(out / "results.json", "{}")
    assert (elsewhere / "victim.txt").read_text() == "keep" and (out / "results.json").is_symlink()
    assert _names(out) == ["results.json"]


def test_a_planted_fixed_temporary_name_is_never_opened(outside):
    elsewhere, out = outside
    (out / "results.json.tmp").symlink_to(elsewhere / "victim.txt")  # dangling: would be created outside
    write_text(out / "results.json", "{}")
    assert (out / "results.json").read_text() == "{}" and _names(elsewhere) == []


def test_a_symlinked_folder_inside_the_output_folder_is_refused(outside):
    elsewhere, out = outside
    (out / "figures").symlink_to(elsewhere, target_is_directory=True)
    with pytest.raises(UnsafePathError, match="figures"):
        write_bytes(out / "figures" / "a.png", b"x", root=out)
    with pytest.raises(UnsafePathError, match="figures"):
        make_dirs(out / "figures" / "sub", root=out)
    assert _names(elsewhere) == []
    # root itself may be a link (the user named it): writing below it is fine
    link = out.parent / "link"
    link.symlink_to(out, target_is_directory=True)
    write_text(link / "ok.txt", "fine", root=link)
    assert (out / "ok.txt").read_text() == "fine"


def test_search_results_save_refuses_planted_links(outside):
    elsewhere, out = outside

    def figure(path):
        return save_png(new_figure((1, 1), (1, 1)), path, 20)

    results = SearchResults("exp1", "Test", SearchStudyConfig(runs=1, trials_per_socket=1),
                            {"Center": {"GMM": [{"distance": 0.5, "success": True}]}}, [],
                            figure_makers=[("a figure", "a.png", figure)])
    (out / "results.json.tmp").symlink_to(elsewhere / "planted.json")  # the old fixed temporary name
    (out / "figures").symlink_to(elsewhere, target_is_directory=True)
    with pytest.raises(UnsafePathError, match="figures"):
        results.save(out)
    assert _names(elsewhere) == []  # nothing written outside the output folder
    (out / "figures").unlink()
    files = results.save(out)
    assert {f.name for f in files} == {"results.json", "a.png", "report.md"} and _names(elsewhere) == []


@pytest.mark.parametrize("mask, mode", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_the_umask_sets_the_mode(tmp_path, umask, mask, mode):
    umask(mask)
    path = write_text(tmp_path / "a.txt", "x")
    assert path.stat().st_mode & 0o777 == mode
    demos = DemoSet([make_demo(0, steps=20)])
    assert demos.save(tmp_path / "d.npz").stat().st_mode & 0o777 == mode  # was 0600 whatever the umask


def test_an_exception_mid_write_leaves_the_old_file_and_no_temporary(tmp_path):
    target = write_text(tmp_path / "a.txt", "old")
    with pytest.raises(RuntimeError, match="crash"):
        with open_atomic(target) as stream:
            stream.write(b"half of the new")
            raise RuntimeError("crash")
    assert target.read_text() == "old" and _names(tmp_path) == ["a.txt"]
    with pytest.raises(RuntimeError):
        with open_atomic(tmp_path / "new.txt") as stream:
            stream.write(b"half")
            raise RuntimeError("crash")
    assert _names(tmp_path) == ["a.txt"]


def test_a_directory_is_not_replaced_by_a_file(tmp_path):
    (tmp_path / "a.txt").mkdir()
    with pytest.raises(UnsafePathError, match="directory"):
        write_text(tmp_path / "a.txt", "x")


def _mixture() -> GaussianMixture:
    rng = np.random.default_rng(0)
    return GaussianMixture(n_components=2, max_iter=20).fit(rng.normal(size=(200, 2)), rng=0)


def test_a_crash_while_saving_a_policy_keeps_the_old_one(tmp_path, monkeypatch):
    model = _mixture()
    path = tmp_path / "policy.npz"
    model.save(path)
    before = path.read_bytes()

    def crash(stream, **arrays):
        stream.write(before[: len(before) // 2])  # half a file, then the process "dies"
        raise KeyboardInterrupt

    monkeypatch.setattr(np, "savez", crash)
    with pytest.raises(KeyboardInterrupt):
        model.save(path)
    monkeypatch.undo()
    assert path.read_bytes() == before and _names(tmp_path) == ["policy.npz"]
    np.testing.assert_array_equal(GaussianMixture.load(path).means_, model.means_)


def test_a_policy_is_not_saved_through_a_symlink(outside):
    elsewhere, out = outside
    (out / "policy.npz").symlink_to(elsewhere / "victim.npz")
    with pytest.raises(UnsafePathError):
        _mixture().save(out / "policy.npz")
    assert _names(elsewhere) == []


def test_move_into_place_replaces_files_and_folders_but_not_links(outside):
    elsewhere, out = outside
    (out / "bag.bag").write_text("old")
    (out / "bag2").mkdir()
    (out / "bag2" / "old.db3").write_text("old")
    with staging_dir(out) as staging:
        (staging / "bag.bag").write_text("new")
        (staging / "bag2").mkdir()
        (staging / "bag2" / "new.db3").write_text("new")
        move_into_place(staging / "bag.bag", out / "bag.bag")
        move_into_place(staging / "bag2", out / "bag2", root=out)
        (out / "link").symlink_to(elsewhere, target_is_directory=True)
        (staging / "link").mkdir()
        with pytest.raises(UnsafePathError, match="symbolic link"):
            move_into_place(staging / "link", out / "link")
        assert staging.is_dir() and staging.parent == out
    assert (out / "bag.bag").read_text() == "new" and _names(out / "bag2") == ["new.db3"]
    assert _names(out) == ["bag.bag", "bag2", "link"] and _names(elsewhere) == []  # the staging folder is gone


def test_a_bag_is_not_exported_through_a_planted_symlink(outside):
    from pbdpomdp.io.rosbag import export_bags

    elsewhere, out = outside
    (out / "trial_000.bag").symlink_to(elsewhere / "victim.bag")
    with pytest.raises(UnsafePathError, match="symbolic link"):
        export_bags([make_demo(0, steps=20)], out, overwrite=True)
    assert _names(elsewhere) == [] and _names(out) == ["trial_000.bag"]
