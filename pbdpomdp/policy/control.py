r"""The search's Cartesian control law (§4.5, §4.5.1) and the agent that runs it.

**Direction** (Eq. 4.5.1-4.5.3). The GMM policy conditions pi(xdot, b) on the belief to get the
mixture pi(xdot | b) = sum_k w_k g(xdot; mu_k, Sigma_k) over normalised velocities. Its plain
expectation can cancel out between modes, so the direction favours the one currently followed,
``xdot_c``:

    alpha_k = w_k exp(-arccos(<xdot_c, mu_k / ||mu_k||>))                       (Eq. 4.5.2)
    xdot    = sum_k (alpha_k / sum_j alpha_j) mu_k,  then normalised            (Eq. 4.5.3)

When the followed mode vanishes — its alignment-weighted support ``sum_k alpha_k`` (in
``[e^-pi, 1]``) falls below ``mode_threshold``, by default ``e^{-pi/2}``: on average no mode
within 90 degrees of it — or when there is none yet, a new mode k is sampled from the
conditional weights ``w`` (injected generator) and ``mu_k / ||mu_k||`` becomes ``xdot_c``.

**Force modulation** (Eq. 4.5.4). With c(F) = clip(F / 5 N, -1, 1) and F the environment's force
on the plug (wall frame),

    xdot <- R_y(-c(F_z) pi/2) R_z(c(F_y) pi/2) xdot

a lateral force opposing the motion turns the direction toward +x, off the surface, so the plug
climbs the edge it is pushing against (5 N: a quarter turn). The chapter prints ``R_y(c(F_z) pi/2)``;
with the right-handed R_y of our frame (+x out of the wall, +z up) that sign would turn an upward
motion blocked from above into the wall, so we flip it to keep the stated purpose.

**Speed** (Eq. 4.5.5, with the min/max read as a clip): ``nu = clip(K_p ||x_g - x_hat||, beta_1,
beta_2)`` with x_g the socket (the origin of the socket frame) and x_hat the most likely position;
defaults 0.5-1 cm/s (about 1 cm/s, §4.7).

**Wrench policy** pi_theta2 (§4.4, §4.5.1): :class:`pbdpomdp.policy.wrench.WrenchPolicy`.

**Hybrid force control** (§4.5.1). On surface contact the x component of the command regulates the
sensed force toward 3 N along -x: ``v_x = -k_F (3 N - F_x) + nu max(xdot_x, 0)`` (the second term
keeps the lift of the edge modulation); off contact the direction is followed. Above 8 N the
lateral command stops and the plug backs off.

Opt-in variants (``ControllerConfig``; the defaults keep the law above): ``modulation="tangential"``
applies Eq. 4.5.4 on surface contact to the tangential part (0, d_y, d_z) only, so the -x hold is
never rotated into the edge; ``over_limit="comply"`` backs off along the sensed lateral force above
the limit instead of stopping; ``tangent_floor`` > 0 lets the speed nu apply to the tangential motion
on a surface (``nu t / max(||t||, floor)``), x being force-controlled there; ``lift_priority``
keeps the regulation toward 3 N from cancelling the lift while an edge is climbed.

**One implementation of each step.** The law above is the numba kernel
:func:`pbdpomdp.policy._control_kernels.command` (every ``ControllerConfig`` option), which
:meth:`SearchController.command` calls. ``SearchAgent.act`` validates the observation once and, when
the filter, the policy and the controller each have a kernel (their ``kernel()``), runs the agent's
step kernel :func:`pbdpomdp.policy._agent_step.step` — the same kernels composed, also run by the
studies' compiled rollout loop — else calls their Python methods (docs/architecture.md, "The kernel
rule"). The :class:`~pbdpomdp.estimation.base.Belief` snapshot ``belief_`` is built only when read.
"""
from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from pbdpomdp.policy import _agent_step as AS
from pbdpomdp.policy import _baseline_kernels as BK
from pbdpomdp.policy import _control_kernels as CK
from pbdpomdp.policy import _kernels
from pbdpomdp.policy.base import BasePolicy, PolicyKernel, check_belief, check_current, overrides, unit
from pbdpomdp.policy.gmm import GaussianMixture

__all__ = [
    "ControllerConfig",
    "GMMPolicy",
    "SearchAgent",
    "SearchController",
    "alignment_weights",
    "favoured_expectation",
    "force_modulation",
]


