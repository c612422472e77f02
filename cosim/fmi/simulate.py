"""The one-call API of the master: any FMI 2.0 Co-Simulation FMUs, joined by name, in one call.

Example (the paper's closed loop; ``fmpy.simulate_fmu`` runs one FMU, this runs a system)::

    from ballscrew_cosim.cosim.fmi.simulate import simulate_system

    rows = simulate_system(
        fmus={"plant": "dist/BallScrewPlant.fmu", "controller": "dist/BallScrewController.fmu"},
        connections=[("plant.theta", "controller.theta"), ("controller.torque", "plant.torque")],
        start_values={"controller.amplitude": 400e-9},
        stop_time=4.0, step=1e-4, record=["plant.x", "controller.x_ref"])
    rows["time"], rows["plant.x"]  # a numpy structured array

The experiment defaults to the FMUs' ``DefaultExperiment`` (:func:`experiment`), every output of
every FMU is recorded unless ``record`` is given, and the components step in the order of ``fmus``
(Gauss-Seidel). What the orderings, loops and inputs mean: :mod:`.master`.

Two modes. Without ``tolerance`` the fixed-rate mode: every communication step is ``step`` (a digital
controller sampled at ``1/step``), bit-identical to the master's fixed loop. With ``tolerance`` the
accuracy-controlled mode (:mod:`.controlled`): ``step`` is the initial step, ``min_step``/``max_step``
bound it (``None``: the defaults of :class:`~.controlled.Control`), ``error_scales``
(``{"instance.variable": scale}``, Real outputs in their units, at least one) are the outputs whose
error is controlled and estimated, and the rows are the accepted communication points.
:func:`run_system`'s :class:`~.master.Result` then carries ``summary``, the
:class:`~.controlled.Summary`: ``summary.as_dict()`` is ``{"steps", "rejected_steps",
"error_estimate": {name: RMS deviation from the converged solution / scale}}`` (``None`` in the
fixed mode); :func:`simulate_system` returns the rows only.
"""
from __future__ import annotations

import math
import numbers
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable, Mapping

import numpy as np
from fmpy.util import auto_interval

from .fmu import FmuError, FmuFile, open_files
from .master import Component, CosimError, Master, Result


@dataclass(frozen=True)
class Experiment:
    """Start and stop time and communication step [s] of a run."""

    start: float
    stop: float
    step: float


def experiment(fmus: Iterable[FmuFile], start_time: float | None = None, stop_time: float | None = None,
               step: float | None = None) -> Experiment:
    """The experiment: what is given, else from the FMUs' ``DefaultExperiment``: the start time they
    agree on (0 if none gives one; ``FmuError`` if they differ), the earliest stop time (else
    ``start + 1``), the smallest step size (else fmpy's ``auto_interval``: 500 to 1000 steps), the
    rules of ``fmpy.simulate_fmu`` for one Co-Simulation FMU."""
    defaults = [(f, f.model_description.defaultExperiment) for f in fmus]
    defaults = [(f, d) for f, d in defaults if d is not None]
    if start_time is None:
        starts = {float(d.startTime): f for f, d in defaults if d.startTime is not None}
        if len(starts) > 1:
            raise FmuError("the FMUs' DefaultExperiment start times differ ("
                           + ", ".join(f"{f.model_identifier}: {t:g} s" for t, f in starts.items())
                           + "): give the start time")
        start_time = next(iter(starts), 0.0)
    if stop_time is None:
        stops = [float(d.stopTime) for _, d in defaults if d.stopTime is not None]
        stop_time = min(stops) if stops else start_time + 1.0
    start_time, stop_time = _finite("start time", start_time), _finite("stop time", stop_time)
    if not stop_time > start_time:
        raise FmuError(f"stop time {stop_time!r} s is out of range (must be after the start time {start_time!r} s)")
    if step is None:
        steps = [float(d.stepSize) for _, d in defaults if d.stepSize is not None]
        step = min(steps) if steps else float(auto_interval(stop_time - start_time))
    return Experiment(start_time, stop_time, _finite("step", step))


