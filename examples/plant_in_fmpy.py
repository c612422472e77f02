"""The plant FMU alone in plain fmpy: a torque table in, stick and slip out.

Run from the project folder after ``make fmu``::

    .venv/bin/python examples/plant_in_fmpy.py

Environment (all optional): ``BALLSCREW_DIST`` the folder of the FMUs (default ``dist``),
``EXAMPLE_STOP_TIME`` [s] (default 2), ``EXAMPLE_OUT`` the folder of the CSV and the PNG (default
``results/examples``). Nothing of this project is imported: fmpy, numpy and matplotlib are enough.
"""
import os
from pathlib import Path

import fmpy
import matplotlib
import numpy as np

matplotlib.use("Agg")  # write a PNG, no window
import matplotlib.pyplot as plt  # noqa: E402

dist = Path(os.environ.get("BALLSCREW_DIST", "dist"))
stop = float(os.environ.get("EXAMPLE_STOP_TIME", "2"))
out = Path(os.environ.get("EXAMPLE_OUT", "results/examples"))
out.mkdir(parents=True, exist_ok=True)

# The dual-mode reading of Table 1: the FMU's defaults are Table 1 as printed, so set Kr and theta0.
Kr, A, theta0 = 160.0, 0.05, 1e-4
breakaway = Kr * (1 + A) * theta0  # [N.m] torque at which the stuck nut breaks away: 0.0168

# A staircase of torques, four equal segments: half the breakaway torque (the nut sticks on the
# friction spring), 1.5x (it breaks away and slips), zero (it slows down and sticks again), -1.5x
# (it slips backwards). Two rows at one time are a step: the second value applies from then on.
levels = [0.5, 1.5, 0.0, -1.5]
edges = np.linspace(0.0, stop, len(levels) + 1)
rows = []
for level, start, end in zip(levels, edges[:-1], edges[1:], strict=True):
    rows += [(start, level * breakaway), (end, level * breakaway)]
torque = np.array(rows, dtype=[("time", "f8"), ("torque", "f8")])

result = fmpy.simulate_fmu(
    dist / "BallScrewPlant.fmu",
    start_values={"Kr": Kr, "theta0": theta0},
    input=torque,
    stop_time=stop,
    output_interval=1e-4,  # the communication step of a Co-Simulation FMU [s]
    output=["x", "omega", "friction_torque", "sticking"],
)

# Columns: time [s], x [m], omega [rad/s], friction_torque [N.m], sticking (True in stick).
np.savetxt(out / "plant_in_fmpy.csv", np.column_stack([result[n] for n in result.dtype.names]),
           delimiter=",", header=",".join(result.dtype.names), comments="", fmt="%.17g")

stick = result["sticking"]
switches = int(np.count_nonzero(np.diff(stick.astype(int))))
print(f"breakaway torque {breakaway:.4g} N.m; in stick {100 * stick.mean():.1f} % of the time, {switches} switches")
print(f"x at the end: {1e9 * result['x'][-1]:.1f} nm")

fig, (ax_x, ax_f) = plt.subplots(2, 1, sharex=True, figsize=(8, 5))
ax_x.plot(result["time"], 1e9 * result["x"], label="nut position")
ax_x.fill_between(result["time"], 0, 1, where=~stick, transform=ax_x.get_xaxis_transform(),
                  color="tab:red", alpha=0.15, label="slip")
ax_x.set_ylabel("x [nm]")
ax_x.legend()
ax_f.plot(result["time"], result["friction_torque"], label="friction torque")
ax_f.step(torque["time"], torque["torque"], where="post", label="motor torque")
ax_f.set_xlabel("time [s]")
ax_f.set_ylabel("[N.m]")
ax_f.legend()
fig.savefig(out / "plant_in_fmpy.png", dpi=100)
print(f"plot: {out / 'plant_in_fmpy.png'}")
