"""Importer adapter: fmpy's own simulators, ``fmpy.simulate_fmu`` (the plant alone) and
``fmpy.ssp.simulation.simulate_ssp`` (the SSP archive).

:func:`run_plant` and :func:`run_ssp` run in the calling process and start a worker
(:func:`simulate_fmu_worker`, :func:`simulate_ssp_worker`) in a subprocess.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .worker import run_worker


def run_plant(plant_fmu: Path, params, torques: np.ndarray, h: float) -> dict[str, np.ndarray]:
    """The plant FMU with ``params`` (by name), torque ``torques[k]`` [N.m] held over step ``k`` of
    ``h`` [s]: time, theta, x, sticking and torque at every communication point."""
    spec = {"fmu": str(Path(plant_fmu).resolve()), "h": h, "torques": [float(u) for u in torques],
            "start_values": params.as_dict()}
    return run_worker(simulate_fmu_worker, spec)


def run_ssp(ssp: Path, stop_time: float, step: float, overrides: dict | None = None) -> dict[str, np.ndarray]:
    """``simulate_ssp`` on the archive's SystemStructure.ssd. Its rows are stamped with the time at
    the *start* of each step but hold the values after it: row i is communication point i+1."""
    spec = {"ssp": str(Path(ssp).resolve()), "stop_time": stop_time, "step": step, "overrides": overrides or {}}
    data = run_worker(simulate_ssp_worker, spec)
    return data | {"x": data["plant.x"], "torque": data["controller.torque"]}


# -- the subprocess side ---------------------------------------------------------------------------------

def simulate_fmu_worker(spec: dict) -> dict:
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


def _parameter_set(ssp: str, overrides: dict):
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


def simulate_ssp_worker(spec: dict) -> dict:
    from fmpy.ssp.simulation import simulate_ssp

    parameter_set = _parameter_set(spec["ssp"], spec.get("overrides", {}))
    result = simulate_ssp(spec["ssp"], stop_time=float(spec["stop_time"]), step_size=float(spec["step"]),
                          parameter_set=parameter_set)
    return {name: np.asarray(result[name], dtype=float) for name in
            ("time", "plant.x", "plant.theta", "plant.torque", "controller.torque")}
