"""What the bags hold and how their messages are encoded and decoded, a whole stream at a time.

The names both directions share: the topics and message types of our bags, the JSON metadata
message's and the bag index's formats, :func:`bag_format` (ROS 1 or ROS 2 from a path) and the
reference typestores. Then the whole-stream codec of the fixed-layout geometry messages the bag
export writes and the import reads, and the import's per-message fallback (:func:`values_of`,
:func:`stamp_ns`: one rosbags message object to numbers).

rosbags (de)serialises one message object at a time in Python: about 30-50 us a message, most of
the cost of writing or reading a demonstration's bag. The messages used here have a fixed layout:
a header (ROS 1: ``uint32 seq``; both: ``int32 sec``, ``uint32 nanosec``, ``string frame_id``), for
``TransformStamped`` a ``string child_frame_id``, then k float64 (the message's tail). With the
strings fixed, every message of a stream has the same size and its numbers sit at the same offsets,
so all N messages are one NumPy structured array of N rows:

* ROS 1: little-endian, packed (no padding); a string is ``uint32 length`` + its UTF-8 bytes;
* ROS 2 (CDR, little-endian, the only byte order written here): a 4-byte encapsulation header
  ``00 01 00 00``, then each primitive aligned to its size (4 for int32/uint32 and a string's length,
  8 for float64) counting from the end of that header; a string is ``uint32 length`` (bytes + 1) + its
  UTF-8 bytes + NUL. Padding bytes are zero.

:func:`encode` builds the bytes of N messages at once (equal, byte for byte, to rosbags'
``serialize_ros1`` / ``serialize_cdr`` of the same messages: tested). :func:`decode` reads N raw
messages at once, but only when it can vouch for them: every message has the first one's size and
the first one's bytes everywhere except at the numbers (so the same strings, padding and byte-order
mark), the layout computed from the first message's strings fills it exactly, and CDR is
little-endian; otherwise it returns None and the caller deserialises with rosbags. That the bag's
own definition of the type has this layout is checked by :func:`decode_stream` with :func:`layout_of`,
which also has rosbags read the stream's first and last messages to the same bits before it trusts
:func:`decode` with a bag's topic.
"""
from __future__ import annotations

import functools
import logging
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

__all__ = [
    "WRENCH_TOPIC", "POSE_TOPIC", "TWIST_TOPIC", "META_TOPIC", "META_FORMAT", "META_VERSION", "INDEX_NAME",
    "INDEX_FORMAT", "WRENCH_STAMPED", "WRENCH", "POSE_STAMPED", "TRANSFORM_STAMPED", "TWIST_STAMPED", "STRING",
    "WRENCH_TYPES", "POSE_TYPES", "TWIST_TYPES", "BagFormat", "Storage", "bag_format", "reference_typestore",
    "LAYOUTS", "layout", "layout_of", "encode", "decode", "decode_stream", "values_of", "stamp_ns",
]

# The package's one logger (the name the CLI prints), whose records are carried back from the workers.
log = logging.getLogger(__package__)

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


def bag_format(path: str | os.PathLike) -> BagFormat:
    """``"ros1"`` for a ``.bag`` file, else ``"ros2"`` (a bag directory, ``.mcap`` or ``.db3`` file)."""
    return "ros1" if Path(path).suffix == ".bag" else "ros2"


