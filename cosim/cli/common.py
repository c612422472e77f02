"""Options and outputs that several commands share: the FMU files (the pythonfmu pair of ``dist/`` or the
native pair of ``dist/native/``), the accuracy-controlled mode's options (``run`` and ``simulate``) and
the checks of the output paths."""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from ...model.system import CONTROLLER, MODEL_NAMES, PLANT
from ..files.atomic import replacing
from ..files.paths import check_file
from .argtypes import UsageError, output_path, positive, positive_pairs, refused

DIST = Path("dist")
PLANT_FMU = DIST / f"{MODEL_NAMES[PLANT]}.fmu"
CONTROLLER_FMU = DIST / f"{MODEL_NAMES[CONTROLLER]}.fmu"
#: The folder of each FMU kind ``--fmus`` names: the pythonfmu FMUs (the design card's artifacts) or the
#: native C FMUs of the same model, which the build writes into ``dist/native/`` (``fmu_build.native_build.FOLDER``).
FMU_FOLDERS = {"python": DIST, "native": DIST / "native"}


def add_fmu_options(command: argparse.ArgumentParser) -> None:
    """``--fmus {python,native}`` and ``--plant``, ``--controller-fmu`` (which win over ``--fmus``); read
    them with :func:`chosen_fmus`."""
    command.add_argument("--fmus", choices=list(FMU_FOLDERS), default="python",
                         help="the FMU pair: python, the pythonfmu FMUs of dist/ (default), or native, the C FMUs "
                              "of the same model in dist/native/ (the same results, faster)")
    command.add_argument("--plant", type=Path, default=None, help="a plant FMU (default: the --fmus pair's)")
    command.add_argument("--controller-fmu", type=Path, default=None,
                         help="a controller FMU (default: the --fmus pair's)")


def chosen_fmus(args: argparse.Namespace) -> None:
    """Set ``args.plant`` and ``args.controller_fmu`` not given on the command line to the files of the
    ``--fmus`` folder (:data:`FMU_FOLDERS`)."""
    folder = FMU_FOLDERS[args.fmus]
    if args.plant is None:
        args.plant = folder / PLANT_FMU.name
    if args.controller_fmu is None:
        args.controller_fmu = folder / CONTROLLER_FMU.name


def add_controlled_options(command: argparse.ArgumentParser, scales: str) -> None:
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


def controlled_options(args: argparse.Namespace) -> dict[str, float]:
    """The ``--error-scale NAME.VAR=SCALE`` values (empty if none is given); without ``--tolerance``
    every option of the controlled mode is refused (the fixed mode steps by ``--step``)."""
    if args.tolerance is None:
        given = next((option for option, value in (("--error-scale", args.error_scale), ("--min-step", args.min_step),
                                                   ("--max-step", args.max_step), ("--summary", args.summary),
                                                   ("--refine", getattr(args, "refine", None)))
                      if value), None)
        if given:
            raise UsageError(f"{given} needs --tolerance (without it the fixed mode steps by --step)")
        return {}

    def qualified(name: str) -> bool:
        instance, dot, variable = name.partition(".")
        return bool(dot and instance and variable)

    return positive_pairs(args.error_scale, "--error-scale", qualified, "expected NAME.VAR=SCALE, e.g. plant.x=4e-7")


def check_outputs(args: argparse.Namespace, inputs: list[Path], out_suffixes: tuple[str, ...]) -> None:
    """Refuse, before any work, an ``--out``, ``--plot`` (``.png``) or ``--summary`` (``.json``) that
    would overwrite an input or one another (:func:`..files.paths.check_file`)."""
    with refused():
        check_file(args.out, "--out", inputs, out_suffixes)
        if args.plot is not None:
            check_file(args.plot, "--plot", [*inputs, args.out], (".png",))
        if getattr(args, "summary", None) is not None:
            check_file(args.summary, "--summary", [*inputs, args.out, *([args.plot] if args.plot else [])], (".json",))


def write_summary(path: Path, summary) -> None:
    """The controlled mode's summary as JSON, written whole or not at all."""
    with replacing(path) as temporary:
        temporary.write_text(json.dumps(summary.as_dict(), indent=2) + "\n")
