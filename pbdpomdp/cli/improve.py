"""`pbdpomdp improve DATA.npz --rounds R --searches M --out DIR`: Q-EM improvement rounds from the policy's
own searches (:mod:`pbdpomdp.studies.improve`).

Round 0 is the Q-EM of DATA (a DemoSet with beliefs) with the studies' learning settings; each of the
R rounds runs M searches of the current policy in the kinematic world (socket A at the wall's centre,
the studies' rollout settings), adds them to the data and refits Q-EM warm-started from the previous
mixture. Writes ``DIR/round-<k>.npz`` (the library's policy files, as ``pbdpomdp learn`` writes) as
each round is done and ``DIR/summary.json`` (rewritten after each round), both atomically.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

SUMMARY = "summary.json"


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "improve", help="Q-EM improvement rounds from the policy's own searches",
        description="Learn Q-EM from DATA (round 0), then R rounds: M searches of the current policy from "
                    "starts drawn over the start region, added to the data, Q-EM refitted warm-started.",
    )
    parser.add_argument("data", type=Path, metavar="DATA.npz", help="DemoSet file (with beliefs)")
    parser.add_argument("--rounds", type=int, required=True, metavar="R", help="improvement rounds after round 0")
    parser.add_argument("--searches", type=int, required=True, metavar="M", help="searches of the policy per round")
    parser.add_argument("--out", type=Path, required=True, metavar="DIR",
                        help="folder for round-<k>.npz and summary.json")
    parser.add_argument("--seed", type=int, default=0, metavar="S", help="root seed of searches and EM (default 0)")
    parser.add_argument("--workers", type=int, default=1, metavar="W",
                        help="local worker processes for the searches (1 to 4 x the cores, -1: all cores)")
    parser.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT", help="run the searches on a Dask cluster")
    parser.add_argument("--keep-last", type=int, default=None, metavar="K",
                        help="keep only the last K rounds' searches (the original demonstrations always stay)")
    parser.add_argument("--bic", action="store_true", help="re-choose the number of Gaussians by BIC each round")
    parser.add_argument("--overwrite", action="store_true", help="replace the results of an earlier run in DIR")
    parser.set_defaults(func=run)


def _check(args: argparse.Namespace) -> None:
    """Every flag checked before any work (one line each)."""
    from pbdpomdp.cli import _checks

    for flag, value, low in (("--rounds", args.rounds, 1), ("--searches", args.searches, 1), ("--seed", args.seed, 0)):
        if value < low:
            raise ValueError(f"{flag} must be an integer >= {low}, got {value}")
    if args.keep_last is not None and args.keep_last < 1:
        raise ValueError(f"--keep-last must be an integer >= 1, got {args.keep_last}")
    args.workers = _checks.workers(args.workers)
    if not args.data.is_file():
        raise ValueError(f"DATA {args.data} is not a file")
    _checks.output_dir(args.out)
    if (args.out / SUMMARY).exists() and not args.overwrite:
        raise FileExistsError(f"--out {args.out} holds the results of an earlier run ({SUMMARY}); pass "
                              "--overwrite to replace them, or choose another --out")
    _checks.scheduler(args.scheduler)


def run(args: argparse.Namespace) -> int:
    _check(args)
    from pbdpomdp import __version__
    from pbdpomdp._atomic import make_dirs, write_text
    from pbdpomdp.io.dataset import DemoSet
    from pbdpomdp.studies.common.runner import Runner
    from pbdpomdp.studies.improve import RoundConfig, run_rounds

    demos = DemoSet.load(args.data)
    if len(demos) == 0:
        raise ValueError(f"DATA {args.data} holds no demonstration")
    out = args.out
    config = RoundConfig(searches=args.searches, keep_last=args.keep_last, choose_k=args.bic)
    summary = {"data": str(args.data), "seed": args.seed, "rounds": args.rounds, "searches": args.searches,
               "keep_last": args.keep_last, "bic": args.bic, "pbdpomdp": __version__, "done": []}

    def save(done) -> None:
        make_dirs(out, root=out.parent)  # only once round 0 is learned: bad data leaves no folder behind
        path = out / f"round-{done.index}.npz"
        done.policy.metadata.update(round=done.index, data=str(args.data), seed=args.seed)
        done.policy.save(path)
        record = done.summary()
        summary["done"].append({**record, "policy": path.name})
        write_text(out / SUMMARY, json.dumps(summary, indent=1), root=out)
        data = record["data"]
        found = (f"; its searches reached the socket {record['searches']['successes']}/{record['searches']['n']}"
                 if "searches" in record else "")
        print(f"pbdpomdp improve: round {done.index}: K={record['n_components']}, {data['demonstrations']} "
              f"demonstrations ({data['samples']} samples){found}; wrote {path}", flush=True)

    with Runner(workers=args.workers, scheduler=args.scheduler) as runner:
        run_rounds(demos, args.rounds, config, args.seed, runner, on_round=save)
    print(f"pbdpomdp improve: wrote {out / SUMMARY}")
    return 0
