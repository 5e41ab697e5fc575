"""Demonstration validation, DemoSet queries, .npz persistence (round trip, corruption, versions) and belief replay."""
from __future__ import annotations

import json
import os
import zipfile

import numpy as np
import pytest

from pbdpomdp.estimation import Belief
from pbdpomdp.io.dataset import DEFAULT_PRIOR, FORMAT_VERSION, DemoSet, Demonstration

from .synthetic import make_demo


def _fields(demo: Demonstration) -> dict:
    return dict(time=demo.time, velocity=demo.velocity, angular_velocity=demo.angular_velocity,
                wrench=demo.wrench, feature=demo.feature)


# -- Demonstration ------------------------------------------------------------------------------
def test_arrays_are_read_only_copies(demo):
    source = np.array(demo.time)
    copy = Demonstration(**{**_fields(demo), "time": source})
    source[0] = -1.0
    assert copy.time[0] == demo.time[0]
    with pytest.raises(ValueError):
        copy.velocity[0, 0] = 1.0
    assert copy.feature.dtype == np.int64


def test_meta_is_a_deep_json_copy(demo):
    meta = {"teacher": 3, "nested": {"a": [1, 2]}}
    d = demo.replace(meta=meta)
    meta["nested"]["a"].append(3)
    assert d.meta == {"teacher": 3, "nested": {"a": [1, 2]}}
    numpy_meta = demo.replace(meta={"teacher": np.int64(4), "success": np.bool_(True), "start": np.array([0.4, 0.1])})
    assert numpy_meta.meta == {"teacher": 4, "success": True, "start": [0.4, 0.1]}
    assert type(numpy_meta.meta["teacher"]) is int and type(numpy_meta.meta["success"]) is bool
    with pytest.raises(ValueError, match="meta must be JSON-able"):
        demo.replace(meta={"bad": object()})
    with pytest.raises(ValueError, match="meta must be JSON-able"):
        demo.replace(meta={"nan": float("nan")})


@pytest.mark.parametrize("change, message", [
    ({"velocity": np.zeros((5, 3))}, "velocity must have shape"),
    ({"wrench": np.zeros((10, 3))}, "wrench must have shape"),
    ({"belief": np.zeros((10, 3))}, "belief must have shape"),
    ({"true_position": np.zeros(10)}, "true_position must have shape"),
    ({"feature": np.full(10, 32)}, "feature codes must be in 0..31"),
    ({"feature": np.full(10, 0.5)}, "integer codes"),
    ({"edge_at": 10}, r"edge_at must be in \[0, 10\)"),
    ({"connected_at": 1.0}, "connected_at must be a sample index"),
    ({"time": np.r_[0.0, 0.01, 0.01, np.arange(3, 10) * 0.01]}, "strictly increasing; sample 2"),
    ({"time": np.zeros(0)}, "at least one sample"),
])
def test_invalid_demonstrations_are_rejected(change, message):
    base = dict(time=np.arange(10) * 0.01, velocity=np.zeros((10, 3)), angular_velocity=np.zeros((10, 3)),
                wrench=np.zeros((10, 6)), feature=np.zeros(10, dtype=int))
    with pytest.raises(ValueError, match=message):
        Demonstration(**{**base, **change})


def test_non_finite_samples_are_rejected_and_counted():
    wrench = np.zeros((10, 6))
    wrench[[2, 5], 1] = np.nan
    with pytest.raises(ValueError, match="wrench contains NaN or inf in 2 sample"):
        Demonstration(np.arange(10) * 0.01, np.zeros((10, 3)), np.zeros((10, 3)), wrench, np.zeros(10, int))


def test_intervals_cover_the_interval_ending_at_each_sample():
    d = Demonstration(np.array([1.0, 1.01, 1.03, 1.04]), np.zeros((4, 3)), np.zeros((4, 3)), np.zeros((4, 6)),
                      np.zeros(4, int))
    np.testing.assert_allclose(d.intervals(), [0.01, 0.01, 0.02, 0.01])
    assert d.duration == pytest.approx(0.04)


# -- DemoSet ------------------------------------------------------------------------------------
def test_sequence_protocol_and_select(demoset):
    assert len(demoset) == 3
    assert [d.meta["teacher"] for d in demoset] == [1, 2, 3]
    assert isinstance(demoset[0], Demonstration)
    assert [d.meta["teacher"] for d in demoset[1:]] == [2, 3]
    assert [d.meta["teacher"] for d in demoset[[2, 0]]] == [3, 1]
    assert [d.meta["teacher"] for d in demoset.select(socket="A")] == [1, 3]
    assert [d.meta["teacher"] for d in demoset.select(socket="A", group="A", success=True)] == [1, 3]
    assert [d.meta["teacher"] for d in demoset.select(teacher=[2, 3])] == [2, 3]
    assert len(demoset.select(success=False)) == 1
    assert len(demoset.select(nonexistent_key=1)) == 0
    assert [d.meta["teacher"] for d in demoset.select(where=lambda d: len(d) > 0, group="B")] == [2]
    assert demoset.select(socket="A").meta == demoset.meta


