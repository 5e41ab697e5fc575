"""The fast path of :func:`pbdpomdp.studies.search.search_rollout`: its steps in one compiled loop.

A step of the generic loop (``SearchAgent.act`` then ``SearchEnv.step``) costs 60-100 us, of which
the numba kernels take 20-50 us and the rest is Python around them. :func:`run` takes the objects
``search_rollout`` built (world, point-mass filter, policy, controller, agent), after their resets,
and runs the steps in :func:`pbdpomdp.studies._rollout_kernels.fused_steps` on their own arrays,
coming back to Python only for what needs it — a new block of the world's noise, a feature's first
likelihood table, the filter's recovery (``scipy.ndimage``), a GMM policy's new mode (its generator) —
and resuming. The result is the generic loop's, float for float (``tests/studies/test_fast_rollout.py``),
and the objects are left in the state the generic loop leaves them in (the filter's masses, offset
and cached belief, the agent's last belief and direction, the policy's phase or perturbation and
generator, the world's state and noise).

:func:`supports` says whether a configuration can take it: exactly the classes ``search_rollout``
builds (a subclass or another filter, motion model or entropy goes the generic way) and a GMMPolicy,
GreedyPolicy, SpiralPolicy or NoisyGreedyDemonstrator (no RandomPolicy: its generator draws a
variable number of variates).
"""
from __future__ import annotations

import math
import weakref
from typing import Any

import numpy as np

from pbdpomdp.envs.search import SearchEnv
from pbdpomdp.estimation.base import Belief
from pbdpomdp.estimation.compress import _LOG_2PIE_3, MAP_RTOL, _widened_entropy
from pbdpomdp.estimation.models import MotionModel
from pbdpomdp.estimation.pmf import _MAX_PASS_VARIANCE, _PRESSED_OFFSET, PointMassFilter
from pbdpomdp.policy.baselines import GreedyPolicy, NoisyGreedyDemonstrator, SpiralPolicy
from pbdpomdp.policy.control import GMMPolicy, SearchAgent, SearchController
from pbdpomdp.studies import _rollout_kernels as R
from pbdpomdp.world import PLUG_TIPS

__all__ = ["supports", "run"]

_KINDS = {GMMPolicy: R.GMM, GreedyPolicy: R.GREEDY, SpiralPolicy: R.SPIRAL, NoisyGreedyDemonstrator: R.NOISY_GREEDY}
_SPIRAL_PHASES = ("approach", "centre", "spiral")  # SpiralPolicy.phase_ by R.APPROACH, R.CENTRE, R.SPIRALLING
_MODULATIONS = {"direction": R.MOD_DIRECTION, "tangential": R.MOD_TANGENTIAL, "edges": R.MOD_EDGES}
#: The observation streams the kernel records: their columns (search_rollout's ``_RECORDED`` names).
_STREAMS = {"time": R.REC_TIME, "velocity": slice(R.REC_VELOCITY, R.REC_VELOCITY + 3),
            "angular_velocity": slice(R.REC_ANGULAR, R.REC_ANGULAR + 3),
            "wrench": slice(R.REC_WRENCH, R.REC_WRENCH + 6), "feature": R.REC_FEATURE,
            "true_position": slice(R.REC_POSITION, R.REC_POSITION + 3)}
_EVIDENCE_NONE = -1  # no update ran in the kernel yet: the filter's log evidence stands
_MESSAGES = {
    R.BAD_OBSERVATION: 'observation["velocity"] and observation["wrench"] must be finite vectors',
    R.BAD_TIME: 'observation["time"] must increase (finitely) between steps',
    R.NO_MASS: "pdf has no mass to compress",
    R.NOT_POSITIVE_DEFINITE: "covariance must be positive definite",
    R.BAD_DIRECTION: "direction must be a finite (3,) vector",
    R.BAD_ACTION: "action must be finite",
}

#: Per GridLikelihood: every feature's cell likelihood stacked (32, nx, ny, nz) and which are filled.
#: Filled on first use (a table is computed, or taken from the likelihood's cache, once per process).
_TABLES: "weakref.WeakKeyDictionary[Any, tuple[np.ndarray, np.ndarray]]" = weakref.WeakKeyDictionary()


