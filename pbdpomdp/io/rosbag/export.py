"""Writing demonstrations as ROS 1 / ROS 2 bags (rosbags 0.11, explicit typestores), atomically.

A lab records a demonstration (§4.3) as a bag with the force/torque sensor's wrench φ and the motion
capture's pose of the plug; :func:`export_bag` writes each :class:`~pbdpomdp.io.dataset.Demonstration`
as such a bag, and :func:`export_bags` a set of them with an ``index.json``. One message of each per
sample, stamped with the sample time (header stamp = bag time = ``epoch`` + t):

* ``/ft_sensor/wrench`` ``geometry_msgs/WrenchStamped`` — φ (N, N m), frame ``ft_sensor``;
* ``/optitrack/plug/pose`` ``geometry_msgs/PoseStamped`` — the true position when the demonstration
  has one, otherwise the position dead-reckoned from the measured velocity,
  p_t = p_{t−1} + ẋ_t Δt_t from ``start_position``; the orientation integrated from the measured
  angular velocity, q_t = exp(ω_t Δt_t) ⊗ q_{t−1} from the identity (constant when ω = 0);
* ``/optitrack/plug/twist`` ``geometry_msgs/TwistStamped`` — the measured ẋ and ω (optional, default on);
* ``/demonstration/meta`` ``std_msgs/String`` — one JSON message at the first stamp:
  ``{"format": "pbdpomdp.demonstration", "version": 1, "meta": {...}, "time_origin_ns",
  "edge_time", "connected_time", "pose_source", "wrench_tared", "frame"}``. A Demonstration's
  wrench is tared (the environments' contract), so ``wrench_tared`` is true and the import of our own
  bags removes no bias; ``time_origin_ns`` lets the import restore the demonstration's own times.

Each stream's messages are serialised at once by :func:`pbdpomdp.io.rosbag.codec.encode`;
:func:`export_bags` writes the bags on ``n_jobs`` worker processes
(:func:`pbdpomdp.io.rosbag._parallel.run_each`).
"""
from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, Literal

import numpy as np
from scipy.spatial.transform import Rotation

from pbdpomdp._atomic import UnsafePathError, move_into_place, staging_dir, write_text
from pbdpomdp.io.dataset import DEFAULT_PRIOR, DemoSet, Demonstration
from pbdpomdp.io.rosbag import codec
from pbdpomdp.io.rosbag._parallel import check_jobs, run_each
from pbdpomdp.io.rosbag.codec import (
    INDEX_FORMAT, INDEX_NAME, META_FORMAT, META_TOPIC, META_VERSION, POSE_STAMPED, POSE_TOPIC, STRING,
    TWIST_STAMPED, TWIST_TOPIC, WRENCH_STAMPED, WRENCH_TOPIC, BagFormat, Storage, bag_format, reference_typestore,
)
from pbdpomdp.io.rosbag.options import COLLECTED_ERRORS

__all__ = ["export_bag", "export_bags"]


def _integrate_orientation(omega: np.ndarray, dt: np.ndarray) -> np.ndarray:
    """Quaternions (T, 4) xyzw of q_t = exp(ω_t Δt_t) ⊗ q_{t−1}, q_{−1} = identity (world-frame ω)."""
    quats = np.empty((len(omega), 4))
    if not np.any(omega):
        quats[:] = [0.0, 0.0, 0.0, 1.0]
        return quats
    x, y, z, w = 0.0, 0.0, 0.0, 1.0
    for t, (a, b, c, d) in enumerate(Rotation.from_rotvec(omega * dt[:, None]).as_quat().tolist()):
        # Hamilton product (a, b, c, d) ⊗ (x, y, z, w), scalar last; renormalised against drift
        x, y, z, w = (d * x + a * w + b * z - c * y, d * y - a * z + b * w + c * x,
                      d * z + a * y - b * x + c * w, d * w - a * x - b * y - c * z)
        norm = math.sqrt(x * x + y * y + z * z + w * w)
        x, y, z, w = x / norm, y / norm, z / norm, w / norm
        quats[t] = (x, y, z, w)
    return quats


def _poses_of(demo: Demonstration, start_position: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, str]:
    dt = demo.intervals()
    if demo.true_position is not None:
        positions, source = np.asarray(demo.true_position), "true_position"
    else:
        start = DEFAULT_PRIOR.centre if start_position is None else np.asarray(start_position, dtype=float)
        if start.shape != (3,) or not np.all(np.isfinite(start)):
            raise ValueError(f"start_position must be a finite (3,) array, got {start_position!r}")
        positions, source = start + np.cumsum(demo.velocity * dt[:, None], axis=0), "integrated_velocity"
    return positions, _integrate_orientation(np.asarray(demo.angular_velocity), dt), source