def test_concatenate_keeps_order_and_meta(demoset):
    both = DemoSet.concatenate([demoset[:1], demoset[1:]])
    assert both == demoset
    other = DemoSet(demoset[:1], {"seed": 8})
    mixed = DemoSet.concatenate([demoset, other])
    assert len(mixed) == 4 and mixed.meta == {"parts": [demoset.meta, {"seed": 8}]}
    with pytest.raises(ValueError, match=r"sets\[1\] must be a DemoSet"):
        DemoSet.concatenate([demoset, [demoset[0]]])


def test_save_load_round_trip_is_exact(demoset, tmp_path):
    with_belief = demoset[0].replace(belief=np.random.default_rng(0).normal(size=(len(demoset[0]), 4)))
    no_truth = demoset[1].replace(true_position=None, connected_at=len(demoset[1]) - 1)
    original = DemoSet([with_belief, no_truth, demoset[2]], {"seed": 7, "world": {"socket": "A"}})
    path = original.save(tmp_path / "set.npz")
    loaded = DemoSet.load(path)
    assert loaded == original
    assert loaded[0].belief is not None and loaded[1].belief is None and loaded[1].true_position is None
    assert loaded[1].connected_at == len(demoset[1]) - 1
    assert not loaded[0].time.flags.writeable
    assert [p.name for p in tmp_path.iterdir()] == ["set.npz"]  # no temporary file left behind


def test_empty_set_round_trip(tmp_path):
    path = DemoSet([], {"note": "empty"}).save(tmp_path / "empty.npz")
    loaded = DemoSet.load(path)
    assert len(loaded) == 0 and loaded.meta == {"note": "empty"}


def test_file_holds_no_pickle_and_loads_with_allow_pickle_false(demoset, tmp_path):
    path = demoset.save(tmp_path / "set.npz")
    with np.load(path, allow_pickle=False) as archive:
        assert set(archive.files) == {"offsets", "time", "velocity", "angular_velocity", "wrench", "feature",
                                      "belief", "true_position", "metadata"}
        assert all(archive[name].dtype != object for name in archive.files)
        header = json.loads(archive["metadata"].tobytes().decode())
    assert header["version"] == FORMAT_VERSION and header["format"] == "pbdpomdp.DemoSet"
    assert [entry["meta"]["teacher"] for entry in header["demos"]] == [1, 2, 3]


def test_load_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="nothere.npz"):
        DemoSet.load(tmp_path / "nothere.npz")


def test_load_truncated_file(demoset, tmp_path):
    path = demoset.save(tmp_path / "set.npz")
    data = path.read_bytes()
    bad = tmp_path / "truncated.npz"
    bad.write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match="truncated.npz is not a readable DemoSet file"):
        DemoSet.load(bad)


def test_load_corrupt_file(demoset, tmp_path):
    path = demoset.save(tmp_path / "set.npz")
    data = bytearray(path.read_bytes())
    middle = len(data) // 3
    data[middle:middle + 64] = bytes(64)  # zero a block inside a compressed member
    bad = tmp_path / "corrupt.npz"
    bad.write_bytes(bytes(data))
    with pytest.raises(ValueError, match="corrupt.npz"):
        DemoSet.load(bad)
    text = tmp_path / "text.npz"
    text.write_text("hello")
    with pytest.raises(ValueError, match="text.npz is not a readable DemoSet file"):
        DemoSet.load(text)


def _rewrite(path, out, edit):
    with np.load(path, allow_pickle=False) as archive:
        members = {name: archive[name] for name in archive.files}
    header = json.loads(members["metadata"].tobytes().decode())
    edit(members, header)
    members["metadata"] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
    np.savez_compressed(out, **members)
    return out


def test_load_other_version(demoset, tmp_path):
    path = demoset.save(tmp_path / "set.npz")
    other = _rewrite(path, tmp_path / "v2.npz", lambda m, h: h.update(version=FORMAT_VERSION + 1))
    with pytest.raises(ValueError, match=f"v2.npz has DemoSet format version {FORMAT_VERSION + 1}"):
        DemoSet.load(other)


def test_load_inconsistent_arrays(demoset, tmp_path):
    path = demoset.save(tmp_path / "set.npz")
    short = _rewrite(path, tmp_path / "short.npz", lambda m, h: m.update(wrench=m["wrench"][:-3]))
    with pytest.raises(ValueError, match="short.npz: inconsistent DemoSet file: array 'wrench'"):
        DemoSet.load(short)
    lengths = _rewrite(path, tmp_path / "len.npz", lambda m, h: h["demos"][0].update(length=5))
    with pytest.raises(ValueError, match="len.npz: inconsistent DemoSet file: offsets"):
        DemoSet.load(lengths)
    belief = _rewrite(path, tmp_path / "belief.npz", lambda m, h: h["demos"][0].update(has_belief=True))
    with pytest.raises(ValueError, match="belief.npz: inconsistent DemoSet file: array 'belief'"):
        DemoSet.load(belief)
    foreign = tmp_path / "foreign.npz"
    np.savez(foreign, a=np.zeros(3))
    with pytest.raises(ValueError, match="foreign.npz is not a DemoSet file: no 'metadata' member"):
        DemoSet.load(foreign)


