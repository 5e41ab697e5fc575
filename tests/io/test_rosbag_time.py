"""Time as it enters from a bag: gaps (a paused recording, a clock stepped forward) split or cut the
demonstration, a clock stepping back is refused as such, and velocities differentiated from jittery,
unevenly sampled poses follow the true motion (the local quadratic fit's own slope).

The bags are written with rosbags as another tool would (:func:`tests.io.bags.gap_bag`): a 250 Hz
wrench and a 120 Hz pose stream of a plug that rests for 0.3 s, then moves at (0, −3, 2) cm/s, on an
epoch clock; the clock jumps forward by ``jump`` s after 1.5 s while the plug moves on (it is 2 cm
further along y when the recording resumes). The import of such bags through the CLI, with beliefs, is tested in
tests/cli/test_data_cli.py.
"""
from __future__ import annotations

import logging

import numpy as np
import pytest

from pbdpomdp.io.rosbag import BagError, ImportOptions, import_bag, import_bag_parts, import_bags

from .bags import EPOCH_NS, POSE, VELOCITY, WRENCH, Messages, gap_bag, paused_position, write_bag


@pytest.mark.parametrize("fmt, storage, name", [("ros1", "sqlite3", "paused.bag"), ("ros2", "sqlite3", "paused"),
                                                ("ros2", "mcap", "paused_mcap")])
def test_a_forward_clock_jump_splits_the_demonstration(tmp_path, caplog, fmt, storage, name):
    path, tw = gap_bag(tmp_path / name, 60.0, fmt=fmt, storage=storage)
    with caplog.at_level(logging.WARNING, logger="pbdpomdp.io.rosbag"):
        result = import_bags([path])
    assert result.ok and len(result.demos) == 2
    lines = [r.getMessage() for r in caplog.records if "clock jumps forward" in r.getMessage()]
    assert len(lines) == 1  # one line per bag, naming each stream's gap and its time
    assert f"by 60 s at t = 1.5 s on {WRENCH}" in lines[0] and f"on {POSE}" in lines[0]
    assert "split into 2 demonstrations" in lines[0]
    first, second = result.demos
    np.testing.assert_allclose(first.time, tw[tw < 2], atol=2e-9)
    np.testing.assert_allclose(second.time, tw[tw > 2], atol=2e-9)  # the bag's clock, kept
    for k, demo in enumerate((first, second)):
        assert demo.meta["import"]["part"] == {"index": k, "of": 2, "on_gap": "split"}
        assert [(g["topic"], round(g["at"], 6), round(g["length"], 6)) for g in demo.meta["import"]["gaps"]] == [
            (WRENCH, 1.5, 60.0), (POSE, 1.5, 60.0)]
        assert np.diff(demo.time).max() < 0.005  # nothing spans the pause
        moving = demo.time > 0.4
        np.testing.assert_allclose(demo.velocity[moving], np.broadcast_to(VELOCITY, (int(moving.sum()), 3)), atol=1e-6)
    # the plug moved 2 cm during the pause: no velocity carries it (it is not integrated across)
    np.testing.assert_allclose(second.true_position[0], paused_position(tw[tw > 2][:1], 60.0)[0], atol=1e-9)
    np.testing.assert_allclose(second.velocity[0], VELOCITY, atol=1e-6)
    assert first.meta["import"]["bias"] == second.meta["import"]["bias"]  # the first part's still samples


