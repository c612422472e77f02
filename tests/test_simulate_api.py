"""The one-call API and the master under careless or crafted arguments (issue 12; the hostile tester's
findings on the master's side): each refused in one line naming the value and the limit, before any FMU
is instantiated, or run as documented."""
from __future__ import annotations

import numpy as np
import pytest

from ballscrew_cosim.cosim.fmi.errors import ConfigError, CosimError
from ballscrew_cosim.cosim.fmi.simulate import run_system, simulate_system


def _refused(match: str, *args, **kwargs) -> str:
    with pytest.raises(ConfigError) as info:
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
    rows = simulate_system({"t": conformance_fmus["Types"]}, start_values={"t.u_enum": "2"}, record=["t.y_enum"],
                           stop_time=0.1)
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
    _refused("is below the time resolution", {"i": conformance_fmus["Integrator"]}, start_time=start, stop_time=stop,
             step=step)


@pytest.mark.parametrize("kwargs, match", [
    ({"connections": "a.y"}, "must be a list of pairs of names"),
    ({"connections": [("a.y", "a.u", "x")]}, "must be a pair of names"),
    ({"input": [(0, 1)]}, "must be a numpy structured array or the path of a CSV file"),
])
def test_argument_types_refused(conformance_fmus, kwargs, match):
    _refused(match, {"a": conformance_fmus["Gain"]}, **kwargs)


def test_fmus_must_be_a_mapping(conformance_fmus):
    _refused("must be a mapping of instance names", [conformance_fmus["Gain"]])


@pytest.mark.parametrize("kwargs, argument, match", [
    ({"fmus": {"a": None}}, "fmus", "fmus['a'] = None: must be the path of an FMU file"),
    ({"fmus": {1: "Gain"}}, "fmus", "fmus: the key 1 is not a name"),
    ({"connections": None}, "connections", "connections = None: must be a list of pairs of names"),
    ({"record": 5}, "record", "record = 5: must be a list of instance.variable names"),
    ({"record": [None]}, "record", "record: None is not a name"),
    ({"start_values": {1: 2.0}}, "start_values", "start_values: the key 1 is not a name"),
    ({"start_values": [("a.k", 2.0)]}, "start_values", "start_values = [('a.k', 2.0)]: must be a mapping"),
    ({"tolerance": 1e-3, "error_scales": {"a.y": 1.0}, "refine": ["a.y"]}, "refine",
     "refine = ['a.y']: must be a mapping"),
    ({"tolerance": 1e-3, "error_scales": {"a.y": 1.0}, "refine": {"a.y": "big"}}, "refine",
     "refined step of a.y = 'big' s is out of range"),
    ({"tolerance": "small"}, "tolerance", "tolerance = 'small': must be a number or None"),
    ({"algorithm": None}, "algorithm", "algorithm = None: must be a name"),
    ({"stop": 3}, "stop", "stop = 3: must be a function"),
    ({"integer_to_real": "yes"}, "integer_to_real", "integer_to_real = 'yes': must be True or False"),
])
def test_wrong_argument_types_are_config_errors(conformance_fmus, kwargs, argument, match):
    """Issue 21 item 11: each wrong type is the documented ``ConfigError`` (a ``CosimError``) of one line
    naming the argument, not a ``TypeError``, ``AttributeError`` or bare ``ValueError``."""
    arguments = {"fmus": {"a": conformance_fmus["Gain"]}, "stop_time": 1.0, **kwargs}
    if arguments["fmus"] == {1: "Gain"}:
        arguments["fmus"] = {1: conformance_fmus["Gain"]}
    for call in (simulate_system, run_system):
        with pytest.raises(ConfigError) as info:
            call(**arguments)
        assert type(info.value) is ConfigError and isinstance(info.value, CosimError)
        assert match in str(info.value) and "\n" not in str(info.value), str(info.value)
        assert info.value.argument == argument


def test_run_system_and_simulate_system_share_one_signature():
    """One signature (``SystemSpec``'s fields), the same for both functions."""
    import inspect

    from ballscrew_cosim.cosim.fmi.simulate import SystemSpec

    assert inspect.signature(run_system) == inspect.signature(simulate_system) == inspect.signature(SystemSpec)
    assert list(inspect.signature(run_system).parameters)[:3] == ["fmus", "connections", "start_values"]


def test_numpy_scalars_are_numbers(conformance_fmus):
    result = run_system({"a": conformance_fmus["Gain"]}, step=np.float32(0.25), stop_time=np.float64(1.0),
                        record=["a.y"])
    assert result.completed and result.data["time"].tolist() == [0.0, 0.25, 0.5, 0.75, 1.0]


def test_controlled_steps_shrink_when_the_error_is_nan(conformance_fmus):
    """y = k*u + b = inf (k = u = 1e308): the step doubling's difference inf - inf is NaN, which rejects
    the step and must shrink it (to min_step, where it is accepted). The step-size rule grew it instead
    (NaN > 0 is false), past the stop time, until the FMU refused the step."""
    result = run_system({"a": conformance_fmus["Gain"]}, start_values={"a.u": 1e308, "a.k": 1e308}, step=1e-3,
                        stop_time=0.01, tolerance=1e-3, error_scales={"a.y": 1.0}, min_step=1e-4, max_step=1e-3)
    assert result.completed, result.error
    assert result.data["time"][-1] == 0.01 and np.all(np.diff(result.data["time"]) <= 1e-4 / 2 + 1e-15)


@pytest.mark.parametrize("kwargs, argument, match", [
    ({"tolerance": 1e-300}, "tolerance", "tolerance = 1e-300 is out of range (must be at least 1e-12: doubles cannot "
                                         "resolve a smaller error)"),
    ({"tolerance": 1e-3, "min_step": 5e-324}, "min_step",
     "min_step = 5e-324 s is below the time resolution of a run from 0.0 to 0.01 s (must be more than 1.78e-17 s"),
    ({"tolerance": 1e-3, "min_step": 5e-324, "start_time": 1e6, "stop_time": 1e6 + 1.0}, "min_step",
     "(must be more than 3.55e-09 s"),
])
def test_absurd_controlled_settings_refused(conformance_fmus, kwargs, argument, match):
    """Issue 21 item 10: ``tolerance=1e-300, min_step=5e-324`` crawled at ~1e-155 s steps. A tolerance
    below 1e-12 and a minimum step whose half is not above the run's time resolution, 2 x 4 ulps of
    its times (8 * 2.22e-16 * (|start| + |stop|)), are refused before the run, value and limit named."""
    arguments = {"fmus": {"a": conformance_fmus["Gain"]}, "step": 1e-3, "stop_time": 0.01,
                 "error_scales": {"a.y": 1.0}, **kwargs}
    with pytest.raises(ConfigError) as info:
        run_system(**arguments)
    assert match in str(info.value) and info.value.argument == argument, str(info.value)


def test_sane_controlled_settings_near_the_limits_still_run(conformance_fmus):
    """The smallest tolerance and a minimum step just above the resolution run to the stop time."""
    result = run_system({"a": conformance_fmus["Gain"]}, step=1e-3, stop_time=0.01, tolerance=1e-12,
                        error_scales={"a.y": 1.0}, min_step=2e-17, max_step=1e-3)
    assert result.completed and result.data["time"][-1] == 0.01 and result.summary is not None
    assert result.summary.steps == 10 and result.summary.rejected_steps == 0
