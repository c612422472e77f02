"""One closed-loop run: the plant FMU and the controller FMU, assembled and run by the master
(:func:`closed_loop`, the one place that does it), its recorded outputs as a table and their metrics.

The loop (components, connections, start values, recorded signals) is the system description
:mod:`...model.system`; a :class:`Scenario` adds the experiment: stop time, communication step (or a
tolerance for accuracy-controlled steps, :mod:`.controlled_loop`), algorithm and start values
overridden by name (:func:`qualified`).
"""
from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ...model.params import PARAMETER_NAMES, PlantParams
from ...model.system import COLUMNS, COMPONENTS, CONNECTIONS, CONTROLLER, PLANT, RECORD, SIGNALS, LoopSetup
from ..files.table import read_table, write_table
from ..fmi.fmu import FmuFile
from ..fmi.grid import Grid
from ..fmi.master import Algorithm, Component, Master
from ..fmi.memory import available_memory, refusal
from ..fmi.result import Result

#: The start values a :class:`Scenario` sets from its own fields (variable -> field): an override of one
#: would run something other than what the scenario (and a summary of it) says.
SCENARIO_VARIABLES = {f"{CONTROLLER}.mode": "controller", f"{CONTROLLER}.trajectory": "profile",
                      f"{CONTROLLER}.amplitude": "amplitude", f"{CONTROLLER}.time_scale": "time_scale"}


@dataclass(frozen=True)
class Scenario(LoopSetup):
    """One closed-loop run: the loop of :class:`LoopSetup` and the experiment (:func:`.run.run_loop`).

    With ``tolerance`` the steps are accuracy-controlled (:mod:`.controlled_loop`). The values are
    checked when the run is made (the master's ``ConfigError``, the model's ``ValueError``).

    Parameters
    ----------
    preset : str, optional
        The plant preset, a key of :data:`~...model.params.PRESETS` (``"table1"``, ``"dual-mode"``),
        also the controller's design model (Eq. 14).
    controller : str, optional
        ``"pi"``, ``"ff"`` or ``"aff"`` (PI, PI+FF, PI+AFF: Eq. 6-10).
    amplitude : float, optional
        The nut's move [m].
    profile : str, optional
        The reference trajectory: ``"rise-return"``, ``"quintic"``, ``"sine"`` or ``"rise-hold-return"``.
    time_scale : float, optional
        The trajectory's rise time, move time or period [s].
    plant_scale : dict[str, float], optional
        Factors on the preset's plant parameters (e.g. ``{"Kr": 0.7}``); the design model stays the
        preset, as in the paper's poor-model runs.
    adaptation_rate : float or None, optional
        The multiplier [1/s] of :func:`~...model.system.adaptation_gains` (diag(Gamma) of Eq. 10);
        ``None``: the preset's :data:`~...model.system.ADAPTATION_RATES`.
    stop_time : float, optional
        The end of the run [s] (it starts at 0).
    step : float, optional
        The communication step [s], > 0; with ``tolerance`` the initial step.
    algorithm : str, optional
        ``"gauss-seidel"`` or ``"jacobi"``.
    overrides : dict[str, float | bool], optional
        Start values by ``instance.variable``, over those the loop sets; one of
        :data:`SCENARIO_VARIABLES` would win over the field that sets it (the command line refuses it).
    tolerance : float or None, optional
        The controlled mode's tolerance [1] (``None``: fixed steps).
    error_scales : dict[str, float], optional
        ``instance.variable`` -> scale in its unit, the outputs whose error is controlled and
        estimated (empty: ``plant.x`` at ``|amplitude|``).
    min_step, max_step : float or None, optional
        The controlled mode's bounds of the step [s] (``None``: the master's defaults).
    """

    stop_time: float = 4.0
    step: float = 1e-4
    algorithm: str = "gauss-seidel"
    overrides: dict[str, float | bool] = field(default_factory=dict)
    tolerance: float | None = None
    error_scales: dict[str, float] = field(default_factory=dict)
    min_step: float | None = None
    max_step: float | None = None

    def start_values(self) -> dict[str, float | int | bool]:
        values = super().start_values()
        values.update(self.overrides)
        return values

    def scales(self) -> dict[str, float]:
        """The error scales of the controlled mode.

        Returns
        -------
        dict[str, float]
            :attr:`error_scales`, or ``{"plant.x": |amplitude|}`` [m] if it is empty.
        """
        return dict(self.error_scales) or {f"{PLANT}.x": abs(self.amplitude)}

    def run_params(self) -> PlantParams:
        """The plant parameters the run uses (a breakaway torque reported for the run follows them).

        Returns
        -------
        PlantParams
            :meth:`plant_params` with the ``plant.*`` overrides of plant parameters applied.

        Raises
        ------
        ValueError
            For an unknown preset or a parameter out of range.
        """
        plant = {name.split(".", 1)[1]: value for name, value in self.overrides.items()
                 if name.startswith(f"{PLANT}.") and name.split(".", 1)[1] in PARAMETER_NAMES}
        return replace(self.plant_params(), **plant)


