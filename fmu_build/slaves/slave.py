"""The life cycle, value access and FMU state of our slaves (:class:`ModelSlave`), on pythonfmu 0.7.

Phases are data: :data:`ALLOWED` gives the calls each phase accepts (after the masks of the Modelica
Reference FMUs) and :data:`TRANSITIONS` the phase each life-cycle call leads to. The getters, the
inputs and the FMU state are accepted in every phase.

Statuses (stock pythonfmu 0.7 cannot return fmi2Error):
* invalid parameters at ``exitInitializationMode``, a fixed parameter set after initialization, a
  corrupted or foreign FMU state: a ``ValueError`` naming the variable, the value and the limit, which
  pythonfmu reports as fmi2Fatal with the message in the log; the instance stays usable;
* a refused step (non-finite input, step size <= 0, a tunable parameter set to an invalid value,
  a step outside the stepping phase): the message is logged with status error and ``do_step``
  returns False, which is fmi2Discard; the state is unchanged.
Every entry point the binary calls is wrapped by :func:`~.pythonfmu_fixes.entry` (reference balance
on exceptions, see that module).
"""
from __future__ import annotations

import json
import math
import operator
from typing import Any, Callable
from xml.etree.ElementTree import Element

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Status

from . import model_description
from .pythonfmu_fixes import entry, remember_binary
from .variables import Var, convert

# The life-cycle calls and what each phase accepts: "set_parameter" sets a parameter at once (the
# outputs follow it, see ``_preview``), "set_tunable" defers a tunable one to the next step (a fixed
# one is refused). The life-cycle calls are accepted in every phase, as pythonfmu's binary does not
# order them either (a host that calls them out of order is not refused).
_LIFE_CYCLE = frozenset({"setup_experiment", "enter_initialization_mode", "exit_initialization_mode", "terminate"})
ALLOWED: dict[str, frozenset[str]] = {
    "instantiated": _LIFE_CYCLE | {"set_parameter"},
    "initialization": _LIFE_CYCLE | {"set_parameter"},
    "stepping": _LIFE_CYCLE | {"set_tunable", "do_step"},
    "terminated": _LIFE_CYCLE | {"set_tunable"},
}
TRANSITIONS: dict[str, str] = {"enter_initialization_mode": "initialization",
                               "exit_initialization_mode": "stepping", "terminate": "terminated"}
#: Phases after exitInitializationMode: the model is built from the checked parameters.
INITIALIZED = frozenset({"stepping", "terminated"})
PHASES = tuple(ALLOWED)
_NOT_INITIALIZED = ", not initialized (call exitInitializationMode first)"
_WHY = {"instantiated": _NOT_INITIALIZED, "initialization": _NOT_INITIALIZED, "stepping": "", "terminated": ""}
_META = ("_phase", "_time", "_pending", "_model", "_owner")  # the FMU state's keys besides the variables
_INF = math.inf


