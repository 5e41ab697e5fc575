"""Simulated teachers: registry, grids, conformance (own belief only, determinism, no mutation), arguments.

The protocol that records their trials is tested in tests/test_protocol.py."""
import numpy as np
import pytest

from pbdpomdp.envs.search import SearchConfig, SearchEnv
from pbdpomdp.envs.teachers import (GROUPS, PROFILES, STRATEGIES, WORST, Teacher, TeacherProfile, coarse_grid,
                                    fine_grid, make_teacher, teacher_ids)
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
