"""The ``ballscrew`` command line (also ``python -m ballscrew_cosim.cosim``).

Errors in what the user asked for end in one line on stderr and exit status 2; every output path is
checked before any work (:mod:`.atomic`). Ctrl-C during ``run`` writes the rows computed so far with
a final ``# run interrupted at t = ...`` line, during ``sweep`` the finished samples; exit status 130.
"""
from __future__ import annotations

import argparse
import os
import re
import statistics
import sys
from dataclasses import replace
from pathlib import Path

from ...model.params import PARAMETER_NAMES, PRESETS, preset
from ...model.system import CONTROLLERS

from .argtypes import UsageError, amplitude_nm, count, finite, natural, output_path, positive, refused
from ..loop.manifest import load_fmu
from ..files.atomic import check_file, check_folder
from ..fmi.fmu import FmuError
from ..fmi.interrupt import INTERRUPTED, interrupt_flag
from ..fmi.errors import CosimError

DIST = Path("dist")


def _cmd_build(args) -> int:
    from ...fmu_build.build import build_all

    with refused():
        check_folder(args.out, "--out")
    for path in build_all(args.out):
        print(path)
    return 0


def _cmd_ssp(args) -> int:
    from ...fmu_build.ssp import build_ssp
    from ..fmi.ssp_schema import validate_ssp

    plant, controller = (args.out / f"{name}.fmu" for name in ("BallScrewPlant", "BallScrewController"))
    for path, which in ((plant, "plant"), (controller, "controller")):
        load_fmu(path, which).close()
    ssp = build_ssp(args.out, plant, controller)
    problems = validate_ssp(ssp)
    if problems:
        raise UsageError(f"{ssp} does not validate against the SSP 1.0 schemas: {problems[0]}")
    print(ssp)
    return 0


def _cmd_plant(args) -> int:
    from ..loop.plant_run import run_plant

    from ..fmi.grid import Grid

    params = preset(args.preset)
    amplitude = args.torque_factor * params.breakaway_torque
    with refused():
        Grid.of(0.0, args.stop_time, args.step)
    summary = run_plant(args.fmu, params, amplitude, args.frequency, args.stop_time, args.step)
    print(f"plant FMU alone, preset {args.preset}: torque {amplitude:.4g} N.m "
          f"({args.torque_factor:g} x breakaway) at {args.frequency:g} Hz, {summary.steps} steps of {args.step:g} s")
    print(f"  breakaway torque Kr*(1+A)*theta0 = {params.breakaway_torque:.4g} N.m, "
          f"breakaway travel lead*theta0 = {params.breakaway_travel * 1e9:.4g} nm")
    print(f"  stick/slip switches: {summary.switches}, time in stick: {100 * summary.stick_fraction:.1f} %")
    print(f"  max |x| = {summary.max_abs_x * 1e9:.4g} nm, final x = {summary.final_x * 1e9:.4g} nm")
    return 0


