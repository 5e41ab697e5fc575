"""Bag export: topics and types a ROS user sees, round trips through ROS 1 and ROS 2 (sqlite3, mcap), atomicity.

Tolerances: with the default export (pose + twist) every float64 field comes back exactly; times to
1e-9 s (nanosecond stamps). Without the twist, velocities are differentiated from the poses: on
the straight segments of the scripted path they equal the true velocity to 1e-9 m/s, and only the
samples within the smoothing window (±0.03 s) of a kink (a stop against the wall or an edge) differ,
by at most the speed (0.05 m/s).
"""
from __future__ import annotations

import json

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from pbdpomdp.io.dataset import DEFAULT_PRIOR, DemoSet
from pbdpomdp.io.rosbag import (
    META_TOPIC, POSE_TOPIC, TWIST_TOPIC, WRENCH_TOPIC, export_bag, export_bags, import_bag, import_bags,
)

from .synthetic import make_demo

FORMATS = [("ros1", "sqlite3", "trial.bag"), ("ros2", "sqlite3", "trial"), ("ros2", "mcap", "trial")]
IDS = ["ros1", "ros2-sqlite3", "ros2-mcap"]


@pytest.fixture(scope="module")
def spinning():
    """A demonstration with angular velocity, tracking noise and a socket-edge contact."""
    return make_demo(3, spin=True)


def _read_all(path):
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        topics = {t: i.msgtype for t, i in reader.topics.items()}
        messages = {}
        for connection, ns, raw in reader.messages():
            messages.setdefault(connection.topic, []).append((ns, reader.deserialize(raw, connection.msgtype)))
    return topics, messages


def _without_import(meta):
    return {k: v for k, v in meta.items() if k != "import"}


@pytest.mark.parametrize("fmt, storage, name", FORMATS, ids=IDS)
def test_round_trip_is_exact_with_the_twist(spinning, tmp_path, fmt, storage, name):
    path = export_bag(spinning, tmp_path / name, format=fmt, storage=storage, epoch=1_700_000_000.0)
    back = import_bag(path)
    np.testing.assert_allclose(back.time, spinning.time, rtol=0, atol=1e-9)
    for field in ("velocity", "angular_velocity", "wrench", "true_position"):
        np.testing.assert_array_equal(getattr(back, field), getattr(spinning, field), err_msg=field)
    np.testing.assert_array_equal(back.feature, spinning.feature)
    assert back.belief is None
    assert (back.edge_at, back.connected_at) == (spinning.edge_at, spinning.connected_at)
    assert _without_import(back.meta) == spinning.meta
    info = back.meta["import"]
    assert info["velocity_from"] == "twist" and info["bias"] is None  # the exported wrench is tared
    assert info["dropped_nan"] == {"wrench": 0, "pose": 0, "twist": 0} and info["truncated"] is None


@pytest.mark.parametrize("compression", ["lz4", "bz2"])
def test_compressed_ros1_round_trip(spinning, tmp_path, compression):
    plain = export_bag(spinning, tmp_path / "plain.bag")
    packed = export_bag(spinning, tmp_path / "packed.bag", compression=compression)
    assert packed.stat().st_size < 0.8 * plain.stat().st_size
    back = import_bag(packed)
    np.testing.assert_array_equal(back.wrench, spinning.wrench)
    np.testing.assert_array_equal(back.true_position, spinning.true_position)


