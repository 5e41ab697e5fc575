"""ROS 1 / ROS 2 bag export and import of demonstrations (rosbags 0.11, explicit typestores).

A lab records a demonstration (§4.3) as a bag with the force/torque sensor's wrench φ and the motion
capture's pose of the plug. This module writes each :class:`~pbdpomdp.io.dataset.Demonstration` as
such a bag and reads such bags — ours or another tool's — back into demonstrations.

Export (:func:`export_bag`, :func:`export_bags`), one message of each per sample, stamped with the
sample time (header stamp = bag time = ``epoch`` + t):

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

Import (:func:`import_bag`, :func:`import_bags`), topics configurable (:class:`ImportOptions`):

* wrench from ``WrenchStamped`` (header stamps) or ``Wrench`` (bag times); its stamps are the clock
  of the demonstration: every other stream is synchronised on them;
* motion from ``PoseStamped`` / ``TransformStamped`` on the pose topic and/or ``TwistStamped`` on the
  twist topic, at any (uneven) rate. Poses are mapped to the target (wall = socket) frame by the rigid
  transform T = [R t; 0 1] (p ← R p + t, q ← R ⊗ q, velocities ← R v) and interpolated at the wrench
  stamps (linear for positions, slerp for orientations): the result is ``true_position``. Without a
  twist, velocities come from poses smoothed by a local quadratic fit (tricube weights over
  ±``smoothing`` s, on the non-uniform pose times — a Savitzky–Golay filter for uneven sampling)
  evaluated at the wrench stamps: ẋ_t = (p̂_t − p̂_{t−1}) / Δt_t and ω_t = log(q̂_t ⊗ q̂_{t−1}⁻¹) / Δt_t
  (so dead-reckoning the velocities reproduces the smoothed path exactly); ẋ_0 = ẋ_1, ω_0 = ω_1;
* the sensor's bias — the mean wrench over the samples of the first ``bias_window`` s that are still
  (speed ≤ ``still_speed``) — is subtracted (unless the bag says its wrench is tared), optionally the
  wrench is rotated from the sensor frame by the tracked orientation, and ỹ = h(φ) is computed with
  :func:`pbdpomdp.world.feature_from_wrench`;
* bad input raises :class:`BagError` (a ``ValueError``) naming the file and what was found instead:
  missing topic (lists the topics present with their types), unsupported message type, unreadable
  (truncated/corrupt) bag, empty bag, non-monotonic stamps, a motion stream that does not cover the
  wrench stream (or, with ``truncate``, the demonstration is cut to it, and the cut is recorded).
  Samples holding NaN are dropped, logged and counted in ``meta["import"]["dropped_nan"]``.
  :func:`import_bags` imports many files, collects the failures with their file names and returns
  them beside the demonstrations of the good files (:class:`ImportResult`).

Speed: rosbags' writers and ``AnyReader`` hold the containers, but the geometry messages are not
(de)serialised one object at a time: :mod:`pbdpomdp.io.rosbag.codec` builds a whole stream's bytes with
NumPy (the same bytes as rosbags' serialisers) and decodes a whole stream's raw messages at once when
it can vouch for them (the bag defines the type with the known layout, every message is the first
one's bytes but for its numbers, and rosbags reads the first and last to the same bits); anything else
is deserialised by rosbags message by message, as before. :func:`export_bags` and
:func:`import_bags` take ``n_jobs`` worker processes (joblib), with the same files, demonstrations,
order, errors and log records whatever it is.
"""
from __future__ import annotations

import functools
import json
import logging
import math
import os
import shutil
import tempfile
import traceback
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from pbdpomdp.io.rosbag import codec as _rosmsg
from pbdpomdp.io.dataset import DEFAULT_PRIOR, DemoSet, Demonstration
from pbdpomdp.world import feature_from_wrench

__all__ = [
    "BagError", "ImportOptions", "ImportResult", "WRENCH_TOPIC", "POSE_TOPIC", "TWIST_TOPIC", "META_TOPIC",
    "export_bag", "export_bags", "find_bags", "import_bag", "import_bags", "bag_format",
]

log = logging.getLogger(__name__)

WRENCH_TOPIC = "/ft_sensor/wrench"
POSE_TOPIC = "/optitrack/plug/pose"
TWIST_TOPIC = "/optitrack/plug/twist"
META_TOPIC = "/demonstration/meta"
META_FORMAT = "pbdpomdp.demonstration"
META_VERSION = 1
INDEX_NAME = "index.json"
INDEX_FORMAT = "pbdpomdp.bag-index"

WRENCH_STAMPED = "geometry_msgs/msg/WrenchStamped"
WRENCH = "geometry_msgs/msg/Wrench"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
TRANSFORM_STAMPED = "geometry_msgs/msg/TransformStamped"
TWIST_STAMPED = "geometry_msgs/msg/TwistStamped"
STRING = "std_msgs/msg/String"
WRENCH_TYPES = (WRENCH_STAMPED, WRENCH)
POSE_TYPES = (POSE_STAMPED, TRANSFORM_STAMPED)
TWIST_TYPES = (TWIST_STAMPED,)

BagFormat = Literal["ros1", "ros2"]
Storage = Literal["sqlite3", "mcap"]


class BagError(ValueError):
    """A bag that cannot be imported; the message starts with the file's path."""

    def __init__(self, path: Path | str, message: str) -> None:
        self.path = Path(path)
        self.detail = message
        super().__init__(f"{self.path}: {message}")

    def __reduce__(self):  # pickled back from an import_bags worker process
        return type(self), (self.path, self.detail)


