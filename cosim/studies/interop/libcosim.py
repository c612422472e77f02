"""Importer adapter: libcosim (libcosimpy 0.0.6), with both FMUs or with the SSP archive.

:func:`run_fmus` and :func:`run_ssp` run in the calling process and start a worker
(:func:`fmus_worker`, :func:`ssp_worker`) in a subprocess. Times in libcosim are integer
nanoseconds. Both return the observed samples of every step 0..steps under their libcosim names
(``plant.x``, ...) and the short names ``x``, ``torque`` (the controller's), ``plant_torque`` and
``theta`` the closed-loop comparisons use.
"""
from __future__ import annotations

import tempfile
import zipfile
from pathlib import Path

import numpy as np

from ....model.system import CONNECTIONS
from . import InteropError
from .files_under_test import Artifacts
from .reference import STEP_NS
from .worker import run_worker

SIGNALS = [("plant", "x"), ("plant", "theta"), ("plant", "torque"), ("controller", "torque")]
_SHORT_NAMES = {"x": "plant.x", "torque": "controller.torque", "plant_torque": "plant.torque",
                "theta": "plant.theta"}


def run_fmus(artifacts: Artifacts, scenario, steps: int) -> dict[str, np.ndarray]:
    """``from_step_size`` with both FMUs, the start values of ``scenario`` and the closed loop's
    connections, ``steps`` steps of ``scenario.step``."""
    spec = {"plant": str(artifacts.plant.resolve()), "controller": str(artifacts.controller.resolve()),
            "steps": steps, "step_ns": round(scenario.step * 1e9), "start_values": scenario.start_values(),
            "connections": [list(c) for c in CONNECTIONS]}
    return _with_short_names(run_worker(fmus_worker, spec))


def run_ssp(ssp: Path, steps: int, ssd: str | None = None, step_ns: int | None = None) -> dict[str, np.ndarray]:
    """``from_ssp_file`` on the archive (``ssd=None``: SystemStructure.ssd) or on the variant ``ssd``
    of the extracted archive; ``step_ns=None`` takes the step from the SSD's annotation (1e-4 s)."""
    spec = {"ssp": str(Path(ssp).resolve()), "ssd": ssd, "steps": steps, "step_ns": step_ns,
            "expect_step_ns": STEP_NS}
    return _with_short_names(run_worker(ssp_worker, spec))


def _with_short_names(data: dict) -> dict[str, np.ndarray]:
    return data | {short: data[name] for short, name in _SHORT_NAMES.items()}


# -- the subprocess side ---------------------------------------------------------------------------------

def _quiet() -> None:
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

    log_output_level(CosimLogLevel.WARNING)


def _observe(execution, steps: int, step_ns: int) -> dict:
    """Run ``steps`` steps with a buffered time-series observer on :data:`SIGNALS`; return the
    samples of every step 0..steps with their step numbers and times [ns]."""
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimObserver import CosimObserver

    index = {info.name.decode(): info.index for info in execution.slave_infos()}
    refs = {name: {v.name.decode(): v.reference for v in execution.slave_variables(i)}
            for name, i in index.items()}
    observer = CosimObserver.create_time_series(buffer_size=steps + 16)
    execution.add_observer(observer)
    for instance, variable in SIGNALS:
        if not observer.start_time_series(index[instance], refs[instance][variable], CosimVariableType.REAL):
            raise InteropError(f"libcosim: cannot observe {instance}.{variable}")
    if not execution.simulate_until(steps * step_ns):
        raise InteropError(f"libcosim: simulate_until failed: {execution.status()}")
    out = {}
    for instance, variable in SIGNALS:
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


def fmus_worker(spec: dict) -> dict:
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimSlave import CosimLocalSlave

    _quiet()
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
    return _observe(execution, int(spec["steps"]), int(spec["step_ns"]))


def ssp_worker(spec: dict) -> dict:
    from libcosimpy.CosimExecution import CosimExecution

    _quiet()
    path = spec["ssp"]
    with tempfile.TemporaryDirectory(prefix="interop_ssp_") as tmp:
        if spec.get("ssd"):  # a variant: libcosim takes the path of an .ssd file in an extracted archive
            with zipfile.ZipFile(path) as z:
                z.extractall(tmp)
            path = str(Path(tmp) / spec["ssd"])
        step_ns = spec.get("step_ns")
        execution = (CosimExecution.from_ssp_file(path, step_ns) if step_ns
                     else CosimExecution.from_ssp_file(path))  # step size from the SSD's OSP annotation
        expect_ns = spec.get("expect_step_ns") or step_ns
        if expect_ns is None:
            raise InteropError("libcosim: the SSP run names no step to expect (expect_step_ns or step_ns)")
        return _observe(execution, int(spec["steps"]), int(expect_ns))