def _cmd_run(args) -> int:
    import json

    from ..files.atomic import replacing
    from ..loop.plots import plot_run
    from ..fmi.progress import progress_bar
    from ..loop.controlled_loop import refined, rms_error_bound, run_controlled_loop, weighted_metrics
    from ..loop.scenario import Scenario, check_memory, metrics, run_scenario, total_steps, write_csv

    inputs = [args.plant, args.controller_fmu]
    with refused():
        check_file(args.out, "--out", inputs, (".csv",))
        if args.plot is not None:
            check_file(args.plot, "--plot", [*inputs, args.out], (".png",))
        if args.summary is not None:
            check_file(args.summary, "--summary", [*inputs, args.out, *([args.plot] if args.plot else [])], (".json",))
    error_scales = _controlled_options(args, {"plant.x": abs(args.amplitude_nm) * 1e-9})
    with load_fmu(args.plant, "plant") as plant, load_fmu(args.controller_fmu, "controller") as controller:
        with refused():
            scales = _scales(args.scale)
            overrides = _overrides(args.set, {"plant": plant, "controller": controller})
            both = sorted(name for name in scales if f"plant.{name}" in overrides)
            if both:
                raise UsageError(f"--scale {both[0]} and --set plant.{both[0]} both change {both[0]}: give one")
            scenario = Scenario(preset=args.preset, controller=args.controller, amplitude=args.amplitude_nm * 1e-9,
                                profile=args.profile, time_scale=args.time_scale, stop_time=args.stop_time,
                                step=args.step, algorithm=args.algorithm, plant_scale=scales, overrides=overrides)
            # the plant parameters the run uses (the summary's breakaway torque and travel follow --set)
            params = replace(scenario.plant_params(), **{name.split(".", 1)[1]: value for name, value
                                                        in overrides.items() if name.startswith("plant.")
                                                        and name.split(".", 1)[1] in PARAMETER_NAMES})
            if args.tolerance is None:  # the controlled mode's rows are not known in advance
                rows = (total_steps(scenario) + 1) * (3 if args.check_convergence else 1)  # + the rerun at h/2
                check_memory(rows, f"--stop-time {args.stop_time:g} with --step {args.step:g}")

        def run(scenario: Scenario, tolerance: float | None, stop, divide: int = 1) -> tuple:
            if tolerance is None:
                with progress_bar(total_steps(scenario), "co-simulation") as advance:
                    return run_scenario(scenario, plant, controller, advance, stop=stop)
            return run_controlled_loop(scenario, plant, controller, tolerance, error_scales,
                                       *(None if h is None else h / divide for h in (args.min_step, args.max_step)),
                                       stop=stop)

        with interrupt_flag() as interrupted:
            rows, result = run(scenario, args.tolerance, interrupted.is_set)
            stopped = interrupted.is_set()
            t_end = f"t = {rows['time'][-1]:.9g} s"
            note = (f"run stopped: {result.error}" if not result.completed
                    else f"run interrupted at {t_end}" if stopped else None)
            write_csv(rows, args.out, note)
            if args.plot is not None and not stopped:
                plot_run(rows, args.plot, f"{_LABELS[args.controller]}, {args.amplitude_nm:g} nm {args.profile}, "
                         f"preset {args.preset}, " + (f"step {args.step:g} s" if args.tolerance is None
                                                      else f"tolerance {args.tolerance:g}"))
            if args.summary is not None:
                with replacing(args.summary) as temporary:
                    temporary.write_text(json.dumps(result.summary.as_dict(), indent=2) + "\n")
            check = None
            if args.check_convergence and result.completed and not stopped:
                finer, tolerance = refined(scenario, args.tolerance)
                check = (finer, tolerance, *run(finer, tolerance, interrupted.is_set, divide=2))
                check = None if interrupted.is_set() else check  # a partial rerun compares nothing
    controlled = args.tolerance is not None
    m = weighted_metrics(rows) if controlled else metrics(rows)
    mode = (f"step {args.step:g} s, {result.steps} steps" if not controlled else
            f"tolerance {args.tolerance:g} (error scales {', '.join(f'{n}={v:g}' for n, v in error_scales.items())}), "
            f"initial step {args.step:g} s, {result.summary.steps} accepted and {result.summary.rejected_steps} "
            f"rejected steps, {len(rows)} rows")
    print(f"{_LABELS[args.controller]} tracking {args.amplitude_nm:g} nm ({args.profile}), preset {args.preset}, "
          f"{args.algorithm}, {mode}")
    print(f"  breakaway torque Kr*(1+A)*theta0 = {params.breakaway_torque:.4g} N.m, "
          f"breakaway travel lead*theta0 = {params.breakaway_travel * 1e9:.4g} nm")
    bound = rms_error_bound(result.summary, error_scales) if controlled else None
    estimate = "" if bound is None else f" +- {bound * 1e9:.2g} nm (estimated numerical error: bounded by the deviation of plant.x, as estimated)"
    print(f"  RMS tracking error {m.rms_error * 1e9:.4g} nm{estimate} "
          f"({100 * m.rms_error / scenario.amplitude:.3g} % of amplitude), max {m.max_error * 1e9:.4g} nm")
    print(f"  time in stick {100 * m.stick_fraction:.1f} %, stick/slip switches {m.switches}")
    if controlled:
        print("  " + ", ".join(f"{name} {v:.3g}" for name, v in result.summary.error_estimate.items())
              + " (estimated RMS deviation from the converged solution / scale)"
              + ("" if check else "; the max error, stick time and switches: --check-convergence"))
    if check is not None:
        _print_convergence(m, check, controlled)
    final_w = ", ".join(f"{rows[name][-1]:.5g}" for name in ("w0", "w1", "w2", "w3"))
    print(f"  final w = [{final_w}]")
    plotted = args.plot is not None and not stopped
    print(f"  results: {args.out}" + (f", plot: {args.plot}" if plotted else "")
          + (f", summary: {args.summary}" if args.summary is not None else ""))
    if check is not None and not check[3].completed:
        print(f"ballscrew: error: the convergence check's run failed: {check[3].error}", file=sys.stderr)
        return 1
    if not result.completed:
        print(f"ballscrew: error: {result.error}", file=sys.stderr)
        return 1
    if interrupted.is_set():
        what = f"at {t_end}: {len(rows)} rows" if stopped else "after the run had finished: every row"
        print(f"ballscrew: interrupted {what} written to {args.out}", file=sys.stderr)
        return interrupted.status
    return 0