def qualified(name: str, fmus: Mapping[str, FmuFile]) -> str:
    """``name`` as ``instance.variable``: a name with a ``.`` as it is, a bare one the parameter or
    input of exactly one of ``fmus`` (instance -> FMU; ``Kc`` is ``controller.Kc``). ``ValueError``
    (one line) for a bare name of several or of none."""
    if "." in name:
        return name
    owners = [f"{instance}.{name}" for instance, fmu in fmus.items()
              if name in fmu.variables and fmu.variables[name].causality in ("parameter", "input")]
    if len(owners) > 1:
        raise ValueError(f"{name!r} is ambiguous ({' or '.join(owners)})")
    if not owners:
        raise ValueError(f"no parameter {name!r} in the {' or the '.join(fmus)} FMU")
    return owners[0]


def closed_loop(scenario: Scenario, plant_fmu: FmuFile, controller_fmu: FmuFile,
                record: Iterable[str] = RECORD) -> Master:
    """The master of ``scenario``'s closed loop: the FMUs as the components of the system description,
    its connections, the scenario's step, algorithm and start values; recording ``record``."""
    fmus = {PLANT: plant_fmu, CONTROLLER: controller_fmu}
    start: dict[str, object] = dict(scenario.start_values())
    return Master([Component(name, fmus[name]) for name in COMPONENTS], CONNECTIONS, scenario.step,
                  Algorithm(scenario.algorithm), start, record)


def run_scenario(scenario: Scenario, plant_fmu: FmuFile, controller_fmu: FmuFile,
                 progress: Callable[[int], None] | None = None,
                 stop: Callable[[], bool] | None = None) -> tuple[np.ndarray, Result]:
    """Run ``scenario`` with fixed steps (:func:`.run.run_loop` runs either mode).

    Parameters
    ----------
    scenario : Scenario
        The loop and the experiment, without a tolerance.
    plant_fmu, controller_fmu : FmuFile
        The two FMU files.
    progress : Callable[[int], None] or None, optional
        Told the steps taken, every ~1 % of them.
    stop : Callable[[], bool] or None, optional
        As in :meth:`.master.Master.run` (the command line stops on Ctrl-C with it).

    Returns
    -------
    rows : numpy.ndarray
        The table of :data:`COLUMNS`, a structured array of float64.
    result : Result
        The master's result.

    Raises
    ------
    ValueError
        For a scenario with a tolerance, an unknown preset, controller, profile or algorithm, or plant
        parameters out of range.
    ConfigError
        For a step, stop time or override the master refuses.
    FmiCallError
        For a failed FMI call before the steps.
    """
    if scenario.tolerance is not None:
        raise ValueError(f"tolerance = {scenario.tolerance!r}: run_scenario steps by scenario.step; run_loop "
                         "runs the controlled mode")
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
    """The tracking metrics of a run's rows (:func:`metrics` on a uniform grid; the controlled mode's
    variable steps: :func:`~.controlled_loop.weighted_metrics`, time-weighted).

    Parameters
    ----------
    rms_error : float
        The RMS of the nut tracking error ``x_ref - x`` [m].
    max_error : float
        Its largest magnitude [m].
    stick_fraction : float
        The fraction of the rows (of the time, with variable steps) in stick [1].
    switches : int
        The stick/slip switches between rows.
    """

    rms_error: float  # [m]
    max_error: float  # [m]
    stick_fraction: float  # [1]
    switches: int


def metrics(rows: np.ndarray) -> Metrics:
    """RMS and maximum of the nut tracking error, time in stick, number of stick/slip switches.

    Parameters
    ----------
    rows : numpy.ndarray
        A signal table with the columns ``error`` [m] and ``sticking``, on a uniform grid (each row
        weighs the same).

    Returns
    -------
    Metrics
        Computed without overflow for any finite error.
    """
    e = rows["error"]
    stick = rows["sticking"] > 0.5
    peak = float(np.max(np.abs(e)))
    rms = peak * float(np.sqrt(np.mean((e / peak) ** 2))) if 0.0 < peak < math.inf else peak  # no overflow
    return Metrics(rms, peak, float(np.mean(stick)), int(np.count_nonzero(stick[1:] != stick[:-1])))


#: Bytes held per recorded row while a run's results exist (:func:`check_memory`): the master's raw
#: buffers (the recorded outputs, 8 B each, and the step index), its structured result (time and
#: the outputs) and the table of :data:`SIGNALS`, 8 B per field.
BYTES_PER_ROW = 2 * 8 * (len(RECORD) + 1) + 8 * len(SIGNALS)


def check_memory(rows: int, what: str, processes: int = 1) -> None:
    """Refuse (``ValueError``, one line) recording ``rows`` rows in each of ``processes`` processes when
    that needs more than :data:`~.memory.MEMORY_SHARE` of the available memory (:mod:`.memory`, less
    what the caller set aside: the command line, the table writer's working memory), before the FMUs
    are loaded."""
    problem = refusal(rows, BYTES_PER_ROW, what, available_memory(), processes)
    if problem:
        raise ValueError(problem)


def write_csv(rows: np.ndarray, path: Path, note: str | None = None) -> None:
    """``rows`` (the table of :data:`SIGNALS`) as the run CSV of :func:`~..files.table.write_table`:
    a header ``name [unit]``, ``integer`` signals as integers, ``note`` (e.g. where a failed run stopped)
    a final comment line."""
    columns = {s.name: rows[s.name].astype(np.int32) if s.integer else rows[s.name] for s in SIGNALS}
    write_table(columns, path, note or None, units=dict(COLUMNS))


def read_csv(path: Path) -> np.ndarray:
    """The run CSV :func:`write_csv` wrote, every column ``float64``."""
    data = read_table(path, units=True)
    return data.astype([(name, "f8") for name in data.dtype.names or ()])
