"""The robot's 1 kHz torque loop: Cartesian impedance with a hybrid force law along x (§4.5.1).

Impedance (Eq. 4.5.6, Fig. 4.12). With the plug frame's position p, orientation R, twist
ν = J(q) q̇ (J the 6 × n site Jacobian of MuJoCo's ``mj_jacSite``) and a reference pose (p_r, R_r)
moving with twist ν_r,

    e   = [p − p_r,  −½ vee(R_r Rᵀ − R R_rᵀ)]                    (6,)  pose error
    τ   = Jᵀ (−K e − D (ν − ν_r)) + b(q, q̇) + N (−k_n (q − q_n) − d_n q̇),

where b is MuJoCo's ``qfrc_bias`` (gravity g(q) and Coriolis terms), K, D diagonal (6 × 6) and
N = I − Jᵀ (J⁺)ᵀ the null-space projector of the redundant 7-DoF arm (posture stiffness and damping).
On the free hand-held plug (teachers) the same law with n = 6 applies a wrench at the plug frame.

Reference (the Cartesian command u = [ẋ, ω] of the policy layer is a reference velocity):
p_r ← p_r + ẋ dt, R_r ← exp([ω]× dt) R_r. The hybrid law takes over x once the plug presses on a
surface (sensed F_x ≥ ``contact_force``, 1 N): ẋ_r,x = clip(k_f (F_x − F*), ±v_f) regulates the
sensed normal force to F* = 3 N (the force ON the plug along +x) whenever the command's x part does
not point away from the wall; a command with ẋ_x > 0 (retreating, or climbing an edge after the
policy layer's force modulation, Eq. 4.5.4) is executed as given.
Above ``stop_force`` (8 N, ‖F‖) motion stops: the rotation and the part of the lateral command that
pushes against the sensed force are dropped. The reference is kept within ``leash`` of the plug.

Sensor: the wrist F/T sensor reads the wrench the holder exerts on the tool; the environment's wrench
ON the plug is its negative after taring, φ = −(s − s₀) + ε, ε ~ N(0, σ²) per 1 kHz sample, expressed
in the wall frame (forces N, torques N m about the sensing point). The controller uses φ low-passed
(first order, ``filter_cutoff``); the environment reports the mean over the control step.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from ._kernels import impedance_substep, impedance_substep_numpy

try:  # the gufunc behind np.linalg.solve, without its per-call checks (the same LAPACK call, same floats)
    from numpy.linalg import _umath_linalg as _lapack

    def _solve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        x = _lapack.solve(a, b, signature="dd->d")
        if math.isnan(x.item(0)):  # a singular matrix fills x with NaN: np.linalg.solve's own error (or result)
            return np.linalg.solve(a, b)
        return x
except (ImportError, AttributeError):  # pragma: no cover - another NumPy layout
    _solve = np.linalg.solve

__all__ = [
    "ImpedanceGains",
    "HybridForceConfig",
    "SensorNoise",
    "TorqueLoop",
    "WrenchSensor",
]


def _check_positive(owner: str, **values) -> None:
    for name, value in values.items():
        array = np.asarray(value, dtype=float)
        if not (np.all(np.isfinite(array)) and np.all(array >= 0)):
            raise ValueError(f"{owner}.{name} must be finite and non-negative, got {value!r}")


@dataclass(frozen=True)
class ImpedanceGains:
    """Diagonal Cartesian stiffness/damping and null-space posture gains.

    Parameters
    ----------
    stiffness : (6,) tuple
        K: translational N/m (x, y, z) then rotational N m/rad.
    damping : (6,) tuple
        D: translational N s/m then rotational N m s/rad.
    null_stiffness, null_damping : float
        Posture gains in the null space, N m/rad and N m s/rad (ignored without redundancy).
    """

    stiffness: tuple = (800.0, 800.0, 800.0, 40.0, 40.0, 40.0)
    damping: tuple = (80.0, 80.0, 80.0, 3.0, 3.0, 3.0)
    null_stiffness: float = 4.0
    null_damping: float = 1.0

    def __post_init__(self) -> None:
        for name in ("stiffness", "damping"):
            if np.shape(getattr(self, name)) != (6,):
                raise ValueError(f"ImpedanceGains.{name} must have 6 entries, got {getattr(self, name)!r}")
        _check_positive("ImpedanceGains", stiffness=self.stiffness, damping=self.damping,
                        null_stiffness=self.null_stiffness, null_damping=self.null_damping)

    @classmethod
    def hand(cls) -> "ImpedanceGains":
        """A softer, human-like grip for the hand-held plug (no null space)."""
        return cls(stiffness=(300.0, 300.0, 300.0, 3.0, 3.0, 3.0), damping=(35.0, 35.0, 35.0, 0.2, 0.2, 0.2),
                   null_stiffness=0.0, null_damping=0.0)


@dataclass(frozen=True)
class HybridForceConfig:
    """Hybrid force/position law along x and the safety stop (§4.5.1).

    Parameters
    ----------
    target_force : float
        F*, sensed normal force to hold on contact, N (3 N in the thesis).
    contact_force : float
        Sensed F_x that switches x to force control, N.
    stop_force : float
        ‖F‖ above which motion stops, N (8 N).
    force_gain : float
        k_f, m/(N s): reference velocity per newton of force error.
    max_force_velocity : float
        v_f, bound of the force law's reference velocity, m/s.
    filter_cutoff : float
        Cut-off of the first-order low-pass on the sensed wrench used by the law, Hz.
    leash : float
        Largest distance kept between the reference and the plug, m.
    enabled : bool
        False: pure impedance, the command's x part is always executed.
    """

    target_force: float = 3.0
    contact_force: float = 1.0
    stop_force: float = 8.0
    force_gain: float = 0.02
    max_force_velocity: float = 0.05
    filter_cutoff: float = 30.0
    leash: float = 0.02
    enabled: bool = True

    def __post_init__(self) -> None:
        _check_positive("HybridForceConfig", target_force=self.target_force, contact_force=self.contact_force,
                        stop_force=self.stop_force, force_gain=self.force_gain,
                        max_force_velocity=self.max_force_velocity, filter_cutoff=self.filter_cutoff,
                        leash=self.leash)
        if self.stop_force <= self.target_force:
            raise ValueError(f"HybridForceConfig.stop_force ({self.stop_force}) must exceed target_force")


@dataclass(frozen=True)
class SensorNoise:
    """Standard deviations of the simulated sensors (per 1 kHz sample).

    Parameters
    ----------
    force, torque : float
        F/T sensor noise, N and N m (an ATI Nano25 resolves about 0.02 N).
    velocity, angular_velocity : float
        Noise of the measured end-effector twist, m/s and rad/s (per control step).
    """

    force: float = 0.05
    torque: float = 0.002
    velocity: float = 0.0005
    angular_velocity: float = 0.002

    def __post_init__(self) -> None:
        _check_positive("SensorNoise", force=self.force, torque=self.torque, velocity=self.velocity,
                        angular_velocity=self.angular_velocity)


class TorqueLoop:
    """The 1 kHz loop: sensor, hybrid reference and impedance torque, one call per physics step.

    The work of a step is the fused kernel :func:`pbdpomdp.envs.kuka._kernels.impedance_substep`
    (``backend="numba"``) or its NumPy twin (``backend="numpy"``).

    Parameters
    ----------
    model : mujoco.MjModel
        With site ``plug`` (the controlled frame), site ``ft_sensor`` and sensors ``ft_force``,
        ``ft_torque``.
    data : mujoco.MjData
        The simulation the loop reads (its arrays are bound once; ``data`` must outlive the loop).
    gains : ImpedanceGains
    hybrid : HybridForceConfig
    noise : SensorNoise
    posture : (nv,) array, optional
        Null-space posture q_n of a redundant arm; None for none (the free hand-held plug).
    backend : {"numba", "numpy"}
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, gains: ImpedanceGains | None = None,
                 hybrid: HybridForceConfig | None = None, noise: SensorNoise | None = None,
                 posture: np.ndarray | None = None, backend: str = "numba") -> None:
        if backend not in ("numba", "numpy"):
            raise ValueError(f"backend must be 'numba' or 'numpy', got {backend!r}")
        self.gains = gains or ImpedanceGains()
        self.hybrid = hybrid or HybridForceConfig()
        self.noise = noise or SensorNoise()
        self.model = model
        self._kernel = impedance_substep if backend == "numba" else impedance_substep_numpy
        nv = model.nv
        self.site_id = model.site("plug").id
        self.jacobian_ = np.zeros((6, nv))
        self._jacp, self._jacr = self.jacobian_[:3], self.jacobian_[3:]
        # bound views on the simulation's arrays (their memory is fixed for the life of ``data``)
        self._qvel = data.qvel
        self._qpos = data.qpos[:nv] if posture is not None else np.zeros(nv)
        self._bias = data.qfrc_bias
        self._site_pos = data.site_xpos[self.site_id]
        self._site_mat = data.site_xmat[self.site_id].reshape(3, 3)
        self.sensor = WrenchSensor(model, self.noise)
        self._raw = self.sensor.bind(data)
        self._sensor_mat = data.site_xmat[model.site("ft_sensor").id].reshape(3, 3)
        self._stiffness = np.asarray(self.gains.stiffness, dtype=float)
        self._damping = np.asarray(self.gains.damping, dtype=float)
        self._posture = np.zeros(nv) if posture is None else np.asarray(posture, dtype=float).copy()
        self.projector_ = np.zeros((nv, nv))
        self._ridge = 1e-4 * np.eye(6)  # λ² I of the projector
        h = self.hybrid
        alpha = 1.0 - math.exp(-2.0 * math.pi * h.filter_cutoff * model.opt.timestep)
        self._params = np.array([h.target_force, h.contact_force, h.stop_force, h.force_gain,
                                 h.max_force_velocity, h.leash, alpha, model.opt.timestep, float(h.enabled),
                                 float(posture is not None), self.gains.null_stiffness, self.gains.null_damping])
        self.filtered_ = np.zeros(6)
        self.reference_position_ = np.zeros(3)
        self.reference_rotation_ = np.eye(3)
        self._flags = np.zeros(2)
        self.command = np.zeros(6)
        self.tau_ = np.zeros(nv)
        self.wrench_ = np.zeros(6)
        self.twist_ = np.zeros(6)
        self.reference_twist_ = np.zeros(6)
        self._scaled_noise = np.zeros(6)
        self._noise_scale = np.array([self.noise.force] * 3 + [self.noise.torque] * 3)

    @property
    def in_contact(self) -> bool:
        """Whether the force law holds x (latched since the first contact)."""
        return bool(self._flags[0] > 0.5)

    @property
    def stopped(self) -> bool:
        """Whether the last step was above ``stop_force``."""
        return bool(self._flags[1] > 0.5)

    def reset(self, data: mujoco.MjData, rotation: np.ndarray | None = None) -> None:
        """Reference = the plug's current pose (or ``rotation`` (3, 3)), out of contact, filter cleared."""
        self.reference_position_[:] = data.site_xpos[self.site_id]
        self.reference_rotation_[:] = (data.site_xmat[self.site_id].reshape(3, 3) if rotation is None
                                       else rotation)
        self.filtered_[:] = 0.0
        self._flags[:] = 0.0
        self.command[:] = 0.0
        self.update_jacobian(data)

    def update_jacobian(self, data: mujoco.MjData) -> None:
        """Site Jacobian J (6, nv) of the current kinematics (``mj_jacSite``)."""
        mujoco.mj_jacSite(self.model, data, self._jacp, self._jacr, self.site_id)

    def update_projector(self) -> None:
        """P = Jᵀ (J Jᵀ + λ² I)⁻¹ J (nv, nv) of the current J (refreshed once per control step)."""
        jac = self.jacobian_
        gram = jac.dot(jac.T)  # the BLAS call of jac @ jac.T (syrk), without the ufunc machinery
        gram += self._ridge
        np.dot(jac.T, _solve(gram, jac), out=self.projector_)

    def kernel_call(self) -> tuple:
        """(kernel, arguments) of one :meth:`substep` after its Jacobian update and noise scaling.

        For a caller that runs many substeps in a loop (``kernel(*arguments)``): the arguments are the
        loop's bound buffers, the scaled sensor noise ``arguments[9]`` is to be filled in place.
        """
        return self._kernel, (self.jacobian_, self._qvel, self._qpos, self._bias, self._site_pos, self._site_mat,
                              self._raw, self.sensor.bias_, self._sensor_mat, self._scaled_noise, self.command,
                              self._stiffness, self._damping, self._posture, self.projector_, self._params,
                              self.filtered_, self.reference_position_, self.reference_rotation_, self._flags,
                              self.tau_, self.wrench_, self.twist_, self.reference_twist_)

    def substep(self, data: mujoco.MjData, noise: np.ndarray | None) -> np.ndarray:
        """One loop step for the current state; ``noise`` (6,) standard normal or None.

        Returns the generalised force τ (nv,) (a buffer owned by the loop) and sets ``wrench_`` (the
        sensed φ), ``twist_`` (ν) and ``reference_twist_``.
        """
        mujoco.mj_jacSite(self.model, data, self._jacp, self._jacr, self.site_id)
        if noise is None:
            self._scaled_noise[:] = 0.0
        else:
            np.multiply(self._noise_scale, noise, out=self._scaled_noise)
        kernel, arguments = self.kernel_call()
        kernel(*arguments)
        return self.tau_


