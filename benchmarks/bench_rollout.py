"""Benchmark: cost of one step of a search rollout (agent.act + env.step), per policy.

A step of :func:`pbdpomdp.studies.search.search_rollout` is ``SearchAgent.act(observation)`` (PMF
predict/update/belief, the policy's direction, the §4.5 controller) followed by ``SearchEnv.step``.
This script runs fixed-seed rollouts in the kinematic search world exactly as ``search_rollout`` sets
them up (1 cm standard grid, PMF with the active region, speeds 2-5 cm/s) with the step budget as the
only termination, and prints the CPU time per step (this thread's; wall time in brackets) of the
whole loop and of its two halves, for

* ``GMM``: a GMMPolicy (the saved policy ``--policy``, K = 40 for the lead's demo policy; without
  one, a K = 40 mixture learned from synthetic greedy-like data),
* ``Greedy`` and ``Spiral`` (:mod:`pbdpomdp.policy.baselines`).

The peer (``--peer``) is a commit extracted with ``git archive`` into a temporary directory and
measured by this same script in a subprocess, side by side (``--rounds`` alternates the two). The
first round of this optimisation, against commit 8e6aac3, with the defaults (4000 steps, best of 5)
on the shared 2-core machine at a load average of about 8, us/step (CPU):

    ========  ===============================  ===============================  ========
    policy    this commit (total, act, env)    8e6aac3 (total, act, env)        speed-up
    ========  ===============================  ===============================  ========
    GMM        85.9   78.4   6.8                277.2  264.3  11.7              x3.2
    Greedy     84.9   77.3   7.0                175.4  164.0  10.4              x2.1
    Spiral    193.3  184.9   7.7                298.0  285.9  11.2              x1.5
    ========  ===============================  ===============================  ========

About 60 us of a GMM or Greedy step were then the point-mass filter's numba kernels (moments and MAP
of the compression, scale/crop, shifts, diffusion; 12 % of steps change the masses), not Python.

Second round, from commit 23bc3bc (the default ``--peer``), with no change in any float: the
crop's zeroing passes visit only the cells outside the new box, the compression skips its
nearest-tied pass when one cell is tied, the recovery's Gaussian blur filters only the mass's box
(grown by the filter's radius), ``act`` takes float64 observation arrays without copies and the
belief vector as floats (the Belief snapshot built when read), Greedy's and Spiral's directions and
their normalisation are computed in floats, ``env.step`` skips converting an ndarray command,
``search_rollout`` sums distances in floats, and the replay
(:meth:`~pbdpomdp.io.dataset.Demonstration.with_beliefs`) calls the filter's unvalidated shortcuts.
Measured with ``--rounds 3 --repeat 3 --policy /work/lead/learn/gmm_small.npz`` (K = 40), us (CPU)
per step, or per replayed sample; at a load average of about 1 (before the float directions of
Greedy and Spiral, which a micro-benchmark puts at 10.7 -> 2 us and 8.8 -> 3.7 us a step):

    ========  ===============================  ===============================  ========
    policy    this commit (total, act, env)    23bc3bc (total, act, env)        speed-up
    ========  ===============================  ===============================  ========
    GMM        88.7   74.4  12.6                118.6  102.4  14.5              x1.34
    Greedy     99.8   85.1  13.2                125.2  109.0  14.7              x1.25
    Spiral    180.7  166.2  13.1                206.1  190.3  14.3              x1.14
    Replay     77.7                             112.8                           x1.45
    ========  ===============================  ===============================  ========

With everything, at a load average of 2-3 (another engineer's two workers on both cores), three
runs gave GMM x1.16-1.50, Greedy x1.16-1.38, Spiral x1.16-1.25, Replay x1.45-1.93: on this machine
the noise is as large as the gain, hence ``--rounds`` and the chunked figure (each 100 steps' best
time over every run, summed; the runs are identical, so a chunk is the same work in each).

Most of the Spiral's extra cost is the filter's recoveries in its wall-pressing phase: the
recovery's doubling blur widths reach the whole grid (a 385-tap Gaussian per axis), left as it is.

Third round, from commit ca2d5a4 (``--search``'s default peer): :func:`~pbdpomdp.studies.search.search_rollout`
runs the studies' configurations in one compiled loop (:mod:`pbdpomdp.studies._fast_rollout`: the
agent's act, the world's step and the rollout's bookkeeping in numba, back to Python only for a noise
block, a feature's first likelihood table, a filter recovery or a GMM policy's new mode), with no
change in any float. ``--search`` measures search_rollout itself on :func:`study_conditions`' six
conditions (exp1's three, exp2's two believed starts; a budget of ``--steps``), the fused loop against
the Python one (``params["fast"] = False``, the reference) and against the peer's default loop, in us
(CPU) per step, each rollout's best of ``--repeat`` (use 2 or more: the first run of a rollout also
builds the likelihood tables of the features it meets first). With ``--search --steps 8000 --repeat 2
--policy /work/lead/demo1out/policy_gmm.npz`` at a load average of 1.1:

    ============  ======  =====  ======  ========  ==============
    policy        steps   fused  python  speed-up  ca2d5a4 (x)
    ============  ======  =====  ======  ========  ==============
    GMM           39222   19.0   57.6    x3.03     51.8 (x2.72)
    Greedy        30495   39.1   75.6    x1.93     70.2 (x1.79)
    Spiral        29851   49.3   88.8    x1.80     84.7 (x1.72)
    noisy-greedy  33551   32.8   99.5    x3.04     97.9 (x2.99)
    ============  ======  =====  ======  ========  ==============

(``--repeat 1 --rounds 2`` at a load of 0.4-0.9 gave 18.7, 41.2, 50.9 and 33.5 us fused.)

What remains is the filter's kernels: called from Python on the same rollouts (cProfile, load ~2, the
calls' dispatch included)
they take 30 us a step for GMM (compress_stats 7.8, gmr_direction 6.3, scale_crop 3.5, shift_blocked
3.0, multiply_total 3.0, advance 2.8, diffuse 1.9) and 46-59 us for Greedy, Spiral and the noisy
Greedy, whose active boxes are larger (compress_stats alone 17-21 us: a box of 25,000-55,000 cells,
three passes, after about one step in eight). A sweep of 180 rollouts (three seeds; GMM, Q-EM, the
K = 40 policy, Greedy, Spiral, recorded noisy Greedy; exp1, exp2, generalisation and random starts;
8,000 steps, 1.03 M steps in all) gave the same results, float for float, at 30.8 against 77.3 us a
step. The fused loop's first call compiles it, about 7 s on a quiet machine (cached afterwards, as the
other kernels): ``study exp1 --quick`` with an empty numba cache took 56.4 s against 48.6 s for
ca2d5a4 (27.4 s and 32.5 s with the cache), at a load average of about 1.

Identity check: ``--record PREFIX`` writes every step's observation, command, belief and direction
of 2,000-step rollouts (four seeds/conditions per policy, two of them in contact) plus the JSON
result of :func:`~pbdpomdp.studies.search.search_rollout` to ``PREFIX_<policy>.npz``; the results of
``search_rollout`` (8,000-step budget) for GMM, Greedy, Spiral and a recorded noisy-greedy
demonstrator on exp1's and exp2's conditions and a moved socket to ``PREFIX_studies.npz``; the
beliefs of the first 10 socket-A demonstrations of ``/work/lead/learn/demos.npz`` replayed through
the studies' PMF to ``PREFIX_replay.npz``. ``--compare PREFIX`` recomputes them with the current
code: every float must be equal (no tolerance), and the features and step counts too. The second
round's reference is ``/work/briefs/C_before_*`` (commit 23bc3bc); the trajectories of 8e6aac3 are
in ``/work/lead/perf_before_{gmm,greedy,spiral}.npz``.

Run: ``/work/venv/bin/python benchmarks/bench_rollout.py [--steps 4000] [--repeat 5]``
``[--rounds 3] [--peer COMMIT] [--policy /work/lead/learn/gmm_small.npz]``
``[--search | --record PREFIX | --compare PREFIX]``.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

from pbdpomdp.envs.search import START_REGION, SearchConfig, SearchEnv
from pbdpomdp.estimation import ACTIVE_THRESHOLD, Grid, PointMassFilter
from pbdpomdp.policy.baselines import make_policy
from pbdpomdp.policy.control import ControllerConfig, GMMPolicy, SearchAgent, SearchController
from pbdpomdp.world import Box, World

DEFAULT_POLICY = "/work/lead/demoq/policy_gmm.npz"
#: The code the second round of this optimisation started from (the first started from 8e6aac3).
PEER_COMMIT = "23bc3bc"
#: The code the fused search_rollout loop (``--search``) started from.
SEARCH_PEER = "ca2d5a4"
#: (seed, start or None for a random one, socket (y, z), prior box) of the identity-check rollouts; the
#: last two start 8 and 2 cm from the wall with a prior around the start, so they reach contact.
CASES = ((0, (0.45, 0.15, 0.125), (0.0, 0.0), START_REGION), (1, None, (0.1, -0.05), START_REGION),
         (2, (0.08, 0.12, 0.05), (0.0, 0.0), ((0.03, 0.07, 0.0), (0.13, 0.17, 0.1))),
         (3, (0.02, 0.15, 0.1), (0.05, 0.0), ((0.0, 0.1, 0.05), (0.05, 0.2, 0.15))))
TRACE_KEYS = ("true_position", "velocity", "wrench", "feature", "command", "belief", "mean", "covariance",
              "direction", "socket_belief")


def synthetic_gmm(k: int = 40, seed: int = 0) -> GMMPolicy:
    """A K-component GMMPolicy learned from synthetic [xdot, x_map, H] data (greedy-like, noisy)."""
    from pbdpomdp.policy.gmm import GaussianMixture

    rng = np.random.default_rng(seed)
    x = rng.uniform([0.0, -0.4, -0.2], [0.5, 0.4, 0.2], (6000, 3))
    h = rng.uniform(-12.0, -4.0, (6000, 1))
    v = -x + 0.05 * rng.standard_normal(x.shape)
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    model = GaussianMixture(k, max_iter=50).fit(np.hstack([v, x, h]), rng=rng)
    return GMMPolicy(model)


def policies(path: str | None) -> dict:
    if path and os.path.exists(path):
        gmm = GMMPolicy.load(path)
    else:
        gmm = synthetic_gmm()
    return {"GMM": gmm, "Greedy": make_policy("greedy"), "Spiral": make_policy("spiral")}


def setup(policy, seed: int, steps: int, start=(0.45, 0.15, 0.125), socket=(0.0, 0.0), prior=START_REGION):
    """Env and agent exactly as ``search_rollout`` builds them (budget termination); first TimeStep."""
    world = World(socket="A", socket_position=np.array([0.0, *socket]))
    env_rng, agent_rng = np.random.default_rng(seed).spawn(2)
    env = SearchEnv(SearchConfig(socket="A", socket_position=socket, start=start, termination="budget",
                                 max_steps=steps), seed=env_rng)
    filt = PointMassFilter(world, Grid.standard(0.01), active_threshold=ACTIVE_THRESHOLD)
    agent = SearchAgent(filt, policy, SearchController(ControllerConfig(min_speed=0.02, max_speed=0.05)), world)
    agent.reset(Box(*prior), agent_rng)
    return env, agent, env.reset()


def trace(policy, seed: int, steps: int, start, socket, prior) -> dict[str, np.ndarray]:
    """Every step's observation, command, belief and direction of one rollout."""
    env, agent, step = setup(policy, seed, steps, start, socket, prior)
    out = {k: [] for k in TRACE_KEYS}
    while not step.last():
        action = agent.act(step.observation)
        b = agent.belief_
        for key, value in (("command", action), ("belief", b.as_vector()), ("mean", b.mean),
                           ("covariance", b.covariance), ("direction", agent.direction_),
                           ("socket_belief", agent.socket_belief_)):
            out[key].append(np.array(value, dtype=float))
        step = env.step(action)
        for key in ("true_position", "velocity", "wrench", "feature"):
            out[key].append(np.array(step.observation[key]))
    return {k: np.array(v) for k, v in out.items()}


