"""Conformance of the general master (issue 12, items 1-7) on test FMUs the suite builds itself.

The FMUs (``tests/conformance/``, described in its README) are tiny C FMUs compiled with ``cc`` once
per session; the first tests check the FMUs themselves (``validate_fmu``, their statuses, refusals
and states, through fmpy's ``FMU2Slave``). Each master case is then compared with
``fmpy.simulate_fmu`` where fmpy can run it (one FMU: fmpy is given ``step_size`` and
``output_interval`` equal to the step, since it otherwise widens the interval to at most 1000 points),
else with the analytic result. Where the master and fmpy or the analytic recurrence do the same
floating-point operations the comparison is exact equality (said at each test); the tolerance of any
other is stated with the deviation achieved.
"""
from __future__ import annotations

import math

import fmpy
import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import fmi2LastSuccessfulTime, fmi2Terminated
from fmpy.validation import validate_fmu

from ballscrew_cosim.cosim.fmi.errors import ConfigError, CosimError, FmiCallError
from ballscrew_cosim.cosim.fmi.fmu import FmuFile
from ballscrew_cosim.cosim.fmi.simulate import run_system, simulate_system
from tests.conformance.build import MODELS, BuildError, build_all, build_fmu

TYPES = ("real", "int", "bool", "string", "enum")  # the suffixes of the Types model's variables
DTYPES = {"real": "f8", "int": "i4", "bool": "?", "string": "O", "enum": "i4"}
#: Values of every type, and other ones, for the Types model (Enumeration Mode: Off 1, Slow 2, Fast 3).
VALUES = {"real": -2.75, "int": -7, "bool": True, "string": "grüße, 'quoted' text", "enum": 3}
OTHER = {"real": 0.125, "int": 41, "bool": False, "string": "other", "enum": 1}


@pytest.fixture(scope="module")
def fmus(conformance_fmus):
    """Model name -> FMU path as text."""
    return {name: str(path) for name, path in conformance_fmus.items()}


def fmpy_run(path: str, step: float, **options) -> np.ndarray:
    return fmpy.simulate_fmu(path, step_size=step, output_interval=step, **options)


def assert_equals_fmpy(rows: np.ndarray, reference: np.ndarray, instance: str) -> None:
    """The times and every column fmpy recorded (``instance.<name>`` here) equal, dtypes included."""
    assert rows["time"].tolist() == reference["time"].tolist()
    for name in reference.dtype.names[1:]:
        mine = rows[f"{instance}.{name}"]
        assert mine.dtype == reference[name].dtype, name
        assert mine.tolist() == reference[name].tolist(), name


def one_line(exc_info) -> str:
    message = str(exc_info.value)
    assert "\n" not in message
    return message


# ---- the test FMUs ---------------------------------------------------------------------------------

@pytest.mark.parametrize("model", MODELS)
def test_each_fmu_passes_fmpy_validation(fmus, model):
    assert validate_fmu(fmus[model]) == []


def test_the_build_is_reproducible(fmus, tmp_path):
    again = build_all(tmp_path)
    assert {m: p.read_bytes() for m, p in again.items()} == {m: open(fmus[m], "rb").read() for m in MODELS}


def test_a_model_that_does_not_compile_is_an_error(tmp_path):
    with pytest.raises(BuildError, match="Gain: .* exited 1"):
        build_fmu("Gain", tmp_path, cc="false")
    assert list(tmp_path.iterdir()) == []  # the staging folder is gone


@pytest.fixture
def instance(fmus):
    """``open(model)``: an instance (fmi2Instantiate with a captured log) of a test FMU; freed after."""
    opened = []

    def open_(model: str, start: float = 0.0, stop: float | None = 10.0, initialize: bool = True):
        fmu = FmuFile(fmus[model])
        inst = fmu.instantiate(model)
        opened.append((fmu, inst))
        if initialize:
            inst.slave.setupExperiment(startTime=start, stopTime=stop)
            inst.slave.enterInitializationMode()
            inst.slave.exitInitializationMode()
        return inst

    yield open_
    for fmu, inst in opened:
        inst.free()
        fmu.close()


def test_stair_asks_to_terminate_at_9(instance):
    """fmi2DoStep from 8.8 s returns fmi2Discard, fmi2Terminated is true and the last successful time
    is the event at 9 s exactly; a further step is refused with a logged message."""
    inst, h = instance("Stair"), 0.2
    counter = inst.vr("counter")
    for k in range(44):
        inst.slave.doStep(k * h, h)
    assert inst.slave.getInteger([counter]) == [9]
    with pytest.raises(FMICallException) as failed:
        inst.slave.doStep(44 * h, h)
    assert failed.value.status == 2  # fmi2Discard
    assert inst.slave.getBooleanStatus(fmi2Terminated) is True
    assert inst.slave.getRealStatus(fmi2LastSuccessfulTime) == 9.0
    assert inst.slave.getInteger([counter]) == [10]
    with pytest.raises(FMICallException):
        inst.slave.doStep(9.0, h)
    assert inst.last_message() == "fmi2DoStep: not allowed in the phase 'step failed'"


def _refusals(inst):
    """Calls the Gain FMU (k, b fixed parameters; u input; y output; stop time 10 s) must refuse after
    initialization: (call, the message it logs)."""
    s, k, y = inst.slave, inst.vr("k"), inst.vr("y")
    return [
        (lambda: s.setReal([k], [3.0]), "fmi2SetReal: variable k cannot be set in the phase 'step complete'"),
        (lambda: s.setReal([y], [3.0]), "fmi2SetReal: variable y is an output: it cannot be set"),
        (lambda: s.getInteger([y]), "fmi2GetInteger: variable y (value reference 3) is Real, not Integer"),
        (lambda: s.getReal([99]), "fmi2GetReal: unknown value reference 99 (at most 3)"),
        (lambda: s.doStep(0.5, 0.1), "fmi2DoStep(0.5, 0.10000000000000001): currentCommunicationPoint differs "
                                     "from the FMU's time (FMU time 0, stop time 10)"),
        (lambda: s.doStep(0.0, 10.5), "fmi2DoStep(0, 10.5): the step ends after the stop time given to "
                                      "fmi2SetupExperiment (FMU time 0, stop time 10)"),
        (lambda: s.doStep(0.0, 0.0), "fmi2DoStep(0, 0): communicationStepSize must be > 0 and the step end finite "
                                     "(FMU time 0, stop time 10)"),
        (lambda: s.enterInitializationMode(), "fmi2EnterInitializationMode: not allowed in the phase 'step complete'"),
    ]


