"""The whole-stream message codec (:mod:`pbdpomdp.io.rosbag.codec`) and the parallel bag export/import.

No tolerance anywhere: the codec's bytes are rosbags' bytes, its floats are rosbags' floats bit for
bit, and an import through it gives the Demonstration (every array ``==``, meta equal) that reading
every message with rosbags gives, for our bags and for other tools' bags (or the same error). Bags
and imports with two worker processes are the same as with one.
"""
from __future__ import annotations

import logging
import os
from dataclasses import replace

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore, get_types_from_msg

from pbdpomdp.io.rosbag import _parallel, codec, read
from pbdpomdp.io.dataset import DemoSet
from pbdpomdp.io.rosbag import BagError, ImportOptions, export_bag, export_bags, import_bags

from .bags import Messages, write_bag
from .synthetic import make_demo
from .test_rosbag_import import FOREIGN, POSE, WRENCH, _twist_only, foreign_bag

STORES = {"ros1": Stores.ROS1_NOETIC, "ros2": Stores.ROS2_HUMBLE}
TYPES = ["geometry_msgs/msg/Wrench", "geometry_msgs/msg/WrenchStamped", "geometry_msgs/msg/PoseStamped",
         "geometry_msgs/msg/TwistStamped", "geometry_msgs/msg/TransformStamped"]
FRAMES = ["", "a", "ab", "abc", "wall", "ft_sensor", "é"]  # every length mod 4 (CDR padding); "é" is 2 bytes
CHILDREN = ["", "p", "plug", "plug_tip"]


def _message(fmt, msgtype, i, ns, v, frame, child):
    """One message of ``msgtype`` built with rosbags' classes, as the exporter used to build them."""
    t = get_typestore(STORES[fmt]).types
    sec, nanosec = divmod(int(ns), 1_000_000_000)
    header = t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec), frame_id=frame,
                                      **({"seq": i} if fmt == "ros1" else {}))
    vec = lambda a: t["geometry_msgs/msg/Vector3"](x=a[0], y=a[1], z=a[2])  # noqa: E731
    quat = lambda a: t["geometry_msgs/msg/Quaternion"](x=a[0], y=a[1], z=a[2], w=a[3])  # noqa: E731
    if msgtype == "geometry_msgs/msg/Wrench":
        return t[msgtype](force=vec(v[:3]), torque=vec(v[3:]))
    if msgtype == "geometry_msgs/msg/WrenchStamped":
        return t[msgtype](header=header, wrench=t["geometry_msgs/msg/Wrench"](force=vec(v[:3]), torque=vec(v[3:])))
    if msgtype == "geometry_msgs/msg/PoseStamped":
        point = t["geometry_msgs/msg/Point"](x=v[0], y=v[1], z=v[2])
        return t[msgtype](header=header, pose=t["geometry_msgs/msg/Pose"](position=point, orientation=quat(v[3:])))
    if msgtype == "geometry_msgs/msg/TwistStamped":
        return t[msgtype](header=header, twist=t["geometry_msgs/msg/Twist"](linear=vec(v[:3]), angular=vec(v[3:])))
    transform = t["geometry_msgs/msg/Transform"](translation=vec(v[:3]), rotation=quat(v[3:]))
    return t[msgtype](header=header, child_frame_id=child, transform=transform)


def _serializer(fmt):
    store = get_typestore(STORES[fmt])
    return store.serialize_ros1 if fmt == "ros1" else store.serialize_cdr


def _width(fmt, msgtype):
    return sum(kind == "float64" for _, kind in codec.layout(fmt, msgtype))


