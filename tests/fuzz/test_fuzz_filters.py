"""Fuzzing every registered filter with random velocities, intervals and contact features.

Each case resets a filter (:func:`pbdpomdp.estimation.registry.names`, on a 4 cm grid) and runs up
to 30 steps of ``predict(velocity, dt)`` and ``update(feature)``: velocities up to 1 m/s per axis,
intervals of 0, tiny (≤ 1 µs), ordinary (≤ 0.1 s) and large (≤ 10 s), any feature code 0..31, so
also contradictory ones. Every step must end within the time limits with either a ValueError or a
valid state: a finite belief and evidence, a density that is finite, non-negative and sums to one.
Replaying a demonstration (:meth:`Demonstration.with_beliefs`, the filter's own kernel loop when it
has one) must give the beliefs of the step-by-step methods. A huge interval (10 km at 1 cm/s on the
standard 1 cm grid, a clock jump of 1e6 s) must return at once, refused or valid.
"""
from __future__ import annotations

import logging

import numpy as np
import pytest
from hypothesis import given, strategies as st

from pbdpomdp.estimation import Grid, registry
from pbdpomdp.io.dataset import DEFAULT_PRIOR, Demonstration
from pbdpomdp.world import Box, World

from .limits import fuzz_settings, hard_limit, in_child_within

WORLD = World.default("A")
GRID = Grid([0.0, -0.44, -0.24], [0.56, 0.44, 0.24], 0.04)  # 4 cm cells: 14 × 22 × 12
PRIOR = Box([0.02, -0.30, -0.10], [0.12, 0.30, 0.16])
OPTIONS = {"particle": {"n_particles": 500}, "pmf-coarse": {"entropy_resolution": 0.06}}

SPEED = st.one_of(st.just(0.0), st.sampled_from([-1.0, 1.0]), st.floats(-1.0, 1.0), st.floats(-0.05, 0.05))
VELOCITY = st.tuples(SPEED, SPEED, SPEED).map(np.array)
INTERVAL = st.one_of(st.just(0.0), st.floats(0.0, 1e-6), st.floats(0.0, 0.1), st.floats(0.0, 10.0), st.just(10.0))
FEATURE = st.integers(0, 31)
STEPS = st.lists(st.tuples(VELOCITY, INTERVAL, FEATURE), min_size=1, max_size=30)


def _build(name: str):
    return registry.make(name, world=WORLD, grid=GRID, **OPTIONS.get(name, {}))


@pytest.fixture(scope="module")
def filters():
    """One filter of each name, its compiled paths (steps, recovery, replay) run once before the timed cases."""
    built = {name: _build(name) for name in registry.names()}
    logging.disable(logging.WARNING)
    try:
        for f in built.values():
            f.reset(PRIOR, np.random.default_rng(0))
            for velocity, dt, feature in [((0.01, 0, 0), 0.01, 0), ((1, 1, 1), 0.1, 31), ((0, 0, 0), 0.0, 1)]:
                f.predict(np.array(velocity, float), dt)
                f.update(feature)
                f.belief()
            Demonstration(time=[0.0, 0.01], velocity=np.zeros((2, 3)), angular_velocity=np.zeros((2, 3)),
                          wrench=np.zeros((2, 6)), feature=[0, 1]).with_beliefs(f)
    finally:
        logging.disable(logging.NOTSET)
    return built


def _check_state(f, evidence: float) -> np.ndarray:
    belief = f.belief().as_vector()
    assert belief.shape == (4,) and np.all(np.isfinite(belief)), f"belief {belief}"
    assert not np.isnan(evidence), "evidence is NaN"
    pdf = np.asarray(f.pdf)
    assert np.all(np.isfinite(pdf)) and np.all(pdf >= 0) and abs(pdf.sum() - 1.0) < 1e-6, f"pdf sums to {pdf.sum()}"
    return belief


