"""Reading ROS 1 / ROS 2 bags — ours or another tool's — into demonstrations (rosbags 0.11).

:func:`import_bag` reads one bag, :func:`import_bag_parts` one bag that may split at gaps in time,
:func:`import_bags` many (:func:`find_bags` expands directories, confined to a folder's ``index.json``),
with the topics and processing of :class:`~pbdpomdp.io.rosbag.options.ImportOptions`:

* wrench from ``WrenchStamped`` (header stamps) or ``Wrench`` (bag times); its stamps are the clock
  of the demonstration: every other stream is synchronised on them;
* motion from ``PoseStamped`` / ``TransformStamped`` on the pose topic and/or ``TwistStamped`` on the
  twist topic, at any (uneven) rate. Poses are mapped to the target (wall = socket) frame by the rigid
  transform T = [R t; 0 1] (p ← R p + t, q ← R ⊗ q, velocities ← R v) and interpolated at the wrench
  stamps (linear for positions, slerp for orientations): the result is ``true_position``. Without a
  twist, velocities come from a local quadratic fit of the poses (tricube weights over
  ±``smoothing`` s, on the non-uniform pose times — a Savitzky–Golay filter for uneven sampling):
  ẋ_t and ω_t are the fit's own slope in the middle of the interval (τ_t − Δt_t, τ_t] each covers
  (:func:`pbdpomdp.io.rosbag.clean.motion_at`);
* the streams' time: a clock that steps back is an error; a gap (a step longer than 10 median
  periods of its stream and 0.5 s: a paused recording, a clock stepped forward) splits the bag into
  one demonstration per part, or cuts it, or refuses it (``on_gap``; :mod:`pbdpomdp.io.rosbag.gaps`),
  said in one warning; nothing is integrated across it;
* the sensor's bias — the mean wrench over the samples of the first ``bias_window`` s that are still
  (speed ≤ ``still_speed``) — is subtracted (unless the bag says its wrench is tared), optionally the
  wrench is rotated from the sensor frame by the tracked orientation, and ỹ = h(φ) is computed with
  :func:`pbdpomdp.world.feature_from_wrench`;
* bad input raises :class:`~pbdpomdp.io.rosbag.options.BagError` (a ``ValueError``) naming the file
  and what was found instead: missing topic (lists the topics present with their types), unsupported
  message type, unreadable (truncated/corrupt) bag, empty bag, non-monotonic stamps, a motion stream
  that does not cover the wrench stream (or, with ``truncate``, the demonstration is cut to it, and
  the cut is recorded). Samples holding NaN are dropped, logged and counted in
  ``meta["import"]["dropped_nan"]``. :func:`import_bags` imports many files, collects the failures
  with their file names and returns them beside the demonstrations of the good files
  (:class:`ImportResult`).

This module reads the topics (a whole stream at a time with :func:`pbdpomdp.io.rosbag.codec.decode_stream`
when it can vouch for it, else message by message with rosbags) and assembles the demonstration; the
clean-up, motion and bias are :mod:`pbdpomdp.io.rosbag.clean`'s. :func:`import_bags` reads the bags
on ``n_jobs`` worker processes (:func:`pbdpomdp.io.rosbag._parallel.run_each`).
"""
from __future__ import annotations

import json
import logging
import os
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from pbdpomdp.io.dataset import DemoSet, Demonstration
from pbdpomdp.io.rosbag._parallel import check_jobs, run_each
from pbdpomdp.io.rosbag.clean import Stream, clean_stream, covered_samples, motion_at, seconds, sensor_bias
from pbdpomdp.io.rosbag.gaps import split_at_gaps
from pbdpomdp.io.rosbag.codec import (
    INDEX_NAME, META_FORMAT, META_VERSION, POSE_TOPIC, POSE_TYPES, STRING, TWIST_STAMPED, TWIST_TOPIC, TWIST_TYPES,
    WRENCH, WRENCH_TYPES, BagFormat, bag_format, decode_stream, reference_typestore, stamp_ns, values_of,
)
from pbdpomdp.io.rosbag.options import COLLECTED_ERRORS, BagError, ImportOptions
from pbdpomdp.world import feature_from_wrench

__all__ = ["ImportResult", "find_bags", "import_bag", "import_bag_parts", "import_bags"]

# The package's one logger (the name the CLI prints), whose records are carried back from the workers.
log = logging.getLogger(__package__)


# -- reading a bag's topics --------------------------------------------------------------------
def _describe_topics(topics: Mapping[str, Any]) -> str:
    if not topics:
        return "the bag has no topics"
    return "topics present: " + ", ".join(f"{t} [{i.msgtype}, {i.msgcount} msgs]" for t, i in sorted(topics.items()))


