"""The closed loop of ``ballscrew run`` in the accuracy-controlled mode, the metrics of a run with
variable steps, and the numerical error of each metric.

Modes: without a tolerance :func:`.scenario.run_scenario` steps by ``h`` (the fixed-rate mode: a
digital controller sampled at ``1/h``, unchanged); with one, :func:`run_controlled_loop` runs the same
loop (:mod:`..model.system`) through :func:`.simulate.run_system` in the controlled mode
(:mod:`.controlled`), ``step`` the initial step, the rows at the accepted communication points.

Metrics of a controlled run (:func:`weighted_metrics`) are time-weighted (trapezoid rule over the rows):
the accepted points are dense where the steps are short (the slip phases), and the plain mean over the
points of :func:`.scenario.metrics` would weight those phases more. On a uniform grid the two differ only
by the half weight of the two end points.

Numerical error of the RMS tracking error without a rerun (:func:`rms_error_bound`): the reference
``x_ref`` is a function of time only, so the tracking error ``e = x_ref - x`` deviates from its converged
value ``e*`` exactly as ``x`` does, and by Minkowski's inequality ``|RMS(e) - RMS(e*)| <= RMS(e - e*) =
RMS(x - x*)``, which the master estimates: ``error_estimate["plant.x"]`` times its scale (the
companion's Richardson estimate, within a factor 3 of the true deviation where measured: 0.97x-1.32x on
the 400 nm case, 0.55x-2.8x over all the settings measured, see :mod:`.controlled`: an estimate of the
bound, not a bound). The maximum error, the time in stick and the switches have no such bound (a
breakaway shifted in time moves them by a jump): ``--check-convergence`` reruns finer (:func:`refined`)
and gives each metric's change.
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from ...model.system import CONNECTIONS, CONTROLLER, PLANT, RECORD

from ..fmi.fmu import FmuFile
from ..fmi.result import Result
from .scenario import Metrics, Scenario, table


#: The controlled loop's refinement (:mod:`.controlled`): the step capped while the plant slips.
REFINE = {f"{PLANT}.sticking": None}


def run_controlled_loop(scenario: Scenario, plant: FmuFile, controller: FmuFile, tolerance: float,
                        error_scales: dict[str, float], min_step: float | None = None,
                        max_step: float | None = None, stop=None) -> tuple[np.ndarray, Result]:
    """``scenario``'s loop with controlled steps (``scenario.step`` the initial step): the table of the
    accepted points and the result, whose ``summary`` is the controlled mode's. ``FmuError`` (one line)
    before any FMU is instantiated for a tolerance, a scale or steps it cannot run with."""
    from ..fmi.simulate import run_system

    result = run_system({PLANT: plant, CONTROLLER: controller}, CONNECTIONS, scenario.start_values(),
                        start_time=0.0, stop_time=scenario.stop_time, step=scenario.step,
                        algorithm=scenario.algorithm, record=RECORD, stop=stop, tolerance=tolerance,
                        error_scales=error_scales, min_step=min_step, max_step=max_step, refine=REFINE)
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


def rms_error_bound(summary, error_scales: dict[str, float], output: str = f"{PLANT}.x") -> float | None:
    """[m] The estimated numerical error of the RMS tracking error (module docstring), ``None`` if
    ``output`` (the nut position) is not error-scaled."""
    if output not in error_scales:
        return None
    return summary.error_estimate[output] * error_scales[output]


def refined(scenario: Scenario, tolerance: float | None) -> tuple[Scenario, float | None]:
    """The resolution of ``--check-convergence``: half the step, and in the controlled mode also a tenth
    of the tolerance (the initial step halved halves the default largest step and the slip cap with it:
    at the tolerances of ``make run`` those caps bind, and a tenth of the tolerance alone changed the
    RMS error by 5e-4 nm while its estimated error was 0.53 nm: the rerun was no finer)."""
    return replace(scenario, step=scenario.step / 2), (None if tolerance is None else tolerance / 10)
