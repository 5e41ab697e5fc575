"""Benchmark: wall time per search step of ``search_rollout`` (the studies' configuration), per policy.

Runs Experiment 1's three conditions with fixed seeds for GMM (a K = 40 mixture pointing at the socket,
built from fixed parameters), Greedy, Spiral, noisy Greedy and any saved GMM policies (``--policy``,
e.g. the studies' learned GMM and Q-EM), and prints the wall time per step (us),
the best of ``--repeat`` runs of the same rollouts (they are identical, so the best is the least
disturbed by the machine's load). Only the public API of the studies is used, so the same file runs
in another checkout: ``--peer DIR`` runs it there in a subprocess too (``cd DIR && python THIS``),
alternating ``--rounds`` times, and prints both side by side.

    python benchmarks/bench_search_step.py --peer /path/to/other/checkout --rounds 3
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

import numpy as np


def _gmm(k: int = 40, seed: int = 4):
    from pbdpomdp.policy.control import GMMPolicy
    from pbdpomdp.policy.gmm import GaussianMixture

    rng = np.random.default_rng(seed)
    x = rng.uniform([0.0, -0.15, -0.1], [0.1, 0.25, 0.2], (k, 3))
    v = -x + rng.normal(0, 0.1, (k, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    means = np.hstack([v, x, rng.uniform(-9, -5, (k, 1))])
    a = rng.normal(0, 1, (k, 7, 7)) * np.array([0.3, 0.3, 0.3, 0.05, 0.1, 0.1, 1.0])
    cov = a @ np.swapaxes(a, 1, 2) + 1e-3 * np.eye(7)
    return GMMPolicy(GaussianMixture.from_parameters(np.full(k, 1.0 / k), means, cov))


def _saved(path: str):
    from pbdpomdp.policy.control import GMMPolicy

    return GMMPolicy.load(path)


def measure(repeat: int, max_steps: int, policies: list[str]) -> dict:
    """{policy: [us per step, steps]} for this checkout (``policies``: saved GMM policies to add)."""
    try:
        from pbdpomdp.policy.registry import make as make_policy
    except ImportError:  # an older checkout (the peer)
        from pbdpomdp.policy.baselines import make_policy
    from pbdpomdp.studies import exp1
    try:
        from pbdpomdp.studies.common.search import RolloutSettings, search_rollout
    except ImportError:  # an older checkout (the peer)
        from pbdpomdp.studies.search import RolloutSettings, search_rollout

    settings = RolloutSettings(max_steps=max_steps)
    makers = {"GMM": _gmm, "Greedy": lambda: make_policy("greedy"), "Spiral": lambda: make_policy("spiral"),
              "noisy Greedy": lambda: make_policy("noisy-greedy"),
              **{f"saved {i}": (lambda path=path: _saved(path)) for i, path in enumerate(policies)}}
    figures = {}
    for name, make in makers.items():
        best, steps = np.inf, 0
        for run in range(repeat + 1):  # run 0 compiles and fills the caches: not counted
            total_steps, start = 0, time.perf_counter()
            for i, condition in enumerate(exp1.conditions()):
                result = search_rollout({"policy": make(), "condition": condition, "settings": settings},
                                        np.random.default_rng(100 + i))
                total_steps += result["steps"]
            elapsed = time.perf_counter() - start
            if run:
                best, steps = min(best, elapsed), total_steps
        figures[name] = [1e6 * best / steps, steps]
    return figures


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--max-steps", type=int, default=3000)
    parser.add_argument("--peer", help="another checkout to measure side by side")
    parser.add_argument("--rounds", type=int, default=1)
    parser.add_argument("--json", action="store_true", help="print one JSON line (used for the peer)")
    parser.add_argument("--policy", action="append", default=[], help="a saved GMMPolicy (.npz) to time too")
    args = parser.parse_args()
    if args.json:
        print(json.dumps(measure(args.repeat, args.max_steps, args.policy)))
        return
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    command = [sys.executable, os.path.abspath(__file__), "--json", "--repeat", str(args.repeat),
               "--max-steps", str(args.max_steps), *(f"--policy={os.path.abspath(p)}" for p in args.policy)]
    sides = {"this": here, **({"peer": os.path.abspath(args.peer)} if args.peer else {})}
    best: dict = {side: {} for side in sides}
    for _ in range(args.rounds):
        for side, folder in sides.items():
            out = subprocess.run(command, cwd=folder, check=True, capture_output=True, text=True).stdout
            for name, (us, steps) in json.loads(out.strip().splitlines()[-1]).items():
                previous = best[side].get(name, [np.inf, steps])
                best[side][name] = [min(previous[0], us), steps]
    print(f"load average {os.getloadavg()[0]:.1f}; us per step, best of {args.rounds} rounds x {args.repeat} runs")
    print(f"{'policy':14s}" + "".join(f"{side:>12s}" for side in sides) + ("   ratio  steps (this/peer)" if args.peer else ""))
    for name in best["this"]:
        row = f"{name:14s}" + "".join(f"{best[side][name][0]:12.1f}" for side in sides)
        if args.peer:
            row += f"   {best['this'][name][0] / best['peer'][name][0]:5.2f}  {best['this'][name][1]}/{best['peer'][name][1]}"
        print(row)


if __name__ == "__main__":
    main()