_ZERO3 = np.zeros(3)
_NAN3 = np.full(3, np.nan)
_NO_INTS = np.zeros(0, dtype=np.int64)
#: The conditioning arrays of the step kernel for a policy that is not a GMM (empty, of the GMM's types).
_NO_GMM = (np.zeros((0, 4)), np.zeros((0, 4, 4)), np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3, 4)), np.zeros(0),
           np.zeros((0, 3)), np.zeros(0))

#: Metadata tags of saved policies.
POLICY_TAG = "pbdpomdp.GMMPolicy"


def _unit_rows(vectors: np.ndarray) -> np.ndarray:
    norms = np.linalg.norm(vectors, axis=-1, keepdims=True)
    return np.divide(vectors, norms, out=np.zeros_like(vectors), where=norms > 1e-12)


def alignment_weights(weights: np.ndarray, means: np.ndarray, current: np.ndarray) -> np.ndarray:
    """Unnormalised alignment weights alpha_k of Eq. 4.5.2.

    Parameters
    ----------
    weights : (K,) array
        Conditional component weights w_k (summing to 1).
    means : (K, 3) array
        Conditional means mu_k (a zero mean counts as perpendicular).
    current : (3,) unit array
        The direction followed.

    Returns
    -------
    (K,) array
        ``w_k exp(-angle(current, mu_k))``; their sum is the followed mode's support.
    """
    cosine = np.clip(_unit_rows(np.asarray(means, dtype=np.float64)) @ current, -1.0, 1.0)
    return np.asarray(weights, dtype=np.float64) * np.exp(-np.arccos(cosine))


def favoured_expectation(weights: np.ndarray, means: np.ndarray, current: np.ndarray) -> np.ndarray:
    """Direction-favouring expectation of Eq. 4.5.3 (unit (3,) vector)."""
    alpha = alignment_weights(weights, means, current)
    total = alpha.sum()
    if total <= 0.0:
        return np.array(current, dtype=np.float64)
    expectation = (alpha / total) @ means
    return unit(expectation, fallback=unit(means[int(np.argmax(alpha))], fallback=current))


def force_modulation(direction: np.ndarray, force: np.ndarray, force_scale: float = 5.0) -> np.ndarray:
    """Eq. 4.5.4: rotate ``direction`` (3,) toward +x by the lateral force (3,) N on the plug."""
    dx, dy, dz = np.asarray(direction, dtype=np.float64).tolist()
    return np.array(CK.modulated(dx, dy, dz, float(force[1]), float(force[2]), float(force_scale)))


def _all_finite(values: list) -> bool:
    return all(map(math.isfinite, values))


def _check_vector(value: Any, size: int, name: str) -> np.ndarray:
    try:
        out = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a ({size},) real vector, got {value!r}") from None
    if out.shape != (size,) or not _all_finite(out.tolist()):
        raise ValueError(f"{name} must be a finite ({size},) vector, got {value!r}")
    return out


def _check_feature(feature: Any, name: str = "feature") -> int:
    if not (isinstance(feature, (int, np.integer)) and 0 <= int(feature) <= 31):
        raise ValueError(f"{name} must be an int code in 0..31, got {feature!r}")
    return int(feature)


