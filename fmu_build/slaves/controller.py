"""The controller (PI, PI+FF, PI+AFF of Eq. 6-10) as an FMI 2.0 Co-Simulation slave.

``torque``, ``error``, ``theta_ref`` and ``x_ref`` are computed when read, from the state at the
current communication point and the current inputs (direct feedthrough, declared in ModelStructure).
"""
from __future__ import annotations

import copy
from collections.abc import Mapping
from typing import Any

from pythonfmu import Boolean, Integer, Real
from pythonfmu.default_experiment import DefaultExperiment

from ...model.control import (
    Controller,
    ControllerParams,
    ControllerState,
    FFCoefficients,
    Reference,
    model_coefficients,
)
from ...model.params import PlantParams, check_value
from ...model.trajectories import PROFILES, make_profile
from .slave import ModelSlave
from .variables import Var, finite, nonnegative, one_of, positive

_TABLE1 = PlantParams()
_DEFAULTS = ControllerParams()  # the gains of Eq. 6-10 and the mode
_MODEL_NAMES = ("J", "B", "Br", "Kr", "A")
_GAMMA_UNITS = ("N.m/(rad3.s)", "N.m.s/rad3", "N.m.s3/rad3", "N.m/(rad.s)")
_W_UNITS = ("N.m/rad", "N.m.s/rad", "N.m.s2/rad", "N.m")
_REF_INPUTS = ("theta_ref_in", "dtheta_ref_in", "ddtheta_ref_in")


def _controller_params(v: Mapping[str, Any]) -> ControllerParams:
    """The gains of Eq. 6-10 from the variable values ``v`` (``ValueError`` naming a bad one)."""
    return ControllerParams(v["mode"], v["Kc"], v["tau"], tuple(v[f"gamma{i}"] for i in range(4)), v["v_c"])


def _reference_at(profile, lead: float, t: float) -> Reference:
    """The reference angle and its derivatives at ``t`` [s]: the nut trajectory over ``lead``."""
    x, v, a = profile.evaluate(t)
    return Reference(x / lead, v / lead, a / lead)


def _model_check(name: str):
    def check(value: float) -> None:
        try:
            check_value(name, value)
        except ValueError as exc:
            raise ValueError(f"{name}_model{str(exc)[len(name):]}") from None
    return check


