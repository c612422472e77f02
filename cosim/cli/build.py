"""``ballscrew build``: the FMUs, the SSP archive and ``manifest.json`` into a folder (the build runs
as a child process, :mod:`..loop.child_build`)."""
from __future__ import annotations

import argparse
import sys

from ..files.paths import check_folder
from ..loop.child_build import BuildFailed, run_build
from .argtypes import output_path, refused
from .common import DIST


def add_parser(sub) -> None:
    build = sub.add_parser("build", help="build the FMUs into dist/")
    build.add_argument("--out", type=output_path, default=DIST, help="output folder (default: dist/)")
    build.set_defaults(func=command)


def command(args: argparse.Namespace) -> int:
    with refused():
        check_folder(args.out, "--out")
    try:
        paths = run_build(args.out)
    except BuildFailed as exc:
        print(f"ballscrew: error: {exc}", file=sys.stderr)
        return 1
    for path in paths:
        print(path)
    return 0
