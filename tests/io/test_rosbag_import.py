"""Bag import: a bag from "another tool" (other topics, 250 Hz wrench, 120 Hz jittered poses, no twist,
motion-capture frame, sensor bias) and every kind of bad input.

The foreign bag's truth is a continuous path (the scripted search, piecewise linear, held still for
0.5 s first) and a rocking orientation; poses carry 0.1 mm of tracking noise. Tolerances (stated in
the asserts): positions within 0.6 mm; the differentiated velocity within 7 mm/s RMS of the true
velocity away from the path's kinks, 10 mm/s RMS overall; angular velocity within 0.05 rad/s RMS;
the bias within 0.02 N; the feature as computed from the noise-free, unbiased wrench on ≥ 98 % of the
samples; the dead-reckoned path within 5 mm of the truth at the end.
"""
from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pbdpomdp.io.rosbag import BagError, ImportOptions, export_bag, find_bags, import_bag, import_bags
from pbdpomdp.world import World, feature_from_wrench

from .bags import Messages, meta_message, write_bag
from .synthetic import make_demo, wrench_model

EPOCH_NS = 1_700_000_000_123_456_789
MOCAP_ROTATION = Rotation.from_euler("xyz", [90.0, 0.0, 30.0], degrees=True)  # mocap -> wall
MOCAP_TRANSLATION = np.array([1.0, -0.5, 0.8])
BIAS = np.array([0.3, -0.2, 0.5, 0.01, -0.02, 0.005])
WRENCH = "/netft/data"
POSE = "/vrpn_client_node/plug/pose"


class Truth:
    """The continuous motion behind the foreign bag, in the wall frame."""

    def __init__(self) -> None:
        demo = make_demo(4)
        self.knots = np.r_[0.0, 0.49 + 0.01 * np.arange(1, len(demo) + 1)]
        self.points = np.vstack([[0.45, 0.15, 0.10], demo.true_position])
        self.duration = float(self.knots[-1])

    def position(self, t):
        return np.stack([np.interp(t, self.knots, self.points[:, a]) for a in range(3)], axis=1)

    def velocity(self, t):
        slopes = np.diff(self.points, axis=0) / np.diff(self.knots)[:, None]
        segment = np.clip(np.searchsorted(self.knots, t, side="right") - 1, 0, len(slopes) - 1)
        return slopes[segment]

    def near_kink(self, t, width=0.06):
        slopes = np.diff(self.points, axis=0) / np.diff(self.knots)[:, None]
        kinks = self.knots[1:-1][np.linalg.norm(np.diff(slopes, axis=0), axis=1) > 1e-6]
        return np.min(np.abs(t[:, None] - kinks[None, :]), axis=1) < width

    @staticmethod
    def rotation(t):
        return Rotation.from_rotvec(np.outer(0.2 * np.sin(2 * np.pi * 0.3 * t), [1.0, 0.0, 0.0]))

    @staticmethod
    def angular_velocity(t):
        omega = np.zeros((len(t), 3))
        omega[:, 0] = 0.2 * 2 * np.pi * 0.3 * np.cos(2 * np.pi * 0.3 * t)
        return omega


TRUTH = Truth()


def jittered(rate, duration, jitter, rng):
    t = np.arange(0.0, duration, 1.0 / rate)
    return np.sort(t + rng.uniform(-jitter, jitter, len(t)).clip(-0.45 / rate, 0.45 / rate))


