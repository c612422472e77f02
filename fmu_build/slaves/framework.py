"""Shared framework of our pythonfmu slaves: declarative variables with units, a complete
modelDescription (UnitDefinitions, display units, ModelStructure with dependencies and
InitialUnknowns), complete and checked FMU state, and the refusal rules for bad input.

Exceptions and pythonfmu 0.7: its binary turns a Python exception into fmi2Fatal, and on the way
(``handle_py_exception`` -> ``cleanPyObject``) drops one reference to the slave instance, to its class
and to its log queue without owning them. The second exception in an instance then frees the log
queue under the instance and the host crashes (segmentation fault, measured). Every entry point the
binary calls is therefore wrapped by :func:`_entry`, which gives those three objects back the
reference the binary will drop before it lets an exception out, and turns any exception into a
``ValueError`` with a one-line message.

A second reference bug is in the binary's ``findClass``, run by every ``fmi2Instantiate``: it takes the
entry module's globals with ``PyModule_GetDict`` (a borrowed reference), re-executes the module's
code in them and then ``Py_DECREF``s them. Each instantiation so drops one reference the binary never
owned; after a few instances the module's dict is freed and the next ``fmi2Instantiate`` crashes or
fails ("module 'fmi2CancelStep' has no attribute ...", measured). The generated entry module calls
:func:`balance_find_class` with its globals at top level, which that re-execution repeats, so every
instantiation adds the reference it takes away.

A third bug is in the binary's teardown: its static ``std::shared_ptr<PyState> pyState`` is destroyed
by the C++ exit handlers, and then the library's ``__attribute__((destructor))`` assigns ``nullptr`` to
it again, releasing the freed control block a second time (valgrind: invalid read in
``finalizePythonInterpreter`` of a block freed by ``__run_exit_handlers``). Every copy of the binary
still loaded at exit does this, so a process holding instances from many extractions aborts at exit
("corrupted double-linked list", measured in about 1 run in 10 with 40 extractions). In a Python host
the bundled code therefore registers an ``atexit`` hook that calls the binary's exported
``finalizePythonInterpreter`` while the interpreter is still alive; the handlers that run later then
find an empty pointer. (In a C host pythonfmu's own thread finalizes Python from inside that teardown,
so the hook is not registered there.)

Statuses (stock pythonfmu 0.7 cannot return fmi2Error):
* invalid parameters at ``exitInitializationMode``, a fixed parameter set after initialization, a
  corrupted or foreign FMU state: a ``ValueError`` naming the variable, the value and the limit, which
  pythonfmu reports as fmi2Fatal with the message in the log; the instance stays usable;
* a refused step (non-finite input, step size <= 0, a tunable parameter set to an invalid value,
  a step outside the stepping phase): the message is logged with status error and ``do_step``
  returns False, which is fmi2Discard; the state is unchanged.
"""
from __future__ import annotations

import atexit
import ctypes
import functools
import os
import sys
import json
import math
import operator
from dataclasses import dataclass
from typing import Any, Callable
from xml.etree.ElementTree import Element, SubElement

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Status

# Base-unit exponents (kg, m, s, rad) of every unit our FMUs use, and display units (factor).
UNITS: dict[str, dict[str, int]] = {
    "1": {},
    "s": {"s": 1},
    "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1},
    "rad/s2": {"rad": 1, "s": -2},
    "m": {"m": 1},
    "m/rad": {"m": 1, "rad": -1},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "kg.m2": {"kg": 1, "m": 2},
    "N.m/rad": {"kg": 1, "m": 2, "s": -2, "rad": -1},
    "N.m.s/rad": {"kg": 1, "m": 2, "s": -1, "rad": -1},
    "N.m.s2/rad": {"kg": 1, "m": 2, "rad": -1},
    "N.m/(rad.s)": {"kg": 1, "m": 2, "s": -3, "rad": -1},
    "rad.s/(N.m)": {"kg": -1, "m": -2, "s": 3, "rad": 1},
    "N.m/(rad3.s)": {"kg": 1, "m": 2, "s": -3, "rad": -3},
    "N.m.s/rad3": {"kg": 1, "m": 2, "s": -1, "rad": -3},
    "N.m.s3/rad3": {"kg": 1, "m": 2, "s": 1, "rad": -3},
}
DISPLAY_UNITS: dict[str, tuple[str, float]] = {"m": ("nm", 1e9), "rad": ("urad", 1e6)}

