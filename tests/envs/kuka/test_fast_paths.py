"""The control step's fast paths compute the same floats as the array code they replace (bit for bit).

Each reference below is the code as it was before the fast path (whole-array NumPy); the fast path
must give exactly equal results (no tolerance), since contact dynamics amplify any last-bit change.
"""
import types

import numpy as np
import pytest

from pbdpomdp.envs.kuka import make_env
from pbdpomdp.envs.kuka import env as kuka_env
from pbdpomdp.envs.kuka._kernels import mean_rows, mean_rows_numpy
from pbdpomdp.envs.kuka.env import MAX_ANGULAR_SPEED, MAX_SPEED, validate_action
from pbdpomdp.world import HOLE_RADIUS, PLUG_TIPS, feature_from_wrench, feature_probabilities


# -- h(φ) of one wrench ----------------------------------------------------------------------------
def _reference_feature(wrench):
    bits = feature_probabilities(np.asarray(wrench, dtype=float)[None, :]) > 0.5
    return int((bits * (1 << np.arange(5))).sum(axis=-1).astype(np.int64)[0])


def _edge_wrenches():
    """Readings on and around every threshold: ‖F‖ = 1, directed force = 1 N, the ±6 N clip, zeros."""
    out = []
    near = [1.0, np.nextafter(1.0, 2), np.nextafter(1.0, 0), 1.0 + 1e-7, 1.0 - 1e-7, 1.0 + 2e-6, 1.0 - 2e-6]
    for v in near + [-v for v in near] + [0.0, -0.0, 6.0, -6.0, 6.5, -6.5, 1e300, -1e300, 5e-324]:
        for axis in range(3):
            w = np.zeros(6)
            w[axis] = v
            out.append(w)
            w = np.full(6, 0.3)
            w[axis] = v
            out.append(w)
    s = 1.0 / np.sqrt(3.0)  # ‖F‖ ≈ 1 with every component below the bit threshold
    out += [np.array([s, s, s, 0, 0, 0]), np.array([-s, s, -s, 1, 2, 3]), np.array([0.6, 0.8, 0.0, 0, 0, 0])]
    return out


def test_single_wrench_feature_equals_the_vector_path():
    rng = np.random.default_rng(0)
    wrenches = list(rng.normal(scale=3.0, size=(20000, 6))) + list(rng.normal(scale=0.7, size=(5000, 6)))
    wrenches += list(np.round(rng.normal(scale=2.0, size=(5000, 6)), 1))  # many exact 1.0 / 0.0 values
    wrenches += _edge_wrenches()
    with np.errstate(over="ignore"):  # the ±1e300 readings
        for wrench in wrenches:
            code = feature_from_wrench(wrench)
            assert type(code) is int
            assert code == _reference_feature(wrench), wrench.tolist()
        batch = np.array(wrenches)
        np.testing.assert_array_equal(feature_from_wrench(batch), [feature_from_wrench(w) for w in wrenches])


@pytest.mark.parametrize("bad", [[np.nan, 0, 0, 0, 0, 0], [0, 0, 0, 0, 0, np.inf], [0, -np.inf, 0, 0, 0, 0]])
def test_single_wrench_feature_rejects_non_finite(bad):
    with pytest.raises(ValueError, match="NaN or inf"):
        feature_from_wrench(np.array(bad, dtype=float))


# -- the action ----------------------------------------------------------------------------------
def _reference_action(action):
    array = np.asarray(action, dtype=float)
    command = np.zeros(6)
    command[:array.size] = array
    np.clip(command[:3], -MAX_SPEED, MAX_SPEED, out=command[:3])
    np.clip(command[3:], -MAX_ANGULAR_SPEED, MAX_ANGULAR_SPEED, out=command[3:])
    return command


