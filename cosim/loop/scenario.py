"""One closed-loop run of the paper: the plant FMU and the controller FMU, assembled and run by the
master (:func:`closed_loop`, the one place that does it), and its recorded outputs as a table.

The loop (components, connections, start values, recorded signals) is the system description
:mod:`..model.system`; a :class:`Scenario` adds the experiment: stop time, communication step,
algorithm and start values overridden by name.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable

import numpy as np

from ...model.system import COLUMNS, COMPONENTS, CONNECTIONS, CONTROLLER, PLANT, RECORD, SIGNALS, LoopSetup

from ..files import csv_text
from ..files.atomic import replacing
from ..fmi.fmu import FmuFile
from ..fmi.grid import Grid
from ..fmi.master import Algorithm, Component, Master
from ..fmi.result import Result
from ..fmi.memory import available_memory, refusal


@dataclass(frozen=True)
class Scenario(LoopSetup):
    """One closed-loop run: the loop of :class:`LoopSetup` (amplitude in metres), ``stop_time`` and
    ``step`` [s], the master's ``algorithm``, and ``overrides`` of start values by ``instance.variable``."""

    stop_time: float = 4.0
    step: float = 1e-4
    algorithm: str = "gauss-seidel"
    overrides: dict[str, float] = field(default_factory=dict)

    def start_values(self) -> dict[str, float | int | bool]:
        values = super().start_values()
        values.update(self.overrides)
        return values


def closed_loop(scenario: Scenario, plant_fmu: FmuFile, controller_fmu: FmuFile,
                record: Iterable[str] = RECORD) -> Master:
    """The master of ``scenario``'s closed loop: the FMUs as the components of the system description,
    its connections, the scenario's step, algorithm and start values; recording ``record``."""
    fmus = {PLANT: plant_fmu, CONTROLLER: controller_fmu}
    return Master([Component(name, fmus[name]) for name in COMPONENTS], CONNECTIONS, scenario.step,
                  Algorithm(scenario.algorithm), scenario.start_values(), record)


def run_scenario(scenario: Scenario, plant_fmu: FmuFile, controller_fmu: FmuFile,
                 progress: Callable[[int], None] | None = None,
                 stop: Callable[[], bool] | None = None) -> tuple[np.ndarray, Result]:
    """Run ``scenario``; return the table of :data:`COLUMNS` (a structured array) and the raw result.
    ``stop()``: :meth:`.master.Master.run` (the command line stops on Ctrl-C with it)."""
    result = closed_loop(scenario, plant_fmu, controller_fmu).run(scenario.stop_time, progress=progress, stop=stop)
    return table(result.data), result


def total_steps(scenario: Scenario) -> int:
    """Communication steps of ``scenario`` (:class:`~.grid.Grid`: a last, shorter step counted as one);
    ``ValueError`` naming the stop time and the step if there are none or too many."""
    return Grid.of(0.0, scenario.stop_time, scenario.step).n


def table(data: np.ndarray) -> np.ndarray:
    """The recorded outputs as the columns of the signal table (the nut error ``x_ref - x`` [m] among
    them), a structured array of float64."""
    out = np.zeros(len(data), dtype=[(s.name, "f8") for s in SIGNALS])
    for s in SIGNALS:
        out[s.name] = data[s.source] - data[s.minus] if s.minus else data[s.source]
    return out


@dataclass(frozen=True)
class Metrics:
    rms_error: float  # [m]
    max_error: float  # [m]
    stick_fraction: float  # [1]
    switches: int


def metrics(rows: np.ndarray) -> Metrics:
    """RMS and maximum of the nut tracking error, time in stick, number of stick/slip switches."""
    e = rows["error"]
    stick = rows["sticking"] > 0.5
    peak = float(np.max(np.abs(e)))
    rms = peak * float(np.sqrt(np.mean((e / peak) ** 2))) if 0.0 < peak < math.inf else peak  # no overflow
    return Metrics(rms, peak, float(np.mean(stick)), int(np.count_nonzero(stick[1:] != stick[:-1])))


#: Bytes held per recorded row while a run's results exist (:func:`check_memory`): the master's raw
#: buffers (the recorded outputs, 8 B each, and the step index), its structured result (time and
#: the outputs) and the table of :data:`SIGNALS`, 8 B per field: 320 B, against 235 B measured (peak
#: RSS of a 300,001-row run, divided by the rows).
BYTES_PER_ROW = 2 * 8 * (len(RECORD) + 1) + 8 * len(SIGNALS)
def check_memory(rows: int, what: str, processes: int = 1) -> None:
    """Refuse (``ValueError``, one line) recording ``rows`` rows in each of ``processes`` processes when
    that needs more than :data:`~.memory.MEMORY_SHARE` of the available memory (:mod:`.memory`), before
    the FMUs are loaded."""
    problem = refusal(rows, BYTES_PER_ROW, what, available_memory(), processes)
    if problem:
        raise ValueError(problem)


def write_csv(rows: np.ndarray, path: Path, note: str | None = None) -> None:
    """CSV with a header line ``name [unit]``, the values as :mod:`.csv_text` writes them (floats as
    the shortest text that reads back exactly, ``integer`` signals as integers; vectorized, about 2.5x
    faster than the ``np.savetxt`` with ``%.17g`` it replaces, same values); ``note`` (e.g. where a
    failed run stopped) ends the file as a comment line. Written whole or not at all
    (:func:`~.atomic.replacing`)."""
    columns = [rows[s.name].astype(np.int32) if s.integer else rows[s.name] for s in SIGNALS]
    with replacing(path) as temporary, open(temporary, "wb") as f:
        csv_text.write(f, [f"{name} [{unit}]" for name, unit in COLUMNS], columns, note or None)


def read_csv(path: Path) -> np.ndarray:
    with open(path) as f:
        names = [h.split(" [")[0] for h in f.readline().strip().split(",")]
    data = np.loadtxt(path, delimiter=",", skiprows=1, comments="#", ndmin=2)
    return np.rec.fromarrays(data.T, names=names) if data.size else np.zeros(0, dtype=[(n, "f8") for n in names])


