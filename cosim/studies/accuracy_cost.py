"""``ballscrew bench``, section "accuracy against cost" (issue 13): fixed and accuracy-controlled
stepping of the PI+AFF 400 nm dual-mode loop over :data:`STOP` s (three slips), each point its wall
time (the least of :data:`REPEATS` runs), its steps and the time-weighted RMS deviation of ``plant.x`` from a fine
reference divided by the amplitude; a log-log plot of both lines.

The reference is a converged run of the project itself: the controlled mode (extrapolated torque,
slip refinement) at tolerance 1e-4 with ``initial = max_step =`` :data:`REFERENCE_STEP` (rows every
``REFERENCE_STEP/2``, slip steps ``REFERENCE_STEP/16``). Its convergence is checked by halving: the
same run at twice the step differs from it by ``reference_halving`` (RMS / amplitude); with the
error of the coupling first order or better, the reference's own error is at most about that, which
the bench reports beside the deviations it measures (they must be well above it to be meaningful).
Deviations are taken on each run's rows, the reference interpolated linearly onto them.
"""
from __future__ import annotations

import math
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..files.plot import plt, save_png
from ..fmi.controlled import StepControl, run_controlled
from ..fmi.fmu import FmuFile
from ..loop.controlled_loop import REFINE
from ..loop.scenario import Scenario, closed_loop

STOP = 1.0  # [s]: slips at about 0.255, 0.439 and 0.574 s
CASE = Scenario(preset="dual-mode", controller="aff", amplitude=400e-9, stop_time=STOP, step=1e-4)
FIXED_STEPS = (2e-4, 1e-4, 5e-5, 2.5e-5, 1e-5)  # [s]
TOLERANCES = (1e-2, 1e-3, 1e-4)
REFERENCE_STEP = 1.25e-5  # [s]
#: The targets of issue 13 (at tolerance 1e-3, scale = the amplitude on plant.x).
TARGET_DEVIATION, TARGET_WALL_RATIO = 2e-3, 5.0


#: Runs per point; the wall time is the least (the machine is shared: the least is the run's own cost).
REPEATS = 2


def _controlled(plant: FmuFile, controller: FmuFile, tolerance: float, step: float, max_step: float | None,
                repeats: int = REPEATS):
    master = closed_loop(replace(CASE, step=step), plant, controller)
    control = StepControl(tolerance, {"plant.x": CASE.amplitude}, step, max_step=max_step, refine=REFINE)
    walls = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = run_controlled(master, control, STOP)
        walls.append(time.perf_counter() - t0)
    return result.data, min(walls), result.summary


def _fixed(plant: FmuFile, controller: FmuFile, step: float):
    master = closed_loop(replace(CASE, step=step), plant, controller)
    walls = []
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        result = master.run(STOP)
        walls.append(time.perf_counter() - t0)
    return result.data, min(walls)


def _deviation(data: np.ndarray, reference: np.ndarray) -> float:
    """Time-weighted RMS (trapezoid rule on the rows) of ``(x - x_ref)/amplitude``."""
    t = data["time"]
    d2 = ((data["plant.x"] - np.interp(t, reference["time"], reference["plant.x"])) / CASE.amplitude) ** 2
    return math.sqrt(float(np.sum(0.5 * np.diff(t) * (d2[1:] + d2[:-1]))) / (t[-1] - t[0]))


def measure(plant: FmuFile, controller: FmuFile) -> dict:
    """Every point of both lines, the reference's halving check and the targets' verdicts."""
    reference, _, _ = _controlled(plant, controller, 1e-4, REFERENCE_STEP, REFERENCE_STEP, 1)
    coarser, _, _ = _controlled(plant, controller, 1e-4, 2 * REFERENCE_STEP, 2 * REFERENCE_STEP, 1)
    fixed = []
    for h in FIXED_STEPS:
        data, wall = _fixed(plant, controller, h)
        fixed.append({"step": h, "wall_s": wall, "steps": len(data) - 1, "deviation": _deviation(data, reference)})
    controlled = []
    for tolerance in TOLERANCES:
        data, wall, summary = _controlled(plant, controller, tolerance, CASE.step, None)
        controlled.append({"tolerance": tolerance, "wall_s": wall, "steps": summary.steps,
                           "rejected_steps": summary.rejected_steps, "deviation": _deviation(data, reference),
                           "error_estimate": summary.error_estimate["plant.x"]})
    base = next(p["wall_s"] for p in fixed if p["step"] == CASE.step)
    target = next(p for p in controlled if p["tolerance"] == 1e-3)
    return {"case": f"PI+AFF, 400 nm, dual-mode, {STOP:g} s", "reference_halving": _deviation(coarser, reference),
            "fixed": fixed, "controlled": controlled,
            "target": {"deviation": target["deviation"], "deviation_target": TARGET_DEVIATION,
                       "wall_ratio": target["wall_s"] / base, "wall_ratio_target": TARGET_WALL_RATIO,
                       "estimate_ratio": target["error_estimate"] / target["deviation"],
                       "met": bool(target["deviation"] <= TARGET_DEVIATION
                                   and target["wall_s"] / base <= TARGET_WALL_RATIO
                                   and 1 / 3 <= target["error_estimate"] / target["deviation"] <= 3)}}


def plot(data: dict, path: Path) -> None:
    """Log-log: RMS deviation / amplitude against wall time, both lines, each point labelled."""
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    for key, label, name, fmt in (("fixed", "fixed step", "step", "{:g} s"),
                                  ("controlled", "controlled (extrapolated torque)", "tolerance", "TOL {:g}")):
        points = data[key]
        ax.loglog([p["wall_s"] for p in points], [p["deviation"] for p in points], "o-", label=label)
        for p in points:
            ax.annotate(fmt.format(p[name]), (p["wall_s"], p["deviation"]), fontsize=7,
                        xytext=(3, 3), textcoords="offset points")
    ax.axhline(TARGET_DEVIATION, color="grey", lw=0.8, ls="--", label="target deviation (TOL 1e-3)")
    ax.set_xlabel("wall time [s]")
    ax.set_ylabel("RMS deviation of x / amplitude")
    ax.set_title(data["case"], fontsize=9)
    ax.legend(fontsize=8)
    save_png(fig, path)
    plt.close(fig)


def markdown(data: dict) -> list[str]:
    """The section's lines for bench.md."""
    t = data["target"]
    lines = ["", f"Accuracy against cost ({data['case']}; reference: controlled, TOL 1e-4, step "
             f"{REFERENCE_STEP:g} s; halving the reference's step changes it by {data['reference_halving']:.2e}):",
             "", "| mode | step / tolerance | wall [s] | steps | RMS deviation / amplitude | estimate |",
             "| --- | ---: | ---: | ---: | ---: | ---: |"]
    lines += [f"| fixed | {p['step']:g} s | {p['wall_s']:.3f} | {p['steps']} | {p['deviation']:.3e} | |"
              for p in data["fixed"]]
    lines += [f"| controlled | {p['tolerance']:g} | {p['wall_s']:.3f} | {p['steps']} (+{p['rejected_steps']} "
              f"rejected) | {p['deviation']:.3e} | {p['error_estimate']:.3e} |" for p in data["controlled"]]
    lines += ["", f"Target (TOL 1e-3): deviation {t['deviation']:.3e} (<= {t['deviation_target']:g}), wall "
              f"{t['wall_ratio']:.2f}x the fixed 1e-4 s run (<= {t['wall_ratio_target']:g}x), estimate "
              f"{t['estimate_ratio']:.2f}x the deviation (1/3..3): {'met' if t['met'] else 'NOT met'}."]
    return lines
