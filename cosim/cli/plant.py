"""``ballscrew plant``: the plant FMU alone on a sine torque, its stick-slip summary printed."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ...model.params import PRESETS, preset
from ..fmi.grid import Grid
from ..fmi.interrupt import interrupt_flag
from .argtypes import positive, refused
from .common import FMU_FOLDERS, PLANT_FMU


def add_parser(sub) -> None:
    plant = sub.add_parser("plant", help="run the plant FMU alone on a sine torque")
    plant.add_argument("--fmus", choices=list(FMU_FOLDERS), default="python",
                       help="python: dist/BallScrewPlant.fmu (default); native: dist/native/BallScrewPlant.fmu")
    plant.add_argument("--fmu", type=Path, default=None, help="a plant FMU (default: the --fmus one)")
    plant.add_argument("--preset", choices=list(PRESETS), default="dual-mode")
    plant.add_argument("--torque-factor", type=positive, default=2.0,
                       help="torque amplitude as a multiple of the breakaway torque (default 2)")
    plant.add_argument("--frequency", type=positive, default=1.0, help="[Hz] (default 1)")
    plant.add_argument("--stop-time", type=positive, default=2.0, help="[s] (default 2)")
    plant.add_argument("--step", type=positive, default=1e-4, help="communication step [s] (default 1e-4)")
    plant.set_defaults(func=command)


def command(args: argparse.Namespace) -> int:
    from ..loop.plant_run import run_plant

    fmu = args.fmu if args.fmu is not None else FMU_FOLDERS[args.fmus] / PLANT_FMU.name
    params = preset(args.preset)
    amplitude = args.torque_factor * params.breakaway_torque
    with refused():
        grid = Grid.of(0.0, args.stop_time, args.step)
    with interrupt_flag() as interrupted:  # a SIGTERM used to end it at once, its extraction left behind
        summary = run_plant(fmu, params, amplitude, args.frequency, args.stop_time, args.step, interrupted.is_set)
    print(f"plant FMU alone, preset {args.preset}: torque {amplitude:.4g} N.m "
          f"({args.torque_factor:g} x breakaway) at {args.frequency:g} Hz, {summary.steps} steps of {args.step:g} s")
    if interrupted.is_set():
        print(f"ballscrew: plant run interrupted at t = {grid.time(summary.steps):.9g} s: the summary is of the "
              f"steps so far", file=sys.stderr)
    print(f"  breakaway torque Kr*(1+A)*theta0 = {params.breakaway_torque:.4g} N.m, "
          f"breakaway travel lead*theta0 = {params.breakaway_travel * 1e9:.4g} nm")
    print(f"  stick/slip switches: {summary.switches}, time in stick: {100 * summary.stick_fraction:.1f} %")
    print(f"  max |x| = {summary.max_abs_x * 1e9:.4g} nm, final x = {summary.final_x * 1e9:.4g} nm")
    return interrupted.status if interrupted.is_set() else 0
