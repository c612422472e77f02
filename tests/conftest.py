"""Shared fixtures: the FMUs are built once per test session from the working tree.

The session leaves nothing in the temporary folder: unless ``--basetemp`` is given (a folder then
kept for inspection), pytest's base temporary folder (``tmp_path``, ``tmp_path_factory``) is a fresh
``ballscrew_pytest_*`` folder removed at the end of the session. pytest's default instead keeps the
folders of the last three sessions under ``pytest-of-<user>``, about 20 MB each.
"""
from __future__ import annotations

import os
import shutil
import tempfile

import pytest

import tests.properties  # noqa: F401  (loads the hypothesis profile before the test modules)
from ballscrew_cosim.cosim.fmi.fmu import FmuFile
from ballscrew_cosim.fmu_build.build import build_all
from tests.conformance.fixtures import conformance_fmus  # noqa: F401  (the session fixture: the C test FMUs)
from tests.fmi_helpers import FMU_FILES


@pytest.hookimpl(tryfirst=True)  # before pytest's own pytest_configure reads --basetemp
def pytest_configure(config):
    if config.option.basetemp is None:
        config.option.basetemp = tempfile.mkdtemp(prefix="ballscrew_pytest_")
        config.add_cleanup(lambda: shutil.rmtree(config.option.basetemp, ignore_errors=True))


@pytest.fixture
def child_env(tmp_path):
    """The environment for a child process whose ``TMPDIR`` is a fresh, empty folder, removed after
    the test whether it passed or not: what the child leaves there (fmpy.extract's folders, which a
    child holding live instances until its exit cannot remove) does not pile up over the session."""
    folder = tmp_path / "child_tmp"
    folder.mkdir()
    yield {**os.environ, "TMPDIR": str(folder)}
    shutil.rmtree(folder, ignore_errors=True)


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("dist")
    build_all(out)
    return out


def _shared_file(path):
    """One extraction shared by every instance of the session."""
    fmu = FmuFile(path)
    yield fmu
    fmu.close()


@pytest.fixture(scope="session")
def plant_fmu(fmu_dir):
    return fmu_dir / "BallScrewPlant.fmu"


@pytest.fixture(scope="session")
def controller_fmu(fmu_dir):
    return fmu_dir / "BallScrewController.fmu"


@pytest.fixture(scope="session")
def plant_file(plant_fmu):
    yield from _shared_file(plant_fmu)


@pytest.fixture(scope="session")
def controller_file(controller_fmu):
    yield from _shared_file(controller_fmu)


# -- the native FMUs (issue 20), built by the same build into dist/native/ ------------------------------
@pytest.fixture(scope="session")
def native_plant_fmu(fmu_dir):
    return fmu_dir / "native" / "BallScrewPlant.fmu"


@pytest.fixture(scope="session")
def native_controller_fmu(fmu_dir):
    return fmu_dir / "native" / "BallScrewController.fmu"


@pytest.fixture(scope="session")
def native_plant_file(native_plant_fmu):
    yield from _shared_file(native_plant_fmu)


@pytest.fixture(scope="session")
def native_controller_file(native_controller_fmu):
    yield from _shared_file(native_controller_fmu)


@pytest.fixture(params=list(FMU_FILES))
def any_fmu(request):
    """Each of the four FMUs (a test over every kind, parametrized rather than copied)."""
    return request.getfixturevalue(FMU_FILES[request.param])


@pytest.fixture(params=["plant", "native-plant"])
def any_plant(request):
    return request.getfixturevalue(FMU_FILES[request.param])


@pytest.fixture(params=["controller", "native-controller"])
def any_controller(request):
    return request.getfixturevalue(FMU_FILES[request.param])


@pytest.fixture(scope="session")
def native_core(tmp_path_factory):
    """The C core of the native FMUs as a ctypes library (tests/native_core.py), built once."""
    from tests.native_core import Core, build_core

    return Core(build_core(tmp_path_factory.mktemp("native_core")))