@pytest.mark.parametrize("case", range(8))
def test_the_fmus_refuse_bad_calls_with_a_logged_message(instance, case):
    inst = instance("Gain")
    call, message = _refusals(inst)[case]
    with pytest.raises(FMICallException) as refused:
        call()
    assert refused.value.status == 3  # fmi2Error
    assert inst.last_message() == message
    assert inst.log[-1].status == "error"
    inst.slave.doStep(0.0, 0.1)  # nothing changed: the instance is still usable
    assert inst.slave.getReal([inst.vr("y")]) == [0.5]


def test_the_fmus_refuse_calls_before_initialization_and_bad_values(instance):
    types = instance("Types", initialize=False)
    s = types.slave
    for call, message in [
        (lambda: s.getReal([types.vr("y_real")]), "fmi2GetReal: not allowed in the phase 'instantiated'"),
        (lambda: s.doStep(0.0, 0.1), "fmi2DoStep: not allowed in the phase 'instantiated'"),
        (lambda: s.setInteger([types.vr("u_enum")], [4]), "fmi2SetInteger: 4 for u_enum is not an item value (1..3)"),
        (lambda: s.setString([types.vr("u_string")], ["x" * 64]),
         "fmi2SetString: a string of 64 bytes for u_string (at most 63)"),
        (lambda: s.setReal([types.vr("u_real"), types.vr("y_real")], [1.0, 2.0]),
         "fmi2SetReal: variable y_real is an output: it cannot be set"),
    ]:
        with pytest.raises(FMICallException):
            call()
        assert types.last_message() == message
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    # the refused two-value set applied neither value
    assert s.getReal([types.vr("y_real")]) == [0.0]


def test_fmu_states_round_trip_and_refuse_another_model(instance):
    """Integrator (x += h*u): get/set and serialize/deserialize the FMU state; Gain's state is refused."""
    inst = instance("Integrator")
    s, y = inst.slave, inst.vr("y")
    for k in range(3):
        s.doStep(k * 0.25, 0.25)
    state = s.getFMUstate()
    blob = s.serializeFMUstate(state)
    s.doStep(0.75, 0.25)
    assert s.getReal([y]) == [1.0]
    s.setFMUstate(state)
    s.freeFMUstate(state)
    assert s.getReal([y]) == [0.75]
    s.doStep(0.75, 0.25)  # the time came back too
    fresh = instance("Integrator", stop=None)
    restored = fresh.slave.deSerializeFMUstate(blob)
    fresh.slave.setFMUstate(restored)
    fresh.slave.freeFMUstate(restored)
    assert fresh.slave.getReal([y]) == [0.75]
    gain = instance("Gain")
    with pytest.raises(FMICallException):
        gain.slave.deSerializeFMUstate(blob)
    assert gain.last_message().startswith("fmi2DeSerializeFMUstate: size ")