def rollout_result(policy, seed: int, steps: int, start, socket, prior) -> dict:
    """``search_rollout``'s JSON result (search termination, ``steps`` budget)."""
    from pbdpomdp.studies.search import Condition, RolloutSettings, search_rollout

    condition = Condition("bench", start, prior[0], prior[1], socket_position=socket)
    return search_rollout({"policy": policy, "condition": condition, "settings": RolloutSettings(max_steps=steps)},
                          np.random.default_rng(seed))


def record(prefix: str, pols: dict, steps: int) -> None:
    for name, policy in pols.items():
        arrays = {}
        results = []
        for seed, start, socket, prior in CASES:
            for key, value in trace(policy, seed, steps, start, socket, prior).items():
                arrays[f"{seed}_{key}"] = value
            results.append(rollout_result(policy, seed, steps, start, socket, prior))
        np.savez(f"{prefix}_{name.lower()}.npz", results=np.array(json.dumps(results)), **arrays)
        print(f"recorded {prefix}_{name.lower()}.npz")


DEMOS = "/work/lead/learn/demos.npz"
#: Demonstrations replayed by the identity check: the first socket-A ones of ``DEMOS``.
REPLAY_DEMOS = 10


def study_conditions() -> list:
    """The studies' conditions: exp1's three starts, exp2's believed starts, a moved socket."""
    from pbdpomdp.studies import exp1, exp2
    from pbdpomdp.studies.search import Condition

    return [*exp1.conditions(), *exp2.conditions(), Condition("Moved", (0.45, 0.15, 0.125), socket_position=(0.25, 0.15))]


