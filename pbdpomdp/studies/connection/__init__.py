r"""The connection phase on the robot (§4.5.1, §4.6.5, Fig. 4.23-4.26): from the socket's edge into the holes.

Set-up (Fig. 4.24). The KUKA LWR4 (:mod:`pbdpomdp.envs.kuka`, ``"kuka-socket"``, ``termination="connect"``)
holds the plug just in front of the wall, to the right of the socket (−y, as the teacher sees it):
by default 6 mm from the wall and 7.5 cm right of the socket's centre, so the plug's +y pin is
2.25 cm from socket A's side. The point-mass filter's prior is a box narrow in x and y around the
true start (±4 mm, ±1 cm) and spread uniformly along z over the sockets' height (z ∈ [−6, 6] cm
about the socket's centre), on a 5 mm grid around the socket. The same start serves sockets A, B
and C; the policies were learned on socket-A demonstrations only (the kinematic teachers' protocol,
:func:`pbdpomdp.studies.common.search.learned_policies`).

The plug's pins have domed ends (``pin_tip="round"``, :class:`~pbdpomdp.envs.kuka.ModelConfig`), as
the round pins of real mains plugs do, in holes with the same 0.5 mm clearance: pressed at 3 N with
each tip within the 2.5 mm hole radius of its hole's axis, the domes rest on the rims and the rims'
slope slides them onto the axes and in (with the flat ends of the earlier version the pins had to be
within ~0.6 mm, which a belief 1-4 mm off at the holes almost never gave: the plug slid over them).
Why GMM and Q-EM stay the kinematic ones (a choice, argued): the thesis learned π_θ1 from the
teachers' whole demonstrations on socket A, from the start region to connection, not from trials
started beside the socket; the kinematic protocol is that data. Its connection criterion — every tip
within the hole radius at the face — is now what the robot's domed pins physically capture, so the
policies' final approach and the robot's physics agree. Learning them instead from the hand-held
teachers' trials of this study would train them on the very start they are tested from (and the
hand-held teachers connect on socket A in 9 of 10 trials only since the changes of this version).
The Spiral is the connection phase's (:func:`connection_spiral`, 3 mm pitch on the face).

Measures (§4.6.5). The distance the true plug travels from the first contact with the socket
(``observation["socket_edge"]`` first true) until connection, ``d = Σ_t ‖x_{t+1} − x_t‖``; the
success rate within the time limit. The table's medians are those of the connected runs; the
findings compare every run, the distance of one that did not connect being right-censored at what it
travelled (it would have needed more). 25 searches per policy (GMM, Q-EM, Greedy,
Spiral) and socket; the simulated teachers' trials from the same start and prior on the hand-held
plug form the "human" column (Fig. 4.25, by group: A started with socket A, B with socket B). The
teachers are told that they start beside the socket (``teacher_beside_socket``) and feel edges as a
person does (:class:`~pbdpomdp.envs.kuka.features.FeltFeature`: not the one-sample jolt of the plug's
inertia, not the drag along an edge they push against as a second edge).
A simulation that goes unstable (``env.failed``) is marked failed, left out of every result and
counted in the report.

The package: :mod:`.settings` (the study's names, :class:`ConnectionSettings` and its choices,
:class:`Config`), :mod:`.rollouts` (the control loop of one search or teacher's trial), :mod:`.wrench`
(π_θ2), :mod:`.results` (:class:`ConnectionResults`), :mod:`.claims` (the findings tested),
:mod:`.figures`, :mod:`.policies` (learning, caching, the connection Spiral); here the study's tasks
and :func:`run`. What it builds on from the library's layers: the filter's world
(:class:`~pbdpomdp.pin_world.PinWorld`), its entropy (``registry.make("pmf-coarse")``,
:class:`~pbdpomdp.estimation.coarse.CoarseEntropyFilter`), the robot's angular command
(:class:`~pbdpomdp.envs.kuka.orientation.OrientationHold`) and the teachers' felt contact
(:class:`~pbdpomdp.envs.kuka.features.FeltFeature`).
"""
from __future__ import annotations