def _read_streams(path: Path, options: ImportOptions,
                  fast_decode: bool = True) -> tuple[dict[str, Stream], dict | None, dict]:
    """Read the wanted topics of ``path``; returns streams by role, the JSON meta message and topic info.

    ``fast_decode`` False deserialises every message with rosbags (the reference the fast path is
    tested against).
    """
    from rosbags.highlevel import AnyReader

    try:
        reader = AnyReader([path], default_typestore=reference_typestore("ros2"))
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
                decoded = decode_stream(reader, fmt, topic, msgtype, messages)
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
                rows[role].append(values_of(message, connection.msgtype))
                stamps[role].append(bag_ns if connection.msgtype == WRENCH else stamp_ns(message))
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
            streams[role] = Stream(topic, msgtype, *fast[role])
            continue
        if not rows[role]:
            raise BagError(path, f"{role} topic {topic!r} yielded no messages although the bag's index lists "
                                 f"{topics[topic].msgcount} (corrupt?)")
        streams[role] = Stream(topic, msgtype, np.array(stamps[role], dtype=np.int64), np.array(rows[role], dtype=float))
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


# -- one bag into a demonstration --------------------------------------------------------------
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
        topics, dropped NaN counts, bias, truncation, gaps in time and which part of the bag it is).

    Raises
    ------
    FileNotFoundError
        ``path`` does not exist.
    BagError
        Anything wrong with the bag (see the module docstring); the message names the file. A bag
        that splits at a gap in time into several demonstrations (``on_gap="split"``) raises too,
        naming the gaps: read it with :func:`import_bag_parts` (or :func:`import_bags`), or pass
        ``on_gap="cut"`` to keep its first part.
    """
    options = ImportOptions() if options is None else options
    if overrides:
        options = replace(options, **overrides)
    return _import_bag(Path(path), options)


def import_bag_parts(path: str | os.PathLike, options: ImportOptions | None = None,
                     **overrides: Any) -> list[Demonstration]:
    """Read one bag into its demonstrations: one, or one per part between its gaps in time.

    As :func:`import_bag`, but a bag whose clock jumps forward (a paused recording, a clock step;
    :mod:`~pbdpomdp.io.rosbag.gaps`) gives, with ``on_gap="split"`` (the default), one
    demonstration per part, in order, each with ``meta["import"]["part"] = {"index", "of", "on_gap"}``
    and the gaps in ``meta["import"]["gaps"]``. :func:`import_bags` reads bags this way.
    """
    options = ImportOptions() if options is None else options
    if overrides:
        options = replace(options, **overrides)
    return _import_parts(Path(path), options)


def _import_bag(path: Path, options: ImportOptions, fast_decode: bool = True) -> Demonstration:
    """:func:`import_bag` with explicit options; ``fast_decode`` False reads every message with rosbags."""
    demos = _import_parts(path, options, fast_decode)
    if len(demos) > 1:
        gaps = ", ".join(f"{seconds(g['length'])} s at t = {seconds(g['at'])} s on {g['topic']}"
                         for g in demos[0].meta["import"]["gaps"])
        raise BagError(path, f"the clock jumps forward ({gaps}): the bag holds {len(demos)} demonstrations; read "
                             "them with import_bag_parts() or import_bags(), or pass on_gap='cut' to keep the first")
    return demos[0]


def _import_parts(path: Path, options: ImportOptions, fast_decode: bool = True) -> list[Demonstration]:
    """Every demonstration of the bag at ``path`` (see :func:`import_bag_parts`)."""
    if not path.exists():
        raise FileNotFoundError(f"bag {path} does not exist")
    streams, info, topic_types = _read_streams(path, options, fast_decode)
    info = info or {}
    wrench = clean_stream(path, streams["wrench"], info.get("time_origin_ns"))
    origin = int(info.get("time_origin_ns", wrench.stamps[0]))
    streams = {role: wrench if role == "wrench" else clean_stream(path, stream, origin)
               for role, stream in streams.items()}
    parts, gaps = split_at_gaps(path, streams, origin, options.on_gap)
    demos, bias = [], None
    for k, part in enumerate(parts):
        where = None if gaps is None else {"index": k, "of": gaps["parts"], "on_gap": gaps["on_gap"]}
        demo, bias = _demonstration(path, part, info, origin, topic_types, options, bias, where, gaps)
        demos.append(demo)
    return demos


def _demonstration(path: Path, streams: dict[str, Stream], info: dict, origin: int, topic_types: dict,
                   options: ImportOptions, bias: np.ndarray | None, part: dict | None,
                   gaps: dict | None) -> tuple[Demonstration, np.ndarray | None]:
    """The demonstration of the cleaned ``streams`` (one part of a bag) and the sensor bias removed.

    ``bias`` None: estimated here if the import removes it (the first part); else the first part's,
    removed from this one too (the same sensor, and a later part need not start still).
    """
    wrench = streams["wrench"]
    motion_streams = [streams[r] for r in ("pose", "twist") if r in streams]
    for stream in motion_streams:
        if len(stream.stamps) == 0:
            raise BagError(path, f"motion topic {stream.topic!r} has no sample in part {part['index']} of the bag "
                                 f"(t = {seconds((wrench.stamps[0] - origin) * 1e-9)} to "
                                 f"{seconds((wrench.stamps[-1] - origin) * 1e-9)} s)")
    keep, truncated = covered_samples(path, motion_streams, wrench.stamps, options.truncate)
    wrench_ns, values = wrench.stamps[keep], wrench.values[keep]
    time = (wrench_ns - origin) * 1e-9
    dt = np.empty(len(time))
    dt[1:] = np.diff(time)
    dt[0] = dt[1] if len(time) > 1 else 0.0
    motion = motion_at(path, streams, wrench_ns, dt, options)
    remove = options.remove_bias if options.remove_bias is not None else not info.get("wrench_tared", False)
    if remove and bias is None:
        bias = sensor_bias(path, values, time, motion["velocity"], options)
    if remove:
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
        "bias": None if not remove else bias.tolist(),
        "truncated": truncated,
        "gaps": [] if gaps is None else gaps["gaps"],
        "part": part,
        "transform": None if options.transform is None else options.transform.tolist(),
        "all_topics": topic_types,
    }
    try:
        return Demonstration(
            time=time, velocity=motion["velocity"], angular_velocity=motion["angular_velocity"], wrench=values,
            feature=feature_from_wrench(values), true_position=position, meta=meta,
            edge_at=index_of("edge_time"), connected_at=index_of("connected_time"),
        ), bias
    except ValueError as error:
        raise BagError(path, f"the imported demonstration is invalid: {error}") from None


# -- many bags ---------------------------------------------------------------------------------
def _is_bag(path: Path) -> bool:
    return path.suffix in (".bag", ".mcap", ".db3") and path.is_file() or (path / "metadata.yaml").is_file()


def _unconfined(entry: Any) -> str | None:
    """Why an ``index.json`` entry does not name a path inside its folder (None: it does)."""
    if not isinstance(entry, str) or not entry:
        return "not a non-empty file name"
    if "\0" in entry:
        return "it holds a NUL character"
    parts = Path(entry)
    if parts.is_absolute() or entry.startswith(("/", "\\")):
        return "an absolute path"
    if ".." in parts.parts or ".." in entry.replace("\\", "/").split("/"):
        return "a '..' component"
    return None


def find_bags(paths: Iterable[str | os.PathLike]) -> tuple[list[Path], list[tuple[Path, Exception]]]:
    """Expand files and directories into bag paths, in order.

    A ``.bag`` / ``.mcap`` / ``.db3`` file or a ROS 2 bag directory (with ``metadata.yaml``) is itself;
    another directory contributes the bags listed in its ``index.json`` (as :func:`export_bags` writes
    it) or else the bags directly inside it, sorted by name. The entries of an ``index.json`` are
    confined to its folder: an absolute path or a ``..`` component is refused (an error naming the
    entry; the other entries are kept). Returns the bags and, for each path that is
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
                    entries = [entry["file"] for entry in json.loads(index.read_text())["bags"]]
                except (ValueError, KeyError, TypeError, UnicodeDecodeError) as error:
                    errors.append((index, BagError(index, f"unreadable bag index: {error}")))
                    continue
                listed = []
                for i, entry in enumerate(entries):
                    problem = _unconfined(entry)
                    if problem is None:
                        listed.append(path / entry)
                    else:
                        errors.append((index, BagError(index, f"bag index entry {i} {entry!r} refused: {problem}; "
                                                              f"the entries must name bags inside {path}")))
                if not listed and entries:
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
    n_jobs = check_jobs(n_jobs)
    options = ImportOptions() if options is None else options
    bags, errors = find_bags(paths)
    demos = []
    tasks = [(bag, options) for bag in bags]
    for bag, result in zip(bags, run_each(_import_parts, tasks, n_jobs, expected=COLLECTED_ERRORS)):
        if isinstance(result, COLLECTED_ERRORS):
            log.warning("skipping %s", result)
            errors.append((bag, result))
        elif isinstance(result, Exception):
            raise result
        else:
            demos.extend(result)
        if progress is not None:
            progress(1)
    set_meta = dict(meta or {})
    set_meta.setdefault("sources", [str(b) for b in bags])
    return ImportResult(DemoSet(demos, set_meta), tuple(errors))