@pytest.mark.parametrize("fmt, storage, name", FORMATS, ids=IDS)
def test_bag_holds_the_documented_topics(spinning, tmp_path, fmt, storage, name):
    path = export_bag(spinning, tmp_path / name, format=fmt, storage=storage, epoch=100.0)
    topics, messages = _read_all(path)
    assert topics == {
        WRENCH_TOPIC: "geometry_msgs/msg/WrenchStamped", POSE_TOPIC: "geometry_msgs/msg/PoseStamped",
        TWIST_TOPIC: "geometry_msgs/msg/TwistStamped", META_TOPIC: "std_msgs/msg/String",
    }
    assert all(len(messages[t]) == len(spinning) for t in (WRENCH_TOPIC, POSE_TOPIC, TWIST_TOPIC))
    (ns, meta_msg), = messages[META_TOPIC]
    info = json.loads(meta_msg.data)
    assert info["meta"] == spinning.meta and info["pose_source"] == "true_position"
    assert info["edge_time"] == pytest.approx(spinning.time[spinning.edge_at])
    ns_w, wrench = messages[WRENCH_TOPIC][10]
    stamp = wrench.header.stamp
    assert stamp.sec * 10**9 + stamp.nanosec == ns_w == round((100.0 + spinning.time[10]) * 1e9)
    assert wrench.wrench.force.x == spinning.wrench[10, 0] and wrench.wrench.torque.z == spinning.wrench[10, 5]
    _, pose = messages[POSE_TOPIC][10]
    assert pose.pose.position.y == spinning.true_position[10, 1]
    q = pose.pose.orientation
    assert q.x**2 + q.y**2 + q.z**2 + q.w**2 == pytest.approx(1.0)


def test_pose_is_dead_reckoned_without_true_position_and_constant_without_rotation(tmp_path):
    demo = make_demo(6, steps=80).replace(true_position=None)
    path = export_bag(demo, tmp_path / "reckoned.bag", start_position=[0.45, 0.1, 0.1])
    _, messages = _read_all(path)
    positions = np.array([[m.pose.position.x, m.pose.position.y, m.pose.position.z] for _, m in messages[POSE_TOPIC]])
    expected = np.array([0.45, 0.1, 0.1]) + np.cumsum(demo.velocity * demo.intervals()[:, None], axis=0)
    np.testing.assert_allclose(positions, expected, rtol=0, atol=1e-12)
    quats = {(m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z, m.pose.orientation.w)
             for _, m in messages[POSE_TOPIC]}
    assert quats == {(0.0, 0.0, 0.0, 1.0)}
    back = import_bag(path)
    assert back.true_position is None  # dead-reckoned poses are not passed off as true positions
    np.testing.assert_array_equal(back.velocity, demo.velocity)
    default = export_bag(demo, tmp_path / "default_start.bag")
    _, messages = _read_all(default)
    first = messages[POSE_TOPIC][0][1].pose.position
    np.testing.assert_allclose([first.x, first.y, first.z], DEFAULT_PRIOR.centre + demo.velocity[0] * 0.01)


@pytest.mark.parametrize("fmt, storage, name", FORMATS, ids=IDS)
def test_differentiated_velocity_matches_the_true_velocity(spinning, tmp_path, fmt, storage, name):
    path = export_bag(spinning, tmp_path / name, format=fmt, storage=storage, twist=False)
    back = import_bag(path)
    assert back.meta["import"]["velocity_from"] == "differentiated_pose"
    np.testing.assert_array_equal(back.true_position, spinning.true_position)  # stamps coincide: exact
    true_velocity = np.diff(spinning.true_position, axis=0) / 0.01
    error = np.linalg.norm(back.velocity[1:] - true_velocity, axis=1)
    measured = np.linalg.norm(spinning.velocity[1:] - true_velocity, axis=1)
    assert np.percentile(error, 95) < 1e-9  # straight segments: exact
    assert np.mean(error > 1e-6) < 0.06  # only samples near the path's kinks differ ...
    assert error.max() < 0.05  # ... by less than the speed
    assert np.sqrt(np.mean(error**2)) < np.sqrt(np.mean(measured**2))  # closer to the truth than the tracker
    # angular velocity: the local fit's rate of the orientations
    np.testing.assert_allclose(back.angular_velocity[1:], spinning.angular_velocity[1:], rtol=0, atol=1e-4)