def test_validate_action_equals_np_clip():
    rng = np.random.default_rng(1)
    actions = list(rng.normal(scale=0.3, size=(2000, 6))) + list(rng.normal(scale=0.3, size=(2000, 3)))
    actions += [np.array([MAX_SPEED, -MAX_SPEED, -0.0, MAX_ANGULAR_SPEED, -MAX_ANGULAR_SPEED, 0.0]),
                np.array([1e300, -1e300, 5e-324]), [0, 1, -1], np.array([-0.0, -0.0, -0.0]), (0.1, 0.2, 0.3, 2.0, 0, 0)]
    for action in actions:
        command = validate_action(action)
        reference = _reference_action(action)
        assert command.dtype == np.float64 and command.shape == (6,)
        assert command.tobytes() == reference.tobytes()  # the sign of zero too


# -- the small kernels and the projector ---------------------------------------------------------------
def test_mean_rows_is_the_step_accumulation():
    rng = np.random.default_rng(2)
    for n in (1, 5, 10):
        rows = rng.normal(size=(n, 6)) * 10.0 ** rng.integers(-8, 8, size=(n, 6))
        rows[0, 0] = -0.0
        reference = np.zeros(6)
        for row in rows:
            reference += row
        reference /= n
        for kernel in (mean_rows, mean_rows_numpy):
            out = np.full(6, np.nan)
            kernel(rows, out)
            assert out.tobytes() == reference.tobytes()


@pytest.fixture(scope="module", params=["kuka-socket", "handheld-socket"])
def env(request):
    return make_env(request.param, socket="A", seed=3)


def test_projector_equals_np_linalg_solve(env):
    loop = env.physics.loop
    rng = np.random.default_rng(4)
    for _ in range(200):
        loop.jacobian_[:] = rng.normal(size=loop.jacobian_.shape) * 10.0 ** rng.integers(-3, 2)
        loop.update_projector()
        jac = loop.jacobian_
        reference = jac.T @ np.linalg.solve(jac @ jac.T + 1e-4 * np.eye(6), jac)
        assert loop.projector_.tobytes() == reference.tobytes()


# -- the geometric checks --------------------------------------------------------------------------
def _rotation(rotvec):
    angle = np.linalg.norm(rotvec)
    k = rotvec / angle
    cross = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + np.sin(angle) * cross + (1.0 - np.cos(angle)) * (cross @ cross)


def _reference_connected(physics, depth):
    tips = physics.plug_position() + PLUG_TIPS @ physics.plug_rotation().T
    lateral = np.linalg.norm(tips[:, 1:] - physics.world.holes[:, 1:], axis=1)
    return bool(np.all(lateral <= HOLE_RADIUS) and np.all(tips[:, 0] <= physics.world.socket_face_x - depth))


def test_is_connected_equals_the_array_code(env):
    physics = env.physics
    data = physics.data.ptr
    site = physics._site
    saved = data.site_xpos[site].copy(), data.site_xmat[site].copy()
    rng = np.random.default_rng(5)
    world = physics.world
    hits = 0
    try:
        for i in range(3000):
            q = _rotation(rng.normal(size=3) * (1.0 if i % 4 == 0 else 0.02))
            centre = np.array([world.socket_face_x - rng.uniform(-0.004, 0.01), *world.socket_position[1:]])
            centre[1:] += rng.normal(scale=0.003 if i % 2 else 1e-4, size=2)
            if i % 5 == 0:  # exactly on the depth or radius boundary
                centre[0] = world.socket_face_x - 0.003
            data.site_xpos[site] = centre
            data.site_xmat[site] = q.ravel()
            for depth in (0.003, 0.0, 0.001):
                expected = _reference_connected(physics, depth)
                assert physics.is_connected(depth) == expected
                hits += expected
        data.site_xmat[site, 4] = np.nan  # non-finite: the array code decides
        assert physics.is_connected(0.003) == _reference_connected(physics, 0.003)
    finally:
        data.site_xpos[site], data.site_xmat[site] = saved
    assert hits > 100  # both answers exercised