def study_results(pols: dict) -> dict[str, dict]:
    """``search_rollout`` (full 8,000-step budget) of every policy and a recorded noisy-greedy demonstrator
    on every :func:`study_conditions` condition: {"<policy> <condition>": result}."""
    from pbdpomdp.studies.search import RolloutSettings, search_rollout

    runs = {**pols, "noisy-greedy": make_policy("noisy-greedy")}
    out = {}
    for i, condition in enumerate(study_conditions()):
        for name, policy in runs.items():
            params = {"policy": policy, "condition": condition, "settings": RolloutSettings()}
            if name == "noisy-greedy":
                params["record"] = True
            out[f"{name} {condition.name}"] = search_rollout(params, np.random.default_rng(100 + i))
    return out


def replayed_beliefs(path: str = DEMOS, count: int = REPLAY_DEMOS) -> list[np.ndarray]:
    """The beliefs of the first ``count`` socket-A demonstrations of ``path`` replayed through the studies' PMF."""
    from pbdpomdp.io.dataset import DemoSet
    from pbdpomdp.studies.search import search_grid

    demos = DemoSet.load(path).select(socket="A")[:count]
    filt = PointMassFilter(World.default("A"), search_grid(), active_threshold=ACTIVE_THRESHOLD)
    return [demo.with_beliefs(filt).belief for demo in demos]


