"""Interoperability checks: the FMUs and the SSP run by importers other than the project's master.

``python -m ballscrew_cosim.cosim.interop`` (``make interop``) builds the FMUs and ``BallScrewSystem.ssp`` into a
temporary folder (or takes them from ``--dist DIR``), runs every check below and prints one line per
check: importer, what was run, maximum deviation from the reference, tolerance, result. Results are
``pass``, ``FAIL``, ``skip`` (a tool is missing) or ``known``: a difference that comes from the
importer's own loop and whose cause the check verifies (see fmpy.ssp); only ``FAIL`` fails the run.

* **libcosim (FMUs)**: libcosimpy's ``CosimExecution.from_step_size`` with both FMUs, the start values
  of the default scenario (PI+AFF, 400 nm, dual-mode) and the two connections, against the master with
  ``algorithm="jacobi"`` (libcosim's fixed-step algorithm is Jacobi), at every communication step:
  ``x`` and ``torque`` within 1e-9 of their amplitudes.
* **libcosim (start)**: the same with the sine reference, whose torque at t = 0 is not zero, over the
  first 10 ms: the torque the plant applies over step k (libcosim's observed ``plant.torque``) must be
  the master's controller torque at t_(k-1) -- for k = 1 the torque computed *after*
  ``fmi2ExitInitializationMode`` -- so the order of exchange at the start is checked, not assumed.
* **libcosim (SSP)**: ``CosimExecution.from_ssp_file`` on the archive (``SystemStructure.ssd``, preset
  dual-mode, step size from the SSD's OSP annotation) and on the ``table1.ssd`` variant of the
  extracted archive, against the master with the same preset.
* **fmpy.ssp**: ``fmpy.ssp.simulation.simulate_ssp`` on the archive, the SSD's parameter set passed as
  its ``parameter_set`` (it does not apply the SSD's bindings). With the quintic reference it agrees to
  1e-9. With the SSD's rise-return reference it agrees until t = 0.02 s and then differs (``known``):
  it advances ``time += step``, so its communication point there is 0.019999999999999934, and the
  controller samples the reference acceleration on the other side of the jump at the end of the
  first blend for one step. And it starts every connector at 0.0 (``known``, shown with the sine
  reference): the plant's first step runs with torque 0, not u(0).
* **fmpy.simulate_fmu**: the plant FMU alone in fmpy's stock simulator, a piecewise-constant torque
  (a sine of twice the breakaway torque held over each 1 ms step, given as a staircase table), against
  ``model.plant.Plant`` stepped with the same torques and the same step sizes: relative 1e-12.
* **C host**: ``tests/c_host/fmi2_host.c``, compiled with the system ``cc`` and the FMI 2.0 headers of
  the installed fmpy, runs the extracted plant FMU with libpython preloaded; against
  ``model.plant.Plant``: relative 1e-12, and the host must exit 0.

pythonfmu FMUs share one interpreter per process, and libcosim and fmpy's simulators extract and
load their own copies: every third-party importer therefore runs in a subprocess of its own
(``python -m ballscrew_cosim.cosim.interop --worker NAME SPEC OUT``), so that a crash is a failed check and cannot
disturb the FMU instances of the calling process. The master references run in the calling process.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import time
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
C_HOST_SOURCE = ROOT / "tests" / "c_host" / "fmi2_host.c"

CLOSED_LOOP_TOLERANCE = 1e-9  # of the amplitude (max |reference|) of x and of torque
PLANT_TOLERANCE = 1e-12  # relative, plant alone
STEP = 1e-4  # the scenario's communication step [s]
STEP_NS = 100_000  # the same in libcosim's integer nanoseconds
PLANT_STEP = 1e-3  # plant-alone runs
WORKER_TIMEOUT = 300.0


class InteropError(Exception):
    """A worker or a tool failed: the message says which and how (exit status, end of stderr)."""


@dataclass
class Artifacts:
    plant: Path
    controller: Path
    ssp: Path


@dataclass
class Check:
    importer: str
    what: str
    deviation: float | None
    tolerance: float
    status: str  # "pass", "FAIL", "skip", "known" (see the module docstring)
    note: str = ""
    seconds: float = 0.0
    details: dict = field(default_factory=dict)


# -- building ---------------------------------------------------------------------------------------

def build_artifacts(out_dir: Path) -> Artifacts:
    """Build both FMUs and the SSP into ``out_dir``."""
    from ..fmu_build.build import build_all
    from ..fmu_build.ssp import build_ssp

    plant, controller = build_all(Path(out_dir))
    return Artifacts(plant, controller, build_ssp(Path(out_dir), plant, controller))


# -- references ---------------------------------------------------------------------------------------

def master_run(plant_file, controller_file, scenario) -> dict[str, np.ndarray]:
    """The project's master on ``scenario`` (its algorithm as given): time, x, torque, theta per step."""
    from .scenario import run_scenario

    rows, result = run_scenario(scenario, plant_file, controller_file)
    if result.error:
        raise InteropError(f"master: {result.error}")
    return {"time": rows["time"].copy(), "x": rows["x"].copy(), "torque": rows["torque"].copy(),
            "theta": rows["theta"].copy()}