@functools.cache
def reference_typestore(fmt: BagFormat):
    """The reference typestore of ``fmt`` (built once per process, ~6 ms; only read, never registered into)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS1_NOETIC if fmt == "ros1" else Stores.ROS2_HUMBLE)


# -- the whole-stream codec --------------------------------------------------------------------
#: A flattened field: (dotted path, kind), kind one of "uint32", "int32", "float64", "string".
Field = tuple[str, str]

_SIZE = {"uint32": 4, "int32": 4, "float64": 8}
_DTYPE = {"uint32": "<u4", "int32": "<i4"}
_CDR_HEADER = b"\x00\x01\x00\x00"  # CDR, little-endian, no options


def _floats(prefix: str, axes: str) -> tuple[Field, ...]:
    return tuple((f"{prefix}.{a}", "float64") for a in axes)


_STAMP = (("header.stamp.sec", "int32"), ("header.stamp.nanosec", "uint32"), ("header.frame_id", "string"))
_HEADER = {"ros1": (("header.seq", "uint32"),) + _STAMP, "ros2": _STAMP}
_BODIES = {
    "geometry_msgs/msg/Wrench": _floats("force", "xyz") + _floats("torque", "xyz"),
    "geometry_msgs/msg/WrenchStamped": _floats("wrench.force", "xyz") + _floats("wrench.torque", "xyz"),
    "geometry_msgs/msg/PoseStamped": _floats("pose.position", "xyz") + _floats("pose.orientation", "xyzw"),
    "geometry_msgs/msg/TwistStamped": _floats("twist.linear", "xyz") + _floats("twist.angular", "xyz"),
    "geometry_msgs/msg/TransformStamped": (("child_frame_id", "string"),)
    + _floats("transform.translation", "xyz") + _floats("transform.rotation", "xyzw"),
}
#: (format, message type) -> its flattened fields in wire order.
LAYOUTS: dict[tuple[str, str], tuple[Field, ...]] = {
    (fmt, msgtype): (() if msgtype == "geometry_msgs/msg/Wrench" else _HEADER[fmt]) + body
    for fmt in ("ros1", "ros2") for msgtype, body in _BODIES.items()
}


def layout(fmt: str, msgtype: str) -> tuple[Field, ...] | None:
    """The flattened fields of ``msgtype`` in format ``fmt``, or None for a type this codec does not know."""
    return LAYOUTS.get((fmt, msgtype))


def layout_of(typestore: Any, msgtype: str) -> tuple[Field, ...] | None:
    """The flattened fields of ``msgtype`` as a rosbags typestore defines it (e.g. from a bag's own
    message definitions), or None when it holds arrays, sequences, other primitives, bounded strings
    or unknown types (constants do not reach the wire and are ignored)."""
    from rosbags.interfaces import Nodetype

    fields: list[Field] = []

    def walk(name: str, prefix: str) -> bool:
        try:
            _, members = typestore.fielddefs[name]
        except (KeyError, TypeError, ValueError):
            return False
        for field, desc in members:
            node, detail = desc
            if node == Nodetype.NAME:
                if not walk(detail, f"{prefix}{field}."):
                    return False
            elif node == Nodetype.BASE and tuple(detail) in (("string", 0), *((k, 0) for k in _SIZE)):
                fields.append((f"{prefix}{field}", detail[0]))
            else:
                return False
        return True

    return tuple(fields) if walk(msgtype, "") else None


@dataclass(frozen=True)
class _Plan:
    """Where the numbers of one message sit once its strings are known.

    ``numbers`` maps each non-float field to (byte offset, dtype); the float64 fields are one block
    of ``floats`` values at ``float_offset``; ``template`` is a message with every number zero.
    """

    size: int
    numbers: dict[str, tuple[int, str]]
    float_offset: int
    floats: int
    template: bytes

    def dtype(self) -> np.dtype:
        names = [*self.numbers, "floats"]
        formats = [dt for _, dt in self.numbers.values()] + [("<f8", (self.floats,))]
        offsets = [off for off, _ in self.numbers.values()] + [self.float_offset]
        return np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": self.size})


def _plan(fmt: str, fields: Sequence[Field], strings: Mapping[str, bytes]) -> _Plan | None:
    """Offsets of ``fields`` with the string values ``strings`` (UTF-8 bytes), or None if the float64
    fields do not form one contiguous block (they do for every layout of :data:`LAYOUTS`)."""
    cdr = fmt == "ros2"
    out = bytearray(_CDR_HEADER if cdr else b"")
    start = len(out)  # CDR aligns relative to the end of the encapsulation header
    numbers: dict[str, tuple[int, str]] = {}
    float_offset, floats = -1, 0

    def align(n: int) -> None:
        if cdr:
            out.extend(bytes(-(len(out) - start) % n))

    for name, kind in fields:
        if kind == "string":
            data = strings[name]
            align(4)
            out.extend((len(data) + cdr).to_bytes(4, "little"))
            out.extend(data + (b"\x00" if cdr else b""))
            continue
        align(_SIZE[kind])
        if kind == "float64":
            if floats == 0:
                float_offset = len(out)
            elif float_offset + 8 * floats != len(out):
                return None
            floats += 1
        else:
            numbers[name] = (len(out), _DTYPE[kind])
        out.extend(bytes(_SIZE[kind]))
    return _Plan(len(out), numbers, float_offset, floats, bytes(out))


def _stamp_fields(stamps_ns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(sec, nanosec) of int64 nanosecond stamps (N,), as ``divmod`` splits them."""
    sec, nanosec = np.divmod(np.asarray(stamps_ns, dtype=np.int64), 1_000_000_000)
    if len(sec) and (sec.min() < -2**31 or sec.max() >= 2**31):
        raise ValueError(f"ROS stamps hold seconds as int32: {sec.min()}..{sec.max()} s does not fit")
    return sec, nanosec