import logging
import math
import time
from typing import Any

import numpy as np

from pbdpomdp.studies.connection.claims import findings
from pbdpomdp.studies.connection.figures import figure_makers, socket_trajectories
from pbdpomdp.studies.connection.policies import _policy_files, cached_policies, connection_spiral, policies_for
from pbdpomdp.studies.connection.results import ConnectionResults, connected_distances
from pbdpomdp.studies.connection.rollouts import _inserting, _Track, robot_rollout, teacher_rollout
from pbdpomdp.studies.connection.settings import HUMAN, POLICIES, SOCKETS, STUDY, Config, ConnectionSettings
from pbdpomdp.studies.connection.wrench import learn_pi_theta2, wrench_demonstrations
from pbdpomdp.studies.common.runner import Runner, Task
from pbdpomdp.world import World

__all__ = ["Config", "ConnectionSettings", "ConnectionResults", "run", "robot_rollout", "teacher_rollout",
           "findings", "policies_for", "cached_policies", "connection_spiral", "SOCKETS", "POLICIES", "HUMAN"]

log = logging.getLogger(__name__)

TITLE = "Connection phase on the KUKA LWR4 (§4.6.5)"


# -- the study ------------------------------------------------------------------------------------------------
def teacher_tasks(config: Config) -> list[Task]:
    """One task per (socket, teacher, trial), keyed (study, socket, "Human", "tTT-KK")."""
    return [Task((STUDY, socket, HUMAN, f"t{teacher:02d}-{trial + 1:02d}"), teacher_rollout,
                 {"teacher": teacher, "trial": trial, "socket": socket, "settings": config.connection,
                  "record": socket == "A"})
            for socket in config.sockets for teacher in config.teachers for trial in range(config.teacher_trials)]


def robot_tasks(config: Config, policies: dict[str, Any], wrench_policy: Any) -> list[Task]:
    """One task per (socket, policy, run), keyed (study, socket, policy, index); the Spiral is the
    connection phase's (:func:`connection_spiral`)."""
    return [Task((STUDY, socket, name, f"{index:04d}"), robot_rollout,
                 {"socket": socket, "wrench_policy": wrench_policy, "settings": config.connection,
                  "policy": connection_spiral(socket, config.connection) if name == "Spiral" else policy})
            for socket in config.sockets for name, policy in policies.items() for index in range(config.runs)]


def _run_with_offset(runner: Runner, tasks: list[Task], seed: int, offset: int, total: int) -> dict:
    """``runner.run`` with its progress reported as part of ``total`` tasks, after ``offset`` done."""
    progress = runner.progress
    if progress is not None:
        runner.progress = lambda done, _n: progress(offset + done, total)
    try:
        return runner.run(tasks, seed)
    finally:
        runner.progress = progress


def _group(results: dict, order: list[str]) -> tuple[dict, dict]:
    """({socket: {name: [valid results]}}, {socket: {name: unstable count}}) in ``order`` of names."""
    grouped: dict[str, dict[str, list[dict]]] = {}
    unstable: dict[str, dict[str, int]] = {}
    for key, result in results.items():
        _, socket, name, _index = key
        grouped.setdefault(socket, {n: [] for n in order})
        unstable.setdefault(socket, {n: 0 for n in order})
        if result["failed"]:
            unstable[socket][name] += 1
            log.warning("connection: %s unstable (%s), left out", "/".join(key), result.get("failure"))
        else:
            grouped[socket][name].append(result)
    return grouped, unstable


