"""Shared machinery of the search-phase studies (§4.6.1-§4.6.4): conditions, one rollout, policies.

A rollout puts a :class:`~pbdpomdp.policy.control.SearchAgent` (a point-mass filter, a policy and the
§4.5 controller) in the kinematic search world (:mod:`pbdpomdp.envs.search`) with the plug at a true
start and the filter's prior over a box, and runs it until the plug first touches the socket (the
search phase ends at the socket's edge) or the step budget runs out. It records the distance the true
plug travelled, the path, the first contact with the wall or socket (Fig. 4.14) and whether the
socket was reached. Policies are learned once per process from the simulated teachers' socket-A demonstrations
(GMM by EM, Q-EM by fitted policy evaluation + TD-weighted EM, §4.4) and translated with the socket.
"""
from __future__ import annotations

import logging
from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np

from pbdpomdp.envs.search import START_REGION, SearchConfig, SearchEnv
from pbdpomdp.estimation import ACTIVE_THRESHOLD, Grid, PointMassFilter
from pbdpomdp.estimation.models import ConvolutionMotionModel, MotionModel
from pbdpomdp.estimation.priors import uniform_with_mode
from pbdpomdp.policy.control import ControllerConfig, SearchAgent, SearchController
from pbdpomdp.studies.common import search_loop
from pbdpomdp.studies.common.runner import Runner, Task
from pbdpomdp.world import Box, ContactFeature, World

__all__ = [
    "Condition", "RolloutSettings", "search_rollout", "rollout_tasks", "group_results", "distances",
    "teacher_demonstrations", "cached_teacher_demonstrations", "learned_policies", "learn_gmm_qem",
    "baseline_policies", "START_BOX", "condition_json", "search_grid", "search_workspace", "local_jobs",
    "search_filter", "belief_model", "BELIEF_MODES", "MOTION_NOISES",
]

#: The belief's modelling choices (RolloutSettings): the mode rule of the compression, the motion noise.
BELIEF_MODES = ("sticky", "centroid", "argmax")
MOTION_NOISES = ("ours", "authors")

log = logging.getLogger(__name__)

START_BOX = Box(START_REGION[0], START_REGION[1])
# Observation streams kept when a rollout is recorded as a demonstration (``params["record"]``).
_RECORDED = ("time", "velocity", "angular_velocity", "wrench", "feature", "true_position")
_START_CENTRE_X, _START_CENTRE_Z = 0.45, 0.125
COVARIANCE_FLOOR = (0.3, 0.005, 0.1)  # velocity (unit), position (m), entropy (nats): see study_learn_config
WEIGHT_RESCALING = "rank"  # TD errors -> Q-EM weights: see study_learn_config
EM_SAMPLES = 30_000  # policy samples EM is fitted on: see study_learn_config


@dataclass(frozen=True)
class Condition:
    """A start condition: the true start (None: uniform over the start region at every search),
    the prior box (wall frame, m), the socket's position on the wall (y, z), and optionally the
    believed start: the filter's most likely state at the start (Experiment 2, Fixed), the prior
    staying uniform over the box otherwise (:func:`~pbdpomdp.estimation.priors.uniform_with_mode`)."""

    name: str
    start: tuple[float, float, float] | None
    prior_lower: tuple[float, float, float] = START_REGION[0]
    prior_upper: tuple[float, float, float] = START_REGION[1]
    socket_position: tuple[float, float] = (0.0, 0.0)
    believed: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        for name in ("start", "prior_lower", "prior_upper", "believed"):
            if name in ("start", "believed") and getattr(self, name) is None:
                continue
            value = np.asarray(getattr(self, name), dtype=float)
            if value.shape != (3,) or not np.all(np.isfinite(value)):
                raise ValueError(f"condition {self.name!r}: {name} must be a finite (3,) vector")
            object.__setattr__(self, name, tuple(float(v) for v in value))
        object.__setattr__(self, "socket_position", tuple(float(v) for v in self.socket_position))

        if self.believed is not None and not self.prior.contains(np.array(self.believed)):
            raise ValueError(f"condition {self.name!r}: the believed start {self.believed} is not in the prior box")

    @property
    def prior(self) -> Box:
        """The support of the initial belief."""
        return Box(self.prior_lower, self.prior_upper)

    def prior_on(self, grid: Grid) -> Box | np.ndarray:
        """What the filter is reset with: the prior box, or with a believed start a pdf on ``grid``."""
        if self.believed is None:
            return self.prior
        return uniform_with_mode(grid, self.prior, np.array(self.believed))