def _numbers(fmt, msgtype, n=6, seed=0):
    """Awkward floats (NaN, ±inf, −0, the smallest subnormal) and stamps at the ends of their ranges."""
    rng = np.random.default_rng(seed)
    values = rng.standard_normal((n, _width(fmt, msgtype)))
    values[1, 0], values[2, 1], values[3, 2], values[4, 0], values[5, -1] = np.nan, np.inf, -0.0, 5e-324, -np.inf
    stamps = np.array([0, 1, 999_999_999, 1_700_000_000_123_456_789, (2**31 - 1) * 10**9 + 999_999_999,
                       int(rng.integers(0, 2**62))], dtype=np.int64)[:n]
    stamps[-1] %= 2**31 * 10**9
    return values, stamps


def _same_bits(a, b):
    return np.array_equal(np.asarray(a, dtype=np.float64).view(np.uint64), np.asarray(b, dtype=np.float64).view(np.uint64))


# -- the codec ----------------------------------------------------------------------------------
@pytest.mark.parametrize("fmt", ["ros1", "ros2"])
def test_layouts_are_rosbags_definitions(fmt):
    store = get_typestore(STORES[fmt])
    for msgtype in TYPES:
        assert codec.layout_of(store, msgtype) == codec.layout(fmt, msgtype), msgtype
    assert codec.layout(fmt, "sensor_msgs/msg/Imu") is None
    assert codec.layout_of(store, "sensor_msgs/msg/Imu") is None  # arrays: no fixed layout
    assert codec.layout_of(store, "no_such/msg/Type") is None


@pytest.mark.parametrize("fmt", ["ros1", "ros2"])
@pytest.mark.parametrize("msgtype", TYPES, ids=[t.rsplit("/", 1)[1] for t in TYPES])
def test_encode_is_rosbags_serializer_and_decode_its_deserializer(fmt, msgtype):
    serialize = _serializer(fmt)
    store = get_typestore(STORES[fmt])
    deserialize = store.deserialize_ros1 if fmt == "ros1" else store.deserialize_cdr
    children = CHILDREN if msgtype.endswith("TransformStamped") else [""]
    for k, frame in enumerate(FRAMES):
        for child in children:
            values, stamps = _numbers(fmt, msgtype, seed=k)
            data, size = codec.encode(fmt, msgtype, values, stamps_ns=stamps, frame_id=frame, child_frame_id=child)
            assert len(data) == size * len(values)
            raws = [bytes(serialize(_message(fmt, msgtype, i, ns, v, frame, child), msgtype))
                    for i, (ns, v) in enumerate(zip(stamps.tolist(), values))]
            assert [data[i * size:(i + 1) * size] for i in range(len(raws))] == raws, (frame, child)
            decoded_stamps, decoded = codec.decode(fmt, msgtype, raws)
            assert decoded.dtype == np.float64 and decoded.flags.c_contiguous
            assert _same_bits(decoded, [codec.values_of(deserialize(raw, msgtype), msgtype) for raw in raws])
            if msgtype == "geometry_msgs/msg/Wrench":
                assert decoded_stamps is None
            else:
                assert decoded_stamps.tolist() == [codec.stamp_ns(deserialize(raw, msgtype)) for raw in raws]


def test_encode_rejects_what_rosbags_cannot_write():
    with pytest.raises(ValueError, match="int32"):
        codec.encode("ros1", "geometry_msgs/msg/TwistStamped", np.zeros((1, 6)), stamps_ns=np.array([2**31 * 10**9]))
    with pytest.raises(ValueError, match=r"shape \(N, 7\)"):
        codec.encode("ros2", "geometry_msgs/msg/PoseStamped", np.zeros((2, 6)), stamps_ns=np.zeros(2, dtype=np.int64))
    with pytest.raises(ValueError, match="no fixed layout"):
        codec.encode("ros2", "std_msgs/msg/String", np.zeros((1, 1)))