def _split(result: dict) -> tuple[dict, dict[str, np.ndarray]]:
    """(JSON part, recorded arrays) of one search_rollout result."""
    result = dict(result)
    return result, result.pop("recording", {})


def record_studies(prefix: str, pols: dict) -> None:
    arrays, results = {}, {}
    for key, result in study_results(pols).items():
        results[key], recording = _split(result)
        for name, value in recording.items():
            arrays[f"{key}|{name}"] = value
    np.savez(f"{prefix}_studies.npz", results=np.array(json.dumps(results)), **arrays)
    print(f"recorded {prefix}_studies.npz")
    beliefs = replayed_beliefs()
    np.savez(f"{prefix}_replay.npz", **{f"demo{i}": b for i, b in enumerate(beliefs)})
    print(f"recorded {prefix}_replay.npz")


def compare_studies(prefix: str, pols: dict) -> bool:
    """search_rollout results and replayed beliefs against ``--record``'s: every float equal."""
    ok = True
    with np.load(f"{prefix}_studies.npz", allow_pickle=False) as data:
        saved = {k: data[k] for k in data.files}
    old_results = json.loads(str(saved.pop("results")[()]))
    worst = 0.0
    now = study_results(pols)
    if sorted(now) != sorted(old_results):
        print("  study rollouts: other keys")
        return False
    for key, result in now.items():
        result, recording = _split(result)
        a, b = _flat(result), _flat(old_results[key])
        if len(a) != len(b) or any(type(x) is not type(y) for x, y in zip(a, b)):
            print(f"  {key}: search_rollout results differ in structure")
            ok = False
            continue
        for x, y in zip(a, b):
            if isinstance(x, float):
                if not (x == y or (math.isnan(x) and math.isnan(y))):
                    worst = max(worst, abs(x - y)) if math.isfinite(x - y) else math.inf
                    ok = False
            elif x != y:
                print(f"  {key}: search_rollout results differ ({x!r} != {y!r})")
                ok = False
        for name, value in recording.items():
            ref = saved.pop(f"{key}|{name}")
            if ref.shape != value.shape or not np.array_equal(ref, value):
                print(f"  {key}: recorded {name} differs")
                ok = False
    if saved:
        print(f"  recordings missing now: {sorted(saved)[:4]}")
        ok = False
    print(f"studies  {len(now)} search_rollout results (8,000-step budget), max |difference| {worst:.3g}"
          f" -> {'identical' if ok else 'DIFFERENT'}")
    with np.load(f"{prefix}_replay.npz", allow_pickle=False) as data:
        ref = [data[f"demo{i}"] for i in range(len(data.files))]
    beliefs = replayed_beliefs()
    same = len(ref) == len(beliefs) and all(r.shape == b.shape and np.array_equal(r, b) for r, b in zip(ref, beliefs))
    diff = max((float(np.max(np.abs(r - b))) for r, b in zip(ref, beliefs) if r.shape == b.shape), default=0.0)
    print(f"replay   {sum(len(b) for b in beliefs)} beliefs of {len(beliefs)} demonstrations, max |difference| "
          f"{diff:.3g} -> {'identical' if same else 'DIFFERENT'}")
    return ok and same


