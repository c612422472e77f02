"""Shared fixtures: the FMUs are built once per test session from the working tree."""
from __future__ import annotations

import pytest

import tests.properties  # noqa: F401  (loads the hypothesis profile before the test modules)

from ballscrew_cosim.cosim.fmu import FmuFile
from ballscrew_cosim.fmu_build.build import build_all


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
