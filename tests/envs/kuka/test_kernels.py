"""The numba torque-loop kernel agrees with its NumPy twin (house rule 4)."""
import numpy as np
import pytest

from pbdpomdp.envs.kuka._kernels import impedance_substep, impedance_substep_numpy


def _inputs(rng, n, force_scale):
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    qs, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return dict(
        jac=rng.normal(size=(6, n)), qvel=rng.normal(size=n) * 0.1, qpos=rng.normal(size=n), bias=rng.normal(size=n),
        site_pos=rng.normal(size=3) * 0.01, site_mat=np.ascontiguousarray(q), raw=rng.normal(size=6) * force_scale,
        tare=rng.normal(size=6) * 0.1, sensor_mat=np.ascontiguousarray(qs), noise=rng.normal(size=6) * 0.05,
        command=rng.normal(size=6) * 0.02, stiffness=np.array([800.0, 800, 800, 40, 40, 40]),
        damping=np.array([80.0, 80, 80, 3, 3, 3]), posture=rng.normal(size=n),
        projector=rng.normal(size=(n, n)) * 0.1,
        params=np.array([3.0, 1.0, 8.0, 0.02, 0.05, 0.02, 0.17, 0.001, 1.0, float(n == 7), 4.0, 1.0]))


@pytest.mark.parametrize("n, force_scale", [(7, 0.5), (7, 5.0), (7, 20.0), (6, 3.0)])
def test_kernel_matches_numpy_twin(n, force_scale):
    rng = np.random.default_rng(n * 100 + int(force_scale))
    inputs = _inputs(rng, n, force_scale)
    states = []
    for kernel in (impedance_substep, impedance_substep_numpy):
        filtered = np.zeros(6)
        ref_pos = np.zeros(3)
        ref_rot = np.eye(3)
        flags = np.zeros(2)
        outs = [np.zeros(n), np.zeros(6), np.zeros(6), np.zeros(6)]
        history = []
        for _ in range(20):  # several steps: the filter, the contact latch and the stop engage
            kernel(**inputs, filtered=filtered, ref_pos=ref_pos, ref_rot=ref_rot, flags=flags, tau=outs[0],
                   phi=outs[1], twist=outs[2], ref_twist=outs[3])
            history.append(np.concatenate([filtered, ref_pos, ref_rot.ravel(), flags, *outs]))
        states.append(np.array(history))
    np.testing.assert_allclose(states[0], states[1], rtol=1e-10, atol=1e-12)
    assert np.all(np.isfinite(states[0]))
