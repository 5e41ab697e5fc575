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


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("bench", help="run a benchmark and print its figures")
    parser.add_argument("name", choices=sorted(BENCHMARKS), help="which benchmark")
    parser.add_argument("--quick", action="store_true", help="a small, fast run")
    parser.add_argument("--json", type=Path, default=None, metavar="FILE", help="also write the figures as JSON")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing --json file")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    _checks.output_file(args.json, args.overwrite, "--json")
    module = importlib.import_module(f"pbdpomdp.benchmarks.{BENCHMARKS[args.name]}")
    options = {}
    if args.json is not None and "out_dir" in inspect.signature(module.run).parameters:
        options["out_dir"] = args.json.parent  # plots next to the JSON
    figures = module.run(quick=args.quick, progress=True, **options)
    print(module.format_table(figures))
    if args.json is not None:
        write_text(args.json, json.dumps(figures, indent=2))  # atomic: never a half-written file
        print(f"figures written to {args.json}")
    return 0