def run(config: Config, runner: Runner | None = None, learned: dict[str, Any] | None = None) -> ConnectionResults:
    """Run the connection study.

    Parameters
    ----------
    config : Config
    runner : Runner, optional
        Where the rollouts run (default: this process, no store).
    learned : dict, optional
        Policies to use instead of learning: "GMM" and "Q-EM" (belief policies), and optionally
        "wrench" (a WrenchPolicy for the insertion) to skip learning π_θ2 from the teachers' trials.
    """
    if not isinstance(config, Config):
        raise ValueError(f"config must be a connection Config, got {type(config).__name__}")
    runner = runner or Runner()
    runner.open_store(STUDY, config.to_json())
    clock = [time.perf_counter()]

    def lap() -> float:
        clock.append(time.perf_counter())
        return round(clock[-1] - clock[-2], 2)

    timings = {}
    cache = None if runner.store is None else runner.store.parent / "policies"
    policies = policies_for(config, learned, n_jobs=runner.workers if runner.scheduler is None else 1, cache=cache)
    timings["policies"] = lap()
    humans = teacher_tasks(config)
    total = len(humans) + len(config.sockets) * len(policies) * config.runs
    human_results = _run_with_offset(runner, humans, config.seed, 0, total)
    timings["teachers"] = lap()
    wrench_policy = (learned or {}).get("wrench")
    if wrench_policy is None:
        socket_a = [r for k, r in human_results.items() if k[1] == "A" and not r["failed"]]
        wrench_policy = learn_pi_theta2(socket_a, config.connection, config.seed) if socket_a else None
    timings["pi_theta2"] = lap()
    robot_results = _run_with_offset(runner, robot_tasks(config, policies, wrench_policy), config.seed,
                                     len(humans), total)
    timings["robot"] = lap()
    log.info("connection study timings (s): %s", timings)
    order = ([HUMAN] if humans else []) + list(policies)
    grouped, unstable = _group({**human_results, **robot_results}, order)
    grouped = {s: grouped[s] for s in config.sockets if s in grouped}
    extra = {"unstable": unstable, "timings_s": timings,
             "wrench_policy": None if wrench_policy is None else dict(getattr(wrench_policy, "metadata", {}))}
    sections = [("Set-up", _setup_text(config, wrench_policy)),
                ("Run time", "Wall-clock seconds (this run; resumed rollouts cost nothing): " + ", ".join(
                    f"{k} {v:g}" for k, v in timings.items()))]
    return ConnectionResults(STUDY, TITLE, config, grouped, findings(grouped),
                             sections=sections, figure_makers=figure_makers(grouped, config.connection), extra=extra)


def _setup_text(config: Config, wrench_policy: Any) -> str:
    s = config.connection
    world = World.default("A")
    prior = s.prior(world)
    meta = getattr(wrench_policy, "metadata", {}) if wrench_policy is not None else {}
    rotation = (f"π_θ2 learned from {meta.get('n_samples', '?')} contact samples of the teachers' socket-A trials "
                f"({meta.get('n_components', '?')} Gaussians)" if wrench_policy is not None
                else "no wrench policy (too few teachers' contact samples): the orientation is held throughout")
    if s.orientation == "held":
        rotation += "; orientation 'held': R_r = I throughout, π_θ2 not used"
    elif wrench_policy is not None:
        bound = ("unbounded" if s.orientation == "unbounded"
                 else f"its reference tilt within {math.degrees(s.max_tilt):g}°")
        rotation += (f", acting while the plug presses within {s.insertion_radius * 1000:g} mm of the believed holes "
                     f"(orientation {s.orientation!r}: {bound})")
    return (f"Start {np.round(s.start(world), 4).tolist()} m (wall frame, socket at the centre); prior box "
            f"{np.round(prior.lower, 4).tolist()} .. {np.round(prior.upper, 4).tolist()} m on a "
            f"{s.grid_resolution * 1000:g} mm grid; "
            f"speed {s.controller.min_speed * 100:g}-{s.controller.max_speed * 100:g} cm/s; "
            f"{config.runs} searches per policy and socket within {s.time_limit:g} s; "
            f"{config.teacher_trials} trial(s) per teacher ({len(config.teachers)} teachers) and socket within "
            f"{s.teacher_time_limit:g} s on the hand-held plug; physics step {s.physics_timestep * 1000:g} ms. "
            f"Insertion: {rotation}.")