VARIABLES = (
    Var("theta", Real, "input", "continuous", 0.0, "Measured screw angle", "rad"),
    Var("theta_ref_in", Real, "input", "continuous", 0.0, "External reference angle (external_reference)", "rad"),
    Var("dtheta_ref_in", Real, "input", "continuous", 0.0, "External reference velocity", "rad/s"),
    Var("ddtheta_ref_in", Real, "input", "continuous", 0.0, "External reference acceleration", "rad/s2"),
    Var("torque", Real, "output", "continuous", 0.0, "Motor torque u of Eq. 6", "N.m",
        depends_on=("theta", *_REF_INPUTS)),
    Var("theta_ref", Real, "output", "continuous", 0.0, "Desired screw angle theta_d", "rad",
        depends_on=("theta_ref_in",)),
    Var("x_ref", Real, "output", "continuous", 0.0, "Desired nut displacement lead*theta_d", "m",
        depends_on=("theta_ref_in",)),
    Var("error", Real, "output", "continuous", 0.0, "Tracking error e = theta_d - theta", "rad",
        depends_on=("theta", "theta_ref_in")),
    *(Var(f"w{i}", Real, "output", "continuous", 0.0, f"Feedforward parameter w{i} of Eq. 7", unit)
      for i, unit in enumerate(_W_UNITS)),
    Var("mode", Integer, "parameter", "fixed", int(_DEFAULTS.mode), "0 PI, 1 PI+FF, 2 PI+AFF",
        check=one_of("mode", {0: "PI", 1: "PI+FF", 2: "PI+AFF"})),
    Var("Kc", Real, "parameter", "tunable", _DEFAULTS.Kc, "Proportional gain of Eq. 6 (>= 0)", "N.m/rad",
        check=nonnegative("Kc")),
    Var("tau", Real, "parameter", "tunable", _DEFAULTS.tau, "Eq. 6 as written: u = Kc*e + (1/tau)*integral(e) (> 0)",
        "rad.s/(N.m)", check=positive("tau")),
    *(Var(f"gamma{i}", Real, "parameter", "tunable", _DEFAULTS.gamma[i], f"Adaptation gain of w{i} (Eq. 10, >= 0)",
          unit, check=nonnegative(f"gamma{i}")) for i, unit in enumerate(_GAMMA_UNITS)),
    Var("v_c", Real, "parameter", "fixed", _DEFAULTS.v_c, "Constant of the disturbance compensator (Eq. 7)", "1",
        check=nonnegative("v_c")),
    Var("ff_coefficients", Integer, "parameter", "fixed", int(FFCoefficients.MICRO),
        "Eq. 14 coefficients: 0 micro (J, B+Br, Kr*(1+A)), 1 macro (J, B, Kr)",
        check=one_of("ff_coefficients", {0: "micro", 1: "macro"})),
    Var("w_from_model", Boolean, "parameter", "fixed", True,
        "Start (PI+AFF) or fix (PI+FF) w at the Eq. 14 values of the design model; else w*_start"),
    *(Var(f"w{i}_start", Real, "parameter", "fixed", 0.0, f"Initial w{i} when w_from_model is false", unit,
          check=finite(f"w{i}_start")) for i, unit in enumerate(_W_UNITS)),
    *(Var(f"{n}_model", Real, "parameter", "fixed", getattr(_TABLE1, n), f"Design model {n} (Eq. 14)", unit,
          check=_model_check(n))
      for n, unit in zip(_MODEL_NAMES, ("kg.m2", "N.m.s/rad", "N.m.s/rad", "N.m/rad", "1"), strict=True)),
    Var("lead", Real, "parameter", "fixed", _TABLE1.lead, "Ball-screw lead: x = lead*theta (> 0)", "m/rad",
        check=lambda value: check_value("lead", value)),
    Var("external_reference", Boolean, "parameter", "fixed", False,
        "Take theta_d and its derivatives from the *_ref_in inputs instead of the trajectory"),
    Var("trajectory", Integer, "parameter", "fixed", 0,
        "Reference nut trajectory: " + ", ".join(f"{i} {n}" for i, n in enumerate(PROFILES)),
        check=one_of("trajectory", dict(enumerate(PROFILES)))),
    Var("amplitude", Real, "parameter", "fixed", 25e-9, "Maximum nut displacement of the trajectory", "m",
        check=finite("amplitude")),
    Var("time_scale", Real, "parameter", "fixed", 1.0,
        "Rise time (rise-return), move time (quintic) or period (sine)", "s", check=positive("time_scale")),
    Var("blend", Real, "parameter", "fixed", 0.02, "Half-duration of the rise-return move's turns", "s",
        check=positive("blend")),
    Var("t_start", Real, "parameter", "fixed", 0.0, "Start time of the trajectory", "s",
        check=finite("t_start")),
)


