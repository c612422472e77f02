"""The closed loop as data: the one description that the FMU build, the master and the studies read.

* :data:`COMPONENTS` and :data:`CONNECTIONS`: the instances ``plant`` and ``controller`` and their
  wiring by variable name, ``controller.torque -> plant.torque`` (u of Eq. 6) and
  ``plant.theta -> controller.theta`` (the measured angle); :data:`MODEL_NAMES` and :data:`SSP_NAME`:
  the file names the build writes and the runtime reads (neither imports the other);
* :data:`SIGNALS`: the signal table (column name, unit, FMU output it is read from, plot label and
  SI-to-display scale); it generates the outputs the master records (:data:`RECORD`), the CSV
  columns (:data:`COLUMNS`) and the plot labels;
* :func:`adaptation_gains` and :data:`ADAPTATION_RATES`: the rule for diag(Gamma) of Eq. 10;
* :class:`LoopSetup`: a preset and the choices of a run (controller, trajectory, plant degradation,
  adaptation rate) -> the start values of both FMUs, and the controller they make (for the loop run on
  the ``model`` classes without FMI).

Every parameter a setup does not set keeps the FMU's default, which is the ``model`` default
(:class:`~.params.PlantParams`, :class:`~.control.ControllerParams`). Standard library only; not
bundled into the FMUs (the slaves import only the model modules they use).
"""
from __future__ import annotations

from dataclasses import dataclass, field

from .control import Controller, ControllerMode, ControllerParams, FFCoefficients, model_coefficients
from .params import PlantParams, preset
from .trajectories import PROFILE_INDEX

PLANT, CONTROLLER = "plant", "controller"
#: Instance names, in the master's (Gauss-Seidel) stepping order.
COMPONENTS: tuple[str, ...] = (PLANT, CONTROLLER)
#: ``(output, input)`` pairs by ``instance.variable``.
CONNECTIONS: tuple[tuple[str, str], ...] = ((f"{CONTROLLER}.torque", f"{PLANT}.torque"),
                                             (f"{PLANT}.theta", f"{CONTROLLER}.theta"))
#: The master's own time axis in a recorded run (not an FMU output).
TIME = "time"
#: Model identifier of each instance's FMU; the build writes it as ``<model identifier>.fmu``.
MODEL_NAMES: dict[str, str] = {PLANT: "BallScrewPlant", CONTROLLER: "BallScrewController"}
#: The SSP 1.0 archive of the closed loop, written beside the FMUs.
SSP_NAME = "BallScrewSystem.ssp"
#: The distribution that builds the FMUs and checks them (its version is in every GUID and manifest).
PROJECT = "ballscrew-cosim"


@dataclass(frozen=True)
class Signal:
    """One column of a run's table: ``name`` [``unit``] is the FMU output ``source``
    (``instance.variable``, or :data:`TIME`), or ``source - minus`` if ``minus`` is given. A plot shows
    it as ``scale * value`` under ``label`` in ``display_unit`` (default: ``unit``); ``integer`` columns
    (Boolean outputs) are written as integers."""

    name: str
    unit: str
    source: str
    label: str
    display_unit: str = ""
    scale: float = 1.0
    minus: str | None = None
    integer: bool = False

    @property
    def axis_label(self) -> str:
        """``label [display unit]``, e.g. ``tracking error [nm]``."""
        return f"{self.label} [{self.display_unit or self.unit}]"


_NM = ("nm", 1e9)  # display of nut displacements [m] (the paper's figures are in nm)
#: The signal table, in the order of the CSV columns.
SIGNALS: tuple[Signal, ...] = (
    Signal("time", "s", TIME, "time"),
    Signal("x_ref", "m", f"{CONTROLLER}.x_ref", "desired path", *_NM),
    Signal("x", "m", f"{PLANT}.x", "nut displacement", *_NM),
    Signal("error", "m", f"{CONTROLLER}.x_ref", "tracking error", *_NM, minus=f"{PLANT}.x"),
    Signal("torque", "N.m", f"{CONTROLLER}.torque", "motor torque u"),
    Signal("sticking", "1", f"{PLANT}.sticking", "sticking", integer=True),
    *(Signal(f"w{i}", unit, f"{CONTROLLER}.w{i}", f"feedforward parameter w{i}")
      for i, unit in enumerate(("N.m/rad", "N.m.s/rad", "N.m.s2/rad", "N.m"))),
    Signal("theta", "rad", f"{PLANT}.theta", "screw angle"),
    Signal("theta_error", "rad", f"{CONTROLLER}.error", "angle error theta_d - theta"),
    Signal("friction_torque", "N.m", f"{PLANT}.friction_torque", "friction torque"),
    Signal("p", "rad", f"{PLANT}.p", "reset-integrator state p"),
)
SIGNAL: dict[str, Signal] = {s.name: s for s in SIGNALS}
#: The FMU outputs a run records: every source of the table once, in the table's order.
RECORD: tuple[str, ...] = tuple(dict.fromkeys(path for s in SIGNALS for path in (s.source, s.minus)
                                              if path is not None and path != TIME))
#: CSV columns: ``(name, unit)``.
COLUMNS: tuple[tuple[str, str], ...] = tuple((s.name, s.unit) for s in SIGNALS)

CONTROLLERS = {"pi": ControllerMode.PI, "ff": ControllerMode.PI_FF, "aff": ControllerMode.PI_AFF}