class ModelSlave(Fmi2Slave):
    """Base of our slaves. Subclasses define ``VARIABLES``, ``DEFAULT_EXPERIMENT``, ``STATE_KEYS``
    (internal attributes saved with the FMU state, besides the variables declared ``saved``) and
    implement ``_initialize`` (build the model from parameters that :meth:`_start` has checked),
    ``_validate_tunables``, ``_step`` and ``_check_state``."""

    VARIABLES: tuple[Var, ...] = ()
    DEFAULT_EXPERIMENT = DefaultExperiment(start_time=0.0, stop_time=1.0, step_size=1e-4)
    STATE_KEYS: tuple[str, ...] = ()
    author = "ballscrew-cosim"
    license = "MIT"

    def __init_subclass__(cls, **kwargs: Any) -> None:
        """Refuse a class whose ``saved`` flags disagree with its attributes: a saved variable must be
        stored (set by the state), an unsaved one computed by a property (from the saved state)."""
        super().__init_subclass__(**kwargs)
        for var in cls.VARIABLES:
            computed = isinstance(getattr(cls, var.name, None), property)
            if var.saved == computed:
                raise TypeError(f"{cls.__name__}.{var.name}: saved = {var.saved} but the value is "
                                f"{'computed by a property' if computed else 'a stored attribute'}")

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        remember_binary(self.resources, self.modelName)
        self.default_experiment = self.DEFAULT_EXPERIMENT
        self._enter("instantiated")
        self.time = 0.0
        self._by_name = {v.name: v for v in self.VARIABLES}
        self._saved = tuple(v.name for v in self.VARIABLES if v.saved)
        self._pending: dict[str, Any] = {}  # tunables set between steps, applied at the next step
        self._getters: dict[tuple, Callable] = {}
        self._putters: dict[tuple, Callable[[list], None]] = {}
        self._input_names = tuple(v.name for v in self.VARIABLES if v.causality == "input")
        self._nonfinite: set[str] = set()  # inputs whose value is NaN or infinite (kept up to date on set)
        for var in self.VARIABLES:
            if var.saved:
                setattr(self, var.name, var.start)
            self.register_variable(self._fmi_variable(var))

    # -- phases ------------------------------------------------------------------------------------
    def _enter(self, phase: str) -> None:
        self.phase, self._allowed = phase, ALLOWED[phase]
        self._can_step = "do_step" in self._allowed  # read by every do_step: one attribute, no set lookup

    @property
    def initialized(self) -> bool:
        return self.phase in INITIALIZED

    def _require(self, call: str) -> None:
        """``ValueError`` (fmi2Fatal) for a life-cycle call the phase does not accept."""
        if call not in self._allowed:
            raise ValueError(f"{call} refused: the FMU is {self.phase}{_WHY[self.phase]}")

    def _transition(self, call: str, action: Callable[[], None] | None = None) -> None:
        """A life-cycle call: refused unless the phase accepts it, then ``action`` (whose
        ``ValueError`` keeps the phase), then the phase of :data:`TRANSITIONS`."""
        self._require(call)
        if action is not None:
            action()
        self._enter(TRANSITIONS[call])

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
        value = convert(var, value)
        if var.causality == "parameter" and "set_parameter" not in self._allowed:
            if var.variability != "tunable" or "set_tunable" not in self._allowed:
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

    # -- value access ------------------------------------------------------------------------------
    # A host asks for the same value references at every step, so each list of references is checked
    # once and compiled into one C-level attribute fetch (operator.attrgetter) or, for inputs, one
    # dict update; parameters keep the checked setter.
    def _variables(self, vrs, kind) -> list:
        """The pythonfmu variables of ``vrs``, all of type ``kind`` (``ValueError`` otherwise)."""
        variables = []
        for vr in vrs:
            var = self.vars.get(vr)
            if var is None:
                raise ValueError(f"value reference {vr} is unknown ({self.modelName} has value references "
                                 f"0..{len(self.vars) - 1})")
            if not isinstance(var, kind):
                raise ValueError(f"value reference {vr} ({var.name}) is not of type {kind.__name__}")
            variables.append(var)
        return variables

    def _compile_get(self, vrs, kind) -> Callable[[Any], list]:
        names = [var.name for var in self._variables(vrs, kind)]
        convert_value = {Real: float, Integer: int, Boolean: bool}[kind]
        fetch = operator.attrgetter(*names)
        if len(names) == 1:
            fetcher = lambda obj: [convert_value(fetch(obj))]  # noqa: E731
        else:
            fetcher = lambda obj: list(map(convert_value, fetch(obj)))  # noqa: E731
        self._getters[(kind, tuple(vrs))] = fetcher
        return fetcher

    def _compile_put(self, vrs, kind) -> Callable[[list], None]:
        """Inputs only (all Real): store the values (the binary passes Python floats) and keep the set of
        non-finite inputs up to date (``x - x == 0`` exactly for finite ``x``), which ``do_step`` checks.
        Any other list: each variable's checked setter."""
        variables = self._variables(vrs, kind)
        names = [v.name for v in variables]
        attributes, nonfinite = self.__dict__, self._nonfinite
        if kind is not Real or not all(v.causality == Fmi2Causality.input for v in variables):
            def put(values) -> None:
                for var, value in zip(variables, values):
                    var.setter(value)
        elif len(names) == 1:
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
        self._putters[(kind, tuple(vrs))] = put
        return put

    def _check_inputs(self) -> None:
        """Recompute the set of non-finite inputs (after a state is restored)."""
        self._nonfinite.clear()
        self._nonfinite.update(n for n in self._input_names if not math.isfinite(getattr(self, n)))

    @entry
    def get_real(self, vrs):
        return (self._getters.get((Real, tuple(vrs))) or self._compile_get(vrs, Real))(self)

    @entry
    def get_integer(self, vrs):
        return (self._getters.get((Integer, tuple(vrs))) or self._compile_get(vrs, Integer))(self)

    @entry
    def get_boolean(self, vrs):
        return (self._getters.get((Boolean, tuple(vrs))) or self._compile_get(vrs, Boolean))(self)

    @entry
    def get_string(self, vrs):
        raise ValueError(f"value references {list(vrs)}: {self.modelName} has no String variables")

    @entry
    def set_real(self, vrs, values):
        (self._putters.get((Real, tuple(vrs))) or self._compile_put(vrs, Real))(values)

    @entry
    def set_integer(self, vrs, values):
        (self._putters.get((Integer, tuple(vrs))) or self._compile_put(vrs, Integer))(values)

    @entry
    def set_boolean(self, vrs, values):
        (self._putters.get((Boolean, tuple(vrs))) or self._compile_put(vrs, Boolean))(values)

    @entry
    def set_string(self, vrs, values):
        raise ValueError(f"value references {list(vrs)}: {self.modelName} has no String variables")

    # -- modelDescription ------------------------------------------------------------------------
    def to_xml(self, model_options: dict[str, str] = dict()) -> Element:
        return model_description.complete(super().to_xml(model_options), self.VARIABLES)

    # -- life cycle --------------------------------------------------------------------------------
    @entry
    def setup_experiment(self, start_time: float, stop_time=None, tolerance=None) -> None:
        self._require("setup_experiment")
        self.time = float(start_time)
        self._preview()

    @entry
    def enter_initialization_mode(self) -> None:
        self._transition("enter_initialization_mode")

    @entry
    def exit_initialization_mode(self) -> None:
        self._transition("exit_initialization_mode", self._start)  # ValueError naming a bad parameter: fmi2Fatal

    @entry
    def terminate(self) -> None:
        self._transition("terminate")

    @entry
    def do_step(self, current_time: float, step_size: float) -> bool:
        if not self._can_step:
            return self._refuse(f"doStep at t = {current_time!r} refused: the FMU is {self.phase}{_WHY[self.phase]}")
        if not 0.0 < step_size < _INF:  # also refuses NaN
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

    # -- FMU state: the saved variables, STATE_KEYS and the phase, time and pending tunables -------------
    @entry
    def _get_fmu_state(self) -> dict[str, Any]:
        state = {name: getattr(self, name) for name in self._saved}
        state.update({k: getattr(self, k) for k in self.STATE_KEYS})
        state["_phase"], state["_time"], state["_pending"] = self.phase, self.time, dict(self._pending)
        state["_model"], state["_owner"] = self.modelName, id(self)
        return state

    @entry
    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        if "_invalid" in state:
            raise ValueError(f"FMU state refused: {state['_invalid']}")
        if state.get("_model") != self.modelName:
            raise ValueError(f"FMU state refused: not a {self.modelName} state")
        if state.get("_owner") not in (None, id(self)):
            raise ValueError("FMU state refused: it was taken from another instance "
                             "(serialize and deserialize it to move a state between instances)")
        expected = {*self._saved, *self.STATE_KEYS, *_META}
        if set(state) != expected:
            raise ValueError(f"FMU state refused: keys differ from a {self.modelName} state "
                             f"(missing {sorted(expected - set(state))}, unknown {sorted(set(state) - expected)})")
        values = {name: convert(self._by_name[name], state[name]) for name in self._saved}
        if state["_phase"] not in ALLOWED:
            raise ValueError(f"FMU state refused: phase {state['_phase']!r} is not one of {PHASES}")
        internal = self._check_state({k: state[k] for k in self.STATE_KEYS}, values)
        for name, value in {**values, **internal}.items():
            setattr(self, name, value)
        self._enter(state["_phase"])
        self.time = float(state["_time"])
        self._pending = {k: convert(self._by_name[k], v) for k, v in state["_pending"].items()}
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
