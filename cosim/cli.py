"""The ``ballscrew`` command line (also ``python -m cosim``).

Errors in what the user asked for end in one line on stderr and exit status 2.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from model.params import PRESETS, preset

from .fmu import FmuError

DIST = Path("dist")


class UsageError(Exception):
    """A bad option value: reported as one line, exit status 2."""


def _cmd_build(args) -> int:
    from fmu_build.build import build_all

    for path in build_all(args.out):
        print(path)
    return 0


def _cmd_plant(args) -> int:
    from .plant_run import run_plant

    params = preset(args.preset)
    amplitude = args.torque_factor * params.breakaway_torque
    summary = run_plant(args.fmu, params, amplitude, args.frequency, args.stop_time, args.step)
    print(f"plant FMU alone, preset {args.preset}: torque {amplitude:.4g} N.m "
          f"({args.torque_factor:g} x breakaway) at {args.frequency:g} Hz, {summary.steps} steps of {args.step:g} s")
    print(f"  breakaway torque Kr*(1+A)*theta0 = {params.breakaway_torque:.4g} N.m, "
          f"breakaway travel lead*theta0 = {params.breakaway_travel * 1e9:.4g} nm")
    print(f"  stick/slip switches: {summary.switches}, time in stick: {100 * summary.stick_fraction:.1f} %")
    print(f"  max |x| = {summary.max_abs_x * 1e9:.4g} nm, final x = {summary.final_x * 1e9:.4g} nm")
    return 0


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not value > 0.0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"{text!r} must be a finite number > 0")
    return value


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit status 2
        print(f"{self.prog}: error: {message}", file=sys.stderr)
        raise SystemExit(2)


def parser() -> argparse.ArgumentParser:
    top = _Parser(prog="ballscrew", description="Ball-screw stick-slip co-simulation on FMI 2.0")
    sub = top.add_subparsers(dest="command", required=True, parser_class=_Parser)

    build = sub.add_parser("build", help="build the FMUs into dist/")
    build.add_argument("--out", type=Path, default=DIST, help="output folder (default: dist/)")
    build.set_defaults(func=_cmd_build)

    plant = sub.add_parser("plant", help="run the plant FMU alone on a sine torque")
    plant.add_argument("--fmu", type=Path, default=DIST / "BallScrewPlant.fmu")
    plant.add_argument("--preset", choices=list(PRESETS), default="dual-mode")
    plant.add_argument("--torque-factor", type=_positive, default=2.0,
                       help="torque amplitude as a multiple of the breakaway torque (default 2)")
    plant.add_argument("--frequency", type=_positive, default=1.0, help="[Hz] (default 1)")
    plant.add_argument("--stop-time", type=_positive, default=2.0, help="[s] (default 2)")
    plant.add_argument("--step", type=_positive, default=1e-4, help="communication step [s] (default 1e-4)")
    plant.set_defaults(func=_cmd_plant)
    return top


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        return args.func(args)
    except (UsageError, FmuError, KeyError, ValueError) as exc:
        message = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
        print(f"ballscrew: error: {message}", file=sys.stderr)
        return 2
