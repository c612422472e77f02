"""The one door of a closed-loop run (``ballscrew run``): either mode, its rows, result and metrics.

:func:`run_loop` runs a :class:`.scenario.Scenario` with fixed steps (no tolerance: a digital
controller sampled at ``1/step``, :func:`.scenario.run_scenario`) or accuracy-controlled steps
(:func:`.controlled_loop.run_controlled_loop`) and returns a :class:`RunReport` whose metrics are
those of the mode: over the rows on the fixed grid, time-weighted over the accepted points.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..fmi.fmu import FmuFile
from ..fmi.result import Result
from .controlled_loop import rms_error_bound, run_controlled_loop, weighted_metrics
from .scenario import Metrics, Scenario, metrics, run_scenario


@dataclass(frozen=True)
class RunReport:
    """One run of a scenario (:func:`run_loop`): its rows, the master's result and the rows' metrics.

    Parameters
    ----------
    scenario : Scenario
        The scenario run.
    rows : numpy.ndarray
        The signal table, a structured array of float64 with the columns of
        :data:`~...model.system.COLUMNS` (``time`` [s], ``x_ref``, ``x`` and ``error`` [m], ``torque``
        [N.m], ...).
    result : Result
        The master's result: steps, ``failure``, logs and, in the controlled mode, the ``summary``.
    metrics : Metrics
        The tracking metrics of ``rows`` (time-weighted in the controlled mode).
    """

    scenario: Scenario
    rows: np.ndarray
    result: Result
    metrics: Metrics

    @property
    def controlled(self) -> bool:
        """Whether the steps were accuracy-controlled."""
        return self.scenario.tolerance is not None

    @property
    def rms_error_bound(self) -> float | None:
        """[m] The estimated numerical error of the RMS tracking error, else ``None``.

        Known in the controlled mode with ``plant.x`` error-scaled (:func:`.controlled_loop.rms_error_bound`):
        the Richardson estimate of the master's ``summary``, an estimate of the bound, not a bound."""
        if not self.controlled or self.result.summary is None:
            return None
        return rms_error_bound(self.result.summary, self.scenario.scales())


def run_loop(scenario: Scenario, plant: FmuFile, controller: FmuFile,
             progress: Callable[[int], None] | None = None, stop: Callable[[], bool] | None = None) -> RunReport:
    """Run the closed loop of ``scenario`` on the FMU files ``plant`` and ``controller``.

    A failed FMI call during the steps ends the run early with ``result.failure`` set (the rows so
    far), as :meth:`.master.Master.run` does.

    Parameters
    ----------
    scenario : Scenario
        The loop and the experiment; with ``scenario.tolerance`` the controlled mode.
    plant, controller : FmuFile
        The two FMU files (opened once; a run instantiates them).
    progress : Callable[[int], None] or None, optional
        Called with the number of steps taken (fixed mode only: the controlled mode's steps are not
        known in advance).
    stop : Callable[[], bool] or None, optional
        Asked between steps; ``True`` ends the run early with the rows so far.

    Returns
    -------
    RunReport
        The rows, the result and the metrics of the mode (time-weighted for variable steps).

    Raises
    ------
    ValueError
        For an unknown preset, controller or profile, plant parameters out of range, or (fixed mode)
        an unknown algorithm (one line).
    ConfigError
        For a step, stop time, tolerance, algorithm (controlled mode) or override the master refuses
        (one line naming it).
    FmiCallError
        For a failed FMI call before the steps (instantiation, start values, initialization).
    """
    if scenario.tolerance is None:
        rows, result = run_scenario(scenario, plant, controller, progress, stop=stop)
        return RunReport(scenario, rows, result, metrics(rows))
    rows, result = run_controlled_loop(scenario, plant, controller, stop=stop)
    return RunReport(scenario, rows, result, weighted_metrics(rows))
