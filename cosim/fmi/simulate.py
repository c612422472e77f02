"""The one-call API of the master: any FMI 2.0 Co-Simulation FMUs, joined by name, in one call.

Example (the paper's closed loop; ``fmpy.simulate_fmu`` runs one FMU, this runs a system)::

    from ballscrew_cosim.cosim.fmi.simulate import simulate_system

    rows = simulate_system(
        fmus={"plant": "dist/BallScrewPlant.fmu", "controller": "dist/BallScrewController.fmu"},
        connections=[("plant.theta", "controller.theta"), ("controller.torque", "plant.torque")],
        start_values={"controller.amplitude": 400e-9},
        stop_time=4.0, step=1e-4, record=["plant.x", "controller.x_ref"])
    rows["time"], rows["plant.x"]  # a numpy structured array

:func:`simulate_system` and :func:`run_system` take the same arguments, the fields of
:class:`SystemSpec` (checked once there); :func:`run_spec` runs a :class:`SystemSpec`. The experiment
defaults to the FMUs' ``DefaultExperiment`` (:func:`experiment`), every output of every FMU is
recorded unless ``record`` is given, and the components step in the order of ``fmus``
(Gauss-Seidel). What the orderings, loops and inputs mean: :mod:`.master`.

Two modes. Without ``tolerance`` the fixed-rate mode (:mod:`.fixed`): every communication step is
``step`` (a digital controller sampled at ``1/step``). With ``tolerance`` the accuracy-controlled mode
(:mod:`.controlled`): ``step`` is the initial step, ``min_step``/``max_step`` bound it (``None``: the
defaults of :class:`~.controlled.StepControl`), ``error_scales`` (``{"instance.variable": scale}``,
Real outputs in their units, at least one) are the outputs whose error is controlled and estimated,
``refine`` (``{"instance.variable": cap or None}``) recorded Boolean outputs whose false value caps
the step, and the rows are the accepted communication points; :func:`run_system`'s
:class:`~.result.Result` then carries ``summary``, the :class:`~.result.Summary` (``None`` in the
fixed mode).

Every refusal is a :class:`~.errors.CosimError` of one line: a bad argument (of a wrong type too) a
:class:`~.errors.ConfigError` naming it (``argument``), a bad FMU an :class:`~.errors.FmuError`, a
failed FMI call before the steps an :class:`~.errors.FmiCallError`.
"""
from __future__ import annotations

import functools
import inspect
import math
import numbers
import re
from collections.abc import Callable, Iterable, Mapping
from collections.abc import Iterable as IterableABC
from contextlib import ExitStack
from dataclasses import KW_ONLY, dataclass, fields, replace
from pathlib import Path
from typing import Any, ParamSpec, TypeVar

import numpy as np
from fmpy.util import auto_interval

from .controlled import StepControl, run_controlled
from .errors import ConfigError, CosimError, FmiCallError
from .fmu import FmuFile, open_files
from .master import Component, Master
from .result import Result

P = ParamSpec("P")
R = TypeVar("R")


@dataclass(frozen=True)
class Experiment:
    """Start and stop time and communication step of a run (:func:`experiment`).

    Parameters
    ----------
    start : float
        The start time [s].
    stop : float
        The stop time [s], after ``start``.
    step : float
        The communication step [s] (with a tolerance, the initial one).
    """

    start: float
    stop: float
    step: float