def condition_json(condition: Condition) -> dict:
    return asdict(condition)


@dataclass(frozen=True)
class RolloutSettings:
    """How a search rollout runs (SI units).

    Attributes
    ----------
    socket : {"A", "B", "C"}
    max_steps : int
        Step budget at 100 Hz (the search is truncated and counted as a failure after it).
    min_speed, max_speed : float
        β1, β2 of the speed law (Eq. 4.5.5), m/s. The thesis's robot moved at about 1 cm/s; the
        simulated search phase moves at up to 5 cm/s to keep studies short (the distance travelled,
        which is what is compared, does not depend on the speed in the kinematic world).
    grid_resolution : float
        Point-mass filter cell size, m (the grid is :func:`search_grid`).
    path_stride : int
        Keep every n-th position of the path in the results.
    hold_contact : bool
        The controller keeps x force-regulated once a surface was touched
        (:class:`~pbdpomdp.policy.control.ControllerConfig`); without it a policy whose direction has
        no x part (a demonstrated slide along the wall) lets the plug float off the wall when the
        3 N regulation overshoots, and the filter then reads "no contact" at the wall.
    modulation : {"edges", "tangential", "direction"}
        What Eq. 4.5.4 rotates (:class:`~pbdpomdp.policy.control.ControllerConfig`): "edges" lifts the
        plug only at an edge, where the chapter uses it; "direction" (the modulation of the whole
        direction) also lifts it on sliding friction, and the kinematic plug, which has no compliance,
        then loses the wall on a third of its steps.
    belief_mode : {"sticky", "centroid", "argmax"}
        The point-mass filter's mode rule (:class:`~pbdpomdp.estimation.pmf.PointMassFilter` ``mode``),
        for the rollouts and for the replay of the demonstrations the policies learn from. "sticky",
        the authors' rule, is the default (chosen from their code before looking at any outcome);
        "centroid" was ours before and "argmax" is the plain argmax: ablations.
    motion_noise : {"ours", "authors"}
        "ours": q = 1e-4 m²/m per axis (:class:`~pbdpomdp.estimation.models.MotionModel`, the odometry
        noise of §4.3); "authors": their C++ filter's fixed kernel every 3 cm after the first contact
        (:class:`~pbdpomdp.estimation.models.ConvolutionMotionModel`), an ablation.
    filter_border : {"open", "wall"}
        The filter grid's border (:class:`~pbdpomdp.estimation.pmf.PointMassFilter` ``border``): "open"
        lets mass that the measured motion carries across it leave; "wall" (before) piled it up there.
    """

    socket: str = "A"
    max_steps: int = 8000
    min_speed: float = 0.02
    max_speed: float = 0.05
    grid_resolution: float = 0.01
    path_stride: int = 10
    hold_contact: bool = True
    modulation: str = "edges"
    belief_mode: str = "sticky"
    motion_noise: str = "ours"
    filter_border: str = "open"

    def __post_init__(self) -> None:
        if self.belief_mode not in BELIEF_MODES:
            raise ValueError(f"belief_mode must be one of {BELIEF_MODES}, got {self.belief_mode!r}")
        if self.motion_noise not in MOTION_NOISES:
            raise ValueError(f"motion_noise must be one of {MOTION_NOISES}, got {self.motion_noise!r}")
        if self.filter_border not in ("open", "wall"):
            raise ValueError(f"filter_border must be 'open' or 'wall', got {self.filter_border!r}")
        if not (isinstance(self.max_steps, int) and self.max_steps > 0):
            raise ValueError(f"max_steps must be a positive int, got {self.max_steps!r}")
        if self.modulation not in ("edges", "tangential", "direction"):
            raise ValueError(f"modulation must be 'edges', 'tangential' or 'direction', got {self.modulation!r}")
        if not (0 < self.min_speed <= self.max_speed):
            raise ValueError(f"need 0 < min_speed <= max_speed, got {self.min_speed}, {self.max_speed}")
        if not (isinstance(self.path_stride, int) and self.path_stride >= 1):
            raise ValueError(f"path_stride must be an int >= 1, got {self.path_stride!r}")