def _flat(value):
    if isinstance(value, dict):
        return [x for k in sorted(value) for x in _flat(value[k])]
    if isinstance(value, (list, tuple)):
        return [x for v in value for x in _flat(v)]
    return [value]


def compare(prefix: str, pols: dict, steps: int) -> bool:
    ok = True
    for name, policy in pols.items():
        with np.load(f"{prefix}_{name.lower()}.npz", allow_pickle=False) as data:
            saved = {k: data[k] for k in data.files}
        worst, where = 0.0, ""
        for seed, start, socket, prior in CASES:
            now = trace(policy, seed, steps, start, socket, prior)
            for key, value in now.items():
                ref = saved[f"{seed}_{key}"]
                if ref.shape != value.shape:
                    print(f"  {name} seed {seed} {key}: shape {value.shape} != {ref.shape}")
                    ok = False
                    continue
                if key == "feature" and not np.array_equal(ref, value):
                    print(f"  {name} seed {seed}: features differ")
                    ok = False
                diff = float(np.max(np.abs(ref - value))) if ref.size else 0.0
                if diff > worst:
                    worst, where = diff, f"seed {seed} {key}"
        results = [rollout_result(policy, seed, steps, start, socket, prior) for seed, start, socket, prior in CASES]
        old = json.loads(str(saved["results"][()]))
        a, b = _flat(results), _flat(old)
        if len(a) != len(b) or any(type(x) is not type(y) for x, y in zip(a, b)):
            print(f"  {name}: search_rollout results differ in structure")
            ok = False
        else:
            for x, y in zip(a, b):
                if isinstance(x, float):
                    if x != y:
                        ok = False
                        worst = max(worst, abs(x - y))
                        where = "search_rollout result"
                elif x != y:
                    ok = False
                    print(f"  {name}: search_rollout results differ ({x!r} != {y!r})")
        ok = ok and worst == 0.0
        print(f"{name:8s} max |difference| {worst:.3g} {('(' + where + ')') if where else ''}"
              f" -> {'identical' if worst == 0.0 else 'DIFFERENT'}")
    return ok