def adaptation_gains(model: PlantParams, amplitude: float, rate: float = 1.0) -> tuple[float, float, float, float]:
    """Default diagonal Gamma of Eq. 10 for a trajectory of ``amplitude`` [m].

    Rule: each ``w_i`` may move by its own design value per second (``rate`` [1/s]) when the error is
    1 % of the amplitude and ``phi_i`` is at its typical size for the move (``theta_d`` of the
    amplitude, ``theta_d'`` of amplitude per second, ``theta_d''`` of amplitude per second squared,
    ``v_c = 1``; ``w3`` moves by the breakaway torque). See the gain sweep in the paper report for the
    range in which the loop stays stable.
    """
    theta_amp = abs(amplitude) / model.lead
    e_ref = 0.01 * theta_amp
    scales = (model.K, model.B + model.Br, model.J, model.breakaway_torque)
    phis = (theta_amp, theta_amp, theta_amp, 1.0)
    gains = [rate * w / (phi * e_ref) for w, phi in zip(scales, phis, strict=True)]
    return gains[0], gains[1], gains[2], gains[3]


#: Default multiplier of :func:`adaptation_gains` per preset, chosen by the rule of the paper report
#: (``ballscrew paper``): the rate of its sweep with the smallest worst-case error among the rates at
#: least a decade below the smallest one at which the loop diverges (dual-mode diverges from 3.16 at
#: 400 nm, table1 from 31.6).
ADAPTATION_RATES = {"table1": 1.0, "dual-mode": 10 ** -0.5}

#: Eq. 14 coefficients the controller starts from (the controller FMU's ``ff_coefficients`` default).
FF_COEFFICIENTS = FFCoefficients.MICRO


@dataclass(frozen=True)
class LoopSetup:
    """The closed loop of one run: plant preset, controller (a key of :data:`CONTROLLERS`), reference
    trajectory (``profile``, ``amplitude`` [m], ``time_scale`` [s]), plant degradation ``plant_scale``
    (factors on the preset; the controller's design model stays the preset, as in the paper's
    poor-model runs) and the multiplier of :func:`adaptation_gains` (``None``: the preset's
    :data:`ADAPTATION_RATES`)."""

    preset: str = "dual-mode"
    controller: str = "aff"
    amplitude: float = 400e-9
    profile: str = "rise-return"
    time_scale: float = 1.0
    plant_scale: dict[str, float] = field(default_factory=dict)
    adaptation_rate: float | None = None

    def design(self) -> PlantParams:
        """The controller's design model (Eq. 14): the preset."""
        return preset(self.preset)

    def plant_params(self) -> PlantParams:
        return self.design().scaled(**self.plant_scale)

    def gains(self) -> tuple[float, float, float, float]:
        """Diagonal Gamma of the PI+AFF controller for this preset and amplitude."""
        design = self.design()  # an unknown preset: the ValueError of preset() naming the known ones
        rate = ADAPTATION_RATES[self.preset] if self.adaptation_rate is None else self.adaptation_rate
        return adaptation_gains(design, self.amplitude, rate)

    def mode(self) -> ControllerMode:
        """The controller mode; ``ValueError`` naming the known controllers."""
        if self.controller not in CONTROLLERS:
            raise ValueError(f"controller {self.controller!r} is unknown (known: {', '.join(CONTROLLERS)})")
        return CONTROLLERS[self.controller]

    def trajectory(self) -> int:
        """The controller FMU's ``trajectory`` index of the profile; ``ValueError`` naming the known ones."""
        if self.profile not in PROFILE_INDEX:
            raise ValueError(f"profile {self.profile!r} is unknown (known: {', '.join(PROFILE_INDEX)})")
        return PROFILE_INDEX[self.profile]

    def controller_params(self) -> ControllerParams:
        """The controller's gains: the :class:`ControllerParams` defaults with this mode and (PI+AFF)
        the adaptation gains."""
        mode = self.mode()
        if mode == ControllerMode.PI_AFF:
            return ControllerParams(mode, gamma=self.gains())
        return ControllerParams(mode)

    def start_values(self) -> dict[str, float | int | bool]:
        """Start values of both FMUs by ``instance.variable``: the plant parameters, the controller's
        design model, mode, trajectory and (PI+AFF) adaptation gains."""
        params, trajectory = self.controller_params(), self.trajectory()
        design, plant = self.design(), self.plant_params()
        values: dict[str, float | int | bool] = {f"{PLANT}.{k}": v for k, v in plant.as_dict().items()}
        values.update({f"{CONTROLLER}.{k}_model": getattr(design, k) for k in ("J", "B", "Br", "Kr", "A")})
        values.update({f"{CONTROLLER}.lead": design.lead, f"{CONTROLLER}.mode": int(params.mode),
                       f"{CONTROLLER}.trajectory": trajectory,
                       f"{CONTROLLER}.amplitude": self.amplitude, f"{CONTROLLER}.time_scale": self.time_scale})
        if params.mode == ControllerMode.PI_AFF:
            values.update({f"{CONTROLLER}.gamma{i}": g for i, g in enumerate(params.gamma)})
        return values

    def make_controller(self) -> Controller:
        """The controller these start values give the controller FMU: :meth:`controller_params`, ``w``
        starting at the design model's Eq. 14 coefficients."""
        return Controller(self.controller_params(), model_coefficients(self.design(), FF_COEFFICIENTS))
