"""The co-simulation master: a fixed-step loop over any list of FMUs joined by named connections.

The communication points are those of :class:`.grid.Grid`: ``t_k = t0 + k*h``, the last one exactly
the stop time (a shorter last step when ``h`` does not divide the run), which is always recorded.

One readable loop in the manner of fmpy's ``simulation.py``, on fmpy's low-level ``FMU2Slave``:
fmpy loads, instantiates and initializes; the loop itself calls the fmi2 functions directly with
value references batched per FMU and preallocated ctypes buffers: one ``fmi2SetReal``, one
``fmi2DoStep`` and one ``fmi2GetReal`` per FMU and step. An input whose sources are consecutive
outputs of one FMU is passed to ``fmi2SetReal`` as a pointer into that FMU's output buffer (no copy).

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

import ctypes
import math
from dataclasses import dataclass, field
from enum import Enum
from functools import partial
from typing import Callable, Iterable

import numpy as np
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import fmi2Boolean, fmi2Real, fmi2ValueReference

from ..model import checks

from . import saved_state
from .fmu import FmuError, FmuFile, Instance
from .grid import Grid

STATUS = ("ok", "warning", "discard", "error", "fatal", "pending")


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
        for (instance, variable), value in self.start_values.items():
            _as(self._type(instance, variable), instance, variable, value)
        self.record = [self._variable(r, "output") for r in record]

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

    def start(self, stop_time: float, start_time: float = 0.0,
              reuse: dict[str, Instance] | None = None) -> "Session":
        """Instantiate (or, with ``reuse``, reset) and initialize every FMU: a :class:`Session`."""
        return Session(self, start_time, stop_time, reuse)


class _Port:
    """One FMU instance in the loop: its fmi2 functions, value references and buffers."""

    def __init__(self, inst: Instance, inputs: list[str], real_outputs: list[str], bool_outputs: list[str]):
        s = inst.slave
        self.inst, self.name, self.component = inst, inst.name, s.component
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
        self.out_index = {name: j for j, name in enumerate(real_outputs)}
        self.copies: list[tuple[int, ctypes.Array, int]] = []  # (input j, source buffer, index)
        self.in_pointer = self.val_in  # what fmi2SetReal reads: val_in, or a source's buffer (no copy)

    def connect(self, sources: list[tuple["_Port", int]]) -> None:
        """Inputs from ``(source port, output index)``; consecutive outputs of one port are not copied."""
        if not sources:
            return
        first_port, first = sources[0]
        if all(p is first_port and i == first + j for j, (p, i) in enumerate(sources)):
            self.in_pointer = ctypes.cast(ctypes.byref(first_port.val_out, first * ctypes.sizeof(fmi2Real)),
                                          ctypes.POINTER(fmi2Real))
        else:
            self.copies = [(j, p.val_out, i) for j, (p, i) in enumerate(sources)]

    def set_inputs(self) -> int:
        for j, buffer, index in self.copies:
            self.val_in[j] = buffer[index]
        return self.set_real(self.component, self.vr_in, self.n_in, self.in_pointer) if self.n_in else 0

    def get_outputs(self) -> int:
        return self.get_real(self.component, self.vr_out, self.n_out, self.val_out) if self.n_out else 0


@dataclass
class Snapshot:
    """Saved FMU states of every instance, and the master's own state at that step."""

    step: int
    rows: int
    states: dict[str, object]
    outputs: dict[str, list[float]]


class _Failure(Exception):
    """A failed FMI call: the instance, the call and the status it returned."""

    def __init__(self, inst: Instance, call: str, status: int) -> None:
        super().__init__(inst.name, call, status)
        self.inst, self.call, self.status = inst, call, status


def _fmi(inst: Instance, call: str, method: Callable, *args):
    """``method(*args)``, an fmpy call of ``inst`` named ``call``; its ``FMICallException`` as :class:`_Failure`
    (fmpy raises it for every status above fmi2Warning)."""
    try:
        return method(*args)
    except FMICallException as exc:
        raise _Failure(inst, call, exc.status) from None