@pytest.mark.parametrize("name", registry.names())
@fuzz_settings(max_examples=25)
@given(steps=STEPS, seed=st.integers(0, 2**32 - 1))
def test_a_filter_ends_every_step_valid_or_refuses_it(filters, name, steps, seed):
    f = filters[name]
    f.reset(PRIOR, np.random.default_rng(seed))
    logging.disable(logging.WARNING)  # recoveries from contradictory features are logged: not what is tested
    try:
        with hard_limit():
            for velocity, dt, feature in steps:
                try:
                    f.predict(velocity, dt)
                    evidence = f.update(feature)
                except ValueError as error:
                    assert str(error) and "\n" not in str(error), repr(error)
                    return  # refused (for instance a displacement beyond the grid)
                _check_state(f, evidence)
    finally:
        logging.disable(logging.NOTSET)


def _replayed(name: str, f, steps) -> tuple[np.ndarray, np.ndarray]:
    """Beliefs of ``with_beliefs`` over a demonstration of ``steps`` and of the methods called one by one."""
    dt = np.array([max(s[1], 1e-6) for s in steps])  # time strictly increasing: intervals > 0
    demo = Demonstration(time=np.cumsum(dt), velocity=np.array([s[0] for s in steps]),
                         angular_velocity=np.zeros((len(steps), 3)), wrench=np.zeros((len(steps), 6)),
                         feature=[s[2] for s in steps])
    replayed = demo.with_beliefs(f).belief
    f.reset(DEFAULT_PRIOR, np.random.default_rng(0))  # what with_beliefs resets with
    rows = []
    for velocity, interval, feature in zip(demo.velocity, demo.intervals(), demo.feature):
        f.predict(velocity, float(interval))
        f.update(int(feature))
        rows.append(f.belief().as_vector())
    return replayed, np.array(rows)


@pytest.mark.parametrize("name", registry.names())
def test_a_replay_has_the_beliefs_of_the_steps(filters, name):
    """The fuzz test's property on one fixed demonstration: 10 steps of 1 cm/s, the last two in contact."""
    steps = [(np.array([0.01, 0.0, 0.0]), 0.01, 0)] * 8 + [(np.array([0.0, 0.01, 0.0]), 0.01, 1)] * 2
    replayed, stepped = _replayed(name, filters[name], steps)
    np.testing.assert_allclose(replayed, stepped, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("name", registry.names())
@fuzz_settings(max_examples=15)
@given(steps=st.lists(st.tuples(VELOCITY, INTERVAL, FEATURE), min_size=2, max_size=30))
def test_a_replayed_demonstration_has_the_beliefs_of_the_steps(filters, name, steps):
    logging.disable(logging.WARNING)
    try:
        with hard_limit():
            try:
                replayed, stepped = _replayed(name, filters[name], steps)
            except ValueError as error:
                assert str(error) and "\n" not in str(error), repr(error)
                return
    finally:
        logging.disable(logging.NOTSET)
    assert np.all(np.isfinite(replayed))
    np.testing.assert_allclose(replayed, stepped, rtol=1e-9, atol=1e-12)


#: How long one huge step may take, s (a pass over the 1 cm grid takes milliseconds).
HUGE_STEP_LIMIT = 3.0


@pytest.fixture(scope="module")
def fine_filters():
    """One filter of each name on the standard 1 cm grid, reset and one ordinary step run."""
    built = {name: registry.make(name, world=WORLD, grid=Grid.standard(), **OPTIONS.get(name, {}))
             for name in registry.names()}
    for f in built.values():
        f.reset(PRIOR, np.random.default_rng(0))
        f.predict(np.array([0.01, 0.0, 0.0]), 0.01)
        f.update(0)
    return built


@pytest.mark.parametrize("name", registry.names())
def test_a_huge_interval_returns_at_once_refused_or_valid(fine_filters, name):
    f = fine_filters[name]

    def step() -> None:  # in a child process: a hang is killed there, the filter here is untouched
        logging.disable(logging.WARNING)
        f.predict(np.array([0.01, 0.0, 0.0]), 1e6)
        _check_state(f, f.update(0))

    try:
        in_child_within(HUGE_STEP_LIMIT, step)
    except ValueError as error:
        assert str(error) and "\n" not in str(error), repr(error)
