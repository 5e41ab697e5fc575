"""Simulated teachers: registry, conformance (own belief only, determinism, no mutation), trials, protocol."""
import numpy as np
import pytest

from pbdpomdp.envs.search import SearchConfig, SearchEnv
from pbdpomdp.envs.teachers import (GROUPS, PROFILES, STRATEGIES, WORST, Teacher, TeacherProfile, TrialSpec,
                                    coarse_grid, fine_grid, make_teacher, protocol_schedule, run_protocol,
                                    run_trial, teacher_ids)
from pbdpomdp.io.dataset import Demonstration, DemoSet
from pbdpomdp.world import World


class SensesOnly(dict):
    """An observation that refuses to show anything but what a blindfolded person feels."""

    def __getitem__(self, key):
        if key not in ("velocity", "feature"):
            raise AssertionError(f"the teacher read {key!r}")
        return super().__getitem__(key)


def test_registry_and_profiles():
    assert teacher_ids() == tuple(range(1, 11))
    assert set(GROUPS["A"]) | set(GROUPS["B"]) == set(teacher_ids())
    assert WORST == (5, 7)
    assert len({p.strategy for p in PROFILES.values()}) >= 8
    assert {p.strategy for p in PROFILES.values()} <= set(STRATEGIES)
    assert PROFILES[5].strategy == "top-jump"  # Fig. 4.17: the top edge first, then a jump
    # the worst two perceive worst and are the slowest
    good = [t for t in teacher_ids() if t not in WORST]
    for t in WORST:
        assert PROFILES[t].gain_error > max(PROFILES[g].gain_error for g in good)
        assert PROFILES[t].slide_speed < min(PROFILES[g].slide_speed for g in good)
    teacher = make_teacher(3, hesitation=0.0)
    assert teacher.profile.hesitation == 0.0 and teacher.profile.strategy == "top-edge"
    for bad in (0, 11, "1", True):
        with pytest.raises(ValueError, match="teacher"):
            make_teacher(bad)
    with pytest.raises(ValueError, match="unknown"):
        make_teacher(1, colour="red")
    with pytest.raises(ValueError, match="strategy"):
        TeacherProfile(1, "teleport")
    with pytest.raises(ValueError, match="speed"):
        TeacherProfile(1, "corner", speed=-0.1)
    with pytest.raises(ValueError, match="hesitation"):
        TeacherProfile(1, "corner", hesitation=1.5)


def test_teacher_grids_cover_the_wall_edges_and_the_socket():
    grid = coarse_grid()
    assert grid.lower[0] == pytest.approx(-0.02) and grid.resolution == 0.01
    world = World.default("C").with_socket_at(0.2, -0.1)
    fine = fine_grid(world)
    assert fine.resolution == 0.0025
    assert np.all(fine.lower[1:] <= world.socket_position[1:] - 0.05)
    assert fine.upper[0] >= 0.05 + 0.02  # above socket C's face


def rollout(teacher, world, seed, steps):
    env = SearchEnv(SearchConfig(socket=world.socket, start=(0.45, 0.1, 0.12), termination="budget"),
                    seed=np.random.default_rng(seed))
    teacher.reset(env.world, np.random.default_rng(seed + 1))
    ts = env.reset()
    commands, positions = [], []
    for _ in range(steps):
        observation = SensesOnly(velocity=ts.observation["velocity"], feature=ts.observation["feature"])
        kept = observation["velocity"].copy()
        command = teacher.act(observation)
        np.testing.assert_array_equal(observation["velocity"], kept)  # input not mutated
        assert command.shape == (3,) and np.all(np.isfinite(command))
        commands.append(command)
        ts = env.step(command)
        positions.append(ts.observation["true_position"])
    return np.array(commands), np.array(positions)


@pytest.mark.parametrize("teacher_id", [2, 5, 7])
def test_conformance_own_senses_only_and_deterministic(teacher_id):
    world = World.default("A")
    a, pa = rollout(make_teacher(teacher_id), world, 3, 500)
    b, _ = rollout(make_teacher(teacher_id), world, 3, 500)
    c, _ = rollout(make_teacher(teacher_id), world, 4, 500)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert pa[:, 0].min() < 0.002  # it walked to the wall and touches it
    belief = make_teacher(teacher_id)
    with pytest.raises(RuntimeError, match="reset"):
        belief.act({"velocity": np.zeros(3), "feature": 0})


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


def test_teacher_accepts_a_moved_socket_and_rejects_bad_arguments():
    world = World.default("C").with_socket_at(0.25, 0.1)
    teacher = make_teacher(1)
    teacher.reset(world, np.random.default_rng(0))
    command = teacher.act({"velocity": np.zeros(3), "feature": 0})
    assert command[0] < 0  # heads for the wall
    with pytest.raises(ValueError, match="world"):
        teacher.reset("A", np.random.default_rng(0))
    with pytest.raises(ValueError, match="rng"):
        teacher.reset(world, 0)
    with pytest.raises(ValueError, match="profile"):
        Teacher("fast")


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
