"""Benchmark: cost of one step of the kinematic search world, against a step built from World's queries.

Three measures, per step of Δt = 0.01 s on a random walk that presses on the wall and slides into
the socket (so most steps are in contact, the expensive case):

* ``env.step``: :meth:`pbdpomdp.envs.search.SearchEnv.step` (validation, the numba kernel, the
  observation dict and the dm_env TimeStep);
* ``kernel``: :func:`pbdpomdp.envs._contact.advance` alone;
* ``world queries`` (the peer): the same step made of the library's single-point World queries — the
  bisection projection of :mod:`pbdpomdp.estimation.scripted` (``World.is_free``), then
  ``World.contact_feature``, ``World.socket_contact``, ``World.is_connected`` and
  ``feature_from_wrench`` — i.e. what the world would cost without the kernels.

With ``--teachers`` it also times simulated teachers (their two point-mass filters and strategy on top of
the world) over a few trials, per step, and ``--protocol N`` runs the §4.3.1 protocol with N trials per
socket on two workers and prints its wall time.

Run: ``/work/venv/bin/python benchmarks/bench_search.py [--steps 20000] [--teachers] [--protocol 15]``.
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from pbdpomdp.envs import _contact as C
from pbdpomdp.envs import registry as env_registry
from pbdpomdp.estimation.scripted import _step as scripted_step
from pbdpomdp.world import feature_from_wrench


def commands(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.normal([-0.05, -0.02, 0.0], 0.05, (n, 3))


def time_env(n: int) -> float:
    env = env_registry.make("search", termination="budget", max_steps=10**9, start=(0.01, 0.15, 0.0), seed=1)
    env.reset()
    cmds = commands(n)
    for c in cmds[:200]:  # warm-up (numba caches)
        env.step(c)
    start = time.perf_counter()
    for c in cmds:
        env.step(c)
    return (time.perf_counter() - start) / n


def time_kernel(n: int) -> float:
    env = env_registry.make("search", termination="budget", start=(0.01, 0.15, 0.0), seed=1)
    env.reset()
    args = (env._lower, env._upper, env._pieces, env._tips, env._work, env._holes, env._params)
    noise = np.random.default_rng(2).standard_normal((n, C.N_NOISE))
    state, out = env._state, env._out
    cmds = commands(n)
    C.advance(state, cmds[0], *args, noise[0], out)
    start = time.perf_counter()
    for c, z in zip(cmds, noise):
        C.advance(state, c, *args, z, out)
    return (time.perf_counter() - start) / n


def time_world_queries(n: int) -> float:
    env = env_registry.make("search", termination="budget", start=(0.01, 0.15, 0.0), seed=1)
    world = env.world
    x = np.array([0.01, 0.15, 0.0])
    wrench = np.array([3.0, 0.1, 0.0, 0.0, 0.0, 0.0])
    cmds = commands(n)
    start = time.perf_counter()
    for c in cmds:
        x = scripted_step(world, x, c * 0.01)
        world.contact_feature(x)
        world.socket_contact(x)
        world.is_connected(x)
        feature_from_wrench(wrench)
    return (time.perf_counter() - start) / n


def time_teachers(trials: int = 3) -> tuple[float, int]:
    """Seconds per step of teachers 1, 6, 7, 9 on sockets A and B (caches warmed first), and the steps."""
    import logging

    from pbdpomdp.envs.teachers import make_teacher
    from pbdpomdp.protocol import TrialSpec, run_trial

    logging.disable(logging.WARNING)
    teachers = [make_teacher(t) for t in (1, 6, 7, 9)]
    for teacher in teachers:  # warm the filters' likelihood tables of both worlds
        for socket in "AB":
            run_trial(teacher, TrialSpec(teacher.profile.teacher, "A", socket, 1, 1), np.random.SeedSequence(99),
                      time_limit=3.0)
    steps, start = 0, time.perf_counter()
    for teacher in teachers:
        for k in range(trials):
            spec = TrialSpec(teacher.profile.teacher, "A", "AB"[k % 2], k + 1, 1)
            steps += len(run_trial(teacher, spec, np.random.SeedSequence(0, spawn_key=(spec.teacher, k)),
                                   time_limit=120.0))
    return (time.perf_counter() - start) / steps, steps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--teachers", action="store_true", help="also time simulated teachers")
    parser.add_argument("--protocol", type=int, default=0, metavar="N", help="also run the protocol, N trials/socket")
    args = parser.parse_args()
    env_cost = time_env(args.steps)
    kernel_cost = time_kernel(args.steps)
    peer_cost = time_world_queries(max(args.steps // 40, 50))
    print(f"{'measure':<28}{'us/step':>10}")
    print(f"{'env.step (ours)':<28}{env_cost * 1e6:>10.1f}")
    print(f"{'advance kernel (ours)':<28}{kernel_cost * 1e6:>10.1f}")
    print(f"{'World queries (peer)':<28}{peer_cost * 1e6:>10.1f}")
    print(f"speed-up of env.step over the World-query step: {peer_cost / env_cost:.0f}x")
    print(f"1000 searches x 2000 steps: {env_cost * 2e6:.0f} s of world time on one core")
    if args.teachers:
        cost, steps = time_teachers()
        print(f"{'teacher + world (ours)':<28}{cost * 1e6:>10.1f}   ({steps} steps, 12 trials)")
    if args.protocol:
        from pbdpomdp.protocol import run_protocol

        start = time.perf_counter()
        demos = run_protocol(0, args.protocol, n_jobs=2)
        print(f"protocol, {len(demos)} trials ({demos.total_samples} samples) on 2 workers: "
              f"{time.perf_counter() - start:.1f} s")


if __name__ == "__main__":
    main()
