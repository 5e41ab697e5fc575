r"""One rollout of the connection study: a robot search (:func:`robot_rollout`) or a simulated teacher's trial
(:func:`teacher_rollout`), top-level functions so that the runner can send them to worker processes.

Control (§4.5, Fig. 4.12). Each 10 ms control step the :class:`~pbdpomdp.policy.control.SearchAgent`
updates the belief with the measured velocity and h(φ) and turns the policy's direction into a
linear velocity (direction-favouring expectation Eq. 4.5.2-4.5.3, force modulation Eq. 4.5.4, speed
law Eq. 4.5.5, hybrid 3 N along −x); the robot's 1 kHz impedance loop (Eq. 4.5.6) runs inside the
environment. The angular command (:class:`~pbdpomdp.envs.kuka.orientation.OrientationHold`): during
the search the reference orientation R_r = I is held, ω = −k_R · angleaxis(R̂_r); where the pins are
engaged or about to be (:func:`_inserting`) ω is sampled from the wrench policy

    ω ~ π_θ2(ω | φ)                                 (§4.5.1; GMR of a GMM over [ω, φ], §4.4),

the reference's tilt bounded by ``ConnectionSettings.max_tilt`` (``orientation``: "pi_theta2", the
study's; "held": R_r = I throughout; "unbounded": π_θ2 without the bound), and restored toward I by
the hold as soon as π_θ2 stops. π_θ2 is learned by
:func:`~pbdpomdp.policy.learn.learn_wrench_policy` from the simulated teachers' trials on socket A
recorded on the robot's sensor (``"handheld-socket"``: the teachers hold the same plug and F/T
sensor, §4.6.5), who feel contact through :class:`~pbdpomdp.envs.kuka.features.FeltFeature`.
"""
from __future__ import annotations

import numpy as np

from pbdpomdp.studies.connection.settings import _CONTROL_DT, ConnectionSettings
from pbdpomdp.world import ContactFeature, World

#: Kept per recorded sample of a teacher's trial for π_θ2: time, velocity (3), ω (3), φ (6), feature.
_SAMPLE_WIDTH = 14


# -- one rollout -------------------------------------------------------------------------------
class _Track:
    """Distance since the first socket contact, the strided path and the end state of a rollout."""

    def __init__(self, observation: dict, stride: int) -> None:
        self.last = np.array(observation["true_position"], dtype=float)
        self.path = [self.last.tolist()]
        self.stride = stride
        self.steps = 0
        self.distance = 0.0
        self.edge_time = 0.0 if observation["socket_edge"] else None
        self.edge_position = self.last.tolist() if observation["socket_edge"] else None
        self.stalled = False
        self._anchor = (float(observation["time"]), self.last.copy())

    def update(self, observation: dict) -> None:
        position = np.asarray(observation["true_position"], dtype=float)
        self.steps += 1
        if self.edge_time is not None:
            self.distance += float(np.linalg.norm(position - self.last))
        elif observation["socket_edge"]:
            self.edge_time = float(observation["time"])
            self.edge_position = position.tolist()
        self.last = position
        if self.steps % self.stride == 0:
            self.path.append(position.tolist())

    def stall(self, observation: dict, after: float, duration: float, distance: float) -> bool:
        """Whether the plug has stayed within ``distance`` m of where it was ``duration`` s ago (time > after)."""
        time = float(observation["time"])
        if time <= after:
            self._anchor = (time, self.last.copy())
            return False
        if float(np.linalg.norm(self.last - self._anchor[1])) > distance:
            self._anchor = (time, self.last.copy())
            return False
        self.stalled = time - self._anchor[0] >= duration
        return self.stalled

    def result(self, env, observation: dict) -> dict:
        self.path.append(self.last.tolist())
        connected = bool(observation["connected"]) and not env.failed
        return {
            "distance": self.distance if self.edge_time is not None else None,
            "connected": connected,
            "success": connected,
            "edge": self.edge_time is not None,
            "edge_time": self.edge_time,
            "edge_position": self.edge_position,
            "time": float(observation["time"]),
            "stalled": self.stalled and not connected,
            "steps": self.steps,
            "failed": bool(env.failed),
            "failure": env.failure_reason,
            "path": [[round(v, 5) for v in p] for p in self.path],
        }


def _inserting(settings: ConnectionSettings, world: World, socket_belief: np.ndarray, feature: int) -> bool:
    """π_θ2's engagement rule: the plug presses on a surface (h(φ) has the surface bit) while the most
    likely position (``socket_belief``, socket frame) is at the hole face or in the holes' mouth
    (x ≥ face − 5 mm) within ``settings.insertion_radius`` (y, z) of the holes' centre.

    Why this rule, from what the robot knows. The thesis runs π_θ2 only "when the plug is within the
    socket's hole" (§4.5, §4.5.1), to avoid jamming during the insertion (§4.4); the authors' robot
    code switched to its insertion on the belief's mode within 5 mm (y, z) of the socket at low
    entropy. With the study's default radius, the hole radius (2.5 mm), a believed plug centre within
    it puts every believed tip within the hole radius of its hole's axis: pressed there the domed
    pins rest on the rims and slide in (``pin_tip="round"``), or are in already — the pins engaged or
    about to be, and the finest distance the 2 mm grid resolves (its four central cells). Elsewhere
    the orientation only matters for the edges the plug climbs, and there it is held.
    """
    if not int(feature) & ContactFeature.SURFACE:
        return False
    face = world.socket_face_x - world.socket_position[0]
    return bool(np.hypot(socket_belief[1], socket_belief[2]) <= settings.insertion_radius
                and socket_belief[0] >= face - 0.005)


