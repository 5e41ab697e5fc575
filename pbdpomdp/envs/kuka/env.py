"""dm_control environments: the KUKA LWR4 (or a teacher's hand) plugging into socket A, B or C.

Physics / Task / ``control.Environment`` split of the dm_control suite. Each control step (0.01 s,
100 Hz like the sensors) runs ten 1 ms physics steps, each with the torque loop of
:mod:`pbdpomdp.envs.kuka.control` (Eq. 4.5.6 with the hybrid force law of §4.5.1):

    action u = [ẋ (3,) m/s, ω (3,) rad/s]   (or (3,): ω = 0) in the wall frame
      → reference pose (force law on x in contact, stop above 8 N)
      → τ = Jᵀ(−K e − D ė) + g(q) → MuJoCo (implicitfast, elliptic cones).

Observations follow the shared contract (docs/architecture.md, "Contracts") of the kinematic search world:
``velocity`` (3,) and ``angular_velocity`` (3,) — the measured plug twist averaged over the step
plus noise; ``wrench`` (6,) — the tared, noisy F/T reading as the environment's force/torque ON
the plug in the wall frame (torque about the sensing point), averaged over the step;
``feature`` = ``feature_from_wrench(wrench)`` (h(φ)); ``true_position`` (3,) — the plug centre (the
tips' plane); ``socket_edge`` — a plug geom touches a socket geom; ``connected`` — every tip within
``HOLE_RADIUS`` of its hole's axis and at least ``connection_depth`` below the hole face; ``time``.
Reward 100 on connection (terminal, discount 0). A simulation that goes unstable (MuJoCo warning,
non-finite state, runaway velocity) ends the episode with discount 0 and ``env.failed`` set.

Registered names (:func:`make_env`): ``"kuka-socket"`` (the arm), ``"handheld-socket"`` (a free
hand-held plug driven by the same Cartesian law with softer, human-like gains: the teachers).
"""
from __future__ import annotations

import collections
import logging
import math
import os
from typing import Any, Callable

import mujoco
import numpy as np
from dm_control import mujoco as dm_mujoco
from dm_control.mujoco import engine as dm_engine
from dm_control.mujoco import wrapper
from dm_control.rl import control
from dm_env import specs

from pbdpomdp.world import HOLE_RADIUS, PLUG_TIPS, World, feature_from_wrench

from ._kernels import mean_rows
from .control import HybridForceConfig, ImpedanceGains, SensorNoise, TorqueLoop
from .kinematics import NOMINAL_POSTURE, solve_ik
from .model import ModelConfig, build_mjcf, load_model

__all__ = ["SocketPhysics", "SocketTask", "SocketEnvironment", "make_env", "ENV_NAMES",
           "OBSERVATION_KEYS", "CONTROL_TIMESTEP", "TERMINATIONS"]

logger = logging.getLogger(__name__)

CONTROL_TIMESTEP = 0.01  # s
OBSERVATION_KEYS = ("velocity", "angular_velocity", "wrench", "feature", "true_position", "socket_edge",
                    "connected", "time")
MAX_SPEED = 0.25  # m/s, bound of the commanded linear velocity
MAX_ANGULAR_SPEED = 1.0  # rad/s
_RUNAWAY_SPEED = 3.0  # m/s or rad/s of the plug: the simulation has diverged
_TARE_STEPS = 30
# the tips as (axis, offset): each row of PLUG_TIPS has at most one non-zero offset, so a tip of a
# plug at p with rotation R is p + offset R[:, axis] exactly as p + PLUG_TIPS @ Rᵀ computes it
_TIPS_ONE_AXIS = all(np.count_nonzero(row) <= 1 for row in PLUG_TIPS)
_TIP_AXES = tuple((int(np.argmax(row != 0)), float(row[np.argmax(row != 0)])) for row in PLUG_TIPS)


def _all_finite(*arrays: np.ndarray) -> bool:
    """Whether every entry of the small 1-D arrays is finite (no NumPy reduction per array)."""
    isfinite = math.isfinite
    for array in arrays:
        for value in array.tolist():
            if not isfinite(value):
                return False
    return True