def _reference_touches(physics):
    data = physics.data.ptr
    socket = np.array(sorted(physics._socket_geom_set), dtype=int)
    plug = np.array(sorted(physics._plug_geom_set), dtype=int)
    if data.ncon == 0 or len(socket) == 0:
        return False
    geoms = data.contact.geom[:data.ncon]
    a, b = np.isin(geoms, plug), np.isin(geoms, socket)
    return bool(np.any((a[:, 0] & b[:, 1]) | (a[:, 1] & b[:, 0])))


# -- the whole control step --------------------------------------------------------------------------
def _reference_step(self, nstep=1):
    """SocketPhysics.step as it was: one _substep per physics step, sums by +=, NumPy checks."""
    from dm_control.rl import control

    if self.failure_ is not None:
        return
    data = self.data.ptr
    loop = self.loop
    noise = self.rng.standard_normal((nstep, 6))
    wrench, twist = self.step_wrench_, self.step_twist_
    wrench[:] = 0.0
    twist[:] = 0.0
    try:
        with self.check_invalid_state():
            loop.update_jacobian(data)
            loop.update_projector()
            for k in range(nstep):
                self._substep(noise[k])
                wrench += loop.wrench_
                twist += loop.twist_
    except control.PhysicsError as error:
        self._fail(f"MuJoCo reported an invalid state: {error}")
        return
    wrench /= nstep
    twist /= nstep
    if self._torque_limit is not None and (np.abs(loop.tau_) > self._torque_limit).any():
        self.saturated_ = True
    if not (np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel)) and np.all(np.isfinite(wrench))):
        self._fail("non-finite simulation state")
    elif np.max(np.abs(twist)) > kuka_env._RUNAWAY_SPEED:
        self._fail(f"runaway plug velocity {np.abs(twist).max():.3g}")


@pytest.mark.parametrize("name", ["kuka-socket", "handheld-socket"])
def test_control_steps_equal_the_reference_step(name):
    """Press on the wall, slide into socket A's edge and turn: every observation and state equal."""
    envs = [make_env(name, socket="A", seed=11, termination="budget", time_limit=10.0) for _ in range(2)]
    envs[1].physics.step = types.MethodType(_reference_step, envs[1].physics)
    rows = [[], []]
    touched = 0
    for i, env in enumerate(envs):
        env.reset()
        for k in range(450):
            command = np.array([-0.03, 0.06 if k > 150 else 0.0, 0.01, 0.0, 0.0, 0.3 if 300 < k < 350 else 0.0])
            ts = env.step(command)
            o = ts.observation
            physics = env.physics
            assert physics.touches_socket() == _reference_touches(physics)
            touched += physics.touches_socket()
            rows[i].append(np.concatenate([o["velocity"], o["angular_velocity"], o["wrench"], [o["feature"]],
                                           o["true_position"], [o["socket_edge"], o["connected"], o["time"]],
                                           physics.loop.tau_, physics.loop.wrench_, physics.loop.twist_,
                                           physics.loop.filtered_, physics.loop.projector_.ravel(),
                                           physics.data.ptr.qpos, physics.data.ptr.qvel,
                                           [physics.saturated_, physics.failure_ is not None]]))
    assert np.asarray(rows[0]).tobytes() == np.asarray(rows[1]).tobytes()
    assert touched > 0  # the socket's edge was reached


# -- MuJoCo's warnings ---------------------------------------------------------------------------------
def _bump_warning(physics, index):
    physics.data.ptr.warning[index].number += 1


def _warning_messages(physics, enter):
    """What a check says (or raises) around: nothing, one new warning, two, one suppressed, an error."""
    from dm_control.rl import control

    said = []
    with enter():
        pass  # no new warning
    for bumps in ((2,), (0, 3)):
        with pytest.raises(control.PhysicsError) as raised:
            with enter():
                for index in bumps:
                    _bump_warning(physics, index)
        said.append(str(raised.value))
    with physics.suppress_physics_errors():
        with enter():  # logged, not raised
            _bump_warning(physics, 1)
    with pytest.raises(KeyError):  # another error passes through unchanged
        with enter():
            _bump_warning(physics, 2)
            raise KeyError("x")
    physics.data.ptr.warning[3].number = 0
    with enter():  # a count that fell is no new warning
        pass
    return said