def foreign_bag(path: Path, fmt="ros1", storage="sqlite3", *, pose_type="PoseStamped", seed=0, pose_until=None,
                nan_wrench=(), nan_pose=(), swap_wrench=None, extra_topic=True, pose_noise=1e-4):
    """Write the foreign bag; returns (path, wrench times (s), noise-free unbiased wrench)."""
    rng = np.random.default_rng(seed)
    world = World.default("A")
    m = Messages(fmt)
    tw = jittered(250.0, TRUTH.duration, 0.0005, rng)
    tp = jittered(120.0, TRUTH.duration if pose_until is None else pose_until, 0.001, rng)
    clean = wrench_model(world.contact_feature(TRUTH.position(tw)), rng, noise=0.0)
    measured = clean + BIAS + 0.05 * rng.standard_normal(clean.shape)
    measured[list(nan_wrench), 1] = np.nan
    # what the motion capture reports: the wall-frame pose seen from its own frame
    p_mocap = MOCAP_ROTATION.inv().apply(TRUTH.position(tp) - MOCAP_TRANSLATION) + pose_noise * rng.standard_normal((len(tp), 3))
    q_mocap = (MOCAP_ROTATION.inv() * TRUTH.rotation(tp)).as_quat()
    p_mocap[list(nan_pose), 0] = np.nan
    ns_w = EPOCH_NS + np.rint(tw * 1e9).astype(np.int64)
    ns_p = EPOCH_NS + np.rint(tp * 1e9).astype(np.int64)
    stamps_w = ns_w.copy()  # header stamps; the bag (receive) times stay in order
    if swap_wrench is not None:
        stamps_w[[swap_wrench, swap_wrench + 1]] = stamps_w[[swap_wrench + 1, swap_wrench]]
    latency = 2_000_000  # bag (receive) times lag the header stamps by 2 ms
    pose_msg = m.pose_stamped if pose_type == "PoseStamped" else m.transform_stamped
    topics = {
        WRENCH: ("geometry_msgs/msg/WrenchStamped", [(ns + latency, m.wrench_stamped(h, w)) for ns, h, w in zip(ns_w, stamps_w, measured)]),
        POSE: (f"geometry_msgs/msg/{pose_type}", [(ns + latency, pose_msg(ns, p, q)) for ns, p, q in zip(ns_p, p_mocap, q_mocap)]),
    }
    if extra_topic:
        topics["/imu/data"] = ("sensor_msgs/msg/Imu", [(int(ns_w[0]) + latency, m.imu(int(ns_w[0])))])
    write_bag(path, fmt, topics, storage)
    return path, tw, clean


FOREIGN = ImportOptions(wrench_topic=WRENCH, pose_topic=POSE,
                        transform=(MOCAP_ROTATION.as_matrix(), MOCAP_TRANSLATION))


@pytest.mark.parametrize("fmt, storage, name, pose_type", [
    ("ros1", "sqlite3", "lab.bag", "PoseStamped"),
    ("ros2", "mcap", "lab", "TransformStamped"),
    ("ros2", "sqlite3", "lab", "PoseStamped"),
], ids=["ros1-pose", "ros2-mcap-transform", "ros2-sqlite3-pose"])
def test_foreign_bag_imports_with_the_right_flags(tmp_path, fmt, storage, name, pose_type):
    path, tw, clean = foreign_bag(tmp_path / name, fmt, storage, pose_type=pose_type)
    demo = import_bag(path, FOREIGN)
    # the wrench clock: 250 Hz, jittered, relative to the first wrench stamp
    assert len(demo) == len(tw)
    np.testing.assert_allclose(demo.time, tw - tw[0], rtol=0, atol=2e-9)
    # positions in the wall frame
    truth = TRUTH.position(tw)
    assert np.abs(demo.true_position - truth).max() < 6e-4
    # velocity: the slope of the local quadratic fit of the 120 Hz poses
    error = np.linalg.norm(demo.velocity - TRUTH.velocity(tw), axis=1)
    away = ~TRUTH.near_kink(tw)
    assert np.sqrt(np.mean(error[away] ** 2)) < 7e-3
    assert np.sqrt(np.mean(error**2)) < 1e-2
    reckoned = demo.true_position[0] + np.cumsum(demo.velocity * demo.intervals()[:, None], axis=0)
    assert np.linalg.norm(reckoned[-1] - truth[-1]) < 5e-3
    # angular velocity: the local fit's rate of the orientations, in the wall frame
    omega_error = np.linalg.norm(demo.angular_velocity - TRUTH.angular_velocity(tw), axis=1)
    assert np.sqrt(np.mean(omega_error**2)) < 0.05
    # the bias is estimated from the 0.5 s of stillness and removed
    np.testing.assert_allclose(demo.meta["import"]["bias"], BIAS, atol=0.02)
    assert np.mean(demo.feature == feature_from_wrench(clean)) >= 0.98
    assert demo.meta["import"]["velocity_from"] == "differentiated_pose"
    assert demo.meta["source"] == "rosbag" and demo.meta["import"]["file"] == str(path)
    assert demo.meta["import"]["all_topics"]["/imu/data"] == "sensor_msgs/msg/Imu"