_LABELS = {"pi": "PI", "ff": "PI+FF", "aff": "PI+AFF"}


def _print_convergence(m, check: tuple, controlled: bool) -> None:
    """``--check-convergence``: each metric of the run (``m``) beside its value in the rerun ``check``
    (``(scenario, tolerance, rows, result)``) at half the step (and a tenth of the tolerance)."""
    from ..loop.controlled_loop import weighted_metrics
    from ..loop.scenario import metrics

    finer, tolerance, rows, result = check
    f = weighted_metrics(rows) if controlled else metrics(rows)
    what = (f"tolerance {tolerance:g}, steps halved (initial {finer.step:g} s)" if controlled
            else f"step {finer.step:g} s")
    print(f"  convergence check, rerun at {what}: {len(rows)} rows" + ("" if result.completed else
                                                                       f" (stopped: {result.error})"))
    for label, a, b, unit, scale in (("RMS tracking error", m.rms_error, f.rms_error, "nm", 1e9),
                                     ("max error", m.max_error, f.max_error, "nm", 1e9),
                                     ("time in stick", m.stick_fraction, f.stick_fraction, "%", 100.0),
                                     ("stick/slip switches", m.switches, f.switches, "", 1.0)):
        print(f"    {label} {a * scale:.4g}{unit and ' ' + unit} -> {b * scale:.4g}{unit and ' ' + unit} "
              f"(difference {(b - a) * scale:+.2g}{unit and ' ' + unit})")


def _controlled_options(args, default_scales: dict[str, float]) -> dict[str, float] | None:
    """The ``--error-scale NAME.VAR=SCALE`` values (``default_scales`` if none is given), or ``None``
    without ``--tolerance``, where every option of the controlled mode is refused (the fixed mode steps
    by ``--step``)."""
    if args.tolerance is None:
        given = next((option for option, value in (("--error-scale", args.error_scale), ("--min-step", args.min_step),
                                                   ("--max-step", args.max_step), ("--summary", args.summary),
                                                   ("--refine", getattr(args, "refine", None)))
                      if value), None)
        if given:
            raise UsageError(f"{given} needs --tolerance (without it the fixed mode steps by --step)")
        return None
    def qualified(name: str) -> bool:
        instance, dot, variable = name.partition(".")
        return bool(dot and instance and variable)

    out = _positive_pairs(args.error_scale, "--error-scale", qualified, "expected NAME.VAR=SCALE, e.g. plant.x=4e-7")
    return out or dict(default_scales)