def test_differentiate_option_ignores_a_recorded_twist(spinning, tmp_path):
    path = export_bag(spinning, tmp_path / "t.bag")
    back = import_bag(path, differentiate=True)
    assert back.meta["import"]["velocity_from"] == "differentiated_pose"
    assert not np.array_equal(back.velocity, spinning.velocity)  # the tracker noise is gone
    with pytest.raises(ValueError, match="differentiate=True ignores twists"):
        import_bag(path, differentiate=True, twist_topic="/x")


@pytest.mark.parametrize("fmt", ["ros1", "ros2"])
def test_demoset_round_trip_through_a_directory_of_bags(demoset, tmp_path, fmt):
    paths = export_bags(demoset, tmp_path / "bags", format=fmt, storage="mcap")
    assert [p.name for p in paths] == ([f"trial_00{i}.bag" for i in range(3)] if fmt == "ros1" else
                                       [f"trial_00{i}" for i in range(3)])
    assert sorted(p.name for p in (tmp_path / "bags").iterdir()) == sorted([p.name for p in paths] + ["index.json"])
    index = json.loads((tmp_path / "bags" / "index.json").read_text())
    assert [entry["meta"]["teacher"] for entry in index["bags"]] == [1, 2, 3]
    result = import_bags([tmp_path / "bags"])
    assert result.ok and len(result.demos) == 3
    for original, back in zip(demoset, result.demos):
        np.testing.assert_allclose(back.time, original.time, rtol=0, atol=1e-9)
        np.testing.assert_array_equal(back.wrench, original.wrench)
        np.testing.assert_array_equal(back.velocity, original.velocity)
        np.testing.assert_array_equal(back.true_position, original.true_position)
        assert _without_import(back.meta) == original.meta
    # and the whole chain to one .npz file
    saved = DemoSet.load(result.demos.save(tmp_path / "set.npz"))
    assert saved == result.demos


def test_export_refuses_to_overwrite_and_replaces_on_request(demo, tmp_path):
    short = make_demo(8, steps=30)
    path = export_bag(short, tmp_path / "a.bag")
    with pytest.raises(FileExistsError, match="a.bag exists already"):
        export_bag(short, path)
    export_bag(short.replace(meta={"trial": 99}), path, overwrite=True)
    assert import_bag(path).meta["trial"] == 99
    ros2 = export_bag(short, tmp_path / "b", format="ros2")
    export_bag(short.replace(meta={"trial": 98}), ros2, format="ros2", overwrite=True)
    assert import_bag(ros2).meta["trial"] == 98
    export_bags([short], tmp_path / "dir")
    with pytest.raises(FileExistsError, match="already holds"):
        export_bags([short], tmp_path / "dir")


def test_export_failure_leaves_nothing(tmp_path):
    good = make_demo(9, steps=20)
    bad = good.replace(time=good.time - 5.0)  # negative ROS stamps: fails while writing
    with pytest.raises(ValueError, match="non-negative"):
        export_bag(bad, tmp_path / "x.bag")
    with pytest.raises(ValueError, match="non-negative"):  # the first bag was written, the second fails
        export_bags([good, bad], tmp_path / "set", format="ros2")
    assert list(tmp_path.iterdir()) == [tmp_path / "set"] and list((tmp_path / "set").iterdir()) == []


@pytest.mark.parametrize("kwargs, message", [
    ({"path": "x.db"}, "must end in .bag"),
    ({"storage": "zip"}, "storage must be"),
    ({"format": "ros3"}, "format must be"),
    ({"ros2_version": 7, "format": "ros2"}, "ros2_version must be 8 or 9"),
    ({"path": "nodir/x.bag"}, "does not exist"),
    ({"compression": "zstd"}, "compression must be"),
    ({"compression": "lz4", "format": "ros2", "path": "x"}, "ROS 1 bags only"),
])
def test_export_rejects_bad_arguments(tmp_path, kwargs, message):
    demo = make_demo(8, steps=10)
    path = tmp_path / kwargs.pop("path", "x.bag")
    with pytest.raises((ValueError, FileNotFoundError), match=message):
        export_bag(demo, path, format=kwargs.pop("format", "ros1"), **kwargs)