# -- worker processes ---------------------------------------------------------------------------
def _check_jobs(n_jobs: Any) -> int:
    """Worker processes for ``n_jobs``, counted as joblib does: a positive int, or -1 for one per core,
    -2 for all cores but one, ... (at least 1)."""
    if isinstance(n_jobs, (bool, np.bool_)) or not isinstance(n_jobs, (int, np.integer)) or n_jobs == 0:
        raise ValueError(f"n_jobs must be a non-zero int (-1: one per core), got {n_jobs!r}")
    return int(n_jobs) if n_jobs >= 1 else max(1, (os.cpu_count() or 1) + 1 + int(n_jobs))


class _Records(logging.Handler):
    """Keeps this module's log records in a worker process, to be handled again in the parent."""

    def __init__(self) -> None:
        super().__init__()
        self.records: list[logging.LogRecord] = []

    def emit(self, record: logging.LogRecord) -> None:
        record.msg, record.args, record.exc_info = record.getMessage(), None, None  # picklable whatever the args
        self.records.append(record)


def _in_worker(function: Callable, level: int, *args: Any) -> tuple[Any, list[logging.LogRecord]]:
    """``function(*args)`` (its result, or the Exception it raised) and the records it logged at ``level`` and up."""
    handler = _Records()
    saved = log.level, log.propagate
    log.addHandler(handler)
    log.setLevel(level)
    log.propagate = False
    try:
        try:
            result = function(*args)
        except Exception as error:  # returned, not raised: the parent decides, in the bags' order
            if not isinstance(error, (BagError, FileNotFoundError)):  # a failure import_bags does not collect
                error.add_note(f"in worker process {os.getpid()}:\n{traceback.format_exc().rstrip()}")
            result = error
    finally:
        log.removeHandler(handler)
        log.setLevel(saved[0])
        log.propagate = saved[1]
    return result, handler.records


def _run_each(function: Callable, tasks: Sequence[tuple], n_jobs: int) -> Iterable[Any]:
    """``function(*task)`` for each task, results (or the Exception raised) yielded in the tasks' order.

    With ``n_jobs`` > 1 the tasks run on joblib ("loky") worker processes; what they log is handled
    again here, just before their result is yielded, so logging is the same as in one process.
    """
    if n_jobs == 1 or len(tasks) < 2:
        for task in tasks:
            try:
                yield function(*task)
            except Exception as error:
                yield error
        return
    from joblib import Parallel, delayed

    parallel = Parallel(n_jobs=min(n_jobs, len(tasks)), backend="loky", return_as="generator")
    level = log.getEffectiveLevel()
    for result, records in parallel(delayed(_in_worker)(function, level, *task) for task in tasks):
        for record in records:
            log.handle(record)
        yield result


# -- options ------------------------------------------------------------------------------------
def _rigid(transform: Any) -> np.ndarray | None:
    """A validated 4x4 rigid transform from a 4x4 array or a (rotation (3,3), translation (3,)) pair."""
    if transform is None:
        return None
    if isinstance(transform, (tuple, list)) and len(transform) == 2:
        rotation, translation = (np.asarray(a, dtype=float) for a in transform)
        if rotation.shape != (3, 3) or translation.shape != (3,):
            raise ValueError(f"transform (rotation, translation) must have shapes (3, 3) and (3,), got "
                             f"{rotation.shape} and {translation.shape}")
        matrix = np.eye(4)
        matrix[:3, :3], matrix[:3, 3] = rotation, translation
    else:
        matrix = np.array(transform, dtype=float)
        if matrix.shape != (4, 4):
            raise ValueError(f"transform must be a 4x4 matrix or (rotation, translation), got shape {matrix.shape}")
    if not np.all(np.isfinite(matrix)) or not np.allclose(matrix[3], [0, 0, 0, 1]):
        raise ValueError(f"transform must be finite with last row [0, 0, 0, 1], got {matrix.tolist()}")
    rotation = matrix[:3, :3]
    if not np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-6) or np.linalg.det(rotation) < 0:
        raise ValueError("transform's rotation must be orthonormal with determinant +1 (a proper rotation)")
    matrix.setflags(write=False)
    return matrix