def test_reset_gives_a_fresh_instance(instance):
    inst = instance("Clock", start=0.5, stop=2.0)
    s = inst.slave
    for k in range(5):
        s.doStep(0.5 + k * 0.1, 0.1)
    assert s.getInteger([inst.vr("count")]) == [2]
    s.reset()
    s.setupExperiment(startTime=0.5, stopTime=2.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    assert (s.getInteger([inst.vr("count"), inst.vr("quarter")]), s.getBoolean([inst.vr("tick")])) == ([0, 1], [False])


# ---- item 1: every type ----------------------------------------------------------------------------

def test_every_type_is_recorded_with_its_dtype_like_fmpy(fmus):
    """Parameters and inputs of every type set as start values; the outputs recorded by default, in
    modelDescription order with their dtypes; equal to fmpy's columns (fmpy records no String: those
    are compared with the text set)."""
    start = {f"{role}_{t}": VALUES[t] if role == "u" else OTHER[t] for role in ("p", "u") for t in TYPES}
    rows = simulate_system({"t": fmus["Types"]}, start_values={f"t.{n}": v for n, v in start.items()},
                           stop_time=1.0, step=0.25)
    assert rows.dtype.names == ("time", *(f"t.{r}_{t}" for r in ("y", "q") for t in TYPES))
    for t in TYPES:
        assert rows[f"t.y_{t}"].dtype == np.dtype(DTYPES[t])
        assert rows[f"t.y_{t}"].tolist() == [VALUES[t]] * 5
        assert rows[f"t.q_{t}"].tolist() == [OTHER[t]] * 5
    assert all(type(v) is str for v in rows["t.y_string"])
    reference = fmpy_run(fmus["Types"], 0.25, stop_time=1.0,
                         start_values={n: v for n, v in start.items() if not n.endswith("string")})
    assert_equals_fmpy(rows, reference, "t")


@pytest.mark.parametrize("variable, value, expected", [
    ("p_real", 1e-300, 1e-300), ("p_real", -3, -3.0), ("p_int", -2**31, -2**31), ("p_int", 2**31 - 1, 2**31 - 1),
    ("p_bool", True, True), ("p_bool", False, False), ("p_bool", 1, True), ("p_bool", 0, False),
    ("p_bool", "true", True), ("p_bool", "false", False), ("p_bool", "1", True), ("p_bool", "0", False),
    ("p_string", "", ""), ("p_string", "text with spaces, 'quotes' and ü", "text with spaces, 'quotes' and ü"),
    ("p_enum", 1, 1), ("p_enum", 3, 3), ("p_enum", "Off", 1), ("p_enum", "Slow", 2), ("p_enum", "Fast", 3),
])
def test_start_values_of_each_type(fmus, variable, value, expected):
    """The parameter set (String as text, Enumeration by value or item name, Boolean as true/false/1/0),
    seen in the output that follows it and recorded itself."""
    suffix = variable[2:]
    rows = simulate_system({"t": fmus["Types"]}, start_values={f"t.{variable}": value}, stop_time=0.5, step=0.25,
                           record=[f"t.q_{suffix}", f"t.{variable}"])
    for column in (f"t.q_{suffix}", f"t.{variable}"):
        assert rows[column].dtype == np.dtype(DTYPES[suffix])
        assert rows[column].tolist() == [expected] * 3
        assert all(type(v) is type(expected) for v in rows[column].tolist())


@pytest.mark.parametrize("variable, value, message", [
    ("p_enum", 4, "t.p_enum = 4 is not an item of Mode (items: Off = 1, Slow = 2, Fast = 3)"),
    ("p_enum", "Medium", "t.p_enum"),
    ("p_bool", "yes", "t.p_bool"),
    ("p_bool", 2, "t.p_bool"),
    ("p_string", 3, "t.p_string = 3 is not a valid String (must be text)"),
    ("p_int", 2**31, "t.p_int"),
    ("p_int", 1.5, "t.p_int"),
    ("p_real", "abc", "t.p_real"),
    ("y_real", 1.0, "'t.y_real' cannot be set: causality 'output' (parameters and inputs can)"),
])
def test_bad_start_values_are_refused_in_one_line(fmus, variable, value, message):
    with pytest.raises(ConfigError) as refused:
        simulate_system({"t": fmus["Types"]}, start_values={f"t.{variable}": value}, stop_time=0.5, step=0.25)
    assert message in one_line(refused)
    assert repr(value) in str(refused.value) or variable.startswith("y")


def test_a_fed_back_source_feeding_two_fmus_is_extrapolated_once_for_each(fmus):
    """Jacobi in the controlled mode, the fed-back inputs extrapolated to the middle of each step: the
    Integrator's ``y = t`` (``u = 1``) feeds two Gains (``y = 2 u + 0.5``). Each Gain's input over a step
    is the source's value extrapolated once, exactly the step's midpoint for this linear source; the
    extrapolation written into the source's buffer for the first Gain and not put back gave the second
    one the value extrapolated twice."""
    result = run_system({"i": fmus["Integrator"], "g1": fmus["Gain"], "g2": fmus["Gain"]},
                        [("i.y", "g1.u"), ("i.y", "g2.u")], stop_time=1.0, step=0.25, algorithm="jacobi",
                        tolerance=1e-3, error_scales={"g1.y": 1.0, "g2.y": 1.0}, start_values={"i.u": 1.0},
                        record=["i.y", "g1.y", "g2.y"])
    t, g1, g2 = (result.data[name] for name in ("time", "g1.y", "g2.y"))
    assert result.error is None and t[-1] == 1.0 and len(t) > 10
    assert g1.tolist() == g2.tolist()
    midpoint = 2.0 * 0.5 * (t[1:-1] + t[2:]) + 0.5  # from the second step on (the first has no previous point)
    np.testing.assert_allclose(g1[2:], midpoint, rtol=0, atol=1e-12)


def test_an_fmu_feeding_its_own_input_is_extrapolated(fmus):
    """The Integrator feeding its own input (``y' = y``, ``y(0) = 1``), Gauss-Seidel in the controlled
    mode: its input has not stepped when it is set, so it is fed back and extrapolated to the middle of
    each half step through the row before; the rows follow that recursion to rounding, and are far
    from the held input's (Euler's) recursion."""
    result = run_system({"i": fmus["Integrator"]}, [("i.y", "i.u")], stop_time=1.0, step=0.25, tolerance=1e-3,
                        error_scales={"i.y": 1.0}, start_values={"i.x0": 1.0})
    t, y = result.data["time"], result.data["i.y"]
    assert result.error is None and t[-1] == 1.0 and len(t) > 10
    extrapolated, held = [1.0, 1.0 + t[1]], [1.0]  # the first half step has no earlier point: held
    for k in range(1, len(t) - 1):
        h = t[k + 1] - t[k]
        extrapolated.append(extrapolated[k] + h * (extrapolated[k] + 0.5 * h * (extrapolated[k] - extrapolated[k - 1])
                                                   / (t[k] - t[k - 1])))
    for k in range(len(t) - 1):
        held.append(held[k] * (1.0 + (t[k + 1] - t[k])))
    np.testing.assert_allclose(y, extrapolated, rtol=1e-14, atol=0)
    assert abs(held[-1] - y[-1]) > 1e-2 and abs(y[-1] - math.e) < 1e-3  # 0.033 and 7.4e-4 measured


def test_an_interrupt_between_two_calls_puts_the_extrapolated_sources_back(conformance_fmus):
    """A step of the Integrator feeding two Gains (Jacobi: both fed back), the inputs extrapolated: a
    ``KeyboardInterrupt`` raised by the second Gain's set call, after the first Gain's extrapolation
    was applied, leaves the source's output buffer as it was before the step (it kept the
    extrapolated value when only a refused call put it back)."""
    from ballscrew_cosim.cosim.fmi.master import Component, Master
    from ballscrew_cosim.cosim.fmi.ports import REAL
    from ballscrew_cosim.cosim.fmi.stepping import Hold, Stepper

    with FmuFile(conformance_fmus["Integrator"]) as integrator, FmuFile(conformance_fmus["Gain"]) as gain:
        connections = [("i.y", "g1.u"), ("i.y", "g2.u")]
        master = Master([Component("i", integrator), Component("g1", gain), Component("g2", gain)], connections,
                        0.25, "jacobi", start_values={"i.u": 1.0})
        session = master.start(1.0)
        try:
            assert session.advance(2)
            order = session.order
            hold = Hold(order, [(tuple(a.split(".")), tuple(b.split("."))) for a, b in connections], True, True)
            hold.previous = (0.25, [0.25])
            stepper = Stepper(order, False, hold=hold)
            source, i = next(p for p in order if p.name == "i").output(REAL, "y")
            assert source[i] == 0.5
            plan = list(stepper.extrapolating_plan)  # ..., g2's extrapolation, then g2's copies and calls
            g2 = next(k for k, (_, calls) in enumerate(plan) if calls and calls[0][0].name == "g2")
            copies, calls = plan[g2 + 1]

            def interrupted() -> int:
                raise KeyboardInterrupt

            plan[g2 + 1] = (copies, ((calls[0][0], "fmi2SetReal", interrupted), *calls[1:]))
            stepper.extrapolating_plan = tuple(plan)
            with pytest.raises(KeyboardInterrupt):
                stepper.step(0.5, 0.25)
            assert source[i] == 0.5
        finally:
            session.close()


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_connections_of_every_type_through_a_chain(fmus, algorithm):
    """a.y_T -> b.u_T -> b.y_T -> c.u_T for every type T at once. Gauss-Seidel: c's outputs equal a's
    inputs at every row, row 0 included (the initial exchange propagates the chain); Jacobi: row 0 is
    one transfer after initialization (b.u = a's output, c.u = b's output before it, the start value),
    each FMU's output consistent with its input, and from row 1 on c follows a with one step's lag."""
    chain = {"a": fmus["Types"], "b": fmus["Types"], "c": fmus["Types"]}
    connections = [(f"{src}.y_{t}", f"{dst}.u_{t}") for src, dst in (("a", "b"), ("b", "c")) for t in TYPES]
    start = {f"a.u_{t}": VALUES[t] for t in TYPES} | {f"{i}.u_{t}": OTHER[t] for i in "bc" for t in TYPES}
    rows = simulate_system(chain, connections, start, stop_time=1.0, step=0.25, algorithm=algorithm,
                           record=[f"{i}.{r}_{t}" for i in "bc" for r in "uy" for t in TYPES])
    for t in TYPES:
        assert rows[f"c.y_{t}"].dtype == np.dtype(DTYPES[t])
        lag = 0 if algorithm == "gauss-seidel" else 1
        assert rows[f"b.y_{t}"].tolist() == [VALUES[t]] * 5
        assert rows[f"c.y_{t}"].tolist() == [OTHER[t]] * lag + [VALUES[t]] * (5 - lag)
        for i in "bc":
            assert rows[f"{i}.y_{t}"].tolist() == rows[f"{i}.u_{t}"].tolist()


@pytest.mark.parametrize("source, target, message", [
    ("a.y_real", "b.u_int", "connection a.y_real -> b.u_int: the types differ (Real -> Integer)"),
    ("a.y_bool", "b.u_real", "connection a.y_bool -> b.u_real: the types differ (Boolean -> Real)"),
    ("a.y_bool", "b.u_int", "connection a.y_bool -> b.u_int: the types differ (Boolean -> Integer)"),
    ("a.y_string", "b.u_real", "connection a.y_string -> b.u_real: the types differ (String -> Real)"),
    ("a.y_enum", "b.u_int", "connection a.y_enum -> b.u_int: the types differ (Enumeration -> Integer)"),
    ("a.y_int", "b.u_enum", "connection a.y_int -> b.u_enum: the types differ (Integer -> Enumeration)"),
    ("k.quarter", "b.u_enum", "connection k.quarter -> b.u_enum: Enumeration types differ (Quarter -> Mode)"),
    ("a.y_int", "b.u_real", "connection a.y_int -> b.u_real: Integer -> Real needs an explicit conversion"),
])
def test_a_type_mismatch_is_refused_before_the_run(fmus, source, target, message):
    system = {"a": fmus["Types"], "b": fmus["Types"], "k": fmus["Clock"]}
    with pytest.raises(ConfigError) as refused:
        simulate_system(system, [(source, target)], start_time=0.5, stop_time=1.0, step=0.25)
    assert message in one_line(refused)


def test_integer_to_real_only_when_asked(fmus):
    """With ``integer_to_real`` an Integer output feeds a Real input (Stair.counter -> Gain.u: y = 2*counter + 0.5)."""
    rows = simulate_system({"s": fmus["Stair"], "g": fmus["Gain"]}, [("s.counter", "g.u")], stop_time=3.0, step=0.5,
                           integer_to_real=True, record=["s.counter", "g.u", "g.y"])
    assert rows["g.u"].tolist() == rows["s.counter"].astype(float).tolist() == [1, 1, 2, 2, 3, 3, 4]
    assert rows["g.y"].tolist() == [2.0 * c + 0.5 for c in rows["s.counter"].tolist()]


# ---- item 2: a stop the FMU asks for ---------------------------------------------------------------

@pytest.mark.parametrize("step", [0.2, 0.4])
def test_stair_stops_the_run_cleanly_like_fmpy(fmus, step):
    """Stair asks to stop at its event at 9 s (with step 0.4 inside the step from 8.8 to 9.2 s): the rows
    end at 9.0 with counter 10, not an error, exactly fmpy's rows."""
    result = run_system({"s": fmus["Stair"]}, step=step)
    assert (result.error, result.stopped_by) == (None, "s")
    assert result.data["time"][-1] == 9.0 and result.data["s.counter"][-1] == 10
    assert_equals_fmpy(result.data, fmpy_run(fmus["Stair"], step), "s")
    rows = simulate_system({"s": fmus["Stair"]}, step=step)  # no exception either
    assert rows.tolist() == result.data.tolist()


def test_a_stop_in_a_system_ends_every_fmu_at_that_time(fmus):
    """Stair first, then an Integrator (u = 1): the last row at 9 s has the Integrator as it was at 8.8 s
    (it has not taken that step); the run is not a failure."""
    result = run_system({"s": fmus["Stair"], "i": fmus["Integrator"]}, step=0.25, stop_time=10.0)
    assert (result.error, result.stopped_by) == (None, "s")
    assert result.data["time"][-2:].tolist() == [8.75, 9.0]
    assert result.data["i.y"][-2:].tolist() == [8.75, 8.75]


def test_the_stop_row_holds_the_connected_outputs_at_the_stop(fmus):
    """Stair's counter feeds a Gain: the stop row at 9 s has the counter at the stop (10), read from
    every FMU after the stop, not the value fed at 8.75 s (9: a stop row that skipped that read passed
    every test of a single FMU, whose recorded outputs are read with the row); the Gain, not stepped
    into the stop, keeps its output of 8.75 s."""
    result = run_system({"s": fmus["Stair"], "g": fmus["Gain"]}, [("s.counter", "g.u")], integer_to_real=True,
                        step=0.25, stop_time=10.0)
    assert (result.error, result.stopped_by) == (None, "s")
    assert result.data["time"][-2:].tolist() == [8.75, 9.0]
    assert result.data["s.counter"][-2:].tolist() == [9, 10]
    assert result.data["g.y"][-2:].tolist() == [2 * 9 + 0.5, 2 * 9 + 0.5]


def test_a_discard_without_terminated_is_a_failure(fmus):
    """With ``terminates = false`` Stair discards the step into 9 s without asking to end the run: an
    error naming the FMU, the call and the time, the rows before it kept (they end at 8.8 s)."""
    result = run_system({"s": fmus["Stair"]}, start_values={"s.terminates": False}, step=0.2)
    assert result.stopped_by is None
    assert result.error.startswith("s: fmi2DoStep failed at t = 8.8 s (status discard)")
    assert "no termination asked" in result.error
    failure = result.failure  # the structured failure: its fields, and its message as str (the CSV note)
    assert (failure.instance, failure.call, failure.status) == ("s", "fmi2DoStep", "discard")
    assert failure.time == pytest.approx(8.8, abs=1e-12) and str(failure) == result.error == failure.message
    assert result.data["time"][-1] == pytest.approx(8.8, abs=1e-12) and result.data["s.counter"][-1] == 9
    with pytest.raises(FmiCallError, match="fmi2DoStep failed at t = 8.8 s") as raised:
        simulate_system({"s": fmus["Stair"]}, start_values={"s.terminates": "false"}, step=0.2)
    assert (raised.value.instance, raised.value.call, raised.value.status) == ("s", "fmi2DoStep", "discard")
    assert isinstance(raised.value, CosimError) and raised.value.time == failure.time


def test_no_stop_before_the_stop_time(fmus):
    result = run_system({"s": fmus["Stair"]}, stop_time=5.0, step=0.5)
    assert (result.error, result.stopped_by, result.failure, result.summary) == (None, None, None, None)
    assert result.data["time"][-1] == 5.0 and result.data["s.counter"][-1] == 6


# ---- item 3: stop times off the grid ---------------------------------------------------------------

def test_a_step_that_does_not_divide_the_run_ends_exactly_at_the_stop_time(fmus):
    """Step 0.3 to 1.0: points 0, 0.3, 0.6, 3*0.3, then 1.0 exactly (a last step of 1 - 3*0.3); the
    Integrator (u = 1) sums the steps to 1. fmpy steps by differences of its points, the master by h and
    then the rest: other roundings, yet the sums agree exactly (measured), so exact equality."""
    rows = simulate_system({"i": fmus["Integrator"]}, stop_time=1.0, step=0.3)
    assert rows["time"].tolist() == [0.0, 0.3, 0.6, 3 * 0.3, 1.0]
    assert rows["i.y"][-1] == 1.0
    assert_equals_fmpy(rows, fmpy_run(fmus["Integrator"], 0.3, stop_time=1.0), "i")


def test_a_step_longer_than_the_rest_of_the_run_never_passes_the_stop_time(fmus):
    """Step 0.6 to 1.0: points 0, 0.6, 1.0; the FMUs refuse a step past the stop time given to
    fmi2SetupExperiment (tested above), so completing is the proof; equal to fmpy."""
    result = run_system({"i": fmus["Integrator"], "g": fmus["Gain"]}, [("i.y", "g.u")], stop_time=1.0, step=0.6)
    assert result.error is None and result.steps == 2
    assert result.data["time"].tolist() == [0.0, 0.6, 1.0]
    assert result.data["i.y"].tolist() == [0.0, 0.6, 1.0]
    reference = fmpy_run(fmus["Integrator"], 0.6, stop_time=1.0)
    assert reference["time"].tolist() == [0.0, 0.6, 1.0] and result.data["i.y"].tolist() == reference["y"].tolist()


@pytest.mark.parametrize("system", [("FixedStep",), ("Gain", "FixedStep")])
def test_a_fixed_step_fmu_refuses_an_off_grid_stop_time_before_the_run(fmus, system):
    with pytest.raises(ConfigError) as refused:
        simulate_system({m.lower(): fmus[m] for m in system}, stop_time=1.0, step=0.3)
    message = one_line(refused)
    assert "step 0.3 s does not divide the run from 0.0 to 1.0 s" in message
    assert "fixedstep cannot take a variable step (canHandleVariableCommunicationStepSize is false)" in message


def test_a_fixed_step_fmu_runs_on_a_dividing_grid_like_fmpy(fmus):
    rows = simulate_system({"f": fmus["FixedStep"]}, stop_time=1.0, step=0.25)
    assert rows["f.steps"].tolist() == [0, 1, 2, 3, 4]
    assert_equals_fmpy(rows, fmpy_run(fmus["FixedStep"], 0.25, stop_time=1.0), "f")


# ---- item 4: defaults -------------------------------------------------------------------------------

def test_defaults_from_default_experiments(fmus):
    """Gain (0 to 2 s, step 0.1) and Integrator (0 to 3 s, step 0.05): the smallest step, the earliest stop."""
    result = run_system({"g": fmus["Gain"], "i": fmus["Integrator"]})
    assert result.steps == 40 and len(result.data) == 41
    assert result.data["time"][-1] == 2.0 and result.data["time"][1] == 0.05


def test_one_fmu_with_a_default_experiment_runs_like_fmpy_without_arguments(fmus):
    """Clock: start 0.5, stop 2, step 0.1 from its DefaultExperiment (fmpy uses it without doubling:
    15 points); events every 0.25 s inside the steps: equal to fmpy and to the count of multiples of
    0.25 in (0.5, t]."""
    rows = simulate_system({"k": fmus["Clock"]})
    assert rows["time"][0] == 0.5 and rows["time"][-1] == 2.0 and len(rows) == 16
    assert_equals_fmpy(rows, fmpy.simulate_fmu(fmus["Clock"]), "k")
    count = [math.floor(t / 0.25 + 1e-9) - 2 for t in rows["time"]]
    assert rows["k.count"].tolist() == count
    assert rows["k.tick"].tolist() == [c % 2 == 1 for c in count]
    assert rows["k.quarter"].tolist() == [c % 4 + 1 for c in count]


def test_without_default_experiment_fmpy_rules(fmus):
    """Types has none: start 0, stop start + 1, step fmpy's auto_interval(1) = 2e-3 (500 steps), as
    fmpy.simulate_fmu takes for a Co-Simulation FMU."""
    result = run_system({"t": fmus["Types"]}, record=["t.y_real"])
    assert result.steps == 500 and result.data["time"][-1] == 1.0 and result.data["time"][1] == 2e-3
    assert_equals_fmpy(result.data, fmpy.simulate_fmu(fmus["Types"], output=["y_real"]), "t")


def test_default_experiments_that_disagree_on_the_start_are_refused(fmus):
    with pytest.raises(ConfigError, match="start times differ"):
        simulate_system({"k": fmus["Clock"], "g": fmus["Gain"]})
    rows = simulate_system({"k": fmus["Clock"], "g": fmus["Gain"]}, start_time=0.5)
    assert rows["time"][0] == 0.5 and rows["time"][-1] == 2.0  # the earliest stop: both 2 s


def test_every_output_is_recorded_by_default(fmus):
    rows = simulate_system({"g": fmus["Gain"], "k": fmus["Clock"], "f": fmus["FixedStep"]}, start_time=0.5,
                           stop_time=1.0, step=0.25)
    assert rows.dtype.names == ("time", "g.y", "k.tick", "k.count", "k.quarter", "f.y", "f.steps")


def test_given_values_override_the_defaults(fmus):
    rows = simulate_system({"g": fmus["Gain"]}, start_time=1.0, stop_time=1.5, step=0.125)
    assert rows["time"].tolist() == [1.0, 1.125, 1.25, 1.375, 1.5]


# ---- item 5: loops -------------------------------------------------------------------------------

def _loop_text(message: str) -> list[str]:
    """The variables of the loop named in ``message`` ("... loop of direct feedthrough: a.y -> b.u: ...")."""
    return message.split("feedthrough: ")[1].split(": ")[0].split(" -> ")


def _rotations(cycle: list[str]) -> list[list[str]]:
    return [cycle[i:] + cycle[:i] for i in range(len(cycle))]


TWO_GAINS = [("g1.y", "g2.u"), ("g2.y", "g1.u")]


def two_gains(fmus):
    return {"g1": fmus["Gain"], "g2": fmus["Gain"]}


@pytest.mark.parametrize("model, connections, cycle", [
    ("Gain", TWO_GAINS, ["g1.y", "g2.u", "g2.y", "g1.u"]),
    ("Gain", [("g1.y", "g1.u")], ["g1.y", "g1.u"]),
    ("FixedStep", [("g1.y", "g1.u")], ["g1.y", "g1.u"]),  # no dependencies attribute: every input
])
def test_a_feedthrough_loop_is_refused_with_gauss_seidel_naming_it(fmus, model, connections, cycle):
    system = {"g1": fmus[model], "g2": fmus[model]}
    with pytest.raises(ConfigError) as refused:
        simulate_system(system, connections, stop_time=1.0, step=0.25)
    assert "algebraic loop" in one_line(refused)
    named = _loop_text(str(refused.value))
    assert named + named[:1] in [r + r[:1] for r in _rotations(cycle)]


def test_a_loop_through_an_integrator_is_no_algebraic_loop(fmus):
    """Integrator (no feedthrough) and a Gain (k = -1, b = 0) in a loop: x' = -x, accepted with
    Gauss-Seidel: x_k+1 = x_k + h*(-x_k), x_0 = 1, the same operations in both, so exactly equal."""
    rows = simulate_system({"i": fmus["Integrator"], "g": fmus["Gain"]}, [("i.y", "g.u"), ("g.y", "i.u")],
                           {"i.x0": 1.0, "g.k": -1.0, "g.b": 0.0}, stop_time=1.0, step=0.125)
    x, expected = 1.0, []
    for _ in range(9):
        expected.append(x)
        x = x + 0.125 * (-1.0 * x + 0.0)
    assert rows["i.y"].tolist() == expected
    assert rows["g.y"].tolist() == [-1.0 * v + 0.0 for v in expected]


def test_jacobi_accepts_a_loop_with_values_a_step_late(fmus):
    """Two gains in a loop with Jacobi: y1_n+1 = k1*y2_n + b1, y2_n+1 = k2*y1_n + b2 from the outputs
    after initialization (u = 0: y = b), row 0 being one transfer; exactly the same arithmetic."""
    k1, b1, k2, b2 = 0.5, 1.0, -0.25, 2.0
    rows = simulate_system(two_gains(fmus), TWO_GAINS, {"g1.k": k1, "g1.b": b1, "g2.k": k2, "g2.b": b2},
                           stop_time=1.0, step=0.25, algorithm="jacobi")
    y1, y2, expected = b1, b2, []
    for _ in range(5):
        y1, y2 = k1 * y2 + b1, k2 * y1 + b2
        expected.append((y1, y2))
    assert list(zip(rows["g1.y"].tolist(), rows["g2.y"].tolist(), strict=False)) == expected
    self_loop = simulate_system({"g": fmus["Gain"]}, [("g.y", "g.u")], {"g.k": 0.5, "g.b": 1.0},
                                stop_time=1.0, step=0.25, algorithm="jacobi")
    y, expected = 1.0, []
    for _ in range(5):
        y = 0.5 * y + 1.0
        expected.append(y)
    assert self_loop["g.y"].tolist() == expected


@pytest.mark.parametrize("case", ["two gains", "self loop"])
def test_an_iterated_loop_converges_to_the_fixed_point(fmus, case):
    """Gauss-Seidel with ``loop_iterations``: every row (row 0 included) at the analytic fixed point,
    y1 = (k1*b2 + b1)/(1 - k1*k2) (contraction k1*k2 = -0.125), or y = b/(1 - k) for a self-loop
    (k = 0.5): within 4*loop_tolerance relative (measured: at most 5.8e-11, row 0 of the self-loop, with
    the default tolerance 1e-10)."""
    if case == "two gains":
        k1, b1, k2, b2 = 0.5, 1.0, -0.25, 2.0
        system, connections = two_gains(fmus), TWO_GAINS
        start = {"g1.k": k1, "g1.b": b1, "g2.k": k2, "g2.b": b2}
        fixed = {"g1.y": (k1 * b2 + b1) / (1 - k1 * k2)}
        fixed["g2.y"] = k2 * fixed["g1.y"] + b2
    else:
        system, connections, start = {"g1": fmus["Gain"]}, [("g1.y", "g1.u")], {"g1.k": 0.5, "g1.b": 1.0}
        fixed = {"g1.y": 1.0 / (1 - 0.5)}
    rows = simulate_system(system, connections, start, stop_time=1.0, step=0.25, loop_iterations=50)
    worst = max(np.max(np.abs(rows[name] - value)) / max(1.0, abs(value)) for name, value in fixed.items())
    assert worst <= 4e-10


def test_a_loop_that_does_not_converge_is_an_error(fmus):
    """k1*k2 = 6 > 1: the fixed-point iteration diverges: CosimError naming the tolerance."""
    start = {"g1.k": 2.0, "g1.b": 1.0, "g2.k": 3.0, "g2.b": 0.0}
    with pytest.raises(CosimError) as failed:
        simulate_system(two_gains(fmus), TWO_GAINS, start, stop_time=1.0, step=0.25, loop_iterations=20)
    assert "did not converge" in one_line(failed) and "in 20 " in str(failed.value)


def test_loop_iterations_with_jacobi_are_refused(fmus):
    with pytest.raises(ConfigError, match="loop_iterations is for gauss-seidel"):
        simulate_system(two_gains(fmus), TWO_GAINS, stop_time=1.0, step=0.25, algorithm="jacobi",
                        loop_iterations=5)


# ---- item 6: time-table inputs --------------------------------------------------------------------

def table(rows: list[tuple], *names: str, types: tuple = ()) -> np.ndarray:
    dtypes = [("time", "f8")] + [(n, t) for n, t in zip(names, types or ("f8",) * len(names), strict=False)]
    return np.array(rows, dtype=dtypes)


# times and values: linear pieces, an event at 0.5 s (two rows), values held after the last row
LINEAR = [(0.0, 1.0), (0.375, 2.5), (0.5, 2.0), (0.5, -1.0), (0.875, 0.5)]


@pytest.mark.parametrize("interpolation", ["linear", "hold"])
def test_a_real_input_table_equals_fmpys_input(fmus, interpolation):
    """Gain fed from a table (with an event at 0.5 s): linear equals fmpy's ``input=`` exactly (the master
    applies fmpy's formula); hold equals fmpy given the staircase of the table (each value kept until
    the next time, then the step as an event), exactly."""
    rows = simulate_system({"g": fmus["Gain"]}, input=table(LINEAR, "g.u"), interpolation=interpolation,
                           stop_time=1.25, step=0.125)
    # the staircase: values 1 and -1 are kept exactly by fmpy's w0*v + (1 - w0)*v; 2.5 spans no grid point
    stairs = [(0.0, 1.0), (0.375, 1.0), (0.375, 2.5), (0.5, 2.5), (0.5, -1.0), (0.875, -1.0), (0.875, 0.5)]
    signal = table(LINEAR if interpolation == "linear" else stairs, "u")
    reference = fmpy_run(fmus["Gain"], 0.125, stop_time=1.25, input=signal)
    assert_equals_fmpy(rows, reference, "g")


def test_discrete_inputs_from_a_table_are_held_like_fmpy(fmus):
    """Integer, Boolean and Enumeration columns (always held, the value after an event at its time) equal
    fmpy's discrete inputs; a String column (fmpy has none) gives the text of the row at or before t."""
    rows_in = [(0.0, 1, False, 1, "a"), (0.3, 5, True, 2, "b"), (0.6, 5, True, 2, "b"), (0.6, -2, False, 3, "c")]
    names = ("u_int", "u_bool", "u_enum", "u_string")
    types = ("i4", "?", "i4", "O")
    rows = simulate_system({"t": fmus["Types"]}, input=table(rows_in, *(f"t.{n}" for n in names), types=types),
                           stop_time=1.0, step=0.1, record=[f"t.y_{t}" for t in ("int", "bool", "enum", "string")])
    reference = fmpy_run(fmus["Types"], 0.1, stop_time=1.0, input=table([r[:4] for r in rows_in], *names[:3],
                                                                          types=types[:3]),
                         output=["y_int", "y_bool", "y_enum"])
    assert_equals_fmpy(rows, reference, "t")
    # the input set at t_k shows in the output recorded at t_k+1 (and at t0 in row 0)
    assert rows["t.y_string"].tolist() == ["a", "a", "a", "a", "b", "b", "b", "c", "c", "c", "c"]


def test_an_input_table_from_csv_equals_the_array(fmus, tmp_path):
    path = tmp_path / "input.csv"
    path.write_text("time,g.u\n" + "".join(f"{t!r},{v!r}\n" for t, v in LINEAR))
    from_csv = simulate_system({"g": fmus["Gain"]}, input=path, stop_time=1.25, step=0.125)
    from_array = simulate_system({"g": fmus["Gain"]}, input=table(LINEAR, "g.u"), stop_time=1.25, step=0.125)
    assert from_csv.tolist() == from_array.tolist()


# ---- item 7: row 0 --------------------------------------------------------------------------------

@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_row_0_of_one_fmu_equals_fmpys(fmus, algorithm):
    """Gain fed by a table: row 0 is k*u(0) + b = 2*1 + 0.5 (the input set in initialization), as fmpy;
    every row equal to fmpy's."""
    rows = simulate_system({"g": fmus["Gain"]}, input=table(LINEAR, "g.u"), stop_time=1.0, step=0.125,
                           algorithm=algorithm)
    assert rows["g.y"][0] == 2.0 * 1.0 + 0.5
    assert_equals_fmpy(rows, fmpy_run(fmus["Gain"], 0.125, stop_time=1.0, input=table(LINEAR, "u")), "g")


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_row_0_of_a_feedthrough_chain(fmus, algorithm):
    """Table -> g1 -> g2 -> g3 (each y = 2u + 0.5). Gauss-Seidel: row 0 is the chain propagated,
    g3.y = 2*(2*(2*1 + 0.5) + 0.5) + 0.5. Jacobi: one transfer, so each FMU's output is its own
    input's image (consistent) and g_i.u is g_i-1's output as initialized."""
    system = {"g1": fmus["Gain"], "g2": fmus["Gain"], "g3": fmus["Gain"]}
    rows = simulate_system(system, [("g1.y", "g2.u"), ("g2.y", "g3.u")], input=table(LINEAR, "g1.u"),
                           stop_time=0.5, step=0.125, algorithm=algorithm,
                           record=[f"g{i}.{v}" for i in (1, 2, 3) for v in "uy"])
    row0 = {name: rows[name][0] for name in rows.dtype.names[1:]}
    for i in (1, 2, 3):
        assert row0[f"g{i}.y"] == 2.0 * row0[f"g{i}.u"] + 0.5
    if algorithm == "gauss-seidel":
        assert (row0["g1.y"], row0["g2.y"], row0["g3.y"]) == (2.5, 5.5, 11.5)
    else:
        # g1 was initialized with u = 1 from the table, g2 and g3 with their start u = 0 (y = 0.5)
        assert (row0["g2.u"], row0["g3.u"]) == (2.5, 0.5)


def test_the_controlled_mode_applies_the_same_stop_rule(fmus):
    """One stop-request rule for both strategies: controlled, Stair asks to stop at its event at 9 s; the
    rows end there (its last successful time), counter 10, no failure, the summary kept."""
    result = run_system({"s": fmus["Stair"], "i": fmus["Integrator"]}, step=0.25, stop_time=10.0,
                        tolerance=1e-3, error_scales={"i.y": 1.0}, record=["s.counter", "i.y"])
    assert (result.error, result.stopped_by) == (None, "s")
    assert result.data["time"][-1] == 9.0 and result.data["s.counter"][-1] == 10
    assert result.summary is not None and result.summary.steps == result.steps > 0


def test_the_memory_rule_counts_32_bytes_a_row_of_one_real(fmus, monkeypatch):
    """The fixed mode checks its rows before it starts (``Session._check_memory``): one recorded Real
    output is 32 B a row (its raw buffer and its result column, 8 B each, the time in both). 101 rows
    fit in half of twice 3,232 B and are refused with one byte less."""
    from ballscrew_cosim.cosim.fmi import memory

    monkeypatch.setattr(memory, "available_memory", lambda: 2 * 101 * 32)
    result = run_system({"i": fmus["Integrator"]}, stop_time=1.0, step=0.01)
    assert result.failure is None and len(result.data) == 101 and result.data.dtype.names == ("time", "i.y")
    monkeypatch.setattr(memory, "available_memory", lambda: 2 * 101 * 32 - 1)
    with pytest.raises(ConfigError, match=r"^stop time 1 s with step 0.01 s: 101 recorded rows need 3.23e-06 GB of "
                                          r"memory, more than the limit"):
        run_system({"i": fmus["Integrator"]}, stop_time=1.0, step=0.01)


def test_the_fmus_are_told_whether_an_earlier_state_may_come_back(fmus, conformance_fmus):
    """fmi2DoStep's ``noSetFMUStatePriorToCurrentPoint`` (FMI 2.0, 4.2.2): true while no state from
    before the step can be set again, also when a loop repeats a step (it sets the state at the
    step's start only); false at every step after a ``save`` (or a ``deserialize``), whose snapshot
    may be restored (it said true at every step, a promise a restore then broke). In the controlled
    mode a checked step's two halves may be rolled back to the step's start: the first half says true
    (its own start), the second false (it said true, and a rejected step then set the state of the
    first half's start); an unchecked step (no states taken) says true twice. The Warn FMU reports the
    last flag it was given, the controlled mode's rows are the halves' ends."""
    from ballscrew_cosim.cosim.fmi.master import Component, Master

    fixed = run_system({"w": fmus["Warn"]}, step=0.25, stop_time=1.0)
    assert fixed.failure is None and fixed.data["w.no_set_prior"][1:].tolist() == [1] * (len(fixed.data) - 1)
    controlled = run_system({"w": fmus["Warn"]}, step=0.25, stop_time=4.0, tolerance=1e-3, error_scales={"w.y": 1.0})
    flags = controlled.data["w.no_set_prior"].tolist()
    assert controlled.failure is None and all(flags[1::2])  # the first halves
    assert flags[2] == 0 and set(flags[2::2]) == {0, 1}  # the first step is checked; the steps after it, not all
    with FmuFile(conformance_fmus["Warn"]) as fmu:
        master = Master([Component("w", fmu)], [], 0.25, record=["w.no_set_prior"])
        flags = _rolled_back(master, 2.0, 2, 2, 6)["w.no_set_prior"].tolist()
        assert flags == [0, 1, 1, 0, 0, 0, 0, 0, 0]  # row 0 before any step; rows 3, 4 were rolled back
        session, fresh = master.start(2.0), master.start(2.0)
        try:
            assert session.advance(2)
            data = session.serialize(session.save())
            assert fresh.advance(1)
            fresh.restore(fresh.deserialize(data))
            assert fresh.advance(2)
            assert fresh.result().data["w.no_set_prior"].tolist() == [0, 1, 0, 0]
        finally:
            fresh.close()
            session.close()


def _rolled_back(master, stop_time: float, before: int, during: int, after: int) -> np.ndarray:
    """The rows of a session of ``master``: ``before`` steps, a save, ``during`` steps, a restore of the
    snapshot, ``after`` steps."""
    session = master.start(stop_time)
    try:
        assert session.advance(before)
        snapshot = session.save()
        assert session.advance(during)
        session.restore(snapshot)
        assert session.advance(after)
        return session.result().data
    finally:
        session.close()


def test_a_rollback_restores_the_exchanged_integer_outputs(fmus, conformance_fmus):
    """Stair's Integer counter feeds a Gain (``integer_to_real``, Jacobi: the Gain's input comes from
    the exchanged output of the step before): a run rolled back from 5 s to 2 s and run on gives the
    rows of a straight run (a restore that kept the counter of 5 s fed it to the Gain's first step
    after 2 s)."""
    from ballscrew_cosim.cosim.fmi.master import Component, Master

    with FmuFile(conformance_fmus["Stair"]) as stair, FmuFile(conformance_fmus["Gain"]) as gain:
        master = Master([Component("s", stair), Component("g", gain)], [("s.counter", "g.u")], 0.5, "jacobi",
                        record=["s.counter", "g.u", "g.y"], integer_to_real=True)  # jacobi: g fed from the buffer
        straight = master.run(7.0).data
        rolled = _rolled_back(master, 7.0, 4, 6, 10)
    assert rolled.tolist() == straight.tolist() and rolled["g.u"][-1] == 7.0  # the counter of 6.5 s


def test_advance_says_when_the_run_ended(conformance_fmus):
    """``FixedStepping.advance`` is False once the run ended, by a failure (Stair's discard without
    ``fmi2Terminated``) or by a stop the FMU asked for, and True while it goes on."""
    from ballscrew_cosim.cosim.fmi.master import Component, Master

    with FmuFile(conformance_fmus["Stair"]) as stair:
        for terminates, ended in ((False, "failure"), (True, "stopped_by")):
            session = Master([Component("s", stair)], [], 0.2, start_values={"s.terminates": terminates}).start(20.0)
            try:
                assert session.advance(10) is True and session.failure is None and session.stopped_by is None
                assert session.advance(100) is False
                assert (session.failure is not None, session.stopped_by == "s") == (ended == "failure",
                                                                                    ended == "stopped_by")
            finally:
                session.close()