def plant_reference(params, torques: np.ndarray, steps: np.ndarray) -> dict[str, np.ndarray]:
    """``model.plant.Plant`` from rest, torque ``torques[k]`` held over step ``k`` of size ``steps[k]``:
    theta, x and sticking at the start and after every step."""
    from ..model.plant import Mode, Plant, PlantState

    plant = Plant(params)
    state = plant.settle(PlantState(), float(torques[0]) if len(torques) else 0.0)  # as the FMU initializes
    n = len(torques)
    theta, stick = np.zeros(n + 1), np.zeros(n + 1, dtype=bool)
    theta[0], stick[0] = state.theta, state.mode == Mode.STICK
    for k in range(n):
        state = plant.advance(state, float(torques[k]), float(steps[k]))
        theta[k + 1], stick[k + 1] = state.theta, state.mode == Mode.STICK
    return {"theta": theta, "x": params.lead * theta, "sticking": stick}


def sine_torques(params, steps: int, h: float, factor: float = 2.0, frequency: float = 1.0) -> np.ndarray:
    """``factor`` times the breakaway torque, sine of ``frequency`` [Hz], sampled at ``k*h`` (held)."""
    amplitude = factor * params.breakaway_torque
    return np.array([amplitude * math.sin(2.0 * math.pi * frequency * k * h) for k in range(steps)])


def relative_deviation(values: np.ndarray, reference: np.ndarray) -> float:
    """``max |values - reference| / max |reference|`` (absolute if the reference is all zero)."""
    values, reference = np.asarray(values, dtype=float), np.asarray(reference, dtype=float)
    if values.shape != reference.shape:
        raise InteropError(f"compared series differ in length: {values.shape} vs {reference.shape}")
    scale = float(np.max(np.abs(reference))) if reference.size else 0.0
    error = float(np.max(np.abs(values - reference))) if reference.size else 0.0
    return error / scale if scale > 0.0 else error


def closed_loop_deviation(result: dict, reference: dict, rows: np.ndarray | None = None) -> dict[str, float]:
    """Deviation of ``x`` and ``torque`` of ``result`` (rows ``rows`` of the reference, default all)
    relative to the reference's amplitude, and ``max`` of both."""
    rows = np.arange(len(reference["x"])) if rows is None else rows
    dev = {name: relative_deviation(result[name], reference[name][rows]) for name in ("x", "torque")}
    dev["max"] = max(dev.values())
    return dev


# -- subprocess workers ------------------------------------------------------------------------------

def run_worker(name: str, spec: dict, timeout: float = WORKER_TIMEOUT) -> dict[str, np.ndarray]:
    """Run worker ``name`` in a fresh interpreter; return its arrays. A crash or a non-zero exit
    raises :class:`InteropError` with the exit status and the end of its stderr."""
    with tempfile.TemporaryDirectory(prefix="interop_") as tmp:
        spec_path, out_path = Path(tmp) / "spec.json", Path(tmp) / "out.npz"
        spec_path.write_text(json.dumps(spec))
        try:
            run = subprocess.run([sys.executable, "-m", "ballscrew_cosim.cosim.interop", "--worker", name, str(spec_path),
                                  str(out_path)], capture_output=True, text=True, timeout=timeout,
                                 cwd=str(ROOT))
        except subprocess.TimeoutExpired:
            raise InteropError(f"worker {name}: no result within {timeout:.0f} s") from None
        if run.returncode != 0 or not out_path.exists():
            tail = "\n".join((run.stderr or run.stdout).strip().splitlines()[-15:])
            raise InteropError(f"worker {name} exited with status {run.returncode}:\n{tail}")
        with np.load(out_path, allow_pickle=False) as data:
            return {key: data[key] for key in data.files}


