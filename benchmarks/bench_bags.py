"""Benchmark: writing and reading the demonstrations' ROS bags (``export_bags`` / ``import_bags``), s per bag.

``pbdpomdp demo`` writes its 300 simulated teachers' trials as ROS 1 bags and imports them back
(:mod:`pbdpomdp.io.rosbag`). This script times both on the same demonstrations — a saved DemoSet
(``--demos``) or the simulated teachers' protocol (``run_protocol(--seed, --trials)``, 20
demonstrations per trial) — for the working tree and for a peer commit (``--peer``, default
ca2d5a4, the code before the whole-stream message codec and the worker processes), each round in
a fresh subprocess per side (the peer's package extracted with ``git archive`` into a temporary
directory), the two alternating round by round (``--rounds``) so that both see the same load of the
shared machine; the best wall time of each figure over the rounds is printed, in s per bag, for
``n_jobs`` 1 and 2 (the peer has no ``n_jobs``: one process). Before the timed ``n_jobs=2`` runs, two
bags are written and read to start the workers (loky), and that start is reported on its own.

Identity check, every round: the bag files (every byte, ``index.json`` and ROS 2 metadata included)
and the imported demonstrations (every array's bytes and the JSON meta) are hashed, and the output
says whether the hashes agree over the rounds, the n_jobs and the two sides.

Measured on the shared 2-core machine (other engineers' jobs running: the load average is given),
40 demonstrations of ``run_protocol(0, 2)`` (mean 3,094 samples a bag), s per bag, best of the
alternating rounds, current / peer ca2d5a4 (one process) and the speed-up against the peer; three
runs of ``--rounds 3`` with ROS 1 bags (the CPU rows were added for the third) and one of
``--rounds 2 --format ros2``:

    ===================  ===================  ===================  ===================  ===================
    s per bag            ROS 1, load 1.7-2.8  ROS 1, load 1.7-3.1  ROS 1, load 1.9-2.8  ROS 2, load 1.2-1.5
    ===================  ===================  ===================  ===================  ===================
    export, n_jobs=1     0.079 / 0.242 x3.1   0.075 / 0.245 x3.2   0.073 / 0.222 x3.0   0.111 / 0.284 x2.6
    export, n_jobs=2     0.039         x6.3   0.071         x3.4   0.043         x5.2   0.061         x4.6
    export, CPU                                                    0.073 / 0.221 x3.0
    import, n_jobs=1     0.145 / 0.278 x1.9   0.138 / 0.306 x2.2   0.139 / 0.263 x1.9   0.076 / 0.231 x3.1
    import, n_jobs=2     0.070         x4.0   0.134         x2.3   0.068         x3.9   0.042         x5.5
    import, CPU                                                    0.138 / 0.262 x1.9
    ===================  ===================  ===================  ===================  ===================

In the second ROS 1 run another user's two processes took the cores during the n_jobs=2 runs (the
load rose to 3.1), hence the spread. The bag files and the imported demonstrations were identical
in every round of every run (to the peer's and between n_jobs). Starting the two workers cost
1.6-2.7 s, once a process (in the demo the simulation's loky workers are reused: there the first
bags cost about 0.5 s more). All 300 demonstrations of the lead's ``demos.npz`` (mean 2,845
samples; ``--peer '' --rounds 1``, load 1.5): export 0.073 (n_jobs=1) / 0.040 (n_jobs=2), import
0.152 / 0.083 s per bag, so the demo's two steps take about 12 + 25 s with its two workers, from
80 + 114 s. The import gains less than the export in one process: rosbags' ROS 1 reader, kept,
was half of its time before and is nearly all of it now.

What is left: writing, rosbags' ``Writer.write`` per message (about 7-10 us for ROS 1, its record
header built in Python) and the orientation's sequential quaternion product (a Python loop, kept for its
floats); reading, rosbags' ``AnyReader`` opening the bag (index, message definitions parsed) and
iterating its messages (a record header parsed in Python per message, about 12 us for ROS 1), then
the import's own interpolation and slerp. Neither container is replaced: real bags, read and written
by rosbags.

Run: ``/work/venv/bin/python benchmarks/bench_bags.py [--demos FILE.npz | --seed 0 --trials 2] [--count N]``
``[--format ros1|ros2] [--storage sqlite3|mcap] [--rounds 3] [--peer COMMIT]``.
"""
from __future__ import annotations

