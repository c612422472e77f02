"""The co-simulation master: a fixed-step loop over any FMI 2.0 Co-Simulation FMUs joined by named
connections, with inputs from a time table, every variable type, loops and rollback.

The communication points are those of :class:`.grid.Grid`: ``t_k = t0 + k*h``, the last one exactly
the stop time (a shorter last step when ``h`` does not divide the run, refused before the run unless
every FMU can take variable steps), which is always recorded.

One readable loop in the manner of fmpy's ``simulation.py``, on fmpy's low-level ``FMU2Slave``:
fmpy loads, instantiates and initializes; the loop itself calls the fmi2 functions directly with
value references batched per FMU and kind and preallocated ctypes buffers (:mod:`.ports`): per FMU
and step one ``fmi2Set<kind>`` per kind of its inputs, one ``fmi2DoStep`` and one ``fmi2Get<kind>``
per kind of its connected outputs. Variables that are only recorded are read when a row is recorded.

Ordering, at the communication point ``t_k``:

* ``gauss-seidel`` (default): the FMUs step one after the other in the order given; before its step
  each FMU's inputs are set from the latest outputs, which for FMUs already stepped are those at
  ``t_k+1``. With the order ``[plant, controller]`` the controller's step sees the plant's new angle,
  so the torque the plant uses over ``[t_k, t_k+1]`` was computed from the angle at ``t_k``. A cycle
  of direct feedthrough (an *algebraic loop*, :mod:`.dependencies`) has no such order and is refused
  unless ``loop_iterations`` is given: then each step is repeated from the saved FMU states
  (``fmi2GetFMUstate``/``fmi2SetFMUstate``) with the fed-back values of the previous try until they
  agree with the outputs at the end of the step (a fixed point; an error if it takes more tries);
* ``jacobi``: every FMU's inputs are set from the outputs read after the previous step, then every
  FMU steps (libcosim's fixed-step algorithm): outputs with direct feedthrough lag one step, so a loop
  needs no iteration.

Row 0 holds the outputs after initialization and the initial exchange: Gauss-Seidel propagates the
outputs through the connections in order until they are consistent (as many passes as
:func:`.dependencies.exchange_passes` counts; a loop iterates as above); Jacobi transfers them once and reads the outputs
again. For one FMU either is fmpy's first row. Time-table inputs (:mod:`.inputs`) are set at ``t0``
in initialization mode and at each ``t_k`` before the step (fmpy's ``input=`` rule).

An FMU that asks to end the simulation (``fmi2DoStep`` returns ``fmi2Discard`` and
``fmi2GetBooleanStatus(fmi2Terminated)`` is true, FMI 2.0 section 4.2.3) ends the run cleanly: the last
row, at its ``fmi2LastSuccessfulTime``, holds every FMU's outputs at that moment (FMUs after it in the
Gauss-Seidel order have not taken that step); ``Result.stopped_by`` names it. A discard the FMU
logged as an error is a failure even with ``fmi2Terminated`` (:func:`_reported_error`).
"""
from __future__ import annotations

import ctypes
import math
from dataclasses import dataclass, field
from enum import Enum
from typing import Callable, Iterable, Protocol

import numpy as np
from fmpy.fmi1 import FMICallException

from ...model import checks
from ..files.values import INTEGER

from . import memory, saved_state
from .dependencies import exchange_passes, find_loop
from .fmu import FmuError, FmuFile, Instance, shown
from .grid import Grid
from .ports import COLUMN_DTYPE, KIND_OF, KINDS, REAL, STRING, Kind, Port, Rows

STATUS = ("ok", "warning", "discard", "error", "fatal", "pending")
#: Steps between two looks at ``stop`` in :meth:`Master.run` (about 20 ms of our closed loop).
CHUNK = 2000
#: Bytes a recorded String value is assumed to take (a Python str of a short text), for the memory check.
STRING_BYTES = 80
#: Strings set as start values or table inputs are C strings: at most this many UTF-8 bytes, no NUL.
MAX_STRING = 65536


class Algorithm(str, Enum):
    GAUSS_SEIDEL = "gauss-seidel"
    JACOBI = "jacobi"


class CosimError(Exception):
    """A failed FMI call before the steps (start values, initialization: names FMU, call and time), or
    a refused snapshot or serialized state."""


@dataclass(frozen=True)
class Component:
    """An FMU instance of the system: its name and its (shared) loaded FMU file."""

    name: str
    fmu: FmuFile


@dataclass
class Result:
    """Recorded values (structured array: ``time`` and one field per ``instance.variable``), the
    number of completed steps, the error that stopped the run, if any, and the FMU that asked to end it."""

    data: np.ndarray
    steps: int
    error: str | None = None
    logs: dict[str, list] = field(default_factory=dict)
    stopped_by: str | None = None
    #: the controlled mode's :class:`~.controlled.Summary` (steps, rejected steps, error estimate), set
    #: by :func:`.simulate.run_system` with a tolerance; ``None`` in the fixed mode
    summary: object | None = None

    @property
    def completed(self) -> bool:
        return self.error is None


class InputSource(Protocol):
    """Time-table inputs (:class:`.inputs.InputTable`): its ``instance.variable`` columns and their
    values at given times."""

    columns: list[str]

    def values_on(self, times: np.ndarray, interpolation: str, held: list[str]) -> dict[str, np.ndarray]: ...


def _split(path: str) -> tuple[str, str]:
    instance, sep, variable = path.partition(".")
    if not sep or not instance or not variable:
        raise FmuError(f"{path!r} is not of the form instance.variable")
    return instance, variable


