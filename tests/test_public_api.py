"""The public API: ``import ballscrew_cosim.cosim`` hands out the names a user needs, each documented
(numpydoc: a function says its ``Parameters`` or ``Returns``), and nothing of the studies or the
command line comes with it."""
from __future__ import annotations

import inspect
import subprocess
import sys

import pytest

import ballscrew_cosim.cosim as api

#: The names the README's API examples use; the API may hand out more, never fewer.
REQUIRED = {"simulate_system", "run_system", "read_ssp", "SspSystem", "SystemSpec", "Master", "Component",
            "Result", "FmuFile", "CosimError", "ConfigError", "FmuError", "FmiCallError", "Scenario", "run_loop",
            "RunReport", "preset", "PRESETS", "PlantParams", "ControllerParams"}


def test_every_required_name_is_public():
    assert REQUIRED <= set(api.__all__), sorted(REQUIRED - set(api.__all__))
    assert len(set(api.__all__)) == len(api.__all__)


@pytest.mark.parametrize("name", sorted(api.__all__))
def test_each_name_is_documented(name):
    obj = getattr(api, name)
    if not (inspect.isclass(obj) or callable(obj)):  # data (PRESETS): named in the package's docstring
        assert f":data:`{name}`" in api.__doc__, name
        return
    doc = inspect.getdoc(obj) or ""
    assert len(doc.split()) >= 5, f"{name}: {doc!r}"
    if inspect.isfunction(obj):
        sections = [line.strip() for line in doc.splitlines()]
        numpydoc = [s for s in ("Parameters", "Returns") if s in sections
                    and sections[sections.index(s) + 1] == "-" * len(s)]
        assert numpydoc, f"{name}: no numpydoc Parameters or Returns section"


def test_the_api_loads_no_study_and_no_parser():
    """``import ballscrew_cosim.cosim`` alone imports neither ``studies`` nor ``cli`` (nor the build)."""
    script = ("import sys, ballscrew_cosim.cosim\n"
              "print(sorted(m for m in sys.modules if m.startswith(('ballscrew_cosim.cosim.studies', "
              "'ballscrew_cosim.cosim.cli', 'ballscrew_cosim.fmu_build'))))")
    run = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0 and run.stdout.strip() == "[]", run.stdout + run.stderr