PHASES = ("instantiated", "initialization", "stepping", "terminated")

_incref = ctypes.pythonapi.Py_IncRef
_incref.argtypes = [ctypes.py_object]
_incref.restype = None


_BINARIES: set[str] = set()  # every copy of the binary an instance of this package was created from


def _remember_binary(resources: str | None, model_identifier: str) -> None:
    if resources and sys.platform.startswith("linux"):
        _BINARIES.add(os.path.join(os.path.dirname(resources), "binaries", "linux64", f"{model_identifier}.so"))


def _reset_binaries_before_exit() -> None:
    """atexit: empty each still-loaded binary's static ``pyState`` before the C++ exit handlers run."""
    for path in sorted(_BINARIES):
        try:
            library = ctypes.CDLL(path, mode=os.RTLD_NOLOAD)  # only if it is still loaded
        except OSError:
            continue
        library.finalizePythonInterpreter()


if sys.platform.startswith("linux") and sys.orig_argv:  # a Python host (a C host has no argv here)
    atexit.register(_reset_binaries_before_exit)


def balance_find_class(module_globals: dict) -> None:
    """Give the entry module's globals the reference pythonfmu's ``findClass`` drops (see above)."""
    _incref(module_globals)


def _balanced(slave, exc: Exception) -> ValueError:
    """Give back the references the binary's exception handler will drop, and the exception to raise:
    a ``ValueError`` with a one-line message."""
    for obj in (slave, type(slave), slave.log_queue):  # what cleanPyObject() will Py_XDECREF
        _incref(obj)
    return exc if isinstance(exc, ValueError) else ValueError(f"{type(exc).__name__}: {exc}")


def _entry(method):
    """Wrap a method that pythonfmu's binary calls: balance its reference drop on exceptions. (The
    methods called at every step inline the same ``try``/``_balanced`` to save a call.)"""

    @functools.wraps(method)
    def wrapper(self, *args):
        try:
            return method(self, *args)
        except Exception as exc:
            raise _balanced(self, exc) from None

    return wrapper


@dataclass(frozen=True)
class Var:
    """One FMI variable, stored as the slave attribute of the same name (or, for an output, computed
    by a property of that name).

    ``check(value)`` of a parameter raises ``ValueError`` naming the variable, the value and the limit.
    Inputs are Real and must be finite: the framework refuses a step while one is not.
    """

    name: str
    type: type  # Real, Integer or Boolean
    causality: str  # "parameter", "input", "output"
    variability: str  # "fixed", "tunable", "continuous", "discrete"
    start: Any
    description: str
    unit: str | None = None
    check: Callable[[Any], None] | None = None
    depends_on: tuple[str, ...] = ()  # inputs an output depends on directly (ModelStructure)


def one_of(name: str, allowed: dict[int, str]) -> Callable[[int], None]:
    """A check that an Integer parameter is one of ``allowed`` (value: meaning)."""

    def check(value: int) -> None:
        if value not in allowed:
            choices = ", ".join(f"{k} {v}" for k, v in allowed.items())
            raise ValueError(f"{name} = {value!r} is out of range (must be one of: {choices})")

    return check


def finite(name: str) -> Callable[[float], None]:
    """A check that ``value`` is a finite number."""

    def check(value: float) -> None:
        if not math.isfinite(value):
            raise ValueError(f"{name} = {value!r} is not finite (must be a finite number)")

    return check


