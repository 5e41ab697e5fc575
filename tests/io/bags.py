"""Writing arbitrary bags with rosbags in the tests, as "another tool" would (independent of our exporter)."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from rosbags.typesys import Stores, get_typestore

STORES = {"ros1": Stores.ROS1_NOETIC, "ros2": Stores.ROS2_HUMBLE}


class Messages:
    """Builders of stamped geometry messages for one ROS version."""

    def __init__(self, fmt: str) -> None:
        self.fmt = fmt
        self.store = get_typestore(STORES[fmt])
        self.types = self.store.types
        self.seq = 0

    def header(self, ns: int, frame: str = "mocap"):
        Time, Header = self.types["builtin_interfaces/msg/Time"], self.types["std_msgs/msg/Header"]
        stamp = Time(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))
        self.seq += 1
        if self.fmt == "ros1":
            return Header(seq=self.seq, stamp=stamp, frame_id=frame)
        return Header(stamp=stamp, frame_id=frame)

    def vector(self, v):
        return self.types["geometry_msgs/msg/Vector3"](x=float(v[0]), y=float(v[1]), z=float(v[2]))

    def wrench(self, w):
        return self.types["geometry_msgs/msg/Wrench"](force=self.vector(w[:3]), torque=self.vector(w[3:]))

    def wrench_stamped(self, ns, w):
        return self.types["geometry_msgs/msg/WrenchStamped"](header=self.header(ns, "ft"), wrench=self.wrench(w))

    def pose_stamped(self, ns, p, q):
        t = self.types
        pose = t["geometry_msgs/msg/Pose"](
            position=t["geometry_msgs/msg/Point"](x=float(p[0]), y=float(p[1]), z=float(p[2])),
            orientation=t["geometry_msgs/msg/Quaternion"](x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])),
        )
        return t["geometry_msgs/msg/PoseStamped"](header=self.header(ns), pose=pose)

    def transform_stamped(self, ns, p, q):
        t = self.types
        transform = t["geometry_msgs/msg/Transform"](
            translation=self.vector(p),
            rotation=t["geometry_msgs/msg/Quaternion"](x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])),
        )
        return t["geometry_msgs/msg/TransformStamped"](header=self.header(ns), child_frame_id="plug", transform=transform)

    def twist_stamped(self, ns, v, w):
        t = self.types
        twist = t["geometry_msgs/msg/Twist"](linear=self.vector(v), angular=self.vector(w))
        return t["geometry_msgs/msg/TwistStamped"](header=self.header(ns), twist=twist)

    def string(self, text: str):
        return self.types["std_msgs/msg/String"](data=text)

    def imu(self, ns):
        t = self.types
        return t["sensor_msgs/msg/Imu"](
            header=self.header(ns),
            orientation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
            orientation_covariance=np.zeros(9), angular_velocity=self.vector([0, 0, 0]),
            angular_velocity_covariance=np.zeros(9), linear_acceleration=self.vector([0, 0, 0]),
            linear_acceleration_covariance=np.zeros(9),
        )


def write_bag(path: Path, fmt: str, topics: dict[str, tuple[str, list[tuple[int, object]]]],
              storage: str = "sqlite3") -> Path:
    """Write ``{topic: (msgtype, [(bag_time_ns, message), ...])}`` to a bag (messages sorted by bag time)."""
    store = get_typestore(STORES[fmt])
    if fmt == "ros1":
        from rosbags.rosbag1 import Writer

        writer = Writer(path)
        serialize = store.serialize_ros1
    else:
        from rosbags.rosbag2 import StoragePlugin, Writer

        writer = Writer(path, version=9, storage_plugin={"sqlite3": StoragePlugin.SQLITE3, "mcap": StoragePlugin.MCAP}[storage])
        serialize = store.serialize_cdr
    with writer:
        connections = {topic: writer.add_connection(topic, msgtype, typestore=store)
                       for topic, (msgtype, _) in topics.items()}
        queue = sorted(((ns, topic, msg) for topic, (_, msgs) in topics.items() for ns, msg in msgs),
                       key=lambda item: item[0])
        for ns, topic, msg in queue:
            writer.write(connections[topic], int(ns), serialize(msg, topics[topic][0]))
    return path


def meta_message(messages: Messages, ns: int, meta: dict) -> tuple[int, object]:
    return ns, messages.string(json.dumps(meta))


# -- a bag whose clock jumps forward -------------------------------------------------------------
# A 250 Hz wrench and a 120 Hz pose stream of a plug that rests for 0.3 s, then moves at VELOCITY, on
# an epoch clock; the clock jumps forward by ``jump`` s after 1.5 s while the plug moves on (it is
# PAUSE_SHIFT further along when the recording resumes).
EPOCH_NS = 1_700_000_000_000_000_000
WRENCH = "/ft_sensor/wrench"
POSE = "/optitrack/plug/pose"
TWIST = "/optitrack/plug/twist"
VELOCITY = np.array([0.0, -0.03, 0.02])  # m/s, after the first 0.3 s
PAUSE_SHIFT = np.array([0.0, -0.02, 0.0])  # m the plug moves while the recording is paused


def paused_position(t: np.ndarray, jump: float) -> np.ndarray:
    """The plug's position (m) at bag time t (s since the first stamp)."""
    before = np.clip(np.where(t > 1.5 + jump / 2, t - jump, t) - 0.3, 0.0, None)
    return np.array([0.45, 0.15, 0.10]) + before[:, None] * VELOCITY + (t > 1.5 + jump / 2)[:, None] * PAUSE_SHIFT


def gap_bag(path: Path, jump: float, *, wrench_pause: bool = True, pose_pause: bool = True, twist: bool = False,
            fmt: str = "ros1", storage: str = "sqlite3") -> tuple[Path, np.ndarray]:
    """A bag (``fmt`` ros1 or ros2, a ROS 2 bag in ``storage`` sqlite3 or mcap) whose clock jumps
    forward by ``jump`` s at t = 1.5 s on the paused streams (and, with ``twist``, a twist stream of
    the true velocity at the pose times); returns the path and the wrench times (s since the first
    stamp)."""
    m = Messages(fmt)

    def times(rate: float, paused: bool) -> np.ndarray:
        first = np.arange(0.0, 1.5 + 1e-9, 1.0 / rate)
        if paused:
            return np.r_[first, 1.5 + jump + np.arange(0.0, 1.5, 1.0 / rate)]
        return np.r_[first, np.arange(first[-1] + 1.0 / rate, 3.0 + jump, 1.0 / rate)]

    tw, tp = times(250.0, wrench_pause), times(120.0, pose_pause)
    ns_w = EPOCH_NS + np.rint(tw * 1e9).astype(np.int64)
    ns_p = EPOCH_NS + np.rint(tp * 1e9).astype(np.int64)
    topics = {
        WRENCH: ("geometry_msgs/msg/WrenchStamped", [(int(n), m.wrench_stamped(int(n), np.zeros(6))) for n in ns_w]),
        POSE: ("geometry_msgs/msg/PoseStamped",
               [(int(n), m.pose_stamped(int(n), p, [0, 0, 0, 1])) for n, p in zip(ns_p, paused_position(tp, jump))]),
    }
    if twist:
        moving = (np.where(tp > 1.5 + jump / 2, tp - jump, tp) > 0.3)[:, None] * VELOCITY
        topics[TWIST] = ("geometry_msgs/msg/TwistStamped",
                         [(int(n), m.twist_stamped(int(n), v, [0, 0, 0])) for n, v in zip(ns_p, moving)])
    write_bag(path, fmt, topics, storage)
    return path, tw
