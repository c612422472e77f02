"""Where the independently computed reference responses are: ``shared/reference/plant_cases.npz``
under ``$BALLSCREW_SHARED``, else beside the repository (as laid out for development and CI), else in
this workplace's ``/work/shared``."""
from __future__ import annotations

import os
from pathlib import Path

CANDIDATES = [Path(p) for p in (os.environ.get("BALLSCREW_SHARED"),) if p] + [
    Path(__file__).resolve().parents[2] / "shared", Path("/work/shared")]


def plant_cases() -> Path:
    """The path of ``plant_cases.npz``; a missing file is an error (not a skip): the checks against the
    independent data must run."""
    for shared in CANDIDATES:
        path = shared / "reference" / "plant_cases.npz"
        if path.is_file():
            return path
    raise FileNotFoundError(f"plant_cases.npz not found in {', '.join(str(c / 'reference') for c in CANDIDATES)}: "
                            "put the shared reference data in ../shared beside the repository or set BALLSCREW_SHARED")