def encode(fmt: BagFormat, msgtype: str, values: np.ndarray, *, stamps_ns: np.ndarray | None = None,
           frame_id: str = "", child_frame_id: str = "") -> tuple[bytes, int]:
    """The serialised bytes of N messages of ``msgtype``, concatenated.

    Parameters
    ----------
    fmt : {"ros1", "ros2"}
        ROS 1 serialisation or little-endian CDR.
    msgtype : str
        One of the types of :data:`LAYOUTS`.
    values : (N, k) float array
        Each message's float64 fields in wire order (e.g. force xyz, torque xyz; position xyz,
        orientation xyzw).
    stamps_ns : (N,) int array, optional
        Header stamps, ns (required for a stamped type); message i gets ``seq = i`` in ROS 1.
    frame_id, child_frame_id : str
        The same strings in every message.

    Returns
    -------
    (bytes, int)
        The N messages back to back and the size of one; message i is ``data[i * size:(i + 1) * size]``.
    """
    fields = layout(fmt, msgtype)
    if fields is None:
        raise ValueError(f"no fixed layout known for {msgtype} in {fmt}")
    values = np.asarray(values, dtype=np.float64)
    plan = _plan(fmt, fields, {"header.frame_id": frame_id.encode(), "child_frame_id": child_frame_id.encode()})
    if values.ndim != 2 or values.shape[1] != plan.floats:
        raise ValueError(f"{msgtype} needs values of shape (N, {plan.floats}), got {values.shape}")
    n = len(values)
    buffer = np.tile(np.frombuffer(plan.template, dtype=np.uint8), n)
    rows = buffer.view(plan.dtype())
    rows["floats"] = values
    if "header.stamp.sec" in plan.numbers:
        if stamps_ns is None or len(stamps_ns) != n:
            raise ValueError(f"{msgtype} needs {n} stamps, got {None if stamps_ns is None else len(stamps_ns)}")
        rows["header.stamp.sec"], rows["header.stamp.nanosec"] = _stamp_fields(stamps_ns)
    if "header.seq" in plan.numbers:
        rows["header.seq"] = np.arange(n, dtype=np.int64)
    return buffer.tobytes(), plan.size


def _strings_of(fmt: str, fields: Sequence[Field], raw: bytes) -> dict[str, bytes] | None:
    """The string fields of one serialised message, walking its layout, or None if they overrun it."""
    cdr = fmt == "ros2"
    pos = 4 if cdr else 0
    strings = {}
    for name, kind in fields:
        if cdr:
            pos += -(pos - 4) % (4 if kind == "string" else _SIZE[kind])
        if kind != "string":
            pos += _SIZE[kind]
            continue
        if pos + 4 > len(raw):
            return None
        length = int.from_bytes(raw[pos:pos + 4], "little")
        data_end = pos + 4 + length
        if data_end > len(raw) or (cdr and length < 1):
            return None
        strings[name] = bytes(raw[pos + 4:data_end - cdr])
        pos = data_end
    return strings


