"""Importer adapter: a host that is not Python, ``fmi2_host.c`` (a minimal FMI 2.0 importer in C,
beside this module), compiled with the system ``cc`` and fmpy's FMI 2.0 headers.

A pythonfmu FMU needs libpython in the host process: :func:`python_host_environment` gives what the
host needs to load it with this interpreter. The host runs as a subprocess of its own.
"""
from __future__ import annotations

import os
import subprocess
import sys
import sysconfig
import tempfile
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from . import InteropError

SOURCE = Path(__file__).resolve().parent / "fmi2_host.c"
TIMEOUT = 120.0  # [s], compiling and running
#: The warnings of the native FMUs' build (``fmu_build/native_build.py``'s ``CFLAGS``, which ``cosim`` may
#: not import: a test holds the two equal), as errors: the host compiles clean under them.
WARNINGS = ("-std=c99", "-Wall", "-Wextra", "-Werror")
CFLAGS = (*WARNINGS, "-O2")


def fmi_headers() -> Path:
    """The FMI 2.0 headers fmpy ships (``fmpy/c-code``)."""
    import fmpy

    return Path(os.path.dirname(fmpy.__file__)) / "c-code"


@contextmanager
def compiled_host(cc: str = "cc", source: Path = SOURCE, extra: Sequence[str] = ()) -> Iterator[Path]:
    """Compile the C host with ``cc``, :data:`CFLAGS` and ``extra`` (after them: a sanitizer's flags)
    and fmpy's FMI 2.0 headers into a temporary folder; yield the executable; the folder is removed on
    leaving the block. A failed compile (a warning is one) raises :class:`InteropError` with the
    command and the compiler's stderr."""
    with tempfile.TemporaryDirectory(prefix="interop_c_host_") as tmp:
        exe = Path(tmp) / "fmi2_host"
        cmd = [cc, *CFLAGS, *extra, f"-I{fmi_headers()}", "-o", str(exe), str(source), "-ldl"]
        run = subprocess.run(cmd, capture_output=True, text=True, timeout=TIMEOUT)
        if run.returncode != 0:
            raise InteropError(f"{' '.join(cmd)} failed ({run.returncode}):\n{run.stderr[-3000:]}")
        yield exe


def bare_environment(**extra: str) -> dict[str, str]:
    """A host environment with nothing of Python: ``PATH`` alone (no ``LD_PRELOAD``, ``PYTHONHOME``,
    ``PYTHONPATH``, ``LD_LIBRARY_PATH`` or virtual environment), plus ``extra``: what a native FMU needs."""
    return {"PATH": os.environ.get("PATH", "/usr/bin:/bin"), **extra}


def loaded_libraries(ld_debug_files: list[Path]) -> list[str]:
    """The shared objects the dynamic loader initialized in a process run with ``LD_DEBUG=libs`` and
    ``LD_DEBUG_OUTPUT`` (its ``calling init: PATH`` lines, in the files it wrote)."""
    found = []
    for path in ld_debug_files:
        for line in path.read_text(errors="replace").splitlines():
            if "calling init:" in line:
                found.append(line.split("calling init:", 1)[1].strip())
    return found


def needed_libraries(binary: Path) -> list[str]:
    """The ``NEEDED`` entries of a shared object's dynamic section (``readelf -d``)."""
    run = subprocess.run(["readelf", "-d", str(binary)], capture_output=True, text=True, timeout=TIMEOUT)
    if run.returncode != 0:
        raise InteropError(f"readelf -d {binary} failed ({run.returncode}): {run.stderr.strip()}")
    return sorted(line.split("[", 1)[1].rstrip("]") for line in run.stdout.splitlines() if "(NEEDED)" in line)


def python_host_environment() -> dict[str, str]:
    """What a non-Python process needs to run a pythonfmu FMU with this interpreter: libpython
    preloaded, PYTHONHOME and the standard library's paths; all from sysconfig, nothing fixed."""
    libdir, library = sysconfig.get_config_var("LIBDIR"), sysconfig.get_config_var("LDLIBRARY")
    libpython = Path(libdir) / library
    if not sysconfig.get_config_var("Py_ENABLE_SHARED") or not libpython.exists():
        raise InteropError(f"this Python has no shared libpython ({libpython}); a C host cannot load the FMU")
    # the standard library and lib-dynload (its C extension modules, e.g. _ctypes), of the base
    # installation even when this process runs in a virtual environment
    paths = [sysconfig.get_path("stdlib"), sysconfig.get_config_var("DESTSHARED")]
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    env.update(LD_PRELOAD=str(libpython), PYTHONHOME=sys.base_prefix,
               PYTHONPATH=os.pathsep.join(dict.fromkeys(p for p in paths if p)))
    return env


def run_plant(exe: Path, plant_fmu: Path, parameters: dict[str, float], torques: np.ndarray, h: float,
              env: dict[str, str] | None = None) -> dict:
    """Run the host ``exe`` on the plant FMU (extracted into a temporary folder, removed afterwards)
    with ``parameters`` (by name, set by value reference) and torque ``torques[k]`` [N.m] held over
    step ``k`` of ``h`` [s], in the environment ``env`` (default :func:`python_host_environment`, what
    a pythonfmu FMU needs): its CSV columns, exit status, stderr and command."""
    from fmpy import extract, read_model_description

    md = read_model_description(str(plant_fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    with tempfile.TemporaryDirectory(prefix="interop_c_run_") as tmp:
        fmu_dir = Path(extract(str(plant_fmu), unzipdir=str(Path(tmp) / "plant_fmu")))
        torque_file = Path(tmp) / "torque.txt"
        torque_file.write_text("".join(f"{float(u)!r}\n" for u in torques))
        cmd = [str(exe), "--fmu", str(fmu_dir), "--model", md.coSimulation.modelIdentifier, "--guid", md.guid,
               "--step", repr(h), "--torque", str(torque_file), "--vr-torque", str(vr["torque"]),
               "--vr-theta", str(vr["theta"]), "--vr-x", str(vr["x"]), "--vr-sticking", str(vr["sticking"])]
        for name, value in parameters.items():
            cmd += ["--set", f"{vr[name]}={float(value)!r}"]
        run = subprocess.run(cmd, env=python_host_environment() if env is None else env, capture_output=True,
                             text=True, timeout=TIMEOUT)
    lines = run.stdout.strip().splitlines()
    data = np.loadtxt(lines[1:], delimiter=",", ndmin=2) if len(lines) > 1 else np.zeros((0, 4))
    return {"returncode": run.returncode, "stderr": run.stderr, "header": lines[0] if lines else "",
            "time": data[:, 0], "theta": data[:, 1], "x": data[:, 2], "sticking": data[:, 3].astype(bool),
            "command": cmd}