@pytest.mark.parametrize("fmt", ["ros1", "ros2"])
def test_decode_refuses_what_it_cannot_vouch_for(fmt):
    msgtype = "geometry_msgs/msg/TransformStamped"
    serialize = _serializer(fmt)
    values, stamps = _numbers(fmt, msgtype)

    def raws(frames=("wall",) * 6, children=("plug",) * 6):
        return [bytes(serialize(_message(fmt, msgtype, i, ns, v, f, c), msgtype))
                for i, (ns, v, f, c) in enumerate(zip(stamps.tolist(), values, frames, children))]

    good = raws()
    assert codec.decode(fmt, msgtype, good) is not None
    assert codec.decode(fmt, msgtype, []) is None
    assert codec.decode(fmt, "sensor_msgs/msg/Imu", good) is None
    assert codec.decode(fmt, msgtype, raws(frames=("wall",) * 5 + ("wal1",))) is None  # same size, other string
    assert codec.decode(fmt, msgtype, raws(children=("plug",) * 5 + ("plugs",))) is None  # other size
    assert codec.decode(fmt, msgtype, [raw + b"\x00" for raw in good]) is None  # not the layout's size
    assert codec.decode(fmt, msgtype, [raw[:-8] for raw in good]) is None
    assert codec.decode(fmt, msgtype, [good[0][:10]]) is None  # the string overruns the message
    if fmt == "ros2":
        big = get_typestore(STORES[fmt]).serialize_cdr(_message(fmt, msgtype, 0, 5, values[0], "wall", "plug"), msgtype,
                                                        little_endian=False)
        assert codec.decode(fmt, msgtype, [bytes(big)]) is None
        padded = bytearray(good[3])
        padded[4 + 8 + 4 + 5] = 1  # a padding byte after "wall\0" that rosbags would ignore
        assert codec.decode(fmt, msgtype, good[:3] + [bytes(padded)] + good[4:]) is None


# -- import: the fast path against reading every message with rosbags ----------------------------
def _same_import(path, options=None):
    """The demonstration (or the error) of both paths, which must agree."""
    options = options or ImportOptions()
    outcomes = []
    for fast_decode in (True, False):
        try:
            outcomes.append(read._import_bag(path, options, fast_decode))
        except BagError as error:
            outcomes.append(str(error))
    assert outcomes[0] == outcomes[1]
    return outcomes[0]


def _decodes(path, topic, msgtype):
    """Whether the fast path takes ``topic`` of the bag at ``path``."""
    with AnyReader([path], default_typestore=codec.reference_typestore("ros2")) as reader:
        messages = list(reader.messages())
        fmt = "ros2" if reader.is2 else "ros1"
        return codec.decode_stream(reader, fmt, topic, msgtype, messages) is not None


@pytest.mark.parametrize("fmt, storage, name", [("ros1", "sqlite3", "t.bag"), ("ros2", "sqlite3", "t"), ("ros2", "mcap", "t")],
                         ids=["ros1", "ros2-sqlite3", "ros2-mcap"])
def test_our_bags_import_as_before_through_the_fast_path(tmp_path, fmt, storage, name):
    spinning = make_demo(3, spin=True, steps=400)
    for twist, frame in ((True, "wall"), (False, "abc")):
        path = export_bag(spinning, tmp_path / f"{twist}{name}", format=fmt, storage=storage, twist=twist,
                          frame_id=frame, epoch=1_700_000_000.0)
        demo = _same_import(path)
        np.testing.assert_array_equal(demo.wrench, spinning.wrench)
        np.testing.assert_array_equal(demo.true_position, spinning.true_position)
        topics = [(codec.WRENCH_TOPIC, codec.WRENCH_STAMPED), (codec.POSE_TOPIC, codec.POSE_STAMPED)]
        topics += [(codec.TWIST_TOPIC, codec.TWIST_STAMPED)] if twist else []
        assert all(_decodes(path, topic, msgtype) for topic, msgtype in topics)
    reckoned = export_bag(spinning.replace(true_position=None), tmp_path / f"r{name}", format=fmt, storage=storage)
    _same_import(reckoned, ImportOptions(differentiate=True))