def _finite(name: str, value) -> float:
    """``value`` as a float; ``FmuError`` unless it is a finite real number (numpy scalars too)."""
    if isinstance(value, bool) or not (isinstance(value, numbers.Real) and math.isfinite(value)):
        raise FmuError(f"{name} = {value!r} is out of range (must be a finite number)")
    return float(value)


def outputs(fmus: Mapping[str, FmuFile]) -> list[str]:
    """Every output ``instance.variable``: per FMU in order, its outputs in modelDescription order."""
    return [f"{name}.{v.name}" for name, f in fmus.items() for v in f.model_description.modelVariables
            if v.causality == "output"]


def run_system(fmus: Mapping[str, str | Path | FmuFile], connections: Iterable[tuple[str, str]] = (),
               start_values: Mapping[str, object] | None = None, input=None, interpolation: str = "linear",
               start_time: float | None = None, stop_time: float | None = None, step: float | None = None,
               algorithm: str = "gauss-seidel", record: Iterable[str] | None = None, loop_iterations: int = 0,
               loop_tolerance: float = 1e-10, integer_to_real: bool = False,
               stop: Callable[[], bool] | None = None, tolerance: float | None = None,
               error_scales: Mapping[str, float] | None = None, min_step: float | None = None,
               max_step: float | None = None, refine: Mapping[str, float | None] | None = None) -> Result:
    """Co-simulate like :func:`simulate_system`, and return the master's result instead of raising for
    a failed step.

    Parameters
    ----------
    fmus, connections, start_values, input, interpolation, start_time, stop_time, step, algorithm, record,
    loop_iterations, loop_tolerance, integer_to_real, tolerance, error_scales, min_step, max_step, refine
        As :func:`simulate_system`.
    stop
        Asked every few thousand steps; ``True`` ends the run early with the rows so far
        (:meth:`.master.Master.run`).

    Returns
    -------
    Result
        The rows, the steps taken, the error that ended the run or ``None``, the FMU that asked to stop
        or ``None``, the logs; with ``tolerance`` the controlled mode's ``summary`` (module docstring).
    """
    from .inputs import InputTable

    if not isinstance(fmus, Mapping):
        raise FmuError(f"fmus = {fmus!r:.80}: must be a mapping of instance names to FMU files")
    connections = [_connection(c) for c in connections]
    if input is not None and not isinstance(input, (np.ndarray, str, Path)):
        raise FmuError(f"input = {input!r:.80}: must be a numpy structured array or the path of a CSV file")
    with ExitStack() as stack:
        files = open_files(fmus, stack)
        if not files:
            raise FmuError("no FMU given: a system needs at least one component")
        run = experiment(files.values(), start_time, stop_time, step)
        table = None
        if input is not None:
            try:
                table = InputTable.read(input, _input_types(files))
            except ValueError as exc:
                raise FmuError(str(exc)) from None
        master = Master([Component(n, f) for n, f in files.items()], connections, run.step, algorithm,
                        dict(start_values or {}), outputs(files) if record is None else list(record),
                        inputs=table, interpolation=interpolation, loop_iterations=loop_iterations,
                        loop_tolerance=loop_tolerance, integer_to_real=integer_to_real)
        if tolerance is None:
            for name, value in (("error_scales", error_scales), ("min_step", min_step), ("max_step", max_step),
                                ("refine", refine)):
                if value is not None:
                    raise FmuError(f"{name} = {value!r} needs a tolerance (the fixed mode steps by step = "
                                   f"{run.step:g} s)")
            return master.run(run.stop, run.start, stop=stop)
        return _run_controlled(master, run, tolerance, error_scales, min_step, max_step, refine, stop)