def _write_messages(writer, fmt: BagFormat, demo: Demonstration, *, twist: bool, epoch_ns: int,
                    frame_id: str, start_position: np.ndarray | None) -> None:
    """Write the meta message and, per sample, the wrench, pose and (optionally) twist messages.

    Each stream's messages are serialised at once by :func:`pbdpomdp.io.rosbag.codec.encode` (the same
    bytes as rosbags' serialisers, which still write the one meta ``String``); the writer gets them
    in the same order as one by one: meta, then wrench, pose, twist of sample 0, of sample 1, ...
    """
    store = reference_typestore(fmt)
    serialize = store.serialize_ros1 if fmt == "ros1" else store.serialize_cdr
    kwargs = {"typestore": store}
    wrench_c = writer.add_connection(WRENCH_TOPIC, WRENCH_STAMPED, **kwargs)
    pose_c = writer.add_connection(POSE_TOPIC, POSE_STAMPED, **kwargs)
    twist_c = writer.add_connection(TWIST_TOPIC, TWIST_STAMPED, **kwargs) if twist else None
    meta_c = writer.add_connection(META_TOPIC, STRING, **kwargs)
    stamps = epoch_ns + np.rint(np.asarray(demo.time) * 1e9).astype(np.int64)
    if stamps[0] < 0:
        raise ValueError(f"epoch + time must be non-negative for ROS stamps, got {stamps[0] * 1e-9} s")
    positions, quats, pose_source = _poses_of(demo, start_position)

    def time_of(index: int | None) -> float | None:
        return None if index is None else float(demo.time[index])

    info = {
        "format": META_FORMAT, "version": META_VERSION, "meta": demo.meta, "time_origin_ns": int(epoch_ns),
        "edge_time": time_of(demo.edge_at), "connected_time": time_of(demo.connected_at),
        "pose_source": pose_source, "wrench_tared": True, "frame": frame_id, "samples": len(demo),
    }
    streams = [(wrench_c, codec.encode(fmt, WRENCH_STAMPED, demo.wrench, stamps_ns=stamps, frame_id="ft_sensor")),
               (pose_c, codec.encode(fmt, POSE_STAMPED, np.hstack([positions, quats]), stamps_ns=stamps,
                                     frame_id=frame_id))]
    if twist_c is not None:
        streams.append((twist_c, codec.encode(fmt, TWIST_STAMPED, np.hstack([demo.velocity, demo.angular_velocity]),
                                              stamps_ns=stamps, frame_id=frame_id)))
    writer.write(meta_c, int(stamps[0]), serialize(store.types[STRING](data=json.dumps(info)), STRING))
    views = [(connection, memoryview(data), size) for connection, (data, size) in streams]
    for i, ns in enumerate(stamps.tolist()):
        for connection, data, size in views:
            writer.write(connection, ns, data[i * size:(i + 1) * size])


def _write_bag(demo: Demonstration, path: Path, fmt: BagFormat, storage: Storage, ros2_version: int,
               compression: str | None, **options) -> None:
    if fmt == "ros1":
        from rosbags.rosbag1 import Writer

        writer = Writer(path)
        if compression is not None:
            writer.set_compression(Writer.CompressionFormat[compression.upper()])
        with writer:
            _write_messages(writer, fmt, demo, **options)
    else:
        from rosbags.rosbag2 import StoragePlugin, Writer

        plugin = {"sqlite3": StoragePlugin.SQLITE3, "mcap": StoragePlugin.MCAP}[storage]
        with Writer(path, version=ros2_version, storage_plugin=plugin) as writer:
            _write_messages(writer, fmt, demo, **options)


