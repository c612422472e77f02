"""``ballscrew interop``: the FMUs and the SSP run by importers other than the project's master
(:mod:`..studies.interop`), one line a check; exit 1 if a check fails."""
from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

from .argtypes import UsageError, positive


def add_parser(sub) -> None:
    interop = sub.add_parser("interop", help="run the FMUs and the SSP with libcosim, fmpy and a C host, against "
                                             "the master")
    interop.add_argument("--dist", type=Path, help="take BallScrewPlant.fmu, BallScrewController.fmu (and "
                         "BallScrewSystem.ssp, else it is built) from DIR instead of building into a temp dir")
    interop.add_argument("--stop-time", type=positive, default=4.0, help="closed-loop runs [s] (default 4, "
                         "the default experiment)")
    interop.set_defaults(func=command)


def command(args: argparse.Namespace) -> int:
    from ..studies.interop import InteropError
    from ..studies.interop.files_under_test import build_artifacts, dist_artifacts
    from ..studies.interop.importer_checks import run_checks
    from ..studies.interop.table import format_table

    with tempfile.TemporaryDirectory(prefix="interop_build_") as tmp:
        if args.dist is None:
            artifacts = build_artifacts(Path(tmp))
        else:
            try:
                artifacts = dist_artifacts(args.dist, Path(tmp))
            except InteropError as exc:
                raise UsageError(str(exc)) from None
        checks = run_checks(artifacts, args.stop_time)
    print(format_table(checks))
    failed = [c for c in checks if c.status == "FAIL"]
    for c in failed:
        if c.note and "\n" in c.note:
            print(f"\n{c.importer}: {c.note}", file=sys.stderr)
    return 1 if failed else 0
