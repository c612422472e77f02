"""``ballscrew sweep``: a Monte-Carlo or grid sweep of plant parameter scalings on Dask, its table and
plot. Ctrl-C writes the finished samples (exit 130)."""
from __future__ import annotations

import argparse
import collections
import os
import statistics
import sys
from pathlib import Path

from ...model.params import PRESETS
from ...model.system import CONTROLLERS
from ..files.atomic import after_written
from ..files.paths import check_file
from ..fmi.interrupt import INTERRUPTED
from ..loop.manifest import load_fmu
from .argtypes import UsageError, amplitude_nm, count, natural, output_path, positive, refused
from .common import add_fmu_options, check_outputs, chosen_fmus

#: The most frequent reasons of failed samples the summary prints (every one is in the file).
SHOWN_REASONS = 3
#: Most characters of a reason in the summary.
REASON_CHARACTERS = 200


def print_failures(errors: list[str], out: Path) -> None:
    """The :data:`SHOWN_REASONS` most frequent of the failed samples' ``errors`` with their counts, each
    on one line (a sweep whose scheduler was lost said "(385 failed)", and why only in its file)."""
    reasons = collections.Counter(" ".join(e.split()) for e in errors).most_common()
    for reason, times in reasons[:SHOWN_REASONS]:
        cut = reason if len(reason) <= REASON_CHARACTERS else reason[:REASON_CHARACTERS] + "..."
        print(f"  failed: {times} x {cut}")
    if len(reasons) > SHOWN_REASONS:
        rest = reasons[SHOWN_REASONS:]
        print(f"  failed: {sum(t for _, t in rest)} more for {len(rest)} other reasons (the column 'error' of {out})")


def add_parser(sub) -> None:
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
    add_fmu_options(sweep)
    sweep.add_argument("--out", type=output_path, default=Path("results/sweep.parquet"), help=".csv or .parquet")
    sweep.add_argument("--plot", type=output_path, default=None, help="PNG of the error distribution per controller")
    sweep.add_argument("--plot-only", action="store_true", help="only plot an existing --out file")
    sweep.add_argument("--sample-timeout", type=positive, default=None, metavar="SECONDS",
                       help="a sample without a result after this long is recorded as failed "
                            "(default: 60 s + 1 ms per step of a run)")
    sweep.set_defaults(func=command)
def command(args: argparse.Namespace) -> int:
    from ..fmi.progress import progress_bar
    from ..loop.scenario import Scenario, check_memory, total_steps
    from ..studies.sweep import (
        Range,
        SchedulerUnreachable,
        SweepInterrupted,
        check_ranges,
        check_sweep_size,
        plot_rows,
        read_rows,
        run_sweep,
        sweep_size,
        write_rows,
    )

    chosen_fmus(args)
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
    check_outputs(args, inputs, (".csv", ".parquet"))
    with refused():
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
        raise UsageError(f"--controller {args.controller!r}: {unknown[0]!r} is unknown "
                         f"(known: {', '.join(CONTROLLERS)})")
    total = sweep_size(len(controllers), len(ranges), args.samples, args.method)
    workers = (args.workers or os.cpu_count() or 1) if args.scheduler is None else 0  # 0: a remote cluster's own
    with refused():
        check_sweep_size(total, workers, f"--samples {args.samples} --method {args.method} with {len(ranges)} "
                                         f"--vary and {len(controllers)} controller(s)")
        base = Scenario(preset=args.preset, amplitude=args.amplitude_nm * 1e-9, stop_time=args.stop_time,
                        step=args.step)
        check_ranges(base, ranges)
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
    print_failures([r["error"] for r in rows if r["error"]], args.out)
    ok = [r["rms_error"] for r in rows if not r["error"]]
    if ok:
        print(f"  RMS tracking error: median {1e9 * statistics.median(ok):.4g} nm, max {1e9 * max(ok):.4g} nm")
    print(f"  results: {args.out}")
    if args.plot is not None:
        with after_written(args.out):
            plot_rows(rows, args.plot)
        print(f"  plot: {args.plot}")
    return 0


