"""The ``ballscrew`` command line (also ``python -m ballscrew_cosim.cosim``): the parser of every
command (one module each in this folder) and the entry point.

Errors in what the user asked for end in one line on stderr and exit status 2; every output path is
checked before any work (:mod:`..files.paths`); an internal error keeps its traceback (exit 1).
"""
from __future__ import annotations

import argparse
import sys

from ..files.atomic import WriteError
from ..fmi.errors import CosimError, FmuError
from . import bench, build, interop, paper, plant, run, simulate, ssp, sweep
from .argtypes import UsageError

#: The commands, in the order of ``ballscrew --help``.
COMMANDS = (build, ssp, plant, run, sweep, paper, bench, simulate, interop)


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit status 2
        print(f"{self.prog}: error: {message}", file=sys.stderr)
        raise SystemExit(2)


def parser() -> argparse.ArgumentParser:
    """The parser of every command; each sets ``func``, its command function."""
    top = _Parser(prog="ballscrew", description="Ball-screw stick-slip co-simulation on FMI 2.0")
    sub = top.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for command in COMMANDS:
        command.add_parser(sub)
    return top


def main(argv: list[str] | None = None) -> int:
    """Run the command line ``argv`` (default ``sys.argv[1:]``); the exit status."""
    args = parser().parse_args(argv)
    try:
        return args.func(args)
    except (UsageError, FmuError, CosimError) as exc:  # the user's input was refused; anything else is a bug
        print(f"ballscrew: error: {exc}", file=sys.stderr)
        return 2
    except WriteError as exc:  # the machine refused an output (full disk): neither bad input nor a bug
        print(f"ballscrew: error: {exc}", file=sys.stderr)
        return 1