def experiment(fmus: Iterable[FmuFile], start_time: float | None = None, stop_time: float | None = None,
               step: float | None = None) -> Experiment:
    """The experiment: what is given, else from the FMUs' ``DefaultExperiment``.

    The rules of ``fmpy.simulate_fmu`` for one Co-Simulation FMU, for several.

    Parameters
    ----------
    fmus : Iterable[FmuFile]
        The system's FMU files.
    start_time : float or None, optional
        The start [s]; ``None``: the start time the FMUs agree on (0 if none gives one).
    stop_time : float or None, optional
        The stop [s], after the start; ``None``: the earliest stop time (else ``start + 1``).
    step : float or None, optional
        The communication step [s]; ``None``: the smallest step size (else fmpy's ``auto_interval``:
        500 to 1000 steps).

    Returns
    -------
    Experiment
        The three times, finite.

    Raises
    ------
    ConfigError
        If the FMUs' start times differ and none is given, a time is not a finite number, or the stop
        is not after the start.
    """
    defaults = [(f, f.model_description.defaultExperiment) for f in fmus]
    given = [(f, d) for f, d in defaults if d is not None]
    if start_time is None:
        starts = {float(d.startTime): f for f, d in given if d.startTime is not None}
        if len(starts) > 1:
            raise ConfigError("the FMUs' DefaultExperiment start times differ ("
                              + ", ".join(f"{f.model_identifier}: {t:g} s" for t, f in starts.items())
                              + "): give the start time", "start_time")
        start_time = next(iter(starts), 0.0)
    if stop_time is None:
        stops = [float(d.stopTime) for _, d in given if d.stopTime is not None]
        stop_time = min(stops) if stops else start_time + 1.0
    start, stop = _finite("start_time", start_time), _finite("stop_time", stop_time)
    if not stop > start:
        raise ConfigError(f"stop time {stop!r} s is out of range (must be after the start time {start!r} s)",
                          "stop_time")
    if step is None:
        steps = [float(d.stepSize) for _, d in given if d.stepSize is not None]
        step = min(steps) if steps else float(auto_interval(stop - start))
    return Experiment(start, stop, _finite("step", step))


def _finite(name: str, value: object) -> float:
    """``value`` as a float; ``ConfigError`` unless it is a finite real number (numpy scalars too)."""
    if isinstance(value, bool) or not (isinstance(value, numbers.Real) and math.isfinite(value)):
        raise ConfigError(f"{name} = {value!r:.80} is out of range (must be a finite number)", name)
    return float(value)


def outputs(fmus: Mapping[str, FmuFile]) -> list[str]:
    """Every output ``instance.variable``: per FMU in order, its outputs in modelDescription order."""
    return [f"{name}.{v.name}" for name, f in fmus.items() for v in f.model_description.modelVariables
            if v.causality == "output"]


def _names(name: str, value: object, what: str) -> tuple[str, ...]:
    """``value``, an iterable of texts, as a tuple; ``ConfigError`` naming ``name`` for anything else."""
    if isinstance(value, (str, bytes)) or not isinstance(value, IterableABC):
        raise ConfigError(f"{name} = {value!r:.80}: must be a list of {what}", name)
    items = tuple(value)
    wrong = [v for v in items if not isinstance(v, str)]
    if wrong:
        raise ConfigError(f"{name}: {wrong[0]!r:.80} is not a name (must be a list of {what})", name)
    return items


def _mapping(name: str, value: object, what: str) -> None:
    """``ConfigError`` naming ``name`` unless ``value`` is ``None`` or a mapping with text keys."""
    if value is None:
        return
    if not isinstance(value, Mapping):
        raise ConfigError(f"{name} = {value!r:.80}: must be a mapping of {what}", name)
    wrong = [k for k in value if not isinstance(k, str)]
    if wrong:
        raise ConfigError(f"{name}: the key {wrong[0]!r:.80} is not a name (must be a mapping of {what})", name)


def _optional_number(name: str, value: object) -> None:
    if value is not None and (isinstance(value, bool) or not isinstance(value, numbers.Real)):
        raise ConfigError(f"{name} = {value!r:.80}: must be a number or None", name)


