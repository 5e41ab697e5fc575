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

Peer commit (``--peer COMMIT``): the same scenarios, and one full connection-study rollout
(``pbdpomdp.studies.connection.robot_rollout``, Greedy on socket A, default ConnectionSettings, seed 1,
2,111 control steps; its env.step share timed by a wrapper), measured in CPU ms per control step of
this thread, for the current tree and for ``COMMIT`` extracted with ``git archive`` into a temporary
directory, each in its own subprocess running this script with ``--json``; the two alternate round by
round (``--repeat`` rounds, the best of each kept), so that both see the same load of the shared
machine.

Measured against e1132e6 (the code before the control step's Python overhead was cut; results
bit-identical) with ``--peer e1132e6 --seconds 10 --repeat 5`` on the shared 2-core machine (load
average 3-4; two runs, CPU ms per control step, current / peer):

    ==============================  ===================  ===================  =============
    scenario                        run 1                run 2                speed-up
    ==============================  ===================  ===================  =============
    kuka-socket free                0.287 / 0.658        0.309 / 0.736        2.3-2.4x
    kuka-socket contact             0.595 / 0.968        0.640 / 1.215        1.6-1.9x
    kuka-socket search              0.591 / 0.893        0.611 / 1.232        1.5-2.0x
    handheld-socket                 0.524 / 0.896        0.593 / 0.934        1.6-1.7x
    kuka-socket contact, NumPy twin 1.823 / 2.039        1.717 / 1.938        1.1x
    robot_rollout (whole step)      0.748 / 1.164        0.737 / 1.217        1.6x
    robot_rollout, env.step share   0.311 / 0.634        0.314 / 0.718        2.0-2.3x
    ==============================  ===================  ===================  =============

What is left of a step: MuJoCo's mj_step1/mj_step2 (about half of a contact step at 1 ms, 10 substeps),
the numba kernel's dispatch (24 arguments, ~4 us a call), mj_jacSite, the projector's LAPACK solve,
the noise draws and the observation's arrays.

Run: ``/work/venv/bin/python benchmarks/bench_kuka.py [--seconds 10] [--repeat 3] [--peer COMMIT]``.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from pbdpomdp.envs.kuka import make_env  # noqa: E402

from _peer import tree_of  # noqa: E402  (benchmarks/_peer.py, beside this script)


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


def cpu_per_step(name: str, scenario: str, seconds: float, backend: str = "numba") -> float:
    """CPU ms (this thread) per control step of a scenario (one run)."""
    env = make_env(name, socket="A", seed=0, backend=backend, time_limit=seconds + 1.0)
    env.reset()
    env.step(np.zeros(3))  # compile / warm up
    env.reset()
    commands = _commands(scenario, int(round(seconds / 0.01)))
    start = time.thread_time()
    for command in commands:
        env.step(command)
    elapsed = time.thread_time() - start
    if env.failed:
        raise RuntimeError(f"{name}/{scenario}: simulation failed: {env.failure_reason}")
    return 1e3 * elapsed / len(commands)


def cpu_rollout() -> tuple[float, float, int]:
    """One connection-study robot rollout: (CPU ms per control step, of which env.step, steps)."""
    from pbdpomdp.envs.kuka import env as kuka_env
    from pbdpomdp.studies import connection
    from pbdpomdp.studies.common.search import baseline_policies

    params = {"socket": "A", "settings": connection.ConnectionSettings(), "policy": baseline_policies()["Greedy"],
              "wrench_policy": None}
    spent = [0.0]
    step = kuka_env.SocketEnvironment.step

    def timed(self, action):
        t0 = time.thread_time()
        try:
            return step(self, action)
        finally:
            spent[0] += time.thread_time() - t0

    kuka_env.SocketEnvironment.step = timed
    try:
        start = time.thread_time()
        out = connection.robot_rollout(params, np.random.default_rng(1))
        elapsed = time.thread_time() - start
    finally:
        kuka_env.SocketEnvironment.step = step
    return 1e3 * elapsed / out["steps"], 1e3 * spent[0] / out["steps"], int(out["steps"])


PEER_ROWS = (("kuka-socket", "free", "numba"), ("kuka-socket", "contact", "numba"), ("kuka-socket", "search", "numba"),
             ("handheld-socket", "handheld", "numba"), ("kuka-socket", "contact", "numpy"))


def measure_round(seconds: float) -> dict:
    """One round of the peer comparison: {row: ms/step} and the rollout's figures."""
    cpu_per_step("kuka-socket", "free", 0.2)  # numba caches, imports
    out = {"/".join(row): cpu_per_step(row[0], row[1], seconds, row[2]) for row in PEER_ROWS}
    out["rollout"], out["rollout env.step"], out["rollout steps"] = cpu_rollout()
    return out




def _round_in(tree: str, seconds: float) -> dict:
    env = {**os.environ, "PYTHONPATH": tree}
    out = subprocess.run([sys.executable, os.path.abspath(__file__), "--json", "--seconds", str(seconds)],
                         capture_output=True, text=True, check=True, env=env, cwd=tree)
    return json.loads(out.stdout.strip().splitlines()[-1])


def compare_with_peer(commit: str, seconds: float, repeat: int) -> None:
    """Current tree vs ``commit``, alternating subprocess rounds; best of ``repeat`` printed."""
    with tempfile.TemporaryDirectory(prefix="pbdpomdp_peer_") as tmp:
        trees = {"current": tree_of(None, tmp), "peer": tree_of(commit, tmp)}
        best: dict[str, dict] = {"current": {}, "peer": {}}
        for r in range(repeat):
            for side in (("current", "peer") if r % 2 == 0 else ("peer", "current")):
                for key, value in _round_in(trees[side], seconds).items():
                    best[side][key] = min(best[side].get(key, np.inf), value)
    print(f"bench_kuka --peer: CPU ms per control step (this thread), best of {repeat} alternating rounds, "
          f"{seconds:g} s simulated per scenario; current = working tree, peer = {commit}; {_pin_to_one_core()}")
    print(f"{'scenario':<34}{'current':>10}{'peer':>10}{'speed-up':>10}")
    for key in [*("/".join(row) for row in PEER_ROWS), "rollout", "rollout env.step"]:
        now, then = best["current"][key], best["peer"][key]
        print(f"{key:<34}{now:>10.3f}{then:>10.3f}{then / now:>9.2f}x")
    print(f"(rollout: robot_rollout Greedy, socket A, seed 1, {int(best['current']['rollout steps'])} steps now, "
          f"{int(best['peer']['rollout steps'])} at the peer; 'env.step' is its share in SocketEnvironment.step)")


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
    parser.add_argument("--peer", default=None, metavar="COMMIT",
                        help="compare CPU ms/step with this commit side by side (e.g. e1132e6)")
    parser.add_argument("--json", action="store_true", help="one round of the peer comparison as a JSON line")
    args = parser.parse_args()
    if args.json:
        _pin_to_one_core()
        print(json.dumps(measure_round(args.seconds)))
        return
    if args.peer:
        compare_with_peer(args.peer, args.seconds, args.repeat)
        return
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