def test_cut_keeps_the_first_part_and_error_refuses(tmp_path, caplog):
    path, tw = gap_bag(tmp_path / "paused.bag", 60.0)
    with caplog.at_level(logging.WARNING, logger="pbdpomdp.io.rosbag"):
        cut = import_bag(path, on_gap="cut")
    np.testing.assert_allclose(cut.time, tw[tw < 2], atol=2e-9)
    assert cut.meta["import"]["part"] == {"index": 0, "of": 2, "on_gap": "cut"}
    assert f"cut there: kept the first part, {len(cut)} of {len(tw)} wrench samples" in caplog.text
    with pytest.raises(BagError, match=rf"paused.bag: clock jumps forward by 60 s at t = 1.5 s on {WRENCH} .*"
                                       r"pass on_gap='split' or 'cut' \(--on-gap split\|cut\)"):
        import_bag(path, on_gap="error")
    with pytest.raises(BagError, match=r"the bag holds 2 demonstrations; read them with import_bag_parts\(\)"):
        import_bag(path)  # one Demonstration cannot hold two parts
    assert [len(d) for d in import_bag_parts(path)] == [len(cut), len(tw) - len(cut)]
    with pytest.raises(ValueError, match="on_gap must be one of split, cut, error, got 'skip'"):
        ImportOptions(on_gap="skip")


def test_gaps_of_one_stream_and_what_is_not_a_gap(tmp_path):
    # the motion capture pauses for 2 s while the wrench goes on: its samples there have no motion
    path, tw = gap_bag(tmp_path / "pose_paused.bag", 2.0, wrench_pause=False)
    demos = import_bag_parts(path)
    assert len(demos) == 2 and [g["topic"] for g in demos[0].meta["import"]["gaps"]] == [POSE]
    assert demos[0].time[-1] <= 1.5 + 1e-9 and demos[1].time[0] >= 3.5 - 1e-9
    assert all(np.diff(d.time).max() < 0.005 for d in demos)
    # the wrench pauses while the motion capture goes on: split as well, the poses cover both ends
    path, _ = gap_bag(tmp_path / "wrench_paused.bag", 2.0, pose_pause=False)
    assert [g["topic"] for g in import_bag_parts(path)[1].meta["import"]["gaps"]] == [WRENCH]
    # 0.3 s without messages is below the 0.5 s floor: not a gap
    path, tw = gap_bag(tmp_path / "short.bag", 0.3)
    demo = import_bag(path)
    assert len(demo) == len(tw) and demo.meta["import"]["gaps"] == [] and demo.meta["import"]["part"] is None


def test_a_clock_jump_back_is_an_error_worded_as_such(tmp_path):
    m = Messages("ros2")
    tw = np.r_[np.arange(0.0, 1.0, 0.004), np.arange(0.0, 1.0, 0.004) + 0.5]  # steps back 0.496 s after 1 s
    ns = EPOCH_NS + np.rint(tw * 1e9).astype(np.int64)
    order = EPOCH_NS + np.arange(len(tw)) * 4_000_000  # received in order: bag times increase
    path = write_bag(tmp_path / "ntp", "ros2", {
        WRENCH: ("geometry_msgs/msg/WrenchStamped", [(int(b), m.wrench_stamped(int(n), np.zeros(6))) for b, n in zip(order, ns)]),
        "/optitrack/plug/twist": ("geometry_msgs/msg/TwistStamped",
                                  [(int(b), m.twist_stamped(int(b), [0, 0, 0], [0, 0, 0])) for b in order]),
    })
    with pytest.raises(BagError, match=rf"ntp: clock jumps back by 0.496 s at t = 0.996 s on {WRENCH}: sample 250"):
        import_bag(path)