@dataclass(frozen=True)
class SystemSpec:
    """A system and how to run it, the arguments of :func:`run_system` and :func:`simulate_system`.

    The types are checked here, the values where they are used, before any FMU is instantiated;
    the controlled mode's fields (``tolerance`` and the four after it): the module docstring. Frozen:
    :meth:`extended` makes a changed copy.

    Parameters
    ----------
    fmus : Mapping[str, str | Path | FmuFile]
        Instance name -> FMU file (a path or an open :class:`~.fmu.FmuFile`), at least one; the order is
        the Gauss-Seidel stepping order.
    connections : Iterable[tuple[str, str]], optional
        ``("a.y", "b.u")`` pairs, an output to an input of the same type; an input is fed at most once.
    start_values : Mapping[str, object] or None, optional
        Values of parameters and inputs by ``instance.variable``, of the variable's type.
    input : numpy.ndarray or str or Path or None, optional
        A time table feeding inputs: a structured array or a CSV file, a ``time`` [s] column and
        ``instance.variable`` columns of inputs that no connection feeds.
    interpolation : str, optional
        ``"linear"`` (default) or ``"hold"``, of the table's Real columns; the others always hold.
    start_time, stop_time : float or None, optional
        The run [s], the stop after the start (``None``: :func:`experiment`).
    step : float or None, optional
        The communication step [s], finite and > 0; with ``tolerance`` the initial step (``None``:
        :func:`experiment`).
    algorithm : str, optional
        ``"gauss-seidel"`` (default) or ``"jacobi"`` (:mod:`.master`).
    record : Iterable[str] or None, optional
        The recorded ``instance.variable`` names, each once (``None``: every output of every FMU).
    loop_iterations : int, optional
        Tries of the fixed-point iteration of an algebraic loop (Gauss-Seidel), 0 to 1000; 0 (default)
        refuses a loop.
    loop_tolerance : float, optional
        The iteration's convergence test, relative to ``max(1, |value|)``, in (0, 1).
    integer_to_real : bool, optional
        Whether Integer outputs may feed Real inputs.
    stop : Callable[[], bool] or None, optional
        Keyword only. Asked every few thousand steps; true ends the run early with the rows so far.
    tolerance : float or None, optional
        Keyword only. The controlled mode's tolerance [1], from 1e-12 to below 1 (``None``: the fixed
        mode).
    error_scales : Mapping[str, float] or None, optional
        Keyword only, with ``tolerance``. ``{"instance.variable": scale}`` of Real outputs, each scale
        finite and > 0 in the output's unit; the controlled mode needs at least one.
    min_step, max_step : float or None, optional
        Keyword only, with ``tolerance``. The controlled mode's bounds of the step [s] (``None``:
        ``step/4096`` and ``step``, :class:`~.controlled.StepControl`).
    refine : Mapping[str, float | None] or None, optional
        Keyword only, with ``tolerance``. ``{"instance.variable": cap}`` of recorded Boolean outputs:
        while one is false the step is at most its cap [s], at least ``min_step`` (``None``:
        ``max_step/8``).

    Raises
    ------
    ConfigError
        For a field of a wrong type, no FMU, or a connection that is no pair of names (one line,
        ``argument`` the field).
    """

    fmus: Mapping[str, str | Path | FmuFile]
    connections: Iterable[tuple[str, str]] = ()
    start_values: Mapping[str, object] | None = None
    input: np.ndarray | str | Path | None = None
    interpolation: str = "linear"
    start_time: float | None = None
    stop_time: float | None = None
    step: float | None = None
    algorithm: str = "gauss-seidel"
    record: Iterable[str] | None = None
    loop_iterations: int = 0
    loop_tolerance: float = 1e-10
    integer_to_real: bool = False
    _: KW_ONLY
    stop: Callable[[], bool] | None = None
    tolerance: float | None = None
    error_scales: Mapping[str, float] | None = None
    min_step: float | None = None
    max_step: float | None = None
    refine: Mapping[str, float | None] | None = None

    def __post_init__(self) -> None:
        _mapping("fmus", self.fmus, "instance names to FMU files")
        if not self.fmus:
            raise ConfigError("no FMU given: a system needs at least one component", "fmus")
        wrong = next(((n, f) for n, f in self.fmus.items() if not isinstance(f, (str, Path, FmuFile))), None)
        if wrong is not None:
            raise ConfigError(f"fmus[{wrong[0]!r}] = {wrong[1]!r:.80}: must be the path of an FMU file", "fmus")
        if isinstance(self.connections, (str, bytes)) or not isinstance(self.connections, IterableABC):
            raise ConfigError(f"connections = {self.connections!r:.80}: must be a list of pairs of names "
                              "(\"a.y\", \"b.u\")", "connections")
        object.__setattr__(self, "connections", tuple(_connection(c) for c in self.connections))
        _mapping("start_values", self.start_values, "instance.variable names to values")
        if self.input is not None and not isinstance(self.input, (np.ndarray, str, Path)):
            raise ConfigError(f"input = {self.input!r:.80}: must be a numpy structured array or the path of a "
                              "CSV file", "input")
        for name in ("interpolation", "algorithm"):
            if not isinstance(getattr(self, name), str):
                raise ConfigError(f"{name} = {getattr(self, name)!r:.80}: must be a name", name)
        if self.record is not None:
            object.__setattr__(self, "record", _names("record", self.record, "instance.variable names"))
        if not isinstance(self.integer_to_real, bool):
            raise ConfigError(f"integer_to_real = {self.integer_to_real!r:.80}: must be True or False",
                              "integer_to_real")
        if self.stop is not None and not callable(self.stop):
            raise ConfigError(f"stop = {self.stop!r:.80}: must be a function of no argument or None", "stop")
        for name in ("tolerance", "min_step", "max_step"):
            _optional_number(name, getattr(self, name))
        _mapping("error_scales", self.error_scales, "instance.variable names to scales")
        _mapping("refine", self.refine, "instance.variable names to steps or None")

    def extended(self, fmus: Mapping[str, str | Path | FmuFile] | None = None,
                 connections: Iterable[tuple[str, str]] = (), start_values: Mapping[str, object] | None = None,
                 **changes: Any) -> SystemSpec:
        """This system with more: the one rule by which an SSP's system and a caller's additions meet.

        Parameters
        ----------
        fmus : Mapping[str, str | Path | FmuFile] or None, optional
            FMUs of an instance already here replace its FMU in place, new ones follow.
        connections : Iterable[tuple[str, str]], optional
            A connection to an input already connected replaces that connection, others follow.
        start_values : Mapping[str, object] or None, optional
            They override this system's.
        **changes : Any
            Any other field of :class:`SystemSpec`: given and not ``None``, it replaces this one's.

        Returns
        -------
        SystemSpec
            The new system, checked as any.

        Raises
        ------
        ConfigError
            For an input that two of ``connections`` feed, or a field checked as in :class:`SystemSpec`
            (one line).
        """
        joined = {dst: (src, dst) for src, dst in self.connections}
        given: set[str] = set()
        for pair in connections:
            src, dst = _connection(pair)
            if dst in given:
                raise ConfigError(f"{src} {dst}: {dst} is connected twice", "connections")
            given.add(dst)
            joined[dst] = (src, dst)
        return replace(self, fmus={**self.fmus, **(fmus or {})}, connections=tuple(joined.values()),
                       start_values={**(self.start_values or {}), **(start_values or {})},
                       **{name: value for name, value in changes.items() if value is not None})

    def arguments(self) -> dict[str, object]:
        """The keyword arguments of :func:`simulate_system` and :func:`run_system` for this system.

        Returns
        -------
        dict[str, object]
            The fields that differ from their defaults, by name (``connections`` as a list).
        """
        args = {f.name: getattr(self, f.name) for f in fields(self) if getattr(self, f.name) != f.default}
        if "connections" in args:
            args["connections"] = list(self.connections)
        return args