class Master:
    """Fixed-step co-simulation of ``components`` joined by ``connections`` (``"a.y" -> "b.u"``).

    ``start_values`` set parameters and inputs by ``instance.variable`` (Real: a number; Integer: an
    int32; Enumeration: an item's value or name; Boolean: True/False, 1/0 or their text; String: text);
    ``inputs`` feeds inputs from a time table, ``interpolation`` ``"linear"`` or ``"hold"`` (its Real
    columns; the others always hold); ``record`` names the variables recorded (any variable; each
    connected output read after every step anyway); ``loop_iterations`` and ``loop_tolerance`` (relative
    to ``max(1, |value|)``) the fixed-point iteration of algebraic loops (Gauss-Seidel); an Integer
    output may feed a Real input only with ``integer_to_real``. Every argument is checked here, before
    any FMU is instantiated: ``FmuError`` (one line) names the value and the limit."""

    def __init__(self, components: Iterable[Component], connections: Iterable[tuple[str, str]],
                 step: float, algorithm: Algorithm | str = Algorithm.GAUSS_SEIDEL,
                 start_values: dict[str, object] | None = None,
                 record: Iterable[str] = (), record_every: int = 1, inputs: InputSource | None = None,
                 interpolation: str = "linear", loop_iterations: int = 0, loop_tolerance: float = 1e-10,
                 integer_to_real: bool = False) -> None:
        self.components = list(components)
        self.by_name = {c.name: c for c in self.components}
        if len(self.by_name) != len(self.components):
            raise FmuError("component names must be unique")
        if not (math.isfinite(step) and step > 0.0):
            raise FmuError(f"communication step = {step!r} is out of range (must be a finite number > 0)")
        if not (isinstance(record_every, int) and record_every >= 1):
            raise FmuError(f"record_every = {record_every!r} is out of range (must be an integer >= 1)")
        self.step, self.record_every = step, record_every
        try:
            self.algorithm = Algorithm(algorithm)
        except ValueError:
            raise FmuError(f"algorithm = {algorithm!r} is unknown (known: gauss-seidel, jacobi)") from None
        self.connections = [(self._variable(src, "output"), self._variable(dst, "input"))
                            for src, dst in connections]
        targets = [dst for _, dst in self.connections]
        for (si, sv), (di, dv) in self.connections:
            self._check_types(si, sv, di, dv, integer_to_real)
        self.start_values = {}
        for path, value in (start_values or {}).items():
            instance, variable = self._variable(path, None)
            self.start_values[instance, variable] = _as(self._var(instance, variable), path, value)
        self.inputs, self.interpolation = inputs, interpolation
        if interpolation not in ("linear", "hold"):
            raise FmuError(f"interpolation = {interpolation!r} is unknown (known: linear, hold)")
        self.table_targets = [self._variable(c, "input") for c in (inputs.columns if inputs is not None else ())]
        if len(set(targets)) != len(targets):
            twice = next(f"{i}.{v}" for i, v in targets if targets.count((i, v)) > 1)
            raise FmuError(f"the input {twice} is connected more than once")
        both = next((f"{i}.{v}" for i, v in self.table_targets if (i, v) in targets), None)
        if both:
            raise FmuError(f"the input {both} is fed both by a connection and by the input table")
        self.record = [self._variable(r, "any") for r in record]
        if len(set(self.record)) != len(self.record):
            twice = next(f"{i}.{v}" for i, v in self.record if self.record.count((i, v)) > 1)
            raise FmuError(f"{twice} is recorded twice")
        self.loop_iterations, self.loop_tolerance = self._check_loops(loop_iterations, loop_tolerance)

    def _var(self, instance: str, variable: str):
        return self.by_name[instance].fmu.variable(variable)

    def _variable(self, path: str, causality: str | None) -> tuple[str, str]:
        """``(instance, variable)`` of ``path``, checked: an ``output``, an ``input``, any variable, or
        (``None``) one that can be set (a parameter or an input)."""
        instance, variable = _split(path)
        if instance not in self.by_name:
            raise FmuError(f"{path!r}: no component {instance!r} (known: {', '.join(self.by_name)})")
        var = self._var(instance, variable)
        if causality in ("output", "input") and var.causality != causality:
            raise FmuError(f"{path!r} is not an {causality} (causality {var.causality!r})")
        if causality is None and var.causality not in ("parameter", "input"):
            raise FmuError(f"{path!r} cannot be set: causality {var.causality!r} (parameters and inputs can)")
        return instance, variable

    def _type(self, instance: str, variable: str) -> str:
        return self._var(instance, variable).type

    def _check_types(self, si: str, sv: str, di: str, dv: str, integer_to_real: bool) -> None:
        """The two ends of a connection have the same type (Enumerations the same declared type); an
        Integer feeds a Real only with ``integer_to_real``."""
        src, dst = self._var(si, sv), self._var(di, dv)
        where = f"connection {si}.{sv} -> {di}.{dv}"
        if src.type == dst.type:
            if src.type == "Enumeration" and _declared(src) != _declared(dst):
                raise FmuError(f"{where}: Enumeration types differ ({_declared(src)} -> {_declared(dst)})")
            return
        if (src.type, dst.type) == ("Integer", "Real"):
            if integer_to_real:
                return
            raise FmuError(f"{where}: Integer -> Real needs an explicit conversion (integer_to_real, "
                           f"--integer-to-real)")
        raise FmuError(f"{where}: the types differ ({src.type} -> {dst.type})")

    def _check_loops(self, iterations: int, tolerance: float) -> tuple[int, float]:
        """Refuse an algebraic loop with Gauss-Seidel unless it is iterated; check the iteration options."""
        if isinstance(iterations, bool) or not isinstance(iterations, int) or not 0 <= iterations <= 1000:
            raise FmuError(f"loop_iterations = {iterations!r} is out of range (must be an integer from 0 to 1000)")
        if not (isinstance(tolerance, (int, float)) and 0.0 < tolerance < 1.0):
            raise FmuError(f"loop_tolerance = {tolerance!r} is out of range (must be a number in (0, 1))")
        if iterations and self.algorithm is Algorithm.JACOBI:
            raise FmuError("loop_iterations is for gauss-seidel: with jacobi every value lags one step, "
                           "so a loop needs no iteration")
        fmus = {c.name: c.fmu for c in self.components}
        named = [(f"{si}.{sv}", f"{di}.{dv}") for (si, sv), (di, dv) in self.connections]
        loop = find_loop(fmus, named)
        # passes of the initial exchange that make every output consistent (a loop: one per FMU, then
        # the iteration)
        self.passes = len(self.components) if loop else exchange_passes(fmus, named)
        if iterations and not loop:
            raise FmuError(f"loop_iterations = {iterations}: the system has no algebraic loop of direct feedthrough, "
                           "so there is nothing to iterate (iterating every fed-back value would make the coupling "
                           "implicit and change the results): leave it out")
        if loop and self.algorithm is Algorithm.GAUSS_SEIDEL and not iterations:
            raise FmuError(f"algebraic loop of direct feedthrough: {' -> '.join(loop)}: give loop_iterations "
                           f"(--loop-iterations N) to iterate it, or use jacobi")
        if iterations:
            unable = [c.name for c in self.components if not c.fmu.model_description.coSimulation.canGetAndSetFMUstate]
            if unable:
                raise FmuError(f"loop_iterations needs fmi2GetFMUstate/fmi2SetFMUstate, which {unable[0]} does not "
                               f"support (canGetAndSetFMUstate)")
        return iterations, float(tolerance)

    def run(self, stop_time: float, start_time: float = 0.0, progress: Callable[[int], None] | None = None,
            stop: Callable[[], bool] | None = None) -> Result:
        """Simulate ``[start_time, stop_time]``; ``progress(n)`` is told every ~1 % of the steps.

        A failed FMI call during the steps ends the run with ``Result.error`` set and the rows
        recorded so far; a refused start value or initialization raises ``CosimError``. ``stop()`` is
        asked every :data:`CHUNK` steps; when it says true the run ends there with the rows so far
        (``Result.steps`` short of the run's, ``error`` None): how the command line stops on Ctrl-C (a
        ``KeyboardInterrupt`` raised in the loop would lose the rows, and raised inside an FMU's Python
        code it becomes an fmi2Fatal status)."""
        session = self.start(stop_time, start_time)
        try:
            while session.k < session.total_steps and not (stop is not None and stop()):
                if not session.advance(CHUNK, progress):
                    break
        finally:
            session.close()
        return session.result()

    def start(self, stop_time: float, start_time: float = 0.0,
              reuse: dict[str, Instance] | None = None) -> "Session":
        """Instantiate (or, with ``reuse``, reset) and initialize every FMU: a :class:`Session`."""
        return Session(self, start_time, stop_time, reuse)


