"""The closed loop with accuracy-controlled steps, the metrics of a run with variable steps, and the
numerical error of the RMS tracking error.

:func:`run_controlled_loop` runs the loop of :mod:`...model.system` through :func:`.simulate.run_system`
in the controlled mode (:mod:`.controlled`): ``scenario.step`` the initial step, the rows at the
accepted communication points, the step capped while the plant slips (:data:`REFINE`).

Metrics of a controlled run (:func:`weighted_metrics`) are time-weighted (trapezoid rule over the rows):
the accepted points are dense where the steps are short (the slip phases), and the plain mean over the
points of :func:`.scenario.metrics` would weight those phases more. On a uniform grid the two differ only
by the half weight of the two end points.

Numerical error of the RMS tracking error without a rerun (:func:`rms_error_bound`): the reference
``x_ref`` is a function of time only, so the tracking error ``e = x_ref - x`` deviates from its converged
value ``e*`` exactly as ``x`` does, and by Minkowski's inequality ``|RMS(e) - RMS(e*)| <= RMS(e - e*) =
RMS(x - x*)``, which the master estimates: ``error_estimate["plant.x"]`` times its scale (an estimate of
the bound, not a bound: the companion's Richardson estimate, :mod:`.controlled`). The maximum error, the
time in stick and the switches have no such bound (a breakaway shifted in time moves them by a jump):
a rerun at the finer resolution of :func:`refined` gives each metric's change.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import replace

import numpy as np

from ...model.system import CONNECTIONS, CONTROLLER, PLANT, RECORD
from ..fmi.fmu import FmuFile
from ..fmi.result import Result
from .scenario import Metrics, Scenario, table

#: The controlled loop's refinement (:mod:`.controlled`): the step capped while the plant slips.
REFINE: dict[str, float | None] = {f"{PLANT}.sticking": None}


def run_controlled_loop(scenario: Scenario, plant: FmuFile, controller: FmuFile,
                        stop: Callable[[], bool] | None = None) -> tuple[np.ndarray, Result]:
    """``scenario``'s loop with controlled steps (``scenario.tolerance``, its :meth:`~.Scenario.scales`,
    ``min_step``, ``max_step``; ``scenario.step`` the initial step): the table of the accepted points
    and the result, whose ``summary`` is the controlled mode's. ``ConfigError`` (one line) before any FMU
    is instantiated for a tolerance, a scale or steps it cannot run with."""
    from ..fmi.simulate import run_system

    if scenario.tolerance is None:
        raise ValueError("run_controlled_loop needs a scenario with a tolerance")
    result = run_system({PLANT: plant, CONTROLLER: controller}, CONNECTIONS, scenario.start_values(),
                        start_time=0.0, stop_time=scenario.stop_time, step=scenario.step,
                        algorithm=scenario.algorithm, record=RECORD, stop=stop, tolerance=scenario.tolerance,
                        error_scales=scenario.scales(), min_step=scenario.min_step, max_step=scenario.max_step,
                        refine=REFINE)
    return table(result.data), result


def weighted_metrics(rows: np.ndarray) -> Metrics:
    """:func:`.scenario.metrics` over time instead of over the rows: the RMS error and the time in stick
    weighted by the trapezoid rule over the (variable) communication points; maximum and switches as
    there."""
    t, e = rows["time"], rows["error"]
    stick = rows["sticking"] > 0.5
    dt = np.diff(t)
    weights = np.concatenate(([0.0], dt)) + np.concatenate((dt, [0.0]))  # twice the trapezoid weights
    total = float(np.sum(weights))
    peak = float(np.max(np.abs(e)))
    if not (total > 0.0 and 0.0 < peak < math.inf):  # one row, a zero error or an overflow: as metrics()
        return Metrics(peak, peak, float(np.mean(stick)), int(np.count_nonzero(stick[1:] != stick[:-1])))
    rms = peak * math.sqrt(float(np.sum(weights * (e / peak) ** 2)) / total)
    return Metrics(rms, peak, float(np.sum(weights * stick)) / total, int(np.count_nonzero(stick[1:] != stick[:-1])))


def rms_error_bound(summary, error_scales: Mapping[str, float], output: str = f"{PLANT}.x") -> float | None:
    """[m] The estimated numerical error of the RMS tracking error (module docstring), ``None`` if
    ``output`` (the nut position) is not error-scaled."""
    if output not in error_scales:
        return None
    return summary.error_estimate[output] * error_scales[output]


def refined(scenario: Scenario) -> Scenario:
    """The finer resolution of a convergence check: half the step; in the controlled mode also a tenth
    of the tolerance and half the smallest and largest step (the initial step halved halves the default
    largest step and the slip cap with it: where those caps bind, a tenth of the tolerance alone gives
    no finer run)."""
    def half(h: float | None) -> float | None:
        return None if h is None else h / 2

    tolerance = None if scenario.tolerance is None else scenario.tolerance / 10
    return replace(scenario, step=scenario.step / 2, tolerance=tolerance, min_step=half(scenario.min_step),
                   max_step=half(scenario.max_step))