def nonnegative(name: str) -> Callable[[float], None]:
    """A check that ``value`` is a finite number >= 0."""
    return _bounded(name, strict=False)


def positive(name: str) -> Callable[[float], None]:
    """A check that ``value`` is a finite number > 0."""
    return _bounded(name, strict=True)


def _bounded(name: str, strict: bool) -> Callable[[float], None]:
    is_finite = finite(name)

    def check(value: float) -> None:
        is_finite(value)
        if value < 0.0 or (strict and value == 0.0):
            raise ValueError(f"{name} = {value!r} is out of range (must be {'> 0' if strict else '>= 0'})")

    return check


class ModelSlave(Fmi2Slave):
    """Base of our slaves. Subclasses define ``VARIABLES``, ``DEFAULT_EXPERIMENT``, ``STATE_KEYS``
    (internal attributes saved with the FMU state) and implement ``_initialize`` (build the model
    from parameters that :meth:`_start` has checked), ``_validate_tunables`` and ``_step``."""

    VARIABLES: tuple[Var, ...] = ()
    DEFAULT_EXPERIMENT = DefaultExperiment(start_time=0.0, stop_time=1.0, step_size=1e-4)
    STATE_KEYS: tuple[str, ...] = ()
    author = "ballscrew-cosim"
    license = "MIT"

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        _remember_binary(self.resources, self.modelName)
        self.default_experiment = self.DEFAULT_EXPERIMENT
        self.phase = "instantiated"
        self.time = 0.0
        self._by_name = {v.name: v for v in self.VARIABLES}
        self._pending: dict[str, Any] = {}  # tunables set between steps, applied at the next step
        self._getters: dict[tuple, Callable] = {}
        self._input_setters: dict[tuple, Callable[[list], None]] = {}
        self._input_names = tuple(v.name for v in self.VARIABLES if v.causality == "input")
        self._nonfinite: set[str] = set()  # inputs whose value is NaN or infinite (kept up to date on set)
        for var in self.VARIABLES:
            if self._stored(var):
                setattr(self, var.name, var.start)
            self.register_variable(self._fmi_variable(var))

    @classmethod
    def _stored(cls, var: Var) -> bool:
        """False for outputs computed on demand by a property of the class (direct feedthrough)."""
        return not isinstance(getattr(cls, var.name, None), property)

    # -- variable registration -------------------------------------------------------------------
    def _fmi_variable(self, var: Var):
        causality = getattr(Fmi2Causality, var.causality)
        variability = getattr(Fmi2Variability, var.variability)
        kwargs = dict(causality=causality, variability=variability, description=var.description,
                      getter=lambda n=var.name: getattr(self, n))
        if var.causality != "output":
            kwargs["setter"] = lambda value, v=var: self._set(v, value)
        return var.type(var.name, **kwargs)

    def _set(self, var: Var, value: Any) -> None:
        """Setter of every settable variable: type conversion, phase rules, tunables deferred."""
        value = _convert(var, value)
        if var.causality == "parameter" and self.phase in ("stepping", "terminated"):
            if var.variability == "fixed":
                raise ValueError(f"{var.name} is a fixed parameter and cannot be set after initialization "
                                 f"(attempted value {value!r})")
            self._pending[var.name] = value  # validated and applied at the next do_step
            return
        setattr(self, var.name, value)
        if var.causality == "input":
            self._check_inputs()
        else:
            self._preview()

    def _preview(self) -> None:
        """Before initialization ends, let the outputs follow the parameters set so far, so that a host
        reading them in initialization mode sees the initial values (when the parameters are valid;
        invalid ones are refused at exitInitializationMode)."""
        try:
            self._start()
        except ValueError:
            pass

    def _start(self) -> None:
        """Check every parameter (``ValueError`` naming the first bad one), then initialize."""
        for var in self.VARIABLES:
            if var.causality == "parameter" and var.check is not None:
                var.check(getattr(self, var.name))
        self._initialize()

    # -- value access: every entry point of the binary is guarded ------------------------------------
    # A host asks for the same value references at every step, so each list of references is checked
    # once and compiled into one C-level attribute fetch (operator.attrgetter) or, for inputs, one
    # dict update; parameters keep the checked setter.
    def _compile_get(self, vrs, kind) -> Callable[[Any], list]:
        names = []
        for vr in vrs:
            var = self.vars.get(vr)
            if var is None:
                raise ValueError(f"value reference {vr} is unknown ({self.modelName} has value references "
                                 f"0..{len(self.vars) - 1})")
            if not isinstance(var, kind):
                raise ValueError(f"value reference {vr} ({var.name}) is not of type {kind.__name__}")
            names.append(var.name)
        convert = {Real: float, Integer: int, Boolean: bool}[kind]
        fetch = operator.attrgetter(*names)
        if len(names) == 1:
            fetcher = lambda obj: [convert(fetch(obj))]  # noqa: E731
        else:
            fetcher = lambda obj: list(map(convert, fetch(obj)))  # noqa: E731
        self._getters[(kind, tuple(vrs))] = fetcher
        return fetcher


    def _put(self, vrs, values, kind) -> None:
        put = self._input_setters.get((kind, tuple(vrs)))
        if put is None:
            self._compile_get(vrs, kind)  # the same checks of the references
            variables = [self.vars[vr] for vr in vrs]
            if kind is not Real or not all(v.causality == Fmi2Causality.input for v in variables):
                for var, value in zip(variables, values):
                    var.setter(value)
                return
            put = self._compile_put(vrs, [v.name for v in variables], kind)
        put(values)

    def _compile_put(self, vrs, names: list[str], kind) -> Callable[[list], None]:
        """Inputs only (all Real): store the values (the binary passes Python floats) and keep the set of
        non-finite inputs up to date (``x - x == 0`` exactly for finite ``x``), which ``do_step`` checks."""
        attributes, nonfinite = self.__dict__, self._nonfinite
        if len(names) == 1:
            name = names[0]

            def put(values) -> None:
                value = attributes[name] = values[0]
                if value - value == 0.0:
                    nonfinite.discard(name)
                else:
                    nonfinite.add(name)
        else:
            def put(values) -> None:
                for name, value in zip(names, values):
                    value = attributes[name] = float(value)
                    if value - value == 0.0:
                        nonfinite.discard(name)
                    else:
                        nonfinite.add(name)
        self._input_setters[(kind, tuple(vrs))] = put
        return put

    def _check_inputs(self) -> None:
        """Recompute the set of non-finite inputs (after a state is restored)."""
        self._nonfinite.clear()
        self._nonfinite.update(n for n in self._input_names if not math.isfinite(getattr(self, n)))

    def get_real(self, vrs):
        try:
            return (self._getters.get((Real, tuple(vrs))) or self._compile_get(vrs, Real))(self)
        except Exception as exc:
            raise _balanced(self, exc) from None

    def get_integer(self, vrs):
        try:
            return (self._getters.get((Integer, tuple(vrs))) or self._compile_get(vrs, Integer))(self)
        except Exception as exc:
            raise _balanced(self, exc) from None

    def get_boolean(self, vrs):
        try:
            return (self._getters.get((Boolean, tuple(vrs))) or self._compile_get(vrs, Boolean))(self)
        except Exception as exc:
            raise _balanced(self, exc) from None

    @_entry
    def get_string(self, vrs):
        raise ValueError(f"value references {list(vrs)}: {self.modelName} has no String variables")

    def set_real(self, vrs, values):
        try:
            put = self._input_setters.get((Real, tuple(vrs)))
            if put is None:
                return self._put(vrs, values, Real)
            put(values)
        except Exception as exc:
            raise _balanced(self, exc) from None

    @_entry
    def set_integer(self, vrs, values):
        self._put(vrs, values, Integer)

    @_entry
    def set_boolean(self, vrs, values):
        self._put(vrs, values, Boolean)

    @_entry
    def set_string(self, vrs, values):
        raise ValueError(f"value references {list(vrs)}: {self.modelName} has no String variables")

    # -- modelDescription ------------------------------------------------------------------------
    def to_xml(self, model_options: dict[str, str] = dict()) -> Element:
        root = super().to_xml(model_options)
        used = set()
        for sv in root.find("ModelVariables"):
            var = self._by_name[sv.get("name")]
            if var.unit is not None:
                typed = sv[0]
                typed.set("unit", var.unit)
                used.add(var.unit)
                if var.unit in DISPLAY_UNITS:
                    typed.set("displayUnit", DISPLAY_UNITS[var.unit][0])
        units = Element("UnitDefinitions")
        for name in sorted(used):
            unit = SubElement(units, "Unit", name=name)
            SubElement(unit, "BaseUnit", {k: str(e) for k, e in UNITS[name].items()})
            if name in DISPLAY_UNITS:
                display, factor = DISPLAY_UNITS[name]
                SubElement(unit, "DisplayUnit", name=display, factor=repr(factor))
        root.insert(list(root).index(root.find("CoSimulation")) + 1, units)
        self._write_structure(root)
        return root

    def _write_structure(self, root: Element) -> None:
        """ModelStructure: Outputs with their direct input dependencies, and InitialUnknowns."""
        structure = root.find("ModelStructure")
        for child in list(structure):
            structure.remove(child)
        index = {v.name: i + 1 for i, v in enumerate(self.VARIABLES)}
        outputs = [v for v in self.VARIABLES if v.causality == "output"]
        if not outputs:
            return
        out_node = SubElement(structure, "Outputs")
        init_node = SubElement(structure, "InitialUnknowns")
        for v in outputs:
            deps = " ".join(str(index[d]) for d in v.depends_on)
            SubElement(out_node, "Unknown", index=str(index[v.name]), dependencies=deps)
            SubElement(init_node, "Unknown", index=str(index[v.name]))

    # -- FMI phases --------------------------------------------------------------------------------
    @_entry
    def setup_experiment(self, start_time: float, stop_time=None, tolerance=None) -> None:
        self.time = float(start_time)
        self._preview()

    @_entry
    def enter_initialization_mode(self) -> None:
        self.phase = "initialization"

    @_entry
    def exit_initialization_mode(self) -> None:
        self._start()  # raises ValueError naming the bad parameter: fmi2Fatal
        self.phase = "stepping"

    @_entry
    def terminate(self) -> None:
        self.phase = "terminated"

    def do_step(self, current_time: float, step_size: float) -> bool:
        try:
            if self.phase != "stepping":
                return self._refuse(f"doStep at t = {current_time!r} refused: the FMU is {self.phase}, not "
                                    "initialized (call exitInitializationMode first)" if self.phase != "terminated"
                                    else f"doStep at t = {current_time!r} refused: the FMU is terminated")
            if not (step_size > 0.0 and math.isfinite(step_size)):
                return self._refuse(f"step size = {step_size!r} at t = {current_time!r} refused "
                                    "(must be a finite number > 0)")
            if self._nonfinite:
                name = min(self._nonfinite)
                value = getattr(self, name)
                return self._refuse(f"input {name} = {value!r} is not finite (must be a finite number) at "
                                    f"t = {current_time!r}: step refused")
            if self._pending and not self._apply_pending():
                return False
            self._step(current_time, step_size)
            self.time = current_time + step_size
            return True
        except Exception as exc:
            raise _balanced(self, exc) from None

    def _apply_pending(self) -> bool:
        """Validate the tunables set since the last step and apply them, or refuse them all."""
        pending, self._pending = self._pending, {}
        try:
            self._validate_tunables(pending)
        except ValueError as exc:
            return self._refuse(f"parameter {exc}; the new value is rejected, the step refused and the "
                                "previous parameter values are kept")
        for name, value in pending.items():
            setattr(self, name, value)
        return True

    def _refuse(self, message: str) -> bool:
        self.log(message, Fmi2Status.error)
        return False

    # -- FMU state -----------------------------------------------------------------------------------
    @_entry
    def _get_fmu_state(self) -> dict[str, Any]:
        state = {v.name: getattr(self, v.name) for v in self.VARIABLES if self._stored(v)}
        state.update({k: getattr(self, k) for k in self.STATE_KEYS})
        state["_phase"], state["_time"], state["_pending"] = self.phase, self.time, dict(self._pending)
        state["_model"], state["_owner"] = self.modelName, id(self)
        return state

    @_entry
    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        if "_invalid" in state:
            raise ValueError(f"FMU state refused: {state['_invalid']}")
        if state.get("_model") != self.modelName:
            raise ValueError(f"FMU state refused: not a {self.modelName} state")
        if state.get("_owner") not in (None, id(self)):
            raise ValueError("FMU state refused: it was taken from another instance "
                             "(serialize and deserialize it to move a state between instances)")
        expected = {v.name for v in self.VARIABLES if self._stored(v)} | set(self.STATE_KEYS) | {
            "_phase", "_time", "_pending", "_model", "_owner"}
        if set(state) != expected:
            raise ValueError(f"FMU state refused: keys differ from a {self.modelName} state "
                             f"(missing {sorted(expected - set(state))}, unknown {sorted(set(state) - expected)})")
        values = {v.name: _convert(v, state[v.name]) for v in self.VARIABLES if self._stored(v)}
        if state["_phase"] not in PHASES:
            raise ValueError(f"FMU state refused: phase {state['_phase']!r} is not one of {PHASES}")
        internal = self._check_state({k: state[k] for k in self.STATE_KEYS}, values)
        for name, value in {**values, **internal}.items():
            setattr(self, name, value)
        self.phase, self.time = state["_phase"], float(state["_time"])
        self._pending = {k: _convert(self._by_name[k], v) for k, v in state["_pending"].items()}
        self._check_inputs()
        self._restored()

    @staticmethod
    def _fmu_state_to_bytes(state: dict[str, Any]) -> bytes:
        return json.dumps({**state, "_owner": None}, allow_nan=False).encode("utf-8")

    @staticmethod
    def _fmu_state_from_bytes(data: bytes) -> dict[str, Any]:
        """Never raises (the binary calls it on the class, where no reference can be balanced): an
        unreadable state becomes a marker that ``_set_fmu_state`` refuses."""
        try:
            state = json.loads(data.decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            return {"_invalid": f"not a valid serialized state ({exc})"}
        return state if isinstance(state, dict) else {"_invalid": "not a valid serialized state"}

    # -- hooks of the subclasses ---------------------------------------------------------------------
    def _initialize(self) -> None:
        raise NotImplementedError

    def _validate_tunables(self, pending: dict[str, Any]) -> None:
        raise NotImplementedError

    def _step(self, current_time: float, step_size: float) -> None:
        raise NotImplementedError

    def _check_state(self, internal: dict[str, Any], values: dict[str, Any]) -> dict[str, Any]:
        """Validate and convert the internal part of a state being restored."""
        raise NotImplementedError

    def _restored(self) -> None:
        """Rebuild derived objects after a state was restored (nothing by default)."""


def _convert(var: Var, value: Any) -> Any:
    """The value as the variable's Python type; ``ValueError`` for a value of the wrong kind."""
    try:
        if var.type is Real:
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise TypeError
            return float(value)
        if var.type is Integer:
            if isinstance(value, bool) or not isinstance(value, int):
                raise TypeError
            return int(value)
        if not isinstance(value, bool):
            raise TypeError
        return value
    except TypeError:
        raise ValueError(f"{var.name} = {value!r} is not a {var.type.__name__}") from None