def _libcosim_quiet() -> None:
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

    log_output_level(CosimLogLevel.WARNING)


def _libcosim_observe(execution, steps: int, step_ns: int, signals: list[tuple[str, str]]) -> dict:
    """Run ``steps`` steps with a buffered time-series observer on ``signals`` (instance, variable);
    return the samples of every step 0..steps with their step numbers and times [s]."""
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimObserver import CosimObserver

    index = {info.name.decode(): info.index for info in execution.slave_infos()}
    refs = {name: {v.name.decode(): v.reference for v in execution.slave_variables(i)}
            for name, i in index.items()}
    observer = CosimObserver.create_time_series(buffer_size=steps + 16)
    execution.add_observer(observer)
    for instance, variable in signals:
        if not observer.start_time_series(index[instance], refs[instance][variable], CosimVariableType.REAL):
            raise InteropError(f"libcosim: cannot observe {instance}.{variable}")
    if not execution.simulate_until(steps * step_ns):
        raise InteropError(f"libcosim: simulate_until failed: {execution.status()}")
    out = {}
    for instance, variable in signals:
        times, numbers, values, start = [], [], [], 0
        while start <= steps:
            # libcosimpy 0.0.6 trims one sample per step number 0 it finds, so ask in chunks until
            # every step has arrived
            t, s, v = observer.time_series_real_samples(index[instance], refs[instance][variable], start, 4096)
            if not s:
                break
            times += t
            numbers += s
            values += v
            start = s[-1] + 1
        out[f"{instance}.{variable}"] = np.array(values)
        out["step"], out["time_ns"] = np.array(numbers), np.array(times)
    if len(out["step"]) != steps + 1 or not np.array_equal(out["step"], np.arange(steps + 1)):
        raise InteropError(f"libcosim: observed steps {out['step'][:3]}...{out['step'][-3:]}, expected 0..{steps}")
    if not np.array_equal(out["time_ns"], out["step"] * step_ns):
        raise InteropError("libcosim: observed time points are not k * step")
    return out


_CLOSED_LOOP_SIGNALS = [("plant", "x"), ("plant", "theta"), ("plant", "torque"), ("controller", "torque")]


def _worker_libcosim_fmus(spec: dict) -> dict:
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimSlave import CosimLocalSlave

    _libcosim_quiet()
    execution = CosimExecution.from_step_size(step_size=int(spec["step_ns"]))
    index, slaves = {}, []
    for name in ("plant", "controller"):
        slave = CosimLocalSlave(fmu_path=str(spec[name]), instance_name=name)
        slaves.append(slave)  # keep alive for the execution's lifetime
        index[name] = execution.add_local_slave(slave)
        if index[name] < 0:
            raise InteropError(f"libcosim: cannot add {spec[name]}")
    variables = {name: {v.name.decode(): v for v in execution.slave_variables(i)} for name, i in index.items()}
    setters = {0: execution.real_initial_value, 1: execution.integer_initial_value,
               3: execution.boolean_initial_value}  # CosimVariableType REAL, INTEGER, BOOLEAN
    convert = {0: float, 1: int, 3: bool}
    for path, value in spec["start_values"].items():
        instance, variable = path.split(".", 1)
        v = variables[instance][variable]
        if not setters[v.type](index[instance], v.reference, convert[v.type](value)):
            raise InteropError(f"libcosim: initial value {path} = {value!r} refused")
    for src, dst in spec["connections"]:
        (si, sv), (di, dv) = src.split(".", 1), dst.split(".", 1)
        if execution.connect_real_variables(index[si], variables[si][sv].reference,
                                            index[di], variables[di][dv].reference) != 0:  # 0: success
            raise InteropError(f"libcosim: cannot connect {src} -> {dst}")
    return _libcosim_observe(execution, int(spec["steps"]), int(spec["step_ns"]), _CLOSED_LOOP_SIGNALS)