def _connection(pair: object) -> tuple[str, str]:
    """A connection ``("a.y", "b.u")``; ``ConfigError`` for anything else."""
    if not (isinstance(pair, (tuple, list)) and len(pair) == 2 and all(isinstance(end, str) for end in pair)):
        raise ConfigError(f"connection {pair!r:.80}: must be a pair of names (\"a.y\", \"b.u\")", "connections")
    return pair[0], pair[1]


def _input_types(files: Mapping[str, FmuFile]) -> dict[str, str]:
    """The FMI type of every variable an input table may name (``instance.variable`` -> type)."""
    return {f"{name}.{v.name}": v.type for name, f in files.items() for v in f.model_description.modelVariables
            if v.causality == "input"}


def run_spec(spec: SystemSpec) -> Result:
    """Run ``spec``: the master's :class:`~.result.Result` (the rows, the steps taken, the ``failure``
    that ended the run or ``None``, the FMU that asked to stop or ``None``, the logs; with
    ``tolerance`` the controlled mode's ``summary``), a failed step reported there, not raised."""
    from .inputs import InputTable

    with ExitStack() as stack:
        files = open_files(spec.fmus, stack)
        run = experiment(files.values(), spec.start_time, spec.stop_time, spec.step)
        table = None
        if spec.input is not None:
            try:
                table = InputTable.read(spec.input, _input_types(files))
            except ValueError as exc:
                raise ConfigError(str(exc), "input") from None
        record = outputs(files) if spec.record is None else list(spec.record)
        master = Master([Component(n, f) for n, f in files.items()], spec.connections, run.step, spec.algorithm,
                        dict(spec.start_values or {}), record, inputs=table, interpolation=spec.interpolation,
                        loop_iterations=spec.loop_iterations, loop_tolerance=spec.loop_tolerance,
                        integer_to_real=spec.integer_to_real)
        if spec.tolerance is None:
            for name in ("error_scales", "min_step", "max_step", "refine"):
                if getattr(spec, name) is not None:
                    raise ConfigError(f"{name} = {getattr(spec, name)!r:.80} needs a tolerance (the fixed mode "
                                      f"steps by step = {run.step:g} s)", name)
            return master.run(run.stop, run.start, stop=spec.stop)
        control = StepControl(spec.tolerance, dict(spec.error_scales or {}), initial=run.step, min_step=spec.min_step,
                              max_step=spec.max_step, refine=dict(spec.refine or {}))
        return run_controlled(master, control, run.stop, run.start, stop=spec.stop)