def decode(fmt: BagFormat, msgtype: str, raws: Sequence[bytes | memoryview]) -> tuple[np.ndarray | None, np.ndarray] | None:
    """The stamps and float64 fields of N serialised messages of one stream, or None when not validated.

    Parameters
    ----------
    fmt : {"ros1", "ros2"}
    msgtype : str
        One of the types of :data:`LAYOUTS`; the caller has checked that the bag defines it so.
    raws : sequence of N bytes-like
        The messages as read from the bag.

    Returns
    -------
    (stamps, values) or None
        ``stamps`` (N,) int64 header stamps in ns (sec · 10⁹ + nanosec; None for an unstamped type),
        ``values`` (N, k) float64 C-contiguous, the float fields in wire order. None when any message
        differs from the first one anywhere but at its numbers, or in size, or the first one does not
        have exactly the layout's size, or CDR is not little-endian: then deserialise them one by one.
    """
    fields = layout(fmt, msgtype)
    if fields is None or not raws:
        return None
    first = bytes(raws[0])
    if fmt == "ros2" and first[:2] != _CDR_HEADER[:2]:
        return None  # big-endian CDR or not CDR at all
    strings = _strings_of(fmt, fields, first)
    plan = None if strings is None else _plan(fmt, fields, strings)
    if plan is None or plan.size != len(first) or any(len(raw) != plan.size for raw in raws):
        return None
    data = np.frombuffer(b"".join(raws), dtype=np.uint8).reshape(len(raws), plan.size)
    constant = np.ones(plan.size, dtype=bool)
    for offset, dtype in plan.numbers.values():
        constant[offset:offset + np.dtype(dtype).itemsize] = False
    constant[plan.float_offset:plan.float_offset + 8 * plan.floats] = False
    fixed = data[:, constant]
    if not np.array_equal(fixed, np.broadcast_to(fixed[0], fixed.shape)):
        return None
    rows = data.reshape(-1).view(plan.dtype())
    values = np.ascontiguousarray(rows["floats"], dtype=np.float64)
    stamps = None
    if "header.stamp.sec" in plan.numbers:
        stamps = rows["header.stamp.sec"].astype(np.int64) * 1_000_000_000 + rows["header.stamp.nanosec"].astype(np.int64)
    return stamps, values


# -- a bag's topic: decoded whole, else one message at a time ----------------------------------
def stamp_ns(message: Any) -> int:
    """The header stamp of a rosbags message object, int ns (sec · 10⁹ + nanosec)."""
    stamp = message.header.stamp
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def values_of(message: Any, msgtype: str) -> list[float]:
    """The float fields of one rosbags message object of an accepted type, in wire order (6 or 7 floats)."""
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


def decode_stream(reader: Any, fmt: BagFormat, topic: str, msgtype: str,
                  messages: Sequence[tuple[Any, int, Any]]) -> tuple[np.ndarray, np.ndarray] | None:
    """(stamps (N,) int64 ns, values (N, d) float64) of ``topic`` decoded at once, or None (read it slowly).

    Only when every connection of the topic has ``msgtype`` defined by the bag with the layout the
    codec knows (:func:`layout_of`), the codec validates the raw messages (:func:`decode`), and
    rosbags' reading of the first and the last message (by the reference typestore, whose definition
    has the same layout) gives the same stamp and float bits.
    """
    expected = layout(fmt, msgtype)
    connections = [c for c in reader.connections if c.topic == topic]
    if expected is None or any(c.msgtype != msgtype or layout_of(reader.typestore, c.msgtype) != expected
                               for c in connections):
        return None
    chosen = [(bag_ns, raw) for connection, bag_ns, raw in messages if connection.topic == topic]
    decoded = decode(fmt, msgtype, [raw for _, raw in chosen])
    if decoded is None:
        return None
    stamps, values = decoded
    if msgtype == WRENCH:  # unstamped: the bag's times are the clock
        stamps = np.array([bag_ns for bag_ns, _ in chosen], dtype=np.int64)
    store = reference_typestore(fmt)  # the same layout as the bag's definition, and its deserialisers compiled once
    deserialize = store.deserialize_cdr if fmt == "ros2" else store.deserialize_ros1
    for i in sorted({0, len(chosen) - 1}):
        try:
            message = deserialize(chosen[i][1], msgtype)
        except Exception:
            return None
        stamp = chosen[i][0] if msgtype == WRENCH else stamp_ns(message)
        if stamp != stamps[i] or not np.array_equal(np.array(values_of(message, msgtype), dtype=np.float64).view(np.uint64),
                                                    values[i].view(np.uint64)):
            log.debug("%s: the fast decoding of %s disagrees with rosbags; read one message at a time", topic, msgtype)
            return None
    return stamps, values
