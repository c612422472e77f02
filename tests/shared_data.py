"""Where the independently computed reference responses are: ``shared/reference/plant_cases.npz``
beside the repository (as laid out for development and CI), or under ``$BALLSCREW_SHARED``."""
from __future__ import annotations

import os
from pathlib import Path

SHARED = Path(os.environ.get("BALLSCREW_SHARED", Path(__file__).resolve().parents[2] / "shared"))
PLANT_CASES = SHARED / "reference" / "plant_cases.npz"


def plant_cases() -> Path:
    """The path of ``plant_cases.npz``; a missing file is an error (not a skip): the checks against the
    independent data must run."""
    if not PLANT_CASES.is_file():
        raise FileNotFoundError(f"{PLANT_CASES} not found: the shared reference data must sit in ../shared "
                                "beside the repository (or set BALLSCREW_SHARED)")
    return PLANT_CASES
