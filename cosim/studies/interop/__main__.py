"""``python -m ballscrew_cosim.cosim.studies.interop [--dist DIR] [--stop-time T]``: run every check, print the
table; exit 1 if a check fails, 2 on a usage error or a missing FMU.

``--worker MODULE:FUNCTION SPEC OUT`` is the subprocess side of :mod:`.worker` (not for users).
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

PROG = "python -m ballscrew_cosim.cosim.studies.interop"


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--worker"]:  # kept apart: a worker imports only its importer's module
        from .worker import worker_main

        return worker_main(*argv[1:4])
    from ...cli.argtypes import positive
    from . import InteropError
    from . import __doc__ as package_doc
    from .artifacts import build_artifacts, dist_artifacts
    from .checks import run_checks
    from .table import format_table

    parser = argparse.ArgumentParser(prog=PROG, description=package_doc.splitlines()[0])
    parser.add_argument("--dist", type=Path, help="take BallScrewPlant.fmu, BallScrewController.fmu (and "
                        "BallScrewSystem.ssp, else it is built) from DIR instead of building into a temp dir")
    parser.add_argument("--stop-time", type=positive, default=4.0, help="closed-loop runs [s] (default 4, "
                        "the default experiment)")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="interop_build_") as tmp:
        if args.dist is None:
            artifacts = build_artifacts(Path(tmp))
        else:
            try:
                artifacts = dist_artifacts(args.dist, Path(tmp))
            except InteropError as exc:
                print(f"{PROG}: {exc}", file=sys.stderr)
                return 2
        checks = run_checks(artifacts, args.stop_time)
    print(format_table(checks))
    failed = [c for c in checks if c.status == "FAIL"]
    for c in failed:
        if c.note and "\n" in c.note:
            print(f"\n{c.importer}: {c.note}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
