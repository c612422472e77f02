"""``ballscrew run``: the closed loop of the plant and controller FMUs, fixed or accuracy-controlled
steps, through the one door :func:`..loop.run.run_loop`; its CSV, plot, summary and metrics.

Ctrl-C writes the rows computed so far with a final ``# run interrupted at t = ...`` line (exit 130)."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from ...model.params import PARAMETER_NAMES, PRESETS, PlantParams
from ...model.system import PLANT
from ...model.trajectories import PROFILES
from ..files.atomic import after_written
from ..files.values import parse_pairs, shown
from ..fmi.interrupt import interrupt_flag
from ..loop.manifest import load_fmu
from ..loop.run import RunReport, run_loop
from ..loop.scenario import SCENARIO_VARIABLES, Scenario, check_memory, qualified, total_steps
from .argtypes import UsageError, amplitude_nm, output_path, positive, positive_pairs, refused
from .common import (
    add_controlled_options,
    add_fmu_options,
    check_outputs,
    chosen_fmus,
    controlled_options,
    write_summary,
)

LABELS = {"pi": "PI", "ff": "PI+FF", "aff": "PI+AFF"}
#: The option that sets each field of :class:`Scenario` named in :data:`SCENARIO_VARIABLES`.
OPTION_OF_FIELD = {"controller": "--controller", "profile": "--profile", "amplitude": "--amplitude-nm",
                   "time_scale": "--time-scale"}


def add_parser(sub) -> None:
    run = sub.add_parser("run", help="closed-loop co-simulation of the plant and controller FMUs")
    run.add_argument("--preset", choices=list(PRESETS), default="dual-mode")
    run.add_argument("--controller", choices=list(LABELS), default="aff")
    run.add_argument("--amplitude-nm", type=amplitude_nm, default=400.0, help="maximum nut displacement [nm]")
    run.add_argument("--profile", choices=list(PROFILES), default="rise-return")
    run.add_argument("--time-scale", type=positive, default=1.0,
                     help="rise time, move time or period of the profile [s] (default 1)")
    run.add_argument("--step", type=positive, default=1e-4, help="communication step [s] (default 1e-4)")
    run.add_argument("--stop-time", type=positive, default=4.0, help="[s] (default 4)")
    run.add_argument("--algorithm", choices=["gauss-seidel", "jacobi"], default="gauss-seidel")
    run.add_argument("--set", action="append", default=[], metavar="[INSTANCE.]NAME=VALUE",
                     help="set an FMU parameter, e.g. controller.Kc=1800 or Kc=1800 (repeatable)")
    run.add_argument("--scale", action="append", default=[], metavar="NAME=FACTOR",
                     help="scale a plant parameter relative to the preset, e.g. Kr=0.7 (repeatable)")
    add_fmu_options(run)
    run.add_argument("--out", type=output_path, default=Path("results/run.csv"), help="CSV of the recorded signals")
    run.add_argument("--plot", type=output_path, default=None, help="PNG (.png) of reference, response and error")
    add_controlled_options(run, "default: plant.x=the amplitude")
    run.add_argument("--check-convergence", action="store_true",
                     help="rerun at a tenth of the tolerance (fixed mode: half the step) and print each "
                          "metric's change")
    run.set_defaults(func=command)


def overrides(items: list[str], fmus: dict) -> dict[str, float | bool]:
    """``--set NAME=VALUE`` items by ``instance.variable`` (a bare name resolved by
    :func:`..loop.scenario.qualified`); a number, or ``true``/``false``."""
    def key(name: str) -> str:
        name = qualified(name, fmus)
        if name in SCENARIO_VARIABLES:
            raise ValueError(f"{name} is set by {OPTION_OF_FIELD[SCENARIO_VARIABLES[name]]}; use that option "
                             "(the summary and the file names follow it)")
        return name

    def value(name: str, text: str) -> float | bool:
        if text.lower() in ("true", "false"):
            return text.lower() == "true"
        try:
            return float(text)
        except ValueError:
            raise ValueError(f"{shown(text)} is not a number") from None

    try:
        return parse_pairs(items, "--set", "expected NAME=VALUE, e.g. controller.Kc=1800", value, key,
                           "{name} is set twice")
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def scales(items: list[str]) -> dict[str, float]:
    """``--scale NAME=FACTOR`` items scaling plant parameters relative to the preset (e.g. ``Kr=0.7``)."""
    return positive_pairs(items, "--scale", PARAMETER_NAMES.__contains__,
                          f"expected NAME=FACTOR with NAME one of {', '.join(PARAMETER_NAMES)}")


def command(args: argparse.Namespace) -> int:
    from ..fmi.progress import progress_bar
    from ..loop.controlled_loop import refined
    from ..loop.plots import plot_run
    from ..loop.scenario import write_csv

    chosen_fmus(args)
    check_outputs(args, [args.plant, args.controller_fmu], (".csv",))
    error_scales = controlled_options(args)
    with load_fmu(args.plant, "plant") as plant, load_fmu(args.controller_fmu, "controller") as controller:
        with refused():
            plant_scale = scales(args.scale)
            values = overrides(args.set, {"plant": plant, "controller": controller})
            both = sorted(name for name in plant_scale if f"{PLANT}.{name}" in values)
            if both:
                raise UsageError(f"--scale {both[0]} and --set plant.{both[0]} both change {both[0]}: give one")
            scenario = Scenario(preset=args.preset, controller=args.controller, amplitude=args.amplitude_nm * 1e-9,
                                profile=args.profile, time_scale=args.time_scale, stop_time=args.stop_time,
                                step=args.step, algorithm=args.algorithm, plant_scale=plant_scale, overrides=values,
                                tolerance=args.tolerance, error_scales=error_scales, min_step=args.min_step,
                                max_step=args.max_step)
            params = scenario.run_params()
            if args.tolerance is None:  # the controlled mode's rows are not known in advance
                expected = (total_steps(scenario) + 1) * (3 if args.check_convergence else 1)  # + the rerun at h/2
                check_memory(expected, f"--stop-time {args.stop_time:g} with --step {args.step:g}")

        def run(scenario: Scenario, stop) -> RunReport:
            if scenario.tolerance is not None:
                return run_loop(scenario, plant, controller, stop=stop)
            with progress_bar(total_steps(scenario), "co-simulation") as advance:
                return run_loop(scenario, plant, controller, advance, stop=stop)

        with interrupt_flag() as interrupted:
            report = run(scenario, interrupted.is_set)
            rows, result = report.rows, report.result
            stopped = interrupted.is_set()
            t_end = f"t = {rows['time'][-1]:.9g} s"
            note = (f"run stopped: {result.error}" if not result.completed
                    else f"run interrupted at {t_end}" if stopped else None)
            write_csv(rows, args.out, note)
            if args.plot is not None and not stopped:
                with after_written(args.out):
                    plot_run(rows, args.plot, f"{LABELS[args.controller]}, {args.amplitude_nm:g} nm "
                             f"{args.profile}, preset {args.preset}, "
                             + (f"step {args.step:g} s" if args.tolerance is None else f"tolerance {args.tolerance:g}"))
            if args.summary is not None:
                with after_written(args.out):
                    write_summary(args.summary, result.summary)
            check = None
            if args.check_convergence and result.completed and not stopped:
                check = run(refined(scenario), interrupted.is_set)
                check = None if interrupted.is_set() else check  # a partial rerun compares nothing
    _print_report(args, report, params, checked=check is not None)
    if check is not None:
        _print_convergence(report, check)
    final_w = ", ".join(f"{rows[name][-1]:.5g}" for name in ("w0", "w1", "w2", "w3"))
    print(f"  final w = [{final_w}]")
    plotted = args.plot is not None and not stopped
    print(f"  results: {args.out}" + (f", plot: {args.plot}" if plotted else "")
          + (f", summary: {args.summary}" if args.summary is not None else ""))
    if check is not None and not check.result.completed:
        print(f"ballscrew: error: the convergence check's run failed: {check.result.error}", file=sys.stderr)
        return 1
    if not result.completed:
        print(f"ballscrew: error: {result.error}", file=sys.stderr)
        return 1
    if interrupted.is_set():
        what = f"at {t_end}: {len(rows)} rows" if stopped else "after the run had finished: every row"
        print(f"ballscrew: interrupted {what} written to {args.out}", file=sys.stderr)
        return interrupted.status
    return 0


def _print_report(args: argparse.Namespace, report: RunReport, params: PlantParams, checked: bool) -> None:
    """The run's mode, the plant's breakaway and the metrics (with the controlled mode's error estimates)."""
    result, m, scenario = report.result, report.metrics, report.scenario
    summary: Any = result.summary  # the controlled mode's Summary, or None
    scales = ", ".join(f"{n}={v:g}" for n, v in scenario.scales().items())
    mode = (f"step {args.step:g} s, {result.steps} steps" if not report.controlled else
            f"tolerance {args.tolerance:g} (error scales {scales}), "
            f"initial step {args.step:g} s, {summary.steps} accepted and {summary.rejected_steps} "
            f"rejected steps, {len(report.rows)} rows")
    print(f"{LABELS[args.controller]} tracking {args.amplitude_nm:g} nm ({args.profile}), preset {args.preset}, "
          f"{args.algorithm}, {mode}")
    print(f"  breakaway torque Kr*(1+A)*theta0 = {params.breakaway_torque:.4g} N.m, "
          f"breakaway travel lead*theta0 = {params.breakaway_travel * 1e9:.4g} nm")
    bound = report.rms_error_bound
    estimate = "" if bound is None else (f" +- {bound * 1e9:.2g} nm (estimated numerical error: bounded by the "
                                         "deviation of plant.x, as estimated)")
    print(f"  RMS tracking error {m.rms_error * 1e9:.4g} nm{estimate} "
          f"({100 * m.rms_error / scenario.amplitude:.3g} % of amplitude), max {m.max_error * 1e9:.4g} nm")
    print(f"  time in stick {100 * m.stick_fraction:.1f} %, stick/slip switches {m.switches}")
    if report.controlled:
        print("  " + ", ".join(f"{name} {v:.3g}" for name, v in summary.error_estimate.items())
              + " (estimated RMS deviation from the converged solution / scale)"
              + ("" if checked else "; the max error, stick time and switches: --check-convergence"))


def _print_convergence(report: RunReport, check: RunReport) -> None:
    """``--check-convergence``: each metric of the run beside its value in the rerun ``check`` at half
    the step (and a tenth of the tolerance)."""
    m, f, finer = report.metrics, check.metrics, check.scenario
    what = (f"tolerance {finer.tolerance:g}, steps halved (initial {finer.step:g} s)" if report.controlled
            else f"step {finer.step:g} s")
    print(f"  convergence check, rerun at {what}: {len(check.rows)} rows" + ("" if check.result.completed else
                                                                             f" (stopped: {check.result.error})"))
    for label, a, b, unit, scale in (("RMS tracking error", m.rms_error, f.rms_error, "nm", 1e9),
                                     ("max error", m.max_error, f.max_error, "nm", 1e9),
                                     ("time in stick", m.stick_fraction, f.stick_fraction, "%", 100.0),
                                     ("stick/slip switches", m.switches, f.switches, "", 1.0)):
        print(f"    {label} {a * scale:.4g}{unit and ' ' + unit} -> {b * scale:.4g}{unit and ' ' + unit} "
              f"(difference {(b - a) * scale:+.2g}{unit and ' ' + unit})")
