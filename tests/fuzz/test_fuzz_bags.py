"""Fuzzing the bag import with damaged real bags: truncations, bit flips and overwritten spans.

Each case writes a small demonstration (40 samples at 100 Hz) as a real bag with
:func:`~pbdpomdp.io.rosbag.export_bag` — ROS 1 plain and lz4-compressed, ROS 2 sqlite3 and mcap —
damages one of its files (for a ROS 2 bag the storage file or ``metadata.yaml``) and imports it. The
import must end within the time limits (:mod:`tests.fuzz.limits`) with either a valid demonstration
(finite samples) or a :class:`~pbdpomdp.io.rosbag.BagError` naming the bag; nothing else. Through
``pbdpomdp import`` the same damage gives either a written file or exit code 2, one line naming the
bag and nothing written.
"""
from __future__ import annotations

import io
import logging
import shutil
import tempfile
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, strategies as st

from pbdpomdp.cli import main
from pbdpomdp.io.dataset import Demonstration, DemoSet
from pbdpomdp.io.rosbag import BagError, export_bag, import_bag
from tests.io.synthetic import make_demo

from .corrupt import damaged
from .limits import fuzz_settings, hard_limit

#: The bags damaged: name -> export_bag keywords.
KINDS = {
    "ros1.bag": {},
    "ros1-lz4.bag": {"compression": "lz4"},
    "ros2-sqlite3": {"format": "ros2", "storage": "sqlite3"},
    "ros2-mcap": {"format": "ros2", "storage": "mcap"},
}


@pytest.fixture(scope="module")
def bags(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("fuzz-bags")
    demo = make_demo(0, steps=40)
    made = {name: export_bag(demo, root / name, **options) for name, options in KINDS.items()}
    import_bag(made["ros1.bag"])  # compiled and cached before the timed cases
    return made


def _files(bag: Path) -> list[Path]:
    return sorted(bag.iterdir()) if bag.is_dir() else [bag]


def _check_import(path: Path) -> None:
    """The import's contract on any file: a valid demonstration or a BagError naming ``path``."""
    logging.disable(logging.WARNING)  # a damaged sample is dropped with a warning: not what is tested
    try:
        with hard_limit():
            demo = import_bag(path)
    except BagError as error:
        assert str(error).startswith(f"{path}: "), f"the error does not name the bag first: {error}"
        return
    finally:
        logging.disable(logging.NOTSET)
    assert isinstance(demo, Demonstration) and len(demo) >= 1
    for name in ("time", "velocity", "angular_velocity", "wrench"):
        assert np.all(np.isfinite(getattr(demo, name))), f"{name} is not finite"
    assert np.all(np.diff(demo.time) > 0)


@fuzz_settings(max_examples=60)
@given(data=st.data(), kind=st.sampled_from(sorted(KINDS)))
def test_a_damaged_bag_is_imported_or_refused_by_name(bags, data, kind):
    source = bags[kind]
    with tempfile.TemporaryDirectory(prefix="fuzz-bag-") as folder:
        copy = Path(folder) / source.name
        shutil.copytree(source, copy) if source.is_dir() else shutil.copyfile(source, copy)
        target = data.draw(st.sampled_from(_files(copy)), label="damaged file")
        what, damaged_bytes = data.draw(damaged(target.read_bytes()), label="damage")
        target.write_bytes(damaged_bytes)
        _check_import(copy)


@fuzz_settings(max_examples=20)
@given(data=st.data(), kind=st.sampled_from(sorted(KINDS)))
def test_a_damaged_bag_through_the_cli_is_written_or_refused_on_one_line(bags, data, kind):
    source = bags[kind]
    with tempfile.TemporaryDirectory(prefix="fuzz-bag-cli-") as folder:
        copy, out = Path(folder) / source.name, Path(folder) / "out.npz"
        shutil.copytree(source, copy) if source.is_dir() else shutil.copyfile(source, copy)
        target = data.draw(st.sampled_from(_files(copy)), label="damaged file")
        what, damaged_bytes = data.draw(damaged(target.read_bytes()), label="damage")
        target.write_bytes(damaged_bytes)
        err = io.StringIO()
        logging.disable(logging.WARNING)
        try:
            with hard_limit(), redirect_stderr(err), redirect_stdout(io.StringIO()):
                code = main(["import", str(copy), "--out", str(out), "--no-beliefs"])
        finally:
            logging.disable(logging.NOTSET)
        lines = err.getvalue().splitlines()
        if code == 0:
            assert len(DemoSet.load(out)) == 1 and not lines, lines
        else:
            assert code == 2 and not out.exists(), (code, lines)
            assert len(lines) == 2 and lines[0].startswith(f"pbdpomdp import: {copy}: "), lines
            assert lines[1] == "pbdpomdp import: no bag could be imported; nothing written", lines


def test_a_bag_with_its_storage_file_or_metadata_missing_is_refused_by_name(bags, tmp_path):
    for kind in ("ros2-sqlite3", "ros2-mcap"):
        for removed in _files(bags[kind]):
            copy = tmp_path / f"{kind}-without-{removed.name}"
            shutil.copytree(bags[kind], copy)
            (copy / removed.name).unlink()
            with pytest.raises(BagError, match=f"^{copy}: "):
                import_bag(copy)


def _definition_damaged(bags, tmp_path) -> Path:
    """A ROS 1 bag whose last message definition has one '=' of its separator line changed."""
    copy = tmp_path / "definition.bag"
    data = bytearray(bags["ros1.bag"].read_bytes())
    data[data.rindex(b"=" * 40) + 20] = ord("?")
    copy.write_bytes(bytes(data))
    return copy


def test_a_damaged_bags_error_is_one_line(bags, tmp_path):
    """The library's BagError is one line too (rosbags' error quotes the whole message definition)."""
    with pytest.raises(BagError) as caught:
        import_bag(_definition_damaged(bags, tmp_path))
    assert "\n" not in str(caught.value), str(caught.value)


def test_a_damaged_bag_is_reported_on_one_line_by_the_cli(bags, tmp_path, capsys):
    """`pbdpomdp import` reports each bad bag on one line (issue 16: one clear line per error), even
    when the reader's error quotes the damaged message definition over many lines."""
    bag = _definition_damaged(bags, tmp_path)
    code = main(["import", str(bag), "--out", str(tmp_path / "out.npz"), "--no-beliefs"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and not (tmp_path / "out.npz").exists()
    assert len(err) == 2 and err[0].startswith(f"pbdpomdp import: {bag}: cannot read the bag"), err