def _worker_libcosim_ssp(spec: dict) -> dict:
    from libcosimpy.CosimExecution import CosimExecution

    _libcosim_quiet()
    path = spec["ssp"]
    with tempfile.TemporaryDirectory(prefix="interop_ssp_") as tmp:
        if spec.get("ssd"):  # a variant: libcosim takes the path of an .ssd file in an extracted archive
            with zipfile.ZipFile(path) as z:
                z.extractall(tmp)
            path = str(Path(tmp) / spec["ssd"])
        step_ns = spec.get("step_ns")
        execution = (CosimExecution.from_ssp_file(path, step_ns) if step_ns
                     else CosimExecution.from_ssp_file(path))  # step size from the SSD's OSP annotation
        return _libcosim_observe(execution, int(spec["steps"]), int(spec.get("expect_step_ns") or step_ns),
                                 _CLOSED_LOOP_SIGNALS)


def _worker_fmpy_simulate_fmu(spec: dict) -> dict:
    from fmpy import simulate_fmu

    h, torques = float(spec["h"]), np.array(spec["torques"], dtype=float)
    n = len(torques)
    t = np.arange(n + 1) * h  # the communication points fmpy computes: start + k * output_interval
    # Staircase table: (t_k, u_(k-1)), (t_k, u_k) for every k. fmpy sets an input at each communication
    # point from the table; at a duplicated time point it takes the value after the jump, so u_k is
    # held over [t_k, t_k+1) exactly (a plain (t_k, u_k) table would be interpolated between points).
    signal = np.zeros(2 * n, dtype=[("time", "f8"), ("torque", "f8")])
    signal["time"] = np.repeat(t, 2)[1:-1]
    signal["torque"] = np.repeat(torques, 2)
    result = simulate_fmu(spec["fmu"], start_time=0.0, stop_time=float(t[-1]), output_interval=h,
                          input=signal, start_values=spec["start_values"],
                          output=["theta", "x", "sticking", "torque"])
    return {name: np.asarray(result[name]) for name in result.dtype.names}


def _fmpy_parameter_set(ssp: str, overrides: dict):
    """The ParameterSet for ``simulate_ssp``: names ``component.variable``. fmpy's ``read_ssd`` parses
    the components' ParameterBindings (of SystemStructure.ssd: it reads no other variant) but
    ``simulate_ssp`` does not apply them; it applies only its ``parameter_set`` argument, matching
    names by the component prefix. ``overrides`` (``component.variable``: int or float) replace values."""
    from fmpy.ssp.ssd import Parameter, ParameterSet, find_components, read_ssd

    ssd = read_ssd(ssp)
    merged = ParameterSet(name="interop")
    for component in find_components(ssd.system):
        for parameter_set in (s for b in component.parameterBindings for s in b.parameterValues):
            for p in parameter_set.parameters:
                merged.parameters.append(Parameter(name=f"{component.name}.{p.name}", type=p.type,
                                                   value=p.value, unit=p.unit))
    for name, value in overrides.items():
        merged.parameters = [p for p in merged.parameters if p.name != name]
        merged.parameters.append(Parameter(name=name, type="Real" if isinstance(value, float) else "Integer",
                                           value=str(value)))
    return merged


def _worker_fmpy_ssp(spec: dict) -> dict:
    from fmpy.ssp.simulation import simulate_ssp

    parameter_set = _fmpy_parameter_set(spec["ssp"], spec.get("overrides", {}))
    result = simulate_ssp(spec["ssp"], stop_time=float(spec["stop_time"]), step_size=float(spec["step"]),
                          parameter_set=parameter_set)
    return {name: np.asarray(result[name], dtype=float) for name in
            ("time", "plant.x", "plant.theta", "plant.torque", "controller.torque")}


WORKERS = {
    "libcosim-fmus": _worker_libcosim_fmus,
    "libcosim-ssp": _worker_libcosim_ssp,
    "fmpy-simulate-fmu": _worker_fmpy_simulate_fmu,
    "fmpy-ssp": _worker_fmpy_ssp,
}


def _worker_main(name: str, spec_path: str, out_path: str) -> int:
    arrays = WORKERS[name](json.loads(Path(spec_path).read_text()))
    np.savez(out_path, **arrays)
    return 0


