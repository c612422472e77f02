"""The session fixture of the conformance tests: every test FMU built once per pytest session into a
folder of the session's temporary folder, removed at the end of the session. A model that does not
compile is an error of every test that uses the fixture (``BuildError`` with the compiler's output),
not a skip: the suite needs ``cc`` anyway (the C-host tests)."""
from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from .build import build_all


@pytest.fixture(scope="session")
def conformance_fmus(tmp_path_factory) -> dict[str, Path]:
    """Model name -> path of its FMU (``Types``, ``Stair``, ``Gain``, ``Integrator``, ``Clock``, ``FixedStep``,
    ``Warn``)."""
    out = tmp_path_factory.mktemp("conformance")
    yield build_all(out)
    shutil.rmtree(out, ignore_errors=True)