def test_save_is_atomic_on_failure(demoset, tmp_path, monkeypatch):
    path = demoset.save(tmp_path / "set.npz")
    before = path.read_bytes()

    def fail(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", fail)
    with pytest.raises(OSError, match="disk full"):
        demoset[:1].save(path)
    assert path.read_bytes() == before  # the old file is intact
    assert [p.name for p in tmp_path.iterdir()] == ["set.npz"]  # and the temporary file is gone
    with pytest.raises(FileNotFoundError, match="does not exist"):
        demoset.save(tmp_path / "no" / "dir.npz")


def test_saved_file_is_a_plain_zip(demoset, tmp_path):
    path = demoset.save(tmp_path / "set.npz")
    with zipfile.ZipFile(path) as archive:
        assert archive.testzip() is None
        assert "metadata.npy" in archive.namelist()


# -- belief replay -------------------------------------------------------------------------------
class RecordingFilter:
    """A Filter that records the calls it receives and returns a belief from them."""

    def __init__(self) -> None:
        self.calls: list = []

    def reset(self, prior, rng) -> None:
        self.calls = [("reset", prior)]
        self.position = np.asarray(prior.centre, dtype=float).copy()
        self.count = 0

    def predict(self, velocity, dt) -> None:
        self.calls.append(("predict", np.array(velocity), dt))
        self.position = self.position + np.asarray(velocity) * dt

    def update(self, feature) -> float:
        self.calls.append(("update", feature))
        self.count += 1
        return 0.0

    def belief(self) -> Belief:
        return Belief(self.position, -float(self.count), self.position, np.eye(3))


def test_with_beliefs_replays_predict_then_update_from_the_start_region():
    d = make_demo(5, steps=40)
    f = RecordingFilter()
    out = DemoSet([d]).with_beliefs(f)[0]
    assert f.calls[0] == ("reset", DEFAULT_PRIOR)
    kinds = [c[0] for c in f.calls[1:]]
    assert kinds == ["predict", "update"] * len(d)
    np.testing.assert_array_equal(np.array([c[1] for c in f.calls[1::2]]), d.velocity)
    np.testing.assert_allclose([c[2] for c in f.calls[1::2]], d.intervals())
    assert [c[1] for c in f.calls[2::2]] == d.feature.tolist()
    expected = DEFAULT_PRIOR.centre + np.cumsum(d.velocity * d.intervals()[:, None], axis=0)
    np.testing.assert_allclose(out.belief[:, :3], expected)
    np.testing.assert_array_equal(out.belief[:, 3], -np.arange(1, len(d) + 1))
    assert d.belief is None  # the original is unchanged


def test_with_beliefs_factory_is_called_per_demonstration(demoset):
    seen = []

    def factory(demo):
        seen.append(demo.meta["socket"])
        return RecordingFilter()

    out = demoset[:2].with_beliefs(factory)
    assert seen == ["A", "B"] and all(d.belief is not None for d in out)
    with pytest.raises(ValueError, match="filter must be a Filter"):
        demoset.with_beliefs(42)
    with pytest.raises(ValueError, match="factory must return a Filter"):
        demoset.with_beliefs(lambda d: 42)


def test_with_beliefs_point_mass_filter_localises_the_plug():
    from pbdpomdp.estimation import Grid, PointMassFilter
    from pbdpomdp.world import World

    d = make_demo(0)
    out = d.with_beliefs(PointMassFilter(World.default("A"), Grid.standard()))
    # starts uncertain over the start region and ends concentrated near the true position at the edge
    assert out.belief[0, 3] > out.belief[-1, 3] + 3.0
    assert np.linalg.norm(out.belief[-1, :3] - d.true_position[-1]) < 0.04


def test_with_beliefs_on_worker_processes_equals_the_serial_replay(monkeypatch):
    from pbdpomdp.estimation import Grid, PointMassFilter
    from pbdpomdp.io import dataset
    from pbdpomdp.world import World

    pmf = PointMassFilter(World.default("A"), Grid.standard())
    demos = DemoSet([make_demo(i, steps=60) for i in range(5)])
    serial = demos.with_beliefs(pmf)
    monkeypatch.setattr(dataset, "_PARALLEL_REPLAY_SAMPLES", 0)  # a set this small would stay serial
    parallel = demos.with_beliefs(pmf, n_jobs=2)
    assert len(parallel) == 5
    for a, b in zip(serial, parallel):
        np.testing.assert_array_equal(a.belief, b.belief)
        np.testing.assert_array_equal(a.velocity, b.velocity)
    with pytest.raises(ValueError, match="n_jobs"):
        demos.with_beliefs(pmf, n_jobs=0)
