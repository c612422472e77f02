"""A study in the accuracy-controlled mode: the default scenario (PI+AFF, 400 nm, dual-mode) at a
fixed step and at two tolerances, each controlled run with the error estimate of its summary.

The fixed mode is a digital controller sampled at 1/step; the controlled mode approximates the
continuous-time loop, and its summary estimates the RMS deviation of ``plant.x`` from the converged
solution, divided by the error scale (here the amplitude): an estimate, not a bound. By Minkowski's
inequality the numerical error of the RMS tracking error is at most that deviation (``x_ref`` depends
on time only), so the estimate times the scale also estimates it.

Run from the project folder after ``make fmu``::

    .venv/bin/python examples/accuracy_study.py

Environment (all optional): ``BALLSCREW_DIST`` (default ``dist``), ``EXAMPLE_STOP_TIME`` [s]
(default 4), ``EXAMPLE_OUT`` (default ``results/examples``).
"""
import json
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from ballscrew_cosim.cosim.fmi.simulate import run_system
from ballscrew_cosim.cosim.fmi.ssp_reader import read_ssp

dist = Path(os.environ.get("BALLSCREW_DIST", "dist"))
stop = float(os.environ.get("EXAMPLE_STOP_TIME", "4"))
out = Path(os.environ.get("EXAMPLE_OUT", "results/examples"))
out.mkdir(parents=True, exist_ok=True)
amplitude = 400e-9  # [m], the SSP's controller.amplitude


def rms(values, t):
    """Time-weighted RMS (trapezoid rule): the controlled mode's rows are not equally spaced."""
    return float(np.sqrt(np.sum(0.5 * np.diff(t) * (values[1:] ** 2 + values[:-1] ** 2)) / (t[-1] - t[0])))


summaries = {}
print(f"{'mode':<22} {'steps':>15} {'wall [s]':>9} {'RMS error [nm]':>15} {'estimate [nm]':>14}")
with read_ssp(dist / "BallScrewSystem.ssp") as system:  # the FMUs, connections and dual-mode start values
    for tolerance in (None, 1e-2, 1e-3):
        controlled: dict[str, Any] = ({} if tolerance is None
                                      else {"tolerance": tolerance, "error_scales": {"plant.x": amplitude}})
        began = time.perf_counter()
        result = run_system(**system.arguments(stop_time=stop, step=1e-4, record=["plant.x", "controller.x_ref"]),
                            **controlled)
        wall = time.perf_counter() - began
        if result.error:
            raise SystemExit(result.error)
        rows = result.data
        error = rms(rows["controller.x_ref"] - rows["plant.x"], rows["time"])
        if tolerance is None:
            print(f"{'fixed, step 1e-4 s':<22} {len(rows) - 1:>15} {wall:>9.2f} {1e9 * error:>15.4f} {'':>14}")
            continue
        summary = result.summary.as_dict()  # {"steps", "rejected_steps", "error_estimate": {name: value}}
        estimate = summary["error_estimate"]["plant.x"]  # RMS deviation of plant.x / its scale
        steps = f"{summary['steps']} (+{summary['rejected_steps']})"
        print(f"{f'controlled, TOL {tolerance:g}':<22} {steps:>15} {wall:>9.2f} {1e9 * error:>15.4f} "
              f"{1e9 * estimate * amplitude:>14.4f}")
        summaries[f"{tolerance:g}"] = summary
        np.savetxt(out / f"accuracy_tol{tolerance:g}.csv", np.column_stack([rows["time"], rows["plant.x"]]),
                   delimiter=",", header="time,plant.x", comments="", fmt="%.17g")
(out / "accuracy_study.json").write_text(json.dumps(summaries, indent=1))  # the summaries, by tolerance
