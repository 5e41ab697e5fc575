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
COMMANDS: tuple[str, ...] = ("demo", "study", "learn", "improve", "data", "bench")


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line (argparse prints the whole usage first)."""

    def error(self, message: str):  # noqa: D102 - argparse's hook
        self.exit(2, f"{self.prog}: error: {' '.join(message.split())} (see {self.prog} --help)\n")


def one_line(message: object) -> str:
    """A message (or an error's) on one line: whitespace and line breaks collapsed to single spaces (some
    errors of the bag reader quote a YAML document or a message definition); a KeyError's repr quotes
    are dropped, and an empty message is the error's type name."""
    if isinstance(message, KeyError) and message.args:
        text = str(message.args[0])
    else:
        text = str(message)
    return " ".join(text.split()) or (type(message).__name__ if isinstance(message, BaseException) else "")


def build_parser() -> argparse.ArgumentParser:
    """Return the top-level parser with every registered subcommand."""
    parser = _Parser(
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
    except (ValueError, OSError, KeyError) as error:
        # Bad input, or a file that cannot be read or written, is reported as one clear line, not a
        # traceback (house rule: clear errors). OSError covers a full disk or a folder made read-only
        # while the command ran (the flags themselves are checked before any work).
        print(f"pbdpomdp {args.command}: error: {one_line(error)}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
