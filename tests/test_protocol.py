"""The demonstration protocol (pbdpomdp.protocol): one trial recorded, the schedule of §4.3.1, the
whole protocol independent of the worker count, a part of it the same as the whole."""
import numpy as np
import pytest

from pbdpomdp.envs.teachers import GROUPS, make_teacher, teacher_ids
from pbdpomdp.io.dataset import Demonstration, DemoSet
from pbdpomdp.protocol import TrialSpec, protocol_schedule, run_protocol, run_trial
from pbdpomdp.world import World


def test_run_trial_records_a_demonstration():
    spec = TrialSpec(teacher=9, group="B", socket="B", trial=1, block=1)
    demo = run_trial(make_teacher(9), spec, np.random.SeedSequence(0, spawn_key=(9, 1)), time_limit=40.0)
    assert isinstance(demo, Demonstration)
    assert demo.meta["teacher"] == 9 and demo.meta["socket"] == "B" and demo.meta["source"] == "simulated-teacher"
    np.testing.assert_allclose(np.diff(demo.time), 0.01)
    assert demo.wrench.shape == (len(demo), 6) and demo.true_position.shape == (len(demo), 3)
    world = World.default("B")
    start = np.array(demo.meta["start"])
    assert np.all(start >= [0.40, -0.40, 0.05]) and np.all(start <= [0.50, 0.40, 0.20])
    np.testing.assert_array_equal(demo.true_position[0], start)
    # edge_at is the first socket contact of the true path
    contact = world.socket_contact(demo.true_position)
    assert demo.edge_at is not None and contact[demo.edge_at] and not contact[:demo.edge_at].any()
    assert demo.meta["success"] == (demo.connected_at is not None)
    if demo.meta["success"]:
        assert demo.connected_at == len(demo) - 1 and world.is_connected(demo.true_position[-1])
    # velocities are the motion capture's: true displacement over dt plus mm/s noise
    error = demo.velocity[1:] - np.diff(demo.true_position, axis=0) / 0.01
    assert error.std() < 0.005


def test_a_good_teacher_connects_socket_b():
    results = [run_trial(make_teacher(9), TrialSpec(9, "B", "B", k, 1), np.random.SeedSequence(1, spawn_key=(9, k)),
                         time_limit=60.0) for k in (1, 2)]
    assert any(d.meta["success"] for d in results)


def test_protocol_schedule_follows_the_thesis():
    specs = protocol_schedule(15)
    assert len(specs) == 300
    for t in teacher_ids():
        mine = [s for s in specs if s.teacher == t]
        first = "A" if t in GROUPS["A"] else "B"
        second = "B" if first == "A" else "A"
        assert [s.socket for s in mine] == [first] * 15 + [second] * 15
        assert [s.trial for s in mine] == list(range(1, 31))
        assert {s.group for s in mine} == {"A" if t <= 5 else "B"}
    with pytest.raises(ValueError, match="trials_per_socket"):
        protocol_schedule(0)
    with pytest.raises(ValueError, match="teachers"):
        protocol_schedule(2, teachers=[11])


def test_run_protocol_does_not_depend_on_the_worker_count():
    options = dict(trials_per_socket=1, teachers=[4, 6], time_limit=15.0)
    serial = run_protocol(seed=5, n_jobs=1, **options)
    parallel = run_protocol(seed=5, n_jobs=2, **options)
    assert isinstance(serial, DemoSet) and len(serial) == 4
    assert serial == parallel
    assert [d.meta["socket"] for d in serial] == ["A", "B", "B", "A"]
    assert serial.meta["seed"] == 5 and serial.meta["trials_per_socket"] == 1
    assert run_protocol(seed=6, n_jobs=1, **options) != serial
    with pytest.raises(ValueError, match="seed"):
        run_protocol(seed=-1)
    with pytest.raises(ValueError, match="time_limit"):
        run_protocol(time_limit=0.0)
    with pytest.raises(ValueError, match="n_jobs"):
        run_protocol(n_jobs=0)


def test_a_part_of_the_protocol_is_the_same_as_the_whole_and_progress_is_reported():
    counted = []
    whole = run_protocol(seed=2, trials_per_socket=1, teachers=[8], time_limit=10.0, progress=counted.append)
    part = run_protocol(seed=2, trials_per_socket=1, teachers=[8], time_limit=10.0, trial_numbers=[2])
    assert sum(counted) == 2 and len(part) == 1
    assert part[0] == whole[1] and part[0].meta["trial"] == 2 and part[0].meta["block"] == 2
    with pytest.raises(ValueError, match="no trial"):
        run_protocol(seed=2, trials_per_socket=1, teachers=[8], trial_numbers=[5])
    with pytest.raises(ValueError, match="blocks"):
        run_protocol(seed=2, trials_per_socket=1, teachers=[8], blocks=[3])
    by_socket = run_protocol(seed=2, trials_per_socket=1, teachers=[8], time_limit=10.0, sockets=["B"])
    assert len(by_socket) == 1 and by_socket[0] == whole.select(socket="B")[0] and by_socket.meta["sockets"] == ["B"]
    with pytest.raises(ValueError, match="sockets"):
        run_protocol(seed=2, trials_per_socket=1, teachers=[8], sockets=["C"])