def test_foreign_bag_beliefs_localise_the_plug(tmp_path):
    from pbdpomdp.estimation import PointMassFilter

    path, tw, _ = foreign_bag(tmp_path / "lab.bag")
    demo = import_bag(path, FOREIGN, meta={"socket": "A"}).with_beliefs(PointMassFilter(World.default("A")))
    assert demo.meta["socket"] == "A"
    assert demo.belief[0, 3] > demo.belief[-1, 3] + 3.0  # the entropy falls
    # at the socket's side edge the plug's depth (x) and its y are known; z only to the socket's height
    error = np.abs(demo.belief[-1, :3] - TRUTH.position(tw[-1:])[0])
    assert error[0] < 0.01 and error[1] < 0.01 and error[2] < 0.06  # socket half-height 0.0425 + a cell + tip


def test_without_the_flags_the_missing_topic_is_named_with_what_is_there(tmp_path):
    path, _, _ = foreign_bag(tmp_path / "lab.bag")
    with pytest.raises(BagError) as caught:
        import_bag(path)
    message = str(caught.value)
    assert message.startswith(f"{path}: no wrench topic '/ft_sensor/wrench'")
    assert f"{WRENCH} [geometry_msgs/msg/WrenchStamped" in message
    assert f"{POSE} [geometry_msgs/msg/PoseStamped" in message and "/imu/data [sensor_msgs/msg/Imu, 1 msgs]" in message
    with pytest.raises(BagError, match="no motion stream: neither pose topic '/optitrack/plug/pose'"):
        import_bag(path, wrench_topic=WRENCH)
    with pytest.raises(BagError, match="no twist topic '/mocap/twist'; topics present"):
        import_bag(path, FOREIGN, twist_topic="/mocap/twist")


def test_unknown_message_types_are_named(tmp_path):
    path, _, _ = foreign_bag(tmp_path / "lab.bag")
    with pytest.raises(BagError, match="wrench topic '/imu/data' has message type sensor_msgs/msg/Imu, which is not "
                                       "supported; expected one of geometry_msgs/msg/WrenchStamped, geometry_msgs/msg/Wrench"):
        import_bag(path, FOREIGN, wrench_topic="/imu/data")
    with pytest.raises(BagError, match="pose topic '/netft/data' has message type geometry_msgs/msg/WrenchStamped"):
        import_bag(path, FOREIGN, pose_topic=WRENCH)
    with pytest.raises(BagError, match="twist topic .* has message type geometry_msgs/msg/PoseStamped"):
        import_bag(path, FOREIGN, twist_topic=POSE)


def test_unstamped_wrench_uses_bag_times_and_a_twist(tmp_path):
    m = Messages("ros1")
    ns = 5_000_000_000 + np.cumsum(np.full(40, 10_000_000))
    wrench = np.zeros((40, 6))
    wrench[25:, 0] = 3.0
    v = np.zeros((40, 3))
    v[25:, 1] = 0.02
    path = write_bag(tmp_path / "plain.bag", "ros1", {
        "/ft": ("geometry_msgs/msg/Wrench", [(int(n), m.wrench(w)) for n, w in zip(ns, wrench)]),
        "/twist": ("geometry_msgs/msg/TwistStamped", [(int(n), m.twist_stamped(int(n), vv, [0, 0, 0.1])) for n, vv in zip(ns, v)]),
    })
    demo = import_bag(path, wrench_topic="/ft", twist_topic="/twist")
    np.testing.assert_allclose(demo.time, (ns - ns[0]) * 1e-9, atol=1e-12)
    np.testing.assert_array_equal(demo.velocity, v)
    np.testing.assert_array_equal(demo.angular_velocity[:, 2], 0.1)
    assert demo.true_position is None
    assert demo.feature[:25].tolist() == [0] * 25 and set(demo.feature[25:]) == {1}
    assert demo.meta["import"]["bias"] == [0.0] * 6  # removed from still samples: the sensor read zero


# -- bad input ----------------------------------------------------------------------------------
def _exported(tmp_path, name="good.bag", **kwargs):
    return export_bag(make_demo(11, steps=60), tmp_path / name, **kwargs)


@pytest.mark.parametrize("name, kwargs, cut", [
    ("cut.bag", {}, 0.5), ("cut.bag", {}, 0.98), ("cut", {"format": "ros2"}, 0.5),
    ("cut", {"format": "ros2", "storage": "mcap"}, 0.5), ("cut", {"format": "ros2", "storage": "mcap"}, 0.9),
], ids=["ros1-half", "ros1-tail", "ros2-sqlite3", "ros2-mcap-half", "ros2-mcap-tail"])
def test_truncated_bags_raise_naming_the_file(tmp_path, name, kwargs, cut):
    path = _exported(tmp_path, name, **kwargs)
    target = path if path.is_file() else next(p for p in path.iterdir() if p.suffix in (".db3", ".mcap"))
    data = target.read_bytes()
    target.write_bytes(data[: int(len(data) * cut)])
    with pytest.raises(BagError) as caught:
        import_bag(path)
    assert str(caught.value).startswith(str(path)) and ("truncated or corrupt" in str(caught.value) or "empty" in str(caught.value))


