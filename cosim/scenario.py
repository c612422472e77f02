"""The closed loop of the paper: plant FMU and controller FMU, run by the master.

Connections: ``controller.torque -> plant.torque`` and ``plant.theta -> controller.theta``. The
preset sets the plant; the controller's design model (Eq. 14) is the preset as well, unless the plant
is degraded with ``plant_scale`` (the poor-model runs keep the controller at the design values).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from ..model.control import ControllerMode
from ..model.params import PlantParams, preset
from ..model.trajectories import PROFILE_INDEX

from .fmu import FmuError, FmuFile
from .master import Algorithm, Component, Master, Result

CONTROLLERS = {"pi": ControllerMode.PI, "ff": ControllerMode.PI_FF, "aff": ControllerMode.PI_AFF}
CONNECTIONS = [("controller.torque", "plant.torque"), ("plant.theta", "controller.theta")]
RECORD = ["controller.x_ref", "plant.x", "controller.error", "controller.torque", "plant.theta",
          "plant.friction_torque", "plant.p", "controller.w0", "controller.w1", "controller.w2",
          "controller.w3", "plant.sticking"]
#: CSV columns: name, unit, source
COLUMNS = [("time", "s"), ("x_ref", "m"), ("x", "m"), ("error", "m"), ("torque", "N.m"), ("sticking", "1"),
           ("w0", "N.m/rad"), ("w1", "N.m.s/rad"), ("w2", "N.m.s2/rad"), ("w3", "N.m"), ("theta", "rad"),
           ("theta_error", "rad"), ("friction_torque", "N.m"), ("p", "rad")]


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
    return tuple(rate * w / (phi * e_ref) for w, phi in zip(scales, phis))


#: Default multiplier of :func:`adaptation_gains` per preset, chosen by the rule of the paper report
#: (``ballscrew paper``): the rate of its sweep with the smallest worst-case error among the rates at
#: least a decade below the smallest one at which the loop diverges (dual-mode diverges from 3.16 at
#: 400 nm, table1 from 31.6).
ADAPTATION_RATES = {"table1": 1.0, "dual-mode": 10 ** -0.5}


@dataclass(frozen=True)
class Scenario:
    """One closed-loop run. Amplitude in metres; ``overrides`` by ``instance.variable`` name."""

    preset: str = "dual-mode"
    controller: str = "aff"
    amplitude: float = 400e-9
    profile: str = "rise-return"
    time_scale: float = 1.0
    stop_time: float = 4.0
    step: float = 1e-4
    algorithm: str = "gauss-seidel"
    plant_scale: dict[str, float] = field(default_factory=dict)
    overrides: dict[str, float] = field(default_factory=dict)
    adaptation_rate: float | None = None  # None: ADAPTATION_RATES of the preset

    def design(self) -> PlantParams:
        return preset(self.preset)

    def plant_params(self) -> PlantParams:
        return self.design().scaled(**self.plant_scale)

    def gains(self) -> tuple[float, float, float, float]:
        """Diagonal Gamma of the PI+AFF controller for this preset and amplitude."""
        rate = ADAPTATION_RATES[self.preset] if self.adaptation_rate is None else self.adaptation_rate
        return adaptation_gains(self.design(), self.amplitude, rate)

    def start_values(self) -> dict[str, float | int | bool]:
        if self.controller not in CONTROLLERS:
            raise FmuError(f"controller {self.controller!r} is unknown (known: {', '.join(CONTROLLERS)})")
        if self.profile not in PROFILE_INDEX:
            raise FmuError(f"profile {self.profile!r} is unknown (known: {', '.join(PROFILE_INDEX)})")
        design, plant = self.design(), self.plant_params()
        values: dict[str, float | int | bool] = {f"plant.{k}": v for k, v in plant.as_dict().items()}
        values.update({f"controller.{k}_model": getattr(design, k) for k in ("J", "B", "Br", "Kr", "A")})
        values.update({"controller.lead": design.lead, "controller.mode": int(CONTROLLERS[self.controller]),
                       "controller.trajectory": PROFILE_INDEX[self.profile],
                       "controller.amplitude": self.amplitude, "controller.time_scale": self.time_scale})
        if self.controller == "aff":
            values.update({f"controller.gamma{i}": g for i, g in enumerate(self.gains())})
        values.update(self.overrides)
        return values


def run_scenario(scenario: Scenario, plant_fmu: FmuFile, controller_fmu: FmuFile,
                 progress: Callable[[int], None] | None = None) -> tuple[np.ndarray, Result]:
    """Run ``scenario``; return the table of :data:`COLUMNS` (a structured array) and the raw result."""
    master = Master([Component("plant", plant_fmu), Component("controller", controller_fmu)], CONNECTIONS,
                    scenario.step, Algorithm(scenario.algorithm), scenario.start_values(), RECORD)
    result = master.run(scenario.stop_time, progress=progress)
    return table(result.data, scenario.design().lead), result


def table(data: np.ndarray, lead: float) -> np.ndarray:
    """The recorded FMU outputs as the CSV table: nut error ``x_ref - x`` [m] among them."""
    out = np.zeros(len(data), dtype=[(name, "f8") for name, _ in COLUMNS])
    out["time"] = data["time"]
    out["x_ref"], out["x"] = data["controller.x_ref"], data["plant.x"]
    out["error"] = data["controller.x_ref"] - data["plant.x"]
    out["torque"], out["sticking"] = data["controller.torque"], data["plant.sticking"]
    for i in range(4):
        out[f"w{i}"] = data[f"controller.w{i}"]
    out["theta"], out["theta_error"] = data["plant.theta"], data["controller.error"]
    out["friction_torque"], out["p"] = data["plant.friction_torque"], data["plant.p"]
    return out


@dataclass(frozen=True)
class Metrics:
    rms_error: float  # [m]
    max_error: float  # [m]
    stick_fraction: float  # [1]
    switches: int


def metrics(rows: np.ndarray) -> Metrics:
    """RMS and maximum of the nut tracking error, time in stick, number of stick/slip switches."""
    e = rows["error"]
    stick = rows["sticking"] > 0.5
    peak = float(np.max(np.abs(e)))
    rms = peak * float(np.sqrt(np.mean((e / peak) ** 2))) if 0.0 < peak < math.inf else peak  # no overflow
    return Metrics(rms, peak, float(np.mean(stick)), int(np.count_nonzero(stick[1:] != stick[:-1])))


def write_csv(rows: np.ndarray, path: Path, note: str | None = None) -> None:
    """CSV with a header line ``name [unit]``; ``note`` (e.g. where a failed run stopped) ends the file
    as a comment line."""
    path.parent.mkdir(parents=True, exist_ok=True)
    header = ",".join(f"{name} [{unit}]" for name, unit in COLUMNS)
    fmt = ["%.17g"] * len(COLUMNS)
    fmt[[n for n, _ in COLUMNS].index("sticking")] = "%d"
    with open(path, "w") as f:
        f.write(header + "\n")
        np.savetxt(f, rows.view((np.float64, len(COLUMNS))) if len(rows) else np.empty((0, len(COLUMNS))),
                   delimiter=",", fmt=fmt)
        if note:
            f.write(f"# {note}\n")


def read_csv(path: Path) -> np.ndarray:
    with open(path) as f:
        names = [h.split(" [")[0] for h in f.readline().strip().split(",")]
    data = np.loadtxt(path, delimiter=",", skiprows=1, comments="#", ndmin=2)
    return np.rec.fromarrays(data.T, names=names) if data.size else np.zeros(0, dtype=[(n, "f8") for n in names])