class BallScrewControllerSlave(ModelSlave):
    """Position controller of the ball screw: PI, PI + feedforward, PI + adaptive feedforward."""

    description = ("PI (Eq. 6), PI + feedforward (Eq. 7, Eq. 14) and PI + adaptive feedforward with "
                   "disturbance compensator (Eq. 7-10) for nanometer positioning of a ball screw")
    VARIABLES = VARIABLES
    DEFAULT_EXPERIMENT = DefaultExperiment(start_time=0.0, stop_time=4.0, step_size=1e-4)
    STATE_KEYS = ("controller_state",)  # [integral of e, [w0, w1, w2, w3]]

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.controller = Controller(ControllerParams())
        self.profile = make_profile("rise-return", 25e-9, 1.0)
        self._ref = Reference(0.0, 0.0, 0.0)

    # -- outputs computed on demand ----------------------------------------------------------------
    @property
    def torque(self) -> float:
        return self.controller.torque(self.reference(), self.theta)

    @property
    def theta_ref(self) -> float:
        return self.reference().theta

    @property
    def x_ref(self) -> float:
        return self.lead * self.reference().theta

    @property
    def error(self) -> float:
        return self.reference().theta - self.theta

    w0 = property(lambda self: self.controller.state.psi[0])
    w1 = property(lambda self: self.controller.state.psi[1])
    w2 = property(lambda self: self.controller.state.psi[2])
    w3 = property(lambda self: self.controller.state.psi[3])

    @property
    def controller_state(self) -> list:
        integral, psi = self.controller.state
        return [integral, list(psi)]

    def reference(self) -> Reference:
        if self.external_reference:
            return Reference(self.theta_ref_in, self.dtheta_ref_in, self.ddtheta_ref_in)
        return self._ref

    # -- hooks of the framework ------------------------------------------------------------------------
    def _initialize(self) -> None:
        self.__dict__.update(self._built(self.__dict__, self.time))

    @staticmethod
    def _built(v: Mapping[str, Any], time: float) -> dict[str, Any]:
        """Profile, controller (from its initial psi) and reference at ``time`` from the variable
        values ``v``; touches nothing."""
        profile = make_profile(list(PROFILES)[v["trajectory"]], v["amplitude"], v["time_scale"], v["blend"],
                               v["t_start"])
        model = PlantParams(**{n: v[f"{n}_model"] for n in _MODEL_NAMES}, lead=v["lead"])
        psi0 = (model_coefficients(model, FFCoefficients(v["ff_coefficients"])) if v["w_from_model"]
                else tuple(v[f"w{i}_start"] for i in range(4)))
        return {"profile": profile, "controller": Controller(_controller_params(v), psi0),
                "_ref": _reference_at(profile, v["lead"], time)}

    def _tuned(self, pending) -> dict:
        for name, value in pending.items():
            check = self._by_name[name].check
            if check is not None:
                check(value)
        tuned = copy.copy(self.controller)  # same state, new gains; the current one is kept for a refused step
        tuned.params = _controller_params({**self.__dict__, **pending})
        return {"controller": tuned}

    def _step(self, current_time: float, step_size: float) -> bool:
        end = current_time + step_size
        ref_end = self.reference() if self.external_reference else _reference_at(self.profile, self.lead, end)
        controller = self.controller
        before = controller.state
        controller.advance(ref_end, self.theta, step_size)
        integral, (w0, w1, w2, w3) = controller.state
        # The torque output (computed when read) with the held input must be finite too: Kc*e or a
        # product w_i*phi_i can overflow for finite gains and inputs (e.g. Kc = 1.8e308, e = -10).
        u = controller.torque(ref_end, self.theta)
        if (integral - integral) + (w0 - w0) + (w1 - w1) + (w2 - w2) + (w3 - w3) + (u - u) == 0.0:  # all finite
            self._ref = ref_end
            return True
        controller.state = before
        gains = ", ".join(f"gamma{i} = {g!r}" for i, g in enumerate(controller.params.gamma))
        return self._refuse(f"step from t = {current_time!r} with h = {step_size!r} refused: the controller state "
                            f"or its torque is not finite (integral = {integral!r}, w = {[w0, w1, w2, w3]!r}, "
                            f"torque = {u!r}) for Kc = {controller.params.Kc!r}, tau = {controller.params.tau!r}, "
                            f"{gains}, v_c = {controller.params.v_c!r}, input theta = {self.theta!r} and reference "
                            f"{ref_end.theta!r} rad; the state is unchanged")

    def _check_state(self, internal, values, initialized, time):
        state = internal["controller_state"]
        if not (isinstance(state, list) and len(state) == 2):
            raise ValueError(f"controller_state = {state!r} is not [integral, [w0..w3]]")
        integral, psi = state
        if not (isinstance(psi, list) and len(psi) == 4):
            raise ValueError(f"psi = {psi!r} is not a list of 4 numbers")
        for name, value in (("integral", integral), *((f"w{i}", w) for i, w in enumerate(psi))):
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f"{name} = {value!r} is not a number")
            finite(name)(value)
        if not initialized:
            return {}  # the outputs follow the parameters (fmi2Set* before initialization): no controller yet
        built = self._built(values, time)  # profile, controller and reference around the restored state
        built["controller"].state = ControllerState(float(integral), tuple(float(w) for w in psi))
        return built
