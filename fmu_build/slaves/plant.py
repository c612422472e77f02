"""The ball-screw plant as an FMI 2.0 Co-Simulation slave (interface: README, "Plant FMU")."""
from __future__ import annotations

from functools import partial

from pythonfmu import Boolean, Real
from pythonfmu.default_experiment import DefaultExperiment

from ...model.params import PARAMETER_NAMES, PlantParams, check_value
from ...model.plant import Mode, Plant, PlantState
from .slave import ModelSlave
from .variables import Var, finite

_DEFAULTS = PlantParams()  # Table 1 as printed


def _param(name: str, unit: str, variability: str, description: str) -> Var:
    return Var(name, Real, "parameter", variability, getattr(_DEFAULTS, name), description, unit,
               check=partial(check_value, name))


VARIABLES = (
    Var("torque", Real, "input", "continuous", 0.0, "Motor torque u, held over the step", "N.m"),
    Var("theta", Real, "output", "continuous", 0.0, "Screw angle", "rad"),
    Var("omega", Real, "output", "continuous", 0.0, "Screw angular velocity", "rad/s"),
    Var("x", Real, "output", "continuous", 0.0, "Nut displacement lead*theta", "m"),
    Var("friction_torque", Real, "output", "continuous", 0.0,
        "Friction torque F_f: Kr*(1+A)*p + Br*p' in stick (Eq. 2), Kr*theta0*sgn(p) in slip (Eq. 3)", "N.m"),
    Var("p", Real, "output", "continuous", 0.0, "Reset-integrator state (Eq. 1), |p| <= theta0", "rad"),
    Var("sticking", Boolean, "output", "discrete", True, "True in the microdynamic (stick) mode"),
    _param("J", "kg.m2", "fixed", "Rotational inertia of motor armature and ball screw (> 0)"),
    _param("B", "N.m.s/rad", "tunable", "Viscous damping of motor and bearings (>= 0)"),
    _param("Br", "N.m.s/rad", "tunable", "Microdynamic damping coefficient (>= 0)"),
    _param("Kr", "N.m/rad", "tunable", "Microdynamic spring rate (>= 0)"),
    _param("theta0", "rad", "tunable", "Maximum rotation while sticking, reset-integrator limit (> 0)"),
    _param("A", "1", "tunable", "Stiction gradient (>= 0)"),
    _param("lead", "m/rad", "fixed", "Ball-screw lead: nut travel per screw radian (> 0)"),
    Var("theta_start", Real, "parameter", "fixed", 0.0, "Initial screw angle", "rad",
        check=finite("theta_start")),
    Var("omega_start", Real, "parameter", "fixed", 0.0, "Initial screw angular velocity", "rad/s",
        check=finite("omega_start")),
)


class BallScrewPlantSlave(ModelSlave):
    """Ball-screw drive with reset-integrator stick-slip friction, stepped exactly with event location."""

    description = ("Ball-screw drive J*theta'' + B*theta' + F_f = u with Haessig-Friedland reset-integrator "
                   "friction; exact per-mode solution with every stick/slip switch located in the step")
    VARIABLES = VARIABLES
    DEFAULT_EXPERIMENT = DefaultExperiment(start_time=0.0, stop_time=2.0, step_size=1e-4)
    STATE_KEYS = ("state",)  # the PlantState (theta, omega, p, mode); the outputs are read from it

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.plant = Plant(_DEFAULTS)
        self.state = PlantState()

    # -- outputs, read from the state when asked for ------------------------------------------------
    theta = property(lambda self: self.state.theta)
    omega = property(lambda self: self.state.omega)
    p = property(lambda self: self.state.p)
    x = property(lambda self: self.plant.params.lead * self.state.theta)
    friction_torque = property(lambda self: self.plant.friction_torque(self.state))
    sticking = property(lambda self: self.state.mode == Mode.STICK)

    # -- hooks of the framework ------------------------------------------------------------------------
    def _params(self, **overrides) -> PlantParams:
        values = {name: getattr(self, name) for name in PARAMETER_NAMES}
        return PlantParams(**{**values, **overrides})

    def _initialize(self) -> None:
        self.plant = Plant(self._params())
        self.state = self.plant.settle(PlantState(self.theta_start, self.omega_start, 0.0, Mode.STICK), self.torque)

    def _tuned(self, pending) -> dict:
        for name, value in pending.items():
            check_value(name, value)
        params = self._params(**pending)
        # a smaller theta0 takes effect on the next step: settle() clamps p onto the new limit
        return {} if params == self.plant.params else {"plant": Plant(params)}

    def _step(self, current_time: float, step_size: float) -> bool:
        try:
            state = self.plant.advance(self.state, self.torque, step_size)
        except ArithmeticError as exc:  # an overflow on the way: no finite result either
            return self._refuse(self._not_finite(f"{type(exc).__name__}: {exc}", current_time, step_size))
        theta, omega, p, _ = state
        if (theta - theta) + (omega - omega) + (p - p) == 0.0:  # all finite (x - x is NaN for inf and NaN)
            self.state = state
            return True
        return self._refuse(self._not_finite(f"theta = {theta!r}, omega = {omega!r}, p = {p!r}", current_time,
                                             step_size))

    def _not_finite(self, result: str, current_time: float, step_size: float) -> str:
        """The message of a step whose result is not finite, naming the parameters and the rates of
        Eq. 2-4 they set (the last line of defence: whatever the parameter limits, no NaN with fmi2OK)."""
        P = self.plant.params
        parameters = ", ".join(f"{name} = {getattr(P, name)!r}" for name in ("J", "B", "Br", "Kr", "A", "theta0"))
        return (f"step from t = {current_time!r} with h = {step_size!r} and torque = {self.torque!r} refused: the "
                f"result is not finite ({result}) for the parameters {parameters} (rates B/J = {P.B / P.J!r}, "
                f"(B+Br)/J = {(P.B + P.Br) / P.J!r}, Kr*(1+A)/J = {P.K / P.J!r}); the state is unchanged")

    def _check_state(self, internal, values, initialized, time):
        state = internal["state"]
        if not (isinstance(state, (list, tuple)) and len(state) == 4):
            raise ValueError(f"state = {state!r} is not [theta, omega, p, mode]")
        theta, omega, p, mode = state
        if isinstance(mode, bool) or mode not in (-1, 0, 1):
            raise ValueError(f"mode = {mode!r} is not one of -1, 0, 1")
        for name, value in (("theta", theta), ("omega", omega), ("p", p)):
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f"{name} = {value!r} is not a number")
            finite(name)(value)
        restored = {"state": PlantState(float(theta), float(omega), float(p), Mode(mode))}
        if initialized:  # the parameters are checked: build the plant they give
            params = PlantParams(**{name: values[name] for name in PARAMETER_NAMES})
            if abs(p) > params.theta0:
                raise ValueError(f"|p| = {abs(p)!r} exceeds theta0 = {params.theta0!r}")
            restored["plant"] = self.plant if params == self.plant.params else Plant(params)
        return restored