def _overrides(items: list[str], fmus: dict) -> dict[str, float | bool]:
    """``NAME=VALUE`` pairs by ``plant.X`` or ``controller.X``, or by a bare ``X`` that names a parameter
    or input of exactly one of the two FMUs (``Kc`` is ``controller.Kc``; ``lead`` must be qualified)."""
    out = {}
    for item in items:
        name, sep, text = item.partition("=")
        if not sep or not name:
            raise UsageError(f"--set {item!r}: expected NAME=VALUE, e.g. controller.Kc=1800")
        if "." not in name:
            owners = [f"{instance}.{name}" for instance, fmu in fmus.items()
                      if name in fmu.variables and fmu.variables[name].causality in ("parameter", "input")]
            if len(owners) > 1:
                raise UsageError(f"--set {item!r}: {name!r} is ambiguous ({' or '.join(owners)})")
            if not owners:
                raise UsageError(f"--set {item!r}: no parameter {name!r} in the plant or the controller FMU")
            name = owners[0]
        if name in _OWN_OPTIONS:
            raise UsageError(f"--set {item!r}: {name} is set by {_OWN_OPTIONS[name]}; use that option "
                             "(the summary and the file names follow it)")
        if name in out:
            raise UsageError(f"--set {item!r}: {name} is set twice")
        try:
            out[name] = float(text) if text.lower() not in ("true", "false") else text.lower() == "true"
        except ValueError:
            raise UsageError(f"--set {item!r}: {text!r} is not a number") from None
    return out


#: Controller variables that ``ballscrew run`` sets from its own options (a ``--set`` of one would run
#: something other than what the summary reports).
_OWN_OPTIONS = {"controller.mode": "--controller", "controller.trajectory": "--profile",
                "controller.amplitude": "--amplitude-nm", "controller.time_scale": "--time-scale"}


def _scales(items: list[str]) -> dict[str, float]:
    """``NAME=FACTOR`` pairs scaling plant parameters relative to the preset (e.g. ``Kr=0.7``)."""
    return _positive_pairs(items, "--scale", PARAMETER_NAMES.__contains__,
                           f"expected NAME=FACTOR with NAME one of {', '.join(PARAMETER_NAMES)}")


def _positive_pairs(items: list[str], option: str, valid, expected: str) -> dict[str, float]:
    """``NAME=VALUE`` items of ``option`` with ``valid(NAME)`` and a finite ``VALUE > 0``, each name once;
    ``UsageError`` naming the item (``expected`` when its form or name is wrong)."""
    out = {}
    for item in items:
        name, sep, text = item.partition("=")
        if not sep or not valid(name):
            raise UsageError(f"{option} {item!r}: {expected}")
        if name in out:
            raise UsageError(f"{option} {item!r}: {name} is scaled twice")
        try:
            out[name] = positive(text)
        except argparse.ArgumentTypeError as exc:
            raise UsageError(f"{option} {item!r}: {exc}") from None
    return out


