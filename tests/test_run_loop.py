"""The one door of ``ballscrew run`` (``loop.run.run_loop``): either mode's rows, result and metrics in
one report, equal to the mode's own functions; the ``--set`` name rule (``loop.scenario.qualified``)
and the finer resolution of a convergence check (``loop.controlled_loop.refined``)."""
from __future__ import annotations

import numpy as np
import pytest

from ballscrew_cosim.cosim.loop.controlled_loop import refined, run_controlled_loop, weighted_metrics
from ballscrew_cosim.cosim.loop.run import run_loop
from ballscrew_cosim.cosim.loop.scenario import Scenario, metrics, qualified, run_scenario

SHORT = Scenario(amplitude=25e-9, stop_time=0.05, step=1e-3)


def test_fixed_mode_report_is_run_scenario_and_its_metrics(plant_file, controller_file):
    report = run_loop(SHORT, plant_file, controller_file)
    rows, result = run_scenario(SHORT, plant_file, controller_file)
    assert not report.controlled and report.result.completed and result.completed
    assert report.rows.dtype == rows.dtype and len(report.rows) == 51
    for name in rows.dtype.names:
        np.testing.assert_array_equal(report.rows[name], rows[name], err_msg=name)  # bit for bit
    assert report.metrics == metrics(rows)
    assert report.rms_error_bound is None


def test_controlled_mode_report_is_time_weighted_with_its_error_bound(plant_file, controller_file):
    scenario = Scenario(amplitude=25e-9, stop_time=0.05, step=1e-3, tolerance=1e-3)
    report = run_loop(scenario, plant_file, controller_file)
    rows, result = run_controlled_loop(scenario, plant_file, controller_file)
    assert report.controlled and report.result.completed
    for name in rows.dtype.names:
        np.testing.assert_array_equal(report.rows[name], rows[name], err_msg=name)
    assert report.metrics == weighted_metrics(rows) != metrics(rows)  # the rows are not uniform in time
    assert scenario.scales() == {"plant.x": 25e-9}  # the default error scale: the amplitude
    assert report.rms_error_bound == result.summary.error_estimate["plant.x"] * 25e-9 > 0.0


def test_run_scenario_refuses_a_controlled_scenario(plant_file, controller_file):
    with pytest.raises(ValueError, match=r"^tolerance = 0.001: run_scenario steps by scenario.step"):
        run_scenario(Scenario(tolerance=1e-3), plant_file, controller_file)


def test_bare_names_resolve_to_the_one_fmu_that_has_them(plant_file, controller_file):
    fmus = {"plant": plant_file, "controller": controller_file}
    assert qualified("Kc", fmus) == "controller.Kc"
    assert qualified("theta0", fmus) == "plant.theta0"
    assert qualified("plant.anything", fmus) == "plant.anything"  # qualified names are checked by the master
    with pytest.raises(ValueError, match=r"^'lead' is ambiguous \(plant.lead or controller.lead\)$"):
        qualified("lead", fmus)
    with pytest.raises(ValueError, match=r"^no parameter 'Kx' in the plant or the controller FMU$"):
        qualified("Kx", fmus)
    with pytest.raises(ValueError, match="no parameter 'x'"):  # an output is not a parameter or an input
        qualified("x", fmus)


def test_refined_halves_the_steps_and_tightens_the_tolerance_tenfold():
    fixed = refined(Scenario(step=1e-4))
    assert (fixed.step, fixed.tolerance, fixed.min_step, fixed.max_step) == (5e-5, None, None, None)
    controlled = refined(Scenario(step=1e-4, tolerance=1e-3, min_step=1e-8, max_step=1e-2))
    assert (controlled.step, controlled.tolerance, controlled.min_step, controlled.max_step) == (5e-5, 1e-4, 5e-9, 5e-3)
    assert refined(Scenario(step=1e-4, tolerance=1e-3)).max_step is None  # a default stays the default
