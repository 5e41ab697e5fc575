"""Benchmark: throughput of a study's rollouts on a Dask LocalCluster with 1 and with 2 workers.

Runs the same fixed set of search rollouts (Greedy and Spiral from Experiment 1's conditions, short
budget) through :class:`pbdpomdp.studies.common.runner.Runner` on a real ``distributed.LocalCluster`` of one
single-threaded worker process, then of two, and prints rollouts per second and their ratio (the
target is >= 1.7x on this 2-core machine). The results of both runs are checked to be identical.
"""
from __future__ import annotations

import time

from distributed import LocalCluster

from pbdpomdp.policy import registry as policy_registry
from pbdpomdp.studies import exp1
from pbdpomdp.studies.common.runner import Runner
from pbdpomdp.studies.common.search import RolloutSettings, rollout_tasks


def throughput(n_workers: int, tasks) -> tuple[float, dict]:
    with LocalCluster(n_workers=n_workers, threads_per_worker=1, dashboard_address=None) as cluster:
        runner = Runner(scheduler=cluster.scheduler_address)
        runner.run(tasks[:n_workers], seed=1)  # warm-up: imports and numba compilation on every worker
        start = time.perf_counter()
        results = runner.run(tasks, seed=0)
        return len(tasks) / (time.perf_counter() - start), results


def main() -> None:
    policies = {"Greedy": policy_registry.make("greedy"), "Spiral": policy_registry.make("spiral")}
    tasks = rollout_tasks("bench", exp1.conditions(), policies, 4, RolloutSettings(max_steps=2000))
    one, results_one = throughput(1, tasks)
    two, results_two = throughput(2, tasks)
    assert results_one == results_two, "results differ between 1 and 2 workers"
    print(f"{len(tasks)} rollouts: 1 worker {one:.2f} rollouts/s, 2 workers {two:.2f} rollouts/s, "
          f"ratio {two / one:.2f}x (target >= 1.7x); results identical")


if __name__ == "__main__":
    main()