class _WarningCheck:
    """Context of :meth:`SocketPhysics._warning_check`: dm_control's ``check_invalid_state`` in effect."""

    __slots__ = ("physics", "before")

    def __init__(self, physics: "SocketPhysics") -> None:
        self.physics = physics

    def __enter__(self) -> None:
        self.before = self.physics._warnings.tolist()

    def __exit__(self, kind, value, traceback) -> bool:
        physics = self.physics
        if kind is not None or physics._warnings.tolist() == self.before:
            return False  # an exception passes through; no count changed: no new warning
        np.copyto(physics._warnings_before, self.before)
        np.greater(physics._warnings, physics._warnings_before, out=physics._new_warnings)
        if any(physics._new_warnings):
            names = np.compress(physics._new_warnings, list(mujoco.mjtWarning.__members__))
            message = dm_engine._INVALID_PHYSICS_STATE.format(warning_names=", ".join(names))
            if physics._warnings_cause_exception:
                raise control.PhysicsError(message)
            dm_engine.logging.warning(message)
        return False


class SocketPhysics(dm_mujoco.Physics):
    """MuJoCo physics with the 1 kHz impedance / hybrid force loop inside :meth:`step`.

    Build with :meth:`build`; ``mode`` is ``"arm"`` or ``"handheld"``.
    """

    @classmethod
    def build(cls, world: World, mode: str = "arm", model_config: ModelConfig | None = None,
              gains: ImpedanceGains | None = None, hybrid: HybridForceConfig | None = None,
              noise: SensorNoise | None = None, xml: str | None = None,
              source: str = "<generated MJCF>", backend: str = "numba") -> "SocketPhysics":
        """Generate (or take) the MJCF, compile it and attach the controller.

        Raises
        ------
        ValueError
            If the model fails to compile or lacks the sites/sensors the controller needs.
        """
        model_config = model_config or ModelConfig()
        if xml is None:
            xml = build_mjcf(world, mode, model_config)
        model = load_model(xml, source)  # ValueError naming the source
        for kind, name in (("site", "plug"), ("site", "ft_sensor"), ("sensor", "ft_force"),
                           ("sensor", "ft_torque")):
            try:
                getattr(model, kind)(name)
            except KeyError as error:
                raise ValueError(f"model {source} has no {kind} named {name!r}") from error
        expected_nv = 7 if mode == "arm" else 6
        if model.nv != expected_nv:
            raise ValueError(f"model {source} has {model.nv} degrees of freedom, mode {mode!r} needs {expected_nv}")
        physics = cls.from_model(wrapper.MjModel(model))
        physics._setup(world, mode, model_config, gains, hybrid, noise, backend)
        return physics

    def _setup(self, world, mode, model_config, gains, hybrid, noise, backend="numba") -> None:
        model, data = self.model.ptr, self.data.ptr
        self.world = world
        self.mode = mode
        self.model_config = model_config
        if gains is None:
            gains = ImpedanceGains() if mode == "arm" else ImpedanceGains.hand()
        posture = NOMINAL_POSTURE if mode == "arm" else None
        self.loop = TorqueLoop(model, data, gains, hybrid, noise, posture, backend)
        self.noise = self.loop.noise
        self.command = self.loop.command
        self.rng = np.random.default_rng(0)
        self.failure_: str | None = None
        self.saturated_ = False
        self.step_wrench_ = np.zeros(6)
        self.step_twist_ = np.zeros(6)
        self._site = model.site("plug").id
        plug_body = model.site_bodyid[self._site]
        self._plug_geoms = np.array([g for g in range(model.ngeom) if model.geom_bodyid[g] == plug_body
                                     and model.geom_contype[g]])
        # the plug's / the socket's geom ids (one set lookup per contact)
        self._plug_geom_set = frozenset(int(g) for g in self._plug_geoms)
        self._socket_geom_set = frozenset(g for g in range(model.ngeom)
                                          if (model.geom(g).name or "").startswith("socket"))
        self._torque_limit = np.abs(model.actuator_ctrlrange[:, 1]).copy() if mode == "arm" else None
        self._limits = [] if self._torque_limit is None else self._torque_limit.tolist()
        self._ctrl = data.ctrl
        self._applied = data.qfrc_applied
        self._last_good = None
        self._site_pos = data.site_xpos[self._site]
        self._site_mat = data.site_xmat[self._site]
        self._holes = [hole[1:].tolist() for hole in np.asarray(world.holes)]
        self._substeps: tuple | None = None  # (nstep, noise, φ, ν buffers (nstep, 6), kernel, argument tuples)
        self._light_warning_check = all(hasattr(self, name) for name in (
            "_warnings", "_warnings_before", "_new_warnings", "_warnings_cause_exception")) and hasattr(
            dm_engine, "_INVALID_PHYSICS_STATE")

    def _substep_calls(self, nstep: int) -> tuple:
        """Buffers and kernel arguments of the ``nstep`` substeps of a control step (built once per nstep).

        Substep k reads its scaled sensor noise from row k of a (nstep, 6) buffer and writes its φ and ν
        to row k of two others (the loop's ``wrench_``/``twist_`` get the last rows after the step).
        """
        if self._substeps is None or self._substeps[0] != nstep:
            kernel, arguments = self.loop.kernel_call()
            noise, phi, twist = np.zeros((nstep, 6)), np.zeros((nstep, 6)), np.zeros((nstep, 6))
            calls = tuple(arguments[:9] + (noise[k],) + arguments[10:21] + (phi[k], twist[k]) + arguments[23:]
                          for k in range(nstep))
            self._substeps = (nstep, noise, phi, twist, kernel, calls)
        return self._substeps

    # -- episode ----------------------------------------------------------------------------------
    def place(self, position: np.ndarray, rotation: np.ndarray | None = None) -> None:
        """Put the plug frame at ``position`` (3,) m with ``rotation`` (3, 3) (default I), at rest,
        let it settle with no command and tare the sensor (out of contact)."""
        model, data = self.model.ptr, self.data.ptr
        rotation = np.eye(3) if rotation is None else np.asarray(rotation, dtype=float)
        if self.mode == "arm":
            scratch = mujoco.MjData(model)
            data.qpos[:7] = solve_ik(model, scratch, "plug", position, rotation)
        else:
            quat = np.zeros(4)
            mujoco.mju_mat2Quat(quat, rotation.ravel())
            data.qpos[:3] = position
            data.qpos[3:7] = quat
        data.qvel[:] = 0.0
        data.ctrl[:] = 0.0
        data.qfrc_applied[:] = 0.0
        mujoco.mj_forward(model, data)
        touching = self._plug_touching()
        if touching:
            raise ValueError(f"start {np.round(position, 4).tolist()} puts the plug in contact: {touching}; "
                             "start in free space (the sensor is tared there)")
        self.failure_ = None
        self.saturated_ = False
        self._last_good = None
        loop = self.loop
        loop.reset(data, rotation)
        loop.sensor.bias_[:] = 0.0
        loop.update_projector()
        readings = []
        for _ in range(_TARE_STEPS):
            self._substep(None)
            readings.append(loop.sensor.raw(data))
        loop.sensor.tare(np.asarray(readings[_TARE_STEPS // 2:]))
        if not (np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(loop.sensor.bias_))):
            self._fail("non-finite state while settling at the start")
            return
        loop.reset(data, rotation)
        loop.update_projector()
        data.time = 0.0
        self.step_wrench_[:] = 0.0
        self.step_twist_[:] = loop.jacobian_ @ data.qvel

    def _substep(self, noise: np.ndarray | None) -> None:
        model, data = self.model.ptr, self.data.ptr
        tau = self.loop.substep(data, noise)
        if self._torque_limit is not None:
            self._ctrl[:] = tau  # clamped to the torque limits by MuJoCo (ctrlrange)
        else:
            self._applied[:] = tau
        mujoco.mj_step2(model, data)
        mujoco.mj_step1(model, data)

    def step(self, nstep: int = 1) -> None:
        """Advance ``nstep`` 1 ms steps of physics and torque loop; divergence sets ``failure_``."""
        if self.failure_ is not None:
            return
        model, data = self.model.ptr, self.data.ptr
        loop = self.loop
        noise = self.rng.standard_normal((nstep, 6))
        wrench = self.step_wrench_
        twist = self.step_twist_
        # the loop of _substep / TorqueLoop.substep inlined: the same calls on the same values, each
        # substep's noise, φ and ν in its own row, the step's means summed in the same order after it
        _, scaled, phis, twists, kernel, calls = self._substep_calls(nstep)
        np.multiply(noise, loop._noise_scale, out=scaled)
        tau = loop.tau_
        target = self._ctrl if self._torque_limit is not None else self._applied  # ctrl: clamped by MuJoCo
        jac_site, step1, step2 = mujoco.mj_jacSite, mujoco.mj_step1, mujoco.mj_step2
        jacp, jacr, site = loop._jacp, loop._jacr, loop.site_id
        try:
            with self._warning_check():
                loop.update_jacobian(data)
                loop.update_projector()
                for k, arguments in enumerate(calls):
                    if k:  # the first substep's Jacobian is the one just updated (same state)
                        jac_site(model, data, jacp, jacr, site)
                    kernel(*arguments)
                    target[:] = tau
                    step2(model, data)
                    step1(model, data)
        except control.PhysicsError as error:  # raised after the last substep
            self._end_substeps(scaled, phis, twists)
            wrench[:] = 0.0
            twist[:] = 0.0
            for phi, step_twist in zip(phis, twists):  # the sums as they stood (not divided)
                wrench += phi
                twist += step_twist
            self._fail(f"MuJoCo reported an invalid state: {error}")
            return
        self._end_substeps(scaled, phis, twists)
        mean_rows(phis, wrench)
        mean_rows(twists, twist)
        if self._torque_limit is not None and any(abs(t) > limit for t, limit in zip(tau.tolist(), self._limits)):
            self.saturated_ = True  # the last torque command of the step exceeded a limit (clamped)
        if not _all_finite(data.qpos, data.qvel, wrench):
            self._fail("non-finite simulation state")
        else:
            speeds = [abs(v) for v in twist.tolist()]
            # np.max's answer: NaN (never above the limit) if any entry is NaN
            if max(speeds) > _RUNAWAY_SPEED and not any(v != v for v in speeds):
                self._fail(f"runaway plug velocity {np.abs(twist).max():.3g}")

    def _warning_check(self):
        """``check_invalid_state()``: a PhysicsError at exit if a MuJoCo warning count rose inside.

        Where dm_control's Physics has the fields its own check uses, a lighter twin of it: the counts
        compared as Python lists, dm_control's test (and message, and its ``suppress_physics_errors``
        logging) run only when they changed.
        """
        if self._light_warning_check:
            return _WarningCheck(self)
        return self.check_invalid_state()

    def _end_substeps(self, scaled: np.ndarray, phis: np.ndarray, twists: np.ndarray) -> None:
        """The loop's noise, φ and ν buffers as its own substep leaves them: the last substep's."""
        if len(phis):
            loop = self.loop
            loop._scaled_noise[:] = scaled[-1]
            loop.wrench_[:] = phis[-1]
            loop.twist_[:] = twists[-1]

    def _fail(self, reason: str) -> None:
        self.failure_ = reason
        logger.warning("simulation unstable, episode marked failed: %s", reason)

    # -- measurements -----------------------------------------------------------------------------
    def plug_position(self) -> np.ndarray:
        """True plug-centre position (3,) in the wall frame, m (a copy)."""
        return self.data.ptr.site_xpos[self._site].copy()

    def plug_rotation(self) -> np.ndarray:
        """True plug orientation (3, 3) in the wall frame (a copy)."""
        return self.data.ptr.site_xmat[self._site].reshape(3, 3).copy()

    def tip_positions(self) -> np.ndarray:
        """Pin tips (3, 3) in the wall frame, m."""
        return self.plug_position() + PLUG_TIPS @ self.plug_rotation().T

    def touches_socket(self) -> bool:
        """Whether a plug geom is in contact with a socket geom now."""
        data = self.data.ptr
        if data.ncon == 0 or not self._socket_geom_set:
            return False
        plug, socket = self._plug_geom_set, self._socket_geom_set
        for g1, g2 in data.contact.geom[:data.ncon].tolist():
            if (g1 in plug and g2 in socket) or (g2 in plug and g1 in socket):
                return True
        return False

    def _plug_touching(self) -> str:
        """The plug's geoms in contact now and what they touch ('' if none)."""
        model, data = self.model.ptr, self.data.ptr
        names = set()
        for i in range(data.ncon):
            g1, g2 = int(data.contact.geom1[i]), int(data.contact.geom2[i])
            for mine, other in ((g1, g2), (g2, g1)):
                if mine in self._plug_geom_set:
                    names.add(f"{model.geom(mine).name} on {model.geom(other).name or other}")
        return ", ".join(sorted(names))

    def is_connected(self, depth: float) -> bool:
        """Every tip within ``HOLE_RADIUS`` of its hole's axis and ``depth`` m below the hole face."""
        position, rotation = self._site_pos.tolist(), self._site_mat.tolist()
        if _TIPS_ONE_AXIS and all(math.isfinite(v) for v in position + rotation):
            # scalar twin of the array code below: the same products, differences, squares and sums
            bottom = self.world.socket_face_x - depth
            for (axis, offset), (hole_y, hole_z) in zip(_TIP_AXES, self._holes):
                x = position[0] + offset * rotation[axis] if offset else position[0]
                if not x <= bottom:
                    return False
                y = position[1] + offset * rotation[3 + axis] if offset else position[1]
                z = position[2] + offset * rotation[6 + axis] if offset else position[2]
                dy, dz = y - hole_y, z - hole_z
                if not math.sqrt(dy * dy + dz * dz) <= HOLE_RADIUS:
                    return False
            return True
        tips = self.tip_positions()
        lateral = np.linalg.norm(tips[:, 1:] - self.world.holes[:, 1:], axis=1)
        return bool(np.all(lateral <= HOLE_RADIUS) and np.all(tips[:, 0] <= self.world.socket_face_x - depth))

    def measurement(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(velocity (3,), angular velocity (3,), wrench (6,)) of the last control step, with noise."""
        if self.failure_ is not None and self._last_good is not None:
            return tuple(a.copy() for a in self._last_good)
        noise = self.rng.standard_normal(6).tolist()
        twist = self.step_twist_.tolist()
        linear, turning = self.noise.velocity, self.noise.angular_velocity
        # twist + σ ε in Python floats: the same product and sum per entry as the array expression
        velocity = np.array([twist[i] + linear * noise[i] for i in range(3)])
        angular = np.array([twist[i] + turning * noise[i] for i in range(3, 6)])
        wrench = self.step_wrench_.copy()
        if not _all_finite(velocity, angular, wrench):
            velocity, angular, wrench = np.zeros(3), np.zeros(3), np.zeros(6)
        self._last_good = (velocity.copy(), angular.copy(), wrench.copy())
        return velocity, angular, wrench


TERMINATIONS = ("connect", "search", "budget")


class SocketTask(control.Task):
    """Reach, search along and connect to the socket; the episode starts at ``start``.

    Parameters
    ----------
    start : (3,) array, optional
        Plug-centre start position in the wall frame, m (default 3 cm in front of the wall, 8 cm to
        the right (−y) of the socket centre).
    start_region : ((3,), (3,)), optional
        Lower and upper corners of a box (wall frame, m) the start is drawn from uniformly at each
        reset, instead of ``start``.
    start_jitter : float
        Uniform jitter (±, m) added to the start in y and z at each reset (0: none).
    connection_depth : float
        How far below the hole face the tips must be to count as connected, m.
    termination : {"connect", "search", "budget"}
        End the episode (discount 0) on connection (reward 100), on the first contact with the
        socket (the end of the search phase), or never (only the time limit truncates it).
    rng : np.random.Generator, np.random.SeedSequence or int, optional
        Source of sensor noise and start draws (seeded for determinism).
    """

    def __init__(self, start: np.ndarray | None = None, start_jitter: float = 0.0, connection_depth: float = 0.003,
                 rng: np.random.Generator | np.random.SeedSequence | int | None = None,
                 start_region: tuple | None = None, termination: str = "connect") -> None:
        self._start = None if start is None else _finite_vector(start, 3, "start")
        if start is not None and start_region is not None:
            raise ValueError("give either start or start_region, not both")
        self._region = None
        if start_region is not None:
            if len(start_region) != 2:
                raise ValueError(f"start_region must be (lower (3,), upper (3,)), got {start_region!r}")
            lower = _finite_vector(start_region[0], 3, "start_region")
            upper = _finite_vector(start_region[1], 3, "start_region")
            if np.any(upper < lower):
                raise ValueError(f"start_region upper {upper.tolist()} must not be below lower {lower.tolist()}")
            self._region = (lower, upper)
        if not (np.isfinite(start_jitter) and start_jitter >= 0):
            raise ValueError(f"start_jitter must be non-negative, got {start_jitter!r}")
        if not (np.isfinite(connection_depth) and connection_depth > 0):
            raise ValueError(f"connection_depth must be positive, got {connection_depth!r}")
        if termination not in TERMINATIONS:
            raise ValueError(f"termination must be one of {TERMINATIONS}, got {termination!r}")
        self.termination = termination
        self.start_jitter = float(start_jitter)
        self.connection_depth = float(connection_depth)
        self.rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        self._next_start: np.ndarray | None = None
        self._connected = False
        self._edge = False
        self.start_: np.ndarray | None = None
        self._checked_command: np.ndarray | None = None

    def default_start(self, world: World) -> np.ndarray:
        """3 cm in front of the wall, 8 cm to the right of the socket centre (wall frame, m)."""
        return world.socket_position + np.array([0.03, -0.08, 0.0])

    def set_next_start(self, position: np.ndarray | None) -> None:
        """Use ``position`` (3,) as the start of the next episode only."""
        self._next_start = None if position is None else _finite_vector(position, 3, "start")

    # -- dm_control Task API ------------------------------------------------------------------------
    def initialize_episode(self, physics: SocketPhysics) -> None:
        physics.rng = self.rng
        start = self._next_start if self._next_start is not None else self._start
        self._next_start = None
        if start is None and self._region is not None:
            start = self.rng.uniform(*self._region)
        elif start is None:
            start = self.default_start(physics.world)
        start = np.array(start, dtype=float)
        if self.start_jitter > 0:
            start[1:] += self.rng.uniform(-self.start_jitter, self.start_jitter, 2)
        world = physics.world
        if not world.is_free(start) or start[0] <= world.socket_face_x + 0.002 and _over_socket(world, start):
            raise ValueError(f"start {start.tolist()} puts the plug inside or against a solid")
        if start[0] <= world.wall.upper[0] + 0.002:
            raise ValueError(f"start {start.tolist()} must be in front of the wall (x > 2 mm) to tare the sensor")
        self.start_ = start
        physics.place(start)
        self.after_step(physics)

    def before_step(self, action: np.ndarray, physics: SocketPhysics) -> None:
        if action is self._checked_command:  # validated by SocketEnvironment.step just before
            physics.command[:] = action
        else:
            physics.command[:] = validate_action(action)
        self._checked_command = None

    def after_step(self, physics: SocketPhysics) -> None:
        ok = physics.failure_ is None
        self._connected = ok and physics.is_connected(self.connection_depth)
        self._edge = ok and physics.touches_socket()

    def get_observation(self, physics: SocketPhysics) -> collections.OrderedDict:
        velocity, angular, wrench = physics.measurement()
        obs = collections.OrderedDict()
        obs["velocity"] = velocity
        obs["angular_velocity"] = angular
        obs["wrench"] = wrench
        obs["feature"] = int(feature_from_wrench(wrench))
        obs["true_position"] = physics.plug_position()
        obs["socket_edge"] = self._edge
        obs["connected"] = self._connected
        obs["time"] = round(float(physics.data.time), 9)
        return obs

    def get_reward(self, physics: SocketPhysics) -> float:
        return 100.0 if self._connected else 0.0

    def get_termination(self, physics: SocketPhysics) -> float | None:
        if physics.failure_ is not None:
            return 0.0
        if self.termination == "connect" and self._connected:
            return 0.0
        if self.termination == "search" and (self._edge or self._connected):
            return 0.0
        return None

    def action_spec(self, physics: SocketPhysics) -> specs.BoundedArray:
        bound = np.array([MAX_SPEED] * 3 + [MAX_ANGULAR_SPEED] * 3)
        return specs.BoundedArray((6,), np.float64, -bound, bound, name="velocity_command")

    def observation_spec(self, physics: SocketPhysics) -> collections.OrderedDict:
        return collections.OrderedDict(
            velocity=specs.Array((3,), np.float64, name="velocity"),
            angular_velocity=specs.Array((3,), np.float64, name="angular_velocity"),
            wrench=specs.Array((6,), np.float64, name="wrench"),
            feature=specs.BoundedArray((), np.int64, 0, 31, name="feature"),
            true_position=specs.Array((3,), np.float64, name="true_position"),
            socket_edge=specs.Array((), bool, name="socket_edge"),
            connected=specs.Array((), bool, name="connected"),
            time=specs.Array((), np.float64, name="time"),
        )

    def step_spec(self, physics: SocketPhysics) -> None:  # dm_control Task API: no step spec
        return None


def _over_socket(world: World, position: np.ndarray) -> bool:
    tips = position + PLUG_TIPS
    return any(np.any((tips[:, 1] > b.lower[1]) & (tips[:, 1] < b.upper[1]) & (tips[:, 2] > b.lower[2])
                      & (tips[:, 2] < b.upper[2])) for b in world.socket_boxes)


def _finite_vector(value: Any, size: int, name: str) -> np.ndarray:
    array = np.asarray(value, dtype=float)
    if array.shape != (size,) or not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be a finite ({size},) array, got {value!r}")
    return array.copy()


def validate_action(action: Any) -> np.ndarray:
    """The command as (6,) [ẋ, ω]; (3,) is padded with ω = 0; bounded to the action spec.

    Raises
    ------
    ValueError
        If ``action`` is not (3,) or (6,) or contains NaN / inf.
    """
    array = np.asarray(action, dtype=float)
    if array.shape not in ((3,), (6,)):
        raise ValueError(f"action must have shape (3,) or (6,), got {array.shape}")
    values = array.tolist()
    for value in values:
        if not math.isfinite(value):
            raise ValueError(f"action contains NaN or inf: {values}")
    if len(values) == 3:
        values += [0.0, 0.0, 0.0]
    # np.clip of finite values in Python floats (the bound itself where one is passed: the same floats)
    return np.array([min(max(v, -MAX_SPEED), MAX_SPEED) for v in values[:3]]
                    + [min(max(v, -MAX_ANGULAR_SPEED), MAX_ANGULAR_SPEED) for v in values[3:]])


class SocketEnvironment(control.Environment):
    """``control.Environment`` with the world, the failure flag and an optional start for reset.

    Use :func:`make_env` to build one.
    """

    def __init__(self, physics: SocketPhysics, task: SocketTask, time_limit: float = 60.0) -> None:
        super().__init__(physics, task, time_limit=time_limit, control_timestep=CONTROL_TIMESTEP,
                         flat_observation=False, legacy_step=True)

    @property
    def world(self) -> World:
        return self.physics.world

    @property
    def failed(self) -> bool:
        """Whether the current episode ended because the simulation went unstable."""
        return self.physics.failure_ is not None

    @property
    def failure_reason(self) -> str | None:
        return self.physics.failure_

    def reset(self, start: np.ndarray | None = None):
        """Start an episode (optionally at plug position ``start`` (3,) m, wall frame)."""
        if start is not None:
            self.task.set_next_start(start)
        return super().reset()

    def step(self, action):
        """Apply the velocity command ``action`` ((3,) or (6,)) for one control step (0.01 s)."""
        command = validate_action(action)  # fail before touching the simulation
        task = self.task
        task._checked_command = command  # before_step takes it as it is (not validated twice)
        try:
            return super().step(command)
        finally:
            task._checked_command = None


def _make(mode: str, socket: str | World = "A", *, world: World | None = None, socket_position=None,
          start=None, start_region=None, start_jitter: float = 0.0, termination: str = "connect",
          seed: int | np.random.SeedSequence | np.random.Generator | None = None, time_limit: float = 60.0,
          max_steps: int | None = None,
          model_config: ModelConfig | None = None, gains: ImpedanceGains | None = None,
          hybrid: HybridForceConfig | None = None, noise: SensorNoise | None = None,
          connection_depth: float = 0.003, model_path: str | os.PathLike | None = None,
          backend: str = "numba") -> SocketEnvironment:
    if world is None:
        world = socket if isinstance(socket, World) else _world_for(socket)
    elif not isinstance(world, World):
        raise ValueError(f"world must be a pbdpomdp.world.World, got {type(world).__name__}")
    if socket_position is not None:
        if np.shape(socket_position) != (2,):
            raise ValueError(f"socket_position must be (y, z), got {socket_position!r}")
        world = world.with_socket_at(float(socket_position[0]), float(socket_position[1]))
    if max_steps is not None:
        if int(max_steps) != max_steps or max_steps < 1:
            raise ValueError(f"max_steps must be a positive integer, got {max_steps!r}")
        time_limit = max_steps * CONTROL_TIMESTEP
    if not (np.isfinite(time_limit) and time_limit > 0):
        raise ValueError(f"time_limit must be positive, got {time_limit!r}")
    xml, source = None, "<generated MJCF>"
    if model_path is not None:
        source = os.fspath(model_path)
        if not os.path.isfile(source):
            raise FileNotFoundError(f"model_path {source} does not exist")
        with open(source, encoding="utf-8") as handle:
            xml = handle.read()
    physics = SocketPhysics.build(world, mode, model_config, gains, hybrid, noise, xml=xml, source=source,
                                  backend=backend)
    task = SocketTask(start=start, start_jitter=start_jitter, connection_depth=connection_depth, rng=seed,
                      start_region=start_region, termination=termination)
    return SocketEnvironment(physics, task, time_limit=time_limit)


def _world_for(socket: Any) -> World:
    if not isinstance(socket, str) or socket not in ("A", "B", "C"):
        raise ValueError(f"socket must be one of 'A', 'B', 'C', got {socket!r}")
    return World.default(socket)


_REGISTRY: dict[str, Callable[..., SocketEnvironment]] = {
    "kuka-socket": lambda **options: _make("arm", **options),
    "handheld-socket": lambda **options: _make("handheld", **options),
}
ENV_NAMES = tuple(_REGISTRY)


def make_env(name: str, **options: Any) -> SocketEnvironment:
    """Build a registered environment.

    Parameters
    ----------
    name : {"kuka-socket", "handheld-socket"}
    **options
        ``socket`` ("A", "B", "C" or a World), ``world`` (World, e.g. ``World.default("A").with_socket_at(y, z)``),
        ``socket_position`` (y, z) m (moves the socket, as in the search world), ``start`` (3,) m or
        ``start_region`` ((3,), (3,)) m, ``start_jitter`` m, ``termination`` ("connect", "search",
        "budget"), ``seed`` (int, SeedSequence or Generator), ``time_limit`` s or ``max_steps``,
        ``model_config``, ``gains``, ``hybrid``, ``noise``, ``connection_depth`` m, ``model_path``
        (an MJCF file to load instead of the generated model).

    Raises
    ------
    ValueError
        Unknown ``name`` or socket, a model that fails to load.
    FileNotFoundError
        ``model_path`` does not exist.
    """
    if name not in _REGISTRY:
        raise ValueError(f"unknown environment name {name!r}; known: {', '.join(ENV_NAMES)}")
    return _REGISTRY[name](**options)
