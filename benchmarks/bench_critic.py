"""Benchmark: fitted policy evaluation (Algorithm 1) of the LWR critic on 150,000 tuples.

Synthetic demonstrations in belief space b = [x, y, z (m), H (nats)], at the scale of the
chapter's data (about 150 searches at 100 Hz): each episode starts in the prior box, moves to the
wall at a few cm/s with a wandering lateral drift, slides on it toward the socket while the entropy
falls; 90 % reach the socket (reward 100, terminal), the others stop short. Critic as in the
chapter: kernel std 1 cm on position (and 0.5 nat on entropy), p = 16, gamma = 0.99.

Printed: the time to build the neighbour sets and hat matrices, the sweeps and their time, the
total, and how the value function ranks the successful episodes' starts above the failures'.
As a peer, the same fixed point solved directly by a sparse iterative solver (scipy's BiCGSTAB on
``(I - gamma M H') v = H' r``) is timed and compared.

Run: ``/work/venv/bin/python benchmarks/bench_critic.py [--tuples 150000]``.
"""
from __future__ import annotations

import argparse
import time

import numpy as np
import scipy.sparse as sparse
import scipy.sparse.linalg as splinalg

from pbdpomdp.policy.critic import CriticConfig, FittedPolicyEvaluation, Transitions


def synthetic_episodes(n_tuples: int, rng: np.random.Generator) -> tuple[list[np.ndarray], list[bool]]:
    episodes, success = [], []
    total = 0
    while total < n_tuples:
        T = int(rng.integers(600, 1800))
        T = min(T, n_tuples - total + 1) if n_tuples - total + 1 >= 2 else 2
        start = np.array([rng.uniform(0.40, 0.50), rng.uniform(-0.40, 0.40), rng.uniform(0.05, 0.20)])
        s = np.linspace(0.0, 1.0, T)[:, None]
        drift = np.cumsum(rng.normal(scale=0.002, size=(T, 3)), axis=0)
        drift -= s * drift[-1]  # a bridge: ends where it should
        reached = bool(rng.random() < 0.9)
        end = np.zeros(3) if reached else np.array([0.0, rng.uniform(-0.3, 0.3), rng.uniform(-0.15, 0.15)])
        wall = np.clip(s * 3.0, 0.0, 1.0)  # reach the wall in the first third
        position = np.empty((T, 3))
        position[:, 0] = start[0] * (1.0 - wall[:, 0])
        position[:, 1:] = start[1:] + (end[1:] - start[1:]) * s
        position += drift * np.array([0.2, 1.0, 1.0])
        position[:, 0] = np.maximum(position[:, 0], 0.0)
        entropy = -2.0 - 10.0 * s[:, 0] + rng.normal(scale=0.05, size=T)
        episodes.append(np.column_stack([position, entropy]))
        success.append(reached)
        total += T - 1
    return episodes, success


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tuples", type=int, default=150_000)
    parser.add_argument("--neighbours", type=int, default=16)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    episodes, success = synthetic_episodes(args.tuples, rng)
    transitions = Transitions.from_episodes(episodes, success, goal_reward=100.0)
    config = CriticConfig(bandwidth=(0.01, 0.01, 0.01, 0.5), n_neighbours=args.neighbours, gamma=0.99)

    start = time.perf_counter()
    critic = FittedPolicyEvaluation(config).fit(transitions)
    t_total = time.perf_counter() - start
    t_setup, t_sweeps = critic.timings_["hat_matrices"], critic.timings_["sweeps"]
    regressor = critic.regressor_

    # Peer: the same fixed point by a Krylov solver.
    start = time.perf_counter()
    hat_next = regressor.hat_matrix(transitions.next_beliefs)
    bootstrap = sparse.diags(config.gamma * (~transitions.terminal))
    system = sparse.identity(len(transitions), format="csr") - hat_next @ bootstrap
    solution, info = splinalg.bicgstab(system, hat_next @ transitions.rewards, rtol=1e-10, maxiter=2000)
    t_solver = time.perf_counter() - start
    gap = float(np.abs(solution - critic.next_values_).max())

    # Value 300 steps (3 s) before the end of each episode: high if it ended at the socket.
    last = np.flatnonzero(np.r_[transitions.episode[1:] != transitions.episode[:-1], True])
    probe = np.maximum(last - 300, 0)
    reached = np.array(success)[transitions.episode[last]]

    print(f"fitted policy evaluation: {len(transitions)} tuples, {len(episodes)} episodes, p={config.n_neighbours}")
    print(f"  neighbours + hat matrices: {t_setup:8.2f} s")
    print(f"  sweeps: {critic.n_sweeps_:5d} in {t_sweeps:8.2f} s ({t_sweeps / critic.n_sweeps_ * 1e3:.2f} ms/sweep)")
    print(f"  total fit():               {t_total:8.2f} s   converged={critic.converged_}")
    print(f"  residual first/last: {critic.residuals_[0]:.3g} / {critic.residuals_[-1]:.3g}")
    print(f"  peer (BiCGSTAB on the fixed point, info={info}): {t_solver:.2f} s, max |V_fpe - V_solver| = {gap:.3g}")
    print(
        f"  V 3 s before the end: {np.median(critic.values_[probe][reached]):.2f} (median, reached the socket, "
        f"100 * 0.99^300 = {100 * 0.99**300:.2f}) vs {np.median(critic.values_[probe][~reached]):.2f} (did not)"
    )


if __name__ == "__main__":
    main()
