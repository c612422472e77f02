"""The checks of the package docstring, as data: :data:`CHECKS` lists, per check, the importer, what
was run, the tolerance and the function that measures it; :func:`run_checks` runs them in order.

A measure takes the :class:`Context` (the artifacts and the master references, computed once in the
calling process) and returns an :class:`Outcome`; an :class:`InteropError` on the way (a worker or a
tool failed) makes its check ``FAIL`` with the error's message.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
import time
import zipfile
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ....model.params import PRESETS, PlantParams
from ...fmi.fmu import FmuFile
from ...loop.scenario import Scenario
from . import InteropError, c_host, fmpy_simulators, libcosim
from .files_under_test import Artifacts
from .reference import (
    PLANT_STEP,
    STEP,
    STEP_NS,
    closed_loop_deviation,
    first_divergence,
    master_run,
    plant_reference,
    relative_deviation,
    sine_torques,
)

CLOSED_LOOP_TOLERANCE = 1e-9  # of the amplitude (max |reference|) of x and of torque
PLANT_TOLERANCE = 1e-12  # relative, plant alone
START_STEPS = 100  # the start-order checks: the first 10 ms
PLANT_TIME = 2.0  # plant-alone runs [s]
PLANT_PRESET = "dual-mode"
#: [s] the end of the first constant-acceleration blend of the rise-return reference, where its
#: acceleration jumps (see ``fmpy_ssp_default``)
FIRST_BLEND_END = 0.02


@dataclass
class Check:
    importer: str
    what: str
    deviation: float | None
    tolerance: float
    status: str  # "pass", "FAIL", "skip", "known" (see the package docstring)
    note: str = ""
    seconds: float = 0.0
    details: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Outcome:
    """What a measure found: ``status`` None is ``pass`` if ``deviation <= tolerance``, else ``FAIL``."""

    deviation: float
    status: str | None = None
    note: str = ""
    details: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Context:
    """The artifacts under test, the closed-loop runs' ``stop_time`` [s], their scenarios and the
    master's run of each (Jacobi, h = :data:`STEP`), and the plant-alone torque sequence."""

    artifacts: Artifacts
    stop_time: float
    scenarios: dict[str, Scenario]
    references: dict[str, dict[str, np.ndarray]]
    plant_params: PlantParams
    plant_torques: np.ndarray

    @classmethod
    def prepare(cls, artifacts: Artifacts, stop_time: float) -> Context:
        """Run the master references in this process."""
        scenarios = {"dual-mode": Scenario(algorithm="jacobi", stop_time=stop_time),
                     "table1": Scenario(preset="table1", algorithm="jacobi", stop_time=stop_time),
                     "quintic": Scenario(algorithm="jacobi", stop_time=stop_time, profile="quintic"),
                     "sine": Scenario(algorithm="jacobi", stop_time=START_STEPS * STEP, profile="sine")}
        with FmuFile(artifacts.plant) as plant_file, FmuFile(artifacts.controller) as controller_file:
            references = {name: master_run(plant_file, controller_file, sc) for name, sc in scenarios.items()}
        params = PRESETS[PLANT_PRESET]
        torques = sine_torques(params, round(PLANT_TIME / PLANT_STEP), PLANT_STEP)
        return cls(artifacts, stop_time, scenarios, references, params, torques)

    @property
    def steps(self) -> int:
        """Communication steps of the closed-loop runs."""
        return round(self.stop_time / STEP)

    @property
    def labels(self) -> dict[str, str]:
        """The parts of the checks' descriptions that depend on the run."""
        u0 = self.references["sine"]["torque"][0]
        return {"loop": f"PI+AFF 400 nm, Jacobi, h = 1e-4 s, {self.stop_time:g} s",
                "start": f"sine reference (u(0) = {u0:.4g} N.m), first 10 ms, step by step",
                "plant": f"plant alone, {PLANT_PRESET}, sine of 2x breakaway torque (1 Hz) held over 1 ms "
                         f"steps, {PLANT_TIME:g} s"}


