"""Open-loop run of the plant FMU alone on a torque profile (``ballscrew plant``)."""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from ...model.params import PlantParams
from ..fmi.fmu import FmuFile
from ..fmi.grid import Grid
from ..fmi.master import CHUNK

OUTPUTS = ("theta", "omega", "x", "friction_torque", "p")


@dataclass(frozen=True)
class PlantRunSummary:
    steps: int
    switches: int
    stick_fraction: float
    max_abs_x: float  # [m]
    final_x: float  # [m]


def run_plant(fmu_path: Path, params: PlantParams, torque_amplitude: float, frequency: float,
              stop_time: float, step: float, stop: Callable[[], bool] | None = None) -> PlantRunSummary:
    """Drive the plant FMU with ``torque_amplitude*sin(2*pi*frequency*t)`` [N.m] through fmpy. ``stop()``
    is asked every :data:`~..fmi.master.CHUNK` steps; when it says true the run ends there, the summary
    of the steps so far (``steps`` short of the run's): Ctrl-C or SIGTERM on ``ballscrew plant``."""
    with FmuFile(fmu_path) as fmu:
        inst = fmu.instantiate("plant")
        s = inst.slave
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        names = [n for n in params.as_dict()]
        s.setReal([inst.vr(n) for n in names], [getattr(params, n) for n in names])
        s.exitInitializationMode()
        vr_u, vr_x, vr_stick = inst.vr("torque"), inst.vr("x"), inst.vr("sticking")
        grid = Grid.of(0.0, stop_time, step)  # the master's time grid: the last step lands on stop_time
        steps = grid.n
        switches, stick_steps, max_abs_x, was_sticking, x = 0, 0, 0.0, True, 0.0
        for k in range(steps):
            if k % CHUNK == 0 and k and stop is not None and stop():
                steps = k
                break
            t = grid.time(k)
            s.setReal([vr_u], [torque_amplitude * math.sin(2.0 * math.pi * frequency * t)])
            s.doStep(t, grid.size(k))
            (x,), (sticking,) = s.getReal([vr_x]), s.getBoolean([vr_stick])
            switches += bool(sticking) != was_sticking
            was_sticking = bool(sticking)
            stick_steps += bool(sticking)
            max_abs_x = max(max_abs_x, abs(x))
        s.terminate()
        inst.free()
    return PlantRunSummary(steps, switches, stick_steps / steps, max_abs_x, x)