def test_corrupt_bags_raise_naming_the_file(tmp_path):
    garbage = tmp_path / "noise.bag"
    garbage.write_bytes(np.random.default_rng(0).bytes(5000))
    with pytest.raises(BagError, match="noise.bag: cannot read the bag"):
        import_bag(garbage)
    ros2 = _exported(tmp_path, "dir", format="ros2")
    (ros2 / "metadata.yaml").write_text("rosbag2_bagfile_information: [unclosed")
    with pytest.raises(BagError, match=f"{ros2}: cannot read the bag"):
        import_bag(ros2)
    plain = tmp_path / "plain_dir"
    plain.mkdir()
    with pytest.raises(BagError, match="plain_dir: not a bag"):
        import_bag(plain)
    with pytest.raises(FileNotFoundError, match="missing.bag does not exist"):
        import_bag(tmp_path / "missing.bag")


def test_empty_bags(tmp_path):
    m = Messages("ros1")
    empty = write_bag(tmp_path / "empty.bag", "ros1", {})
    with pytest.raises(BagError, match="empty.bag: the bag is empty .*the bag has no topics"):
        import_bag(empty)
    no_messages = write_bag(tmp_path / "silent.bag", "ros1", {"/ft_sensor/wrench": ("geometry_msgs/msg/WrenchStamped", [])})
    with pytest.raises(BagError, match="silent.bag: the bag is empty"):
        import_bag(no_messages)
    no_wrench = write_bag(tmp_path / "nowrench.bag", "ros1", {
        "/ft_sensor/wrench": ("geometry_msgs/msg/WrenchStamped", []),
        "/optitrack/plug/pose": ("geometry_msgs/msg/PoseStamped", [(10, m.pose_stamped(10, [0, 0, 0], [0, 0, 0, 1]))]),
    })
    with pytest.raises(BagError, match="wrench topic '/ft_sensor/wrench' holds no messages"):
        import_bag(no_wrench)
    ros2_empty = write_bag(tmp_path / "empty2", "ros2", {})
    with pytest.raises(BagError, match="empty2: the bag is empty"):
        import_bag(ros2_empty)


def test_non_monotonic_stamps(tmp_path):
    path, _, _ = foreign_bag(tmp_path / "lab.bag", swap_wrench=700)
    with pytest.raises(BagError, match=r"lab.bag: clock jumps back by 0.003\d+ s at t = 2.80\d+ s on /netft/data: "
                                       r"sample 701 is stamped .* before sample 700 .*time stamps must strictly increase"):
        import_bag(path, FOREIGN)


def test_nan_samples_are_dropped_counted_and_logged(tmp_path, caplog):
    path, tw, _ = foreign_bag(tmp_path / "lab.bag", nan_wrench=(300, 301, 900), nan_pose=(200, 201))
    with caplog.at_level(logging.WARNING, logger="pbdpomdp.io.rosbag"):
        demo = import_bag(path, FOREIGN)
    assert demo.meta["import"]["dropped_nan"] == {"wrench": 3, "pose": 2}
    assert len(demo) == len(tw) - 3 and np.all(np.isfinite(demo.wrench))
    assert "dropped 3 sample(s) holding NaN/inf on /netft/data" in caplog.text
    assert "dropped 2 sample(s) holding NaN/inf on /vrpn_client_node/plug/pose" in caplog.text
    assert np.abs(demo.true_position - TRUTH.position(np.delete(tw, [300, 301, 900]))).max() < 6e-4


def test_pose_stream_that_stops_early(tmp_path, caplog):
    path, tw, _ = foreign_bag(tmp_path / "lab.bag", pose_until=8.0)
    with pytest.raises(BagError, match=r"lab.bag: motion topic '/vrpn_client_node/plug/pose' covers \[.*\] s but the "
                                       r"wrench runs .* wrench samples are not covered .*truncate=True"):
        import_bag(path, FOREIGN)
    with caplog.at_level(logging.WARNING, logger="pbdpomdp.io.rosbag"):
        demo = import_bag(path, FOREIGN, truncate=True)
    info = demo.meta["import"]["truncated"]
    assert info["dropped_before"] == 0 and info["dropped_after"] == len(tw) - len(demo) > 0
    assert 7.98 < demo.time[-1] < 8.03
    assert "truncated" in caplog.text
    # the last samples lie up to 1.5 pose periods past the last pose, where the position is held
    assert np.abs(demo.true_position - TRUTH.position(tw[: len(demo)])).max() < 1e-3