def _orientation(settings: ConnectionSettings, wrench_policy, rng: np.random.Generator):
    """The rollout's :class:`~pbdpomdp.envs.kuka.orientation.OrientationHold` for ``settings.orientation``."""
    from pbdpomdp.envs.kuka.orientation import OrientationHold

    policy = None if settings.orientation == "held" else wrench_policy
    bound = None if settings.orientation == "unbounded" else settings.max_tilt
    return OrientationHold(settings.rotation_gain, policy, rng, dt=_CONTROL_DT, max_tilt=bound)


def robot_rollout(params: dict, rng: np.random.Generator) -> dict:
    """One robot search: ``params`` holds "socket", "settings", "policy" and "wrench_policy" (or None).

    Returns a JSON-able dict: distance (from the first socket contact, m; NaN if never touched),
    connected, edge, times, failed (the simulation went unstable) and the strided true path.
    """
    from pbdpomdp.envs import registry as env_registry
    from pbdpomdp.envs.kuka.orientation import tilt_angle
    from pbdpomdp.policy.control import SearchAgent

    settings: ConnectionSettings = params["settings"]
    world = World.default(params["socket"])
    env_rng, agent_rng, omega_rng = rng.spawn(3)
    env = env_registry.make("kuka-socket", socket=params["socket"], start=settings.start(world), termination="connect",
                   seed=env_rng, time_limit=settings.time_limit, model_config=settings.model_config())
    filt = settings.filter(world)
    agent = SearchAgent(filt, params["policy"], settings.search_controller(), world)
    agent.reset(settings.prior(world), agent_rng)
    hold = _orientation(settings, params.get("wrench_policy"), omega_rng)
    step = env.reset()
    track = _Track(step.observation, settings.path_stride)
    press = np.array([-settings.controller.max_speed, 0.0, 0.0])
    reference = env.physics.loop.reference_rotation_  # the robot's own reference R_r (a live view)
    max_tilt = 0.0
    while not step.last():
        observation = step.observation
        linear = agent.act(observation)
        if observation["time"] < settings.settle_time:
            linear = press
        inserting = _inserting(settings, world, agent.socket_belief_, observation["feature"])
        hold.sync(reference)
        step = env.step(np.concatenate([linear, hold.omega(inserting, observation["wrench"])]))
        track.update(step.observation)
        max_tilt = max(max_tilt, tilt_angle(env.physics.plug_rotation()))
        if track.stall(step.observation, settings.settle_time, settings.stall_time, settings.stall_distance):
            break
    out = track.result(env, step.observation)
    out["insertion_steps"] = hold.insertion_steps
    out["max_tilt"] = round(max_tilt, 6)  # rad: the plug's largest angle from the nominal R = I
    out["final_belief"] = [float(v) for v in agent.belief_.as_vector()] if track.steps else None
    out["recoveries"] = int(getattr(filt, "recoveries_", 0))
    return out


def teacher_rollout(params: dict, rng: np.random.Generator) -> dict:
    """One simulated teacher's trial on the hand-held plug (robot's sensor), same start and prior.

    ``params``: "teacher" (int), "trial" (int, 0-based: practice), "socket", "settings", "record"
    (bool: keep the contact samples for π_θ2 as "samples", rows of time, velocity, ω, φ, feature).
    """
    from pbdpomdp.envs import registry as env_registry
    from pbdpomdp.envs.kuka.features import FeltFeature
    from pbdpomdp.envs.teachers import GROUPS, make_teacher

    settings: ConnectionSettings = params["settings"]
    world = World.default(params["socket"])
    env_rng, teacher_rng = rng.spawn(2)
    env = env_registry.make("handheld-socket", socket=params["socket"], start=settings.start(world), termination="connect",
                   seed=env_rng, time_limit=settings.teacher_time_limit, model_config=settings.model_config())
    teacher = make_teacher(int(params["teacher"]))
    teacher.reset(env.world, teacher_rng, trial=int(params["trial"]), prior=settings.prior(world), dt=_CONTROL_DT,
                  beside_socket=settings.teacher_beside_socket)
    felt = FeltFeature(settings.edge_persistence, settings.felt_friction)
    step = env.reset()
    track = _Track(step.observation, settings.path_stride)
    record = bool(params.get("record"))
    samples, contact_index = [], 0
    while not step.last():
        if record:
            contact_index = _keep_sample(step.observation, samples, contact_index, settings.wrench_stride)
        step = env.step(teacher.act(felt(step.observation)))
        track.update(step.observation)
        if track.stall(step.observation, 0.0, settings.stall_time, settings.stall_distance):
            break
    if record:
        _keep_sample(step.observation, samples, contact_index, settings.wrench_stride)
    out = track.result(env, step.observation)
    out.update(teacher=int(params["teacher"]), trial=int(params["trial"]) + 1,
               group="A" if int(params["teacher"]) in GROUPS["A"] else "B", strategy=teacher.profile.strategy)
    if record:
        out["samples"] = samples
    return out


def _keep_sample(observation: dict, samples: list, index: int, stride: int) -> int:
    """Append every ``stride``-th sample in contact (‖F‖ >= 1 N) to ``samples``; the new contact count."""
    wrench = np.asarray(observation["wrench"], dtype=float)
    if np.linalg.norm(wrench[:3]) < 1.0:
        return index
    if index % stride == 0:
        row = [float(observation["time"]), *np.asarray(observation["velocity"], dtype=float),
               *np.asarray(observation["angular_velocity"], dtype=float), *wrench, int(observation["feature"])]
        samples.append([float(f"{v:.6g}") for v in row])
    return index + 1