def _declared(var) -> str | None:
    return var.declaredType.name if var.declaredType is not None else None


@dataclass
class Snapshot:
    """Saved FMU states of every instance, and the master's own state at that step: the exchanged
    outputs (Real ones in ``outputs``, those of the other kinds in ``others``)."""

    step: int
    rows: int
    states: dict[str, object]
    outputs: dict[str, list[float]]
    others: dict[str, dict[str, list]] = field(default_factory=dict)


class _Failure(Exception):
    """A failed FMI call: the instance, the call and the status it returned."""

    def __init__(self, inst: Instance, call: str, status: int) -> None:
        super().__init__(inst.name, call, status)
        self.inst, self.call, self.status = inst, call, status


class _NotConverged(Exception):
    """The fixed-point iteration of a loop took more than ``loop_iterations`` tries."""


def _fmi(inst: Instance, call: str, method: Callable, *args):
    """``method(*args)``, an fmpy call of ``inst`` named ``call``; its ``FMICallException`` as :class:`_Failure`
    (fmpy raises it for every status above fmi2Warning)."""
    try:
        return method(*args)
    except FMICallException as exc:
        raise _Failure(inst, call, exc.status) from None


class _Table:
    """The input table as a source of the ports' copies: per kind one ctypes buffer holding the current
    row of the values precomputed on the whole grid (:meth:`load` copies row ``k`` in)."""

    def __init__(self, master: Master, grid: Grid) -> None:
        problem = memory.refusal(grid.n + 1, 16 * len(master.inputs.columns) + 8,
                                 f"the input table's values on the {grid.n + 1} communication points",
                                 memory.available_memory())
        if problem:
            raise FmuError(problem)
        times = grid.start + np.arange(grid.n + 1) * grid.h  # grid.time(k): the same products
        times[-1] = grid.stop
        held = [c for c, (i, v) in zip(master.inputs.columns, master.table_targets)
                if master._var(i, v).variability == "discrete"]  # fmpy holds discrete Reals too
        try:
            values = master.inputs.values_on(times, master.interpolation, held)
        except ValueError as exc:
            raise FmuError(str(exc)) from None
        self.buffers: dict[Kind, ctypes.Array] = {}
        self.where: dict[tuple[str, str], tuple[ctypes.Array, int]] = {}
        self.rows: list[tuple[ctypes.Array, int, int]] = []  # (buffer, address of row 0, stride)
        self._strings: list[tuple[ctypes.Array, list[list[bytes]]]] = []
        for kind in KINDS:
            columns = [(c, t) for c, t in zip(master.inputs.columns, master.table_targets)
                       if KIND_OF[master._type(*t)] is kind]
            if not columns:
                continue
            buffer = self.buffers[kind] = (kind.ctype * len(columns))()
            for j, (column, target) in enumerate(columns):
                self.where[target] = (buffer, j)
            if kind is STRING:
                self._strings.append((buffer, [[_c_string(c, s) for s in values[c]] for c, _ in columns]))
            else:
                data = np.ascontiguousarray(np.column_stack([values[c] for c, _ in columns]), dtype=kind.dtype)
                self.rows.append((buffer, data, data.strides[0]))

    def load(self, k: int) -> None:
        for buffer, data, stride in self.rows:
            ctypes.memmove(buffer, data.ctypes.data + k * stride, stride)
        for buffer, columns in self._strings:
            for j, column in enumerate(columns):
                buffer[j] = column[k]


