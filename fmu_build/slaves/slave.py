"""The life cycle, value access and FMU state of our slaves (:class:`ModelSlave`), on pythonfmu 0.7.

Phases are data: :data:`ALLOWED` gives the calls each phase accepts (the FMI 2.0 Co-Simulation state
machine, after the masks of the Modelica Reference FMUs) and :data:`TRANSITIONS` the phase each
life-cycle call leads to. The getters, the inputs and the FMU state are accepted in every phase.

Statuses (stock pythonfmu 0.7 cannot return fmi2Error):
* invalid parameters at ``exitInitializationMode``, a fixed parameter set after initialization, an
  output set, a life-cycle call the phase does not accept, a corrupted, malformed or foreign FMU state:
  a ``ValueError`` naming the variable, the value and the limit, which pythonfmu reports as fmi2Fatal
  with the message in the log; the instance stays usable and unchanged;
* a refused step (non-finite input, step size <= 0, a communication point that is not the FMU's time,
  a tunable parameter set to an invalid value, a result that is not finite, a
  step outside the stepping phase): the message is logged with status error and ``do_step`` returns
  False, which is fmi2Discard; the state (and the parameters) are unchanged.
Every entry point the binary calls is wrapped by :func:`~.pythonfmu_fixes.entry` (reference balance
on exceptions, see that module).
"""
from __future__ import annotations

import math
import operator
from collections.abc import Callable
from typing import Any
from xml.etree.ElementTree import Element

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Status

from . import model_description, state_format
from .pythonfmu_fixes import entry, remember_binary
from .variables import Var, convert

