"""`pbdpomdp bench pmf|filters`: speed and accuracy benchmarks, printed and written to JSON."""
from __future__ import annotations

import argparse
import importlib
import inspect
import json
from pathlib import Path

from pbdpomdp._atomic import write_text
from pbdpomdp.cli import _checks

#: benchmark name -> module in pbdpomdp.benchmarks exposing run(quick: bool) -> dict and format_table(dict) -> str
BENCHMARKS = {"pmf": "pmf", "filters": "filters"}

#: Where ``bench filters`` puts its plots without ``--json`` (next to the JSON with it).
DEFAULT_PLOTS = "filters-bench"


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("bench", help="run a benchmark and print its figures")
    parser.add_argument("name", choices=sorted(BENCHMARKS), help="which benchmark")
    parser.add_argument("--quick", action="store_true", help="a small, fast run")
    parser.add_argument("--json", type=Path, default=None, metavar="FILE", help="also write the figures as JSON")
    parser.add_argument("--workers", type=int, default=None, metavar="N",
                        help="processes running the filters (filters only; 1 to 4 x the cores, -1: all cores; "
                             "default 2, --quick: 1)")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing --json file (and plots)")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    workers = _checks.workers(args.workers)
    _checks.output_file(args.json, args.overwrite, "--json")
    module = importlib.import_module(f"pbdpomdp.benchmarks.{BENCHMARKS[args.name]}")
    parameters = inspect.signature(module.run).parameters
    options = {}
    if workers is not None:
        if "workers" not in parameters:
            raise ValueError(f"--workers: bench {args.name} runs in this process only")
        options["workers"] = workers
    if "out_dir" in parameters:
        # plots next to the JSON (else the module's default folder), checked like --json before the run
        from pbdpomdp.benchmarks.figures import PLOT_NAMES

        folder = args.json.parent if args.json is not None else Path(DEFAULT_PLOTS)
        _checks.output_dir(folder, "plot folder")
        for name in PLOT_NAMES:
            _checks.output_file(folder / name, args.overwrite, "plot")
        options["out_dir"] = folder
    figures = module.run(quick=args.quick, progress=True, **options)
    print(module.format_table(figures))
    if args.json is not None:
        write_text(args.json, json.dumps(figures, indent=2))  # atomic: never a half-written file
        print(f"figures written to {args.json}")
    return 0
