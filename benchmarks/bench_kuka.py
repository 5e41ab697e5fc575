"""Benchmark: speed of the controlled KUKA / hand-held simulation against real time, on one core.

Each control step (0.01 s) is ten 1 ms MuJoCo steps (implicitfast, elliptic cones), each with the
1 kHz torque loop (Eq. 4.5.6 + hybrid force law): Jacobian, sensor, reference, torques. Scenarios
(the plug starts 3 cm in front of the wall, 8 cm to the right of socket A):

* free:    moving in free space (no contacts);
* contact: pressed on the wall at 3 N and sliding along it toward the socket (12 pin contacts);
* search:  a connection-phase-like rollout: approach, slide into the socket's edge, stop;
* handheld: the teachers' free plug, same scenarios as "contact".

Printed per scenario: simulated seconds per wall-clock second ("x real time"; the issue asks >= 10),
the best of ``--repeat`` runs (the machine is shared).
As peers in the same run: the bare MuJoCo model stepped with ``mj_step`` and no controller (the upper
bound the loop's Python overhead is measured against), and the torque loop's NumPy twin instead of
the numba kernel.

Run: ``/work/venv/bin/python benchmarks/bench_kuka.py [--seconds 10]``.
"""
from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from pbdpomdp.envs.kuka import make_env  # noqa: E402


def _pin_to_one_core() -> str:
    try:
        core = sorted(os.sched_getaffinity(0))[0]
        os.sched_setaffinity(0, {core})
        return f"pinned to core {core}"
    except (AttributeError, OSError):
        return "not pinned (no sched_setaffinity)"


def _commands(scenario: str, steps: int):
    """The command sequence of a scenario: (steps, 3) m/s."""
    commands = np.zeros((steps, 3))
    if scenario == "free":
        phase = np.arange(steps) * 0.01
        commands[:, 1] = 0.01 * np.sin(phase)
        commands[:, 2] = 0.01 * np.cos(phase)
    elif scenario in ("contact", "handheld"):
        commands[:, 0] = -0.02  # reach the wall (then the force law holds x)
        commands[200:, 1] = 0.005 * np.sign(np.sin(np.arange(steps - 200) * 0.01 * 0.3))  # back and forth
    elif scenario == "search":
        commands[:, 0] = -0.02
        commands[150:, 1] = 0.01  # toward the socket's edge
    return commands


def time_env(name: str, scenario: str, seconds: float, backend: str = "numba") -> tuple[float, int]:
    env = make_env(name, socket="A", seed=0, backend=backend, time_limit=seconds + 1.0)
    env.reset()
    env.step(np.zeros(3))  # compile / warm up
    env.reset()
    steps = int(round(seconds / 0.01))
    commands = _commands(scenario, steps)
    contacts = 0
    start = time.perf_counter()
    for command in commands:
        env.step(command)
        contacts = max(contacts, env.physics.data.ncon)
    elapsed = time.perf_counter() - start
    if env.failed:
        raise RuntimeError(f"{name}/{scenario}: simulation failed: {env.failure_reason}")
    return seconds / elapsed, contacts


def time_bare_mujoco(seconds: float) -> float:
    """Peer: the same arm model pressed on the wall by constant torques, stepped by mj_step alone."""
    env = make_env("kuka-socket", socket="A", seed=0)
    env.reset()
    for _ in range(200):
        env.step(np.array([-0.02, 0.0, 0.0]))
    model, data = env.physics.model.ptr, env.physics.data.ptr
    steps = int(round(seconds / model.opt.timestep))
    start = time.perf_counter()
    mujoco.mj_step(model, data, steps)
    return seconds / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="simulated seconds per scenario")
    parser.add_argument("--repeat", type=int, default=3, help="runs per scenario; the best is printed")
    args = parser.parse_args()
    print(f"bench_kuka: 1 kHz physics + torque loop, 100 Hz control; {_pin_to_one_core()}; "
          f"mujoco {mujoco.__version__}")
    rows = [("kuka-socket", "free"), ("kuka-socket", "contact"), ("kuka-socket", "search"),
            ("handheld-socket", "handheld")]
    print(f"{'environment':<18}{'scenario':<10}{'backend':<8}{'max contacts':>13}{'x real time':>13}")
    worst = np.inf
    for name, scenario in rows:
        factor, contacts = max(time_env(name, scenario, args.seconds) for _ in range(args.repeat))
        worst = min(worst, factor)
        print(f"{name:<18}{scenario:<10}{'numba':<8}{contacts:>13d}{factor:>13.1f}")
    factor, contacts = max(time_env("kuka-socket", "contact", args.seconds, backend="numpy")
                           for _ in range(args.repeat))
    print(f"{'kuka-socket':<18}{'contact':<10}{'numpy':<8}{contacts:>13d}{factor:>13.1f}   (peer: NumPy twin of the loop)")
    bare = max(time_bare_mujoco(args.seconds) for _ in range(args.repeat))
    print(f"{'bare mj_step':<18}{'contact':<10}{'-':<8}{'':>13}{bare:>13.1f}   (peer: MuJoCo alone, no controller)")
    verdict = "meets" if worst >= 10.0 else "MISSES"
    print(f"slowest controlled scenario: {worst:.1f}x real time on one core ({verdict} the >= 10x target)")


if __name__ == "__main__":
    main()
