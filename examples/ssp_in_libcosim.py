"""The project's SSP in libcosim (libcosimpy) and in this project's master: the same numbers.

``dist/BallScrewSystem.ssp`` holds both FMUs, their two connections, the default experiment and the
``dual-mode`` parameter set. libcosim steps every FMU from the values of the previous step (what this
master calls the Jacobi ordering), so the master runs the archive with ``algorithm="jacobi"``.

Run from the project folder after ``make fmu``::

    .venv/bin/python examples/ssp_in_libcosim.py

Environment (all optional): ``BALLSCREW_DIST`` (default ``dist``), ``EXAMPLE_STOP_TIME`` [s]
(default 4), ``EXAMPLE_OUT`` (default ``results/examples``).
"""
import os
from pathlib import Path

import numpy as np
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
from libcosimpy.CosimObserver import CosimObserver

from ballscrew_cosim.cosim.fmi.simulate import simulate_system
from ballscrew_cosim.cosim.fmi.ssp_reader import read_ssp

dist = Path(os.environ.get("BALLSCREW_DIST", "dist"))
stop = float(os.environ.get("EXAMPLE_STOP_TIME", "4"))
out = Path(os.environ.get("EXAMPLE_OUT", "results/examples"))
out.mkdir(parents=True, exist_ok=True)
ssp = dist / "BallScrewSystem.ssp"
step = 1e-4  # [s], the SSD's step; libcosim counts time in integer nanoseconds
steps = round(stop / step)

# libcosim: the archive as it is, a last-value observer read after every step.
log_output_level(CosimLogLevel.WARNING)  # libcosim logs every FMI call at its default level
execution = CosimExecution.from_ssp_file(str(ssp), round(step * 1e9))
plant = next(s.index for s in execution.slave_infos() if s.name.decode() == "plant")
x_ref = next(v.reference for v in execution.slave_variables(plant) if v.name.decode() == "x")
observer = CosimObserver.create_last_value()
execution.add_observer(observer)
samples = []
for _ in range(steps):
    execution.step()
    samples.append(observer.last_real_values(plant, [x_ref])[0])
x_libcosim = np.array(samples)

# This project's master: the same archive read into the arguments of simulate_system.
with read_ssp(ssp) as system:
    rows = simulate_system(**system.arguments(stop_time=stop, step=step, algorithm="jacobi", record=["plant.x"]))
x_master = rows["plant.x"][1:]  # row 0 is the initial state; libcosim's samples start after one step

deviation = float(np.max(np.abs(x_master - x_libcosim)))
amplitude = float(np.max(np.abs(x_master)))
np.savetxt(out / "ssp_in_libcosim.csv", np.column_stack([rows["time"][1:], x_master, x_libcosim]),
           delimiter=",", header="time,x_master,x_libcosim", comments="", fmt="%.17g")
print(f"{steps} steps of {step:g} s: largest |x_master - x_libcosim| = {deviation:.3g} m "
      f"({deviation / amplitude:.3g} of the largest |x|, {1e9 * amplitude:.1f} nm)")