def test_velocity_from_jittery_uneven_poses_is_the_local_fits_slope(tmp_path):
    """120 Hz poses, unevenly spaced (each interval 0.7..1.3 periods) with 0.2 mm of tracking noise, of
    a plug rocking vertically (z = 2.5 mm sin(π t), true sd of ż 0.555 cm/s): the difference of
    smoothed positions at the 250 Hz wrench rate gave an sd of 0.85 cm/s (RMS error 6.4 mm/s); the
    fit's own slope gives 0.64 cm/s (3.2 mm/s). Over seeds 0..9 these are 0.78..0.86 cm/s
    (5.4..6.6 mm/s) before and 0.63..0.67 cm/s (2.9..3.5 mm/s) now, so the bounds keep a margin."""
    rng = np.random.default_rng(0)
    m = Messages("ros1")
    tw = np.sort(np.arange(0.0, 4.0, 0.004) + rng.uniform(-4e-4, 4e-4, 1000))
    tw[0] = 0.0
    tp = np.cumsum(rng.uniform(0.7, 1.3, 500) / 120.0) - 0.02
    tp = tp[tp < 4.02]

    def position(t):
        return np.stack([0.45 + 0 * t, 0.15 - 0.01 * t, 0.10 + 0.0025 * np.sin(np.pi * t)], axis=1)

    true_vz = 0.0025 * np.pi * np.cos(np.pi * tw)
    measured = position(tp) + 2e-4 * rng.standard_normal((len(tp), 3))
    path = write_bag(tmp_path / "mocap.bag", "ros1", {
        WRENCH: ("geometry_msgs/msg/WrenchStamped",
                 [(int(n), m.wrench_stamped(int(n), np.zeros(6))) for n in EPOCH_NS + np.rint(tw * 1e9).astype(np.int64)]),
        POSE: ("geometry_msgs/msg/PoseStamped",
               [(int(n), m.pose_stamped(int(n), p, [0, 0, 0, 1]))
                for n, p in zip(EPOCH_NS + np.rint(tp * 1e9).astype(np.int64), measured)]),
    })
    demo = import_bag(path, remove_bias=False)
    assert demo.meta["import"]["velocity_from"] == "differentiated_pose"
    sd, true_sd = demo.velocity[:, 2].std(), true_vz.std()
    assert 0.0055 < true_sd < 0.0057
    assert true_sd < sd < 1.25 * true_sd  # 0.64 cm/s (the difference of smoothed positions: 0.85)
    assert np.sqrt(np.mean((demo.velocity[:, 2] - true_vz) ** 2)) < 0.0045  # 3.2 mm/s (was 6.4)
    np.testing.assert_allclose(demo.velocity[:, 1].mean(), -0.01, atol=5e-4)
    # the slope of the local fit in the middle of each interval: dead-reckoning stays on the path
    reckoned = demo.true_position[0] + np.cumsum(demo.velocity * demo.intervals()[:, None], axis=0)
    assert np.abs(reckoned[-1] - position(tw[-1:])[0]).max() < 1e-3


def test_a_motion_clock_stepping_1e6_s_forward_alone_keeps_the_covered_part(tmp_path, caplog):
    # the motion-capture machine's clock steps 1e6 s forward at 1.5 s while the wrench runs on: the
    # wrench samples after it have no pose on their clock, so the part before the step is kept, fast
    m = Messages("ros1")
    tw, tp = np.arange(0.0, 3.0, 0.004), np.arange(0.0, 3.0, 1 / 120)
    stamped = np.where(tp > 1.5, tp + 1e6, tp)
    ns = lambda t: int(EPOCH_NS + round(t * 1e9))  # noqa: E731
    path = write_bag(tmp_path / "mocap_clock.bag", "ros1", {
        WRENCH: ("geometry_msgs/msg/WrenchStamped", [(ns(t), m.wrench_stamped(ns(t), np.zeros(6))) for t in tw]),
        POSE: ("geometry_msgs/msg/PoseStamped", [(ns(t), m.pose_stamped(ns(s), [0.45, 0.15 - 0.01 * t, 0.1], [0, 0, 0, 1]))
                                                 for t, s in zip(tp, stamped)]),
    })
    with caplog.at_level(logging.WARNING, logger="pbdpomdp.io.rosbag"):
        result = import_bags([path])
    assert result.ok and len(result.demos) == 1
    demo = result.demos[0]
    assert demo.time[-1] <= 1.5 + 1e-9 and len(demo) == int(np.sum(tw <= 1.5 + 1e-9))
    assert demo.meta["import"]["part"] == {"index": 0, "of": 1, "on_gap": "split"}
    np.testing.assert_allclose(demo.velocity[10:, 1], -0.01, atol=1e-6)
    said = [r.getMessage() for r in caplog.records if "clock jumps forward" in r.getMessage()]
    assert len(said) == 1 and f"by 1e+06 s at t = 1.5 s on {POSE}" in said[0]
    assert f"only one part holds wrench samples: kept it, {len(demo)} of {len(tw)}" in said[0]