# -- the measures ---------------------------------------------------------------------------------------

def _against_master(ctx: Context, data: dict, reference: str, rows: np.ndarray | None = None) -> Outcome:
    dev = closed_loop_deviation(data, ctx.references[reference], rows)
    return Outcome(dev["max"], details=dev)


def libcosim_fmus(ctx: Context) -> Outcome:
    return _against_master(ctx, libcosim.run_fmus(ctx.artifacts, ctx.scenarios["dual-mode"], ctx.steps),
                           "dual-mode")


def libcosim_start(ctx: Context) -> Outcome:
    """The torque the plant applies over step k is the master's controller torque at t_(k-1)."""
    ref = ctx.references["sine"]
    data = libcosim.run_fmus(ctx.artifacts, ctx.scenarios["sine"], START_STEPS)
    dev = closed_loop_deviation(data, ref)
    held = relative_deviation(data["plant_torque"][1:], ref["torque"][:-1])
    return Outcome(max(dev["max"], held), note="plant torque over step k = controller torque at t_(k-1), "
                   "k = 1: after fmi2ExitInitializationMode, as the master's Jacobi", details={**dev, "held": held})


def libcosim_ssp(ctx: Context) -> Outcome:
    return _against_master(ctx, libcosim.run_ssp(ctx.artifacts.ssp, ctx.steps), "dual-mode")


def libcosim_ssp_table1(ctx: Context) -> Outcome:
    return _against_master(ctx, libcosim.run_ssp(ctx.artifacts.ssp, ctx.steps, ssd="table1.ssd", step_ns=STEP_NS),
                           "table1")


def _fmpy_ssp_steps(ctx: Context, profile: str | None = None) -> tuple[dict, np.ndarray]:
    """``simulate_ssp`` over the closed-loop run (with the trajectory of ``profile``'s scenario, or
    the SSD's), cut to its steps, and the reference rows it holds: row i is communication point i+1."""
    overrides = {} if profile is None else {"controller.trajectory": _trajectory(ctx, profile)}
    data = fmpy_simulators.run_ssp(ctx.artifacts.ssp, ctx.stop_time, STEP, overrides=overrides)
    return {k: v[:ctx.steps] for k, v in data.items()}, np.arange(1, ctx.steps + 1)


def _trajectory(ctx: Context, profile: str) -> int:
    return int(ctx.scenarios[profile].start_values()["controller.trajectory"])


def fmpy_ssp_default(ctx: Context) -> Outcome:
    """Known: simulate_ssp accumulates ``time += step``, so its communication point near t_k is not
    k*h; at :data:`FIRST_BLEND_END` the reference acceleration jumps, and the controller samples it on
    the other side of the jump for one step. Any other first deviation fails."""
    data, rows = _fmpy_ssp_steps(ctx)
    ref = ctx.references["dual-mode"]
    dev = closed_loop_deviation(data, ref, rows)
    first = first_divergence(data, ref, rows, CLOSED_LOOP_TOLERANCE)
    if first is None:
        return Outcome(dev["max"], "pass", details=dev)
    k, fmpy_time = first + 1, float(data["time"][first] + STEP)
    if k == round(FIRST_BLEND_END / STEP) and fmpy_time != k * STEP and fmpy_time < FIRST_BLEND_END:
        return Outcome(dev["max"], "known", f"equal to 1e-9 until t = {k * STEP:.4g} s; there its time is "
                       f"{fmpy_time!r} (time += step accumulated), before the reference's acceleration jump "
                       f"at {FIRST_BLEND_END:g} s", dev)
    return Outcome(dev["max"], "FAIL", f"first deviation at step {k}", dev)


def fmpy_ssp_quintic(ctx: Context) -> Outcome:
    data, rows = _fmpy_ssp_steps(ctx, "quintic")
    return _against_master(ctx, data, "quintic", rows)