def _run_controlled(master: Master, run: Experiment, tolerance: float, error_scales: Mapping[str, float] | None,
                    min_step: float | None, max_step: float | None, refine: Mapping[str, float | None] | None,
                    stop) -> Result:
    """The controlled mode (:func:`.controlled.run_controlled`): the result with its ``summary``;
    ``FmuError`` (one line) before any FMU is instantiated for options it cannot run with."""
    from .controlled import Control, run_controlled

    control = Control(tolerance, dict(error_scales or {}), initial=run.step, min_step=min_step, max_step=max_step,
                      refine=dict(refine or {}))
    result, summary = run_controlled(master, control, run.stop, run.start, stop=stop)
    result.summary = summary
    return result


def simulate_system(fmus: Mapping[str, str | Path | FmuFile], connections: Iterable[tuple[str, str]] = (),
                    start_values: Mapping[str, object] | None = None, input=None, interpolation: str = "linear",
                    start_time: float | None = None, stop_time: float | None = None, step: float | None = None,
                    algorithm: str = "gauss-seidel", record: Iterable[str] | None = None, loop_iterations: int = 0,
                    loop_tolerance: float = 1e-10, integer_to_real: bool = False, tolerance: float | None = None,
                    error_scales: Mapping[str, float] | None = None, min_step: float | None = None,
                    max_step: float | None = None, refine: Mapping[str, float | None] | None = None) -> np.ndarray:
    """Co-simulate FMI 2.0 Co-Simulation FMUs joined by name.

    Parameters
    ----------
    fmus
        Instance name -> FMU file (a path or an :class:`~.fmu.FmuFile`); the order is the Gauss-Seidel
        order.
    connections
        ``("a.y", "b.u")`` pairs: output ``y`` of ``a`` feeds input ``u`` of ``b``.
    start_values
        By ``instance.variable``.
    input
        A time table (a structured array or a CSV file: ``time`` and ``instance.variable`` columns),
        with ``interpolation`` ``"linear"`` or ``"hold"``.
    start_time, stop_time, step
        [s]; when not given, from the FMUs (:func:`experiment`).
    algorithm
        ``"gauss-seidel"`` or ``"jacobi"``.
    record
        The variables to record (default: every output).
    loop_iterations, loop_tolerance
        For algebraic loops (0: refuse them).
    integer_to_real
        Let Integer outputs feed Real inputs.
    tolerance, error_scales, min_step, max_step, refine
        The accuracy-controlled mode (module docstring); without ``tolerance`` every step is ``step``.

    Returns
    -------
    numpy.ndarray
        The structured array of ``time`` and the recorded variables (Real ``f8``, Integer and
        Enumeration ``i4``, Boolean ``?``, String ``O``). An FMU that asks to stop ends the rows at its
        last successful time. Bad arguments raise ``FmuError`` (one line, the value and the limit); a
        failed FMI call or an unconverged loop ``CosimError``.
    """
    result = run_system(fmus, connections, start_values, input, interpolation, start_time, stop_time, step,
                        algorithm, record, loop_iterations, loop_tolerance, integer_to_real,
                        tolerance=tolerance, error_scales=error_scales, min_step=min_step, max_step=max_step,
                        refine=refine)
    if result.error is not None:
        raise CosimError(result.error)
    return result.data


def _connection(pair) -> tuple[str, str]:
    """A connection ``("a.y", "b.u")``; ``FmuError`` for anything else."""
    if not (isinstance(pair, (tuple, list)) and len(pair) == 2 and all(isinstance(end, str) for end in pair)):
        raise FmuError(f"connection {pair!r:.80}: must be a pair of names (\"a.y\", \"b.u\")")
    return pair[0], pair[1]


def _input_types(files: Mapping[str, FmuFile]) -> dict[str, str]:
    """The FMI type of every variable an input table may name (``instance.variable`` -> type)."""
    return {f"{name}.{v.name}": v.type for name, f in files.items() for v in f.model_description.modelVariables
            if v.causality == "input"}