# -- the importers, each in a subprocess -----------------------------------------------------------------

def libcosim_fmus(artifacts: Artifacts, scenario, steps: int) -> dict[str, np.ndarray]:
    from .scenario import CONNECTIONS

    spec = {"plant": str(artifacts.plant), "controller": str(artifacts.controller), "steps": steps,
            "step_ns": round(scenario.step * 1e9), "start_values": scenario.start_values(),
            "connections": [list(c) for c in CONNECTIONS]}
    return _closed_loop_names(run_worker("libcosim-fmus", spec))


def libcosim_ssp(ssp: Path, steps: int, ssd: str | None = None, step_ns: int | None = None) -> dict[str, np.ndarray]:
    """``from_ssp_file`` on the archive (``ssd=None``: SystemStructure.ssd) or on the variant ``ssd``
    of the extracted archive; ``step_ns=None`` takes the step from the SSD's annotation (1e-4 s)."""
    spec = {"ssp": str(ssp), "ssd": ssd, "steps": steps, "step_ns": step_ns, "expect_step_ns": STEP_NS}
    return _closed_loop_names(run_worker("libcosim-ssp", spec))


def _closed_loop_names(data: dict) -> dict[str, np.ndarray]:
    data["x"], data["torque"] = data["plant.x"], data["controller.torque"]
    data["plant_torque"], data["theta"] = data["plant.torque"], data["plant.theta"]
    return data


def fmpy_simulate_fmu(plant_fmu: Path, params, torques: np.ndarray, h: float) -> dict[str, np.ndarray]:
    spec = {"fmu": str(plant_fmu), "h": h, "torques": [float(u) for u in torques],
            "start_values": params.as_dict()}
    return run_worker("fmpy-simulate-fmu", spec)


def fmpy_ssp(ssp: Path, stop_time: float, step: float, overrides: dict | None = None) -> dict[str, np.ndarray]:
    """``simulate_ssp`` on the archive's SystemStructure.ssd. Its rows are stamped with the time at
    the *start* of each step but hold the values after it: row i is communication point i+1."""
    spec = {"ssp": str(ssp), "stop_time": stop_time, "step": step, "overrides": overrides or {}}
    data = run_worker("fmpy-ssp", spec)
    data["x"], data["torque"] = data["plant.x"], data["controller.torque"]
    return data


# -- the C host -------------------------------------------------------------------------------------------

def fmi_headers() -> Path:
    import fmpy

    return Path(os.path.dirname(fmpy.__file__)) / "c-code"


def compile_c_host(out_dir: Path, source: Path = C_HOST_SOURCE, cc: str = "cc") -> Path:
    """Compile the C host with the system compiler and fmpy's FMI 2.0 headers."""
    exe = Path(out_dir) / "fmi2_host"
    cmd = [cc, "-std=c99", "-O2", "-Wall", "-Wextra", f"-I{fmi_headers()}", "-o", str(exe), str(source), "-ldl"]
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    if run.returncode != 0:
        raise InteropError(f"{' '.join(cmd)} failed ({run.returncode}):\n{run.stderr[-3000:]}")
    return exe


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


