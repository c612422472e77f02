"""The co-simulation master: a fixed-step loop over any list of FMUs joined by named connections.

One readable loop in the manner of fmpy's ``simulation.py``, on fmpy's low-level ``FMU2Slave``:
fmpy loads, instantiates and initializes; the loop itself calls the fmi2 functions directly with
value references batched per FMU and preallocated ctypes buffers (one ``fmi2SetReal``, one
``fmi2DoStep`` and one ``fmi2GetReal`` per FMU and step).

Ordering, at the communication point ``t_k``:

* ``gauss-seidel`` (default): the FMUs step one after the other in the order given; before its step
  each FMU's inputs are set from the latest outputs, which for FMUs already stepped are those at
  ``t_k+1``. With the order ``[plant, controller]`` the controller's step sees the plant's new angle,
  so the torque the plant uses over ``[t_k, t_k+1]`` was computed from the angle at ``t_k``;
* ``jacobi``: every FMU's inputs are set from the outputs read after the previous step, then every
  FMU steps (libcosim's fixed-step algorithm): outputs with direct feedthrough lag one step.

At the start, after initialization, Gauss-Seidel propagates the outputs through the connections in
order until they are consistent (a feedthrough chain of length ``n`` needs ``n`` passes); Jacobi
transfers them once.
"""
from __future__ import annotations

import base64
import ctypes
import json
import math
from dataclasses import dataclass, field
from enum import Enum
from typing import Callable, Iterable

import numpy as np
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import fmi2Boolean, fmi2Real, fmi2ValueReference

from .fmu import FmuError, FmuFile, Instance

STATUS = ("ok", "warning", "discard", "error", "fatal", "pending")


class Algorithm(str, Enum):
    GAUSS_SEIDEL = "gauss-seidel"
    JACOBI = "jacobi"


class CosimError(Exception):
    """A failed FMI call during a run: names the FMU instance, the call and the simulation time."""


@dataclass(frozen=True)
class Component:
    """An FMU instance of the system: its name and its (shared) loaded FMU file."""

    name: str
    fmu: FmuFile


@dataclass
class Result:
    """Recorded values (structured array: ``time`` and one field per ``instance.variable``), the
    number of completed steps, and the error that stopped the run, if any."""

    data: np.ndarray
    steps: int
    error: str | None = None
    logs: dict[str, list] = field(default_factory=dict)

    @property
    def completed(self) -> bool:
        return self.error is None


def _split(path: str) -> tuple[str, str]:
    instance, sep, variable = path.partition(".")
    if not sep or not instance or not variable:
        raise FmuError(f"{path!r} is not of the form instance.variable")
    return instance, variable


class _Port:
    """Batched value references and preallocated buffers of one FMU instance."""

    def __init__(self, inst: Instance, inputs: list[str], real_outputs: list[str], bool_outputs: list[str]):
        self.inst = inst
        s = inst.slave
        self.component = s.component
        self.do_step = s._functions["fmi2DoStep"]
        self.set_real = s._functions["fmi2SetReal"]
        self.get_real = s._functions["fmi2GetReal"]
        self.get_boolean = s._functions["fmi2GetBoolean"]
        self.n_in, self.n_out, self.n_bool = len(inputs), len(real_outputs), len(bool_outputs)
        self.vr_in = (fmi2ValueReference * self.n_in)(*[inst.vr(n) for n in inputs])
        self.val_in = (fmi2Real * self.n_in)()
        self.vr_out = (fmi2ValueReference * self.n_out)(*[inst.vr(n) for n in real_outputs])
        self.val_out = (fmi2Real * self.n_out)()
        self.vr_bool = (fmi2ValueReference * self.n_bool)(*[inst.vr(n) for n in bool_outputs])
        self.val_bool = (fmi2Boolean * self.n_bool)()
        self.name = inst.name
        self.out_index = {name: j for j, name in enumerate(real_outputs)}
        self.sources: list[tuple[ctypes.Array, int]] = []  # (source output buffer, index) per input

    def set_inputs(self) -> None:
        if self.n_in:
            val = self.val_in
            for j, (buffer, index) in enumerate(self.sources):
                val[j] = buffer[index]
            _check(self.set_real(self.component, self.vr_in, self.n_in, val))

    def get_outputs(self) -> None:
        if self.n_out:
            _check(self.get_real(self.component, self.vr_out, self.n_out, self.val_out))