def test_bias_needs_still_samples(tmp_path):
    path = export_bag(make_demo(12, steps=60), tmp_path / "moving.bag")  # moves from its first sample
    demo = import_bag(path, remove_bias=False)
    assert demo.meta["import"]["bias"] is None
    with pytest.raises(BagError, match=r"moving.bag: no still samples \(speed <= 0.01 m/s\) in the first 0.2 s"):
        import_bag(path, remove_bias=True)


def test_other_meta_version_and_foreign_json_meta(tmp_path):
    m = Messages("ros1")
    ns = 1_000_000_000 + 10_000_000 * np.arange(30)

    def bag(name, meta):
        return write_bag(tmp_path / name, "ros1", {
            "/ft_sensor/wrench": ("geometry_msgs/msg/WrenchStamped", [(int(n), m.wrench_stamped(int(n), np.zeros(6))) for n in ns]),
            "/optitrack/plug/twist": ("geometry_msgs/msg/TwistStamped", [(int(n), m.twist_stamped(int(n), [0, 0, 0], [0, 0, 0])) for n in ns]),
            "/demonstration/meta": ("std_msgs/msg/String", [meta_message(m, int(ns[0]), meta)]),
        })

    with pytest.raises(BagError, match="v2.bag: meta message has pbdpomdp.demonstration version 2"):
        import_bag(bag("v2.bag", {"format": "pbdpomdp.demonstration", "version": 2}))
    demo = import_bag(bag("lab.bag", {"subject": "S07", "socket": "B"}))
    assert demo.meta["subject"] == "S07" and demo.meta["socket"] == "B"


def test_rotate_wrench_from_the_sensor_frame(tmp_path):
    m = Messages("ros2")
    t = 0.01 * np.arange(100)
    ns = 2_000_000_000 + np.rint(t * 1e9).astype(np.int64)
    rotation = Rotation.from_rotvec(np.outer(0.5 * t, [0.0, 0.0, 1.0]))
    world_force = np.tile([3.0, -2.0, 0.0], (100, 1))
    world_force[:30] = 0.0  # still and free at first: the bias is zero
    sensor = rotation.inv().apply(world_force)
    path = write_bag(tmp_path / "sensor", "ros2", {
        "/ft_sensor/wrench": ("geometry_msgs/msg/WrenchStamped",
                              [(int(n), m.wrench_stamped(int(n), np.r_[f, 0, 0, 0])) for n, f in zip(ns, sensor)]),
        "/optitrack/plug/pose": ("geometry_msgs/msg/PoseStamped",
                                 [(int(n), m.pose_stamped(int(n), [0.45, 0.0, 0.1], q)) for n, q in zip(ns, rotation.as_quat())]),
    })
    demo = import_bag(path, rotate_wrench=True)
    np.testing.assert_allclose(demo.wrench[:, :3], world_force, atol=1e-9)
    np.testing.assert_allclose(demo.angular_velocity[:, 2], 0.5, atol=1e-5)  # quaternion smoothing at the ends
    assert set(demo.feature[30:]) == {1 | 2}  # surface, and F_y < 0: an obstacle on the plug's +y side
    with pytest.raises(BagError, match="rotate_wrench needs a pose stream"):
        import_bag(_twist_only(tmp_path), rotate_wrench=True)


def _twist_only(tmp_path):
    m = Messages("ros1")
    ns = 1_000_000_000 + 10_000_000 * np.arange(20)
    return write_bag(tmp_path / "twist_only.bag", "ros1", {
        "/ft_sensor/wrench": ("geometry_msgs/msg/WrenchStamped", [(int(n), m.wrench_stamped(int(n), np.zeros(6))) for n in ns]),
        "/optitrack/plug/twist": ("geometry_msgs/msg/TwistStamped", [(int(n), m.twist_stamped(int(n), [0, 0, 0], [0, 0, 0])) for n in ns]),
    })