#: Steps per chunk of the chunked figure (see :func:`measure`).
CHUNK = 100


def time_rollout(policy, steps: int, seed: int = 3) -> list:
    """[wall total, CPU total, CPU act, CPU env.step] us/step over a ``steps``-step rollout, and the CPU
    seconds of each :data:`CHUNK` steps (a list).

    CPU time (this thread's) is what the figures compare: the machine is shared, and every kernel
    on the path is single-threaded.
    """
    env, agent, step = setup(policy, seed, steps)
    cpu = time.thread_time
    t_act = t_env = 0.0
    chunks, chunk_begin = [], cpu()
    wall, begin = time.perf_counter(), cpu()
    while not step.last():
        t0 = cpu()
        action = agent.act(step.observation)
        t1 = cpu()
        step = env.step(action)
        t2 = cpu()
        t_act += t1 - t0
        t_env += t2 - t1
        if env.steps % CHUNK == 0:
            chunks.append(t2 - chunk_begin)
            chunk_begin = t2
    total, wall = cpu() - begin, time.perf_counter() - wall
    n = env.steps
    return [1e6 * wall / n, 1e6 * total / n, 1e6 * t_act / n, 1e6 * t_env / n, chunks]


def time_replay(demos, filt) -> list:
    """[wall, CPU] us per sample of replaying ``demos`` (a DemoSet) through ``filt``, and the CPU seconds
    of each demonstration (a list)."""
    n = demos.total_samples
    chunks = []
    wall, begin = time.perf_counter(), time.thread_time()
    for demo in demos:
        t0 = time.thread_time()
        demo.with_beliefs(filt)
        chunks.append(time.thread_time() - t0)
    return [1e6 * (time.perf_counter() - wall) / n, 1e6 * (time.thread_time() - begin) / n, chunks]


def best(a: dict, b: dict | None) -> dict:
    """Per entry, the measurement of lower CPU time, with the chunks' times the lower of the two, chunk
    by chunk (the rollouts are the same, so chunk i is the same work in every run)."""
    if b is None:
        return a
    out = {}
    for k in a:
        low = list(min(a[k], b[k], key=lambda r: r[1]))
        low[-1] = [min(x, y) for x, y in zip(a[k][-1], b[k][-1])]
        out[k] = low
    return out


def chunked(values: list, per_chunk: float) -> float:
    """The sum of the chunks' best times, in us per step (or sample)."""
    return 1e6 * sum(values[-1]) / per_chunk


def measure(path: str | None, steps: int, repeat: int, replay: bool = True) -> dict[str, list]:
    """{policy: [wall, cpu, act, env, chunks]} (us/step; chunks: CPU s of each :data:`CHUNK` steps), the
    best (lowest CPU total) of ``repeat`` rollouts, each chunk its best over them; with ``replay``,
    "Replay": [wall, cpu, samples, per-demonstration CPU s] (us per sample) of the identity check's demonstrations
    replayed through the studies' PMF (:func:`replayed_beliefs`), best of ``repeat``."""
    pols = policies(path)
    time_rollout(pols["Greedy"], 200)  # warm-up: filter reset per (world, grid), numba caches
    time_rollout(pols["GMM"], 200)
    out = {}
    for name, policy in pols.items():
        runs = None
        for _ in range(repeat):
            runs = best({name: time_rollout(policy, steps)}, runs)
        out[name] = runs[name]
    if replay and os.path.exists(DEMOS):
        from pbdpomdp.io.dataset import DemoSet
        from pbdpomdp.studies.search import search_grid

        demos = DemoSet.load(DEMOS).select(socket="A")[:REPLAY_DEMOS]
        filt = PointMassFilter(World.default("A"), search_grid(), active_threshold=ACTIVE_THRESHOLD)
        demos[:1].demos[0].with_beliefs(filt)  # warm-up
        runs = None
        for _ in range(repeat):
            runs = best({"Replay": time_replay(demos, filt)}, runs)
        wall, total, chunks = runs["Replay"]
        out["Replay"] = [wall, total, demos.total_samples, chunks]
    return out