def c_host(exe: Path, plant_fmu: Path, parameters: dict[str, float], torques: np.ndarray, h: float,
           work: Path) -> dict:
    """Extract the plant FMU into ``work``, run the C host on it with ``parameters`` (by name, set by
    value reference) and one torque per step; its CSV columns, exit status, stderr and command."""
    from fmpy import extract, read_model_description

    md = read_model_description(str(plant_fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu_dir = Path(extract(str(plant_fmu), unzipdir=str(Path(work) / "plant_fmu")))
    torque_file = Path(work) / "torque.txt"
    torque_file.write_text("".join(f"{float(u)!r}\n" for u in torques))
    cmd = [str(exe), "--fmu", str(fmu_dir), "--model", md.coSimulation.modelIdentifier, "--guid", md.guid,
           "--step", repr(h), "--torque", str(torque_file), "--vr-torque", str(vr["torque"]),
           "--vr-theta", str(vr["theta"]), "--vr-x", str(vr["x"]), "--vr-sticking", str(vr["sticking"])]
    for name, value in parameters.items():
        cmd += ["--set", f"{vr[name]}={float(value)!r}"]
    run = subprocess.run(cmd, env=python_host_environment(), capture_output=True, text=True, timeout=120)
    lines = run.stdout.strip().splitlines()
    data = np.loadtxt(lines[1:], delimiter=",", ndmin=2) if len(lines) > 1 else np.zeros((0, 4))
    return {"returncode": run.returncode, "stderr": run.stderr, "header": lines[0] if lines else "",
            "time": data[:, 0], "theta": data[:, 1], "x": data[:, 2], "sticking": data[:, 3].astype(bool),
            "command": cmd}


# -- the checks ---------------------------------------------------------------------------------------------

def _timed(importer: str, what: str, tolerance: float, function) -> Check:
    """Run ``function`` (returns a Check); an InteropError becomes a failed check with its message."""
    start = time.perf_counter()
    try:
        check = function()
    except InteropError as exc:
        check = Check(importer, what, None, tolerance, "FAIL", str(exc))
    check.seconds = time.perf_counter() - start
    return check


def _status(deviation: float, tolerance: float) -> str:
    return "pass" if deviation <= tolerance else "FAIL"


def first_divergence(data: dict, reference: dict, rows: np.ndarray, tolerance: float) -> int | None:
    """Index (into ``rows``) of the first row where ``x`` or ``torque`` deviates by more than
    ``tolerance`` of the reference's amplitude; None if none does."""
    bad = np.zeros(len(rows), dtype=bool)
    for name in ("x", "torque"):
        ref = reference[name][rows]
        bad |= np.abs(np.asarray(data[name]) - ref) > tolerance * float(np.max(np.abs(ref)))
    return int(np.argmax(bad)) if bad.any() else None


def run_checks(artifacts: Artifacts, stop_time: float = 4.0) -> list[Check]:
    """Every check of the module docstring; the master references run in this process."""
    from ..model.params import PRESETS

    from .fmu import FmuFile
    from .scenario import Scenario

    steps = round(stop_time / STEP)
    start_steps = 100  # 10 ms for the start-order checks
    tol = CLOSED_LOOP_TOLERANCE
    scenarios = {"dual-mode": Scenario(algorithm="jacobi", stop_time=stop_time),
                 "table1": Scenario(preset="table1", algorithm="jacobi", stop_time=stop_time),
                 "quintic": Scenario(algorithm="jacobi", stop_time=stop_time, profile="quintic"),
                 "sine": Scenario(algorithm="jacobi", stop_time=start_steps * STEP, profile="sine")}
    with FmuFile(artifacts.plant) as plant_file, FmuFile(artifacts.controller) as controller_file:
        ref = {name: master_run(plant_file, controller_file, sc) for name, sc in scenarios.items()}
    checks: list[Check] = []
    loop = f"PI+AFF 400 nm, Jacobi, h = 1e-4 s, {stop_time:g} s"

    def closed_loop(importer: str, what: str, run, reference: str, rows=None, note: str = "") -> Check:
        def check():
            dev = closed_loop_deviation(run(), ref[reference], rows)
            return Check(importer, what, dev["max"], tol, _status(dev["max"], tol), note, details=dev)
        return _timed(importer, what, tol, check)

    checks.append(closed_loop("libcosim (FMUs)", f"{loop}, dual-mode; from_step_size, initial values",
                              lambda: libcosim_fmus(artifacts, scenarios["dual-mode"], steps), "dual-mode"))

    u0 = ref["sine"]["torque"][0]
    start_what = f"sine reference (u(0) = {u0:.4g} N.m), first 10 ms, step by step"

    def libcosim_start():
        data = libcosim_fmus(artifacts, scenarios["sine"], start_steps)
        dev = closed_loop_deviation(data, ref["sine"])
        held = relative_deviation(data["plant_torque"][1:], ref["sine"]["torque"][:-1])
        worst = max(dev["max"], held)
        return Check("libcosim (start)", start_what, worst, tol, _status(worst, tol),
                     "plant torque over step k = controller torque at t_(k-1), k = 1: after "
                     "fmi2ExitInitializationMode, as the master's Jacobi", details={**dev, "held": held})
    checks.append(_timed("libcosim (start)", start_what, tol, libcosim_start))

    checks.append(closed_loop("libcosim (SSP)", f"{loop}; from_ssp_file, SystemStructure.ssd (dual-mode), step "
                              "from its annotation", lambda: libcosim_ssp(artifacts.ssp, steps), "dual-mode"))
    checks.append(closed_loop("libcosim (SSP)", f"{loop}; from_ssp_file, variant table1.ssd",
                              lambda: libcosim_ssp(artifacts.ssp, steps, ssd="table1.ssd", step_ns=STEP_NS),
                              "table1"))

    fmpy_rows = np.arange(1, steps + 1)  # simulate_ssp's row i holds communication point i+1
    ssp_what = f"{loop}; simulate_ssp, SystemStructure.ssd with its SSVs passed as parameter_set"

    def fmpy_default():
        data = fmpy_ssp(artifacts.ssp, stop_time, STEP)
        data = {k: v[:steps] for k, v in data.items()}
        dev = closed_loop_deviation(data, ref["dual-mode"], fmpy_rows)
        first = first_divergence(data, ref["dual-mode"], fmpy_rows, tol)
        if first is None:
            return Check("fmpy.ssp", ssp_what, dev["max"], tol, "pass", details=dev)
        # Known: simulate_ssp accumulates time += step, so its communication point near t_k is not
        # k*h; at t = blend (0.02 s) the reference acceleration jumps, and the controller samples it
        # on the other side of the jump for one step.
        k = first + 1
        blend_k = round(0.02 / STEP)
        explained = (k == blend_k and data["time"][first] + STEP != k * STEP
                     and data["time"][first] + STEP < 0.02)
        return Check("fmpy.ssp", ssp_what, dev["max"], tol, "known" if explained else "FAIL",
                     f"equal to 1e-9 until t = {k * STEP:.4g} s; there its time is {float(data['time'][first] + STEP)!r} "
                     "(time += step accumulated), before the reference's acceleration jump at 0.02 s"
                     if explained else f"first deviation at step {k}", details=dev)
    checks.append(_timed("fmpy.ssp", ssp_what, tol, fmpy_default))
    checks.append(closed_loop(
        "fmpy.ssp", f"{loop}, quintic reference (smooth); parameter_set with controller.trajectory = 1",
        lambda: {k: v[:steps] for k, v in fmpy_ssp(artifacts.ssp, stop_time, STEP,
                                                   overrides={"controller.trajectory": 1}).items()},
        "quintic", rows=fmpy_rows))

    def fmpy_start():
        data = fmpy_ssp(artifacts.ssp, start_steps * STEP, STEP, overrides={"controller.trajectory": 2})
        x1, x1_ref = float(data["x"][0]), float(ref["sine"]["x"][1])
        explained = x1 == 0.0 and x1_ref != 0.0
        return Check("fmpy.ssp (start)", start_what, abs(x1 - x1_ref) / float(np.max(np.abs(ref["sine"]["x"]))),
                     tol, "known" if explained else _status(abs(x1 - x1_ref), tol),
                     f"x(t1) = {x1:g} (master {x1_ref:.4g} m): the plant's step 1 ran with torque 0.0, the "
                     "connectors' start value; simulate_ssp reads no output before the first step")
    checks.append(_timed("fmpy.ssp (start)", start_what, tol, fmpy_start))

    params = PRESETS["dual-mode"]
    n_plant = round(2.0 / PLANT_STEP)
    torques = sine_torques(params, n_plant, PLANT_STEP)
    plant_what = "plant alone, dual-mode, sine of 2x breakaway torque (1 Hz) held over 1 ms steps, 2 s"

    def plant_check(importer, data, steps_used, note=""):
        reference = plant_reference(params, torques, steps_used)
        dev = max(relative_deviation(data["theta"], reference["theta"]), relative_deviation(data["x"], reference["x"]))
        same_mode = bool(np.array_equal(np.asarray(data["sticking"]).astype(bool), reference["sticking"]))
        return Check(importer, plant_what, dev, PLANT_TOLERANCE,
                     "pass" if dev <= PLANT_TOLERANCE and same_mode else "FAIL",
                     note + ("" if same_mode else "; sticking differs"))

    def fmpy_plant():
        data = fmpy_simulate_fmu(artifacts.plant, params, torques, PLANT_STEP)
        t = np.arange(n_plant + 1) * PLANT_STEP
        if not np.array_equal(data["time"], t):
            raise InteropError(f"simulate_fmu sampled {len(data['time'])} points, not k*h for k = 0..{n_plant}")
        return plant_check("fmpy.simulate_fmu", data, np.diff(t), "staircase input table; reference with "
                           "fmpy's step sizes t_(k+1) - t_k")
    checks.append(_timed("fmpy.simulate_fmu", plant_what, PLANT_TOLERANCE, fmpy_plant))

    def c_check():
        with tempfile.TemporaryDirectory(prefix="interop_c_") as tmp:
            exe = compile_c_host(Path(tmp))
            data = c_host(exe, artifacts.plant, params.as_dict(), torques, PLANT_STEP, Path(tmp))
        if data["returncode"] != 0:
            raise InteropError(f"C host exited with status {data['returncode']}: {data['stderr'][-2000:]}")
        return plant_check("C host", data, np.full(n_plant, PLANT_STEP), "dlopen, libpython preloaded; exit 0")
    if shutil.which("cc") is None:
        checks.append(Check("C host", plant_what, None, PLANT_TOLERANCE, "skip", "no cc on PATH"))
    elif not C_HOST_SOURCE.exists():
        checks.append(Check("C host", plant_what, None, PLANT_TOLERANCE, "skip", f"{C_HOST_SOURCE} not found"))
    else:
        checks.append(_timed("C host", plant_what, PLANT_TOLERANCE, c_check))
    return checks


def format_table(checks: list[Check]) -> str:
    header = ("importer", "what was run", "max deviation", "tolerance", "result", "time")
    rows = [(c.importer, c.what + (f" [{c.note.splitlines()[0]}]" if c.note else ""),
             "-" if c.deviation is None else f"{c.deviation:.3g}", f"{c.tolerance:.0e}", c.status,
             f"{c.seconds:.1f} s") for c in checks]
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]
    widths[1] = min(widths[1], 96)

    def line(cells):
        return "  ".join(cell.ljust(w) if i == 1 else cell.ljust(w) for i, (cell, w) in enumerate(zip(cells, widths)))

    out = [line(header), line(["-" * w for w in widths])]
    for row in rows:
        what, rest = row[1], []
        while len(what) > widths[1]:
            cut = what.rfind(" ", 0, widths[1])
            cut = cut if cut > 0 else widths[1]
            rest.append(what[:cut])
            what = what[cut:].lstrip()
        rest.append(what)
        out.append(line([row[0], rest[0], *row[2:]]))
        out += [line(["", more, "", "", "", ""]) for more in rest[1:]]
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--worker"]:
        return _worker_main(*argv[1:4])
    parser = argparse.ArgumentParser(prog="python -m ballscrew_cosim.cosim.interop", description=__doc__.splitlines()[0])
    parser.add_argument("--dist", type=Path, help="take BallScrewPlant.fmu, BallScrewController.fmu (and "
                        "BallScrewSystem.ssp, else it is built) from DIR instead of building into a temp dir")
    parser.add_argument("--stop-time", type=float, default=4.0, help="closed-loop runs [s] (default 4, "
                        "the default experiment)")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="interop_build_") as tmp:
        if args.dist:
            plant, controller = args.dist / "BallScrewPlant.fmu", args.dist / "BallScrewController.fmu"
            for fmu in (plant, controller):
                if not fmu.is_file():
                    print(f"{fmu} does not exist (python -m ballscrew_cosim.fmu_build --out {args.dist})", file=sys.stderr)
                    return 2
            ssp = args.dist / "BallScrewSystem.ssp"
            if not ssp.is_file():
                from ..fmu_build.ssp import build_ssp
                ssp = build_ssp(Path(tmp), plant, controller)
            artifacts = Artifacts(plant, controller, ssp)
        else:
            artifacts = build_artifacts(Path(tmp))
        checks = run_checks(artifacts, args.stop_time)
    print(format_table(checks))
    failed = [c for c in checks if c.status == "FAIL"]
    for c in failed:
        if c.note and "\n" in c.note:
            print(f"\n{c.importer}: {c.note}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
