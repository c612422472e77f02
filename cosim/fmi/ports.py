"""One FMU instance in the master's loop: its fmi2 get/set functions, value references and preallocated
ctypes buffers, per FMI 2.0 base type.

The four base types of the FMI 2.0 C API are the *kinds* of :data:`KINDS`; an Enumeration variable is
read and written as an Integer (``fmi2GetInteger``/``fmi2SetInteger``, FMI 2.0 section 2.1.7). Per kind
a port holds

* its **inputs** (set with one ``fmi2Set<kind>`` call before each step), fed by *copies* from source
  buffers: another port's outputs, or the input table's current row;
* its **exchanged outputs** (read with one ``fmi2Get<kind>`` call after each step): the outputs that
  feed a connection, followed by the other recorded variables of that kind when the kind is exchanged
  anyway (one call reads both);
* its **recorded-only** variables of kinds it does not exchange, read only when a row is recorded.

When a port's Real inputs are consecutive Real outputs of one source port, ``fmi2SetReal`` reads them
straight from the source's buffer (no copy): the plant <- controller torque, for instance.
"""
from __future__ import annotations

import ctypes
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from typing import Any

from fmpy.fmi2 import fmi2Boolean, fmi2Integer, fmi2Real, fmi2String

from .fmu import Instance


@dataclass(frozen=True)
class Kind:
    """An FMI 2.0 base type as the C API sees it: its C type, its get/set functions and the numpy dtype
    of its recorded column (``None``: Python objects, the strings)."""

    name: str
    ctype: Any  # a ctypes type (multiplied into an array type)
    dtype: str | None


REAL = Kind("Real", fmi2Real, "f8")
INTEGER = Kind("Integer", fmi2Integer, "i4")
BOOLEAN = Kind("Boolean", fmi2Boolean, "i4")
STRING = Kind("String", fmi2String, None)
KINDS = (REAL, INTEGER, BOOLEAN, STRING)
#: The kind of each FMI 2.0 variable type (``ScalarVariable.type`` in fmpy).
KIND_OF = {"Real": REAL, "Integer": INTEGER, "Enumeration": INTEGER, "Boolean": BOOLEAN, "String": STRING}
#: The dtype of a recorded column, by variable type.
COLUMN_DTYPE = {"Real": "f8", "Integer": "i4", "Enumeration": "i4", "Boolean": "?", "String": "O"}


class Buffer:
    """Value references and values of some variables of one kind, and the fmi2 call that reads or
    writes them all (its constant arguments bound: ``functools.partial`` is C)."""

    def __init__(self, inst: Instance, kind: Kind, names: list[str], direction: str) -> None:
        self.kind, self.names, self.n = kind, names, len(names)
        self.call = f"fmi2{direction}{kind.name}"
        self.vr = (ctypes.c_uint * self.n)(*[inst.vr(n) for n in names])  # fmi2ValueReference
        self.values = (kind.ctype * self.n)()
        self.pointer = self.values  # what the call reads or writes (a source's buffer: no copy)
        self.function = inst.slave._functions[self.call]
        self.bind(inst.slave.component)

    def bind(self, component: object) -> None:
        self.run = partial(self.function, component, self.vr, self.n, self.pointer)
        if self.kind is STRING and self.call == "fmi2GetString":
            self.run = partial(_get_strings, self.run, self.values)

    def index(self, name: str) -> int:
        return self.names.index(name)


class Port:
    """One FMU instance: its buffers per kind, the copies that fill its inputs and its step call."""

    def __init__(self, inst: Instance, inputs: dict[Kind, list[str]], exchanged: dict[Kind, list[str]],
                 recorded: dict[Kind, list[str]]) -> None:
        self.inst, self.name, self.component = inst, inst.name, inst.slave.component
        self.do_step = partial(inst.slave._functions["fmi2DoStep"], self.component)
        self.get_boolean_status = inst.slave._functions["fmi2GetBooleanStatus"]
        self.get_real_status = inst.slave._functions["fmi2GetRealStatus"]
        self.inputs = {k: Buffer(inst, k, n, "Set") for k, n in inputs.items() if n}
        self.outputs = {k: Buffer(inst, k, n, "Get") for k, n in exchanged.items() if n}
        self.recorded = {k: Buffer(inst, k, n, "Get") for k, n in recorded.items() if n}
        self.copies: list[tuple[ctypes.Array[Any], int, ctypes.Array[Any], int]] = []  # (dst, j, src, i)
        self._bound()

    def output(self, kind: Kind, name: str) -> tuple[ctypes.Array[Any], int]:
        """The buffer and index of an exchanged output."""
        buffer = self.outputs[kind]
        return buffer.values, buffer.index(name)

    def connect(self, sources: dict[Kind, list[tuple[ctypes.Array[Any], int]]]) -> None:
        """Fill each input from ``(source values, index)``, in the order of the inputs of its kind. Real
        inputs that are consecutive values of one source buffer are read from it in place."""
        for kind, feed in sources.items():
            buffer = self.inputs[kind]
            first, start = feed[0]
            if (kind is REAL and first._type_ is fmi2Real
                    and all(src is first and i == start + j for j, (src, i) in enumerate(feed))):
                buffer.pointer = ctypes.cast(ctypes.byref(first, start * ctypes.sizeof(fmi2Real)),
                                             ctypes.POINTER(fmi2Real))
                buffer.bind(self.component)
            else:
                self.copies += [(buffer.values, j, src, i) for j, (src, i) in enumerate(feed)]
        self._bound()

    def _bound(self) -> None:
        """``sets`` and ``gets``: the ``(call name, bound call)`` of each input and exchanged-output buffer."""
        self.sets = tuple((b.call, b.run) for b in self.inputs.values())
        self.gets = tuple((b.call, b.run) for b in self.outputs.values())

    def terminated(self) -> tuple[bool, float | None]:
        """After a discarded step: whether the FMU asks to end the simulation
        (``fmi2GetBooleanStatus(fmi2Terminated)``) and its ``fmi2LastSuccessfulTime`` (``None`` if it
        does not answer): FMI 2.0 section 4.2.3."""
        flag, last = fmi2Boolean(), ctypes.c_double()
        if self.get_boolean_status(self.component, 3, ctypes.byref(flag)) != 0 or not flag.value:
            return False, None
        answered = self.get_real_status(self.component, 2, ctypes.byref(last)) == 0
        return True, (last.value if answered else None)


def _get_strings(get: Callable[[], int], values: ctypes.Array[Any]) -> int:
    """``fmi2GetString``, then the strings copied into Python-owned bytes: the FMU's pointers are valid
    only until its next call (FMI 2.0 section 2.1.7), and with Jacobi an FMU's ``fmi2SetString`` came
    before its output was copied on, so a string passed on the new value without the lag."""
    status = get()
    values[:] = [b"" if v is None else v for v in values]  # reading a c_char_p copies the text
    return status