@dataclass(frozen=True)
class ControllerConfig:
    """Gains and limits of the search's control law (SI units).

    Attributes
    ----------
    force_scale : float
        F at which c(F) of Eq. 4.5.4 saturates, N (5 N: a quarter turn).
    modulate : bool
        Apply the force modulation of Eq. 4.5.4.
    force_target : float
        Contact force held along -x on surface contact, N (3 N).
    force_gain : float
        Proportional gain k_F of the force regulation, (m/s)/N.
    force_limit : float
        Above this force norm the lateral command stops and the plug backs off, N (8 N).
    speed_gain : float
        K_p of Eq. 4.5.5, 1/s.
    min_speed, max_speed : float
        beta_1 and beta_2 of Eq. 4.5.5, m/s.
    dt : float
        Step used for the filter's prediction when observations carry no usable time, s.
    modulation : {"direction", "tangential", "edges"}
        What Eq. 4.5.4 rotates: the whole direction (default), or on surface contact only its
        tangential part (0, d_y, d_z) while the -x hold stays with the force regulation; off contact
        the whole direction either way. "direction" turns the -x (pressing) part of a direction into
        the edge being pushed (R_z(c pi/2) maps -x toward the obstacle); "tangential" only lifts.
        "edges": as "tangential", but on a surface only while the feature reports an edge: sliding
        friction (0.6 N at 3 N in the search world) otherwise rotates the direction ~11 degrees
        toward +x and lifts a plug without compliance off the wall on every other step.
    over_limit : {"stop", "comply"}
        Above ``force_limit``: stop the lateral command (default), or comply: drop the part of the
        tangential command that pushes against the sensed lateral force and back off along that
        force at the speed nu (a hybrid law's compliance), so the impedance reference leaves the
        obstacle instead of staying in it.
    tangent_floor : float
        0 (default): on surface contact the tangential command is nu (d_y, d_z). Positive: it is
        nu t / max(||t||, tangent_floor) with t the tangential part of the (modulated) direction, so
        that on a surface (x force-controlled) the speed of Eq. 4.5.5 applies to the motion along
        it unless the direction points within asin(tangent_floor) of the surface normal.
    hold_contact : bool
        False (default): x is force-regulated only while the feature reports surface contact. True:
        once a surface has been touched, x stays force-regulated until :meth:`SearchController.reset`
        — the plug keeps pressing toward the wall when the contact flickers off (the regulation
        backs off above 3 N and loses the contact) or when it slides past an edge, instead of
        following the direction's x part (about 0 along a surface) and hovering off the wall. Below
        the force limit the regulation then only presses (v_x <= 0 but for the lift of Eq. 4.5.4):
        a plug without compliance — the kinematic world's — separates from the wall at any lift, so
        backing off the noise of a 3 N reading drops the contact on every other step.
    lift_priority : bool
        False (default): on a surface v_x = regulation + nu max(d_x, 0). True: while the (modulated)
        direction lifts (d_x > 0), v_x = max(regulation, 0) + nu d_x: the regulation toward the
        target force does not cancel the climb of an edge (the edge then carries the load, so the
        sensed F_x falls below the target and the regulation presses back as hard as the lift).
    """

    force_scale: float = 5.0
    modulate: bool = True
    force_target: float = 3.0
    force_gain: float = 0.002
    force_limit: float = 8.0
    speed_gain: float = 0.1
    min_speed: float = 0.005
    max_speed: float = 0.01
    dt: float = 0.01
    modulation: str = "direction"
    over_limit: str = "stop"
    tangent_floor: float = 0.0
    hold_contact: bool = False
    lift_priority: bool = False

    def __post_init__(self) -> None:
        if self.modulation not in ("direction", "tangential", "edges"):
            raise ValueError(f"modulation must be 'direction', 'tangential' or 'edges', got {self.modulation!r}")
        if self.over_limit not in ("stop", "comply"):
            raise ValueError(f"over_limit must be 'stop' or 'comply', got {self.over_limit!r}")
        if not (isinstance(self.tangent_floor, (int, float)) and 0.0 <= self.tangent_floor <= 1.0):
            raise ValueError(f"tangent_floor must be in [0, 1], got {self.tangent_floor!r}")
        for name in ("force_scale", "force_gain", "force_limit", "speed_gain", "min_speed", "max_speed", "dt"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive finite number, got {value!r}")
        if not (math.isfinite(self.force_target) and 0 <= self.force_target < self.force_limit):
            raise ValueError(f"force_target must be in [0, force_limit), got {self.force_target!r}")
        if self.min_speed > self.max_speed:
            raise ValueError(f"min_speed ({self.min_speed}) must not exceed max_speed ({self.max_speed})")


class SearchController:
    """Force modulation (Eq. 4.5.4), speed law (Eq. 4.5.5) and hybrid force control (§4.5.1).

    Parameters
    ----------
    config : ControllerConfig, optional
    """

    def __init__(self, config: ControllerConfig | None = None) -> None:
        if config is None:
            config = ControllerConfig()
        if not isinstance(config, ControllerConfig):
            raise ValueError(f"config must be a ControllerConfig, got {type(config).__name__}")
        self.config = config
        self._params = _controller_params(config)
        self._state = np.zeros(1, dtype=np.int64)  # CK.TOUCHED

    @property
    def touched_(self) -> bool:
        """A surface was touched since the last reset (``hold_contact``)."""
        return bool(self._state[CK.TOUCHED])

    @touched_.setter
    def touched_(self, value: bool) -> None:
        self._state[CK.TOUCHED] = int(bool(value))

    def reset(self) -> None:
        """Forget the episode's contact state (called by :meth:`SearchAgent.reset`)."""
        self._state[CK.TOUCHED] = 0

    def speed(self, position: np.ndarray) -> float:
        """nu of Eq. 4.5.5 for the believed socket-frame position (3,) m; m/s."""
        x, y, z = _check_vector(position, 3, "position").tolist()
        return float(CK.speed(self._params, x, y, z))

    def command(self, direction: np.ndarray, wrench: np.ndarray, feature: int, position: np.ndarray) -> np.ndarray:
        """Velocity command (3,) m/s, wall frame.

        Parameters
        ----------
        direction : (3,) unit array
            The policy's direction.
        wrench : (6,) array
            Sensed [F (N), tau (N m)] on the plug, wall frame.
        feature : int
            Contact feature code (0..31).
        position : (3,) array
            Believed socket-frame position x_hat, m (for the speed law).
        """
        out = np.empty(3)
        CK.command(_check_vector(direction, 3, "direction"), _check_vector(wrench, 6, "wrench"),
                   _check_feature(feature), _check_vector(position, 3, "position"), self._params, self._state, out)
        return out

    def kernel(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The law's kernel constants and state ((N_PARAMS,) float64, (1,) int64; None for a subclass that
        redefines :meth:`command`: the agent then calls it in Python)."""
        if type(self).command is not SearchController.command:
            return None
        return self._params, self._state


def _controller_params(cfg: ControllerConfig) -> np.ndarray:
    """:mod:`pbdpomdp.policy._control_kernels`' constants of a configuration."""
    params = np.zeros(CK.N_PARAMS)
    for index, value in (
            (CK.FORCE_SCALE, cfg.force_scale), (CK.FORCE_TARGET, cfg.force_target), (CK.FORCE_GAIN, cfg.force_gain),
            (CK.FORCE_LIMIT, cfg.force_limit), (CK.SPEED_GAIN, cfg.speed_gain), (CK.MIN_SPEED, cfg.min_speed),
            (CK.MAX_SPEED, cfg.max_speed), (CK.MODULATE, cfg.modulate),
            (CK.MODULATION, ("direction", "tangential", "edges").index(cfg.modulation)),
            (CK.COMPLY, cfg.over_limit == "comply"), (CK.TANGENT_FLOOR, cfg.tangent_floor),
            (CK.HOLD_CONTACT, cfg.hold_contact), (CK.LIFT_PRIORITY, cfg.lift_priority)):
        params[index] = float(value)
    return params


class GMMPolicy(BasePolicy):
    """The GMM (or Q-EM) belief policy pi_theta1: GMR of xdot on b with Eq. 4.5.2-4.5.3.

    Parameters
    ----------
    model : GaussianMixture
        Fitted mixture over the normalised velocity and the socket-frame belief.
    velocity_indices : sequence of 3 int, default (0, 1, 2)
        Columns of the normalised velocity xdot in the model.
    belief_indices : sequence of 4 int, default (3, 4, 5, 6)
        Columns of b = [x_map, H].
    mode_threshold : float, default exp(-pi/2)
        A followed mode whose support ``sum_k alpha_k`` falls below this vanishes.
    metadata : mapping, optional
        JSON-able description stored by :meth:`save` (e.g. how it was learned).
    """

    def __init__(
        self,
        model: GaussianMixture,
        *,
        velocity_indices: Sequence[int] = (0, 1, 2),
        belief_indices: Sequence[int] = (3, 4, 5, 6),
        mode_threshold: float = math.exp(-math.pi / 2),
        metadata: Mapping[str, Any] | None = None,
    ) -> None:
        if not isinstance(model, GaussianMixture) or not hasattr(model, "means_"):
            raise ValueError("model must be a fitted GaussianMixture")
        velocity_indices = tuple(int(i) for i in velocity_indices)
        belief_indices = tuple(int(i) for i in belief_indices)
        if len(velocity_indices) != 3 or len(belief_indices) != 4:
            raise ValueError("velocity_indices must name 3 columns and belief_indices 4")
        if sorted(velocity_indices + belief_indices) != list(range(model.n_features_in_)):
            raise ValueError(
                f"velocity_indices {velocity_indices} and belief_indices {belief_indices} must split the "
                f"model's {model.n_features_in_} columns"
            )
        if not (math.exp(-math.pi) <= mode_threshold <= 1.0):
            raise ValueError(f"mode_threshold must be in [exp(-pi), 1], got {mode_threshold!r}")
        self.model = model
        self.velocity_indices = velocity_indices
        self.belief_indices = belief_indices
        self.mode_threshold = float(mode_threshold)
        self.metadata = dict(metadata or {})
        # condition() returns the outputs in increasing column order; reorder to (x, y, z).
        outputs = sorted(velocity_indices)
        self._order = [outputs.index(i) for i in velocity_indices]
        self._switches = np.zeros(1, dtype=np.int64)  # the kernel's count of new modes (mode_switches_)
        self._kernel: _GMRKernelState | None = None

    def _reset(self, rng: np.random.Generator | None) -> None:
        self._switches[0] = 0

    def conditional(self, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Weights (K,) and means (K, 3) of pi(xdot | b), Eq. 4.5.1."""
        result = self.model.condition(self.belief_indices, np.asarray(b, dtype=np.float64)[None, :])
        return result.weights[0], result.means[0][:, self._order]

    def _kernel_state(self) -> "_GMRKernelState":
        """The conditioning's parameters laid out for the single-query kernel (rebuilt after a refit)."""
        maps = self.model._conditional_maps(self.belief_indices)
        state = self._kernel
        if state is None or state.maps is not maps:
            state = self._kernel = _GMRKernelState.of(maps, self._order)
        return state

    def direction(self, b: np.ndarray, current: np.ndarray) -> np.ndarray:
        """Unit search direction (3,) for the socket-frame belief ``b`` (4,) (Eq. 4.5.1-4.5.3)."""
        b = check_belief(b)
        check_current(current)
        return self._direction(b, np.array(current, dtype=np.float64))

    def _direction(self, b: np.ndarray, current: np.ndarray | None) -> np.ndarray:
        """Eq. 4.5.1-4.5.3 in one kernel call (:func:`pbdpomdp.policy._kernels.gmm_step`); a new mode is
        drawn with one standard normal triple of the policy's generator, drawn every call (as the agent's
        step kernel draws one a step)."""
        current = np.zeros(3) if current is None else current
        state = self._kernel_state()
        rng = getattr(self, "_rng", None)
        normal = rng.standard_normal(3) if rng is not None else _NAN3
        out = np.empty(3)
        if not _kernels.gmm_step(b, current, self.mode_threshold, *state.parameters, state.weights, state.means,
                                 state.alpha, normal, self._switches, out):
            self._require_rng()  # a new mode was needed: raises the message naming reset(rng)
        return out

    @property
    def mode_switches_(self) -> int:
        """New modes drawn since the last reset."""
        return int(self._switches[0])

    def kernel(self) -> PolicyKernel | None:
        if overrides(self, GMMPolicy, "direction", "_direction"):
            return None
        state = self._kernel_state()
        return PolicyKernel(BK.KIND_GMM, np.array([self.mode_threshold]), self._switches, np.zeros(3), normals=True,
                            gmm=(*state.parameters, state.weights, state.means, state.alpha))

    # ------------------------------------------------------------------ persistence
    def save(self, path: str | os.PathLike) -> None:
        """Write the policy (its mixture and column roles) to ``path`` (.npz + JSON, no pickle)."""
        meta = {
            "policy": POLICY_TAG,
            "velocity_indices": list(self.velocity_indices),
            "belief_indices": list(self.belief_indices),
            "mode_threshold": self.mode_threshold,
            "frame": "socket",
            "info": self.metadata,
        }
        self.model.save(path, metadata=meta)

    @classmethod
    def load(cls, path: str | os.PathLike) -> "GMMPolicy":
        """Read a policy written by :meth:`save` (ValueError if the file holds another model)."""
        model = GaussianMixture.load(path)
        meta = model.metadata_
        if meta.get("policy") != POLICY_TAG:
            raise ValueError(f"{path} holds a mixture but not a GMMPolicy (metadata policy={meta.get('policy')!r})")
        try:
            return cls(
                model,
                velocity_indices=meta["velocity_indices"],
                belief_indices=meta["belief_indices"],
                mode_threshold=meta["mode_threshold"],
                metadata=meta.get("info", {}),
            )
        except (KeyError, TypeError) as error:
            raise ValueError(f"{path}: invalid policy metadata: {error}") from None


@dataclass(frozen=True)
class _GMRKernelState:
    """A GMMPolicy's conditioning x_dot | b for :func:`pbdpomdp.policy._kernels.gmr_direction`, with its
    output buffers (outputs in (x, y, z) order)."""

    maps: Any  # the model's _ConditionalMaps these were built from
    parameters: tuple[np.ndarray, ...]  # mean_in, prec_chol_in, log_const_in, mean_out, gain
    weights: np.ndarray
    means: np.ndarray
    alpha: np.ndarray

    @classmethod
    def of(cls, maps: Any, order: Sequence[int]) -> "_GMRKernelState":
        c = np.ascontiguousarray
        parameters = (c(maps.mean_in), c(maps.prec_chol_in), c(maps.log_const_in), c(maps.mean_out[:, order]),
                      c(maps.gain[:, order, :]))
        n_components, n_out = parameters[3].shape
        return cls(maps, parameters, np.empty(n_components), np.empty((n_components, n_out)), np.empty(n_components))


class SearchAgent:
    """Filter + policy + controller: turns each observation into a velocity command (Fig. 4.12).

    Parameters
    ----------
    filter : Filter
        A Bayes filter (``reset``, ``predict``, ``update``, ``belief``; docs/architecture.md, "Contracts").
    policy : Policy
        A search policy in the socket frame.
    controller : SearchController, optional
    world : World
        Gives ``socket_position``: the belief is translated into the socket frame before the policy
        sees it, so a policy follows the socket when it moves.

    Attributes
    ----------
    belief_ : Belief
        The filter's last belief (wall frame; built when first read after a step).
    socket_belief_ : (4,) array
        The belief vector the policy saw (socket frame).
    direction_ : (3,) array
        The policy's last direction (before the force modulation).
    steps_ : int
    """

    def __init__(self, filter: Any, policy: Any, controller: SearchController | None = None, world: Any = None) -> None:
        for method in ("reset", "predict", "update", "belief"):
            if not callable(getattr(filter, method, None)):
                raise ValueError(f"filter must implement the Filter protocol (missing {method}())")
        if not callable(getattr(policy, "direction", None)):
            raise ValueError("policy must implement direction(b, current)")
        if world is None or not hasattr(world, "socket_position"):
            raise ValueError("world must be a World (it gives socket_position)")
        self.filter = filter
        self.policy = policy
        self.controller = controller if controller is not None else SearchController()
        self.world = world
        self._socket = np.array(world.socket_position, dtype=np.float64)
        # The step kernel's outputs (pbdpomdp.policy._agent_step), reused every step.
        self._b, self._belief_out = np.zeros(4), np.zeros(8)
        self._direction, self._command = np.zeros(3), np.zeros(3)
        self._detail = np.zeros(1, dtype=np.int64)

    def kernels(self) -> tuple | None:
        """The filter's, policy's and controller's kernels when each has one (their ``kernel()`` is not
        None), else None: then :meth:`act` calls their Python methods. The one rule of which agents run
        in a kernel (docs/architecture.md, "The kernel rule")."""
        parts = []
        for component in (self.filter, self.policy, self.controller):
            kernel = getattr(component, "kernel", None)
            part = kernel() if callable(kernel) else None
            if part is None:
                return None
            parts.append(part)
        return tuple(parts)

    @property
    def belief_(self) -> Any:
        """The filter's belief after the last :meth:`act` (built when first asked for)."""
        belief = self.__dict__.get("_belief")
        if belief is None:
            snapshot = self.__dict__.get("_belief_snapshot")
            if snapshot is None:
                raise AttributeError("'SearchAgent' object has no attribute 'belief_' (act() not called yet)")
            filt, out, cache = snapshot
            belief = self._belief = filt.belief_of(out, cache)
        return belief

    def reset(self, prior: Any, rng: np.random.Generator) -> None:
        """Reset the filter to ``prior`` and the policy; ``rng`` is split between them."""
        if not isinstance(rng, np.random.Generator):
            raise ValueError(f"rng must be a np.random.Generator, got {type(rng).__name__}")
        filter_rng, policy_rng = rng.spawn(2)
        self.filter.reset(prior, filter_rng)
        if callable(getattr(self.controller, "reset", None)):
            self.controller.reset()
        if callable(getattr(self.policy, "reset", None)):
            self.policy.reset(policy_rng)
        self._current = np.zeros(3)
        self._last_time: float | None = None
        self.steps_ = 0
        self.__dict__.pop("_belief_snapshot", None)
        self._belief = None

    def _time_step(self, observation: Mapping[str, Any]) -> float | None:
        """dt (s) since the last observation (``config.dt`` without times; None for the first one)."""
        time = observation.get("time")
        if self._last_time is None:
            dt = None if time is not None else self.controller.config.dt
        else:
            dt = float(time) - self._last_time if time is not None else self.controller.config.dt
            if not (dt > 0 and math.isfinite(dt)):
                raise ValueError(f'observation["time"] must increase (finitely) between steps, got dt = {dt!r}')
        if time is not None:
            self._last_time = float(time)
        return dt

    def act(self, observation: Mapping[str, Any]) -> np.ndarray:
        """Update the belief with ``observation`` and return the (3,) velocity command, m/s.

        Uses ``observation["velocity"]`` (m/s), the time step from ``observation["time"]`` (s;
        ``config.dt`` when absent), ``observation["feature"]`` and ``observation["wrench"]``.
        """
        if not hasattr(self, "_current"):
            raise ValueError("call reset(prior, rng) before act()")
        for key in ("velocity", "feature", "wrench"):
            if key not in observation:
                raise ValueError(f"observation has no {key!r} entry")
        velocity = _check_vector(observation["velocity"], 3, 'observation["velocity"]')
        wrench = _check_vector(observation["wrench"], 6, 'observation["wrench"]')
        feature = observation["feature"]
        if not (type(feature) is int and 0 <= feature <= 31):
            feature = _check_feature(int(feature), 'observation["feature"]')
        dt = self._time_step(observation)
        kernels = self.kernels()
        if kernels is None:
            command = self._act_python(velocity, wrench, feature, dt)
        else:
            command = self._act_kernel(kernels, velocity, wrench, feature, dt)
        self.steps_ += 1
        return command

    def _act_kernel(self, kernels: tuple, velocity: np.ndarray, wrench: np.ndarray, feature: int,
                    dt: float | None) -> np.ndarray:
        (filt, noise_per_metre), policy, (cparams, cstate) = kernels
        normal = self.policy._require_rng().standard_normal(3) if policy.normals else _ZERO3
        phase = AS.PHASE_START
        while True:
            status = AS.step(phase, filt, noise_per_metre, velocity, -1.0 if dt is None else dt, feature, wrench,
                             self._socket, policy.kind, policy.params, policy.state, policy.perturbation, normal,
                             policy.gmm or _NO_GMM, cparams, cstate, self._b, self._belief_out, self._current,
                             self._direction, self._command, self._detail)
            if status == AS.DONE:
                break
            phase = self.resume(status, feature)
        self._belief_snapshot = (self.filter, self._belief_out.copy(), self.filter.cache_snapshot())
        self._belief = None
        self.socket_belief_ = self._b.copy()
        self.direction_ = self._direction.copy()
        return self._command.copy()

    def resume(self, status: int, feature: int) -> int:
        """Do in Python what the step kernel returned ``status`` for; the phase to resume it at (also the
        hook of the studies' fused rollout). ValueError for an ERROR."""
        if status == AS.NEED_TABLE:
            self.filter.fill_table(feature)
            return AS.PHASE_UPDATE
        if status == AS.RECOVER:
            self.filter.recover(feature)
            return AS.PHASE_BELIEF
        raise ValueError(AS.MESSAGES[int(self._detail[0])])

    def _act_python(self, velocity: np.ndarray, wrench: np.ndarray, feature: int, dt: float | None) -> np.ndarray:
        """:meth:`act` through the components' public methods (one of them has no kernel)."""
        if dt is not None:
            self.filter.predict(velocity, dt)
        self.filter.update(feature)
        self._belief = belief = self.filter.belief()
        position = belief.map_position - self._socket
        self.socket_belief_ = b = np.array([*position, belief.entropy])
        direction = np.asarray(self.policy.direction(b.copy(), self._current.copy()), dtype=np.float64)
        if direction.shape != (3,) or not np.all(np.isfinite(direction)):
            raise ValueError(f"direction must be a finite (3,) vector, got {direction!r}")
        self.direction_ = direction
        self._current[:] = direction
        return np.asarray(self.controller.command(direction, wrench, feature, position), dtype=np.float64)