def _cmd_sweep(args) -> int:
    from ..fmi.progress import progress_bar
    from ..loop.scenario import Scenario, check_memory, total_steps
    from ..studies.sweep import Range, SchedulerUnreachable, SweepInterrupted, check_sweep_size, plot_rows, read_rows, run_sweep, sweep_size, write_rows

    inputs = [args.plant, args.controller_fmu]
    if args.plot_only:
        plot = args.plot or args.out.with_suffix(".png")
        with refused():
            check_file(plot, "--plot", [*inputs, args.out], (".png",))
        with refused("--plot-only: "):
            rows = read_rows(args.out)
        plot_rows(rows, plot)
        print(f"plot: {plot}")
        return 0
    with refused():
        check_file(args.out, "--out", inputs, (".csv", ".parquet"))
        if args.plot is not None:
            check_file(args.plot, "--plot", [*inputs, args.out], (".png",))
        ranges = [Range.parse(v) for v in args.vary]
    if not ranges:
        raise UsageError("give at least one --vary NAME=LOW:HIGH")
    controllers = args.controller.split(",")
    if len(set(controllers)) < len(controllers):
        raise UsageError(f"--controller {args.controller!r}: a controller is named twice")
    if len({r.name for r in ranges}) < len(ranges):
        raise UsageError(f"--vary: a parameter is varied twice ({', '.join(args.vary)})")
    unknown = [c for c in controllers if c not in CONTROLLERS]
    if unknown:
        raise UsageError(f"--controller {args.controller!r}: {unknown[0]!r} is unknown (known: {', '.join(CONTROLLERS)})")
    total = sweep_size(len(controllers), len(ranges), args.samples, args.method)
    workers = (args.workers or os.cpu_count() or 1) if args.scheduler is None else 0  # 0: a remote cluster's own
    with refused():
        check_sweep_size(total, workers, f"--samples {args.samples} --method {args.method} with {len(ranges)} "
                                         f"--vary and {len(controllers)} controller(s)")
        base = Scenario(preset=args.preset, amplitude=args.amplitude_nm * 1e-9, stop_time=args.stop_time,
                        step=args.step)
        if workers:  # one sample's rows in each local worker; a remote cluster's memory is its own
            check_memory(total_steps(base) + 1, f"--stop-time {args.stop_time:g} with --step {args.step:g}", workers)
    fmus = {"plant": args.plant, "controller": args.controller_fmu}
    for which, path in fmus.items():
        load_fmu(path, which).close()  # refuse missing, corrupted or stale FMUs before starting workers
    names = [r.name for r in ranges]
    try:
        with progress_bar(total, "sweep") as advance:
            rows = run_sweep(base, controllers, ranges, args.samples, args.seed, fmus, args.method,
                             args.workers, args.scheduler, progress=advance, sample_timeout=args.sample_timeout)
    except SchedulerUnreachable as exc:
        raise UsageError(str(exc)) from None
    except SweepInterrupted as exc:
        write_rows(exc.rows, args.out, names)
        print(f"ballscrew: {exc}; they are written to {args.out}", file=sys.stderr)
        return INTERRUPTED
    write_rows(rows, args.out, names)
    failed = sum(1 for r in rows if r["error"])
    print(f"sweep: {len(rows)} runs ({failed} failed) of {', '.join(controllers)}, preset {args.preset}, "
          f"{args.amplitude_nm:g} nm, varying {', '.join(f'{r.name} x{r.low:g}..{r.high:g}' for r in ranges)}")
    ok = [r["rms_error"] for r in rows if not r["error"]]
    if ok:
        print(f"  RMS tracking error: median {1e9 * statistics.median(ok):.4g} nm, max {1e9 * max(ok):.4g} nm")
    print(f"  results: {args.out}")
    if args.plot is not None:
        plot_rows(rows, args.plot)
        print(f"  plot: {args.plot}")
    return 0


def _cmd_bench(args) -> int:
    from ..studies.bench import run_bench

    with refused():
        check_folder(args.out, "--out")
    data = run_bench(args.out, repeats=args.repeats, steps=args.steps)
    print((args.out / "bench.md").read_text())
    return 0 if data else 1