#: A numpydoc ``Parameters`` section, through the line before the next section's title
_PARAMETERS = re.compile(r"^Parameters\n-+\n.*?(?=^\S[^\n]*\n-+\n|\Z)", re.M | re.S)


def with_parameters(doc: str, of: str) -> str:
    """The cleaned numpydoc docstring ``doc`` with the ``Parameters`` section of the docstring ``of``
    inserted before its ``Returns``: a function of a :class:`SystemSpec` documents its fields by the
    spec's own section, written once (the API reference's hook, ``docs/_hooks/spec_signature.py``,
    does the same for the rendered page)."""
    section = _PARAMETERS.search(inspect.cleandoc(of))
    if section is None or "\nReturns\n-------\n" not in doc:
        raise ValueError("a Parameters section to copy and a Returns section to insert it before are needed")
    return doc.replace("\nReturns\n-------\n", f"\n{section.group(0).rstrip()}\n\nReturns\n-------\n", 1)


def _takes_spec(spec: Callable[P, SystemSpec]) -> Callable[[Callable[[SystemSpec], R]], Callable[P, R]]:
    """A function of a :class:`SystemSpec` called with the spec's arguments (its signature, checked
    once), documented with the spec's parameters (:func:`with_parameters`)."""
    def decorate(run: Callable[[SystemSpec], R]) -> Callable[P, R]:
        @functools.wraps(run)
        def call(*args: P.args, **kwargs: P.kwargs) -> R:
            return run(spec(*args, **kwargs))
        call.__signature__ = inspect.signature(spec)  # type: ignore[attr-defined]
        call.__doc__ = with_parameters(inspect.cleandoc(run.__doc__ or ""), spec.__doc__ or "")
        return call
    return decorate


@_takes_spec(SystemSpec)
def run_system(spec: SystemSpec) -> Result:
    """Co-simulate the system of the arguments and return the whole result, a failed step reported in
    ``Result.failure`` instead of raised (:func:`run_spec`).

    The arguments are the fields of :class:`SystemSpec` (its docstring says each one's range), checked
    once there.

    Returns
    -------
    Result
        The rows (``data``), the steps taken, the ``failure`` that ended the run or ``None``, the FMU that
        asked to stop (``stopped_by``) or ``None``, the logs; with ``tolerance`` the controlled mode's
        ``summary``.

    Raises
    ------
    ConfigError
        For an argument of a wrong type or out of range, before any FMU is instantiated (one line,
        ``argument`` naming it).
    FmuError
        For an FMU file that is refused, or whose binary does not load.
    FmiCallError
        For a failed FMI call before the steps (instantiation, start values, initialization).
    """
    return run_spec(spec)


@_takes_spec(SystemSpec)
def simulate_system(spec: SystemSpec) -> np.ndarray:
    """Co-simulate the system of the arguments and return its rows; a failed step raises.

    An FMU that asks to stop ends the rows at its last successful time. The arguments are the fields
    of :class:`SystemSpec` (its docstring says each one's range), checked once there (:func:`run_system`).

    Returns
    -------
    numpy.ndarray
        The structured array of ``time`` [s] and the recorded variables (Real ``f8``, Integer and
        Enumeration ``i4``, Boolean ``?``, String ``O``).

    Raises
    ------
    CosimError
        A failed FMI call during the steps (an :class:`~.errors.FmiCallError`) or an unconverged loop,
        with the failure's message.
    ConfigError, FmuError, FmiCallError
        Before the steps, as :func:`run_system` raises them.
    """
    result = run_spec(spec)
    failure = result.failure
    if failure is not None:
        if failure.instance is not None and failure.call is not None and failure.status is not None:
            raise FmiCallError(failure.message, failure.instance, failure.call, failure.status, failure.time)
        raise CosimError(failure.message)
    return result.data