def search_speed(path: str | None, steps: int, repeat: int) -> dict[str, list[float]]:
    """{policy: [fast, generic, steps]}: CPU us per step of :func:`~pbdpomdp.studies.search.search_rollout` on
    every :func:`study_conditions` condition (a ``steps`` budget), through its fused loop (the default; a
    commit without one runs its Python loop) and its Python loop (``params["fast"] = False``), the two
    alternated, each rollout's best of ``repeat``; the noisy-greedy demonstrator recorded, as the studies do."""
    from pbdpomdp.studies.search import RolloutSettings, search_rollout

    pols = {**policies(path), "noisy-greedy": make_policy("noisy-greedy")}
    conditions = study_conditions()

    def run(name: str, policy, index: int, budget: int, fast: bool) -> tuple[float, int]:
        params = {"policy": policy, "condition": conditions[index], "settings": RolloutSettings(max_steps=budget),
                  "fast": fast, "record": name == "noisy-greedy"}
        begin = time.thread_time()
        result = search_rollout(params, np.random.default_rng(100 + index))
        return time.thread_time() - begin, result["steps"]

    for name, policy in pols.items():  # warm-up: compilation, each world's likelihood tables
        for index in range(len(conditions)):
            run(name, policy, index, 300, True)
    out = {}
    for name, policy in pols.items():
        fast, generic, total = [math.inf] * len(conditions), [math.inf] * len(conditions), 0
        for _ in range(repeat):
            total = 0
            for index in range(len(conditions)):
                seconds, n = run(name, policy, index, steps, True)
                fast[index] = min(fast[index], seconds)
                seconds, n = run(name, policy, index, steps, False)
                generic[index] = min(generic[index], seconds)
                total += n
        out[name] = [1e6 * sum(fast) / total, 1e6 * sum(generic) / total, total]
    return out


def print_search(ours: dict, peer: dict | None, args) -> None:
    import pbdpomdp

    print(f"search_rollout: CPU us per step, {len(study_conditions())} conditions, a {args.steps}-step budget, best of "
          f"{args.repeat} x {args.rounds} rounds; current = {os.path.dirname(pbdpomdp.__file__)}, peer = commit "
          f"{args.peer or '-'} (its default loop)")
    print(f"{'policy':13s} {'steps':>6s} {'fused':>7s} {'python':>7s} {'speed-up':>8s}"
          + (" | peer   vs peer" if peer else ""))
    for name, (fast, generic, total) in ours.items():
        line = f"{name:13s} {total:6d} {fast:7.1f} {generic:7.1f} {'x%.2f' % (generic / fast):>8s}"
        if peer is not None:
            line += f" | {peer[name][0]:6.1f} x{peer[name][0] / fast:.2f}"
        print(line)


