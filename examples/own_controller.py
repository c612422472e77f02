"""Your own controller against the project's plant: a PID FMU written with pythonfmu, closed with the
plant FMU through ``simulate_system``, compared with the project's PI on the same reference.

Run from the project folder after ``make fmu``::

    .venv/bin/python examples/own_controller.py                            # PID gains of this file
    .venv/bin/python examples/own_controller.py --kp 125 --ki 20 --kd 0    # the project's PI, step for step

With ``--kd 0`` alone the PID keeps this file's ``--kp`` and ``--ki`` (a PI of other gains); the
project's PI is ``Kc`` = 125 N.m/rad and ``1/tau`` = 20, hence ``--kp 125 --ki 20``.

Environment (all optional): ``BALLSCREW_DIST`` (default ``dist``), ``EXAMPLE_STOP_TIME`` [s]
(default 1), ``EXAMPLE_OUT`` (default ``results/examples``).
"""
import argparse
import os
from pathlib import Path
from typing import Any

import numpy as np
from pythonfmu import FmuBuilder

from ballscrew_cosim.cosim.fmi.simulate import simulate_system

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--kp", type=float, default=2000.0, help="[N.m/rad]")
parser.add_argument("--ki", type=float, default=2e4, help="[N.m/(rad.s)]")
parser.add_argument("--kd", type=float, default=2.0, help="[N.m.s/rad]")
args = parser.parse_args()

dist = Path(os.environ.get("BALLSCREW_DIST", "dist"))
stop = float(os.environ.get("EXAMPLE_STOP_TIME", "1"))
out = Path(os.environ.get("EXAMPLE_OUT", "results/examples"))
out.mkdir(parents=True, exist_ok=True)

# 1. Build the PID FMU from its slave (what `pythonfmu build -f examples/pid_controller.py` does), before
#    any FMU is loaded: a loaded pythonfmu FMU puts its own copy of pythonfmu (without the binaries the
#    builder copies) first on the import path of this process.
pid_fmu = FmuBuilder.build_FMU(Path(__file__).with_name("pid_controller.py"), dest=out)

# 2. A reference: a minimum-jerk move of the nut by 50 nm in 0.2 s, then hold (screw angle = x / lead).
lead, amplitude, move = 1e-3, 50e-9, 0.2
t = np.linspace(0.0, stop, 1001)
s = np.clip(t / move, 0.0, 1.0)
theta_ref = amplitude / lead * (10 * s**3 - 15 * s**4 + 6 * s**5)

# 3. The plant with the dual-mode reading of Table 1 (the FMU's defaults are Table 1 as printed).
plant = {"plant.Kr": 160.0, "plant.theta0": 1e-4}
common: dict[str, Any] = dict(stop_time=stop, step=1e-4, record=["plant.x", "plant.sticking"])


def table(name):
    """The reference as an input table: a structured array with `time` and `instance.variable`."""
    return np.array(list(zip(t, theta_ref, strict=True)), dtype=[("time", "f8"), (name, "f8")])


pid = simulate_system(
    fmus={"plant": dist / "BallScrewPlant.fmu", "pid": pid_fmu},
    connections=[("plant.theta", "pid.theta"), ("pid.torque", "plant.torque")],
    start_values={**plant, "pid.Kp": args.kp, "pid.Ki": args.ki, "pid.Kd": args.kd},
    input=table("pid.theta_ref"), **common)

pi = simulate_system(
    fmus={"plant": dist / "BallScrewPlant.fmu", "controller": dist / "BallScrewController.fmu"},
    connections=[("plant.theta", "controller.theta"), ("controller.torque", "plant.torque")],
    start_values={**plant, "controller.mode": 0, "controller.Kc": 125.0, "controller.tau": 0.05,
                  "controller.external_reference": True},
    input=table("controller.theta_ref_in"), **common)

x_ref = lead * np.interp(pid["time"], t, theta_ref)
rms = {name: float(np.sqrt(np.mean((x_ref - rows["plant.x"]) ** 2))) for name, rows in (("PID", pid), ("PI", pi))}
np.savetxt(out / "own_controller.csv", np.column_stack([pid["time"], x_ref, pid["plant.x"], pi["plant.x"]]),
           delimiter=",", header="time,x_ref,x_pid,x_pi", comments="", fmt="%.17g")
print(f"PID (Kp = {args.kp:g}, Ki = {args.ki:g}, Kd = {args.kd:g}): RMS tracking error {1e9 * rms['PID']:.4f} nm")
print(f"project's PI (Kc = 125, tau = 0.05):  RMS tracking error {1e9 * rms['PI']:.4f} nm")
print(f"in stick throughout: PID {bool(pid['plant.sticking'].all())}, PI {bool(pi['plant.sticking'].all())}")
