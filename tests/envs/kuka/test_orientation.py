"""The robot's angular command: the reference held during the search, π_θ2 during insertion, its tilt bounded."""
import numpy as np
import pytest

from pbdpomdp.envs.kuka import OrientationHold
from pbdpomdp.envs.kuka.env import MAX_ANGULAR_SPEED
from pbdpomdp.envs.kuka.orientation import tilt_angle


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


def _tilt(hold):
    return float(np.linalg.norm(hold.rotvec()))


@pytest.mark.parametrize("omega", [[0.0, 1.0, 0.0], [0.7, -0.4, 0.9], [50.0, 0.0, -50.0]])
def test_pi_theta2_never_tilts_the_reference_beyond_the_bound(omega):
    bound = np.radians(3.0)
    hold = OrientationHold(2.0, FixedOmega(omega), np.random.default_rng(0), max_tilt=bound)
    tilts = []
    for _ in range(300):  # 3 s of a policy that always asks to turn (unbounded: ~170°)
        hold.omega(True, np.zeros(6))
        tilts.append(_tilt(hold))
    assert max(tilts) <= bound + 1e-9
    assert max(tilts) > 0.99 * bound  # it does turn up to the bound, not stop short of it
    free = OrientationHold(2.0, FixedOmega(omega), np.random.default_rng(0))
    for _ in range(300):
        free.omega(True, np.zeros(6))
    assert _tilt(free) > 10 * bound  # the same policy without the bound


def test_a_turn_back_toward_the_nominal_is_not_shortened_at_the_bound():
    bound = np.radians(3.0)
    hold = OrientationHold(2.0, FixedOmega([0.0, 0.0, 0.5]), np.random.default_rng(0), max_tilt=bound)
    for _ in range(200):
        hold.omega(True, np.zeros(6))
    assert _tilt(hold) == pytest.approx(bound, rel=1e-6)
    hold.wrench_policy = FixedOmega([0.0, 0.0, -0.5])
    np.testing.assert_allclose(hold.omega(True, np.zeros(6)), [0.0, 0.0, -0.5])  # inward: the whole step
    assert _tilt(hold) == pytest.approx(bound - 0.005, rel=1e-6)


def test_the_hold_restores_the_reference_toward_the_nominal_after_pi_theta2():
    bound = np.radians(3.0)
    hold = OrientationHold(2.0, FixedOmega([0.3, -0.6, 0.2]), np.random.default_rng(0), max_tilt=bound)
    for _ in range(100):
        hold.omega(True, np.zeros(6))
    tilts = [_tilt(hold)]
    for _ in range(300):  # π_θ2 not acting: ω = −k angleaxis(R̂_r)
        hold.omega(False, np.zeros(6))
        tilts.append(_tilt(hold))
    assert tilts[0] > 0.99 * bound
    assert all(b < a for a, b in zip(tilts, tilts[1:]) if a > 0)  # strictly toward I at every step
    # about one axis each step turns back by k_R Δt of the tilt: (1 − 0.02)^n of it after n steps
    assert tilts[100] == pytest.approx(tilts[0] * 0.98 ** 100, rel=1e-6)
    assert tilts[-1] == pytest.approx(tilts[0] * 0.98 ** 300, rel=1e-6)


def test_sync_takes_the_robots_reference_and_quaternions_round_trip():
    from scipy.spatial.transform import Rotation

    hold = OrientationHold(2.0, None, np.random.default_rng(0))
    for rotvec in ([0.0, 0.0, 0.0], [0.02, -0.01, 0.03], [3.0, 0.0, 0.0], [0.0, -2.5, 1.0]):
        matrix = Rotation.from_rotvec(rotvec).as_matrix()
        hold.sync(matrix)
        np.testing.assert_allclose(hold.rotvec(), rotvec, atol=1e-9)
        assert tilt_angle(matrix) == pytest.approx(np.linalg.norm(rotvec), abs=1e-7)
    hold.sync(np.eye(3))
    assert hold.quaternion == (1.0, 0.0, 0.0, 0.0)
    np.testing.assert_allclose(hold.omega(False, np.zeros(6)), 0.0)


@pytest.mark.parametrize("bad", [0.0, -0.1, 4.0, float("nan"), "3"])
def test_a_bad_bound_is_refused(bad):
    with pytest.raises(ValueError, match="max_tilt"):
        OrientationHold(2.0, None, np.random.default_rng(0), max_tilt=bad)