def _cmd_simulate(args) -> int:
    """``ballscrew simulate``: any FMI 2.0 CS system from ``--fmu``/``--connect``/``--set`` or an SSP
    archive, whose components, connections, start values and start and stop times the options extend
    and override (:func:`_system`)."""
    import json
    from contextlib import ExitStack

    from ..files.atomic import replacing
    from ..fmi.fmu import FmuFile
    from ..loop.plots import plot_table
    from ..files.table import write_table
    from ..fmi.simulate import run_system
    from ..fmi.ssp_reader import read_ssp

    if args.system is None and not args.fmu:
        raise UsageError("give a system: SYSTEM.ssp or at least one --fmu NAME=PATH")
    if args.parameter_set is not None and args.system is None:
        raise UsageError(f"--parameter-set {args.parameter_set!r}: needs SYSTEM.ssp")
    with refused():
        fmu_paths = _fmu_options(args.fmu)
        inputs = [p for p in (args.system, args.input, *fmu_paths.values()) if p is not None]
        check_file(args.out, "--out", inputs, (".csv", ".parquet"))
        if args.plot is not None:
            check_file(args.plot, "--plot", [*inputs, args.out], (".png",))
        if args.summary is not None:
            check_file(args.summary, "--summary", [*inputs, args.out, *([args.plot] if args.plot else [])], (".json",))
    error_scales = _controlled_options(args, {})
    with ExitStack() as stack:
        ssp = None
        if args.system is not None:
            with refused():  # an unknown parameter set is a ValueError
                ssp = stack.enter_context(read_ssp(args.system, args.parameter_set))
        paths = {**(ssp.fmus if ssp else {}), **fmu_paths}
        files = {name: stack.enter_context(FmuFile(path)) for name, path in paths.items()}
        with refused():
            connections, start_values = _system(ssp, files, args.connect, args.set)
        start = args.start_time if args.start_time is not None or ssp is None else ssp.start_time
        stop = args.stop_time if args.stop_time is not None or ssp is None else ssp.stop_time
        with interrupt_flag() as interrupted:
            with refused():  # run_system's ValueError is a refused argument (the input table's)
                result = run_system(files, connections, start_values, args.input, args.interpolation, start, stop,
                                    args.step, args.algorithm, args.record, args.loop_iterations,
                                    args.loop_tolerance, args.integer_to_real, stop=interrupted.is_set,
                                    tolerance=args.tolerance, error_scales=error_scales, min_step=args.min_step,
                                    max_step=args.max_step, refine=dict.fromkeys(args.refine) or None)
            data = result.data
            t_end = f"t = {data['time'][-1]:.9g} s"
            stopped = (f"stopped by FMU {result.stopped_by} at {t_end}" if result.stopped_by
                       else f"run interrupted at {t_end}" if interrupted.is_set() and not result.error else None)
            note = f"run stopped: {result.error}" if result.error else stopped
            write_table(data, args.out, note)
            if args.plot is not None and not interrupted.is_set():
                plot_table(data, args.plot, f"{', '.join(files)}: {args.algorithm}, {result.steps} steps")
            if args.summary is not None:
                with replacing(args.summary) as temporary:
                    temporary.write_text(json.dumps(result.summary.as_dict(), indent=2) + "\n")
    components = ", ".join(f"{n} = {f.model_identifier}" for n, f in files.items())
    print(f"simulate: {len(files)} component{'s' if len(files) > 1 else ''} ({components}), "
          f"{len(connections)} connection{'' if len(connections) == 1 else 's'}, {args.algorithm}")
    print(f"  {result.steps} steps from t = {data['time'][0]:.9g} s to {t_end}, {len(data)} rows of "
          f"{len(data.dtype.names) - 1} recorded variables" + (f"; {stopped}" if stopped else ""))
    if result.summary is not None:
        print(f"  tolerance {args.tolerance:g}: {result.summary.rejected_steps} rejected steps; estimated RMS "
              "deviation from the converged solution / scale: "
              + ", ".join(f"{name} {v:.3g}" for name, v in result.summary.error_estimate.items()))
    print(f"  results: {args.out}" + (f", plot: {args.plot}" if args.plot is not None else "")
          + (f", summary: {args.summary}" if args.summary is not None else ""))
    if result.error:
        print(f"ballscrew: error: {result.error}", file=sys.stderr)
        return 1
    if interrupted.is_set():
        print(f"ballscrew: interrupted at {t_end}: {len(data)} rows written to {args.out}", file=sys.stderr)
        return interrupted.status
    return 0


def _fmu_options(items: list[str]) -> dict[str, Path]:
    """``--fmu NAME=PATH`` values: instance name -> path, in the order given (the Gauss-Seidel order).
    A name has no ``.`` (``NAME.VAR`` names a variable) and is given once."""
    out = {}
    for item in items:
        name, sep, path = item.partition("=")
        if not sep or not name or not path or "." in name:
            raise UsageError(f"--fmu {item!r}: expected NAME=PATH with a NAME without '.', "
                             "e.g. plant=dist/BallScrewPlant.fmu")
        if name in out:
            raise UsageError(f"--fmu {item!r}: the instance {name!r} is given twice")
        out[name] = Path(path)
    return out


def _system(ssp, files: dict, connect: list[list[str]], items: list[str]) -> tuple[list, dict]:
    """The connections and start values of the run: the SSP's (if any), then ``--connect`` (one that
    feeds an input the SSP already connects replaces that connection) and ``--set`` (overriding the
    SSP's start value of the same variable). ``--fmu`` with an SSP's instance name replaced its FMU, a
    new name was appended to its components (:func:`_cmd_simulate`)."""
    connections = {dst: (src, dst) for src, dst in (ssp.connections if ssp else ())}
    given = set()
    for src, dst in connect:
        if dst in given:
            raise UsageError(f"--connect {src} {dst}: {dst} is connected twice")
        given.add(dst)
        connections[dst] = (src, dst)
    start_values = dict(ssp.start_values) if ssp else {}
    set_here = set()
    for item in items:
        name, sep, text = item.partition("=")
        instance, dot, variable = name.partition(".")
        if not sep or not dot or not instance or not variable:
            raise UsageError(f"--set {item!r}: expected NAME.VAR=VALUE, e.g. controller.Kc=1800")
        if instance not in files:
            raise UsageError(f"--set {item!r}: no component {instance!r} (known: {', '.join(files)})")
        if name in set_here:
            raise UsageError(f"--set {item!r}: {name} is set twice")
        set_here.add(name)
        start_values[name] = _typed(files[instance].variable(variable), item, text)
    return list(connections.values()), start_values