def export_bag(demo: Demonstration, path: str | os.PathLike, *, format: BagFormat | None = None,
               storage: Storage = "sqlite3", twist: bool = True, epoch: float = 0.0, frame_id: str = "wall",
               start_position: np.ndarray | None = None, ros2_version: Literal[8, 9] = 8,
               compression: Literal["lz4", "bz2"] | None = None, overwrite: bool = False) -> Path:
    """Write ``demo`` as a bag at ``path`` (see the module docstring for the topics), atomically.

    Parameters
    ----------
    demo : Demonstration
    path : path
        A ``.bag`` file (ROS 1) or a ROS 2 bag directory.
    format : {"ros1", "ros2"}, optional
        Default from ``path`` (:func:`~pbdpomdp.io.rosbag.codec.bag_format`).
    storage : {"sqlite3", "mcap"}
        ROS 2 storage plugin.
    twist : bool
        Also write the measured velocities as ``TwistStamped`` (exact round trip of ẋ and ω).
    epoch : float
        Seconds added to the demonstration's time for the ROS stamps.
    frame_id : str
        Frame of the poses and twists (the wall frame).
    start_position : (3,) array, optional
        Start of the dead-reckoned path when the demonstration has no true position (default: the
        centre of the start region).
    ros2_version : {8, 9}
        rosbag2 metadata version.
    compression : {"lz4", "bz2"}, optional
        Chunk compression of a ROS 1 bag (none by default; ROS 2 bags are written uncompressed).
    overwrite : bool
        Replace an existing bag; otherwise an existing ``path`` raises FileExistsError.

    Returns
    -------
    Path
        ``path``. The bag is written under a temporary name in the same directory and renamed, so a
        failure leaves nothing under ``path``.
    """
    if not isinstance(demo, Demonstration):
        raise ValueError(f"demo must be a Demonstration, got {type(demo).__name__}")
    path = Path(path)
    fmt = bag_format(path) if format is None else format
    if fmt not in ("ros1", "ros2"):
        raise ValueError(f"format must be 'ros1' or 'ros2', got {format!r}")
    if fmt == "ros1" and path.suffix != ".bag":
        raise ValueError(f"a ROS 1 bag path must end in .bag, got {path}")
    if storage not in ("sqlite3", "mcap"):
        raise ValueError(f"storage must be 'sqlite3' or 'mcap', got {storage!r}")
    if ros2_version not in (8, 9):
        raise ValueError(f"ros2_version must be 8 or 9, got {ros2_version!r}")
    if compression is not None and (fmt != "ros1" or compression not in ("lz4", "bz2")):
        raise ValueError(f"compression must be None, 'lz4' or 'bz2' (ROS 1 bags only), got {compression!r} for {fmt}")
    if not math.isfinite(epoch):
        raise ValueError(f"epoch must be finite, got {epoch}")
    if not path.parent.is_dir():
        raise FileNotFoundError(f"cannot write bag {path}: directory {path.parent} does not exist")
    if path.is_symlink():
        raise UnsafePathError(f"bag {path} is a symbolic link: refusing to replace it")
    if path.exists() and not overwrite:
        raise FileExistsError(f"bag {path} exists already (pass overwrite=True to replace it)")
    with staging_dir(path.parent) as staging:
        tmp = staging / path.name
        _write_bag(demo, tmp, fmt, storage, ros2_version, compression, twist=twist, epoch_ns=int(round(epoch * 1e9)),
                   frame_id=frame_id, start_position=start_position)
        move_into_place(tmp, path)  # a symlink planted while the bag was written is refused too
    return path


def _bag_name(index: int, fmt: BagFormat) -> str:
    return f"trial_{index:03d}.bag" if fmt == "ros1" else f"trial_{index:03d}"


def export_bags(demos: DemoSet | Sequence[Demonstration], out_dir: str | os.PathLike, *, format: BagFormat = "ros1",
                storage: Storage = "sqlite3", overwrite: bool = False,
                progress: Callable[[int], None] | None = None, n_jobs: int = 1, **options: Any) -> list[Path]:
    """Write one bag per demonstration into ``out_dir`` plus ``index.json`` (file names and metadata).

    Bags are named ``trial_000.bag`` (ROS 1) or ``trial_000/`` (ROS 2). All are written into a staging
    directory first and moved in at the end, the index last, so a failure leaves ``out_dir`` as it was.
    ``progress`` is called with 1 after each bag, in order; other keyword arguments go to
    :func:`export_bag`. ``n_jobs`` worker processes (joblib; -1: one per core) write the bags; the
    files are the same whatever it is. A failure raises the first failing bag's error, after every
    worker has finished (so nothing is left writing into the staging directory when it is removed).
    """
    out_dir = Path(out_dir)
    demos = list(demos)
    n_jobs = check_jobs(n_jobs)
    out_dir.mkdir(parents=True, exist_ok=True)
    names = [_bag_name(i, format) for i in range(len(demos))]
    links = [n for n in names + [INDEX_NAME] if (out_dir / n).is_symlink()]
    if links:
        raise UnsafePathError(f"{out_dir} holds symbolic links named like its output ({links[:5]}): "
                              "refusing to write through them")
    clashes = [n for n in names + [INDEX_NAME] if (out_dir / n).exists()]
    if clashes and not overwrite:
        raise FileExistsError(f"{out_dir} already holds {clashes[:5]}{' ...' if len(clashes) > 5 else ''} "
                              "(pass overwrite=True to replace)")
    with staging_dir(out_dir) as staging:
        tasks = [(demo, staging / name, format, storage, options) for name, demo in zip(names, demos)]
        failure = None
        for result in run_each(_export_task, tasks, n_jobs, expected=COLLECTED_ERRORS):
            if isinstance(result, Exception):
                failure = failure or result
                if n_jobs == 1:
                    break  # nothing else is running: stop here, as one bag after the other always did
            elif failure is None and progress is not None:
                progress(1)
        if failure is not None:
            raise failure
        index = {
            "format": INDEX_FORMAT, "version": 1, "bag_format": format,
            "storage": storage if format == "ros2" else None,
            "bags": [{"file": name, "meta": demo.meta, "samples": len(demo)} for name, demo in zip(names, demos)],
        }
        for name in names:
            move_into_place(staging / name, out_dir / name, root=out_dir)  # a symlink planted meanwhile is refused
        write_text(out_dir / INDEX_NAME, json.dumps(index, indent=1), root=out_dir)  # the index last
    return [out_dir / name for name in names]


def _export_task(demo: Demonstration, path: Path, format: BagFormat, storage: Storage, options: dict) -> Path:
    return export_bag(demo, path, format=format, storage=storage, **options)