def fmpy_ssp_start(ctx: Context) -> Outcome:
    """Known: simulate_ssp starts every connector at 0.0, so the plant's first step runs with torque
    0, not u(0): x(t1) = 0 where the master's is not."""
    data = fmpy_simulators.run_ssp(ctx.artifacts.ssp, START_STEPS * STEP, STEP,
                                   overrides={"controller.trajectory": _trajectory(ctx, "sine")})
    ref = ctx.references["sine"]
    x1, x1_ref = float(data["x"][0]), float(ref["x"][1])
    deviation = abs(x1 - x1_ref) / float(np.max(np.abs(ref["x"])))
    return Outcome(deviation, "known" if x1 == 0.0 and x1_ref != 0.0 else None,
                   f"x(t1) = {x1:g} (master {x1_ref:.4g} m): the plant's step 1 ran with torque 0.0, the "
                   "connectors' start value; simulate_ssp reads no output before the first step")


def _against_plant(ctx: Context, data: dict, steps: np.ndarray, note: str) -> Outcome:
    """theta and x relative to ``model.plant.Plant`` stepped with ``steps``; the modes must be equal."""
    reference = plant_reference(ctx.plant_params, ctx.plant_torques, steps)
    dev = max(relative_deviation(data["theta"], reference["theta"]), relative_deviation(data["x"], reference["x"]))
    same_mode = bool(np.array_equal(np.asarray(data["sticking"]).astype(bool), reference["sticking"]))
    return Outcome(dev, None if same_mode else "FAIL", note + ("" if same_mode else "; sticking differs"))


def fmpy_plant(ctx: Context) -> Outcome:
    n = len(ctx.plant_torques)
    data = fmpy_simulators.run_plant(ctx.artifacts.plant, ctx.plant_params, ctx.plant_torques, PLANT_STEP)
    t = np.arange(n + 1) * PLANT_STEP
    if not np.array_equal(data["time"], t):
        raise InteropError(f"simulate_fmu sampled {len(data['time'])} points, not k*h for k = 0..{n}")
    return _against_plant(ctx, data, np.diff(t), "staircase input table; reference with fmpy's step sizes "
                          "t_(k+1) - t_k")


def c_host_plant(ctx: Context) -> Outcome:
    with c_host.compiled_host() as exe:
        data = c_host.run_plant(exe, ctx.artifacts.plant, ctx.plant_params.as_dict(), ctx.plant_torques,
                                PLANT_STEP)
    if data["returncode"] != 0:
        raise InteropError(f"C host exited with status {data['returncode']}: {data['stderr'][-2000:]}")
    return _against_plant(ctx, data, np.full(len(ctx.plant_torques), PLANT_STEP),
                          "dlopen, libpython preloaded; exit 0")


# -- the native FMUs (dist/native/): the same checks, and a host with nothing of Python ---------------------

def _native(ctx: Context) -> Context:
    """The context with the native pair and its SSP as the artifacts (the master references are the
    pythonfmu pair's: the native pair's runs are bit-identical, test_native_fmu)."""
    assert ctx.artifacts.native is not None  # run_check skips the native checks without them
    return replace(ctx, artifacts=ctx.artifacts.native)


def fmpy_validate_native(ctx: Context) -> Outcome:
    """``fmpy.validation.validate_fmu`` on both native FMUs: the number of problems it reports."""
    from fmpy.validation import validate_fmu

    native = _native(ctx).artifacts
    problems = [f"{fmu.name}: {p}" for fmu in (native.plant, native.controller) for p in validate_fmu(str(fmu))]
    return Outcome(float(len(problems)), note="; ".join(problems) or "no problem in either FMU")


def fmpy_plant_native(ctx: Context) -> Outcome:
    return fmpy_plant(_native(ctx))


def libcosim_fmus_native(ctx: Context) -> Outcome:
    return libcosim_fmus(_native(ctx))


def libcosim_ssp_native(ctx: Context) -> Outcome:
    return libcosim_ssp(_native(ctx))