import argparse
import hashlib
import inspect
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _peer import tree_of  # benchmarks/_peer.py, beside this script

#: The code this optimisation started from.
PEER_COMMIT = "ca2d5a4"
JOBS = (1, 2)


def _bag_digest(folder: Path) -> str:
    """sha256 of every file under ``folder`` (relative names and bytes, in name order)."""
    digest = hashlib.sha256()
    for path in sorted(p for p in folder.rglob("*") if p.is_file()):
        digest.update(str(path.relative_to(folder)).encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def _demo_digest(demos) -> str:
    """sha256 of every demonstration's arrays (bytes) and meta (sorted JSON)."""
    digest = hashlib.sha256()
    for demo in demos:
        for name in ("time", "velocity", "angular_velocity", "wrench", "feature", "true_position", "belief"):
            value = getattr(demo, name)
            digest.update(b"-" if value is None else value.tobytes())
        digest.update(json.dumps([demo.meta, demo.edge_at, demo.connected_at], sort_keys=True).encode())
    return digest.hexdigest()


def measure(demos_path: str, work: str, fmt: str, storage: str) -> dict:
    """One round in this process: {"export N" / "import N": s per bag, "bags N" / "demos N": digests,
    "start N": s to start the workers, "package": where pbdpomdp came from}."""
    import pbdpomdp
    from pbdpomdp.io.dataset import DemoSet
    from pbdpomdp.io.rosbag import export_bags, import_bags

    demos = DemoSet.load(demos_path)
    parallel = "n_jobs" in inspect.signature(export_bags).parameters
    out: dict = {"package": os.path.dirname(pbdpomdp.__file__)}
    folder, scratch = Path(work) / "bags", Path(work) / "scratch"
    for n_jobs in JOBS:
        if n_jobs > 1 and not parallel:
            continue
        kwargs = {"n_jobs": n_jobs} if parallel else {}
        if n_jobs > 1:  # start the workers (and their imports) outside the timed runs
            start = time.perf_counter()
            export_bags(demos[:2], scratch, format=fmt, storage=storage, overwrite=True, **kwargs)
            import_bags([scratch], **kwargs)
            out[f"start {n_jobs}"] = time.perf_counter() - start
        shutil.rmtree(folder, ignore_errors=True)
        start, cpu = time.perf_counter(), time.process_time()
        export_bags(demos, folder, format=fmt, storage=storage, **kwargs)
        out[f"export {n_jobs}"] = (time.perf_counter() - start) / len(demos)
        out[f"cpu export {n_jobs}"] = (time.process_time() - cpu) / len(demos)
        start, cpu = time.perf_counter(), time.process_time()
        result = import_bags([folder], **kwargs)
        out[f"import {n_jobs}"] = (time.perf_counter() - start) / len(demos)
        out[f"cpu import {n_jobs}"] = (time.process_time() - cpu) / len(demos)
        result.raise_if_failed()
        out[f"bags {n_jobs}"], out[f"demos {n_jobs}"] = _bag_digest(folder), _demo_digest(result.demos)
    return out




def _round_in(tree: str, demos_path: str, work: str, fmt: str, storage: str) -> dict:
    env = {**os.environ, "PYTHONPATH": tree}
    out = subprocess.run([sys.executable, os.path.abspath(__file__), "--json", "--demos", demos_path, "--work", work,
                          "--format", fmt, "--storage", storage],
                         capture_output=True, text=True, check=True, env=env, cwd=tree)
    return json.loads(out.stdout.strip().splitlines()[-1])


def _demonstrations(args: argparse.Namespace, into: str) -> tuple[str, int, float]:
    """A DemoSet file of the demonstrations to write: (path, count, mean samples)."""
    from pbdpomdp.io.dataset import DemoSet

    if args.demos:
        demos = DemoSet.load(args.demos)
    else:
        from pbdpomdp.protocol import run_protocol

        print(f"simulating run_protocol({args.seed}, {args.trials}) ...", file=sys.stderr, flush=True)
        demos = run_protocol(args.seed, args.trials, n_jobs=2)
    if args.count:
        demos = demos[:args.count]
    path = os.path.join(into, "demos.npz")
    demos.save(path)
    return path, len(demos), demos.total_samples / len(demos)


def compare(args: argparse.Namespace) -> None:
    """Current tree vs ``args.peer``, alternating subprocess rounds; best of the rounds printed."""
    loads = [os.getloadavg()[0]]
    with tempfile.TemporaryDirectory(prefix="pbdpomdp_bags_") as tmp:
        demos_path, count, samples = _demonstrations(args, tmp)
        trees = {"current": tree_of(None, tmp)}
        if args.peer:
            trees["peer"] = tree_of(args.peer, os.path.join(tmp, "peer"))
        rounds: dict[str, list[dict]] = {side: [] for side in trees}
        for r in range(args.rounds):
            for side in (list(trees) if r % 2 == 0 else list(trees)[::-1]):
                # one folder for both sides: the imported meta names the bag files
                rounds[side].append(_round_in(trees[side], demos_path, os.path.join(tmp, "work"), args.format, args.storage))
                loads.append(os.getloadavg()[0])
    best = {side: {k: min(r[k] for r in runs) for k in runs[0] if k.split()[0] in ("export", "import", "start", "cpu")}
            for side, runs in rounds.items()}
    digests = {(side, k, r[k]) for side, runs in rounds.items() for r in runs for k in r if k.split()[0] in ("bags", "demos")}
    for kind in ("bags", "demos"):
        values = {d for _, k, d in digests if k.startswith(kind)}
        print(f"identity: {kind} {'identical' if len(values) == 1 else 'DIFFER'} over every round, n_jobs and side"
              f" ({len(values)} distinct digest{'s' if len(values) > 1 else ''})")
    print(f"bench_bags: {count} demonstrations (mean {samples:.0f} samples), {args.format}"
          f"{'/' + args.storage if args.format == 'ros2' else ''} bags; best wall time of {args.rounds} alternating "
          f"rounds, s per bag; current = working tree, peer = {args.peer or '-'}; load average "
          f"{min(loads):.1f}-{max(loads):.1f}")
    print(f"{'':22s}{'current':>10s}{'peer':>10s}{'speed-up':>10s}")
    peer = best.get("peer", {})
    for step in ("export", "import"):
        for key, label in ((f"{step} 1", f"{step}, n_jobs=1"), (f"{step} 2", f"{step}, n_jobs=2"),
                           (f"cpu {step} 1", f"{step}, n_jobs=1, CPU")):
            now, then = best["current"][key], peer.get(key)
            reference = peer.get(f"cpu {step} 1" if key.startswith("cpu") else f"{step} 1")  # vs one peer process
            print(f"{label:22s}{now:10.3f}{'-' if then is None else f'{then:.3f}':>10s}"
                  f"{'-' if reference is None else f'x{reference / now:.1f}':>10s}")
    print("(speed-ups against the peer's one process; CPU: this process's CPU time, which the other users of the "
          "machine do not inflate as much as wall time)")
    if "start 2" in best["current"]:
        print(f"(starting 2 workers and a first export + import of 2 bags: {best['current']['start 2']:.1f} s, once a process)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--demos", default=None, metavar="FILE.npz", help="a saved DemoSet (default: simulate)")
    parser.add_argument("--seed", type=int, default=0, help="run_protocol seed when simulating")
    parser.add_argument("--trials", type=int, default=2, help="run_protocol trials per socket (20 demonstrations each)")
    parser.add_argument("--count", type=int, default=None, metavar="N", help="only the first N demonstrations")
    parser.add_argument("--format", choices=("ros1", "ros2"), default="ros1")
    parser.add_argument("--storage", choices=("sqlite3", "mcap"), default="sqlite3", help="ROS 2 storage plugin")
    parser.add_argument("--rounds", type=int, default=3, help="alternating rounds of current and peer")
    parser.add_argument("--peer", default=PEER_COMMIT, metavar="COMMIT", help="commit measured side by side ('' for none)")
    parser.add_argument("--json", action="store_true", help="one round in this process, as a JSON line")
    parser.add_argument("--work", default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.json:
        print(json.dumps(measure(args.demos, args.work, args.format, args.storage)))
        return
    compare(args)


if __name__ == "__main__":
    main()
