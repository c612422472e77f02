"""One execution of a system: its FMU instances set up and initialized, its ports, the rows it records,
how it ends; the stepping strategies (:mod:`.fixed`, :mod:`.controlled`) drive it.

Set-up: every FMU instantiated (or, with ``reuse``, reset), ``fmi2SetupExperiment``,
``fmi2EnterInitializationMode``, the start values and the input table's values at ``t0``,
``fmi2ExitInitializationMode``; then the initial exchange (:mod:`.master`) and row 0. A failed call
there raises :class:`~.errors.FmiCallError` and frees what was instantiated.

The stop-request rule, one for every strategy (FMI 2.0 section 4.2.3): a step that returns
``fmi2Discard`` from an FMU of this session whose ``fmi2GetBooleanStatus(fmi2Terminated)`` is true,
and that logged no error, ends the run cleanly: the last row, at its ``fmi2LastSuccessfulTime`` (the
step's start if that is not within the step), holds every FMU's outputs at that moment, and
``stopped_by`` names it. Any other failed call is the run's :class:`~.result.Failure`.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from fmpy.fmi1 import FMICallException

from ..files.values import shown
from . import memory
from .errors import DISCARD, ConfigError, CosimError, FmiCallError, status_name
from .fmu import Instance
from .ports import COLUMN_DTYPE, KIND_OF, KINDS, REAL, STRING, Buffer, Kind, Port
from .recording import Field, Recorder
from .result import Failure, Result, Summary
from .stepping import CallFailed, Hold, Read, Stepper, call, feed, fetch, read, reported_error
from .system import System
from .table_feed import TableFeed

#: Bytes a recorded String value is assumed to take (a Python str of a short text), for the memory check.
STRING_BYTES = 80


class NotConverged(CosimError):
    """The fixed-point iteration of an algebraic loop took more than ``loop_iterations`` tries."""


class Session:
    """The FMUs of ``master`` set up for ``[start_time, stop_time]``, recording into ``capacity`` rows
    at first: with ``preallocated`` the rows of the whole run, their memory checked before the first
    step (``ConfigError`` naming ``what``), else more as they come (``remedy`` what a refusal to grow
    suggests); the input table ``table`` fed at ``t0``."""

    order: list[Port]
    feedback: list[tuple[Any, int]]
    reads: list[Read]
    recorder: Recorder

    def __init__(self, master: System, start_time: float, stop_time: float, capacity: int, what: str,
                 preallocated: bool = True, remedy: str = memory.REMEDY, table: TableFeed | None = None,
                 reuse: dict[str, Instance] | None = None) -> None:
        self.master, self.start_time, self.stop_time, self.table = master, start_time, stop_time, table
        self.failure: Failure | None = None
        self.stopped_by: str | None = None
        self.logs: dict[str, list[object]] = {}
        self._owned = reuse is None
        self.instances: dict[str, Instance] = {}
        try:
            for c in master.components:
                if reuse is None:
                    self.instances[c.name] = c.fmu.instantiate(c.name)
                else:
                    inst = self.instances[c.name] = reuse[c.name]
                    inst.log.clear()
                    call(inst, "fmi2Reset", inst.slave.reset)
            self._initialize()
            self._build_ports(capacity, what, preallocated, remedy)
            self._exchange_initial()
            read(self.reads)
            self.recorder.record(start_time)
        except CallFailed as exc:
            self.close()
            raise self.call_error(exc, start_time) from None
        except BaseException:
            self.close()
            raise

    # -- set-up ------------------------------------------------------------------------------------
    def _initialize(self) -> None:
        m, t0 = self.master, self.start_time
        for inst in self.instances.values():
            call(inst, "fmi2SetupExperiment", inst.slave.setupExperiment, None, t0, self.stop_time)
            call(inst, "fmi2EnterInitializationMode", inst.slave.enterInitializationMode)
        values = dict(m.start_values)
        if self.table is not None:
            self.table.load(0)
            for target, (buffer, j) in self.table.where.items():
                value = buffer[j]
                values[target] = value.decode() if isinstance(value, bytes) else value
        for (instance, variable), value in values.items():
            inst, vtype = self.instances[instance], m.type_of(instance, variable)
            setter = {"Real": inst.slave.setReal, "Integer": inst.slave.setInteger,
                      "Enumeration": inst.slave.setInteger, "Boolean": inst.slave.setBoolean,
                      "String": inst.slave.setString}[vtype]
            try:
                setter([inst.vr(variable)], [value])
            except FMICallException as exc:
                raise FmiCallError(f"{instance}: setting {variable} = {shown(value)} failed at t = {t0:.9g} s "
                                   f"(status {status_name(exc.status)}); log: {inst.last_message()}", instance,
                                   f"fmi2Set{KIND_OF[vtype].name}", status_name(exc.status), t0) from None
        for inst in self.instances.values():
            try:
                inst.slave.exitInitializationMode()
            except FMICallException as exc:
                raise FmiCallError(f"{inst.name}: fmi2ExitInitializationMode failed at t = {t0:.9g} s "
                                   f"(status {status_name(exc.status)}); log: {inst.last_message()}", inst.name,
                                   "fmi2ExitInitializationMode", status_name(exc.status), t0) from None

    def _kind(self, instance: str, variable: str) -> Kind:
        return KIND_OF[self.master.type_of(instance, variable)]

    def _build_ports(self, capacity: int, what: str, preallocated: bool, remedy: str) -> None:
        m, kind = self.master, self._kind
        names = [c.name for c in m.components]
        inputs: dict[str, dict[Kind, list[str]]] = {n: {k: [] for k in KINDS} for n in names}
        exchanged: dict[str, dict[Kind, list[str]]] = {n: {k: [] for k in KINDS} for n in names}
        for (si, sv), (di, dv) in m.connections:
            inputs[di][kind(di, dv)].append(dv)
            if sv not in exchanged[si][kind(si, sv)]:
                exchanged[si][kind(si, sv)].append(sv)
        for di, dv in m.table_targets:
            inputs[di][kind(di, dv)].append(dv)
        recorded: dict[str, dict[Kind, list[str]]] = {n: {k: [] for k in KINDS} for n in names}
        for i, v in m.record:
            k = kind(i, v)
            if v not in exchanged[i][k]:
                (exchanged[i][k] if exchanged[i][k] else recorded[i][k]).append(v)
        ports = {n: Port(self.instances[n], inputs[n], exchanged[n], recorded[n]) for n in names}
        sources = {(si, sv): ports[si].output(kind(si, sv), sv) for (si, sv), _ in m.connections}
        feeds: dict[str, dict[Kind, list[tuple[object, int]]]] = {n: {k: [] for k in KINDS} for n in names}
        for (si, sv), (di, dv) in m.connections:
            feeds[di][kind(di, dv)].append(sources[si, sv])
        for di, dv in m.table_targets:
            assert self.table is not None  # table targets come with a table
            feeds[di][kind(di, dv)].append(self.table.where[di, dv])
        for n, port in ports.items():
            port.connect({k: f for k, f in feeds[n].items() if f})  # type: ignore[misc]
        self.order = [ports[n] for n in names]
        position = {n: j for j, n in enumerate(names)}
        # the values a Gauss-Seidel step feeds back (a connection into an FMU not after its source): the
        # ones a loop iteration must bring to agreement
        self.feedback = [sources[si, sv] for (si, sv), (di, dv) in m.connections if position[si] >= position[di]]
        #: reads of the recorded-only variables (before a row is recorded)
        self.reads: list[Read] = [(p, b.call, b.run) for p in self.order for b in p.recorded.values()]
        if preallocated:
            self._check_memory(capacity, what)
        wanted = set(m.record)
        stored: list[Buffer] = []
        columns: dict[tuple[str, str], tuple[int, int]] = {}
        for p in self.order:
            for b in (*p.outputs.values(), *p.recorded.values()):
                if any((p.name, name) in wanted for name in b.names):
                    stored.append(b)
                    columns.update({(p.name, name): (len(stored) - 1, j) for j, name in enumerate(b.names)})
        fields: list[Field] = [(f"{i}.{v}", COLUMN_DTYPE[m.type_of(i, v)], *columns[i, v]) for i, v in m.record]
        self.recorder = Recorder(stored, capacity, fields, what, remedy)

    def _check_memory(self, rows: int, what: str) -> None:
        """``ConfigError`` (one line) if ``rows`` recorded rows would need more than the share of the
        available memory :mod:`.memory` allows: the raw buffers, the time and the structured result."""
        m = self.master
        raw = sum(b.n * (STRING_BYTES if b.kind is STRING else int(np.dtype(b.kind.dtype).itemsize))
                  for p in self.order for b in (*p.outputs.values(), *p.recorded.values()))
        result = sum(STRING_BYTES if m.type_of(i, v) == "String"
                     else int(np.dtype(COLUMN_DTYPE[m.type_of(i, v)]).itemsize) for i, v in m.record)
        problem = memory.refusal(rows, raw + result + 16, what, memory.available_memory())
        if problem:
            raise ConfigError(problem, "stop_time")

    def _exchange_initial(self) -> None:
        """Outputs through the connections at ``t0`` (:mod:`.master`)."""
        m = self.master
        for port in self.order:
            fetch(port, port.gets)
        if not m.gauss_seidel:
            for port in self.order:
                feed(port, port.copies, port.sets)
            for port in self.order:
                fetch(port, port.gets)
            return
        for _ in range(m.passes):
            self._pass()
        if m.loop_iterations:
            for _ in range(m.loop_iterations):
                before = [src[i] for src, i in self.feedback]
                self._pass()
                if self.disagreement(before) is None:
                    return
            raise NotConverged(f"the loop did not converge at t = {self.start_time:.9g} s in {m.loop_iterations} "
                               f"passes (loop_tolerance {m.loop_tolerance:g})")

    def _pass(self) -> None:
        for port in self.order:
            feed(port, port.copies, port.sets)
            fetch(port, port.gets)

    def disagreement(self, before: list[object]) -> float | None:
        """``None`` if every fed-back value agrees with ``before`` within the loop tolerance (relative to
        ``max(1, |value|)``), else the largest change."""
        tol, worst = self.master.loop_tolerance, None
        for a, (src, i) in zip(before, self.feedback, strict=False):
            b = src[i]
            if isinstance(b, float):
                change = abs(b - a) / max(1.0, abs(b))  # type: ignore[operator]
                if not change <= tol:  # NaN does not agree
                    worst = change if worst is None or change > worst else worst
            elif a != b:
                worst = math.inf
        return worst

    # -- stepping ------------------------------------------------------------------------------------
    def stepper(self, ports: Sequence[Port] | None = None, reads: Sequence[Read] = (),
                hold: Hold | None = None) -> Stepper:
        """A :class:`.stepping.Stepper` of ``ports`` (by default every port) in the master's algorithm."""
        return Stepper(self.order if ports is None else ports, self.master.gauss_seidel, reads, hold)

    def record_row(self, t: float) -> None:
        """The recorded-only variables read and the row at ``t`` [s] recorded."""
        read(self.reads)
        self.recorder.record(t)

    def owns(self, inst: Instance) -> bool:
        return any(p.inst is inst for p in self.order)

    def end(self, exc: CallFailed, t: float, h: float) -> None:
        """End the run after ``exc`` during the step ``[t, t + h]``: a stop the FMU asked for (module
        docstring; the last row recorded, if every output can be read: else that is the failure), or
        the run's failure."""
        if exc.call == "fmi2DoStep" and exc.status == DISCARD and self.owns(exc.inst):
            port = next(p for p in self.order if p.inst is exc.inst)
            asked, reached = port.terminated()
            if asked and not reported_error(exc.inst):
                at = reached if reached is not None and t <= reached <= t + h else t
                try:
                    for p in self.order:
                        fetch(p, p.gets)
                    self.record_row(at)
                except CallFailed as failed:
                    self.failure = self.describe(failed, at)
                    return
                self.stopped_by = exc.inst.name
                return
        self.failure = self.describe(exc, t)

    @staticmethod
    def describe(exc: CallFailed, t: float, note: str = "") -> Failure:
        """The failure of ``exc`` at ``t`` [s] (one line: the FMU, the call, the time, the status, the
        FMU's last log message), ``note`` appended."""
        inst, status = exc.inst, status_name(exc.status)
        detail = f"; log: {inst.last_message()}" if inst.log else ""
        return Failure(f"{inst.name}: {exc.call} failed at t = {t:.9g} s (status {status}){detail}{note}", t,
                       inst.name, exc.call, status)

    def call_error(self, exc: CallFailed, t: float, more: str = "") -> FmiCallError:
        """``exc`` at ``t`` [s] as the :class:`~.errors.FmiCallError` to raise (``more`` appended)."""
        f = self.describe(exc, t)
        assert f.instance is not None and f.call is not None and f.status is not None
        return FmiCallError(f.message + more, f.instance, f.call, f.status, t)

    def locate(self, name: str, kind: Kind = REAL) -> tuple[Any, int]:
        """The buffer values and index from which the variable ``name`` of ``kind`` is read after each step."""
        instance, variable = name.split(".", 1)
        port = next(p for p in self.order if p.name == instance)
        buffer = next(b for b in (port.outputs.get(kind), port.recorded.get(kind))
                      if b is not None and variable in b.names)
        return buffer.values, buffer.index(variable)

    # -- FMU states ----------------------------------------------------------------------------------
    # a refused call becomes one FmiCallError naming the FMU, the call and the time, and no FMU state
    # taken on the way is left allocated
    def take_states(self, t: float) -> dict[str, object]:
        """fmi2GetFMUstate of every instance, all or none: if one fails, the states already taken are
        freed and :class:`~.errors.FmiCallError` names the FMU, the call and the time ``t`` [s]."""
        states: dict[str, object] = {}
        try:
            for port in self.order:
                states[port.name] = call(port.inst, "fmi2GetFMUstate", port.inst.slave.getFMUstate)
        except CallFailed as exc:
            raise self.call_error(exc, t, self.free_states(states, t)) from None
        except BaseException:
            self.free_states(states, t)
            raise
        return states

    def set_states(self, ports: Sequence[Port], states: dict[str, object]) -> None:
        """fmi2SetFMUstate of ``ports`` to ``states`` (:class:`CallFailed` at the first refusal)."""
        for port in ports:
            call(port.inst, "fmi2SetFMUstate", port.inst.slave.setFMUstate, states[port.name])

    def free_states(self, states: dict[str, object], t: float) -> str:
        """fmi2FreeFMUstate of each of ``states`` (by instance name), every one even after a failure:
        ``""``, or the failures described (at ``t`` [s]), to be reported with the error at hand."""
        failed = ""
        for port in self.order:
            if port.name in states:
                try:
                    call(port.inst, "fmi2FreeFMUstate", port.inst.slave.freeFMUstate, states[port.name])
                except CallFailed as exc:
                    failed += f"; then {self.describe(exc, t)}"
        return failed

    def exchanged_buffers(self) -> list[object]:
        """The values of every exchanged and recorded buffer (a rollback restores them: the FMUs'
        inputs are read from them)."""
        return [b.values for p in self.order for b in (*p.outputs.values(), *p.recorded.values())]

    # -- the end -------------------------------------------------------------------------------------
    def live(self, what: str) -> None:
        """``ConfigError`` if the session is closed: its ports' FMI functions point into freed instances
        (calling them crashes the process)."""
        if not self.instances:
            raise ConfigError(f"{what}: the session is closed (its FMU instances are terminated and freed)")

    def result(self, steps: int, summary: Summary | None = None) -> Result:
        """The rows recorded, ``steps`` completed steps, how the run ended, the logs and ``summary``."""
        logs = self.logs or {n: list(i.log) for n, i in self.instances.items()}
        return Result(self.recorder.table(), steps, self.failure, logs, self.stopped_by, summary)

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

