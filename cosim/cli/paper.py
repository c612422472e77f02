"""``ballscrew paper``: the paper's experiments (figures, CSVs, ``report.md``), or with ``--readings``
the readings study (``readings.md``, ``readings.csv``). Ctrl-C writes nothing (exit 130): the report
needs every run."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from ...model.params import PRESETS
from ...model.params import preset as get_preset
from ..files.paths import check_folder
from ..fmi.interrupt import INTERRUPTED, interrupt_flag
from ..loop.manifest import load_fmu
from ..loop.scenario import check_memory
from .argtypes import output_path, positive, refused
from .common import add_fmu_options, chosen_fmus


class _Interrupted(Exception):
    """Ctrl-C seen at a safe point of the reproduction (raised from the progress callback, in our code)."""


def add_parser(sub) -> None:
    paper = sub.add_parser("paper", help="reproduce the paper's experiments (figures, CSVs, report.md)")
    paper.add_argument("--preset", action="append", choices=list(PRESETS), default=None,
                       help="preset to reproduce (repeatable; default: table1 and dual-mode)")
    paper.add_argument("--out", type=output_path, default=Path("results/paper"),
                       help="output folder (default results/paper)")
    paper.add_argument("--step", type=positive, default=1e-4, help="communication step [s] (default 1e-4)")
    add_fmu_options(paper)
    paper.add_argument("--readings", action="store_true",
                       help="the readings study of issue 14 instead (readings.md, readings.csv in --out)")
    paper.set_defaults(func=command)


def command(args: argparse.Namespace) -> int:
    from ..fmi.progress import progress_bar
    from ..studies.paper.report import claim_numbers
    from ..studies.paper.runs import reproduce, runs_per_preset, total_steps

    chosen_fmus(args)
    with refused():  # before the runs: a bad folder fails now, not after them
        check_folder(args.out, "--out")
    if args.readings:
        return _readings(args)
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
        check: Any = p.check  # the rerun at half the step (reproduce(..., check=True)): an uncertainty.Check
        for c in p.claims:
            survives = "survives" if check.survival(c).survives else "does NOT survive"
            print(f"{c.preset}: claim {c.number} {'holds' if c.holds else 'does not hold'}: {claim_numbers(c)}; "
                  f"the verdict {survives} the numerical uncertainty (h/2: {check.step:g} s)")
    print(f"report: {paper.report} ({paper.seconds:.0f} s)")
    return 0


def _readings(args: argparse.Namespace) -> int:
    """``ballscrew paper --readings``: the study into ``args.out`` (already checked)."""
    from ..studies.paper.readings_report import run_readings

    try:
        with load_fmu(args.plant, "plant") as plant, load_fmu(args.controller_fmu, "controller") as controller:
            res = run_readings(args.out, plant, controller)
    except KeyboardInterrupt:  # screening on the workers, or seen after a confirmation: nothing half-written
        print("ballscrew: paper --readings interrupted; nothing written (the table needs every reading)",
              file=sys.stderr)
        return INTERRUPTED
    best = res.screened[0]
    print(f"best reading: {best.reading.name}: {best.met} of 7 statements "
          f"({', '.join(f'S{v.number}' for v in best.verdicts if v.holds) or 'none'})")
    print(f"report: {res.paths[0]} ({res.seconds:.0f} s)")
    return 0
