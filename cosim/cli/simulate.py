"""``ballscrew simulate``: any FMI 2.0 CS system from ``--fmu``/``--connect``/``--set`` or an SSP
archive, whose components, connections, start values and start and stop times the options extend and
override (:meth:`..fmi.system.System.extended`, the rule the SSP runner's system follows too).

Ctrl-C writes the rows computed so far with a final comment line (exit 130)."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from ..files.atomic import after_written
from ..files.values import parse_pairs
from ..fmi.errors import ConfigError
from ..fmi.interrupt import interrupt_flag
from ..fmi.simulate import SystemSpec
from ..fmi.values import value_from_text
from .argtypes import UsageError, finite, natural, output_path, positive, refused
from .common import add_controlled_options, check_outputs, controlled_options, write_summary


def add_parser(sub) -> None:
    simulate = sub.add_parser("simulate", help="co-simulate any FMI 2.0 CS FMUs, or an SSP file (fixed or "
                                               "accuracy-controlled steps)")
    simulate.add_argument("system", nargs="?", type=Path, default=None, metavar="SYSTEM.ssp",
                          help="an SSP 1.0 archive: components, connections, parameter bindings, start and stop "
                               "time; --fmu, --connect, --set, --start-time and --stop-time extend or override it")
    simulate.add_argument("--fmu", action="append", default=[], metavar="NAME=PATH",
                          help="an FMU instance (repeatable; the order is the Gauss-Seidel order; with an SSP: "
                               "replaces the FMU of an instance of that name, else is added after its components)")
    simulate.add_argument("--connect", action="append", nargs=2, default=[], metavar=("SRC", "DST"),
                          help="connect output SRC to input DST, as NAME.VAR (repeatable; replaces an SSP's "
                               "connection to DST)")
    simulate.add_argument("--set", action="append", default=[], metavar="NAME.VAR=VALUE",
                          help="a start value (repeatable): Real a number, Integer an integer, Boolean "
                               "true/false/1/0, String the text, Enumeration an item name or value; overrides an SSP's")
    simulate.add_argument("--input", type=Path, default=None, metavar="TABLE.csv",
                          help="a time table of inputs: a time column and NAME.VAR columns")
    simulate.add_argument("--interpolation", choices=["linear", "hold"], default="linear",
                          help="of the table's Real inputs (others always hold; default linear)")
    simulate.add_argument("--parameter-set", default=None, metavar="NAME", help="the SSP's parameter set to apply")
    simulate.add_argument("--start-time", type=finite, default=None, metavar="T0",
                          help="[s] (default: the SSP's, else the FMUs' DefaultExperiment, else 0)")
    simulate.add_argument("--stop-time", type=finite, default=None, metavar="T",
                          help="[s] (default: the SSP's, else the earliest DefaultExperiment stop time, else T0 + 1)")
    simulate.add_argument("--step", type=positive, default=None, metavar="H",
                          help="communication step [s] (default: the smallest DefaultExperiment step size)")
    simulate.add_argument("--algorithm", choices=["gauss-seidel", "jacobi"], default="gauss-seidel")
    simulate.add_argument("--loop-iterations", type=natural, default=0, metavar="N",
                          help="iterate algebraic loops (Gauss-Seidel) at most N times per step "
                               "(default 0: refuse them)")
    simulate.add_argument("--loop-tolerance", type=positive, default=1e-10, metavar="TOL",
                          help="of the loop iteration, relative to max(1, |value|) (default 1e-10)")
    simulate.add_argument("--integer-to-real", action="store_true", help="let Integer outputs feed Real inputs")
    simulate.add_argument("--record", action="append", default=None, metavar="NAME.VAR",
                          help="a variable to record (repeatable; default: every output)")
    simulate.add_argument("--out", type=output_path, required=True, metavar="FILE", help=".csv or .parquet")
    simulate.add_argument("--plot", type=output_path, default=None, metavar="FILE.png",
                          help="PNG of every recorded numeric variable against time")
    add_controlled_options(simulate, "at least one with --tolerance")
    simulate.add_argument("--refine", action="append", default=[], metavar="NAME.VAR",
                          help="with --tolerance: the step at most max-step/8 while this recorded Boolean output "
                               "is false (repeatable; ballscrew run refines so while plant.sticking is false)")
    simulate.set_defaults(func=command)


def command(args: argparse.Namespace) -> int:
    from contextlib import ExitStack

    from ..files.plot import plot_table
    from ..files.table import write_table
    from ..fmi.fmu import open_files
    from ..fmi.simulate import run_spec
    from ..fmi.ssp_reader import read_ssp

    if args.system is None and not args.fmu:
        raise UsageError("give a system: SYSTEM.ssp or at least one --fmu NAME=PATH")
    if args.parameter_set is not None and args.system is None:
        raise UsageError(f"--parameter-set {args.parameter_set!r}: needs SYSTEM.ssp")
    with refused():
        fmu_paths = fmu_options(args.fmu)
    check_outputs(args, [p for p in (args.system, args.input, *fmu_paths.values()) if p is not None],
                  (".csv", ".parquet"))
    error_scales = controlled_options(args)
    with interrupt_flag() as interrupted, ExitStack() as stack:  # a second signal also ends the extraction
        ssp = None
        if args.system is not None:
            with refused():  # an unknown parameter set is a ValueError
                ssp = stack.enter_context(read_ssp(args.system, args.parameter_set))
        files = open_files({**(ssp.fmus if ssp else {}), **fmu_paths}, stack)
        system = ssp.system() if ssp else SystemSpec(files)
        try:
            system = system.extended(fmus=files, connections=[(src, dst) for src, dst in args.connect])
        except ConfigError as exc:
            raise UsageError(f"--connect {exc}") from None
        system = system.extended(
            start_values=start_values(args.set, files), start_time=args.start_time, stop_time=args.stop_time,
            input=args.input, interpolation=args.interpolation, step=args.step, algorithm=args.algorithm,
            record=args.record, loop_iterations=args.loop_iterations, loop_tolerance=args.loop_tolerance,
            integer_to_real=args.integer_to_real, stop=interrupted.is_set, tolerance=args.tolerance,
            error_scales=error_scales or None, min_step=args.min_step, max_step=args.max_step,
            refine=dict.fromkeys(args.refine) or None)
        with refused():  # run_system's ValueError is a refused argument (the input table's)
            result = run_spec(system)
        data = result.data
        t_end = f"t = {data['time'][-1]:.9g} s"
        stopped = (f"stopped by FMU {result.stopped_by} at {t_end}" if result.stopped_by
                   else f"run interrupted at {t_end}" if interrupted.is_set() and not result.error else None)
        note = f"run stopped: {result.error}" if result.error else stopped
        write_table(data, args.out, note)
        if args.plot is not None and not interrupted.is_set():
            with after_written(args.out):
                plot_table(data, args.plot, f"{', '.join(files)}: {args.algorithm}, {result.steps} steps")
        if args.summary is not None:
            with after_written(args.out):
                write_summary(args.summary, result.summary)
    components = ", ".join(f"{n} = {f.model_identifier}" for n, f in files.items())
    connections = tuple(system.connections)
    print(f"simulate: {len(files)} component{'s' if len(files) > 1 else ''} ({components}), "
          f"{len(connections)} connection{'' if len(connections) == 1 else 's'}, {args.algorithm}")
    print(f"  {result.steps} steps from t = {data['time'][0]:.9g} s to {t_end}, {len(data)} rows of "
          f"{len(data.dtype.names or ()) - 1} recorded variables" + (f"; {stopped}" if stopped else ""))
    summary: Any = result.summary  # the controlled mode's Summary, or None
    if summary is not None:
        print(f"  tolerance {args.tolerance:g}: {summary.rejected_steps} rejected steps; estimated RMS "
              "deviation from the converged solution / scale: "
              + ", ".join(f"{name} {v:.3g}" for name, v in summary.error_estimate.items()))
    print(f"  results: {args.out}" + (f", plot: {args.plot}" if args.plot is not None else "")
          + (f", summary: {args.summary}" if args.summary is not None else ""))
    if result.error:
        print(f"ballscrew: error: {result.error}", file=sys.stderr)
        return 1
    if interrupted.is_set():
        print(f"ballscrew: interrupted at {t_end}: {len(data)} rows written to {args.out}", file=sys.stderr)
        return interrupted.status
    return 0


def fmu_options(items: list[str]) -> dict[str, Path]:
    """``--fmu NAME=PATH`` values: instance name -> path, in the order given (the Gauss-Seidel order).
    A name has no ``.`` (``NAME.VAR`` names a variable) and is given once."""
    expected = "expected NAME=PATH with a NAME without '.', e.g. plant=dist/BallScrewPlant.fmu"

    def key(name: str) -> str:
        if "." in name:
            raise ValueError(expected)
        return name

    def value(name: str, text: str) -> Path:
        if not text:
            raise ValueError(expected)
        return Path(text)

    try:
        return parse_pairs(items, "--fmu", expected, value, key, "the instance {name!r} is given twice")
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def start_values(items: list[str], files: dict) -> dict[str, object]:
    """``--set NAME.VAR=VALUE`` items as start values of the variables' types (:func:`..fmi.system.start_value`)."""
    expected = "expected NAME.VAR=VALUE, e.g. controller.Kc=1800"

    def key(name: str) -> str:
        instance, dot, variable = name.partition(".")
        if not dot or not instance or not variable:
            raise ValueError(expected)
        if instance not in files:
            raise ValueError(f"no component {instance!r} (known: {', '.join(files)})")
        return name

    def value(name: str, text: str) -> object:
        instance, _, variable = name.partition(".")
        return value_from_text(files[instance].variable(variable), text)  # FmuError naming the variables it has

    try:
        return parse_pairs(items, "--set", expected, value, key, "{name} is set twice")
    except ValueError as exc:
        raise UsageError(str(exc)) from None