FOREIGN_CASES = {  # each format with each pose type (the import tests pair them otherwise)
    "ros1-pose": ("ros1", "sqlite3", "lab.bag", "PoseStamped"),
    "ros1-transform": ("ros1", "sqlite3", "lab.bag", "TransformStamped"),
    "ros2-mcap-pose": ("ros2", "mcap", "lab", "PoseStamped"),
    "ros2-sqlite3-transform": ("ros2", "sqlite3", "lab", "TransformStamped"),
}


@pytest.mark.parametrize("fmt, storage, name, pose_type", list(FOREIGN_CASES.values()), ids=list(FOREIGN_CASES))
def test_foreign_bags_import_as_before(tmp_path, fmt, storage, name, pose_type):
    path, _, _ = foreign_bag(tmp_path / name, fmt, storage, pose_type=pose_type)
    _same_import(path, FOREIGN)
    assert _decodes(path, WRENCH, codec.WRENCH_STAMPED) and _decodes(path, POSE, f"geometry_msgs/msg/{pose_type}")
    if fmt == "ros1":  # NaN samples are dropped after decoding, whatever the format
        nan, _, _ = foreign_bag(tmp_path / f"nan{name}", fmt, storage, pose_type=pose_type, nan_wrench=(3, 300), nan_pose=(7,))
        assert _same_import(nan, FOREIGN).meta["import"]["dropped_nan"] == {"wrench": 2, "pose": 1}


def test_foreign_bad_bags_fail_as_before(tmp_path):
    swapped, _, _ = foreign_bag(tmp_path / "swap.bag", swap_wrench=700)
    assert "clock jumps back by" in _same_import(swapped, FOREIGN)
    early, _, _ = foreign_bag(tmp_path / "early.bag", pose_until=8.0)
    assert "not covered" in _same_import(early, FOREIGN)
    assert _same_import(early, replace(FOREIGN, truncate=True)).meta["import"]["truncated"]
    assert "rotate_wrench needs a pose stream" in _same_import(_twist_only(tmp_path), ImportOptions(rotate_wrench=True))
    for name, kwargs, cut in [("c.bag", {}, 0.5), ("d.bag", {}, 0.98), ("m", {"format": "ros2", "storage": "mcap"}, 0.9)]:
        path = export_bag(make_demo(11, steps=60), tmp_path / name, **kwargs)
        target = path if path.is_file() else next(p for p in path.iterdir() if p.suffix == ".mcap")
        target.write_bytes(target.read_bytes()[: int(target.stat().st_size * cut)])
        error = _same_import(path)
        assert "truncated or corrupt" in error or "empty" in error


def test_unstamped_wrench_is_decoded_on_bag_times(tmp_path):
    m = Messages("ros2")
    ns = 5_000_000_000 + np.cumsum(np.full(40, 10_000_000))
    wrench = np.zeros((40, 6))
    wrench[25:, 0] = 3.0
    path = write_bag(tmp_path / "plain", "ros2", {
        "/ft": ("geometry_msgs/msg/Wrench", [(int(n), m.wrench(w)) for n, w in zip(ns, wrench)]),
        "/twist": ("geometry_msgs/msg/TwistStamped", [(int(n), m.twist_stamped(int(n), [0.0, 0.01, 0], [0, 0, 0.1])) for n in ns]),
    }, storage="mcap")
    options = ImportOptions(wrench_topic="/ft", twist_topic="/twist")
    demo = _same_import(path, options)
    np.testing.assert_array_equal(demo.time, (ns - ns[0]) * 1e-9)
    assert _decodes(path, "/ft", "geometry_msgs/msg/Wrench")


def _custom_wrench_store():
    """A typestore whose geometry_msgs/msg/WrenchStamped carries one more float64 than the standard one."""
    noetic = get_typestore(Stores.ROS1_NOETIC)
    store = get_typestore(Stores.EMPTY)
    store.register({name: noetic.fielddefs[name] for name in
                    ("std_msgs/msg/Header", "geometry_msgs/msg/Vector3", "geometry_msgs/msg/Wrench")})
    store.register(get_types_from_msg("std_msgs/Header header\ngeometry_msgs/Wrench wrench\nfloat64 quality\n",
                                      "geometry_msgs/msg/WrenchStamped"))
    return store


