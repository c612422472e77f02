"""Command line: the ``ballscrew paper`` subcommand (registered by :mod:`cosim.cli`)."""
from __future__ import annotations

import sys
from pathlib import Path

from ....model.params import PRESETS, preset as get_preset

from ...cli.argtypes import output_path, positive, refused
from ...fmi.interrupt import interrupt_flag
from ...files.paths import check_folder
from ...loop.scenario import check_memory
from .report import claim_numbers
from .runs import DIST, reproduce, runs_per_preset, total_steps


class _Interrupted(Exception):
    """Ctrl-C seen at a safe point of the reproduction (raised from the progress callback, in our code)."""


def add_arguments(parser) -> None:
    parser.add_argument("--preset", action="append", choices=list(PRESETS), default=None,
                        help="preset to reproduce (repeatable; default: table1 and dual-mode)")
    parser.add_argument("--out", type=output_path, default=Path("results/paper"),
                        help="output folder (default results/paper)")
    parser.add_argument("--step", type=positive, default=1e-4, help="communication step [s] (default 1e-4)")
    parser.add_argument("--plant", type=Path, default=DIST / "BallScrewPlant.fmu")
    parser.add_argument("--controller-fmu", type=Path, default=DIST / "BallScrewController.fmu")
    parser.add_argument("--readings", action="store_true",
                        help="the readings study of issue 14 instead (readings.md, readings.csv in --out)")


def command(args) -> int:
    from ...fmi.progress import progress_bar

    from ...loop.manifest import load_fmu  # refuses missing, corrupted or stale FMUs (not the build in the manifest)

    with refused():  # before the runs (about 70 s): a bad folder used to fail after all of them
        check_folder(args.out, "--out")
    if args.readings:
        from . import readings_report

        return readings_report.command(args)
    presets = list(dict.fromkeys(args.preset or ["table1", "dual-mode"]))
    with refused():
        for name in presets:
            get_preset(name)
        # the rerun at half the step keeps every second row: twice the rows of the runs at --step
        check_memory(2 * (total_steps(presets, args.step) + len(presets) * runs_per_preset()), f"--step {args.step:g}")
    total = total_steps(presets, args.step, check=True)
    done = 0
    with interrupt_flag() as interrupted:
        try:
            with load_fmu(args.plant, "plant") as plant, load_fmu(args.controller_fmu, "controller") as controller:
                with progress_bar(total, "paper") as advance:
                    def step(n: int) -> None:  # called by the master loop between steps: a safe point
                        nonlocal done
                        if interrupted.is_set():
                            raise _Interrupted
                        done += n
                        advance(n)

                    paper = reproduce(presets, args.out, args.step, step, plant=plant, controller=controller,
                                      check=True)
        except _Interrupted:
            print(f"ballscrew: paper interrupted after {done} of {total} steps; nothing written (the report "
                  f"and its CSVs need every run)", file=sys.stderr)
            return interrupted.status
    for p in paper.presets:
        for c in p.claims:
            survives = "survives" if p.check.survival(c).survives else "does NOT survive"
            print(f"{c.preset}: claim {c.number} {'holds' if c.holds else 'does not hold'}: {claim_numbers(c)}; "
                  f"the verdict {survives} the numerical uncertainty (h/2: {p.check.step:g} s)")
    print(f"report: {paper.report} ({paper.seconds:.0f} s)")
    return 0
