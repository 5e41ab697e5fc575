"""The robot's angular command: the reference orientation held during the search, π_θ2 during insertion."""
import numpy as np
import pytest

from pbdpomdp.envs.kuka import OrientationHold
from pbdpomdp.envs.kuka.env import MAX_ANGULAR_SPEED


class FixedOmega:
    """A stand-in wrench policy: always the same angular velocity."""

    def __init__(self, omega):
        self.omega = np.asarray(omega, dtype=float)
        self.calls = 0

    def sample(self, wrench, rng):
        self.calls += 1
        return self.omega.copy()


def test_orientation_is_held_during_the_search_and_sampled_from_pi_theta2_during_insertion():
    wrench_policy = FixedOmega([0.2, 0.0, 0.0])
    hold = OrientationHold(2.0, wrench_policy, np.random.default_rng(0))
    np.testing.assert_allclose(hold.omega(False, np.zeros(6)), 0.0)  # at the reference: nothing to do
    for _ in range(50):
        np.testing.assert_allclose(hold.omega(True, np.zeros(6)), [0.2, 0.0, 0.0])
    assert wrench_policy.calls == 50 and hold.insertion_steps == 50
    tilt = hold.rotvec()
    assert tilt[0] == pytest.approx(0.1, rel=1e-6)  # 50 steps of 10 ms at 0.2 rad/s
    back = hold.omega(False, np.zeros(6))  # the search again: turn back toward R_r = I
    assert back[0] < 0 and abs(back[0]) == pytest.approx(0.2, rel=1e-6)
    for _ in range(400):
        hold.omega(False, np.zeros(6))
    assert np.linalg.norm(hold.rotvec()) < 1e-3
    huge = OrientationHold(1.0, FixedOmega([50.0, 0.0, 0.0]), np.random.default_rng(0))
    assert huge.omega(True, np.zeros(6))[0] == MAX_ANGULAR_SPEED == 1.0  # bounded like the environment's command
    none = OrientationHold(1.0, None, np.random.default_rng(0))
    np.testing.assert_allclose(none.omega(True, np.zeros(6)), 0.0)  # no π_θ2: orientation held


def test_the_reference_advances_by_the_control_step():
    slow = OrientationHold(1.0, FixedOmega([0.0, 0.0, 0.5]), np.random.default_rng(0), dt=0.02)
    for _ in range(10):
        slow.omega(True, np.zeros(6))
    assert slow.rotvec()[2] == pytest.approx(0.5 * 0.02 * 10, rel=1e-9)