# What each phase accepts, after the FMI 2.0 Co-Simulation state machine (section 4.2.4, the masks of
# the Modelica Reference FMUs): the life-cycle calls, "set_parameter" (a parameter set at once; the
# outputs follow it, see ``_preview``) and "set_tunable" (a tunable parameter deferred to the next step;
# a fixed one is refused). One deviation: fmi2Terminate, which only ends the instance, is accepted in
# every phase (FMI 2.0: only after initialization), as hosts call it to end after a failed call (our
# master's close does), where a refusal would bury the error that matters in the log. The inputs, the
# getters and the FMU state are not phase-checked. fmi2Reset, with which the master reuses an instance,
# is accepted in every phase without reaching the slave: pythonfmu's binary answers it by creating a
# new instance of the slave class, which starts "instantiated".
ALLOWED: dict[str, frozenset[str]] = {
    "instantiated": frozenset({"setup_experiment", "enter_initialization_mode", "set_parameter", "terminate"}),
    "initialization": frozenset({"exit_initialization_mode", "set_parameter", "terminate"}),
    "stepping": frozenset({"terminate", "set_tunable", "do_step"}),
    "terminated": frozenset({"terminate"}),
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
#: How far a communication point may lie from the FMU's time, relative to that time (FMI 2.0
#: fmi2DoStep: it is the end of the previous step, held as that step's t + h): rounding passes (hosts
#: computing t0 + k*h differ by at most 1 eps), a real jump back or forward is refused (docs/fmus.md).
_TIME_SLACK = 1e-12
_MESSAGE_CHARS = 300  # a refused state's message is cut there (its values come from untrusted bytes)


class ModelSlave(Fmi2Slave):
    """Base of our slaves. Subclasses define ``VARIABLES``, ``DEFAULT_EXPERIMENT``, ``STATE_KEYS``
    (internal attributes saved with the FMU state, besides the variables declared ``saved``) and
    implement ``_initialize`` (build the model from parameters that :meth:`_start` has checked),
    ``_tuned``, ``_step`` and ``_check_state`` (see their docstrings)."""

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
        # The owner of the FMU states this instance gives: a fresh object, held by every such state, so
        # no later instance can have it (id(self) could be reused once this instance is freed, and a
        # stale state of a freed instance would then pass as the new instance's own).
        self._token = object()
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
            accepting = " or ".join(p for p in PHASES if call in ALLOWED[p])
            fmi_name = "fmi2" + "".join(word.capitalize() for word in call.split("_"))
            restart = "; fmi2Reset starts over" if "instantiated" in accepting else ""
            raise ValueError(f"{fmi_name} refused: the FMU is {self.phase}, and FMI 2.0 accepts it only when "
                             f"the FMU is {accepting}{restart}")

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
            if "set_tunable" not in self._allowed:
                raise ValueError(f"{var.name} cannot be set: the FMU is {self.phase} (attempted value {value!r})")
            if var.variability != "tunable":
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
        """Check every parameter (``ValueError`` naming the first bad one), then initialize; an
        ``ArithmeticError`` of a model constructor (an overflow or a division by zero that the checks
        did not foresee: ``0/(T*T)`` with ``T*T`` underflowing made ``time_scale = 1e-200`` of the
        quintic an fmi2Fatal "ZeroDivisionError" of the setter, with the value applied) becomes the
        ``ValueError`` of :meth:`_no_model`, so ``_preview`` keeps it for exitInitializationMode like any
        invalid parameter."""
        for var in self.VARIABLES:
            if var.causality == "parameter" and var.check is not None:
                var.check(getattr(self, var.name))
        try:
            self._initialize()
        except ArithmeticError as exc:
            raise self._no_model(exc, self.__dict__) from None

    def _no_model(self, exc: ArithmeticError, values: dict[str, Any]) -> ValueError:
        """The one-line refusal of parameter ``values`` for which a model constructor raised ``exc``:
        it names the parameters that differ from their start values (those the host set)."""
        changed = ", ".join(f"{v.name} = {values[v.name]!r}" for v in self.VARIABLES
                            if v.causality == "parameter" and values[v.name] != v.start)
        return ValueError(f"the parameters ({changed or 'all at their start values'}) give no model: "
                          f"{type(exc).__name__}: {exc}")

    # -- value access ------------------------------------------------------------------------------
    # A host asks for the same value references at every step, so each list of references is checked
    # once and compiled into one C-level attribute fetch (operator.attrgetter) or, for inputs, one
    # dict update; parameters keep the checked setter.
    def _variables(self, vrs, kind) -> list:
        """The pythonfmu variables of ``vrs``, all of type ``kind`` (``ValueError`` otherwise)."""
        variables = []
        for vr in vrs:
            var = self.vars.get(vr)
            if var is None:  # pythonfmu's binary passes the unsigned fmi2ValueReference as a signed int
                raise ValueError(f"value reference {vr % 2**32} is unknown ({self.modelName} has value references "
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
        for vr, var in zip(vrs, variables, strict=True):
            if var.causality == Fmi2Causality.output:
                raise ValueError(f"value reference {vr} ({var.name}) cannot be set: its causality is output")
        names = [v.name for v in variables]
        attributes, nonfinite = self.__dict__, self._nonfinite
        if kind is not Real or not all(v.causality == Fmi2Causality.input for v in variables):
            def put(values) -> None:
                for var, value in zip(variables, values, strict=True):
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
                for name, value in zip(names, values, strict=True):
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
    def to_xml(self, model_options: dict[str, str] | None = None) -> Element:
        root = super().to_xml({} if model_options is None else model_options)
        return model_description.complete(root, self.VARIABLES)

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
        if not abs(current_time - self.time) <= _TIME_SLACK * abs(self.time):  # also refuses NaN and inf
            return self._refuse(f"doStep at t = {current_time!r} refused: the communication point must be the "
                                f"FMU's time {self.time!r}, the end of the previous step (FMI 2.0), to within "
                                f"{_TIME_SLACK:g} of it (restore an FMU state to go back or forward)")
        if self._nonfinite:
            name = min(self._nonfinite)
            value = getattr(self, name)
            return self._refuse(f"input {name} = {value!r} is not finite (must be a finite number) at "
                                f"t = {current_time!r}: step refused")
        if self._pending:
            return self._step_tuned(current_time, step_size)
        if self._step(current_time, step_size):
            self.time = current_time + step_size
            return True
        return False

    def _step_tuned(self, current_time: float, step_size: float) -> bool:
        """The step after tunable parameters were set: validate them all, apply them and step; a
        refused step (an invalid value, or a result that is not finite) keeps the previous values."""
        pending, self._pending = self._pending, {}
        try:
            derived = self._tuned(pending)
        except (ValueError, ArithmeticError) as exc:
            reason = (f"parameter {exc}" if isinstance(exc, ValueError)
                      else str(self._no_model(exc, {**self.__dict__, **pending})))
            return self._refuse(f"{reason}; the new value is rejected, the step refused and the previous "
                                "parameter values are kept")
        kept = {name: self.__dict__[name] for name in (*pending, *derived)}
        self.__dict__.update(pending)
        self.__dict__.update(derived)
        if self._step(current_time, step_size):
            self.time = current_time + step_size
            return True
        self.__dict__.update(kept)
        values = ", ".join(f"{name} = {value!r}" for name, value in pending.items())
        return self._refuse(f"the parameter values set since the last step ({values}) are rejected and the "
                            "previous ones kept")

    def _refuse(self, message: str) -> bool:
        self.log(message, Fmi2Status.error)
        return False

    # -- FMU state: the saved variables, STATE_KEYS and the phase, time and pending tunables -------------
    @entry
    def _get_fmu_state(self) -> dict[str, Any]:
        state = {name: getattr(self, name) for name in self._saved}
        state.update({k: getattr(self, k) for k in self.STATE_KEYS})
        state["_phase"], state["_time"], state["_pending"] = self.phase, self.time, dict(self._pending)
        state["_model"], state["_owner"] = self.modelName, self._token
        return state

    @entry
    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        """Restore ``state``: all of it checked first (with the checks of ``fmi2Set*`` and of the
        phase), then applied at once; a refused state leaves the instance untouched."""
        try:
            phase, time, values, pending, derived = self._checked_state(state)
        except ValueError as exc:
            message = str(exc)
            cut = message[:_MESSAGE_CHARS] + (" ..." if len(message) > _MESSAGE_CHARS else "")
            raise ValueError(f"FMU state refused: {cut}") from None
        self.__dict__.update(values)
        self.__dict__.update(derived)
        self._enter(phase)
        self.time, self._pending = time, pending
        self._check_inputs()
        if not self.initialized:
            self._preview()  # the outputs follow the restored parameters, as after fmi2Set*

    def _checked_state(self, state: dict[str, Any]) -> tuple[str, float, dict, dict, dict]:
        """The phase, time, variable values, pending tunables and derived attributes (``_check_state``)
        of ``state``, every one checked; ``ValueError`` naming the first bad one. Touches nothing."""
        if "_invalid" in state:
            raise ValueError(state["_invalid"])
        if state.get("_model") != self.modelName:
            raise ValueError(f"not a {self.modelName} state")
        owner = state.get("_owner")
        if not (owner is None or owner is self._token):
            raise ValueError("it was taken from another instance "
                             "(serialize and deserialize it to move a state between instances)")
        expected = {*self._saved, *self.STATE_KEYS, *_META}
        if set(state) != expected:
            raise ValueError(f"keys differ from a {self.modelName} state "
                             f"(missing {sorted(expected - set(state))}, unknown {sorted(set(state) - expected)})")
        phase, time = state["_phase"], state["_time"]
        if not (isinstance(phase, str) and phase in ALLOWED):
            raise ValueError(f"_phase = {phase!r} is not one of {PHASES}")
        initialized = phase in INITIALIZED
        if isinstance(time, bool) or not isinstance(time, (int, float)) or not math.isfinite(time):
            raise ValueError(f"_time = {time!r} is not a finite number")
        values = {}
        for name in self._saved:
            var = self._by_name[name]
            values[name] = convert(var, state[name])
            if initialized and var.causality == "parameter" and var.check is not None:
                var.check(values[name])  # before initialization fmi2Set* accepts any value of the type too
        pending = self._checked_pending(state["_pending"], phase)
        try:
            derived = self._check_state({k: state[k] for k in self.STATE_KEYS}, values, initialized, float(time))
        except ArithmeticError as exc:
            raise self._no_model(exc, values) from None
        return phase, float(time), values, pending, derived

    def _checked_pending(self, pending: Any, phase: str) -> dict[str, Any]:
        """A state's pending tunables: what ``fmi2Set*`` defers, so tunable parameters only, and only
        after initialization (their values are checked at the next step, as after ``fmi2Set*``)."""
        if not isinstance(pending, dict):
            raise ValueError(f"_pending = {pending!r} is not an object of tunable parameter values")
        if pending and phase not in INITIALIZED:
            raise ValueError(f"_pending = {pending!r} in phase {phase}: parameters are deferred only after "
                             "initialization")
        checked = {}
        for name, value in pending.items():
            var = self._by_name.get(name)
            if var is None or var.causality != "parameter":
                raise ValueError(f"_pending sets {name!r}, which is not a parameter of {self.modelName}")
            if var.variability != "tunable":
                raise ValueError(f"_pending sets {name} = {value!r}, but {name} is a fixed parameter and "
                                 "cannot be set after initialization")
            checked[name] = convert(var, value)
        return checked

    @staticmethod
    def _fmu_state_to_bytes(state: dict[str, Any]) -> bytes:
        return state_format.encode({**state, "_owner": None})

    @staticmethod
    def _fmu_state_from_bytes(data: bytes) -> dict[str, Any]:
        """Never raises (the binary calls it on the class, where no reference can be balanced): an
        unreadable or oversized state becomes a marker that ``_set_fmu_state`` refuses."""
        return state_format.decode(data)

    # -- hooks of the subclasses ---------------------------------------------------------------------
    def _initialize(self) -> None:
        raise NotImplementedError

    def _tuned(self, pending: dict[str, Any]) -> dict[str, Any]:
        """Check the tunable values ``pending`` (``ValueError`` naming a bad one) and return the derived
        attributes built from them (for example the model object); touches nothing."""
        raise NotImplementedError

    def _step(self, current_time: float, step_size: float) -> bool:
        """Advance the state over the step, or refuse (a logged message, False) and keep it."""
        raise NotImplementedError

    def _check_state(self, internal: dict[str, Any], values: dict[str, Any], initialized: bool,
                     time: float) -> dict[str, Any]:
        """The attributes to set for a state being restored (its internal part ``internal`` checked and
        converted, and what is derived from it and the checked ``values``); touches nothing."""
        raise NotImplementedError