def c_host_native(ctx: Context) -> Outcome:
    """The C host on the native plant in an environment of ``PATH`` only (no libpython preload, no
    PYTHONHOME): the same angles as ``model.plant.Plant``, and nothing of Python in the process: the
    binary needs libc and libm only (``readelf -d``) and no library with "python" in its name is loaded
    (the loader's own record, ``LD_DEBUG=libs``), while the FMU's binary is."""
    native = _native(ctx)
    with tempfile.TemporaryDirectory(prefix="interop_native_host_") as tmp:
        folder = Path(tmp)
        identifier = native.artifacts.plant.stem
        with zipfile.ZipFile(native.artifacts.plant) as archive:
            binary = folder / f"{identifier}.so"
            binary.write_bytes(archive.read(f"binaries/linux64/{identifier}.so"))
        needed = c_host.needed_libraries(binary)
        env = c_host.bare_environment(LD_DEBUG="libs", LD_DEBUG_OUTPUT=str(folder / "ld"))
        with c_host.compiled_host() as exe:
            data = c_host.run_plant(exe, native.artifacts.plant, ctx.plant_params.as_dict(), ctx.plant_torques,
                                    PLANT_STEP, env=env)
        loaded = c_host.loaded_libraries(sorted(folder.glob("ld.*")))
    if data["returncode"] != 0:
        raise InteropError(f"C host exited with status {data['returncode']}: {data['stderr'][-2000:]}")
    python = [lib for lib in loaded if "python" in os.path.basename(lib).lower()]
    fmu_loaded = any(os.path.basename(lib) == f"{identifier}.so" for lib in loaded)
    outcome = _against_plant(ctx, data, np.full(len(ctx.plant_torques), PLANT_STEP),
                             f"environment PATH only; NEEDED {', '.join(needed)}; {len(loaded)} libraries loaded, "
                             f"none of Python; exit 0")
    if python or not fmu_loaded or needed != ["libc.so.6", "libm.so.6"]:
        return replace(outcome, status="FAIL", note=f"NEEDED {needed}; loaded {loaded}")
    return outcome


#: The FMI Compliance Checker's executable (Modelica's FMUComplianceChecker), where it is installed.
COMPLIANCE_CHECKERS = ("fmuCheck.linux64", "fmuCheck")


def compliance_checker_native(ctx: Context) -> Outcome:
    """The FMI Compliance Checker on both native FMUs (exit 0 and no ``[ERROR]`` line each), or ``known``
    "not installed" where it is not on PATH (not on the machine the checks were written on)."""
    checker = next((c for c in COMPLIANCE_CHECKERS if shutil.which(c)), None)
    if checker is None:
        return Outcome(0.0, "known", f"not installed ({' or '.join(COMPLIANCE_CHECKERS)} not on PATH)")
    native, errors = _native(ctx).artifacts, []
    with tempfile.TemporaryDirectory(prefix="interop_fmucheck_") as tmp:
        for fmu in (native.plant, native.controller):
            run = subprocess.run([checker, "-h", "1e-3", "-s", "1", "-o", str(Path(tmp) / "out.csv"), str(fmu)],
                                 capture_output=True, text=True, timeout=c_host.TIMEOUT, cwd=tmp)
            bad = [line for line in (run.stdout + run.stderr).splitlines() if "[ERROR]" in line]
            if run.returncode != 0 or bad:
                errors.append(f"{fmu.name}: exit {run.returncode}, {bad[:1]}")
    return Outcome(float(len(errors)), note="; ".join(errors) or f"{checker}: 0 errors for both FMUs")


# -- the table of checks --------------------------------------------------------------------------------

@dataclass(frozen=True)
class Definition:
    """One check: ``what`` is formatted with :attr:`Context.labels`; ``requires`` names a program
    that must be on PATH, else the check is ``skip``."""

    importer: str
    what: str
    tolerance: float
    measure: Callable[[Context], Outcome]
    requires: str | None = None
    native: bool = False  # a check of the native FMUs: skip where the folder has none


