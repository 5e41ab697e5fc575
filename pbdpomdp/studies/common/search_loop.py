"""The compiled loop of :func:`pbdpomdp.studies.common.search.search_rollout`: agent step + world step, many steps
per call.

:func:`steps` composes the agent's step kernel (:func:`pbdpomdp.policy._agent_step.step`, itself the
filter's, the policy's and the controller's kernels) and the search world's
(:func:`pbdpomdp.envs._contact.advance`) with the rollout's bookkeeping (distance, path, first contact,
recording). It re-implements none of them: it is the Python loop of ``search_rollout`` (``env.step``
of ``agent.act``) compiled, so results depend only on the code, the seed and the configuration.
:func:`run` takes it when :meth:`SearchAgent.kernels` and :meth:`SearchEnv.kernel` are not None (the
kernel rule); it returns to Python for what needs Python — a new block of the world's noise, or what
the agent's step asks for (:meth:`SearchAgent.resume`) — and resumes.

Scalars: ``ist`` (N_IST,) int64 (``I_*``) and ``fs`` (N_FS,) float64 (``F_*``). Units: m, s, N.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit

from pbdpomdp.envs import _contact as C
from pbdpomdp.envs.search import SearchEnv
from pbdpomdp.policy import _agent_step as AS
from pbdpomdp.policy.control import _NO_GMM, _ZERO3, SearchAgent

__all__ = ["run"]

ENDED, NEED_NOISE, BAD_ACTION, BAD_OBSERVATION = 10, 11, 12, 13
(I_PHASE, I_ROW, I_ENV_STEPS, I_STEPS, I_NORMAL, I_PATH, I_FIRST_CONTACT, I_SOCKET, I_FEATURE, I_HAS_TIME,
 I_MAX_STEPS, I_PATH_STRIDE, I_RECORD, I_DRAWS, I_ON_SOCKET, N_IST) = range(16)
F_DISTANCE, F_LX, F_LY, F_LZ, F_FCX, F_FCY, F_FCZ, F_LAST_TIME, F_DT, F_ENV_DT, N_FS = range(11)
#: ``recording`` columns: time (s), velocity (3, m/s), angular velocity (3, rad/s), wrench (6, N and N m),
#: feature, true position (3, m).
REC_TIME, REC_VELOCITY, REC_ANGULAR, REC_WRENCH, REC_FEATURE, REC_POSITION, N_REC = 0, 1, 4, 7, 13, 14, 17
STREAMS = {"time": REC_TIME, "velocity": slice(REC_VELOCITY, REC_VELOCITY + 3),
           "angular_velocity": slice(REC_ANGULAR, REC_ANGULAR + 3), "wrench": slice(REC_WRENCH, REC_WRENCH + 6),
           "feature": REC_FEATURE, "true_position": slice(REC_POSITION, REC_POSITION + 3)}
_SURFACE = 1


@njit(cache=True)
def _record(world_state, out, ist, fs, recording):
    row = recording[ist[I_STEPS]]
    row[REC_TIME] = ist[I_ENV_STEPS] * fs[F_ENV_DT]
    for a in range(3):
        row[REC_VELOCITY + a] = out[6 + a]
        row[REC_ANGULAR + a] = out[9 + a]
        row[REC_POSITION + a] = world_state[a]
    for a in range(6):
        row[REC_WRENCH + a] = out[a]
    row[REC_FEATURE] = ist[I_FEATURE]


@njit(cache=True)
def steps(agent, world, ist, fs, path, recording):
    """Run rollout steps from ``ist[I_PHASE]`` until the episode ends (ENDED) or Python is needed
    (NEED_NOISE, BAD_ACTION, or an agent status of :mod:`pbdpomdp.policy._agent_step`).

    ``agent`` = (filt, q, socket, kind, pparams, pstate, perturbation, normals (N, 3), gmm, cparams,
    cstate, b, belief, current, direction, command, detail), the arguments of the agent's step kernel
    (``normals``: the policy's pre-drawn standard normals, row ``ist[I_NORMAL]``); ``world`` = (state,
    lower, upper, pieces, tips, work, holes, params, noise (R, 18), out) of :func:`pbdpomdp.envs._contact.advance`
    (noise row ``ist[I_ROW]``); ``path`` (P, 3) m every ``ist[I_PATH_STRIDE]``-th position;
    ``recording`` (S, N_REC) the observations (when ``ist[I_RECORD]``).
    """
    (filt, q, socket, kind, pparams, pstate, perturbation, normals, gmm, cparams, cstate, b, belief, current,
     direction, command, detail) = agent
    state, lower, upper, pieces, tips, work, holes, params, noise, out = world
    while True:
        phase = ist[I_PHASE]
        if phase == AS.PHASE_START:
            for a in range(9):
                if not math.isfinite(out[a]):
                    return BAD_OBSERVATION
            if ist[I_ROW] >= noise.shape[0]:
                return NEED_NOISE
            if ist[I_RECORD]:
                _record(state, out, ist, fs, recording)
            time = ist[I_ENV_STEPS] * fs[F_ENV_DT]  # the observation's time, as SearchEnv gives it
            fs[F_DT] = time - fs[F_LAST_TIME] if ist[I_HAS_TIME] else -1.0
            fs[F_LAST_TIME] = time
            ist[I_HAS_TIME] = 1
        normal = normals[ist[I_NORMAL]] if ist[I_DRAWS] else normals[0]
        status = AS.step(phase, filt, q, out[6:9], fs[F_DT], ist[I_FEATURE], out[0:6], socket, kind, pparams, pstate,
                         perturbation, normal, gmm, cparams, cstate, b, belief, current, direction, command, detail)
        if status != AS.DONE:
            return status
        ist[I_PHASE] = AS.PHASE_START
        if ist[I_DRAWS]:
            ist[I_NORMAL] += 1
        feature, _, socket_hit, connected = C.advance(state, command, lower, upper, pieces, tips, work, holes,
                                                      params, noise[ist[I_ROW]], out)
        if feature < 0:
            return BAD_ACTION
        ist[I_ROW] += 1
        ist[I_ENV_STEPS] += 1
        ist[I_FEATURE] = feature
        ist[I_SOCKET] = 1 if socket_hit != 0 else 0
        ist[I_STEPS] += 1
        x, y, z = state[0], state[1], state[2]
        dx, dy, dz = x - fs[F_LX], y - fs[F_LY], z - fs[F_LZ]
        fs[F_DISTANCE] += math.sqrt(dx * dx + dy * dy + dz * dz)
        fs[F_LX], fs[F_LY], fs[F_LZ] = x, y, z
        if ist[I_FIRST_CONTACT] == 0 and feature & _SURFACE:
            fs[F_FCX], fs[F_FCY], fs[F_FCZ] = x, y, z
            ist[I_FIRST_CONTACT] = 1
        if ist[I_STEPS] % ist[I_PATH_STRIDE] == 0:
            n = ist[I_PATH]
            path[n, 0], path[n, 1], path[n, 2] = x, y, z
            ist[I_PATH] = n + 1
        if (socket_hit != 0 and ist[I_ON_SOCKET]) or connected != 0 or ist[I_ENV_STEPS] >= ist[I_MAX_STEPS]:
            if ist[I_RECORD]:
                _record(state, out, ist, fs, recording)
            return ENDED


class _Rollout:
    """The loop's arguments for one rollout, and their exchange with the Python objects."""

    def __init__(self, env: SearchEnv, agent: SearchAgent, kernels: tuple, first: Any, path_stride: int,
                 record: bool) -> None:
        self.env, self.agent = env, agent
        (filt, q), policy, (cparams, cstate) = kernels
        remaining = env.config.max_steps - env.steps
        self.policy_kernel = policy
        if policy.normals:
            # One standard normal triple per step, drawn ahead; the generator is wound back to the draws
            # used at the end (a block of n triples is the same variates as n draws of 3).
            rng = agent.policy._require_rng()
            self.rng_state = rng.bit_generator.state
            normals = rng.standard_normal((remaining + 1, 3))
        else:
            normals = _ZERO3[None, :]
        self.agent_args = (filt, q, agent._socket, policy.kind, policy.params, policy.state, policy.perturbation,
                           normals, policy.gmm or _NO_GMM, cparams, cstate, agent._b, agent._belief_out,
                           agent._current, agent._direction, agent._command, agent._detail)
        position = first.observation["true_position"]
        self.path = np.zeros((remaining // path_stride + 2, 3))
        self.path[0] = position
        self.recording = np.zeros((remaining + 1 if record else 0, N_REC))
        ist, fs = np.zeros(N_IST, dtype=np.int64), np.zeros(N_FS)
        fs[F_LX:F_LZ + 1] = position
        fs[F_ENV_DT] = env.config.dt
        ist[I_PHASE] = AS.PHASE_START
        ist[I_ROW], ist[I_ENV_STEPS] = env._row, env.steps
        ist[I_PATH] = 1
        ist[I_FEATURE] = int(first.observation["feature"])
        ist[I_SOCKET] = int(bool(first.observation["socket_edge"]))
        ist[I_HAS_TIME] = agent._last_time is not None
        fs[F_LAST_TIME] = agent._last_time or 0.0
        ist[I_MAX_STEPS], ist[I_PATH_STRIDE], ist[I_RECORD] = env.config.max_steps, path_stride, record
        ist[I_DRAWS] = policy.normals
        ist[I_ON_SOCKET] = env.config.termination == "search"  # else it ends on a connection only
        self.ist, self.fs = ist, fs

    def run(self) -> None:
        env, agent, ist = self.env, self.agent, self.ist
        while True:
            status = steps(self.agent_args, env.kernel(), ist, self.fs, self.path, self.recording)
            if status == ENDED:
                break
            if status == NEED_NOISE:
                env._row = int(ist[I_ROW])
                env._refill_noise()
                ist[I_ROW] = env._row
            elif status == BAD_ACTION:
                raise ValueError(f"action must be finite, got {agent._command.tolist()}")
            elif status == BAD_OBSERVATION:
                raise ValueError('observation["velocity"] and observation["wrench"] must be finite vectors')
            else:
                ist[I_PHASE] = agent.resume(status, int(ist[I_FEATURE]))
        self._finish()

    def _finish(self) -> None:
        """The objects as the Python loop leaves them after its last step."""
        env, agent, ist = self.env, self.agent, self.ist
        env._steps, env._row, env._needs_reset = int(ist[I_ENV_STEPS]), int(ist[I_ROW]), True
        agent.steps_ += int(ist[I_STEPS])
        agent._last_time = float(self.fs[F_LAST_TIME])
        agent._belief_snapshot = (agent.filter, agent._belief_out.copy(), agent.filter.cache_snapshot())
        agent._belief = None
        agent.socket_belief_ = agent._b.copy()
        agent.direction_ = agent._direction.copy()
        if self.policy_kernel.normals:
            rng = agent.policy._require_rng()
            rng.bit_generator.state = self.rng_state
            rng.standard_normal((int(ist[I_NORMAL]), 3))

    def result(self, record: tuple[str, ...] | None) -> dict:
        """search_rollout's JSON-able result (and the ``record`` streams of the observations)."""
        ist = self.ist
        count = int(ist[I_STEPS])
        last = [float(v) for v in self.env._state[0:3]]
        path = self.path[:int(ist[I_PATH])].tolist()
        path.append(last)
        success = bool(ist[I_SOCKET])
        first_contact = ([float(v) for v in self.fs[F_FCX:F_FCZ + 1]] if ist[I_FIRST_CONTACT]
                         else (last if success else None))
        extra = {}
        if record is not None:
            rows = self.recording[:count + 1]
            extra["recording"] = {name: rows[:, STREAMS[name]].copy() for name in record}
        belief = self.agent.belief_.as_vector() if count else np.full(4, np.nan)
        return {
            **extra,
            "distance": float(self.fs[F_DISTANCE]),
            "success": success,
            "steps": count,
            "first_contact": first_contact,
            "path": path,
            "final_belief": [float(v) for v in belief],
            "recoveries": int(self.agent.filter.recoveries_),
        }


def run(env: SearchEnv, agent: SearchAgent, first: Any, path_stride: int,
        record: tuple[str, ...] | None) -> dict | None:
    """search_rollout's loop and result for a reset ``env`` and ``agent`` and the reset's TimeStep
    ``first`` (every ``path_stride``-th position kept, the ``record`` streams of :data:`STREAMS` recorded
    unless None); None when a component has no kernel (the caller runs the Python loop)."""
    kernels = agent.kernels()
    if kernels is None or env.kernel() is None:
        return None
    rollout = _Rollout(env, agent, kernels, first, path_stride, record is not None)
    rollout.run()
    return rollout.result(record)
