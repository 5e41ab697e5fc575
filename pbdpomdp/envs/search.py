"""The kinematic search world: a plug moved by a commanded Cartesian velocity against a wall and a socket.

The thesis evaluates the search phase in simulation (§4.6): "the search for the socket can be reliably
evaluated in simulation since the physics of the interaction is simple". The plug is its three pin tips
(:data:`pbdpomdp.world.PLUG_TIPS`), the wall and the socket are boxes (Fig. 4.4, right), all in the wall
frame (docs/architecture.md, "Frames, units, encodings"). Each step of Δt = 0.01 s (the 100 Hz of the recordings, §4.3):

* kinematics — the plug centre moves by u Δt for the commanded linear velocity u (its norm clipped to
  ``max_speed``); a move that would put a tip inside a solid is projected back onto the surface it
  would penetrate, axis by axis, so a plug pushed against a face slides along it (the authors'
  simulator; :func:`pbdpomdp.envs._contact.resolve_move`);
* wrench φ = [F, τ] — the environment's force and torque on the plug, tared, with noise and a drifting
  bias (:func:`pbdpomdp.envs._contact.advance`): a hybrid controller holds 3 N along −x on a front face
  (first-order rise on impact), edges push back in proportion to the pushing speed (saturating at a few
  newtons), friction opposes sliding;
* measured velocity ẋ = true displacement / Δt + tracking noise (motion capture, mm/s);
* feature ỹ = h(φ) (:func:`pbdpomdp.world.feature_from_wrench`, evaluated by its kernel twin).

An episode ends (a dm_env termination, discount 0) on the first socket contact (``termination="search"``,
the search phase of §4.6: :meth:`World.socket_contact`) or on connection (``"connect"``:
:meth:`World.is_connected`), and is truncated (discount 1) after ``max_steps``. Reward: 100 on
connection, else 0 (docs/architecture.md). Observations follow its "Contracts"; ``true_position`` is for
evaluation only.

Randomness: every noise term is drawn from the environment's ``np.random.Generator`` (seeded at
construction) in blocks of standard normal variates, so a seed fixes the whole run.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Literal

import dm_env
import numpy as np
from dm_env import specs

from pbdpomdp.kernel_rule import overrides
from pbdpomdp.envs import _contact as C
from pbdpomdp.world import HOLE_RADIUS, PLUG_TIPS, SOCKET_KINDS, Box, World

__all__ = ["SearchConfig", "SearchEnv", "make_search_env", "TERMINATIONS", "OBSERVATION_KEYS",
           "START_REGION", "SUCCESS_REWARD"]

TERMINATIONS = ("search", "connect", "budget")
OBSERVATION_KEYS = ("velocity", "angular_velocity", "wrench", "feature", "true_position", "socket_edge",
                    "connected", "time")
#: The teachers' start region (the prior of §4.3, Fig. 4.2), wall frame, metres.
START_REGION = ((0.40, -0.40, 0.05), (0.50, 0.40, 0.20))
SUCCESS_REWARD = 100.0
_NOISE_BLOCK = 1024  # steps of pre-drawn standard normals
C_MARGIN = 1e-9  # m, how far in front of a face a blocked move stops
_MID = dm_env.StepType.MID


def _triple(value: Any, name: str) -> tuple[float, float, float]:
    array = np.asarray(value, dtype=float)
    if array.shape != (3,) or not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be a finite (3,) vector, got {value!r}")
    return tuple(float(v) for v in array)


@dataclass(frozen=True)
class SearchConfig:
    """Configuration of :class:`SearchEnv` (SI units, wall frame).

    Parameters
    ----------
    socket : {"A", "B", "C"}
        The socket on the wall.
    socket_position : (y, z)
        Socket centre on the wall, m (default the wall centre).
    start : (3,) or None
        Plug centre at reset, m; None draws it uniformly from ``start_region`` at every reset.
    start_region : ((3,), (3,))
        Lower and upper corners of the start region, m (default x ∈ [0.40, 0.50], y ∈ [−0.40, 0.40],
        z ∈ [0.05, 0.20]).
    termination : {"search", "connect", "budget"}
        End the episode on the first socket contact, on connection, or only on the step budget.
    max_steps : int
        Step budget; the episode is truncated after it.
    dt : float
        Step, s (100 Hz).
    max_speed : float
        Commands faster than this (m/s) are scaled down to it.
    hold_force : float
        Normal force held by the hybrid controller on a front face, N.
    force_time_constant : float
        Rise time constant of the contact forces after an impact, s.
    lateral_gain, lateral_max : float
        Edge reaction F = F_max tanh(k s / F_max) for a pushing speed s: k in N/(m/s), F_max in N.
    friction : float
        Coefficient of sliding friction on front faces.
    slip_speed : float
        Regularising speed v_ε of the friction direction, m/s.
    sensor_lever : float
        Distance from the force/torque sensor to the tips along x, m (sets the torques).
    force_noise, torque_noise : float
        White sensor noise standard deviations, N and N m.
    force_bias, torque_bias : float
        Stationary standard deviations of the drifting (tared) bias, N and N m.
    bias_time : float
        Correlation time of the bias drift, s.
    velocity_noise : float
        Tracking noise of the measured velocity, m/s per axis.
    angular_noise : float
        Noise of the measured angular velocity, rad/s per axis.
    workspace : ((3,), (3,))
        Box the plug centre is kept in (``margin`` = 1 nm inside it), m. The default reaches 10 cm
        behind the wall's front plane, so that a plug slid off an edge of the wall drops past it and
        feels the edge's side face; ``((0.0, ...), ...)`` keeps the plug in front of the wall (then the
        wall's edges are felt only as a lost contact).
    """

    socket: Literal["A", "B", "C"] = "A"
    socket_position: tuple[float, float] = (0.0, 0.0)
    start: tuple[float, float, float] | None = (0.45, 0.0, 0.125)
    start_region: tuple[tuple[float, float, float], tuple[float, float, float]] = START_REGION
    termination: Literal["search", "connect", "budget"] = "search"
    max_steps: int = 10_000
    dt: float = 0.01
    max_speed: float = 0.5
    hold_force: float = 3.0
    force_time_constant: float = 0.03
    lateral_gain: float = 300.0
    lateral_max: float = 5.0
    friction: float = 0.2
    slip_speed: float = 0.001
    sensor_lever: float = 0.06
    force_noise: float = 0.05
    torque_noise: float = 0.002
    force_bias: float = 0.1
    torque_bias: float = 0.003
    bias_time: float = 30.0
    velocity_noise: float = 0.002
    angular_noise: float = 0.01
    workspace: tuple[tuple[float, float, float], tuple[float, float, float]] = (
        (-0.1, -0.7, -0.5), (0.8, 0.7, 0.5))
    world: World = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.socket not in SOCKET_KINDS:
            raise ValueError(f"socket must be one of {SOCKET_KINDS}, got {self.socket!r}")
        position = np.asarray(self.socket_position, dtype=float)
        if position.shape != (2,) or not np.all(np.isfinite(position)):
            raise ValueError(f"socket_position must be a finite (y, z) pair, got {self.socket_position!r}")
        set_ = object.__setattr__
        set_(self, "socket_position", (float(position[0]), float(position[1])))
        try:
            world = World.default(self.socket).with_socket_at(*self.socket_position)
        except ValueError as error:
            raise ValueError(f"socket_position {self.socket_position}: {error}") from None
        set_(self, "world", world)
        if self.termination not in TERMINATIONS:
            raise ValueError(f"termination must be one of {TERMINATIONS}, got {self.termination!r}")
        if isinstance(self.max_steps, bool) or not isinstance(self.max_steps, (int, np.integer)) or self.max_steps < 1:
            raise ValueError(f"max_steps must be a positive int, got {self.max_steps!r}")
        set_(self, "max_steps", int(self.max_steps))
        positive = ("dt", "max_speed", "force_time_constant", "lateral_max", "slip_speed", "bias_time")
        non_negative = ("hold_force", "lateral_gain", "friction", "sensor_lever", "force_noise", "torque_noise",
                        "force_bias", "torque_bias", "velocity_noise", "angular_noise")
        for name in positive + non_negative:
            value = getattr(self, name)
            try:
                value = float(value)
            except (TypeError, ValueError):
                raise ValueError(f"{name} must be a number, got {value!r}") from None
            if not math.isfinite(value) or value < 0 or (name in positive and value == 0):
                kind = "positive" if name in positive else "non-negative"
                raise ValueError(f"{name} must be finite and {kind}, got {value!r}")
            set_(self, name, value)
        for name in ("start_region", "workspace"):
            lower, upper = (_triple(corner, name) for corner in getattr(self, name))
            if not all(u > l for l, u in zip(lower, upper)):
                raise ValueError(f"{name} upper corner must exceed the lower one, got {lower} and {upper}")
            set_(self, name, (lower, upper))
        region = Box(*self.start_region)
        if not (np.all(region.lower >= self.workspace[0]) and np.all(region.upper <= self.workspace[1])):
            raise ValueError(f"start_region {self.start_region} must lie inside the workspace {self.workspace}")
        if self.start is not None:
            set_(self, "start", _triple(self.start, "start"))
            check_start(self.start, world, self.workspace)

    def to_json(self) -> dict:
        """JSON-able fields (the world is rebuilt from socket and socket_position)."""
        data = {name: getattr(self, name) for name in self.__dataclass_fields__ if name != "world"}
        for name in ("socket_position", "start"):
            data[name] = None if data[name] is None else list(data[name])
        for name in ("start_region", "workspace"):
            data[name] = [list(corner) for corner in data[name]]
        return data

    @classmethod
    def from_json(cls, data: dict) -> "SearchConfig":
        """Inverse of :meth:`to_json`."""
        data = dict(data)
        for name in ("socket_position", "start"):
            if data.get(name) is not None:
                data[name] = tuple(data[name])
        for name in ("start_region", "workspace"):
            if name in data:
                data[name] = tuple(tuple(corner) for corner in data[name])
        return cls(**data)


def check_start(start: Any, world: World, workspace: tuple) -> np.ndarray:
    """Validated plug start (3,): finite, inside the workspace, no tip inside a solid."""
    array = np.array(_triple(start, "start"))
    if np.any(array < workspace[0]) or np.any(array > workspace[1]):
        raise ValueError(f"start {array.tolist()} is outside the workspace {workspace}")
    if not world.is_free(array):
        raise ValueError(f"start {array.tolist()} puts a plug tip inside a solid")
    return array


class SearchEnv(dm_env.Environment):
    """The kinematic search world as a dm_env environment.

    Parameters
    ----------
    config : SearchConfig, optional
    seed : int, np.random.SeedSequence or np.random.Generator, optional
        Source of every noise term and of random starts (default seed 0).

    Notes
    -----
    ``reset(start=...)`` may override the configured start for one episode. ``step`` after the last
    step of an episode starts a new one (dm_env convention).
    """

    def __init__(self, config: SearchConfig | None = None, *,
                 seed: int | np.random.SeedSequence | np.random.Generator | None = None) -> None:
        if config is None:
            config = SearchConfig()
        if not isinstance(config, SearchConfig):
            raise ValueError(f"config must be a SearchConfig, got {type(config).__name__}")
        self.config = config
        self.world = config.world
        if isinstance(seed, np.random.Generator):
            self._rng = seed
        elif seed is None or isinstance(seed, (int, np.integer, np.random.SeedSequence)):
            self._rng = np.random.default_rng(0 if seed is None else seed)
        else:
            raise ValueError(f"seed must be an int, a SeedSequence or a numpy Generator, got {type(seed).__name__}")
        solids = self.world.solids
        self._lower = np.ascontiguousarray([b.lower for b in solids])
        self._upper = np.ascontiguousarray([b.upper for b in solids])
        self._pieces = self.world.pieces("solids")
        self._tips = np.ascontiguousarray(PLUG_TIPS, dtype=float)
        self._work = np.ascontiguousarray(config.workspace, dtype=float)
        self._holes = np.ascontiguousarray(self.world.holes, dtype=float)
        values = {
            "dt": config.dt, "hold": config.hold_force, "tau": config.force_time_constant,
            "lateral_gain": config.lateral_gain, "lateral_max": config.lateral_max, "friction": config.friction,
            "slip_speed": config.slip_speed, "lever": config.sensor_lever,
            "centroid_z": float(PLUG_TIPS[:, 2].mean()), "band": self.world.contact_distance, "margin": C_MARGIN,
            "force_noise": config.force_noise, "torque_noise": config.torque_noise, "bias_time": config.bias_time,
            "force_bias": config.force_bias, "torque_bias": config.torque_bias,
            "velocity_noise": config.velocity_noise, "angular_noise": config.angular_noise,
            "max_speed": config.max_speed, "face_x": self.world.socket_face_x, "hole_radius": HOLE_RADIUS,
            "depth_tolerance": self.world.contact_distance, "first_socket": 1.0, "reach": self.world.contact_reach,
        }
        self._params = np.array([values[name] for name in C.PARAMETERS], dtype=float)
        self._state = np.zeros(C.N_STATE)
        self._out = np.zeros(C.N_OUT)
        self._noise = np.zeros((0, C.N_NOISE))
        self._row = 0
        self._command = np.zeros(3)
        self._steps = 0
        self._needs_reset = True
        self._last = None

    # -- dm_env API ---------------------------------------------------------------------------
    def reset(self, *, start: np.ndarray | None = None) -> dm_env.TimeStep:
        """Start an episode with the plug at ``start`` (3,) m, else the configured or a random start."""
        cfg = self.config
        if start is None and cfg.start is None:
            lower, upper = np.array(cfg.start_region)
            for _ in range(1000):
                candidate = self._rng.uniform(lower, upper)
                if self.world.is_free(candidate):
                    break
            else:  # pragma: no cover - the default region is free space
                raise ValueError(f"start_region {cfg.start_region} holds no free position")
            position = candidate
        else:
            position = check_start(cfg.start if start is None else start, self.world, cfg.workspace)
        if np.any(np.isin(position[0] + PLUG_TIPS[:, 0], self._upper[:, 0])):
            # A tip exactly on the plane of a front face would slide along it under a raised box (the
            # open-box rule of World.is_free): rest it on the face instead, ``margin`` in front.
            position = position + np.array([C_MARGIN, 0.0, 0.0])
        self._state[:] = 0.0
        self._state[0:3] = position
        self._noise = self._rng.standard_normal((_NOISE_BLOCK, C.N_NOISE))
        self._row = 0
        self._steps = 0
        self._needs_reset = False
        # The first reading: a plug at rest, no contact force (the sensor is tared), just noise.
        noise = self._next_noise()
        out = self._out
        out[0:3] = cfg.force_noise * noise[0:3]
        out[3:6] = cfg.torque_noise * noise[3:6]
        out[6:9] = cfg.velocity_noise * noise[12:15]
        out[9:12] = cfg.angular_noise * noise[15:18]
        code, socket = C.contact_codes(self._state[0:3], self._pieces, self._tips, self.world.contact_distance,
                                       self.world.contact_reach, 1)
        connected = C.connected(self._state[0:3], self._holes, self._tips, self._params[19], HOLE_RADIUS,
                                self.world.contact_distance)
        observation = self._observation(C.wrench_feature(out[0:6]), socket != 0, bool(connected))
        return dm_env.restart(observation)

    def step(self, action: np.ndarray) -> dm_env.TimeStep:
        """Advance by one step with ``action`` = commanded velocity (3,) m/s, or (6,) [linear, angular]."""
        if self._needs_reset:
            return self.reset()
        command = self._command
        if type(action) is np.ndarray and action.dtype == np.float64 and action.shape == (3,):
            array = action  # the controller's command: no conversion
        else:
            try:
                array = np.asarray(action, dtype=float)
            except (TypeError, ValueError):
                raise ValueError(f"action must be a numeric (3,) or (6,) velocity, got {action!r}") from None
        if array.shape == (3,):
            command[:] = array
        elif array.shape == (6,):
            if not np.all(np.isfinite(array[3:])):
                raise ValueError(f"action must be finite, got {array.tolist()}")
            command[:] = array[:3]
        else:
            raise ValueError(f"action must have shape (3,) or (6,), got {array.shape}")
        feature, _, socket, connected = C.advance(self._state, command, self._lower, self._upper, self._pieces,
                                                  self._tips, self._work, self._holes, self._params, self._next_noise(),
                                                  self._out)
        if feature < 0:
            raise ValueError(f"action must be finite, got {array.tolist()}")
        self._steps += 1
        observation = self._observation(feature, socket != 0, bool(connected))
        reward = SUCCESS_REWARD if connected else 0.0
        mode = self.config.termination
        if (mode == "connect" and connected) or (mode == "search" and (socket or connected)):
            self._needs_reset = True
            return dm_env.termination(reward, observation)
        if self._steps >= self.config.max_steps:
            self._needs_reset = True
            return dm_env.truncation(reward, observation)
        return dm_env.TimeStep(_MID, reward, 1.0, observation)  # dm_env.transition(reward, observation)

    def observation_spec(self) -> dict[str, specs.Array]:
        return {
            "velocity": specs.Array((3,), np.float64, "velocity"),
            "angular_velocity": specs.Array((3,), np.float64, "angular_velocity"),
            "wrench": specs.Array((6,), np.float64, "wrench"),
            "feature": specs.BoundedArray((), np.int64, 0, 31, "feature"),
            "true_position": specs.Array((3,), np.float64, "true_position"),
            "socket_edge": specs.Array((), bool, "socket_edge"),
            "connected": specs.Array((), bool, "connected"),
            "time": specs.Array((), np.float64, "time"),
        }

    def action_spec(self) -> specs.BoundedArray:
        limit = self.config.max_speed
        return specs.BoundedArray((3,), np.float64, -limit, limit, "velocity")

    def kernel(self) -> tuple | None:
        """The arguments (state, lower, upper, pieces, tips, work, holes, params, noise, out) of the world's step
        kernel :func:`pbdpomdp.envs._contact.advance` during an episode, for compiled rollout loops; None
        before a reset or for a subclass that redefines :meth:`step` (docs/architecture.md, "The kernel
        rule")."""
        if self._needs_reset or overrides(self, SearchEnv, "step", "_next_noise"):
            return None
        return (self._state, self._lower, self._upper, self._pieces, self._tips, self._work, self._holes, self._params,
                self._noise, self._out)

    # -- inspection ---------------------------------------------------------------------------
    @property
    def steps(self) -> int:
        """Steps taken in the current episode."""
        return self._steps

    @property
    def time(self) -> float:
        """Time since the reset, s."""
        return self._steps * self.config.dt

    # -- internals ----------------------------------------------------------------------------
    def _next_noise(self) -> np.ndarray:
        self._refill_noise()
        row = self._noise[self._row]
        self._row += 1
        return row

    def _refill_noise(self) -> None:
        """Draw the next block of standard normals once the current one is used up (also the hook of
        compiled rollout loops, which read the rows themselves)."""
        if self._row >= len(self._noise):
            self._noise = self._rng.standard_normal((_NOISE_BLOCK, C.N_NOISE))
            self._row = 0

    def _observation(self, feature: int, socket_edge: bool, connected: bool) -> dict[str, Any]:
        out = self._out.copy()  # one copy, split into disjoint views: nothing aliases the env's state
        return {
            "velocity": out[6:9],
            "angular_velocity": out[9:12],
            "wrench": out[0:6],
            "feature": int(feature),
            "true_position": self._state[0:3].copy(),
            "socket_edge": bool(socket_edge),
            "connected": bool(connected),
            "time": self._steps * self.config.dt,
        }


def make_search_env(*, seed: int | np.random.SeedSequence | np.random.Generator | None = None,
                    config: SearchConfig | None = None, **fields: Any) -> SearchEnv:
    """``registry.make("search", ...)``: a :class:`SearchEnv` from a config or from :class:`SearchConfig` fields.

    Unknown field names raise ValueError listing the known ones.
    """
    if config is not None and fields:
        raise ValueError(f"give either config or SearchConfig fields, not both (got {sorted(fields)})")
    if config is None:
        known = [f for f in SearchConfig.__dataclass_fields__ if f != "world"]
        unknown = sorted(set(fields) - set(known))
        if unknown:
            raise ValueError(f"unknown search-world option(s) {unknown}; known: {known}")
        config = SearchConfig(**fields)
    return SearchEnv(config, seed=seed)