_INTEGER_TEXT = re.compile(r"[+-]?[0-9]+")


def _typed(var, item: str, text: str):
    """The text of ``--set`` as a value of ``var``'s FMI type: Real a number, Integer an integer,
    Enumeration an integer (the item's value) or else the item's name, Boolean and String the text
    (the master checks every value against its type's limits: int32, true/false/1/0, the items)."""
    if var.type == "Real":
        try:
            return float(text)
        except ValueError:
            raise UsageError(f"--set {item!r}: {text!r} is not a number ({var.name} is Real)") from None
    if var.type == "Integer" or var.type == "Enumeration" and _INTEGER_TEXT.fullmatch(text.strip()):
        if not _INTEGER_TEXT.fullmatch(text.strip()):
            raise UsageError(f"--set {item!r}: {text!r} is not an integer ({var.name} is Integer)")
        return int(text)
    return text


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit status 2
        print(f"{self.prog}: error: {message}", file=sys.stderr)
        raise SystemExit(2)


def _controlled_arguments(command, scales: str) -> None:
    """The options of the accuracy-controlled mode (``run`` and ``simulate``)."""
    command.add_argument("--tolerance", type=positive, default=None, metavar="TOL",
                         help="accuracy-controlled steps: the RMS deviation of each error-scaled output from the "
                              "converged solution at most about TOL x its scale (--step: the initial step); "
                              "without it the fixed-rate mode, a digital controller sampled at 1/step")
    command.add_argument("--error-scale", action="append", default=[], metavar="NAME.VAR=SCALE",
                         help=f"a Real output whose error is controlled and estimated, in its units "
                              f"(repeatable; {scales})")
    command.add_argument("--min-step", type=positive, default=None, metavar="H", help="[s] of the controlled mode")
    command.add_argument("--max-step", type=positive, default=None, metavar="H", help="[s] of the controlled mode")
    command.add_argument("--summary", type=output_path, default=None, metavar="FILE.json",
                         help="the controlled mode's steps, rejected steps and error estimate per scaled output")