def test_other_layouts_and_irregular_streams_fall_back(tmp_path):
    """A type defined otherwise by the bag, frame ids that change, big-endian CDR: read as before."""
    from rosbags.rosbag1 import Writer

    store, standard = _custom_wrench_store(), get_typestore(Stores.ROS1_NOETIC)
    t, s = store.types, standard.types
    ns = 1_000_000_000 + 10_000_000 * np.arange(50)
    path = tmp_path / "custom.bag"
    with Writer(path) as writer:
        wrench_c = writer.add_connection(codec.WRENCH_TOPIC, codec.WRENCH_STAMPED, typestore=store)
        twist_c = writer.add_connection(codec.TWIST_TOPIC, codec.TWIST_STAMPED, typestore=standard)
        for i, n in enumerate(ns.tolist()):
            sec, nsec = divmod(n, 10**9)
            header = t["std_msgs/msg/Header"](seq=i, stamp=t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec), frame_id="ft")
            vec = t["geometry_msgs/msg/Vector3"]
            message = t[codec.WRENCH_STAMPED](header=header, quality=0.5, wrench=t["geometry_msgs/msg/Wrench"](
                force=vec(x=3.0 * (i > 30), y=0.1 * i, z=0.0), torque=vec(x=0.0, y=0.0, z=0.0)))
            writer.write(wrench_c, n, store.serialize_ros1(message, codec.WRENCH_STAMPED))
            header = s["std_msgs/msg/Header"](seq=i, stamp=s["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec),
                                              frame_id="mocap" if i % 2 else "map")  # frame ids of one length, changing
            twist = s["geometry_msgs/msg/Twist"](linear=s["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
                                                 angular=s["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0))
            writer.write(twist_c, n, standard.serialize_ros1(s[codec.TWIST_STAMPED](header=header, twist=twist),
                                                             codec.TWIST_STAMPED))
    demo = _same_import(path, ImportOptions(remove_bias=False))
    np.testing.assert_array_equal(demo.wrench[:, 1], 0.1 * np.arange(50))
    assert not _decodes(path, codec.WRENCH_TOPIC, codec.WRENCH_STAMPED)
    assert not _decodes(path, codec.TWIST_TOPIC, codec.TWIST_STAMPED)

    humble = get_typestore(Stores.ROS2_HUMBLE)
    m = Messages("ros2")
    big = tmp_path / "big"
    from rosbags.rosbag2 import Writer as Writer2

    with Writer2(big, version=9) as writer:
        connections = [writer.add_connection(topic, msgtype, typestore=humble) for topic, msgtype in
                       ((codec.WRENCH_TOPIC, codec.WRENCH_STAMPED), (codec.TWIST_TOPIC, codec.TWIST_STAMPED))]
        for i, n in enumerate(ns.tolist()):
            messages = (m.wrench_stamped(n, [0.2 * i, 0, 0, 0, 0, 0]), m.twist_stamped(n, [0, 0, 0], [0, 0, 0]))
            for connection, message in zip(connections, messages):
                writer.write(connection, n, humble.serialize_cdr(message, connection.msgtype, little_endian=False))
    np.testing.assert_array_equal(_same_import(big, ImportOptions(remove_bias=False)).wrench[:, 0], 0.2 * np.arange(50))
    assert not _decodes(big, codec.WRENCH_TOPIC, codec.WRENCH_STAMPED)


# -- worker processes ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def short_set():
    """Four short demonstrations (one spinning), kept short so that the worker tests take seconds."""
    return DemoSet([make_demo(i, steps=150, spin=i == 2, meta={"teacher": i}) for i in range(4)], {"seed": 1})


def test_two_workers_give_the_same_bags_and_demonstrations(short_set, tmp_path):
    counts = {}
    for n_jobs in (1, 2):
        calls = []
        export_bags(short_set, tmp_path / "ros1", format="ros1", n_jobs=n_jobs, overwrite=True, progress=calls.append)
        counts[n_jobs] = calls
        if n_jobs == 1:
            written = {p.name: p.read_bytes() for p in (tmp_path / "ros1").iterdir()}
    assert {p.name: p.read_bytes() for p in (tmp_path / "ros1").iterdir()} == written
    assert counts == {1: [1] * 4, 2: [1] * 4}
    export_bags(short_set, tmp_path / "ros2", format="ros2", storage="mcap", n_jobs=2)
    for folder in ("ros1", "ros2"):
        calls = []
        one = import_bags([tmp_path / folder])
        two = import_bags([tmp_path / folder], n_jobs=2, progress=calls.append)
        assert two.ok and two.demos == one.demos and len(two.demos) == 4 and calls == [1] * 4
    # a failing bag: its error, raised once the others are done, and nothing left behind
    good = short_set[0]
    bad = good.replace(time=good.time - 5.0)  # negative ROS stamps
    calls = []
    with pytest.raises(ValueError, match="non-negative"):
        export_bags([good, bad, good, bad], tmp_path / "set", format="ros1", n_jobs=2, progress=calls.append)
    assert list((tmp_path / "set").iterdir()) == [] and calls == [1]


def test_bad_bags_among_good_ones_are_named_with_two_workers(tmp_path, caplog):
    folder = tmp_path / "session"
    folder.mkdir()
    export_bag(make_demo(20, steps=40), folder / "a.bag")
    (folder / "b.bag").write_bytes(b"#ROSBAG V2.0\n" + bytes(100))
    foreign_bag(folder / "c.bag", nan_wrench=(5,))  # imports with a warning logged in the worker
    export_bag(make_demo(21, steps=40), folder / "d", format="ros2")
    paths = [folder / "a.bag", folder / "b.bag", tmp_path / "missing.bag", folder / "c.bag", folder / "d"]
    options = ImportOptions(wrench_topic=WRENCH, pose_topic=POSE)  # a.bag and d lack these topics: they fail too
    results, logs = {}, {}
    for n_jobs in (1, 2):
        caplog.clear()
        with caplog.at_level(logging.WARNING, logger="pbdpomdp.io.rosbag"):
            results[n_jobs] = import_bags(paths, options, n_jobs=n_jobs)
        logs[n_jobs] = [(r.levelname, r.getMessage()) for r in caplog.records]
    one, two = results[1], results[2]
    assert [p for p, _ in two.errors] == [tmp_path / "missing.bag", folder / "a.bag", folder / "b.bag", folder / "d"]
    assert [p for p, _ in two.errors] == [p for p, _ in one.errors] and two.summary() == one.summary()
    assert all(isinstance(e, type(f)) and str(e) == str(f) for (_, e), (_, f) in zip(two.errors, one.errors))
    assert isinstance(two.errors[2][1], BagError) and two.errors[2][1].path == folder / "b.bag"
    assert f"{folder / 'b.bag'}: cannot read the bag" in two.summary()
    assert two.demos == one.demos and len(two.demos) == 1
    assert logs[2] == logs[1] and any("dropped 1 sample(s) holding NaN/inf" in text for _, text in logs[2])


@pytest.mark.parametrize("n_jobs", [0, 1.5, True, "2"])
def test_n_jobs_is_validated(short_set, tmp_path, n_jobs):
    with pytest.raises(ValueError, match="n_jobs must be a non-zero int"):
        export_bags(short_set, tmp_path, n_jobs=n_jobs)
    with pytest.raises(ValueError, match="n_jobs must be a non-zero int"):
        import_bags([tmp_path], n_jobs=n_jobs)
    assert _parallel.check_jobs(-1) == (os.cpu_count() or 1) and _parallel.check_jobs(-1000) == 1