def _feed(port: Port, copies: list, sets: tuple) -> None:
    """Fill ``port``'s inputs from their sources and set them (one ``fmi2Set<kind>`` per kind)."""
    for dst, j, src, i in copies:
        dst[j] = src[i]
    for call, run in sets:
        if (status := run()) > 1:
            raise _Failure(port.inst, call, status)


def _fetch(port: Port, gets: tuple) -> None:
    """Read ``port``'s exchanged outputs (one ``fmi2Get<kind>`` per kind)."""
    for call, run in gets:
        if (status := run()) > 1:
            raise _Failure(port.inst, call, status)


class Session:
    """A running co-simulation: ``advance`` steps, ``save``/``restore`` roll every FMU back together."""

    def __init__(self, master: Master, start_time: float, stop_time: float,
                 reuse: dict[str, Instance] | None = None) -> None:
        self.master, self.start_time, self.h = master, start_time, master.step
        try:
            self.grid = Grid.of(start_time, stop_time, master.step)
        except ValueError as exc:
            raise FmuError(str(exc)) from None
        if self.grid.last != self.h:
            fixed = [c.name for c in master.components
                     if not c.fmu.model_description.coSimulation.canHandleVariableCommunicationStepSize]
            if fixed:
                raise FmuError(f"step {self.h!r} s does not divide the run from {start_time!r} to {stop_time!r} s "
                               f"(the last step would be {self.grid.last!r} s) and {fixed[0]} cannot take a "
                               f"variable step (canHandleVariableCommunicationStepSize is false): give a step "
                               f"that divides the run")
        self.total_steps = self.grid.n
        self.k, self.rows, self.error, self.stopped_by = 0, 0, None, None
        self.stop_time_reached: float | None = None  # [s] the last row's time when an FMU asked to stop
        self.logs: dict[str, list] = {}
        self._owned = reuse is None
        self.instances: dict[str, Instance] = {}
        self._table = _Table(master, self.grid) if master.inputs is not None else None
        try:
            for c in master.components:
                if reuse is None:
                    self.instances[c.name] = c.fmu.instantiate(c.name)
                else:
                    inst = self.instances[c.name] = reuse[c.name]
                    inst.log.clear()
                    _fmi(inst, "fmi2Reset", inst.slave.reset)
            self._initialize(stop_time)
            self._build_ports()
            self._exchange_initial()
            self._record(0)
            self.rows = 1
        except _Failure as exc:
            self.close()
            raise CosimError(self._describe(exc, start_time)) from None
        except _NotConverged as exc:
            self.close()
            raise CosimError(str(exc)) from None
        except BaseException:
            self.close()
            raise

    # -- set-up ------------------------------------------------------------------------------------
    def _initialize(self, stop_time: float) -> None:
        """setupExperiment, enterInitializationMode, start values, the table's inputs at ``t0``,
        exitInitializationMode."""
        m, t0 = self.master, self.start_time
        for inst in self.instances.values():
            _fmi(inst, "fmi2SetupExperiment", inst.slave.setupExperiment, None, t0, stop_time)
            _fmi(inst, "fmi2EnterInitializationMode", inst.slave.enterInitializationMode)
        values = dict(m.start_values)
        if self._table is not None:
            self._table.load(0)
            for target, (buffer, j) in self._table.where.items():
                value = buffer[j]
                values[target] = value.decode() if isinstance(value, bytes) else value
        for (instance, variable), value in values.items():
            inst, vtype = self.instances[instance], m._type(instance, variable)
            setter = {"Real": inst.slave.setReal, "Integer": inst.slave.setInteger,
                      "Enumeration": inst.slave.setInteger, "Boolean": inst.slave.setBoolean,
                      "String": inst.slave.setString}[vtype]
            try:
                setter([inst.vr(variable)], [value])
            except FMICallException as exc:
                raise CosimError(f"{instance}: setting {variable} = {shown(value)} failed at t = {t0:.9g} s "
                                 f"(status {STATUS[exc.status]}); log: {inst.last_message()}") from None
        for name, inst in self.instances.items():
            try:
                inst.slave.exitInitializationMode()
            except FMICallException as exc:
                raise CosimError(f"{name}: fmi2ExitInitializationMode failed at t = {t0:.9g} s "
                                 f"(status {STATUS[exc.status]}); log: {inst.last_message()}") from None

    def _build_ports(self) -> None:
        m = self.master
        kind = lambda i, v: KIND_OF[m._type(i, v)]  # noqa: E731
        names = [c.name for c in m.components]
        inputs = {n: {k: [] for k in KINDS} for n in names}
        exchanged = {n: {k: [] for k in KINDS} for n in names}
        for (si, sv), (di, dv) in m.connections:
            inputs[di][kind(di, dv)].append(dv)
            if sv not in exchanged[si][kind(si, sv)]:
                exchanged[si][kind(si, sv)].append(sv)
        for di, dv in m.table_targets:
            inputs[di][kind(di, dv)].append(dv)
        recorded = {n: {k: [] for k in KINDS} for n in names}
        for i, v in m.record:
            k = kind(i, v)
            if v not in exchanged[i][k]:
                (exchanged[i][k] if exchanged[i][k] else recorded[i][k]).append(v)
        ports = {n: Port(self.instances[n], inputs[n], exchanged[n], recorded[n]) for n in names}
        sources = {(si, sv): ports[si].output(kind(si, sv), sv) for (si, sv), _ in m.connections}
        if self._table is not None:
            sources.update({(f"table:{i}", v): w for (i, v), w in self._table.where.items()})
        feeds = {n: {k: [] for k in KINDS} for n in names}
        for (si, sv), (di, dv) in m.connections:
            feeds[di][kind(di, dv)].append(sources[si, sv])
        for di, dv in m.table_targets:
            feeds[di][kind(di, dv)].append(self._table.where[di, dv])
        for n, port in ports.items():
            port.connect({k: f for k, f in feeds[n].items() if f})
        self.order = [ports[n] for n in names]
        position = {n: j for j, n in enumerate(names)}
        # the values a Gauss-Seidel step feeds back (a connection into an FMU not after its source): the
        # ones a loop iteration must bring to agreement
        self._feedback = [sources[si, sv] for (si, sv), (di, dv) in m.connections if position[si] >= position[di]]
        # recorded rows: raw copies of the ports' buffers, assembled into the structured array at the end;
        # every record_every-th step and the last one (at the stop time)
        rows = -(-self.total_steps // m.record_every) + 1
        self._check_memory(rows, ports)
        self._row_steps = np.zeros(rows, dtype=np.int64)  # the step of each recorded row
        wanted = set(m.record)
        self._stored: list[Rows] = []
        columns: dict[tuple[str, str], tuple[Rows, int]] = {}
        for p in self.order:
            for b in (*p.outputs.values(), *p.recorded.values()):
                if any((p.name, name) in wanted for name in b.names):
                    self._stored.append(Rows(b, rows))
                    columns.update({(p.name, name): (self._stored[-1], j) for j, name in enumerate(b.names)})
        self._reads = [(p, b.call, b.run) for p in self.order for b in p.recorded.values()]
        self._fields = [(f"{i}.{v}", COLUMN_DTYPE[m._type(i, v)], *columns[i, v]) for i, v in m.record]

    def _check_memory(self, rows: int, ports: dict[str, Port]) -> None:
        """``FmuError`` (one line) if the recorded rows would need more than the share of the available
        memory :mod:`.memory` allows: the raw buffers, the step index and the structured result."""
        m = self.master
        raw = sum(b.n * (STRING_BYTES if b.kind is STRING else np.dtype(b.kind.dtype).itemsize)
                  for p in ports.values() for b in (*p.outputs.values(), *p.recorded.values()))
        result = sum(STRING_BYTES if m._type(i, v) == "String" else np.dtype(COLUMN_DTYPE[m._type(i, v)]).itemsize
                     for i, v in m.record)
        problem = memory.refusal(rows, raw + result + 16, f"stop time {self.grid.stop:g} s with step {self.h:g} s",
                                 memory.available_memory())
        if problem:
            raise FmuError(problem)

    def _exchange_initial(self) -> None:
        """Outputs through the connections at ``t0`` (module docstring), then row 0 is recorded."""
        m = self.master
        for port in self.order:
            self._get(port)
        if m.algorithm is Algorithm.JACOBI:
            for port in self.order:
                self._set(port)
            for port in self.order:
                self._get(port)
            return
        for _ in range(m.passes):
            self._pass()
        if m.loop_iterations:
            for _ in range(m.loop_iterations):
                before = [src[i] for src, i in self._feedback]
                self._pass()
                if self._agree(before, [src[i] for src, i in self._feedback]) is None:
                    return
            raise _NotConverged(f"the loop did not converge at t = {self.start_time:.9g} s in {m.loop_iterations} "
                                f"passes (loop_tolerance {m.loop_tolerance:g})")

    def _pass(self) -> None:
        for port in self.order:
            self._set(port)
            self._get(port)

    @staticmethod
    def _set(port: Port) -> None:
        _feed(port, port.copies, port.sets)

    @staticmethod
    def _get(port: Port) -> None:
        _fetch(port, port.gets)

    def _agree(self, before: list, after: list) -> float | None:
        """``None`` if every fed-back value agrees within the loop tolerance, else the largest change."""
        tol, worst = self.master.loop_tolerance, None
        for a, b in zip(before, after):
            if isinstance(b, float):
                change = abs(b - a) / max(1.0, abs(b))
                if not change <= tol:  # NaN does not agree
                    worst = change if worst is None or change > worst else worst
            elif a != b:
                worst = math.inf
        return worst

    def _record(self, row: int) -> None:
        for port, call, run in self._reads:
            if (status := run()) > 1:
                raise _Failure(port.inst, call, status)
        for rows in self._stored:
            rows.store(row)

    # -- stepping ------------------------------------------------------------------------------------
    @property
    def time(self) -> float:
        return self.grid.time(self.k)

    def advance(self, n: int, progress: Callable[[int], None] | None = None) -> bool:
        """Take up to ``n`` steps (not past the stop time); False if the run ended: an FMU call failed
        (``error``), a loop did not converge (``error``) or an FMU asked to stop (``stopped_by``)."""
        self._live("advance")
        if self.error is not None or self.stopped_by is not None:
            return False
        plan = [(p, p.copies, p.sets, p.do_step, p.gets) for p in self.order]
        feed, fetch = _feed, _fetch
        start, h, every = self.start_time, self.h, self.master.record_every
        final, last_h = self.total_steps, self.grid.last
        before_last = final - 1
        record = self._record if self._stored or self._reads else None
        load = self._table.load if self._table is not None else None
        iterate = self._iterated_step if self.master.loop_iterations else None
        report_every = max(1, self.total_steps // 100) if progress is not None else 0
        gauss_seidel = self.master.algorithm is Algorithm.GAUSS_SEIDEL
        k, last, rows, row_steps = self.k, min(self.total_steps, self.k + n), self.rows, self._row_steps
        try:
            while k < last:
                t, hk = start + k * h, (h if k < before_last else last_h)  # grid.time(k), grid.size(k)
                if load is not None:
                    load(k)
                if iterate is not None:
                    iterate(plan, t, hk)
                elif gauss_seidel:
                    for port, copies, sets, step, gets in plan:
                        feed(port, copies, sets)
                        if (status := step(t, hk, 1)) > 1:
                            raise _Failure(port.inst, "fmi2DoStep", status)
                        fetch(port, gets)
                else:
                    for port, copies, sets, step, gets in plan:
                        feed(port, copies, sets)
                    for port, copies, sets, step, gets in plan:
                        if (status := step(t, hk, 1)) > 1:
                            raise _Failure(port.inst, "fmi2DoStep", status)
                    for port, copies, sets, step, gets in plan:
                        fetch(port, gets)
                k += 1
                if k % every == 0 or k == final:
                    row_steps[rows] = k
                    if record is not None:
                        record(rows)
                    rows += 1
                if report_every and k % report_every == 0:
                    progress(report_every)
        except _Failure as exc:
            t = start + k * h
            if exc.call == "fmi2DoStep" and exc.status == 2:  # fmi2Discard: a stop the FMU asks for?
                asked, reached = self._port(exc.inst).terminated()
                if asked and not _reported_error(exc.inst):
                    self.k, self.rows = k, rows
                    self._stop(exc.inst.name, reached if reached is not None and t <= reached <= t + hk else t)
                    return False
            self.error = self._describe(exc, t)
            self.k, self.rows = k, rows
            return False
        except (_NotConverged, CosimError) as exc:  # a loop not converging, or its FMU states refused
            self.error = str(exc)
            self.k, self.rows = k, rows
            return False
        self.k, self.rows = k, rows
        return True

    def _port(self, inst: Instance) -> Port:
        return next(p for p in self.order if p.inst is inst)

    def _stop(self, name: str, t: float) -> None:
        """FMU ``name`` asked to end the run at ``t``: every FMU's outputs as they are now are the last row
        (if one of them cannot be read, that is the run's error instead)."""
        try:
            for port in self.order:
                self._get(port)
            self._row_steps[self.rows] = self.k
            self._record(self.rows)
        except _Failure as exc:
            self.error = self._describe(exc, t)
            return
        self.rows += 1
        self.stopped_by, self.stop_time_reached = name, t

    def _iterated_step(self, plan: list, t: float, hk: float) -> None:
        """One Gauss-Seidel step repeated from the saved FMU states until the fed-back values agree with
        the outputs at the end of the step (``loop_tolerance``); ``_NotConverged`` after ``loop_iterations``."""
        states = self._take_states()
        try:
            for _ in range(self.master.loop_iterations):
                before = [src[i] for src, i in self._feedback]
                for port, *_ in plan:
                    self._set(port)
                    if (status := port.do_step(t, hk, 1)) > 1:
                        raise _Failure(port.inst, "fmi2DoStep", status)
                    self._get(port)
                worst = self._agree(before, [src[i] for src, i in self._feedback])
                if worst is None:
                    return
                for port in self.order:
                    _fmi(port.inst, "fmi2SetFMUstate", port.inst.slave.setFMUstate, states[port.name])
            raise _NotConverged(f"the loop did not converge at t = {t:.9g} s in {self.master.loop_iterations} "
                                f"iterations (the fed-back values still change by {worst:.3g} relative, "
                                f"loop_tolerance {self.master.loop_tolerance:g})")
        finally:
            self._free_states(states)

    @staticmethod
    def _describe(exc: _Failure, t: float) -> str:
        inst = exc.inst
        detail = f"; log: {inst.last_message()}" if inst.log else ""
        status = STATUS[exc.status] if 0 <= exc.status < len(STATUS) else exc.status
        return f"{inst.name}: {exc.call} failed at t = {t:.9g} s (status {status}){detail}"

    # -- rollback ------------------------------------------------------------------------------------
    # fmpy raises FMICallException for a refused call; each becomes one CosimError naming the FMU, the
    # call and the time, and no FMU state taken on the way is left allocated (a later fmi2GetFMUstate
    # that failed leaked the earlier ones, a failed set-back in restore let FMICallException out).
    def save(self) -> Snapshot:
        """The FMU state of every instance (fmi2GetFMUstate) and the master's buffers."""
        self._live("save")
        return Snapshot(self.k, self.rows, self._take_states(), {p.name: _reals(p) for p in self.order},
                        {p.name: {k.name: list(b.values) for k, b in p.outputs.items() if k is not REAL}
                         for p in self.order})

    def restore(self, snapshot: Snapshot) -> None:
        """Roll every FMU and the recorded rows back to ``snapshot`` (fmi2SetFMUstate), all or nothing:
        an FMU may refuse its state only here (ours accept any bytes at fmi2DeSerializeFMUstate and
        check them when set), so the FMUs set before a refusal are set back to their current state;
        then ``CosimError`` (one line) and the session is unchanged. If setting one back fails too, the
        FMUs are at different times: the session keeps that as its ``error`` and takes no more steps."""
        self._live("restore")
        try:
            self._check_fits(snapshot.step, snapshot.rows)
        except ValueError as exc:
            raise CosimError(f"snapshot refused: {exc}") from None
        current = self._take_states()
        refusal = None
        try:
            for j, port in enumerate(self.order):
                try:
                    _fmi(port.inst, "fmi2SetFMUstate", port.inst.slave.setFMUstate, snapshot.states[port.name])
                except _Failure as exc:
                    refusal = (f"snapshot refused: {self._describe(exc, self.time)}"
                               + self._set_back(self.order[:j], current))
                    break
        finally:
            unfreed = self._free_states(current)
        if refusal is not None:
            raise CosimError(refusal + unfreed)
        for port in self.order:
            if REAL in port.outputs:
                port.outputs[REAL].values[:] = snapshot.outputs[port.name]
            for kind, buffer in port.outputs.items():
                if kind is not REAL:
                    buffer.values[:] = snapshot.others[port.name][kind.name]
        self.k, self.rows, self.error, self.stopped_by = snapshot.step, snapshot.rows, None, None
        if unfreed:
            raise CosimError(f"snapshot restored at t = {self.time:.9g} s, but the states it replaced were not all "
                             f"freed{unfreed}")

    def _take_states(self) -> dict[str, object]:
        """fmi2GetFMUstate of every instance, all or none: if one fails, the states already taken are
        freed and ``CosimError`` names the FMU, the call and the time."""
        states: dict[str, object] = {}
        try:
            for port in self.order:
                states[port.name] = _fmi(port.inst, "fmi2GetFMUstate", port.inst.slave.getFMUstate)
        except BaseException as exc:
            unfreed = self._free_states(states)
            if isinstance(exc, _Failure):
                raise CosimError(self._describe(exc, self.time) + unfreed) from None
            raise
        return states

    def _set_back(self, ports: list[Port], current: dict[str, object]) -> str:
        """Set ``ports`` back to their ``current`` states after a refusal: ``""``, or the failures
        described (then the FMUs are at different times: kept as the session's ``error``)."""
        failed = ""
        for port in ports:
            try:
                _fmi(port.inst, "fmi2SetFMUstate", port.inst.slave.setFMUstate, current[port.name])
            except _Failure as exc:
                failed += f"; then setting it back failed: {self._describe(exc, self.time)}"
        if failed:
            self.error = f"the FMUs are at different times after a failed restore{failed}"
        return failed

    def _free_states(self, states: dict[str, object]) -> str:
        """fmi2FreeFMUstate of each of ``states`` (by instance name), every one even after a failure:
        ``""``, or the failures described, to be reported with the error at hand."""
        failed = ""
        for port in self.order:
            if port.name in states:
                try:
                    _fmi(port.inst, "fmi2FreeFMUstate", port.inst.slave.freeFMUstate, states[port.name])
                except _Failure as exc:
                    failed += f"; then {self._describe(exc, self.time)}"
        return failed

    def free(self, snapshot: Snapshot) -> None:
        """fmi2FreeFMUstate of every state of ``snapshot`` (all are tried); ``CosimError`` if one fails."""
        self._live("free")
        unfreed = self._free_states(snapshot.states)
        if unfreed:
            raise CosimError(f"snapshot not wholly freed{unfreed}")

    def serialize(self, snapshot: Snapshot) -> bytes:
        """``snapshot`` as bytes (fmi2SerializeFMUstate per FMU), to restore in another session."""
        self._live("serialize")
        self._real_only("serialize")
        try:
            blobs = {p.name: bytes(_fmi(p.inst, "fmi2SerializeFMUstate", p.inst.slave.serializeFMUstate,
                                        snapshot.states[p.name])) for p in self.order}
        except _Failure as exc:
            raise CosimError(self._describe(exc, self.time)) from None
        return saved_state.encode(saved_state.SavedState(snapshot.step, self.grid.time(snapshot.step), self.h,
                                                         snapshot.outputs, blobs))

    def deserialize(self, data: bytes) -> Snapshot:
        """A snapshot of this session's FMUs from :meth:`serialize`'s bytes (any session of the same
        system and step); restoring it continues the saved run. Recorded rows continue after the
        current ones. ``data`` is untrusted: :func:`.saved_state.decode` bounds and checks it, then it
        must fit this session (components, outputs, step and time on this run's grid, room for the
        rows); else ``CosimError`` (one line) and the session and its FMUs are unchanged."""
        self._live("deserialize")
        self._real_only("deserialize")
        try:
            saved = saved_state.decode(data)
            self._check_fits(saved.step, self.rows)
            self._check_matches(saved)
        except ValueError as exc:
            raise CosimError(f"serialized master state refused: {exc}") from None
        states: dict[str, object] = {}
        for port in self.order:
            try:
                states[port.name] = _fmi(port.inst, "fmi2DeSerializeFMUstate", port.inst.slave.deSerializeFMUstate,
                                         saved.blobs[port.name])
            except _Failure as exc:
                raise CosimError(f"serialized master state refused: {self._describe(exc, self.time)}"
                                 + self._free_states(states)) from None
        return Snapshot(saved.step, self.rows, states, saved.outputs)

    def _real_only(self, call: str) -> None:
        """``CosimError`` if an FMU exchanges values other than Real: the serialized form holds Real ones."""
        other = next((f"{p.name} exchanges {k.name} values" for p in self.order for k in p.outputs if k is not REAL),
                     None)
        if other:
            raise CosimError(f"{call}: {other}; only sessions that exchange Real values alone can be serialized")

    def _check_matches(self, saved: saved_state.SavedState) -> None:
        """``ValueError`` unless ``saved`` has this session's components, output counts, step size and
        the time of its step on this run's grid."""
        names = sorted(p.name for p in self.order)
        for field_name, got in (("outputs", saved.outputs), ("states", saved.blobs)):
            if sorted(got) != names:
                raise ValueError(f"{field_name} has the components {sorted(got)} (this session has {names})")
        for port in self.order:
            if len(saved.outputs[port.name]) != len(_reals(port)):
                raise ValueError(f"outputs[{port.name!r}] has {len(saved.outputs[port.name])} values "
                                 f"(this session exchanges {len(_reals(port))})")
        if saved.h != self.h:
            raise ValueError(f"h = {saved.h!r} differs from this session's step {self.h!r} s")
        if saved.time != self.grid.time(saved.step):
            raise ValueError(f"time = {saved.time!r} at step {saved.step} differs from this session's "
                             f"t_{saved.step} = {self.grid.time(saved.step)!r} s")

    def _check_fits(self, step: int, rows: int) -> None:
        """``ValueError`` unless ``step`` is a step of this run and the rows recorded from there to the
        stop time, after ``rows`` rows, fit the recording buffers."""
        n, every, room = self.total_steps, self.master.record_every, len(self._row_steps)
        if isinstance(step, bool) or not isinstance(step, int) or not 0 <= step <= n:
            raise ValueError(f"step = {step!r} is out of range (must be an integer from 0 to {n}, the steps of this run)")
        # the rows advance records after step: one at each multiple of every up to n, and one at n itself
        # unless n is such a multiple or the step is n already (its row is recorded; counting it again
        # refused restoring a snapshot saved at the end)
        more = n // every - step // every + (n % every != 0 and step < n)
        if not isinstance(rows, int) or not 1 <= rows <= room - more:
            raise ValueError(f"{rows!r} recorded rows and {more} more from step {step} exceed the "
                             f"{room} rows of this run")

    def _live(self, call: str) -> None:
        """``FmuError`` if the session is closed: its ports' FMI functions point into freed instances
        (calling them crashes the process)."""
        if not self.instances:
            raise FmuError(f"Session.{call}: the session is closed (its FMU instances are terminated and freed)")

    # -- results -------------------------------------------------------------------------------------
    def result(self) -> Result:
        rows = self.rows
        data = np.zeros(rows, dtype=[("time", "f8")] + [(name, dtype) for name, dtype, _, _ in self._fields])
        steps = self._row_steps[:rows]
        data["time"] = np.where(steps == self.total_steps, self.grid.stop, self.start_time + steps * self.h)
        if self.stopped_by is not None:
            data["time"][-1] = self.stop_time_reached
        for name, dtype, stored, index in self._fields:
            data[name] = stored.column(index, rows)
        return Result(data, self.k, self.error, self.logs or {n: list(i.log) for n, i in self.instances.items()},
                      self.stopped_by)

    def close(self) -> None:
        """Terminate and free every instance this session created (once); the logs are kept."""
        if self.instances:
            self.logs = {name: list(inst.log) for name, inst in self.instances.items()}
        for inst in self.instances.values():
            try:
                inst.slave.terminate()
            except FMICallException:
                pass  # the error that stopped the run was reported; free the instance regardless
            if self._owned:
                inst.free()
        self.instances = {}


def _reported_error(inst: Instance) -> bool:
    """Whether the last message ``inst`` logged has the status error or fatal. pythonfmu answers
    ``fmi2Terminated = true`` after every step its slave refuses (``do_step`` returning False is its only
    way to refuse one, and it cannot return fmi2Error), so without this check a refused step of ours,
    logged as an error, passed as a stop the FMU asked for and the run ended with exit status 0."""
    return bool(inst.log) and inst.log[-1].status in ("error", "fatal")


def _reals(port: Port) -> list[float]:
    return list(port.outputs[REAL].values) if REAL in port.outputs else []


def _c_string(name: str, value) -> bytes:
    """``value`` as the bytes of a C string for ``name``; ``FmuError`` if it is not text, has a NUL or
    more than :data:`MAX_STRING` bytes."""
    if not isinstance(value, str):
        raise FmuError(f"{name} = {value!r} is not a valid String (must be text)")
    try:
        data = value.encode("utf-8")
    except UnicodeEncodeError as exc:  # a lone surrogate, e.g. from an undecodable command-line byte
        raise FmuError(f"{name} = {value[:40]!r} is not a valid String (not UTF-8 text: {exc.reason} at "
                       f"character {exc.start})") from None
    if b"\0" in data or len(data) > MAX_STRING:
        raise FmuError(f"{name} = {value[:40]!r}... is not a valid String (must be at most {MAX_STRING} UTF-8 bytes "
                       f"without a NUL character)")
    return data


def _as(var, name: str, value):
    """``value`` as a start value of ``var`` (the checks of ``model.checks``); ``FmuError`` naming the
    variable and the value if it cannot be. Enumerations by an item's value or name; Booleans also as
    ``"true"``/``"false"``/``"1"``/``"0"``."""
    try:
        if var.type == "Real":
            return checks.finite(name, value)  # as the input table: NaN or inf is a mistake, not a value
        if var.type == "Integer":
            return checks.int32(name, value)
        if var.type == "Boolean":
            if isinstance(value, str) and value.strip().lower() in ("true", "false", "1", "0"):
                return value.strip().lower() in ("true", "1")
            return checks.boolean(name, value)
        if var.type == "String":
            _c_string(name, value)
            return value
        if var.type == "Enumeration":
            items = {item.name: int(item.value) for item in (var.declaredType.items if var.declaredType else [])}
            listed = f"(items: {', '.join(f'{k} = {v}' for k, v in items.items())})"
            if isinstance(value, str) and value in items:
                return items[value]
            if isinstance(value, str) and not INTEGER.fullmatch(value.strip()):
                raise ValueError(f"{name} = {value!r} is not an item of {_declared(var)} {listed}")
            number = checks.int32(name, int(value) if isinstance(value, str) else value)
            if items and number not in items.values():
                raise ValueError(f"{name} = {value!r} is not an item of {_declared(var)} {listed}")
            return number
    except ValueError as exc:
        raise FmuError(str(exc)) from None
    raise FmuError(f"{name}: a {var.type} variable cannot be set")