def test_the_warning_check_is_dm_controls(env):
    physics = env.physics
    assert physics._light_warning_check
    light = _warning_messages(physics, physics._warning_check)
    assert light == _warning_messages(physics, physics.check_invalid_state)
    assert "Physics state is invalid" in light[0]


def test_an_unstable_run_fails_as_with_the_reference_step():
    from pbdpomdp.envs.kuka import ImpedanceGains

    gains = ImpedanceGains(damping=(1e6, 1e6, 1e6, 500.0, 500.0, 500.0))
    runs = []
    for reference in (False, True):
        env = make_env("kuka-socket", seed=0, gains=gains)
        if reference:
            env.physics.step = types.MethodType(_reference_step, env.physics)
        env.reset()
        out = []
        for _ in range(100):
            ts = env.step(np.array([0.0, 0.01, 0.0]))
            out.append((ts.observation["wrench"].tobytes(), ts.observation["true_position"].tobytes(),
                        env.physics.step_wrench_.tobytes(), env.physics.step_twist_.tobytes(), env.failure_reason))
            if ts.last():
                break
        runs.append(out)
    assert runs[0] == runs[1]
    assert runs[0][-1][-1]  # it failed


def test_a_mujoco_warning_fails_the_step_as_with_the_reference_step(monkeypatch):
    """A warning raised inside a control step: the same failure, sums and observations as before."""
    import mujoco

    original = mujoco.mj_step1
    runs = []
    for reference in (False, True):
        calls = [0]

        def step1(model, data, calls=calls):
            original(model, data)
            calls[0] += 1
            if calls[0] == 437:  # in the middle of a control step, after the tare
                data.warning[2].number += 1

        monkeypatch.setattr(mujoco, "mj_step1", step1)
        env = make_env("handheld-socket", seed=5)
        if reference:
            env.physics.step = types.MethodType(_reference_step, env.physics)
        env.reset()
        out = []
        for _ in range(60):
            ts = env.step(np.array([-0.01, 0.01, 0.0]))
            out.append((ts.observation["wrench"].tobytes(), env.physics.step_wrench_.tobytes(),
                        env.physics.step_twist_.tobytes(), env.physics.loop.wrench_.tobytes(), env.failure_reason))
            if ts.last():
                break
        runs.append(out)
    monkeypatch.setattr(mujoco, "mj_step1", original)
    assert runs[0] == runs[1]
    assert "MuJoCo reported an invalid state" in runs[0][-1][-1]


def test_measurement_equals_the_array_code(env):
    physics = env.physics
    rng = np.random.default_rng(6)
    saved = physics.rng, physics.failure_
    try:
        physics.failure_ = None
        for k in range(500):
            physics.step_twist_[:] = rng.normal(size=6) * 10.0 ** rng.integers(-6, 1)
            physics.step_wrench_[:] = rng.normal(size=6) * 3.0
            if k % 50 == 0:
                physics.step_twist_[k % 6] = [np.nan, np.inf, -0.0][k % 3]
            physics.rng = np.random.default_rng(k)
            got = physics.measurement()
            noise = np.random.default_rng(k).standard_normal(6)
            velocity = physics.step_twist_[:3] + physics.noise.velocity * noise[:3]
            angular = physics.step_twist_[3:] + physics.noise.angular_velocity * noise[3:]
            wrench = physics.step_wrench_.copy()
            if not (np.all(np.isfinite(velocity)) and np.all(np.isfinite(angular)) and np.all(np.isfinite(wrench))):
                velocity, angular, wrench = np.zeros(3), np.zeros(3), np.zeros(6)
            for a, b in zip(got, (velocity, angular, wrench)):
                assert a.dtype == np.float64 and a.tobytes() == b.tobytes()
    finally:
        physics.rng, physics.failure_ = saved