class Master:
    """Fixed-step co-simulation of ``components`` joined by ``connections`` (``"a.y" -> "b.u"``)."""

    def __init__(self, components: Iterable[Component], connections: Iterable[tuple[str, str]],
                 step: float, algorithm: Algorithm | str = Algorithm.GAUSS_SEIDEL,
                 start_values: dict[str, float | int | bool] | None = None,
                 record: Iterable[str] = (), record_every: int = 1) -> None:
        self.components = list(components)
        self.by_name = {c.name: c for c in self.components}
        if len(self.by_name) != len(self.components):
            raise FmuError("component names must be unique")
        if not (math.isfinite(step) and step > 0.0):
            raise FmuError(f"communication step = {step!r} is out of range (must be a finite number > 0)")
        if not (isinstance(record_every, int) and record_every >= 1):
            raise FmuError(f"record_every = {record_every!r} is out of range (must be an integer >= 1)")
        self.step, self.record_every = step, record_every
        self.algorithm = Algorithm(algorithm)
        self.connections = [(self._variable(src, "output"), self._variable(dst, "input"))
                            for src, dst in connections]
        targets = [dst for _, dst in self.connections]
        if len(set(targets)) != len(targets):
            raise FmuError("an input is connected more than once")
        for (si, sv), (di, dv) in self.connections:
            stype, dtype = self._type(si, sv), self._type(di, dv)
            if stype != "Real" or dtype != "Real":
                raise FmuError(f"connection {si}.{sv} -> {di}.{dv}: only Real connections are supported "
                               f"(got {stype} -> {dtype})")
        self.start_values = {self._variable(k, None): v for k, v in (start_values or {}).items()}
        self.record = [self._variable(r, "output") for r in record]

    # -- checks before any simulation ------------------------------------------------------------------
    def _variable(self, path: str, causality: str | None) -> tuple[str, str]:
        instance, variable = _split(path)
        if instance not in self.by_name:
            raise FmuError(f"{path!r}: no component {instance!r} (known: {', '.join(self.by_name)})")
        var = self.by_name[instance].fmu.variable(variable)
        if causality == "output" and var.causality != "output":
            raise FmuError(f"{path!r} is not an output (causality {var.causality!r})")
        if causality == "input" and var.causality != "input":
            raise FmuError(f"{path!r} is not an input (causality {var.causality!r})")
        if causality is None and var.causality not in ("parameter", "input"):
            raise FmuError(f"{path!r} cannot be set: causality {var.causality!r} (parameters and inputs can)")
        return instance, variable

    def _type(self, instance: str, variable: str) -> str:
        return self.by_name[instance].fmu.variable(variable).type

    # -- the run ---------------------------------------------------------------------------------------
    def run(self, stop_time: float, start_time: float = 0.0,
            progress: Callable[[int], None] | None = None) -> Result:
        """Simulate ``[start_time, stop_time]``; ``progress(n)`` is told every ~1 % of the steps.

        A failed FMI call during the steps ends the run with ``Result.error`` set and the rows
        recorded so far; a refused start value or initialization raises ``CosimError``."""
        session = self.start(stop_time, start_time)
        try:
            session.advance(session.total_steps, progress)
        finally:
            session.close()
        return session.result()

    def start(self, stop_time: float, start_time: float = 0.0) -> "Session":
        """Instantiate and initialize every FMU: a :class:`Session` to step, save and restore."""
        return Session(self, start_time, stop_time)

    def _initialize(self, instances: dict[str, Instance], start_time: float, stop_time: float) -> None:
        """setupExperiment, enterInitializationMode, start values, exitInitializationMode; a refused
        value or initialization raises ``CosimError`` (nothing has been simulated yet)."""
        for name, inst in instances.items():
            inst.slave.setupExperiment(startTime=start_time, stopTime=stop_time)
            inst.slave.enterInitializationMode()
        for (instance, variable), value in self.start_values.items():
            inst, vtype = instances[instance], self._type(instance, variable)
            setter = {"Real": inst.slave.setReal, "Integer": inst.slave.setInteger,
                      "Boolean": inst.slave.setBoolean}[vtype]
            try:
                setter([inst.vr(variable)], [_as(vtype, instance, variable, value)])
            except FMICallException as exc:
                raise CosimError(f"{instance}: setting {variable} = {value!r} failed at t = {start_time:.9g} s "
                                 f"(status {STATUS[exc.status]}); log: {inst.last_message()}") from None
        for name, inst in instances.items():
            try:
                inst.slave.exitInitializationMode()
            except FMICallException as exc:
                raise CosimError(f"{name}: fmi2ExitInitializationMode failed at t = {start_time:.9g} s "
                                 f"(status {STATUS[exc.status]}); log: {inst.last_message()}") from None

    def _ports(self, instances, real_fields, bool_fields) -> dict[str, _Port]:
        """One port per instance: its connected inputs, and the Real outputs that are connected or
        recorded, each input pointing at its source's output buffer."""
        inputs = {c.name: [] for c in self.components}
        outputs = {c.name: [] for c in self.components}
        for (si, sv), (di, dv) in self.connections:
            inputs[di].append((si, sv, dv))
            if sv not in outputs[si]:
                outputs[si].append(sv)
        for i, v in real_fields:
            if v not in outputs[i]:
                outputs[i].append(v)
        ports = {name: _Port(instances[name], [dv for _, _, dv in inputs[name]], outputs[name],
                             [v for i, v in bool_fields if i == name]) for name in instances}
        for name, port in ports.items():
            port.sources = [(ports[si].val_out, ports[si].out_index[sv]) for si, sv, _ in inputs[name]]
        return ports

    def _exchange_initial(self, order: list[_Port]) -> None:
        for port in order:
            port.get_outputs()
        gauss_seidel = self.algorithm is Algorithm.GAUSS_SEIDEL
        for _ in range(len(order) if gauss_seidel else 1):
            for port in order:
                port.set_inputs()
                if gauss_seidel:
                    port.get_outputs()

    @staticmethod
    def _recorder(ports, real_fields, bool_fields, data):
        real_sources = [(ports[i].val_out, ports[i].out_index[v]) for i, v in real_fields]
        bool_ports = [ports[c] for c in dict.fromkeys(i for i, _ in bool_fields)]
        columns = [data[name] for name in data.dtype.names[1:]]
        time_column = data["time"]

        def record(row: int, t: float) -> None:
            time_column[row] = t
            for column, (buffer, index) in zip(columns, real_sources):
                column[row] = buffer[index]
            j = len(real_sources)
            for port in bool_ports:
                _check(port.get_boolean(port.component, port.vr_bool, port.n_bool, port.val_bool))
                for b in range(port.n_bool):
                    columns[j][row] = bool(port.val_bool[b])
                    j += 1

        return record