# -- many files ---------------------------------------------------------------------------------
def test_multi_file_import_reports_bad_files_and_keeps_the_others(tmp_path, caplog):
    good = [_exported(tmp_path, f"good{i}.bag") for i in range(2)]
    bad = tmp_path / "broken.bag"
    bad.write_bytes(b"#ROSBAG V2.0\n" + bytes(100))
    ros2 = _exported(tmp_path, "good2", format="ros2")
    with caplog.at_level(logging.WARNING, logger="pbdpomdp.io.rosbag"):
        result = import_bags([good[0], bad, tmp_path / "missing.bag", good[1], ros2])
    assert len(result.demos) == 3 and not result.ok
    assert [d.meta["import"]["file"] for d in result.demos] == [str(good[0]), str(good[1]), str(ros2)]
    failed = [path for path, _ in result.errors]
    assert failed == [tmp_path / "missing.bag", bad]
    summary = result.summary()
    assert f"{bad}: cannot read the bag" in summary and "missing.bag does not exist" in summary
    with pytest.raises(ValueError, match="2 bag\\(s\\) failed to import"):
        result.raise_if_failed()
    assert "skipping" in caplog.text


def test_find_bags_expands_directories(tmp_path):
    folder = tmp_path / "session"
    folder.mkdir()
    for name in ("b.bag", "a.bag"):
        _exported(folder, name)
    _exported(folder, "c", format="ros2", storage="mcap")
    (folder / "notes.txt").write_text("not a bag")
    found, errors = find_bags([folder, tmp_path / "nothing", folder / "notes.txt"])
    assert [p.name for p in found] == ["a.bag", "b.bag", "c"] and len(errors) == 2
    assert "does not exist" in str(errors[0][1]) and "notes.txt: not a bag" in str(errors[1][1])
    empty = tmp_path / "empty_dir"
    empty.mkdir()
    assert "holds no bags" in str(find_bags([empty])[1][0][1])
    single = next((folder / "c").glob("*.mcap"))  # a bare ROS 2 storage file is a bag too
    assert find_bags([single])[0] == [single] and len(import_bag(single)) == 60


def test_index_entries_are_confined_to_their_folder(tmp_path):
    from pbdpomdp.io.rosbag import export_bags

    folder = tmp_path / "session"
    inside = export_bags([make_demo(13, steps=40), make_demo(14, steps=40)], folder)
    outside = _exported(tmp_path, "outside.bag")
    index = json.loads((folder / "index.json").read_text())
    index["bags"] += [{"file": "../outside.bag"}, {"file": str(outside)}, {"file": "sub/../../outside.bag"}]
    (folder / "index.json").write_text(json.dumps(index))
    found, errors = find_bags([folder])
    assert found == inside  # the outside bag is never read
    assert [path for path, _ in errors] == [folder / "index.json"] * 3
    messages = [str(error) for _, error in errors]
    assert messages[0] == (f"{folder / 'index.json'}: bag index entry 2 '../outside.bag' refused: a '..' component; "
                           f"the entries must name bags inside {folder}")
    assert f"entry 3 {str(outside)!r} refused: an absolute path" in messages[1]
    assert "entry 4 'sub/../../outside.bag' refused: a '..' component" in messages[2]
    assert all("\n" not in m for m in messages)
    result = import_bags([folder])
    assert len(result.demos) == 2 and len(result.errors) == 3


@pytest.mark.parametrize("kwargs, message", [
    ({"transform": np.eye(3)}, "4x4 matrix"),
    ({"transform": np.diag([1.0, 1.0, -1.0, 1.0])}, "proper rotation"),
    ({"transform": (np.eye(3), np.zeros(2))}, r"shapes \(3, 3\) and \(3,\)"),
    ({"transform": np.full((4, 4), np.nan)}, "finite"),
    ({"wrench_topic": ""}, "wrench_topic must be a non-empty topic name"),
    ({"bias_window": -1.0}, "bias_window must be a finite non-negative number"),
    ({"smoothing": float("inf")}, "smoothing must be"),
    ({"meta": {"x": object()}}, "meta must be a JSON-able dict"),
])
def test_import_options_are_validated(kwargs, message):
    with pytest.raises(ValueError, match=message):
        ImportOptions(**kwargs)


def test_transform_as_matrix_or_pair_agree():
    matrix = np.eye(4)
    matrix[:3, :3] = MOCAP_ROTATION.as_matrix()
    matrix[:3, 3] = MOCAP_TRANSLATION
    np.testing.assert_array_equal(ImportOptions(transform=matrix).transform, FOREIGN.transform)