CHECKS: list[Definition] = [
    Definition("libcosim (FMUs)", "{loop}, dual-mode; from_step_size, initial values", CLOSED_LOOP_TOLERANCE,
               libcosim_fmus),
    Definition("libcosim (start)", "{start}", CLOSED_LOOP_TOLERANCE, libcosim_start),
    Definition("libcosim (SSP)", "{loop}; from_ssp_file, SystemStructure.ssd (dual-mode), step from its annotation",
               CLOSED_LOOP_TOLERANCE, libcosim_ssp),
    Definition("libcosim (SSP)", "{loop}; from_ssp_file, variant table1.ssd", CLOSED_LOOP_TOLERANCE,
               libcosim_ssp_table1),
    Definition("fmpy.ssp", "{loop}; simulate_ssp, SystemStructure.ssd with its SSVs passed as parameter_set",
               CLOSED_LOOP_TOLERANCE, fmpy_ssp_default),
    Definition("fmpy.ssp", "{loop}, quintic reference (smooth); parameter_set with controller.trajectory = 1",
               CLOSED_LOOP_TOLERANCE, fmpy_ssp_quintic),
    Definition("fmpy.ssp (start)", "{start}", CLOSED_LOOP_TOLERANCE, fmpy_ssp_start),
    Definition("fmpy.simulate_fmu", "{plant}", PLANT_TOLERANCE, fmpy_plant),
    Definition("C host", "{plant}", PLANT_TOLERANCE, c_host_plant, requires="cc"),
    Definition("fmpy.validate (native)", "both native FMUs: validate_fmu, the number of problems", 0.0,
               fmpy_validate_native, native=True),
    Definition("fmpy.simulate_fmu (native)", "{plant}", PLANT_TOLERANCE, fmpy_plant_native, native=True),
    Definition("libcosim (native FMUs)", "{loop}, dual-mode; from_step_size, initial values",
               CLOSED_LOOP_TOLERANCE, libcosim_fmus_native, native=True),
    Definition("libcosim (native SSP)", "{loop}; from_ssp_file, native/BallScrewSystem.ssp", CLOSED_LOOP_TOLERANCE,
               libcosim_ssp_native, native=True),
    Definition("C host (native)", "{plant}; no libpython, no PYTHONHOME: a process with nothing of Python",
               PLANT_TOLERANCE, c_host_native, requires="cc", native=True),
    Definition("FMI Compliance Checker (native)", "both native FMUs, h = 1e-3 s, 1 s; exit 0, no [ERROR]", 0.0,
               compliance_checker_native, native=True),
]


def run_check(ctx: Context, definition: Definition) -> Check:
    """Run one check and time it; an :class:`InteropError` becomes a failed check with its message."""
    what = definition.what.format_map(ctx.labels)
    if definition.requires and shutil.which(definition.requires) is None:
        return Check(definition.importer, what, None, definition.tolerance, "skip",
                     f"no {definition.requires} on PATH")
    if definition.native and ctx.artifacts.native is None:
        return Check(definition.importer, what, None, definition.tolerance, "skip",
                     "no native FMUs beside the FMUs under test (ballscrew build writes them into native/)")
    start = time.perf_counter()
    try:
        outcome = definition.measure(ctx)
        status = outcome.status or ("pass" if outcome.deviation <= definition.tolerance else "FAIL")
        check = Check(definition.importer, what, outcome.deviation, definition.tolerance, status, outcome.note,
                      details=outcome.details)
    except InteropError as exc:
        check = Check(definition.importer, what, None, definition.tolerance, "FAIL", str(exc))
    check.seconds = time.perf_counter() - start
    return check


def run_checks(artifacts: Artifacts, stop_time: float = 4.0) -> list[Check]:
    """Every check of :data:`CHECKS`, in order; the master references run in this process."""
    ctx = Context.prepare(artifacts, stop_time)
    return [run_check(ctx, definition) for definition in CHECKS]