def belief_model(settings: "RolloutSettings | None" = None) -> tuple[str, str, str]:
    """(belief_mode, motion_noise, filter_border) of ``settings`` (default: the studies' defaults)."""
    settings = settings or RolloutSettings()
    return settings.belief_mode, settings.motion_noise, settings.filter_border


def search_filter(world: World, grid: Grid, belief: tuple[str, str, str] | None = None) -> PointMassFilter:
    """The studies' point-mass filter (active region) on ``grid`` with the ``belief`` model of
    :func:`belief_model`: the one filter of the rollouts and of the demonstrations' replay."""
    mode, noise, border = belief or belief_model()
    motion = ConvolutionMotionModel() if noise == "authors" else MotionModel()
    return PointMassFilter(world, grid, active_threshold=ACTIVE_THRESHOLD, mode=mode, border=border, motion=motion)


def search_grid(resolution: float = 0.01) -> Grid:
    """The studies' filter grid: x ∈ [−0.02, 0.55], y ∈ [−0.45, 0.45], z ∈ [−0.25, 0.25] (upper bounds
    raised to whole cells).

    It reaches behind the wall's plane by the wall's thickness only, and the search world's workspace
    is this box (:func:`search_workspace`): a plug slid past the wall's edge can still press behind
    the plane and feel the wall's side, but it cannot get behind the wall, where it would search the
    wall's back for a socket it cannot reach. The grid's border is the workspace's: a plug there is
    stopped and measures no motion, so the mass the measured motion carries across the border stands
    for positions it rules out and leaves the grid (the filter's open border).
    """
    lower = np.array([-0.02, -0.45, -0.25])
    counts = np.ceil((np.array([0.55, 0.45, 0.25]) - lower) / resolution - 1e-9)
    return Grid(lower, lower + counts * resolution, resolution)


def search_workspace(grid: Grid) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """The search world's workspace for ``grid``: its box, less a quarter cell so the plug stays in it."""
    margin = grid.resolution / 4
    return tuple(float(v) for v in grid.lower + margin), tuple(float(v) for v in grid.upper - margin)


