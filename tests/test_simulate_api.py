"""The one-call API and the master under careless or crafted arguments (issue 12; the hostile tester's
findings on the master's side): each refused in one line naming the value and the limit, before any FMU
is instantiated, or run as documented."""
from __future__ import annotations

import numpy as np
import pytest

from ballscrew_cosim.cosim.fmi.fmu import FmuError
from ballscrew_cosim.cosim.fmi.simulate import run_system, simulate_system


def _refused(match: str, *args, **kwargs) -> str:
    with pytest.raises(FmuError) as info:
        simulate_system(*args, **kwargs)
    message = str(info.value)
    assert "\n" not in message and match in message, message
    return message


def test_loop_iterations_without_a_loop_refused(conformance_fmus):
    """Gain -> Integrator -> Gain has no direct-feedthrough cycle (the Integrator's y does not depend on
    u): iterating it would make the fed-back value implicit (measured: y(2) = 0.19753, implicit Euler,
    instead of 0.0625), so the option is refused; without it the explicit recurrence runs."""
    system = ({"a": conformance_fmus["Gain"], "i": conformance_fmus["Integrator"]}, [("i.y", "a.u"), ("a.y", "i.u")])
    values = {"a.k": -1.0, "a.b": 0.0, "i.x0": 1.0}
    _refused("the system has no algebraic loop", *system, start_values=values, step=0.5, stop_time=2.0,
             loop_iterations=50)
    rows = simulate_system(*system, start_values=values, step=0.5, stop_time=2.0)
    assert rows["i.y"].tolist() == [1.0, 0.5, 0.25, 0.125, 0.0625]  # x += h*(-x): (1/2)**k


@pytest.mark.parametrize("value", [float("nan"), float("inf"), -float("inf"), "nan"])
def test_non_finite_real_start_values_refused(conformance_fmus, value):
    _refused("a.k = ", {"a": conformance_fmus["Gain"]}, start_values={"a.k": value}, stop_time=1.0)


def test_an_unknown_enumeration_item_lists_the_items(conformance_fmus):
    message = _refused("is not an item of", {"t": conformance_fmus["Types"]}, start_values={"t.u_enum": "Fastest"})
    assert "Off = 1" in message and "Fast = 3" in message
    rows = simulate_system({"t": conformance_fmus["Types"]}, start_values={"t.u_enum": "2"}, record=["t.y_enum"], stop_time=0.1)
    assert rows["t.y_enum"][0] == 2  # an item's value as text is that value


def test_a_string_that_is_not_utf8_text_refused(conformance_fmus):
    _refused("t.u_string = ", {"t": conformance_fmus["Types"]}, start_values={"t.u_string": "\udcff"})


def test_a_variable_recorded_twice_is_named(conformance_fmus):
    _refused("t.y_real is recorded twice", {"t": conformance_fmus["Types"]}, record=["t.y_real", "t.y_real"])


@pytest.mark.parametrize("start, stop, step", [(1e16, 1.0000000000000002e16, 1.0),
                                               (1e16, 1.000000000000001e16, 3.0)])
def test_a_step_below_the_time_resolution_refused(conformance_fmus, start, stop, step):
    """At t = 1e16 consecutive doubles are 2 s apart: t0 + 1 == t0, and the grid's rounding allowance
    (4 ulps) exceeds a step of 3 s: both ran before, the first with y = 0 instead of 2."""
    _refused("is below the time resolution", {"i": conformance_fmus["Integrator"]}, start_time=start, stop_time=stop, step=step)


@pytest.mark.parametrize("kwargs, match", [
    ({"connections": "a.y"}, "must be a pair of names"),
    ({"connections": [("a.y", "a.u", "x")]}, "must be a pair of names"),
    ({"input": [(0, 1)]}, "must be a numpy structured array or the path of a CSV file"),
])
def test_argument_types_refused(conformance_fmus, kwargs, match):
    _refused(match, {"a": conformance_fmus["Gain"]}, **kwargs)


def test_fmus_must_be_a_mapping(conformance_fmus):
    _refused("must be a mapping of instance names", [conformance_fmus["Gain"]])


def test_numpy_scalars_are_numbers(conformance_fmus):
    result = run_system({"a": conformance_fmus["Gain"]}, step=np.float32(0.25), stop_time=np.float64(1.0), record=["a.y"])
    assert result.completed and result.data["time"].tolist() == [0.0, 0.25, 0.5, 0.75, 1.0]


def test_controlled_steps_shrink_when_the_error_is_nan(conformance_fmus):
    """y = k*u + b = inf (k = u = 1e308): the step doubling's difference inf - inf is NaN, which rejects
    the step and must shrink it (to min_step, where it is accepted). The step-size rule grew it instead
    (NaN > 0 is false), past the stop time, until the FMU refused the step."""
    result = run_system({"a": conformance_fmus["Gain"]}, start_values={"a.u": 1e308, "a.k": 1e308}, step=1e-3,
                        stop_time=0.01, tolerance=1e-3, error_scales={"a.y": 1.0}, min_step=1e-4, max_step=1e-3)
    assert result.completed, result.error
    assert result.data["time"][-1] == 0.01 and np.all(np.diff(result.data["time"]) <= 1e-4 / 2 + 1e-15)
