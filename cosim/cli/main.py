"""The ``ballscrew`` command line (also ``python -m ballscrew_cosim.cosim``): the parser of every
command (one module each in this folder) and the entry point.

Errors in what the user asked for end in one line on stderr and exit status 2; every output path is
checked before any work (:mod:`..files.paths`); an internal error keeps its traceback (exit 1).
"""
from __future__ import annotations

import argparse
import sys

from ..files.atomic import WriteError
from ..files.csv_text import WRITE_BYTES
from ..fmi.errors import ConfigError, CosimError, FmuError
from ..fmi.memory import set_aside
from . import bench, build, interop, paper, plant, run, simulate, ssp, sweep
from .argtypes import UsageError

#: The option of each argument of the library that a :class:`~..fmi.errors.ConfigError` may name: the
#: library's messages speak of its own arguments, the command line of its options.
OPTIONS = {"step": "--step", "stop_time": "--stop-time", "start_time": "--start-time",
           "loop_iterations": "--loop-iterations", "loop_tolerance": "--loop-tolerance",
           "integer_to_real": "--integer-to-real", "tolerance": "--tolerance", "min_step": "--min-step",
           "max_step": "--max-step", "error_scales": "--error-scale", "refine": "--refine", "input": "--input",
           "interpolation": "--interpolation", "algorithm": "--algorithm", "record": "--record",
           "start_values": "--set", "connections": "--connect", "fmus": "--fmu"}


def refusal(exc: Exception) -> str:
    """The one line of a refusal: a :class:`~..fmi.errors.ConfigError` names the option of the argument
    it refuses, unless its message already does."""
    option = OPTIONS.get(exc.argument) if isinstance(exc, ConfigError) and exc.argument else None
    return f"{option}: {exc}" if option and option not in str(exc) else str(exc)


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
    """Run the command line ``argv`` (default ``sys.argv[1:]``); the exit status. Every command writes
    its results with the table writer: its working memory is set aside from the start, so that the
    memory rules refuse a run whose rows would then not be written."""
    args = parser().parse_args(argv)
    try:
        with set_aside(WRITE_BYTES):
            return args.func(args)
    except (UsageError, FmuError, CosimError) as exc:  # the user's input was refused; anything else is a bug
        print(f"ballscrew: error: {refusal(exc)}", file=sys.stderr)
        return 2
    except WriteError as exc:  # the machine refused an output (full disk): neither bad input nor a bug
        print(f"ballscrew: error: {exc}", file=sys.stderr)
        return 1