def supports(env: Any, agent: Any) -> bool:
    """Whether :func:`run` can take this reset world and agent (else the generic loop runs)."""
    filt, policy = getattr(agent, "filter", None), getattr(agent, "policy", None)
    controller = getattr(agent, "controller", None)
    if not (type(env) is SearchEnv and type(agent) is SearchAgent and type(filt) is PointMassFilter
            and type(controller) is SearchController and type(policy) in _KINDS):
        return False
    if env.config.termination != "search" or env._needs_reset or not hasattr(agent, "_current"):
        return False
    if type(filt.motion) is not MotionModel or filt.entropy != "gaussian" or filt._pdf is None:
        return False
    ctrl = controller.config  # the options search_rollout does not set keep their defaults
    if ctrl.over_limit != "stop" or ctrl.tangent_floor != 0.0 or ctrl.lift_priority:
        return False
    return type(policy) is not NoisyGreedyDemonstrator or isinstance(getattr(policy, "_rng", None), np.random.Generator)


def _tables(cells: Any) -> tuple[np.ndarray, np.ndarray]:
    entry = _TABLES.get(cells)
    if entry is None:  # np.empty: the pages of tables never filled are never touched
        tables = np.empty((32, *cells.grid.shape))
        tables.setflags(write=False)  # read-only, as the likelihood's own tables (the kernels' argument types)
        entry = _TABLES[cells] = (tables, np.zeros(32, dtype=bool))
    return entry


def _fill_table(tables: np.ndarray, have: np.ndarray, cells: Any, feature: int) -> None:
    tables.setflags(write=True)
    tables[feature] = cells.for_feature(feature)
    tables.setflags(write=False)
    have[feature] = True


def _read_only(array: np.ndarray) -> np.ndarray:
    view = array.view()
    view.setflags(write=False)
    return view


def _addresses(filt: PointMassFilter, env: SearchEnv, gmm: tuple | None) -> np.ndarray:
    """Where the kernels of :data:`~pbdpomdp.studies._rollout_kernels.KERNELS` are compiled for the
    argument types their Python callers (the filter, the world, the GMM policy) give them."""
    cells, pdf, buffer, bbox = filt.cells_, filt._pdf, filt._buffer, filt.bbox_
    examples = [
        (pdf, buffer, cells.free, cells.blocked[0, 1], 1, 0, 0, bbox),  # PointMassFilter._shift
        (pdf, buffer, cells.free, cells.n_blocked, 0.125, bbox),  # _diffuse
        (pdf, _read_only(pdf), 1e-3, bbox),  # _update_unchecked (the likelihood's tables are read-only)
        (pdf, 1.0, filt.active_threshold, filt.active_threshold > 0, bbox),  # _normalise
        (buffer, bbox, bbox),
        (pdf, bbox, filt.grid.lower, filt.grid.resolution, False, MAP_RTOL),  # compress()
        (pdf, bbox, 1e-9),  # _anchor
        (env._state, env._command, env._lower, env._upper, env._tips, env._work, env._holes, env._params, env._noise[0],
         env._out),  # SearchEnv.step
        gmm,  # GMMPolicy._direction_unchecked
        (np.zeros(3)[None, :], PLUG_TIPS, *filt.world._corners("solids")),  # World.is_free
    ]
    return np.array([0 if args is None else R.native_address(i, args) for i, args in enumerate(examples)],
                    dtype=np.int64)


