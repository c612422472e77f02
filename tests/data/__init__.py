"""The reference data kept with the tests (``tests/data/``, described in ``tests/data/README.md``).

A missing or altered file is an error, not a skip: the checks against the independent data must run.
The expected SHA-256 of each file is read from the README's table, so the record and the check are
one text.
"""
from __future__ import annotations

import hashlib
import re
from pathlib import Path

import numpy as np

DATA = Path(__file__).resolve().parent
README = DATA / "README.md"


def expected_sha256(name: str) -> str:
    """The SHA-256 that ``README.md`` records for the file ``name`` (its table row: `` `name` | ... | hex``)."""
    for line in README.read_text().splitlines():
        if line.startswith(f"| `{name}` |"):
            match = re.search(r"\b[0-9a-f]{64}\b", line)
            if match:
                return match.group(0)
    raise LookupError(f"{README} records no SHA-256 for {name!r}")


def verified(name: str) -> Path:
    """The path of ``tests/data/name`` after checking it against the checksum in the README."""
    path = DATA / name
    if not path.is_file():
        raise FileNotFoundError(f"reference data {path} is missing (it is part of the repository)")
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    expected = expected_sha256(name)
    if digest != expected:
        raise ValueError(f"{path}: SHA-256 {digest} differs from {expected}, the one recorded in {README.name}")
    return path


def plant_cases() -> dict[str, np.ndarray]:
    """Every array of ``plant_cases.npz`` by name (``NAME__params``, ``NAME__torque``, ...; see the README)."""
    with np.load(verified("plant_cases.npz")) as data:
        return {key: data[key] for key in data.files}
