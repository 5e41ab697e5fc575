"""Fuzzing :meth:`DemoSet.load` with damaged and doctored ``.npz`` files.

Two kinds of bad file, each from a real :meth:`DemoSet.save` output (two demonstrations, one with
beliefs, one with a spin): its bytes damaged (a truncation, bit flips, a span overwritten), or an
archive that is a valid ``.npz`` but whose members were doctored — one dropped, replaced by another
array (shape, dtype, values), or a field of its JSON header or of a demonstration's entry set to
another JSON value. The load must end within the time limits with either a DemoSet of valid
demonstrations (finite samples) or a ValueError naming the file; nothing else. Through the CLI
(``pbdpomdp learn``) a refused file is one line naming it, exit code 2 and nothing written.
"""
from __future__ import annotations

import io
import json
import tempfile
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import numpy as np
import pytest
from hypothesis import event, given, strategies as st
from hypothesis.extra.numpy import array_shapes, arrays

from pbdpomdp.cli import main
from pbdpomdp.estimation import Grid, PointMassFilter
from pbdpomdp.io.dataset import DemoSet
from pbdpomdp.world import World
from tests.io.synthetic import make_demo

from .corrupt import damaged
from .limits import fuzz_settings, hard_limit

#: JSON values a doctored header may hold: integers of any size (beyond int64 too), ±Infinity
#: (which Python's json reads and writes) and short strings.
JSON = st.recursive(st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False) | st.text(max_size=5),
                    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=5), inner, max_size=3),
                    max_leaves=5)
#: Real dtypes a doctored member may have (complex ones are cast to real with numpy's ComplexWarning).
DTYPES = st.sampled_from(["f8", "f4", "f2", "i8", "i4", "i1", "u1", "u8", "?", "U3", "M8[s]"])


@pytest.fixture(scope="module")
def saved(tmp_path_factory) -> tuple[Path, DemoSet]:
    grid = Grid([0.0, -0.44, -0.24], [0.56, 0.44, 0.24], 0.04)
    with_beliefs = make_demo(1, steps=30).with_beliefs(PointMassFilter(World.default("A"), grid))
    demos = DemoSet([with_beliefs, make_demo(3, steps=20, spin=True)], {"seed": 1, "source": "tests/fuzz"})
    return demos.save(tmp_path_factory.mktemp("fuzz-npz") / "demos.npz"), demos


def _check_load(path: Path) -> DemoSet | None:
    """The loader's contract on any file: a DemoSet of valid demonstrations or a ValueError naming ``path``."""
    try:
        with hard_limit():
            loaded = DemoSet.load(path)
    except ValueError as error:
        assert str(path) in str(error), f"the error does not name the file: {error}"
        return None
    assert isinstance(loaded, DemoSet)
    for demo in loaded:
        for name in ("time", "velocity", "angular_velocity", "wrench", "belief", "true_position"):
            values = getattr(demo, name)
            assert values is None or np.all(np.isfinite(values)), f"{name} is not finite"
        assert np.all((demo.feature >= 0) & (demo.feature <= 31)) and np.all(np.diff(demo.time) > 0)
    return loaded


@fuzz_settings(max_examples=80)
@given(data=st.data())
def test_a_damaged_npz_is_loaded_intact_or_refused_by_name(saved, data):
    source, original = saved
    what, damaged_bytes = data.draw(damaged(source.read_bytes()), label="damage")
    with tempfile.TemporaryDirectory(prefix="fuzz-npz-") as folder:
        path = Path(folder) / "damaged.npz"
        path.write_bytes(damaged_bytes)
        loaded = _check_load(path)
    # The archive's checksums: damage that loads at all spared the content (a date, a name's byte).
    assert loaded is None or loaded == original


def _members(path: Path) -> dict[str, np.ndarray]:
    with np.load(path) as archive:
        return {name: archive[name] for name in archive.files}