class _Rollout:
    """The kernel's arguments for one rollout, and their exchange with the Python objects."""

    def __init__(self, env: SearchEnv, agent: SearchAgent, first: Any, path_stride: int, record: bool) -> None:
        self.env, self.agent = env, agent
        filt, policy, controller = agent.filter, agent.policy, agent.controller
        self.filt, self.policy, self.controller = filt, policy, controller
        grid, cfg, ctrl = filt.grid, env.config, controller.config
        self.kind = kind = _KINDS[type(policy)]
        self.tables, self.have = _tables(filt.cells_)
        self.bbox = np.array(filt.bbox_, dtype=np.int64)
        self.cache = np.zeros(R.N_CACHE)
        self.solids = tuple(np.ascontiguousarray(c, dtype=np.float64) for c in filt.world._corners("solids"))
        self.tips = np.ascontiguousarray(PLUG_TIPS, dtype=np.float64)
        remaining = cfg.max_steps - env.steps
        self.b, self.current, self.direction = np.zeros(4), np.array(agent._current, dtype=np.float64), np.zeros(3)
        if kind == R.GMM:
            self.gmm = policy._kernel_state()
            gmm = (*self.gmm.parameters, self.gmm.weights, self.gmm.means, self.gmm.alpha)
            self.addresses = _addresses(filt, env, (self.b, self.current, policy.mode_threshold, *gmm, self.direction))
        else:
            gmm = (np.zeros((0, 4)), np.zeros((0, 4, 4)), np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3, 4)),
                   np.zeros(0), np.zeros((0, 3)), np.zeros(0))
            self.addresses = _addresses(filt, env, None)
        self.gmm_arrays = gmm
        if kind == R.NOISY_GREEDY:
            # One standard normal triple per step, drawn ahead; the generator is wound back to the
            # draws used at the end (a block of n triples is the same variates as n draws of 3).
            self.rng_state = policy._rng.bit_generator.state
            self.normals = policy._rng.standard_normal((remaining, 3))
            self.perturbation = np.array(policy._perturbation, dtype=np.float64)
        else:
            self.normals, self.perturbation = np.zeros((0, 3)), np.zeros(3)
        position = first.observation["true_position"]
        self.path = np.zeros((remaining // path_stride + 2, 3))
        self.path[0] = position
        self.recording = np.zeros((remaining + 1 if record else 0, R.N_REC))
        self.fs, self.ist = np.zeros(R.N_FS), np.zeros(R.N_IST, dtype=np.int64)
        fs, ist = self.fs, self.ist
        fs[R.F_LX], fs[R.F_LY], fs[R.F_LZ] = (float(v) for v in position)
        ist[R.I_PATH] = 1
        ist[R.I_FEATURE] = int(first.observation["feature"])
        ist[R.I_SOCKET] = int(bool(first.observation["socket_edge"]))
        ist[R.I_EVIDENCE] = _EVIDENCE_NONE
        self._pull()
        res = grid.resolution
        sx, sy, sz = agent._socket_floats
        cf = np.zeros(R.N_CF)
        for index, value in (
                (R.C_RES, res), (R.C_RES2, res**2), (R.C_NOISE_PER_METRE, filt.motion.noise_per_metre),
                (R.C_NOISE_BATCH, filt.noise_batch), (R.C_MEASUREMENT_LENGTH, filt.measurement_length),
                (R.C_EXPLAIN_LEVEL, filt.likelihood.miss * (1 + 1e-9)), (R.C_RECOVER_THRESHOLD, filt.recover_threshold),
                (R.C_ACTIVE_THRESHOLD, filt.active_threshold), (R.C_MAP_RTOL, MAP_RTOL), (R.C_LOG_2PIE_3, _LOG_2PIE_3),
                (R.C_PRESSED_OFFSET, _PRESSED_OFFSET), (R.C_SOCKET_X, sx), (R.C_SOCKET_Y, sy), (R.C_SOCKET_Z, sz),
                (R.C_FORCE_SCALE, ctrl.force_scale), (R.C_FORCE_TARGET, ctrl.force_target),
                (R.C_FORCE_GAIN, ctrl.force_gain), (R.C_FORCE_LIMIT, ctrl.force_limit),
                (R.C_SPEED_GAIN, ctrl.speed_gain), (R.C_MIN_SPEED, ctrl.min_speed), (R.C_MAX_SPEED, ctrl.max_speed),
                (R.C_ENV_DT, cfg.dt), (R.C_MAX_PASS_VARIANCE, _MAX_PASS_VARIANCE)):
            cf[index] = value
        if kind == R.GMM:
            cf[R.C_MODE_THRESHOLD] = policy.mode_threshold
        elif kind == R.SPIRAL:
            cf[R.C_PITCH], cf[R.C_WALL_TOLERANCE], cf[R.C_PRESS] = policy.pitch, policy.wall_tolerance, policy.press
        elif kind == R.NOISY_GREEDY:
            a = policy.dt / policy.time_constant  # the factors of NoisyGreedyDemonstrator._direction
            cf[R.C_NOISY_KEEP], cf[R.C_NOISY_SCALE] = 1.0 - a, policy.sigma * math.sqrt(2.0 * a)
        ci = np.zeros(R.N_CI, dtype=np.int64)
        for index, value in (
                (R.K_POLICY, kind), (R.K_MODULATE, ctrl.modulate), (R.K_MODULATION, _MODULATIONS[ctrl.modulation]),
                (R.K_HOLD_CONTACT, ctrl.hold_contact), (R.K_CROP, filt.active_threshold > 0),
                (R.K_MAX_STEPS, cfg.max_steps), (R.K_PATH_STRIDE, path_stride),
                (R.K_RECORD, record)):
            ci[index] = int(value)
        self.cf, self.ci = cf, ci

    # -- exchange with the objects ------------------------------------------------------------
    def _pull(self) -> None:
        """Kernel state <- the objects (at the start and after Python handled an event)."""
        filt, env, agent, fs, ist = self.filt, self.env, self.agent, self.fs, self.ist
        self.pdfs = (filt._pdf, filt._buffer)
        ist[R.I_WHICH] = 0
        self.bbox[:] = filt.bbox_
        cached = filt._cached
        ist[R.I_CACHE_VALID] = cached is not None
        if cached is not None:
            cached._widened_determinant(0.0)  # computes (and keeps) its coefficients
            self.cache[:] = np.concatenate([cached.map_position, cached.mean, cached.covariance.ravel(),
                                            cached.__dict__["_characteristic"]])
        fs[R.F_PENDING], fs[R.F_TRAVEL] = filt._pending, filt._travel
        fs[R.F_DROPPED], fs[R.F_LAST_DROPPED] = filt.dropped_mass_, filt.last_dropped_
        ist[R.I_LAST_FEATURE] = filt._last_feature
        ist[R.I_HAS_TIME] = agent._last_time is not None
        fs[R.F_LAST_TIME] = agent._last_time if agent._last_time is not None else 0.0
        ist[R.I_TOUCHED] = bool(self.controller.touched_)
        ist[R.I_AGENT_STEPS] = agent.steps_
        ist[R.I_ENV_STEPS], ist[R.I_ROW] = env._steps, env._row
        if self.kind == R.SPIRAL:
            ist[R.I_SPIRAL] = _SPIRAL_PHASES.index(self.policy.phase_)

    def _push(self) -> None:
        """The objects <- kernel state (before Python handles an event, and at the end)."""
        filt, env, agent, fs, ist = self.filt, self.env, self.agent, self.fs, self.ist
        which = int(ist[R.I_WHICH])
        filt._pdf, filt._buffer = self.pdfs[which], self.pdfs[1 - which]
        self.pdfs, ist[R.I_WHICH] = (filt._pdf, filt._buffer), 0
        filt.bbox_ = self.bbox.copy()
        filt._pending, filt._travel = float(fs[R.F_PENDING]), float(fs[R.F_TRAVEL])
        filt.dropped_mass_, filt.last_dropped_ = float(fs[R.F_DROPPED]), float(fs[R.F_LAST_DROPPED])
        filt._last_feature = int(ist[R.I_LAST_FEATURE])
        evidence = ist[R.I_EVIDENCE]
        if evidence == R.EVIDENCE_SKIPPED:
            filt.log_evidence_ = 0.0
        elif evidence == R.EVIDENCE_APPLIED:
            filt.log_evidence_ = float(np.log(fs[R.F_TOTAL]))
        elif evidence == R.EVIDENCE_RECOVERED:
            filt.log_evidence_ = float(np.log(max(float(fs[R.F_EXPLAINED]), filt.likelihood.miss**5)))
        filt._cached = None
        if ist[R.I_CACHE_VALID]:
            cache = self.cache
            cached = Belief._trusted(cache[R.CACHE_MAP:R.CACHE_MAP + 3].copy(), 0.0,
                                     cache[R.CACHE_MEAN:R.CACHE_MEAN + 3].copy(),
                                     cache[R.CACHE_COV:R.CACHE_COV + 9].reshape(3, 3).copy())
            object.__setattr__(cached, "entropy", _widened_entropy(cached, 0.0))
            filt._cached = cached
        if ist[R.I_HAS_TIME]:
            agent._last_time = float(fs[R.F_LAST_TIME])
        agent.steps_ = int(ist[R.I_AGENT_STEPS])
        self.controller.touched_ = bool(ist[R.I_TOUCHED])
        env._steps, env._row = int(ist[R.I_ENV_STEPS]), int(ist[R.I_ROW])
        if self.kind == R.SPIRAL:
            self.policy.phase_ = _SPIRAL_PHASES[int(ist[R.I_SPIRAL])]

    def _finish(self) -> None:
        """The objects as the generic loop leaves them after its last step."""
        self._push()
        agent, fs, ist = self.agent, self.fs, self.ist
        agent._current = agent.direction_ = self.current.copy()
        agent.socket_belief_ = self.b.copy()
        parts = (self.filt._cached, *(float(fs[i]) for i in (R.F_OX, R.F_OY, R.F_OZ, R.F_VARIANCE)))
        agent._belief_parts = (self.filt, parts)  # as SearchAgent.act leaves them
        agent._belief = None
        if ist[R.I_ENDED]:
            self.env._needs_reset = True
        if self.kind == R.NOISY_GREEDY:
            self.policy._perturbation = self.perturbation.copy()
            used = int(ist[R.I_NORMAL])
            if used < len(self.normals):
                rng = self.policy._rng
                rng.bit_generator.state = self.rng_state
                rng.standard_normal((used, 3))

    # -- the loop -----------------------------------------------------------------------------
    def _arguments(self) -> tuple:
        filt, env = self.filt, self.env
        cells = filt.cells_
        return (*self.pdfs, cells.free, cells.blocked, cells.n_blocked, self.tables, self.have, self.bbox,
                filt._offset, filt._pressed, self.cache, filt.grid.lower, *self.solids, self.tips,
                env._state, env._out, env._command, env._noise, env._lower, env._upper, env._tips, env._work,
                env._holes, env._params, *self.gmm_arrays, self.b, self.current, self.direction, self.normals,
                self.perturbation, self.path, self.recording, self.fs, self.ist, self.cf, self.ci,
                self.addresses)

    def steps(self) -> None:
        """Run the kernel to the end of the episode, handling its calls for Python."""
        ist = self.ist
        arguments = self._arguments()
        while True:
            status = R.fused_steps(*arguments)
            if status == R.DONE:
                break
            if status == R.NEED_NOISE:
                self.env._row = int(ist[R.I_ROW])
                self.env._refill_noise()
                ist[R.I_ROW] = self.env._row
            elif status == R.NEED_TABLE:
                _fill_table(self.tables, self.have, self.filt.cells_, int(ist[R.I_FEATURE]))
            elif status == R.RECOVER:
                self._push()
                feature = int(ist[R.I_FEATURE])
                total = self.filt._recover(feature, self.tables[feature], float(self.cf[R.C_EXPLAIN_LEVEL]))
                self._pull()
                self.fs[R.F_TOTAL] = total
            elif status == R.DIRECTION:
                self.direction[:] = self.policy._direction_after(int(ist[R.I_DETAIL]), self.current, self.gmm,
                                                                 self.direction)
            else:
                self._push()
                raise ValueError(f"{_MESSAGES[int(ist[R.I_DETAIL])]} (fast search rollout, step {int(ist[R.I_STEPS])})")
            arguments = self._arguments()
        self._finish()

    def result(self, record: tuple[str, ...] | None) -> dict:
        """search_rollout's JSON-able result (and the ``record`` streams of the observations)."""
        ist = self.ist
        steps = int(ist[R.I_STEPS])
        last = [float(v) for v in self.env._state[0:3]]
        path = self.path[:int(ist[R.I_PATH])].tolist()
        path.append(last)
        success = bool(ist[R.I_SOCKET])
        first_contact = ([float(v) for v in self.fs[R.F_FCX:R.F_FCZ + 1]] if ist[R.I_FIRST_CONTACT]
                         else (last if success else None))
        extra = {}
        if record is not None:
            rows = self.recording[:steps + 1]
            extra["recording"] = {name: rows[:, _STREAMS[name]].copy() for name in record}
        return {
            **extra,
            "distance": float(self.fs[R.F_DISTANCE]),
            "success": success,
            "steps": steps,
            "first_contact": first_contact,
            "path": path,
            "final_belief": [float(v) for v in self.agent.belief_.as_vector()],
            "recoveries": int(self.filt.recoveries_),
        }


def run(env: SearchEnv, agent: SearchAgent, first: Any, path_stride: int, record: tuple[str, ...] | None) -> dict:
    """search_rollout's loop and result for a reset ``env`` and ``agent`` (:func:`supports`) and the
    reset's TimeStep ``first``: every ``path_stride``-th position kept, the observations' ``record``
    streams (names of :data:`_STREAMS`) recorded unless it is None."""
    rollout = _Rollout(env, agent, first, path_stride, record is not None)
    rollout.steps()
    return rollout.result(record)