def measure_peer(commit: str, path: str | None, steps: int, repeat: int,
                 search: bool = False) -> dict[str, list[float]]:
    """The same measurement in a subprocess running the package as of ``commit`` (git archive)."""
    root = subprocess.run(["git", "rev-parse", "--show-toplevel"], capture_output=True, text=True,
                          check=True, cwd=os.path.dirname(os.path.abspath(__file__))).stdout.strip()
    with tempfile.TemporaryDirectory(prefix="pbdpomdp_peer_") as tree:
        archive = subprocess.run(["git", "archive", commit, "pbdpomdp"], capture_output=True, check=True, cwd=root)
        subprocess.run(["tar", "-x", "-C", tree], input=archive.stdout, check=True)
        env = {**os.environ, "PYTHONPATH": tree}
        out = subprocess.run([sys.executable, os.path.abspath(__file__), "--json", "--steps", str(steps),
                              "--repeat", str(repeat), "--policy", path or ""] + (["--search"] if search else []),
                             capture_output=True, text=True, check=True, env=env, cwd=tree)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=4000)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--policy", default=DEFAULT_POLICY, help="saved GMMPolicy (.npz); synthetic if missing")
    parser.add_argument("--peer", default=None,
                        help=f"commit measured side by side ('' for none; default {PEER_COMMIT}, with --search {SEARCH_PEER})")
    parser.add_argument("--rounds", type=int, default=1, help="alternating rounds of current and peer")
    parser.add_argument("--json", action="store_true", help="print the figures as one JSON line only")
    parser.add_argument("--record", metavar="PREFIX", help="write identity-check trajectories")
    parser.add_argument("--compare", metavar="PREFIX", help="compare with trajectories written by --record")
    parser.add_argument("--search", action="store_true",
                        help="measure search_rollout (fused loop, Python loop, peer) instead of the agent's loop")
    args = parser.parse_args()
    if args.record:
        pols = policies(args.policy)
        record(args.record, pols, 2000)
        record_studies(args.record, pols)
        return
    if args.compare:
        pols = policies(args.policy)
        traces_ok = compare(args.compare, pols, 2000)
        raise SystemExit(0 if compare_studies(args.compare, pols) and traces_ok else 1)
    if args.json:
        print(json.dumps((search_speed if args.search else measure)(args.policy, args.steps, args.repeat)))
        return
    if args.peer is None:
        args.peer = SEARCH_PEER if args.search else PEER_COMMIT
    if args.search:
        load = os.getloadavg()[0]
        ours = peer = None
        for _ in range(args.rounds):
            now = search_speed(args.policy, args.steps, args.repeat)
            ours = now if ours is None else {k: [min(a, b) for a, b in zip(ours[k], now[k])] for k in now}
            if args.peer:
                now = measure_peer(args.peer, args.policy, args.steps, args.repeat, search=True)
                peer = now if peer is None else {k: [min(a, b) for a, b in zip(peer[k], now[k])] for k in now}
        print_search(ours, peer, args)
        print(f"load average (1 min) {load:.2f} at the start, {os.getloadavg()[0]:.2f} at the end")
        return
    ours = peer = None
    for _ in range(args.rounds):  # alternate: the machine's load drifts
        ours = best(measure(args.policy, args.steps, args.repeat), ours)
        if args.peer:
            peer = best(measure_peer(args.peer, args.policy, args.steps, args.repeat), peer)
    import pbdpomdp

    print(f"us per rollout step, {args.steps} steps, best of {args.repeat} x {args.rounds} rounds (CPU time of the "
          f"thread; wall in brackets); current = {os.path.dirname(pbdpomdp.__file__)}, peer = commit {args.peer or '-'}")
    print(f"{'policy':8s} {'total':>15s} {'act':>7s} {'env':>6s} {'chunked':>7s} | {'peer total':>15s} {'act':>7s}"
          f" {'env':>6s} {'chunked':>7s} | speed-up (total, chunked)")
    for name, values in ours.items():
        if name == "Replay":
            continue
        wall, total, act, env = values[:4]
        ours_chunked = chunked(values, len(values[-1]) * CHUNK)
        line = f"{name:8s} {total:7.1f} [{wall:6.1f}] {act:7.1f} {env:6.1f} {ours_chunked:7.1f}"
        if peer is not None:
            p_wall, p_total, p_act, p_env = peer[name][:4]
            p_chunked = chunked(peer[name], len(peer[name][-1]) * CHUNK)
            line += (f" | {p_total:7.1f} [{p_wall:6.1f}] {p_act:7.1f} {p_env:6.1f} {p_chunked:7.1f}"
                     f" | x{p_total / total:.2f}, x{p_chunked / ours_chunked:.2f}")
        print(line)
    if "Replay" in ours:
        wall, total, samples, chunks = ours["Replay"]
        ours_chunked = 1e6 * sum(chunks) / samples
        line = (f"{'Replay':8s} {total:7.1f} [{wall:6.1f}] {ours_chunked:7.1f} us per replayed sample "
                f"({REPLAY_DEMOS} socket-A demonstrations)")
        if peer is not None and "Replay" in peer:
            p_wall, p_total, _, p_chunks = peer["Replay"]
            p_chunked = 1e6 * sum(p_chunks) / samples
            line += f" | peer {p_total:7.1f} [{p_wall:6.1f}] {p_chunked:7.1f} | x{p_total / total:.2f}, x{p_chunked / ours_chunked:.2f}"
        print(line)


if __name__ == "__main__":
    main()