class Session:
    """A running co-simulation: ``advance`` steps, ``save``/``restore`` roll every FMU back together."""

    def __init__(self, master: Master, start_time: float, stop_time: float,
                 reuse: dict[str, Instance] | None = None) -> None:
        self.master, self.start_time, self.h = master, start_time, master.step
        try:
            self.grid = Grid.of(start_time, stop_time, master.step)
        except ValueError as exc:
            raise FmuError(str(exc)) from None
        self.total_steps = self.grid.n
        self.k, self.rows, self.error = 0, 0, None
        self.logs: dict[str, list] = {}
        self._owned = reuse is None
        self.instances: dict[str, Instance] = {}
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
        except BaseException:
            self.close()
            raise

    # -- set-up ------------------------------------------------------------------------------------
    def _initialize(self, stop_time: float) -> None:
        """setupExperiment, enterInitializationMode, start values, exitInitializationMode."""
        m, t0 = self.master, self.start_time
        for inst in self.instances.values():
            _fmi(inst, "fmi2SetupExperiment", inst.slave.setupExperiment, None, t0, stop_time)
            _fmi(inst, "fmi2EnterInitializationMode", inst.slave.enterInitializationMode)
        for (instance, variable), value in m.start_values.items():
            inst, vtype = self.instances[instance], m._type(instance, variable)
            setter = {"Real": inst.slave.setReal, "Integer": inst.slave.setInteger,
                      "Boolean": inst.slave.setBoolean}[vtype]
            try:
                setter([inst.vr(variable)], [_as(vtype, instance, variable, value)])
            except FMICallException as exc:
                raise CosimError(f"{instance}: setting {variable} = {value!r} failed at t = {t0:.9g} s "
                                 f"(status {STATUS[exc.status]}); log: {inst.last_message()}") from None
        for name, inst in self.instances.items():
            try:
                inst.slave.exitInitializationMode()
            except FMICallException as exc:
                raise CosimError(f"{name}: fmi2ExitInitializationMode failed at t = {t0:.9g} s "
                                 f"(status {STATUS[exc.status]}); log: {inst.last_message()}") from None

    def _build_ports(self) -> None:
        m = self.master
        real_fields = [(i, v) for i, v in m.record if m._type(i, v) == "Real"]
        bool_fields = [(i, v) for i, v in m.record if m._type(i, v) == "Boolean"]
        inputs = {c.name: [] for c in m.components}
        outputs = {c.name: [] for c in m.components}
        for (si, sv), (di, dv) in m.connections:
            inputs[di].append((si, sv, dv))
            if sv not in outputs[si]:
                outputs[si].append(sv)
        for i, v in real_fields:
            if v not in outputs[i]:
                outputs[i].append(v)
        ports = {c.name: _Port(self.instances[c.name], [dv for _, _, dv in inputs[c.name]], outputs[c.name],
                               [v for i, v in bool_fields if i == c.name]) for c in m.components}
        for name, port in ports.items():
            port.connect([(ports[si], ports[si].out_index[sv]) for si, sv, _ in inputs[name]])
        self.order = [ports[c.name] for c in m.components]
        # recorded rows: raw copies of the ports' buffers, assembled into the structured array at the end;
        # every record_every-th step and the last one (at the stop time)
        rows = -(-self.total_steps // m.record_every) + 1
        self._row_steps = np.zeros(rows, dtype=np.int64)  # the step of each recorded row
        self._raw = {p.name: np.zeros((rows, max(p.n_out, 1))) for p in self.order}
        self._raw_bool = {p.name: np.zeros((rows, max(p.n_bool, 1)), dtype=np.int32) for p in self.order}
        self._fields = ([(f"{i}.{v}", "f8", i, ports[i].out_index[v]) for i, v in real_fields]
                        + [(f"{i}.{v}", "?", i, [b for b in ports[i].vr_bool].index(self.instances[i].vr(v)))
                           for i, v in bool_fields])
        recorded = {i for i, _ in real_fields}
        self._recorded_ports = [(p, self._raw[p.name].ctypes.data, self._raw[p.name].strides[0])
                                for p in self.order if p.name in recorded]
        self._bool_ports = [(p, self._raw_bool[p.name].ctypes.data, self._raw_bool[p.name].strides[0])
                            for p in self.order if p.n_bool]

    def _exchange_initial(self) -> None:
        gauss_seidel = self.master.algorithm is Algorithm.GAUSS_SEIDEL
        for port in self.order:
            _ok(port, "fmi2GetReal", port.get_outputs())
        for _ in range(len(self.order) if gauss_seidel else 1):
            for port in self.order:
                _ok(port, "fmi2SetReal", port.set_inputs())
                if gauss_seidel:
                    _ok(port, "fmi2GetReal", port.get_outputs())

    def _record(self, row: int) -> None:
        for port, address, stride in self._recorded_ports:
            ctypes.memmove(address + row * stride, port.val_out, stride)
        for port, address, stride in self._bool_ports:
            _ok(port, "fmi2GetBoolean", port.get_boolean(port.component, port.vr_bool, port.n_bool, port.val_bool))
            ctypes.memmove(address + row * stride, port.val_bool, stride)

    # -- stepping ------------------------------------------------------------------------------------
    @property
    def time(self) -> float:
        return self.grid.time(self.k)

    def advance(self, n: int, progress: Callable[[int], None] | None = None) -> bool:
        """Take up to ``n`` steps (not past the stop time); False if an FMU call failed (``error``)."""
        self._live("advance")
        if self.error is not None:
            return False
        # per port, the three calls with their constant arguments bound (functools.partial is C)
        plan = [(p, p.copies, p.val_in,
                 partial(p.set_real, p.component, p.vr_in, p.n_in, p.in_pointer) if p.n_in else None,
                 partial(p.do_step, p.component),
                 partial(p.get_real, p.component, p.vr_out, p.n_out, p.val_out) if p.n_out else None)
                for p in self.order]
        start, h, every = self.start_time, self.h, self.master.record_every
        final, last_h = self.total_steps, self.grid.last
        before_last = final - 1
        record = self._record if self._recorded_ports or self._bool_ports else None
        report_every = max(1, self.total_steps // 100) if progress is not None else 0
        gauss_seidel = self.master.algorithm is Algorithm.GAUSS_SEIDEL
        k, last, rows, row_steps = self.k, min(self.total_steps, self.k + n), self.rows, self._row_steps
        try:
            while k < last:
                t, hk = start + k * h, (h if k < before_last else last_h)  # grid.time(k), grid.size(k)
                if gauss_seidel:
                    for port, copies, val_in, set_in, step, get_out in plan:
                        for j, buffer, index in copies:
                            val_in[j] = buffer[index]
                        if set_in is not None and (status := set_in()) > 1:
                            raise _Failure(port.inst, "fmi2SetReal", status)
                        if (status := step(t, hk, 1)) > 1:
                            raise _Failure(port.inst, "fmi2DoStep", status)
                        if get_out is not None and (status := get_out()) > 1:
                            raise _Failure(port.inst, "fmi2GetReal", status)
                else:
                    for port, copies, val_in, set_in, step, get_out in plan:
                        for j, buffer, index in copies:
                            val_in[j] = buffer[index]
                        if set_in is not None and (status := set_in()) > 1:
                            raise _Failure(port.inst, "fmi2SetReal", status)
                    for port, copies, val_in, set_in, step, get_out in plan:
                        if (status := step(t, hk, 1)) > 1:
                            raise _Failure(port.inst, "fmi2DoStep", status)
                    for port, copies, val_in, set_in, step, get_out in plan:
                        if get_out is not None and (status := get_out()) > 1:
                            raise _Failure(port.inst, "fmi2GetReal", status)
                k += 1
                if k % every == 0 or k == final:
                    row_steps[rows] = k
                    if record is not None:
                        record(rows)
                    rows += 1
                if report_every and k % report_every == 0:
                    progress(report_every)
        except _Failure as exc:
            self.error = self._describe(exc, start + k * h)
            return False
        finally:
            self.k, self.rows = k, rows
        return True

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
        return Snapshot(self.k, self.rows, self._take_states(), {p.name: list(p.val_out) for p in self.order})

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
            port.val_out[:] = snapshot.outputs[port.name]
        self.k, self.rows, self.error = snapshot.step, snapshot.rows, None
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

    def _set_back(self, ports: list[_Port], current: dict[str, object]) -> str:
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

    def _check_matches(self, saved: saved_state.SavedState) -> None:
        """``ValueError`` unless ``saved`` has this session's components, output counts, step size and
        the time of its step on this run's grid."""
        names = sorted(p.name for p in self.order)
        for field_name, got in (("outputs", saved.outputs), ("states", saved.blobs)):
            if sorted(got) != names:
                raise ValueError(f"{field_name} has the components {sorted(got)} (this session has {names})")
        for port in self.order:
            if len(saved.outputs[port.name]) != port.n_out:
                raise ValueError(f"outputs[{port.name!r}] has {len(saved.outputs[port.name])} values "
                                 f"(this session exchanges {port.n_out})")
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
        data = np.zeros(rows, dtype=[("time", "f8")] + [(name, kind) for name, kind, _, _ in self._fields])
        steps = self._row_steps[:rows]
        data["time"] = np.where(steps == self.total_steps, self.grid.stop, self.start_time + steps * self.h)
        for name, kind, instance, index in self._fields:
            raw = self._raw[instance] if kind == "f8" else self._raw_bool[instance]
            data[name] = raw[:rows, index]
        return Result(data, self.k, self.error, self.logs or {n: list(i.log) for n, i in self.instances.items()})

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


def _ok(port: _Port, call: str, status: int) -> None:
    if status > 1:  # above fmi2Warning
        raise _Failure(port.inst, call, status)


def _as(vtype: str, instance: str, variable: str, value):
    """``value`` as the FMI type of the variable (the checks of ``model.checks``); ``FmuError`` naming
    the variable and the value if it cannot be."""
    check = {"Real": checks.number, "Integer": checks.int32, "Boolean": checks.boolean}.get(vtype)
    if check is None:
        raise FmuError(f"{instance}.{variable}: a {vtype} variable cannot be set (only Real, Integer, Boolean)")
    try:
        return check(f"{instance}.{variable}", value)
    except ValueError as exc:
        raise FmuError(str(exc)) from None
