"""The FMU build run as a child process: ``python -m ballscrew_cosim.fmu_build``.

The co-simulation never imports the build machinery (pythonfmu's builder, the slaves' staging): the
commands that need fresh FMUs (``ballscrew build``, ``ssp``, ``bench``, the interop checks) run the
build's own command line in a child and take the paths it prints, one a line.
"""
from __future__ import annotations

import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

BUILD_MODULE = "ballscrew_cosim.fmu_build"


class BuildFailed(Exception):
    """The build's child process exited with an error (its messages went to stderr)."""


def run_build(out: Path, names: Sequence[str] = (), ssp_only: bool = False) -> list[Path]:
    """Build into the folder ``out``: the FMUs ``names`` (``plant``, ``controller``, ``passthrough``;
    none: both FMUs of the loop, the SSP archive and ``manifest.json``), or with ``ssp_only`` the SSP
    archive from the FMUs already in ``out``. Returns the paths written (the manifest not among them);
    :class:`BuildFailed` naming the command and its exit status. The child's stderr is ours."""
    command = [sys.executable, "-m", BUILD_MODULE, f"--out={out}", *(["--ssp-only"] if ssp_only else []), *names]
    child = subprocess.run(command, stdout=subprocess.PIPE, text=True)
    if child.returncode != 0:
        raise BuildFailed(f"the build `python {' '.join(command[1:])}` exited with status {child.returncode}")
    return [Path(line) for line in child.stdout.splitlines() if line]