def search_rollout(params: dict, rng: np.random.Generator) -> dict:
    """One search: ``params`` holds "policy" (a Policy), "condition" and "settings"; JSON-able result.

    When the world, filter, policy and controller each have a step kernel (the kernel rule) the steps
    run in one compiled loop composed of those kernels (:mod:`pbdpomdp.studies.common.search_loop`);
    ``params["fast"] = False`` runs the Python loop below (``env.step(agent.act(...))``).
    """
    condition: Condition = params["condition"]
    settings: RolloutSettings = params["settings"]
    policy = params["policy"]
    world = World(socket=settings.socket, socket_position=np.array([0.0, *condition.socket_position]))
    env_rng, agent_rng = rng.spawn(2)
    grid = search_grid(settings.grid_resolution)
    env = SearchEnv(SearchConfig(socket=settings.socket, socket_position=condition.socket_position,
                                 start=condition.start, termination="search", max_steps=settings.max_steps,
                                 workspace=search_workspace(grid)),
                    seed=env_rng)
    filt = search_filter(world, grid, belief_model(settings))
    controller = SearchController(ControllerConfig(min_speed=settings.min_speed, max_speed=settings.max_speed,
                                                   hold_contact=settings.hold_contact, modulation=settings.modulation))
    agent = SearchAgent(filt, policy, controller, world)
    agent.reset(condition.prior_on(grid), agent_rng)
    step = env.reset()
    if params.get("fast", True):  # the same loop compiled from the components' kernels
        result = search_loop.run(env, agent, step, settings.path_stride, _RECORDED if params.get("record") else None)
        if result is not None:
            return result
    last = np.array(step.observation["true_position"])
    path = [last.tolist()]
    distance, first_contact, steps = 0.0, None, 0
    record = {k: [] for k in _RECORDED} if params.get("record") else None
    surface = int(ContactFeature.SURFACE)
    lx, ly, lz = path[0]
    from math import sqrt
    while not step.last():
        if record is not None:
            for k in _RECORDED:
                record[k].append(np.array(step.observation[k], dtype=float))
        step = env.step(agent.act(step.observation))
        steps += 1
        position = np.asarray(step.observation["true_position"])
        # ||position - last|| in floats: the same sum of squares, in the same order, as np.linalg.norm's
        # dot product of a 3-vector (tests/envs/test_search.py checks it).
        x, y, z = position.tolist()
        dx, dy, dz = x - lx, y - ly, z - lz
        distance += sqrt(dx * dx + dy * dy + dz * dz)
        last, lx, ly, lz = position, x, y, z
        if first_contact is None and int(step.observation["feature"]) & surface:
            first_contact = position.tolist()
        if steps % settings.path_stride == 0:
            path.append(position.tolist())
    path.append(last.tolist())
    if first_contact is None and step.observation["socket_edge"]:
        first_contact = last.tolist()  # the plug met the socket before it ever pressed on the wall
    belief = agent.belief_.as_vector() if steps else np.full(4, np.nan)
    extra = {}
    if record is not None:
        for k in _RECORDED:
            record[k].append(np.array(step.observation[k], dtype=float))
        extra["recording"] = {k: np.array(v) for k, v in record.items()}
    return {
        **extra,
        "distance": distance,
        "success": bool(step.observation["socket_edge"]),
        "steps": steps,
        "first_contact": first_contact,
        "path": path,
        "final_belief": [float(v) for v in belief],
        "recoveries": int(filt.recoveries_),
    }


def rollout_tasks(study: str, conditions: list[Condition], policies: dict[str, Any], runs: int,
                  settings: RolloutSettings) -> list[Task]:
    """One task per (condition, policy, run), keyed (study, condition, policy, index)."""
    return [
        Task((study, condition.name, name, f"{index:04d}"), search_rollout,
             {"policy": policy, "condition": condition, "settings": settings})
        for condition in conditions for name, policy in policies.items() for index in range(runs)
    ]


def group_results(results: dict[tuple[str, ...], dict]) -> dict[str, dict[str, list[dict]]]:
    """{condition: {policy: [result, ...]}} from the runner's {key: result} (keys in run order)."""
    grouped: dict[str, dict[str, list[dict]]] = {}
    for key, result in results.items():
        _, condition, policy, _index = key
        grouped.setdefault(condition, {}).setdefault(policy, []).append(result)
    return grouped


def successes(records: list[dict]) -> np.ndarray:
    """Whether each rollout reached the socket (N,) bool."""
    return np.array([bool(r["success"]) for r in records], dtype=bool)


def distances(records: list[dict]) -> np.ndarray:
    """Distances travelled (N,) m of a list of rollout results."""
    return np.array([r["distance"] for r in records], dtype=float)


# -- teachers and learned policies ------------------------------------------------------------
class _ProcessCache:
    """A small per-process cache of results keyed by what determines them (oldest dropped first)."""

    def __init__(self, size: int) -> None:
        self.size, self.entries = size, {}

    def get(self, key: tuple, compute):
        if key not in self.entries:
            if len(self.entries) >= self.size:
                self.entries.pop(next(iter(self.entries)))
            self.entries[key] = compute()
        return self.entries[key]

    def peek(self, key: tuple):
        """The cached result for ``key``, or None (nothing is computed)."""
        return self.entries.get(key)