@dataclass
class Snapshot:
    """Saved FMU states of every instance, and the master's own state at that step."""

    step: int
    rows: int
    states: dict[str, object]
    outputs: dict[str, list[float]]


class Session:
    """A running co-simulation: ``advance`` steps, ``save``/``restore`` roll every FMU back together."""

    def __init__(self, master: Master, start_time: float, stop_time: float) -> None:
        self.master, self.start_time = master, start_time
        self.total_steps = round((stop_time - start_time) / master.step)
        if self.total_steps < 1:
            raise FmuError(f"stop time {stop_time!r} gives no step of {master.step!r} s from {start_time!r}")
        real_fields = [(i, v) for i, v in master.record if master._type(i, v) == "Real"]
        bool_fields = [(i, v) for i, v in master.record if master._type(i, v) == "Boolean"]
        dtype = [("time", "f8")] + [(f"{i}.{v}", "f8") for i, v in real_fields] + [
            (f"{i}.{v}", "?") for i, v in bool_fields]
        self.data = np.zeros(self.total_steps // master.record_every + 1, dtype=dtype)
        self.instances: dict[str, Instance] = {}
        self.logs: dict[str, list] = {}
        self.k, self.rows, self.error = 0, 0, None
        self._where, self._call = "", "fmi2Instantiate"
        try:
            for c in master.components:
                self._where = c.name
                self.instances[c.name] = c.fmu.instantiate(c.name)
            master._initialize(self.instances, start_time, stop_time)
            ports = master._ports(self.instances, real_fields, bool_fields)
            self.order = [ports[c.name] for c in master.components]
            self._call = "fmi2GetReal"
            master._exchange_initial(self.order)
            self._record = master._recorder(ports, real_fields, bool_fields, self.data)
            self._record(0, start_time)
            self.rows = 1
        except (FMICallException, _StatusError) as exc:
            self.close()
            raise CosimError(self._describe(exc)) from None
        except BaseException:
            self.close()
            raise

    @property
    def time(self) -> float:
        return self.start_time + self.k * self.master.step

    def advance(self, n: int, progress: Callable[[int], None] | None = None) -> bool:
        """Take up to ``n`` steps (not past the stop time); False if an FMU call failed (``error``)."""
        if self.error is not None:
            return False
        master, order, h = self.master, self.order, self.master.step
        every, start = master.record_every, self.start_time
        last = min(self.total_steps, self.k + n)
        report_every = max(1, self.total_steps // 100)
        gauss_seidel = master.algorithm is Algorithm.GAUSS_SEIDEL
        k = self.k
        try:
            while k < last:
                t = start + k * h
                if gauss_seidel:
                    for port in order:
                        self._where = port.name
                        self._call = "fmi2SetReal"
                        port.set_inputs()
                        self._call = "fmi2DoStep"
                        _check(port.do_step(port.component, t, h, 1))
                        self._call = "fmi2GetReal"
                        port.get_outputs()
                else:
                    self._call = "fmi2SetReal"
                    for port in order:
                        self._where = port.name
                        port.set_inputs()
                    self._call = "fmi2DoStep"
                    for port in order:
                        self._where = port.name
                        _check(port.do_step(port.component, t, h, 1))
                    self._call = "fmi2GetReal"
                    for port in order:
                        self._where = port.name
                        port.get_outputs()
                k += 1
                self.k = k
                if k % every == 0:
                    self._call = "fmi2GetBoolean"
                    self._record(self.rows, start + k * h)
                    self.rows += 1
                if progress is not None and k % report_every == 0:
                    progress(report_every)
        except (FMICallException, _StatusError) as exc:
            self.error = self._describe(exc)
            return False
        return True

    def _describe(self, exc: Exception) -> str:
        failing = self.instances.get(self._where)
        detail = f"; log: {failing.last_message()}" if failing is not None and failing.log else ""
        status = getattr(exc, "status", None)
        status_text = STATUS[status] if isinstance(status, int) and 0 <= status < len(STATUS) else status
        return f"{self._where}: {self._call} failed at t = {self.time:.9g} s (status {status_text}){detail}"

    def save(self) -> Snapshot:
        """The FMU state of every instance (fmi2GetFMUstate) and the master's buffers."""
        return Snapshot(self.k, self.rows, {p.name: p.inst.slave.getFMUstate() for p in self.order},
                        {p.name: list(p.val_out) for p in self.order})

    def restore(self, snapshot: Snapshot) -> None:
        """Roll every FMU and the recorded rows back to ``snapshot`` (fmi2SetFMUstate)."""
        for port in self.order:
            port.inst.slave.setFMUstate(snapshot.states[port.name])
            port.val_out[:] = snapshot.outputs[port.name]
        self.k, self.rows, self.error = snapshot.step, snapshot.rows, None

    def free(self, snapshot: Snapshot) -> None:
        for port in self.order:
            port.inst.slave.freeFMUstate(snapshot.states[port.name])

    def serialize(self, snapshot: Snapshot) -> bytes:
        """``snapshot`` as bytes (fmi2SerializeFMUstate per FMU), to restore in another session."""
        return json.dumps({
            "step": snapshot.step, "outputs": snapshot.outputs,
            "states": {p.name: base64.b64encode(bytes(p.inst.slave.serializeFMUstate(snapshot.states[p.name])))
                       .decode("ascii") for p in self.order},
        }).encode("utf-8")

    def deserialize(self, data: bytes) -> Snapshot:
        """A snapshot of this session's FMUs from :meth:`serialize`'s bytes (any session of the same
        system); restoring it continues the saved run. Recorded rows restart after the current ones."""
        saved = json.loads(data.decode("utf-8"))
        states = {p.name: p.inst.slave.deSerializeFMUstate(base64.b64decode(saved["states"][p.name]))
                  for p in self.order}
        return Snapshot(saved["step"], self.rows, states, saved["outputs"])

    def result(self) -> Result:
        return Result(self.data[:self.rows].copy(), self.k, self.error, self.logs)

    def close(self) -> None:
        """Terminate and free every instance (once); the logs are kept."""
        self.logs = {name: list(inst.log) for name, inst in self.instances.items()}
        for inst in self.instances.values():
            _terminate_and_free(inst)
        self.instances = {}


class _StatusError(Exception):
    """A raw fmi2 call in the loop returned a status above fmi2Warning."""

    def __init__(self, status: int) -> None:
        super().__init__(status)
        self.status = status


def _check(status: int) -> None:
    if status > 1:
        raise _StatusError(status)


def _as(vtype: str, instance: str, variable: str, value):
    try:
        if vtype == "Real":
            return float(value)
        if vtype == "Integer":
            if isinstance(value, float) and not value.is_integer():
                raise ValueError
            return int(value)
        if isinstance(value, str):
            if value.lower() in ("true", "1"):
                return True
            if value.lower() in ("false", "0"):
                return False
            raise ValueError
        return bool(value)
    except (TypeError, ValueError):
        raise FmuError(f"{instance}.{variable} = {value!r} is not a valid {vtype}") from None


def _terminate_and_free(inst: Instance) -> None:
    try:
        inst.slave.terminate()
    except FMICallException:
        pass  # the instance is freed regardless; the error that stopped the run was reported
    inst.free()
