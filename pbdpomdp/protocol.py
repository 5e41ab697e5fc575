"""The thesis's demonstration protocol (§4.3.1, Fig. 4.5): simulated teachers' trials recorded as a DemoSet.

Two groups of five — A (teachers 1-5) start with socket A, B (6-10) with socket B — 15 trials on the
first socket then 15 on the other, each from a uniform random start in the start region (the
disorientation), recorded at 100 Hz until connection or a time limit. The teachers are those of
:mod:`pbdpomdp.envs.teachers`, acting in :class:`~pbdpomdp.envs.search.SearchEnv`; each trial becomes a
:class:`~pbdpomdp.io.dataset.Demonstration`. This module sits above :mod:`pbdpomdp.envs` and
:mod:`pbdpomdp.io`, so that the environments do not depend on the data format.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Iterable

import numpy as np

from pbdpomdp import __version__
from pbdpomdp.envs.search import START_REGION, SearchConfig, SearchEnv
from pbdpomdp.envs.teachers import GROUPS, PROFILES, WORST, Teacher, make_teacher, teacher_ids
from pbdpomdp.io.dataset import Demonstration, DemoSet

__all__ = ["TrialSpec", "protocol_schedule", "run_trial", "run_protocol", "PROTOCOL_TIME_LIMIT"]

#: Seconds before a trial of the protocol is abandoned (the default of :func:`run_protocol`).
PROTOCOL_TIME_LIMIT = 120.0
#: ``meta["source"]`` of every simulated demonstration and of the DemoSet.
SOURCE = "simulated-teacher"


@dataclass(frozen=True)
class TrialSpec:
    """One trial of the protocol: who, with which socket, when in the session."""

    teacher: int
    group: str
    socket: str
    trial: int  # 1..2 × trials_per_socket, in session order
    block: int  # 1 (first socket) or 2


def protocol_schedule(trials_per_socket: int = 15, teachers: Iterable[int] = tuple(range(1, 11))) -> list[TrialSpec]:
    """The trials of §4.3.1: group A starts with socket A, group B with socket B, then they swap."""
    if isinstance(trials_per_socket, bool) or not isinstance(trials_per_socket, (int, np.integer)) \
            or trials_per_socket < 1:
        raise ValueError(f"trials_per_socket must be a positive int, got {trials_per_socket!r}")
    teachers = tuple(int(t) for t in teachers)
    unknown = [t for t in teachers if t not in PROFILES]
    if unknown or not teachers:
        raise ValueError(f"teachers must be among {teacher_ids()}, got {list(teachers)}")
    specs = []
    for t in teachers:
        group = "A" if t in GROUPS["A"] else "B"
        order = ("A", "B") if group == "A" else ("B", "A")
        for block, socket in enumerate(order, start=1):
            for k in range(trials_per_socket):
                specs.append(TrialSpec(t, group, socket, (block - 1) * trials_per_socket + k + 1, block))
    return specs


def run_trial(teacher: Teacher, spec: TrialSpec, seed: np.random.SeedSequence, *,
              time_limit: float = PROTOCOL_TIME_LIMIT,
              env_options: dict | None = None) -> Demonstration:
    """Simulate one trial and record it at 100 Hz as a :class:`Demonstration`.

    The start is drawn uniformly from the start region; the environment (``termination="connect"``)
    and the teacher get independent streams of ``seed``.
    """
    env_seed, teacher_seed, start_seed = seed.spawn(3)
    options = dict(env_options or {})
    config = SearchConfig(socket=spec.socket, start=None, termination="connect",
                          max_steps=max(int(round(time_limit / 0.01)), 1), **options)
    start = np.random.default_rng(start_seed).uniform(*np.array(config.start_region))
    env = SearchEnv(config, seed=np.random.default_rng(env_seed))
    teacher.reset(env.world, np.random.default_rng(teacher_seed), trial=spec.trial - 1, dt=config.dt)
    ts = env.reset(start=start)
    keys = ("velocity", "angular_velocity", "wrench", "true_position")
    rows = {k: [ts.observation[k]] for k in keys}
    features, times = [ts.observation["feature"]], [ts.observation["time"]]
    edge_at = 0 if ts.observation["socket_edge"] else None
    while not ts.last():
        ts = env.step(teacher.act(ts.observation))
        obs = ts.observation
        for k in keys:
            rows[k].append(obs[k])
        features.append(obs["feature"])
        times.append(obs["time"])
        if edge_at is None and obs["socket_edge"]:
            edge_at = len(times) - 1
    connected = bool(ts.observation["connected"])
    meta = {
        "teacher": spec.teacher, "group": spec.group, "socket": spec.socket, "trial": spec.trial,
        "block": spec.block, "success": connected, "source": SOURCE, "strategy": teacher.profile.strategy,
        "start": start.tolist(), "socket_position": env.world.socket_position.tolist(),
    }
    return Demonstration(
        time=np.array(times), velocity=np.array(rows["velocity"]), angular_velocity=np.array(rows["angular_velocity"]),
        wrench=np.array(rows["wrench"]), feature=np.array(features, dtype=np.int64),
        true_position=np.array(rows["true_position"]), meta=meta, edge_at=edge_at,
        connected_at=len(times) - 1 if connected else None,
    )


def _trial_seed(seed: int, spec: TrialSpec) -> np.random.SeedSequence:
    return np.random.SeedSequence(int(seed), spawn_key=(spec.teacher, spec.trial))


def _run_teacher(seed: int, specs: list[TrialSpec], time_limit: float, env_options: dict | None,
                 overrides: dict | None) -> list[Demonstration]:
    teacher = make_teacher(specs[0].teacher, **(overrides or {}))
    return [run_trial(teacher, spec, _trial_seed(seed, spec), time_limit=time_limit, env_options=env_options)
            for spec in specs]


_CHUNK = 3  # trials of one teacher per worker task


def run_protocol(seed: int = 0, trials_per_socket: int = 15, *, teachers: Iterable[int] = tuple(range(1, 11)),
                 time_limit: float = PROTOCOL_TIME_LIMIT, n_jobs: int = 1, env_options: dict | None = None,
                 overrides: dict[int, dict] | None = None, blocks: Iterable[int] = (1, 2),
                 trial_numbers: Iterable[int] | None = None, sockets: Iterable[str] = ("A", "B"),
                 progress: Callable[[int], Any] | None = None) -> DemoSet:
    """The demonstration protocol of §4.3.1 with the simulated teachers.

    Parameters
    ----------
    seed : int
        Root seed; trial (teacher t, trial k) is seeded by ``SeedSequence(seed, spawn_key=(t, k))``, so
        the result does not depend on ``n_jobs``.
    trials_per_socket : int
        Trials on each socket (15 in the thesis: 300 demonstrations in all).
    teachers : iterable of int
        Which teachers take part (default all ten).
    time_limit : float
        Seconds before a trial is abandoned (then ``success`` is False).
    n_jobs : int
        joblib worker processes (tasks of a few trials of one teacher, the slowest teachers first).
    env_options : dict, optional
        Extra :class:`~pbdpomdp.envs.search.SearchConfig` fields (noise levels ...).
    overrides : dict, optional
        Per-teacher profile changes, ``{teacher: {field: value}}``.
    blocks : iterable of int
        Which socket blocks to run (1: the first socket, 2: the other).
    trial_numbers : iterable of int, optional
        Which trials (numbers 1..2 × trials_per_socket in session order) to run; default all. A part
        of the protocol gives the same demonstrations as the whole one.
    sockets : iterable of str
        Which sockets' trials to run (default both; the search studies learn from socket A's only).
    progress : callable, optional
        Called with the number of trials just finished (e.g. a tqdm bar's ``update``).

    Returns
    -------
    DemoSet
        The demonstrations in schedule order, with the protocol in its metadata.
    """
    if not (isinstance(seed, (int, np.integer)) and not isinstance(seed, bool) and seed >= 0):
        raise ValueError(f"seed must be a non-negative int, got {seed!r}")
    if not (math.isfinite(time_limit) and time_limit > 0):
        raise ValueError(f"time_limit must be positive, got {time_limit!r}")
    if isinstance(n_jobs, bool) or not isinstance(n_jobs, (int, np.integer)) or n_jobs == 0:
        raise ValueError(f"n_jobs must be a non-zero int, got {n_jobs!r}")
    overrides = dict(overrides or {})
    blocks = tuple(int(b) for b in blocks)
    if not blocks or any(b not in (1, 2) for b in blocks):
        raise ValueError(f"blocks must be among (1, 2), got {blocks}")
    sockets = tuple(str(k) for k in sockets)
    if not sockets or any(k not in ("A", "B") for k in sockets):
        raise ValueError(f"sockets must be among ('A', 'B'), got {sockets}")
    wanted = None if trial_numbers is None else {int(k) for k in trial_numbers}
    schedule = [s for s in protocol_schedule(trials_per_socket, teachers)
                if s.block in blocks and s.socket in sockets and (wanted is None or s.trial in wanted)]
    if not schedule:
        raise ValueError(f"no trial of the protocol is selected (blocks {blocks}, sockets {sockets}, "
                         f"trials {sorted(wanted or [])})")
    tasks: list[list[TrialSpec]] = []
    for spec in schedule:
        last = tasks[-1] if tasks else None
        if last and (last[0].teacher, last[0].block) == (spec.teacher, spec.block) and len(last) < _CHUNK:
            last.append(spec)
        else:
            tasks.append([spec])
    tasks.sort(key=lambda task: task[0].teacher not in WORST)  # the slowest first: the workers end together
    arguments = [(int(seed), task, float(time_limit), env_options, overrides.get(task[0].teacher)) for task in tasks]
    if n_jobs == 1:
        results = (_run_teacher(*a) for a in arguments)
    else:
        from joblib import Parallel, delayed

        results = Parallel(n_jobs=n_jobs, return_as="generator_unordered")(delayed(_run_teacher)(*a) for a in arguments)
    done = {}
    for chunk in results:
        done.update({(d.meta["teacher"], d.meta["trial"]): d for d in chunk})
        if progress is not None:
            progress(len(chunk))
    demos = [done[(s.teacher, s.trial)] for s in schedule]
    meta = {
        "protocol": "pbdpomdp.protocol.run_protocol", "seed": int(seed),
        "trials_per_socket": int(trials_per_socket), "teachers": sorted({s.teacher for s in schedule}),
        "blocks": list(blocks), "sockets": sorted({s.socket for s in schedule}),
        "time_limit": float(time_limit), "groups": {k: list(v) for k, v in GROUPS.items()},
        "start_region": [list(c) for c in START_REGION], "source": SOURCE, "version": __version__,
        "env_options": dict(env_options or {}),
        "profiles": {str(t): make_teacher(t, **overrides.get(t, {})).profile.to_json()
                     for t in sorted({s.teacher for s in schedule})},
    }
    return DemoSet(demos, meta)
