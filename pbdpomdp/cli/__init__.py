"""The `pbdpomdp` command line: one module per subcommand group, each with `register(subparsers)`.

A subcommand module defines ``register(subparsers) -> None``, which adds its parser(s) and sets
``func`` (a callable taking the parsed ``argparse.Namespace`` and returning an exit code) with
``parser.set_defaults(func=...)``. To add a command, add its module name to ``COMMANDS``.
Progress bars and printing belong here, never in the library (docs/architecture.md, house rule 9).
"""
from __future__ import annotations

import argparse
import importlib
import logging
import sys
import warnings
from collections.abc import Sequence

from pbdpomdp import __version__

#: Sub-modules of ``pbdpomdp.cli`` that register subcommands, in the order ``--help`` lists them.
COMMANDS: tuple[str, ...] = ("demo", "study", "learn", "data", "bench")


def one_line(message: object) -> str:
    """``str(message)`` on one line: its lines stripped and joined by spaces (some errors of the bag
    reader quote a YAML document or a message definition; a user's error stays one line)."""
    return " ".join(part.strip() for part in str(message).splitlines() if part.strip())


def build_parser() -> argparse.ArgumentParser:
    """Return the top-level parser with every registered subcommand."""
    parser = argparse.ArgumentParser(
        prog="pbdpomdp",
        description="Learn haptic search policies from demonstrations in belief space (RL-PbD-POMDP).",
    )
    parser.add_argument("--version", action="version", version=f"pbdpomdp {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="log debug messages")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(f"pbdpomdp.cli.{name}").register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``pbdpomdp`` console script; returns the process exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )
    if not args.verbose:
        # loky replaces a worker whose memory grew by 300 MB since its first task and says so with this
        # warning; ours grow by the point-mass filter's likelihood-table caches (up to 64 tables of
        # 2.3 MB per grid), not a leak, and the replacement loses no work (the worker exits between
        # tasks). Shown with --verbose.
        warnings.filterwarnings("ignore", message="A worker stopped while some jobs were given to the executor",
                                category=UserWarning)
    if getattr(args, "func", None) is None:
        parser.print_help()
        return 0 if args.command is None else 2
    try:
        return int(args.func(args) or 0)
    except (ValueError, FileNotFoundError, FileExistsError, KeyError) as error:
        # Bad input is reported as one clear line, not a traceback (house rule: clear errors).
        print(f"pbdpomdp {args.command}: error: {one_line(error)}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