class WrenchSensor:
    """The wrist F/T sensor's raw reading and tare (the loop computes φ = −R_s (s − s₀) + ε).

    Parameters
    ----------
    model : mujoco.MjModel
        Must have the ``force`` and ``torque`` sensors ``ft_force``, ``ft_torque`` on site ``ft_sensor``.
    noise : SensorNoise
    """

    def __init__(self, model: mujoco.MjModel, noise: SensorNoise | None = None) -> None:
        self.noise = noise or SensorNoise()
        self._force = int(model.sensor("ft_force").adr[0])
        self._torque = int(model.sensor("ft_torque").adr[0])
        if self._torque != self._force + 3:
            raise ValueError("model: sensor ft_torque must directly follow ft_force")
        self.bias_ = np.zeros(6)

    def bind(self, data: mujoco.MjData) -> np.ndarray:
        """View (6,) of ``data.sensordata`` holding [force, torque] in the sensor frame."""
        return data.sensordata[self._force:self._force + 6]

    def raw(self, data: mujoco.MjData) -> np.ndarray:
        """Untared reading (6,) in the sensor frame: wrench of the holder on the tool, N and N m (copy)."""
        return self.bind(data).copy()

    def tare(self, readings: np.ndarray) -> None:
        """Set the bias s₀ (in place) to the mean of raw readings (k, 6) taken out of contact."""
        self.bias_[:] = np.asarray(readings, dtype=float).reshape(-1, 6).mean(axis=0)
