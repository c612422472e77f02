"""Small helpers for driving an FMU instance through fmpy in tests."""
from __future__ import annotations

import ast
import resource
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from fmpy.fmi1 import FMICallException

from ballscrew_cosim.cosim.fmi.fmu import Instance


def initialize(inst: Instance, reals: dict | None = None, integers: dict | None = None,
               booleans: dict | None = None) -> Instance:
    """``inst`` through setupExperiment / initialization with the values set by name and type."""
    s = inst.slave
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    if integers:
        s.setInteger([inst.vr(k) for k in integers], list(integers.values()))
    if reals:
        s.setReal([inst.vr(k) for k in reals], [float(v) for v in reals.values()])
    if booleans:
        s.setBoolean([inst.vr(k) for k in booleans], list(booleans.values()))
    s.exitInitializationMode()
    return inst


def initialized(fmu_file, name: str, integers: dict[str, int] | None = None, **params) -> Instance:
    """A new instance through initialization with the Integer ``integers`` and the Real ``params``."""
    return initialize(fmu_file.instantiate(name), params, integers)


def refused(call, *args, status: str) -> FMICallException:
    """Assert that an fmpy call fails with ``status`` ('discard', 'fatal', ...) and return the error."""
    with pytest.raises(FMICallException) as info:
        call(*args)
    assert f"({status})" in str(info.value), str(info.value)
    return info.value


ROOT = Path(__file__).resolve().parents[1]
CHILD_MEMORY = 4 * 2**30  # [B] address space of a child process (an interpreter with fmpy, numpy and an FMU)


def run_child(script: str, env: dict, timeout: float = 120) -> subprocess.CompletedProcess:
    """``script`` in a child Python (from the project folder, so ``tests`` imports) with a memory
    limit and a timeout: for calls that could crash, run away or exhaust memory."""
    def limit_memory() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (CHILD_MEMORY, CHILD_MEMORY))
    return subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=timeout,
                          env=env, cwd=ROOT, preexec_fn=limit_memory)


def bundled_modules(fmu_path) -> dict[str, bytes]:
    """The Python files an FMU bundles under its own package, by path inside that package
    (``model/plant.py``, ``fmu_build/slaves/plant.py``...), with the entry module as ``<entry>``."""
    with zipfile.ZipFile(fmu_path) as z:
        out = {}
        for name in z.namelist():
            if name.startswith("resources/bscosim_") and name.endswith(".py"):
                inner = name.split("/", 2)[2] if name.count("/") >= 2 else "<entry>"
                out[inner] = z.read(name)
        return out


def assert_bundles(fmu_path, required: set[str], excluded: tuple[str, ...]) -> None:
    """The FMU bundles every module of ``required`` and none of ``excluded`` (paths inside its package)."""
    modules = set(bundled_modules(fmu_path))
    assert required <= modules, f"missing: {sorted(required - modules)}"
    for other in excluded:
        assert other not in modules, f"{fmu_path.name} bundles {other}"


def assert_imports_only_stdlib_and_own_package(fmu_path) -> None:
    """Every bundled module (AST) imports only the standard library, pythonfmu and the FMU's package."""
    modules = bundled_modules(fmu_path)
    assert modules
    for name, source in modules.items():
        for node in ast.walk(ast.parse(source)):
            if isinstance(node, ast.Import):
                roots = [a.name.split(".")[0] for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                roots = [node.module.split(".")[0]]
            else:
                continue
            for root in roots:
                assert root in sys.stdlib_module_names or root == "pythonfmu" or root.startswith("bscosim_"), (
                    f"{name} imports {root}")


#: The session fixtures of the FMU files by kind: the pythonfmu FMUs and the native ones (tests/conftest.py).
FMU_FILES = {"plant": "plant_file", "controller": "controller_file", "native-plant": "native_plant_file",
             "native-controller": "native_controller_file"}


def is_native(fmu_file) -> bool:
    """Whether ``fmu_file`` is one of the native FMUs (``fmu_build/native_build.py``) or a pythonfmu one."""
    return "native_build" in (fmu_file.model_description.generationTool or "")


def call_refusal(fmu_file) -> str:
    """The status of a refused call (an invalid parameter at exitInitializationMode, a call out of
    order, a refused value or state): fmi2Error, as FMI 2.0 means it, from a native FMU; fmi2Fatal from
    a pythonfmu one, which turns every exception into fatal (issue 20 item 9)."""
    return "error" if is_native(fmu_file) else "fatal"
