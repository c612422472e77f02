"""``ballscrew ssp``: ``BallScrewSystem.ssp`` from the built FMUs of a folder, validated against the
SSP 1.0 schemas."""
from __future__ import annotations

import argparse
import sys

from ...model.system import CONTROLLER, MODEL_NAMES, PLANT
from ..fmi.ssp_schema import validate_ssp
from ..loop.child_build import BuildFailed, run_build
from ..loop.manifest import load_fmu
from .argtypes import UsageError, output_path
from .common import DIST


def add_parser(sub) -> None:
    ssp = sub.add_parser("ssp", help="write dist/BallScrewSystem.ssp (SSP 1.0) from the built FMUs")
    ssp.add_argument("--out", type=output_path, default=DIST, help="folder of the FMUs and the SSP (default: dist/)")
    ssp.set_defaults(func=command)


def command(args: argparse.Namespace) -> int:
    for which in (PLANT, CONTROLLER):  # refuse missing, corrupted or stale FMUs before the build
        load_fmu(args.out / f"{MODEL_NAMES[which]}.fmu", which).close()
    try:
        (ssp,) = run_build(args.out, ssp_only=True)
    except BuildFailed as exc:
        print(f"ballscrew: error: {exc}", file=sys.stderr)
        return 1
    problems = validate_ssp(ssp)
    if problems:
        raise UsageError(f"{ssp} does not validate against the SSP 1.0 schemas: {problems[0]}")
    print(ssp)
    return 0