@dataclass(frozen=True)
class ImportOptions:
    """How to read a bag into a demonstration.

    Parameters
    ----------
    wrench_topic : str
        Topic of ``WrenchStamped`` (or ``Wrench``) messages; required. Its stamps are the clock.
    pose_topic : str, optional
        Topic of ``PoseStamped`` or ``TransformStamped`` messages. None: ``/optitrack/plug/pose`` if
        the bag has it. A topic named here must exist.
    twist_topic : str, optional
        Topic of ``TwistStamped`` messages (expressed in the motion-capture frame). None:
        ``/optitrack/plug/twist`` if the bag has it, else velocities are differentiated from poses.
    meta_topic : str, optional
        ``std_msgs/String`` topic holding the trial's JSON metadata (read if present).
    transform : (4, 4) array or (rotation (3, 3), translation (3,)), optional
        Rigid transform from the motion-capture frame to the target (wall) frame: p ← R p + t.
    remove_bias : bool, optional
        Subtract the sensor's bias estimated from the first still samples. None (default): unless the
        bag's metadata says the wrench is already tared.
    bias_window : float
        Seconds from the first wrench sample in which still samples are looked for (default 0.2 s).
    still_speed : float
        Speed (m/s) at or below which a sample counts as still (default 0.01 m/s).
    rotate_wrench : bool
        The wrench is in the sensor frame, rigidly attached to the tracked body: rotate it by the
        tracked orientation into the target frame (needs poses). Default False (already in the wall frame).
    smoothing : float
        Half-width (s) of the local quadratic fit used to differentiate poses (default 0.05 s).
    differentiate : bool
        Ignore any twist topic and differentiate the poses (default False).
    truncate : bool
        When the motion stream does not cover the wrench stream, cut the demonstration to the covered
        span (and record it in ``meta["import"]["truncated"]``) instead of raising (default False).
    meta : dict
        Extra metadata merged over the bag's (e.g. ``{"socket": "B"}``).
    """

    wrench_topic: str = WRENCH_TOPIC
    pose_topic: str | None = None
    twist_topic: str | None = None
    meta_topic: str | None = META_TOPIC
    transform: Any = None
    remove_bias: bool | None = None
    bias_window: float = 0.2
    still_speed: float = 0.01
    rotate_wrench: bool = False
    smoothing: float = 0.05
    differentiate: bool = False
    truncate: bool = False
    meta: Mapping = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("wrench_topic", "pose_topic", "twist_topic", "meta_topic"):
            value = getattr(self, name)
            if value is not None and (not isinstance(value, str) or not value):
                raise ValueError(f"{name} must be a non-empty topic name or None, got {value!r}")
        for name in ("bias_window", "still_speed", "smoothing"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be a finite non-negative number, got {value!r}")
        if self.differentiate and self.twist_topic is not None:
            raise ValueError("differentiate=True ignores twists: do not name a twist_topic as well")
        object.__setattr__(self, "transform", _rigid(self.transform))
        try:
            object.__setattr__(self, "meta", json.loads(json.dumps(dict(self.meta))))
        except (TypeError, ValueError) as error:
            raise ValueError(f"meta must be a JSON-able dict: {error}") from None


# -- rotations and smoothing --------------------------------------------------------------------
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


def _angular_velocity(quats: np.ndarray, dt: np.ndarray) -> np.ndarray:
    """World-frame ω (T, 3) with ω_t = log(q_t ⊗ q_{t−1}⁻¹) / Δt_t for t ≥ 1, and ω_0 = ω_1."""
    omega = np.zeros((len(quats), 3))
    if len(quats) > 1:
        rotations = Rotation.from_quat(quats)
        omega[1:] = (rotations[1:] * rotations[:-1].inv()).as_rotvec() / dt[1:, None]
        omega[0] = omega[1]
    return omega


def _same_hemisphere(quats: np.ndarray) -> np.ndarray:
    """Flip signs so that consecutive quaternions have non-negative dot products (for averaging)."""
    out = np.array(quats, dtype=float)
    signs = np.sign(np.einsum("ij,ij->i", out[1:], out[:-1]))
    signs[signs == 0] = 1.0
    out[1:] *= np.cumprod(signs)[:, None]
    return out


def _local_quadratic(times: np.ndarray, values: np.ndarray, targets: np.ndarray, half_width: float) -> np.ndarray:
    """Smoothed values (N, d) at ``targets`` (N,) of samples (times (M,), values (M, d)).

    A weighted quadratic fit in (t − τ) with tricube weights over |t − τ| < h per target τ, where h is
    ``half_width`` widened when needed to hold at least four samples (so gaps and edges are bridged).
    With ``half_width`` 0, or fewer than 4 samples, it is linear interpolation.
    """
    if half_width == 0 or len(times) < 4:
        return np.stack([np.interp(targets, times, v) for v in values.T], axis=1)
    period = float(np.median(np.diff(times)))
    m = max(2, int(math.ceil(half_width / period)) + 1)
    centre = np.searchsorted(times, targets)
    index = np.clip(centre[:, None] + np.arange(-m, m + 1)[None, :], 0, len(times) - 1)
    offset = times[index] - targets[:, None]  # (N, 2m+1); repeated edge indices get weight 0 below
    distance = np.abs(offset)
    fourth = np.partition(distance, 3, axis=1)[:, 3]
    h = np.maximum(half_width, 1.5 * fourth)[:, None]
    weight = np.clip(1.0 - (distance / h) ** 3, 0.0, None) ** 3
    duplicate = np.zeros_like(weight, dtype=bool)
    duplicate[:, 1:] = index[:, 1:] == index[:, :-1]
    weight[duplicate] = 0.0
    s = offset / h
    basis = np.stack([np.ones_like(s), s, s * s], axis=2)  # (N, K, 3)
    normal = np.einsum("nk,nki,nkj->nij", weight, basis, basis)
    rhs = np.einsum("nk,nki,nkd->nid", weight, basis, values[index])
    coefficients = np.linalg.solve(normal + 1e-12 * np.eye(3), rhs)
    return coefficients[:, 0, :]


# -- export -------------------------------------------------------------------------------------
def bag_format(path: str | os.PathLike) -> BagFormat:
    """``"ros1"`` for a ``.bag`` file, else ``"ros2"`` (a bag directory, ``.mcap`` or ``.db3`` file)."""
    return "ros1" if Path(path).suffix == ".bag" else "ros2"


@functools.cache
def _typestore(fmt: BagFormat):
    """The reference typestore of ``fmt`` (built once per process, ~6 ms; only read, never registered into)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS1_NOETIC if fmt == "ros1" else Stores.ROS2_HUMBLE)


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
    store = _typestore(fmt)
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
    streams = [(wrench_c, _rosmsg.encode(fmt, WRENCH_STAMPED, demo.wrench, stamps_ns=stamps, frame_id="ft_sensor")),
               (pose_c, _rosmsg.encode(fmt, POSE_STAMPED, np.hstack([positions, quats]), stamps_ns=stamps,
                                       frame_id=frame_id))]
    if twist_c is not None:
        streams.append((twist_c, _rosmsg.encode(fmt, TWIST_STAMPED, np.hstack([demo.velocity, demo.angular_velocity]),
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


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    elif path.exists() or path.is_symlink():
        path.unlink()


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
        Default from ``path`` (:func:`bag_format`).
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
    if (path.exists() or path.is_symlink()) and not overwrite:
        raise FileExistsError(f"bag {path} exists already (pass overwrite=True to replace it)")
    staging = Path(tempfile.mkdtemp(prefix=f".{path.name}.", dir=path.parent))
    try:
        tmp = staging / path.name
        _write_bag(demo, tmp, fmt, storage, ros2_version, compression, twist=twist, epoch_ns=int(round(epoch * 1e9)),
                   frame_id=frame_id, start_position=start_position)
        if path.exists() or path.is_symlink():
            _remove(path)
        os.replace(tmp, path)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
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
    n_jobs = _check_jobs(n_jobs)
    out_dir.mkdir(parents=True, exist_ok=True)
    names = [_bag_name(i, format) for i in range(len(demos))]
    clashes = [n for n in names + [INDEX_NAME] if (out_dir / n).exists()]
    if clashes and not overwrite:
        raise FileExistsError(f"{out_dir} already holds {clashes[:5]}{' ...' if len(clashes) > 5 else ''} "
                              "(pass overwrite=True to replace)")
    staging = Path(tempfile.mkdtemp(prefix=".staging-", dir=out_dir))
    try:
        tasks = [(demo, staging / name, format, storage, options) for name, demo in zip(names, demos)]
        failure = None
        for result in _run_each(_export_task, tasks, n_jobs):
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
        (staging / INDEX_NAME).write_text(json.dumps(index, indent=1))
        for name in names + [INDEX_NAME]:
            if (out_dir / name).exists():
                _remove(out_dir / name)
            os.replace(staging / name, out_dir / name)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return [out_dir / name for name in names]


def _export_task(demo: Demonstration, path: Path, format: BagFormat, storage: Storage, options: dict) -> Path:
    return export_bag(demo, path, format=format, storage=storage, **options)


# -- reading ------------------------------------------------------------------------------------
@dataclass
class _Stream:
    """One topic's samples: stamps (ns) and values (N, d)."""

    topic: str
    msgtype: str
    stamps: np.ndarray
    values: np.ndarray
    dropped_nan: int = 0


def _describe_topics(topics: Mapping[str, Any]) -> str:
    if not topics:
        return "the bag has no topics"
    return "topics present: " + ", ".join(f"{t} [{i.msgtype}, {i.msgcount} msgs]" for t, i in sorted(topics.items()))


def _stamp_ns(message: Any) -> int:
    stamp = message.header.stamp
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _values_of(message: Any, msgtype: str) -> list[float]:
    if msgtype == WRENCH_STAMPED:
        message = message.wrench
    if msgtype in WRENCH_TYPES:
        f, t = message.force, message.torque
        return [f.x, f.y, f.z, t.x, t.y, t.z]
    if msgtype == POSE_STAMPED:
        p, q = message.pose.position, message.pose.orientation
        return [p.x, p.y, p.z, q.x, q.y, q.z, q.w]
    if msgtype == TRANSFORM_STAMPED:
        p, q = message.transform.translation, message.transform.rotation
        return [p.x, p.y, p.z, q.x, q.y, q.z, q.w]
    if msgtype == TWIST_STAMPED:
        v, o = message.twist.linear, message.twist.angular
        return [v.x, v.y, v.z, o.x, o.y, o.z]
    raise AssertionError(msgtype)  # pragma: no cover - types are checked before reading


def _decode_stream(reader: Any, fmt: BagFormat, topic: str, msgtype: str,
                   messages: Sequence[tuple[Any, int, Any]]) -> tuple[np.ndarray, np.ndarray] | None:
    """(stamps (N,) int64 ns, values (N, d) float64) of ``topic`` decoded at once, or None (read it slowly).

    Only when every connection of the topic has ``msgtype`` defined by the bag with the layout the
    codec knows (:func:`pbdpomdp.io.rosbag.codec.layout_of`), the codec validates the raw messages
    (:func:`pbdpomdp.io.rosbag.codec.decode`), and rosbags' reading of the first and the last message (by
    the reference typestore, whose definition has the same layout) gives the same stamp and float bits.
    """
    expected = _rosmsg.layout(fmt, msgtype)
    connections = [c for c in reader.connections if c.topic == topic]
    if expected is None or any(c.msgtype != msgtype or _rosmsg.layout_of(reader.typestore, c.msgtype) != expected
                               for c in connections):
        return None
    chosen = [(bag_ns, raw) for connection, bag_ns, raw in messages if connection.topic == topic]
    decoded = _rosmsg.decode(fmt, msgtype, [raw for _, raw in chosen])
    if decoded is None:
        return None
    stamps, values = decoded
    if msgtype == WRENCH:  # unstamped: the bag's times are the clock
        stamps = np.array([bag_ns for bag_ns, _ in chosen], dtype=np.int64)
    store = _typestore(fmt)  # the same layout as the bag's definition, and its deserialisers compiled once
    deserialize = store.deserialize_cdr if fmt == "ros2" else store.deserialize_ros1
    for i in sorted({0, len(chosen) - 1}):
        try:
            message = deserialize(chosen[i][1], msgtype)
        except Exception:
            return None
        stamp = chosen[i][0] if msgtype == WRENCH else _stamp_ns(message)
        if stamp != stamps[i] or not np.array_equal(np.array(_values_of(message, msgtype), dtype=np.float64).view(np.uint64),
                                                    values[i].view(np.uint64)):
            log.debug("%s: the fast decoding of %s disagrees with rosbags; read one message at a time", topic, msgtype)
            return None
    return stamps, values


def _read(path: Path, options: ImportOptions, fast_decode: bool = True) -> tuple[dict[str, _Stream], dict | None, dict]:
    """Read the wanted topics of ``path``; returns streams by role, the JSON meta message and topic info.

    ``fast_decode`` False deserialises every message with rosbags (the reference the fast path is
    tested against).
    """
    from rosbags.highlevel import AnyReader

    try:
        reader = AnyReader([path], default_typestore=_typestore("ros2"))
        reader.open()
    except FileNotFoundError as error:
        raise BagError(path, f"not a bag or missing its parts: {error}") from None
    except Exception as error:  # rosbags raises many types for damaged files
        raise BagError(path, f"cannot read the bag (truncated or corrupt?): {type(error).__name__}: {error}") from None
    try:
        topics = reader.topics
        if reader.message_count == 0 or not topics:
            raise BagError(path, f"the bag is empty (no messages); {_describe_topics(topics)}")
        roles: dict[str, tuple[str, tuple[str, ...], bool]] = {
            "wrench": (options.wrench_topic, WRENCH_TYPES, True),
            "pose": (options.pose_topic or POSE_TOPIC, POSE_TYPES, options.pose_topic is not None),
            "twist": (options.twist_topic or TWIST_TOPIC, TWIST_TYPES, options.twist_topic is not None),
        }
        if options.differentiate:
            del roles["twist"]
        wanted: dict[str, tuple[str, str]] = {}
        for role, (topic, accepted, required) in roles.items():
            if topic not in topics:
                if required:
                    raise BagError(path, f"no {role} topic {topic!r}; {_describe_topics(topics)}")
                continue
            msgtype = topics[topic].msgtype
            if msgtype not in accepted:
                raise BagError(path, f"{role} topic {topic!r} has message type {msgtype}, which is not supported; "
                                     f"expected one of {', '.join(accepted)}")
            if topics[topic].msgcount == 0:
                raise BagError(path, f"{role} topic {topic!r} holds no messages; {_describe_topics(topics)}")
            wanted[role] = (topic, msgtype)
        if "pose" not in wanted and "twist" not in wanted:
            raise BagError(path, f"no motion stream: neither pose topic {roles['pose'][0]!r} ({'/'.join(POSE_TYPES)}) "
                                 f"nor twist topic {roles['twist'][0]!r} ({TWIST_STAMPED}); {_describe_topics(topics)}")
        meta_topic = options.meta_topic if options.meta_topic in topics else None
        if meta_topic is not None and topics[meta_topic].msgtype != STRING:
            log.warning("%s: meta topic %s has type %s, not %s; ignored", path, meta_topic,
                        topics[meta_topic].msgtype, STRING)
            meta_topic = None
        by_topic = {topic: role for role, (topic, _) in wanted.items()}
        connections = [c for c in reader.connections if c.topic in by_topic or c.topic == meta_topic]
        messages: list[tuple[Any, int, Any]] = []  # (connection, bag time ns, raw) in the reader's order
        broken = None
        try:
            messages.extend(reader.messages(connections=connections))
        except Exception as error:  # keeps what was read before the damage (see below)
            broken = error
        fast = {}
        if fast_decode and broken is None:
            fmt: BagFormat = "ros2" if reader.is2 else "ros1"
            for role, (topic, msgtype) in wanted.items():
                decoded = _decode_stream(reader, fmt, topic, msgtype, messages)
                if decoded is not None:
                    fast[role] = decoded
        # Every other message through rosbags, one at a time and in the bag's order, as before. Skipping
        # the streams decoded above changes no error: rosbags reads each of their messages (the first
        # one's bytes with other numbers), so the first message that fails is the same as before.
        rows: dict[str, list] = {role: [] for role in wanted if role not in fast}
        stamps: dict[str, list] = {role: [] for role in rows}
        meta_text = None
        try:
            for connection, bag_ns, raw in messages:
                role = by_topic.get(connection.topic)
                if role in fast:
                    continue
                message = reader.deserialize(raw, connection.msgtype)
                if role is None:  # the meta topic
                    meta_text = meta_text if meta_text is not None else message.data
                    continue
                rows[role].append(_values_of(message, connection.msgtype))
                stamps[role].append(bag_ns if connection.msgtype == WRENCH else _stamp_ns(message))
            if broken is not None:
                raise broken
        except Exception as error:
            raise BagError(path, f"cannot read the bag's messages (truncated or corrupt?): "
                                 f"{type(error).__name__}: {error}") from None
    finally:
        try:
            reader.close()
        except Exception:  # pragma: no cover - closing a damaged reader
            pass
    streams = {}
    for role, (topic, msgtype) in wanted.items():
        if role in fast:
            streams[role] = _Stream(topic, msgtype, *fast[role])
            continue
        if not rows[role]:
            raise BagError(path, f"{role} topic {topic!r} yielded no messages although the bag's index lists "
                                 f"{topics[topic].msgcount} (corrupt?)")
        streams[role] = _Stream(topic, msgtype, np.array(stamps[role], dtype=np.int64), np.array(rows[role], dtype=float))
    return streams, _parse_meta(path, meta_text), {t: i.msgtype for t, i in topics.items()}


def _parse_meta(path: Path, text: str | None) -> dict | None:
    if text is None:
        return None
    try:
        data = json.loads(text)
    except ValueError:
        log.warning("%s: the meta message is not JSON; ignored", path)
        return None
    if not isinstance(data, dict):
        log.warning("%s: the meta message is not a JSON object; ignored", path)
        return None
    if data.get("format") != META_FORMAT:
        return {"meta": data}  # somebody else's JSON metadata: keep it as the trial's meta
    if data.get("version") != META_VERSION:
        raise BagError(path, f"meta message has {META_FORMAT} version {data.get('version')!r}; "
                             f"this pbdpomdp reads version {META_VERSION}")
    return data


# -- processing ---------------------------------------------------------------------------------
def _clean(path: Path, stream: _Stream) -> _Stream:
    """Drop NaN samples (counted) and check that stamps strictly increase."""
    finite = np.all(np.isfinite(stream.values), axis=1)
    dropped = int(np.count_nonzero(~finite))
    if dropped:
        log.warning("%s: dropped %d sample(s) holding NaN/inf on %s", path, dropped, stream.topic)
    stamps, values = stream.stamps[finite], stream.values[finite]
    if len(stamps) == 0:
        raise BagError(path, f"topic {stream.topic!r}: every sample holds NaN/inf ({dropped} dropped)")
    steps = np.diff(stamps)
    if np.any(steps <= 0):
        i = int(np.argmax(steps <= 0)) + 1
        raise BagError(path, f"topic {stream.topic!r}: time stamps are not strictly increasing: sample {i} is "
                             f"stamped {stamps[i] * 1e-9:.9f} s after sample {i - 1} at {stamps[i - 1] * 1e-9:.9f} s "
                             f"({int(np.count_nonzero(steps <= 0))} such step(s))")
    return _Stream(stream.topic, stream.msgtype, stamps, values, dropped)


def _coverage(path: Path, streams: Sequence[_Stream], wrench_ns: np.ndarray, truncate: bool) -> tuple[np.ndarray, dict | None]:
    """Mask of the wrench samples every motion stream covers (up to 1.5 of its periods beyond its ends)."""
    keep = np.ones(len(wrench_ns), dtype=bool)
    for stream in streams:
        period = float(np.median(np.diff(stream.stamps))) if len(stream.stamps) > 1 else 0.0
        lo, hi = stream.stamps[0] - 1.5 * period, stream.stamps[-1] + 1.5 * period
        inside = (wrench_ns >= lo) & (wrench_ns <= hi)
        if not inside.all() and not truncate:
            raise BagError(
                path,
                f"motion topic {stream.topic!r} covers [{stream.stamps[0] * 1e-9:.3f}, {stream.stamps[-1] * 1e-9:.3f}] s "
                f"but the wrench runs [{wrench_ns[0] * 1e-9:.3f}, {wrench_ns[-1] * 1e-9:.3f}] s: "
                f"{int(np.count_nonzero(~inside))} of {len(wrench_ns)} wrench samples are not covered "
                "(it starts late or stops early); pass truncate=True (--truncate) to cut the demonstration to it",
            )
        keep &= inside
    if keep.all():
        return keep, None
    if not keep.any():
        raise BagError(path, "the motion and wrench streams do not overlap in time")
    first, last = int(np.argmax(keep)), len(keep) - 1 - int(np.argmax(keep[::-1]))
    keep[:] = False
    keep[first:last + 1] = True
    info = {"dropped_before": first, "dropped_after": len(keep) - 1 - last}
    log.warning("%s: motion stream does not cover the wrench stream: truncated (%d samples before, %d after)",
                path, info["dropped_before"], info["dropped_after"])
    return keep, info


def _frame_transform(options: ImportOptions) -> tuple[np.ndarray | None, np.ndarray | None]:
    if options.transform is None:
        return None, None
    return options.transform[:3, :3], options.transform[:3, 3]


def _motion(path: Path, streams: dict[str, _Stream], targets: np.ndarray, dt: np.ndarray,
            options: ImportOptions) -> dict[str, np.ndarray | None]:
    """Velocity, angular velocity, positions and orientations at the wrench stamps ``targets`` (int ns).

    Times are taken relative to each stream's first stamp in integer nanoseconds before conversion to
    seconds, so absolute (epoch) stamps lose no precision.
    """
    rotation, translation = _frame_transform(options)
    out: dict[str, np.ndarray | None] = {"position": None, "quat": None}
    if "pose" in streams:
        pose = streams["pose"]
        times = (pose.stamps - pose.stamps[0]) * 1e-9
        rel = (targets - pose.stamps[0]) * 1e-9
        positions = pose.values[:, :3]
        with np.errstate(over="ignore"):
            norms = np.linalg.norm(pose.values[:, 3:], axis=1)
        bad = ~(np.isfinite(norms) & (norms > 1e-6))
        if np.any(bad):
            raise BagError(path, f"pose topic {pose.topic!r}: {int(np.sum(bad))} orientation(s) are not valid quaternions "
                                 f"(zero or overflowing norm), the first at sample {int(np.argmax(bad))}")
        rotations = Rotation.from_quat(pose.values[:, 3:] / norms[:, None])
        if rotation is not None:
            positions = positions @ rotation.T + translation
            rotations = Rotation.from_matrix(rotation) * rotations
        clipped = np.clip(rel, times[0], times[-1])
        out["position"] = np.stack([np.interp(rel, times, positions[:, a]) for a in range(3)], axis=1)
        quats = Slerp(times, rotations)(clipped).as_quat() if len(times) > 1 else np.repeat(rotations.as_quat(), len(rel), 0)
        out["quat"] = quats
        if "twist" not in streams:
            smooth = _local_quadratic(times, positions, rel, options.smoothing)
            velocity = np.zeros_like(smooth)
            if len(smooth) > 1:
                velocity[1:] = np.diff(smooth, axis=0) / dt[1:, None]
                velocity[0] = velocity[1]
            aligned = _same_hemisphere(rotations.as_quat())
            smooth_q = _local_quadratic(times, aligned, rel, options.smoothing)
            smooth_q /= np.linalg.norm(smooth_q, axis=1, keepdims=True)
            out["velocity"], out["angular_velocity"] = velocity, _angular_velocity(smooth_q, dt)
    if "twist" in streams:
        twist = streams["twist"]
        times = (twist.stamps - twist.stamps[0]) * 1e-9
        rel = (targets - twist.stamps[0]) * 1e-9
        values = twist.values
        if rotation is not None:
            values = np.hstack([values[:, :3] @ rotation.T, values[:, 3:] @ rotation.T])
        inter = np.stack([np.interp(rel, times, values[:, a]) for a in range(6)], axis=1)
        out["velocity"], out["angular_velocity"] = inter[:, :3], inter[:, 3:]
    return out


def _bias(path: Path, wrench: np.ndarray, time: np.ndarray, velocity: np.ndarray, options: ImportOptions) -> np.ndarray:
    window = time - time[0] <= options.bias_window
    speed = np.linalg.norm(velocity, axis=1)
    still = window & (speed <= options.still_speed)
    if not still.any():
        raise BagError(path, f"no still samples (speed <= {options.still_speed} m/s) in the first {options.bias_window} s "
                             f"to estimate the force sensor's bias (slowest there: {speed[window].min():.4f} m/s); "
                             "pass remove_bias=False (--no-bias) or a longer bias_window")
    return wrench[still].mean(axis=0)


def import_bag(path: str | os.PathLike, options: ImportOptions | None = None, **overrides: Any) -> Demonstration:
    """Read one bag (ROS 1 ``.bag``, ROS 2 directory, ``.mcap`` or ``.db3``) into a Demonstration.

    Parameters
    ----------
    path : path
    options : ImportOptions, optional
        Default ``ImportOptions()``; keyword ``overrides`` replace single fields.

    Returns
    -------
    Demonstration
        On the wrench clock, in the target frame, without beliefs (see :meth:`DemoSet.with_beliefs`).
        ``true_position`` holds the tracked positions (unless the bag says its poses were dead-reckoned).
        ``meta`` is the bag's metadata, updated with ``options.meta`` and ``meta["import"]`` (file,
        topics, dropped NaN counts, bias, truncation).

    Raises
    ------
    FileNotFoundError
        ``path`` does not exist.
    BagError
        Anything wrong with the bag (see the module docstring); the message names the file.
    """
    options = ImportOptions() if options is None else options
    if overrides:
        options = replace(options, **overrides)
    return _import_bag(Path(path), options)


def _import_bag(path: Path, options: ImportOptions, fast_decode: bool = True) -> Demonstration:
    """:func:`import_bag` with explicit options; ``fast_decode`` False reads every message with rosbags."""
    if not path.exists():
        raise FileNotFoundError(f"bag {path} does not exist")
    streams, info, topic_types = _read(path, options, fast_decode)
    streams = {role: _clean(path, stream) for role, stream in streams.items()}
    info = info or {}
    wrench = streams["wrench"]
    origin = int(info.get("time_origin_ns", wrench.stamps[0]))
    motion_streams = [streams[r] for r in ("pose", "twist") if r in streams]
    keep, truncated = _coverage(path, motion_streams, wrench.stamps, options.truncate)
    wrench_ns, values = wrench.stamps[keep], wrench.values[keep]
    time = (wrench_ns - origin) * 1e-9
    dt = np.empty(len(time))
    dt[1:] = np.diff(time)
    dt[0] = dt[1] if len(time) > 1 else 0.0
    motion = _motion(path, streams, wrench_ns, dt, options)
    remove = options.remove_bias if options.remove_bias is not None else not info.get("wrench_tared", False)
    bias = _bias(path, values, time, motion["velocity"], options) if remove else None
    if bias is not None:
        values = values - bias
    if options.rotate_wrench:
        if motion["quat"] is None:
            raise BagError(path, "rotate_wrench needs a pose stream (the sensor's orientation)")
        rotations = Rotation.from_quat(motion["quat"])
        values = np.hstack([rotations.apply(values[:, :3]), rotations.apply(values[:, 3:])])
    position = motion["position"] if info.get("pose_source") != "integrated_velocity" else None

    def index_of(key: str) -> int | None:
        value = info.get(key)
        if value is None:
            return None
        i = int(np.argmin(np.abs(time - float(value))))
        return i if abs(time[i] - float(value)) <= 0.5 * max(float(np.median(dt)), 1e-9) else None

    meta = dict(info.get("meta", {}))
    meta.setdefault("source", "rosbag")
    meta.update(options.meta)
    meta["import"] = {
        "file": str(path),
        "format": bag_format(path),
        "topics": {role: s.topic for role, s in streams.items()},
        "types": {role: s.msgtype for role, s in streams.items()},
        "velocity_from": "twist" if "twist" in streams else "differentiated_pose",
        "dropped_nan": {role: s.dropped_nan for role, s in streams.items()},
        "bias": None if bias is None else bias.tolist(),
        "truncated": truncated,
        "transform": None if options.transform is None else options.transform.tolist(),
        "all_topics": topic_types,
    }
    try:
        return Demonstration(
            time=time, velocity=motion["velocity"], angular_velocity=motion["angular_velocity"], wrench=values,
            feature=feature_from_wrench(values), true_position=position, meta=meta,
            edge_at=index_of("edge_time"), connected_at=index_of("connected_time"),
        )
    except ValueError as error:
        raise BagError(path, f"the imported demonstration is invalid: {error}") from None


def _is_bag(path: Path) -> bool:
    return path.suffix in (".bag", ".mcap", ".db3") and path.is_file() or (path / "metadata.yaml").is_file()


def find_bags(paths: Iterable[str | os.PathLike]) -> tuple[list[Path], list[tuple[Path, Exception]]]:
    """Expand files and directories into bag paths, in order.

    A ``.bag`` / ``.mcap`` / ``.db3`` file or a ROS 2 bag directory (with ``metadata.yaml``) is itself;
    another directory contributes the bags listed in its ``index.json`` (as :func:`export_bags` writes
    it) or else the bags directly inside it, sorted by name. Returns the bags and, for each path that is
    missing or holds no bag, the error.
    """
    found: list[Path] = []
    errors: list[tuple[Path, Exception]] = []
    for raw in paths:
        path = Path(raw)
        if not path.exists():
            errors.append((path, FileNotFoundError(f"{path} does not exist")))
        elif _is_bag(path):
            found.append(path)
        elif path.is_dir():
            index = path / INDEX_NAME
            if index.is_file():
                try:
                    listed = [path / entry["file"] for entry in json.loads(index.read_text())["bags"]]
                except (ValueError, KeyError, TypeError) as error:
                    errors.append((index, BagError(index, f"unreadable bag index: {error}")))
                    continue
            else:
                listed = sorted(p for p in path.iterdir() if _is_bag(p))
            if not listed:
                errors.append((path, BagError(path, "the directory holds no bags (.bag, .mcap, .db3 or ROS 2 bag directories)")))
            found.extend(listed)
        else:
            errors.append((path, BagError(path, "not a bag: expected a .bag, .mcap or .db3 file or a ROS 2 bag directory")))
    return found, errors


@dataclass(frozen=True)
class ImportResult:
    """What :func:`import_bags` read: the good files' demonstrations and each failed file's error."""

    demos: DemoSet
    errors: tuple[tuple[Path, Exception], ...]

    @property
    def ok(self) -> bool:
        return not self.errors

    def summary(self) -> str:
        """One line per failed file (empty when all were imported)."""
        return "\n".join(f"{path}: {str(error).removeprefix(str(path) + ': ')}" for path, error in self.errors)

    def raise_if_failed(self) -> DemoSet:
        """The demonstrations, or a ValueError listing every failed file."""
        if self.errors:
            raise ValueError(f"{len(self.errors)} bag(s) failed to import:\n{self.summary()}")
        return self.demos


def import_bags(paths: Iterable[str | os.PathLike], options: ImportOptions | None = None, *,
                meta: Mapping | None = None, progress: Callable[[int], None] | None = None,
                n_jobs: int = 1) -> ImportResult:
    """Import every bag under ``paths`` (see :func:`find_bags`); a bad file does not stop the others.

    Errors are collected, not raised: each bad file appears in ``ImportResult.errors`` with its path
    and the error (``BagError``, ``FileNotFoundError``), and the good files' demonstrations are in
    ``ImportResult.demos`` (set meta ``meta``, plus ``"sources"``). Call ``raise_if_failed()`` to turn
    failures into one ValueError. ``progress`` is called with 1 after each bag, in order. ``n_jobs``
    worker processes (joblib; -1: one per core) import the bags; the result, the order and what is
    logged are the same whatever it is.
    """
    n_jobs = _check_jobs(n_jobs)
    options = ImportOptions() if options is None else options
    bags, errors = find_bags(paths)
    demos = []
    for bag, result in zip(bags, _run_each(_import_bag, [(bag, options) for bag in bags], n_jobs)):
        if isinstance(result, (BagError, FileNotFoundError)):
            log.warning("skipping %s", result)
            errors.append((bag, result))
        elif isinstance(result, Exception):
            raise result
        else:
            demos.append(result)
        if progress is not None:
            progress(1)
    set_meta = dict(meta or {})
    set_meta.setdefault("sources", [str(b) for b in bags])
    return ImportResult(DemoSet(demos, set_meta), tuple(errors))