_DEMONSTRATIONS = _ProcessCache(4)
_POLICIES = _ProcessCache(8)


def local_jobs(runner: Runner | None) -> int:
    """Processes for a study's work before its rollouts (the teachers' protocol, belief replays):
    the runner's local workers, or 1 when it runs on a Dask cluster or there is no runner."""
    return runner.workers if runner is not None and runner.scheduler is None else 1


def teacher_demonstrations(seed: int, trials_per_socket: int, n_jobs: int = 1,
                           belief: tuple[str, str, str] | None = None):
    """The simulated teachers' socket-A trials of the protocol (§4.3.1), with beliefs replayed by the
    studies' point-mass filter under the ``belief`` model (:func:`belief_model`). The socket-B trials
    are not simulated: no search study learns from them, and the teachers study simulates them itself
    (each trial is seeded by (teacher, trial), so a part of the protocol is the whole one's part).

    Cached per process whatever ``n_jobs`` (the protocol's result does not depend on it), so the
    studies of ``study all`` share one protocol run.
    """
    key = (int(seed), int(trials_per_socket), tuple(belief or belief_model()))
    return _DEMONSTRATIONS.get(key, lambda: _teacher_demonstrations(*key, n_jobs))


def cached_teacher_demonstrations(seed: int, trials_per_socket: int):
    """The protocol's socket-A demonstrations (with beliefs) if :func:`teacher_demonstrations` already ran
    them in this process, else None: the teachers study then reports on them instead of simulating
    them a second time (``study all``)."""
    return _DEMONSTRATIONS.peek((int(seed), int(trials_per_socket), belief_model()))


def _teacher_demonstrations(seed: int, trials_per_socket: int, belief: tuple[str, str, str], n_jobs: int):
    from pbdpomdp.protocol import run_protocol
    from pbdpomdp.io.dataset import DemoSet

    demos = run_protocol(seed, trials_per_socket, n_jobs=n_jobs, sockets=("A",))
    # Each demonstration's replay is seeded from its own seed (the sticky mode's draws), whatever the workers.
    pmf = search_filter(World.default("A"), search_grid(), belief)
    return DemoSet(list(demos.with_beliefs(pmf, n_jobs=n_jobs)), demos.meta)


def learned_policies(seed: int, trials_per_socket: int, teachers: tuple[int, ...] | None = None,
                     n_jobs: int = 1, weight_rescaling: str = WEIGHT_RESCALING,
                     em_samples: int = EM_SAMPLES, belief: tuple[str, str, str] | None = None) -> dict[str, Any]:
    """GMM and Q-EM policies learned from the simulated teachers' socket-A demonstrations.

    Cached per process by (seed, trials_per_socket, teachers, weight_rescaling, em_samples, belief):
    ``n_jobs`` only sets how the teachers' protocol and the learning run. The demonstrations' beliefs
    are replayed under the ``belief`` model (:func:`belief_model`) the rollouts use.
    """
    teachers = None if teachers is None else tuple(int(t) for t in teachers)
    belief = tuple(belief or belief_model())
    key = (int(seed), int(trials_per_socket), teachers, weight_rescaling, int(em_samples), belief)

    def learn() -> dict[str, Any]:
        demos = teacher_demonstrations(seed, trials_per_socket, n_jobs, belief).select(socket="A")
        return learn_gmm_qem(demos, seed, teachers, weight_rescaling, em_samples, n_jobs=n_jobs)

    return _POLICIES.get(key, learn)