@st.composite
def doctored(draw, members: dict[str, np.ndarray]) -> tuple[list[str], dict[str, np.ndarray]]:
    """1-3 edits of an archive's members: drop one, replace one by another array, or set a field
    of the header (or of one demonstration's entry in it) to another JSON value."""
    members, header, edits = dict(members), json.loads(members["metadata"].tobytes()), []
    for _ in range(draw(st.integers(1, 3))):
        edit = draw(st.sampled_from(["drop", "array", "cast", "header", "entry"]))
        if edit in ("drop", "array", "cast") and members:
            name = draw(st.sampled_from(sorted(members)))
            if edit == "drop":
                del members[name]
            elif edit == "cast":
                members[name] = members[name].astype(draw(DTYPES))
            else:
                members[name] = draw(arrays(DTYPES, array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=40)))
            edits.append(f"{edit} {name}: {members.get(name, np.empty(0)).dtype}{members.get(name, np.empty(0)).shape}")
        elif edit == "header":
            key = draw(st.sampled_from(["format", "version", "meta", "demos"]))
            header[key] = draw(JSON)
            edits.append(f"header[{key!r}] = {header[key]!r}")
        elif edit == "entry" and isinstance(header.get("demos"), list) and header["demos"]:
            i = draw(st.integers(0, len(header["demos"]) - 1))
            if isinstance(header["demos"][i], dict):
                key = draw(st.sampled_from(["length", "meta", "edge_at", "connected_at", "has_belief", "has_true_position"]))
                header["demos"][i][key] = draw(JSON)
                edits.append(f"demos[{i}][{key!r}] = {header['demos'][i][key]!r}")
    if "metadata" in members and not any(e.split(" ")[1] == "metadata:" for e in edits if " " in e):
        members["metadata"] = np.frombuffer(json.dumps(header).encode("utf-8"), dtype=np.uint8)
    return edits, members


@fuzz_settings(max_examples=80)
@given(data=st.data())
def test_a_doctored_npz_is_loaded_valid_or_refused_by_name(saved, data):
    edits, members = data.draw(doctored(_members(saved[0])), label="edits")
    with tempfile.TemporaryDirectory(prefix="fuzz-npz-") as folder:
        path = Path(folder) / "doctored.npz"
        np.savez_compressed(path, **members)
        _check_load(path)


@fuzz_settings(max_examples=25)
@given(data=st.data(), how=st.sampled_from(["damaged", "doctored"]))
def test_a_refused_npz_is_one_line_through_the_cli(saved, data, how):
    """``pbdpomdp learn BAD.npz``: exit code 2, one line on stderr naming the file, no policy written
    (a file that loads after all is the loader tests' case: it is not learned from here)."""
    with tempfile.TemporaryDirectory(prefix="fuzz-npz-cli-") as folder:
        path, out = Path(folder) / f"{how}.npz", Path(folder) / "policy.npz"
        if how == "damaged":
            path.write_bytes(data.draw(damaged(saved[0].read_bytes()), label="damage")[1])
        else:
            np.savez_compressed(path, **data.draw(doctored(_members(saved[0])), label="edits")[1])
        try:
            DemoSet.load(path)
            event("loads: not through the CLI")
            return
        except ValueError:
            event("refused")
        err = io.StringIO()
        with hard_limit(), redirect_stderr(err), redirect_stdout(io.StringIO()):
            code = main(["learn", str(path), "--policy", "gmm", "--out", str(out)])
        lines = err.getvalue().splitlines()
        assert code == 2 and not out.exists(), (code, lines)
        assert len(lines) == 1 and lines[0].startswith("pbdpomdp learn: error: ") and str(path) in lines[0], lines


@pytest.mark.parametrize("length", [2**63, float("inf")])
def test_a_length_beyond_int64_is_refused_by_name(saved, tmp_path, length):
    """A length NumPy cannot hold (int(length) overflows int64, or is infinite) is a ValueError naming
    the file, not an OverflowError."""
    members = _members(saved[0])
    header = json.loads(members["metadata"].tobytes())
    header["demos"][0]["length"] = length
    members["metadata"] = np.frombuffer(json.dumps(header).encode("utf-8"), dtype=np.uint8)
    np.savez_compressed(tmp_path / "huge.npz", **members)
    with pytest.raises(ValueError, match=r"huge\.npz: inconsistent DemoSet file"):
        DemoSet.load(tmp_path / "huge.npz")
