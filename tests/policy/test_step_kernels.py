"""The baseline policies' and the controller's step kernels against their NumPy twins, and the policy
classes and the controller, which call them."""
import numpy as np
import pytest

from pbdpomdp.policy import _baseline_kernels as BK
from pbdpomdp.policy import _control_kernels as CK
from pbdpomdp.policy.baselines import GreedyPolicy, NoisyGreedyDemonstrator, SpiralPolicy
from pbdpomdp.policy.control import ControllerConfig, SearchController, _controller_params


def beliefs(rng, n):
    scale = rng.choice([1e-13, 1e-6, 0.003, 0.05, 0.3], (n, 1))
    b = rng.normal(0, 1, (n, 4)) * scale
    return np.concatenate([b, [[0.0, 0.0, 0.0, -5.0], [0.004, 0.0, 0.0, 1.0], [0.1, 0.0, 1e-10, -9.0]]])


def test_greedy_kernel_is_its_twin_and_points_at_the_socket():
    rng = np.random.default_rng(1)
    for b in beliefs(rng, 2000):
        fast, slow = np.empty(3), np.empty(3)
        assert BK.greedy_direction(b, fast) == BK.greedy_direction_numpy(b, slow)
        np.testing.assert_allclose(fast, slow, rtol=1e-12, atol=1e-15)
        assert abs(np.linalg.norm(fast) - 1) < 1e-12
        if np.linalg.norm(b[:3]) > 1e-9:
            np.testing.assert_allclose(fast, -b[:3] / np.linalg.norm(b[:3]), rtol=1e-9)
    np.testing.assert_array_equal(GreedyPolicy().direction(np.zeros(4), np.zeros(3)), [-1.0, 0.0, 0.0])


def test_spiral_kernel_is_its_twin_through_its_phases():
    rng = np.random.default_rng(2)
    params = np.array([0.02, 0.005, 0.2])
    fast_state, slow_state = np.zeros(1, dtype=np.int64), np.zeros(1, dtype=np.int64)
    phases = set()
    for b in np.concatenate([beliefs(rng, 500) + [0.05, 0, 0, 0], beliefs(rng, 1500)]):
        fast, slow = np.empty(3), np.empty(3)
        assert BK.spiral_direction(b, params, fast_state, fast) == BK.spiral_direction_numpy(b, params, slow_state, slow)
        assert fast_state[0] == slow_state[0]
        phases.add(int(fast_state[0]))
        np.testing.assert_allclose(fast, slow, rtol=1e-12, atol=1e-15)
    assert phases == {BK.CENTRE, BK.SPIRALLING} or phases == {BK.APPROACH, BK.CENTRE, BK.SPIRALLING}
    policy = SpiralPolicy()
    policy.reset()
    policy.direction(np.array([0.001, 0.0, 0.0, 0.0]), np.zeros(3))
    assert policy.phase_ == "spiral"


def test_noisy_greedy_kernel_is_its_twin_and_the_class_draws_one_triple_a_step():
    rng = np.random.default_rng(3)
    params = np.array([0.99, 0.6 * np.sqrt(0.02)])
    p_fast, p_slow = np.full(3, 0.2), np.full(3, 0.2)
    for b in beliefs(rng, 1000):
        normal = rng.standard_normal(3)
        fast, slow = np.empty(3), np.empty(3)
        assert BK.noisy_greedy_direction(b, params, p_fast, normal, fast) == \
            BK.noisy_greedy_direction_numpy(b, params, p_slow, normal, slow)
        np.testing.assert_allclose(p_fast, p_slow, rtol=1e-12)
        np.testing.assert_allclose(fast, slow, rtol=1e-12, atol=1e-15)
    policy, generator = NoisyGreedyDemonstrator(), np.random.default_rng(4)
    policy.reset(np.random.default_rng(4))
    generator.standard_normal(3)  # the reset's draw
    b = np.array([0.1, 0.05, 0.0, -3.0])
    perturbation = policy._perturbation.copy()
    got = policy.direction(b, np.zeros(3))
    want = np.empty(3)
    BK.noisy_greedy_direction_numpy(b, policy._params, perturbation, generator.standard_normal(3), want)
    np.testing.assert_allclose(got, want, rtol=1e-12)


CONFIGS = [ControllerConfig(), ControllerConfig(modulation="tangential", hold_contact=True),
           ControllerConfig(modulation="edges", over_limit="comply", tangent_floor=0.3, lift_priority=True),
           ControllerConfig(modulate=False, force_limit=4.0, over_limit="comply")]


@pytest.mark.parametrize("config", CONFIGS, ids=range(len(CONFIGS)))
def test_controller_kernel_is_its_twin_for_every_option(config):
    rng = np.random.default_rng(5)
    params = _controller_params(config)
    s_fast, s_slow = np.zeros(1, dtype=np.int64), np.zeros(1, dtype=np.int64)
    for _ in range(3000):
        direction = rng.normal(0, 1, 3)
        direction /= np.linalg.norm(direction)
        wrench = rng.normal(0, 1, 6) * rng.choice([0.1, 3.0, 8.0])
        feature = int(rng.choice([0, 1, 3, 5, 16, 17]))
        position = rng.normal(0, 0.1, 3)
        fast, slow = np.empty(3), np.empty(3)
        CK.command(direction, wrench, feature, position, params, s_fast, fast)
        CK.command_numpy(direction, wrench, feature, position, params, s_slow, slow)
        assert s_fast[0] == s_slow[0]
        np.testing.assert_allclose(fast, slow, rtol=1e-9, atol=1e-15)


def test_controller_methods_call_the_kernel():
    controller = SearchController(ControllerConfig(hold_contact=True))
    command = controller.command(np.array([-1.0, 0.0, 0.0]), np.array([3.0, 0, 0, 0, 0, 0]), 1, np.zeros(3))
    assert controller.touched_ and command[0] == pytest.approx(0.0)  # at 3 N the regulation holds still
    controller.reset()
    assert not controller.touched_
    assert controller.speed(np.array([1.0, 0.0, 0.0])) == ControllerConfig().max_speed