def learn_gmm_qem(demos, seed: int, teachers: tuple[int, ...] | None = None,
                  weight_rescaling: str = WEIGHT_RESCALING, em_samples: int = EM_SAMPLES,
                  n_jobs: int = 1) -> dict[str, Any]:
    """GMM (EM) and Q-EM (critic + TD-weighted EM) policies from demonstrations with beliefs, the two
    side by side on ``n_jobs`` > 1 processes (the same policies whatever ``n_jobs``).

    Returns {"GMM": policy, "Q-EM": policy, "gmm_result": LearnResult, "qem_result": LearnResult}.
    """
    from pbdpomdp.policy.learn import learn_policies

    config = study_learn_config(demos, weight_rescaling, em_samples)
    gmm_rng, qem_rng = np.random.default_rng(np.random.SeedSequence([seed, 46])).spawn(2)
    gmm, qem = learn_policies(demos, [("gmm", gmm_rng), ("qem", qem_rng)], config=config, teachers=teachers,
                              n_jobs=n_jobs)
    return {"GMM": gmm.policy, "Q-EM": qem.policy, "gmm_result": gmm, "qem_result": qem}


def study_learn_config(demos, weight_rescaling: str = WEIGHT_RESCALING, em_samples: int = EM_SAMPLES):
    """Learning settings of the studies.

    The critic's transitions are 10 samples (0.1 s) apart: with the chapter's γ = 0.99 per transition
    at the recordings' 100 Hz the value would look about 1 s ahead and be ~0 over nearly every
    demonstration, leaving Q-EM no signal; TD-error weights are rescaled between their 1 % and 99 %
    quantiles so that the few large errors at connection do not squeeze all others together.
    About ``em_samples`` (default 30,000) policy samples are kept for EM. The mixture's covariance
    floor is 0.3 on the unit velocity, 5 mm on the position and 0.1 nat on the entropy (``LearnConfig.covariance_floor``):
    with the default 1e-6 floor on every column the conditional direction agreed with the
    demonstrated one at the wall by a mean cosine of 0.14, with this floor 0.26 (the demonstrations'
    own mean direction per (y, z, H) bin reaches 0.22).

    The TD errors become Q-EM weights by rank (``weight_rescaling="rank"``), not by the chapter's
    linear map onto [0, 1]: the errors are heavy-tailed (median 0, quartiles ±0.1, 1 % tails beyond
    ±5 on the simulated teachers' socket-A data), so the linear map left 80 % of the weights within
    [0.41, 0.53] and the teachers' mean weights within 0.465-0.482 — Q-EM was GMM with noise. By rank
    every weight in [0, 1] is equally used. ``weight_rescaling="linear"`` (``SearchStudyConfig``) is
    the chapter's map, as an ablation (the README gives both results).
    """
    from pbdpomdp.policy.learn import LearnConfig

    return LearnConfig(subsample=_subsample(demos, em_samples), critic_stride=10, weight_clip_quantile=0.01,
                       covariance_floor=COVARIANCE_FLOOR, weight_rescaling=weight_rescaling)


def _subsample(demos, target: int) -> int:
    """Keep about ``target`` policy samples (EM cost), whatever the number of demonstrations."""
    total = sum(len(d) for d in demos)
    return max(1, total // target)


def baseline_policies() -> dict[str, Any]:
    """Greedy and Spiral (§4.6, §4.2.1)."""
    from pbdpomdp.policy.registry import make as make_policy

    return {"Greedy": make_policy("greedy"), "Spiral": make_policy("spiral")}


def start(y: float, z: float = _START_CENTRE_Z, x: float = _START_CENTRE_X) -> tuple[float, float, float]:
    """A true start facing (y, z) on the wall, ``x`` m from it."""
    return (x, y, z)


def run_conditions(study: str, conditions: list[Condition], policies: dict[str, Any], runs: int,
                   settings: RolloutSettings, seed: int, runner: Runner | None,
                   config_json: dict) -> dict[str, dict[str, list[dict]]]:
    """Run every (condition, policy) ``runs`` times through ``runner``; grouped results.

    The store's identity holds the conditions too (starts, priors, believed starts), so a folder
    written with other conditions is refused rather than resumed."""
    runner = runner or Runner()
    runner.open_store(study, {**config_json, "conditions": [condition_json(c) for c in conditions]})
    tasks = rollout_tasks(study, conditions, policies, runs, settings)
    return group_results(runner.run(tasks, seed))


def with_socket(condition: Condition, socket_position: tuple[float, float]) -> Condition:
    return replace(condition, socket_position=socket_position)