def parser() -> argparse.ArgumentParser:
    top = _Parser(prog="ballscrew", description="Ball-screw stick-slip co-simulation on FMI 2.0")
    sub = top.add_subparsers(dest="command", required=True, parser_class=_Parser)

    build = sub.add_parser("build", help="build the FMUs into dist/")
    build.add_argument("--out", type=output_path, default=DIST, help="output folder (default: dist/)")
    build.set_defaults(func=_cmd_build)

    ssp = sub.add_parser("ssp", help="write dist/BallScrewSystem.ssp (SSP 1.0) from the built FMUs")
    ssp.add_argument("--out", type=output_path, default=DIST, help="folder of the FMUs and the SSP (default: dist/)")
    ssp.set_defaults(func=_cmd_ssp)

    plant = sub.add_parser("plant", help="run the plant FMU alone on a sine torque")
    plant.add_argument("--fmu", type=Path, default=DIST / "BallScrewPlant.fmu")
    plant.add_argument("--preset", choices=list(PRESETS), default="dual-mode")
    plant.add_argument("--torque-factor", type=positive, default=2.0,
                       help="torque amplitude as a multiple of the breakaway torque (default 2)")
    plant.add_argument("--frequency", type=positive, default=1.0, help="[Hz] (default 1)")
    plant.add_argument("--stop-time", type=positive, default=2.0, help="[s] (default 2)")
    plant.add_argument("--step", type=positive, default=1e-4, help="communication step [s] (default 1e-4)")
    plant.set_defaults(func=_cmd_plant)

    from ...model.trajectories import PROFILES

    run = sub.add_parser("run", help="closed-loop co-simulation of the plant and controller FMUs")
    run.add_argument("--preset", choices=list(PRESETS), default="dual-mode")
    run.add_argument("--controller", choices=["pi", "ff", "aff"], default="aff")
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
    run.add_argument("--plant", type=Path, default=DIST / "BallScrewPlant.fmu")
    run.add_argument("--controller-fmu", type=Path, default=DIST / "BallScrewController.fmu")
    run.add_argument("--out", type=output_path, default=Path("results/run.csv"), help="CSV of the recorded signals")
    run.add_argument("--plot", type=output_path, default=None, help="PNG (.png) of reference, response and error")
    _controlled_arguments(run, "default: plant.x=the amplitude")
    run.add_argument("--check-convergence", action="store_true",
                     help="rerun at a tenth of the tolerance (fixed mode: half the step) and print each "
                          "metric's change")
    run.set_defaults(func=_cmd_run)

    sweep = sub.add_parser("sweep", help="Monte-Carlo or grid sweep of plant parameter scalings on Dask")
    sweep.add_argument("--preset", choices=list(PRESETS), default="dual-mode")
    sweep.add_argument("--controller", default="aff", help="pi, ff, aff or a comma list (default aff)")
    sweep.add_argument("--vary", action="append", default=[], metavar="NAME=LOW:HIGH",
                       help="scale a plant parameter by a factor in [LOW, HIGH], e.g. Kr=0.7:1.3 (repeatable)")
    sweep.add_argument("--samples", type=count, default=200, help="samples (random) or points per axis (grid)")
    sweep.add_argument("--method", choices=["random", "grid"], default="random")
    sweep.add_argument("--seed", type=natural, default=0)
    sweep.add_argument("--amplitude-nm", type=amplitude_nm, default=400.0)
    sweep.add_argument("--stop-time", type=positive, default=4.0)
    sweep.add_argument("--step", type=positive, default=1e-4)
    where = sweep.add_mutually_exclusive_group()
    where.add_argument("--workers", type=count, default=None, help="local worker processes (default: one per core)")
    where.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT", help="an existing Dask cluster")
    sweep.add_argument("--plant", type=Path, default=DIST / "BallScrewPlant.fmu")
    sweep.add_argument("--controller-fmu", type=Path, default=DIST / "BallScrewController.fmu")
    sweep.add_argument("--out", type=output_path, default=Path("results/sweep.parquet"), help=".csv or .parquet")
    sweep.add_argument("--plot", type=output_path, default=None, help="PNG of the error distribution per controller")
    sweep.add_argument("--plot-only", action="store_true", help="only plot an existing --out file")
    sweep.add_argument("--sample-timeout", type=positive, default=None, metavar="SECONDS",
                       help="a sample without a result after this long is recorded as failed "
                            "(default: 60 s + 1 ms per step of a run)")
    sweep.set_defaults(func=_cmd_sweep)

    from ..studies import paper

    paper_parser = sub.add_parser("paper", help="reproduce the paper's experiments (figures, CSVs, report.md)")
    paper.add_arguments(paper_parser)
    paper_parser.set_defaults(func=paper.command)

    bench = sub.add_parser("bench", help="measure the cost of a communication step (writes bench.md, bench.json)")
    bench.add_argument("--out", type=output_path, default=Path("results"))
    bench.add_argument("--repeats", type=count, default=5)
    bench.add_argument("--steps", type=count, default=20000)
    bench.set_defaults(func=_cmd_bench)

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
    _controlled_arguments(simulate, "at least one with --tolerance")
    simulate.add_argument("--refine", action="append", default=[], metavar="NAME.VAR",
                          help="with --tolerance: the step at most max-step/8 while this recorded Boolean output "
                               "is false (repeatable; ballscrew run refines so while plant.sticking is false)")
    simulate.set_defaults(func=_cmd_simulate)
    return top


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        return args.func(args)
    except (UsageError, FmuError, CosimError) as exc:  # the user's input was refused; anything else is a bug
        print(f"ballscrew: error: {exc}", file=sys.stderr)
        return 2
