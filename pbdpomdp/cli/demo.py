"""`pbdpomdp demo`: the whole method in one command, through the same path as real recordings.

1. simulate the ten blindfolded teachers (the protocol of §4.3.1),
2. write every trial as a ROS 1 bag, exactly as a lab would record it,
3. import the bags (wrench + pose topics -> velocities, features, beliefs by the point-mass filter),
4. learn the GMM policy (EM) and the Q-EM policy (critic + TD-weighted EM) from socket A,
5. run Experiment 1 (Center, Left, Right) with GMM, Q-EM, Greedy and Spiral,
6. print the distances and the verdict on the thesis's central claim, and write report + figures.

The default run has the thesis's counts (15 trials per teacher and socket, 25 searches per policy and
condition), so it reproduces ``pbdpomdp study exp1`` of the same seed through the bag import path;
``--trials`` and ``--runs`` make it smaller, ``--quick`` is a smoke run.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path


TRIALS, RUNS = 15, 25


def _positive(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text}")
    return value


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("demo", help="teachers -> ROS bags -> import -> GMM/Q-EM -> Experiment 1")
    parser.add_argument("--out", type=Path, default=Path("pbdpomdp-demo"), metavar="DIR",
                        help="output folder (default ./pbdpomdp-demo)")
    parser.add_argument("--quick", action="store_true", help="a smoke run (1 trial per teacher, 2 searches, EM on 5,000 policy samples; under a minute, numba compilation included)")
    parser.add_argument("--seed", type=int, default=0, help="root seed")
    parser.add_argument("--trials", type=_positive, default=None, metavar="N",
                        help=f"trials per teacher and socket (default {TRIALS}, the thesis's protocol; --quick: 1)")
    parser.add_argument("--runs", type=_positive, default=None, metavar="N",
                        help=f"searches per policy and condition (default {RUNS}, the thesis's; --quick: 2)")
    parser.add_argument("--workers", type=int, default=2, metavar="N",
                        help="worker processes (1 to 4 x the cores, -1: all cores; default 2)")
    parser.add_argument("--overwrite", action="store_true", help="replace the files of an earlier demo in --out")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from pbdpomdp.io.rosbag import ImportOptions, export_bags, import_bags
    from pbdpomdp.protocol import run_protocol
    from pbdpomdp.studies import exp1
    from pbdpomdp.studies.common.runner import Runner
    from pbdpomdp.studies.common.search import RolloutSettings, learn_gmm_qem, search_filter, search_grid
    from pbdpomdp.world import World

    from pbdpomdp._atomic import write_text
    from pbdpomdp.cli import _checks

    out: Path = args.out
    args.workers = _checks.workers(args.workers)
    _checks.output_dir(out)
    if out.exists() and any(out.iterdir()) and not (out / "demo.json").exists():
        raise ValueError(f"{out} exists and is not a pbdpomdp demo folder: choose another --out")
    if (out / "demo.json").exists() and not args.overwrite:
        raise FileExistsError(f"--out {out} holds an earlier demo (pass --overwrite to replace it)")
    out.mkdir(parents=True, exist_ok=True)
    trials = args.trials or (1 if args.quick else TRIALS)
    runs = args.runs or (2 if args.quick else RUNS)
    settings = RolloutSettings(max_steps=2500 if args.quick else 8000)
    # --quick learns from few policy samples, as the studies' quick runs do (EM's cost is per sample).
    em_samples = exp1.Config.quick().em_samples if args.quick else exp1.Config().em_samples
    started = time.time()

    print(f"[1/5] simulating 10 teachers x {trials} trials x 2 sockets ...", flush=True)
    demos = run_protocol(args.seed, trials, n_jobs=args.workers)
    print(f"      {len(demos)} demonstrations, {sum(d.meta['success'] for d in demos)} connected")

    bags = out / "bags"
    print(f"[2/5] writing ROS 1 bags into {bags} ...", flush=True)
    with tqdm(total=len(demos), unit="bag", leave=False) as bar:
        export_bags(demos, bags, format="ros1", overwrite=True, progress=bar.update, n_jobs=args.workers)

    print("[3/5] importing the bags (beliefs replayed by the point-mass filter) ...", flush=True)
    with tqdm(total=len(demos), unit="bag", leave=False) as bar:
        imported = import_bags([bags], ImportOptions(), progress=bar.update, n_jobs=args.workers)
    imported.raise_if_failed()
    socket_a = imported.demos.select(socket="A")
    pmf = search_filter(World.default("A"), search_grid())  # the studies' filter (belief model defaults)
    socket_a = socket_a.with_beliefs(pmf, n_jobs=args.workers)
    socket_a.save(out / "socket_a_demonstrations.npz")

    print(f"[4/5] learning GMM and Q-EM from {len(socket_a)} socket-A demonstrations ...", flush=True)
    learned = learn_gmm_qem(socket_a, args.seed, em_samples=em_samples, n_jobs=args.workers)
    learned["GMM"].save(out / "policy_gmm.npz")
    learned["Q-EM"].save(out / "policy_qem.npz")

    print(f"[5/5] Experiment 1: {runs} searches per policy and condition ...", flush=True)
    config = dataclasses.replace(exp1.Config(), seed=args.seed, runs=runs, trials_per_socket=trials,
                                 settings=settings, em_samples=em_samples)
    bar = tqdm(total=0, unit="search", leave=False)

    def progress(done: int, total: int) -> None:
        bar.total = total
        bar.n = done
        bar.refresh()

    runner = Runner(workers=args.workers, store=out / "exp1" / "rollouts", progress=progress)
    results = exp1.run(config, runner=runner, learned=learned)
    bar.close()
    results.sections.append(("Demo", f"Policies learned from {len(socket_a)} socket-A demonstrations imported "
                                     f"from ROS 1 bags written by the simulated teachers ({len(demos)} trials)."))
    files = results.save(out / "exp1", n_jobs=args.workers)

    print()
    print(results.summary_markdown().split("\n\nPairwise")[0])
    print()
    verdicts = [f for f in results.findings if f.claim.endswith("Q-EM travels less than GMM")]
    everywhere = all(f.verdict == "reproduced" for f in verdicts)
    for f in verdicts:
        print(f"  {f.claim}: {f.verdict} ({f.detail})")
    by_verdict = {v: [f.claim.split(":")[0] for f in verdicts if f.verdict == v]
                  for v in ("reproduced", "partly", "not reproduced")}
    print(f"Q-EM travels less than GMM: {'reproduced' if everywhere else 'not reproduced'}"
          + ("" if everywhere else " in every condition at p < 0.05 ("
             + "; ".join(f"{v}: {', '.join(c)}" for v, c in by_verdict.items() if c) + ")"))
    write_text(out / "demo.json", json.dumps({
        "seed": args.seed, "trials_per_socket": trials, "runs": runs, "seconds": time.time() - started,
        "q_em_less_than_gmm": everywhere}), root=out)
    report = next(f for f in files if Path(f).name == "report.md")
    print(f"report: {report}  ({time.time() - started:.0f} s)")
    return 0

