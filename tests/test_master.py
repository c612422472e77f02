"""The master: checks before a run, orderings, recording, start values and failures mid-run."""
from __future__ import annotations

import ctypes
import math
from types import SimpleNamespace

import numpy as np
import pytest

from ballscrew_cosim.cosim.fmi import memory
from ballscrew_cosim.cosim.fmi.errors import ConfigError, CosimError
from ballscrew_cosim.cosim.fmi.master import Component, Master
from ballscrew_cosim.cosim.fmi.ports import INTEGER, REAL, STRING
from ballscrew_cosim.cosim.fmi.recording import Recorder, RowsFull
from ballscrew_cosim.cosim.fmi.session import Session
from ballscrew_cosim.cosim.loop.scenario import (
    COLUMNS,
    CONNECTIONS,
    RECORD,
    Scenario,
    read_csv,
    run_scenario,
    write_csv,
)


@pytest.fixture()
def components(plant_file, controller_file):
    return [Component("plant", plant_file), Component("controller", controller_file)]


@pytest.mark.parametrize("connections,needle", [
    ([("plant.nope", "controller.theta")], "BallScrewPlant has no variable 'nope'"),
    ([("plant.theta", "controller.torque")], "'controller.torque' is not an input (causality 'output')"),
    ([("plant.torque", "controller.theta")], "'plant.torque' is not an output (causality 'input')"),
    ([("motor.theta", "controller.theta")], "'motor.theta': no component 'motor'"),
    ([("plant.theta", "controller.theta"), ("plant.omega", "controller.theta")], "connected more than once"),
    ([("plant.sticking", "controller.theta")], "the types differ (Boolean -> Real)"),
    ([("theta", "controller.theta")], "is not of the form instance.variable"),
])
def test_bad_connections_refused_before_any_simulation(components, connections, needle):
    with pytest.raises(ConfigError) as info:
        Master(components, connections, 1e-3)
    assert needle in str(info.value)


@pytest.mark.parametrize("kwargs,needle", [
    ({"step": 0.0}, "communication step = 0.0 is out of range"),
    ({"step": 1e-3, "start_values": {"plant.theta": 1.0}}, "'plant.theta' cannot be set: causality 'output'"),
    ({"step": 1e-3, "start_values": {"plant.Jx": 1.0}}, "no variable 'Jx'"),
    ({"step": 1e-3, "record": ["plant.x", "plant.x"]}, "plant.x is recorded twice"),
    ({"step": 1e-3, "record": ["plant.nope"]}, "no variable 'nope'"),
    ({"step": 1e-3, "record_every": 0}, "record_every = 0 is out of range"),
    ({"step": 1e-3, "start_values": {"plant.J": "x"}}, "plant.J = 'x' is not a number"),
    ({"step": 1e-3, "start_values": {"controller.mode": 1.5}}, "controller.mode = 1.5 is not an integer"),
    ({"step": 1e-3, "start_values": {"controller.w_from_model": 2}}, "controller.w_from_model = 2 is not a Boolean"),
    # the boundaries of the checks (survivors of a mutation run: each needle names what a mutant got wrong)
    ({"step": 1e-3, "record": ["plant."]}, "'plant.' is not of the form instance.variable"),
    ({"step": 1e-3, "record": [".x"]}, "'.x' is not of the form instance.variable"),
    ({"step": 1e-3, "record": ["plant.x", "plant.theta", "plant.theta"]}, "plant.theta is recorded twice"),
    ({"step": 1e-3, "loop_iterations": 1001}, "loop_iterations = 1001 is out of range (must be an integer from 0 "
                                              "to 1000)"),
    ({"step": 1e-3, "loop_iterations": 1000}, "loop_iterations = 1000: the system has no algebraic loop"),
    ({"step": 1e-3, "loop_tolerance": 1.0}, "loop_tolerance = 1.0 is out of range (must be a number in (0, 1))"),
    ({"step": 1e-3, "loop_tolerance": 2.0}, "loop_tolerance = 2.0 is out of range"),
    ({"step": 1e-3, "loop_tolerance": 0.0}, "loop_tolerance = 0.0 is out of range"),
    ({"step": 1e-3, "loop_tolerance": -0.5}, "loop_tolerance = -0.5 is out of range"),
    ({"step": 1e-3, "loop_iterations": 1.5}, "loop_iterations = 1.5 is out of range"),
    ({"step": 1e-3, "loop_iterations": True}, "loop_iterations = True is out of range"),
])
def test_bad_options_refused(components, kwargs, needle):
    with pytest.raises(ConfigError) as info:
        Master(components, CONNECTIONS, **kwargs)
    assert needle in str(info.value)


def test_the_input_connected_twice_is_named(components):
    """Of two inputs fed, the one fed twice is named (not the first input)."""
    connections = [("plant.theta", "controller.theta"), ("controller.torque", "plant.torque"),
                   ("controller.torque", "plant.torque")]
    with pytest.raises(ConfigError, match=r"^the input plant.torque is connected more than once$"):
        Master(components, connections, 1e-3)


def test_an_integer_feeds_a_real_only_when_asked(conformance_fmus):
    """``Master``'s default: an Integer output does not feed a Real input (``integer_to_real`` false)."""
    from ballscrew_cosim.cosim.fmi.fmu import FmuFile

    with FmuFile(conformance_fmus["Stair"]) as stair, FmuFile(conformance_fmus["Gain"]) as gain:
        components = [Component("s", stair), Component("g", gain)]
        with pytest.raises(ConfigError, match=r"s.counter -> g.u: Integer -> Real needs an explicit conversion"):
            Master(components, [("s.counter", "g.u")], 0.5)
        Master(components, [("s.counter", "g.u")], 0.5, integer_to_real=True)


def test_refused_start_value_names_fmu_and_value(components):
    master = Master(components, CONNECTIONS, 1e-3, start_values={"plant.J": -1.0})
    with pytest.raises(CosimError) as info:
        master.run(0.01)
    assert "plant: fmi2ExitInitializationMode failed at t = 0 s" in str(info.value)
    assert "J = -1.0 is out of range (must be > 0)" in str(info.value)


def test_failure_mid_run_keeps_results_and_names_fmu_call_time(plant_file, controller_file, tmp_path):
    rows, result = run_scenario(Scenario(stop_time=1.0, step=1e-4, overrides={"controller.Kc": 1e306}),
                                plant_file, controller_file)
    assert not result.completed
    # Kc*e overflows once the plant has been driven to a huge angle: the controller refuses its own
    # step (the torque it would output is -inf) before the plant ever receives a non-finite input
    assert result.error.startswith("controller: fmi2DoStep failed at t = 0.0001 s (status discard)")
    assert "torque = -inf" in result.error
    assert len(rows) == result.steps + 1 == 2 and np.all(np.isfinite(rows["x"]))
    path = tmp_path / "partial.csv"
    write_csv(rows, path, f"run stopped: {result.error}")
    lines = path.read_text().splitlines()
    assert lines[-1].startswith("# run stopped: controller: fmi2DoStep failed") and len(lines) == 1 + 2 + 1
    back = read_csv(path)
    assert np.array_equal(back["x"], rows["x"])


def test_unknown_controller_or_profile_refused_naming_the_known_ones():
    with pytest.raises(ValueError, match=r"controller 'lqr' is unknown \(known: pi, ff, aff\)"):
        Scenario(controller="lqr").start_values()
    with pytest.raises(ValueError,
                       match=r"profile 'step' is unknown \(known: rise-return, quintic, sine, rise-hold-return\)"):
        Scenario(profile="step").start_values()


def test_the_run_table_is_the_signal_table(plant_file, controller_file):
    """The CSV columns, the recorded outputs and the derived nut error all come from one table."""
    rows, result = run_scenario(Scenario(stop_time=0.05, step=1e-3), plant_file, controller_file)
    assert rows.dtype.names == tuple(name for name, _ in COLUMNS)
    assert set(result.data.dtype.names) == {"time", *RECORD}
    assert np.array_equal(rows["error"], result.data["controller.x_ref"] - result.data["plant.x"])
    assert np.array_equal(rows["theta_error"], result.data["controller.error"])


def test_record_every_subsamples_the_same_run(components):
    full = Master(components, CONNECTIONS, 1e-3, record=RECORD).run(0.5)
    sparse = Master(components, CONNECTIONS, 1e-3, record=RECORD, record_every=10).run(0.5)
    assert len(full.data) == 501 and len(sparse.data) == 51
    for name in full.data.dtype.names:
        assert np.array_equal(full.data[name][::10], sparse.data[name])


def test_progress_is_reported(components):
    """Every 1 % of the steps, and every step of a run of fewer than 200."""
    seen = []
    Master(components, CONNECTIONS, 1e-3).run(1.0, progress=seen.append)
    assert seen == [10] * 100
    seen.clear()
    Master(components, CONNECTIONS, 1e-3).run(0.05, progress=seen.append)
    assert seen == [1] * 50


def test_gauss_seidel_and_jacobi_differ_by_the_feedthrough_lag(plant_file, controller_file):
    """Jacobi feeds the controller the angle one step late, so the torques differ; without breakaway
    (25 nm, dual-mode) the responses stay within 0.1 % of the amplitude at h = 1e-4 s (the convergence
    test shows the difference is O(h))."""
    sc = dict(amplitude=25e-9, stop_time=1.0, step=1e-4)
    gs, _ = run_scenario(Scenario(**sc), plant_file, controller_file)
    jac, _ = run_scenario(Scenario(**sc, algorithm="jacobi"), plant_file, controller_file)
    assert not np.array_equal(gs["torque"], jac["torque"])
    assert np.max(np.abs(gs["x"] - jac["x"])) < 1e-3 * 25e-9


def test_a_run_and_a_session_start_at_time_zero_by_default(components):
    """``Master.run`` and ``Master.start`` without a start time begin at t = 0 (a default nudged to 1 s or
    -1 s survived the covering tests: every caller gave the start time)."""
    master = Master(components, CONNECTIONS, 1e-3)
    run = master.run(0.005)
    session = master.start(0.005)
    try:
        assert session.advance(session.total_steps)
    finally:
        session.close()
    for result in (run, session.result()):
        assert result.failure is None
        assert list(result.data["time"]) == pytest.approx([0.0, 1e-3, 2e-3, 3e-3, 4e-3, 5e-3], abs=1e-15)


@pytest.mark.parametrize(("before", "after", "worst"), [
    ([0.5], [0.5 + 1e-10], None),  # within loop_tolerance 1e-9 of max(1, |value|)
    ([0.5], [1.5], 1.0 / 1.5),  # relative to |value| above 1
    ([0.25], [0.75], 0.5),  # relative to 1 below 1 (the floor)
    ([2.0, 0.0], [2.2, 0.3], 0.3),  # the largest change of several, whichever comes first
    ([0.0, 2.0], [0.3, 2.2], 0.3),
    ([1.0], [math.nan], math.nan),  # NaN never agrees
    ([3, True], [3, True], None),  # Integer and Boolean values: equal or not
    ([3, True], [4, True], math.inf),
    ([3, True], [3, False], math.inf),
])
def test_the_loop_disagreement_rule(before, after, worst):
    """``Session.disagreement``, the convergence test of an algebraic loop's iteration: ``None`` when
    every fed-back value agrees with the previous pass, else the largest relative change (inf for a
    changed Integer or Boolean)."""
    feedback = [(after, i) for i in range(len(after))]  # (the buffer, the index) of each fed-back value
    rule = SimpleNamespace(master=SimpleNamespace(loop_tolerance=1e-9), feedback=feedback)
    found = Session.disagreement(rule, before)  # type: ignore[arg-type]
    if worst is None:
        assert found is None, found
    elif math.isnan(worst):
        assert found is not None and math.isnan(found), found
    else:
        assert found == pytest.approx(worst, rel=1e-12), found


def _recorder_buffers():
    """Two Reals, an Integer and a String, as the recorder sees a port's buffers."""
    return (SimpleNamespace(kind=REAL, n=2, values=(ctypes.c_double * 2)()),
            SimpleNamespace(kind=INTEGER, n=1, values=(ctypes.c_int * 1)()),
            SimpleNamespace(kind=STRING, n=1, values=(ctypes.c_char_p * 1)()))


RECORDED = [("a.x", "f8", 0, 0), ("a.y", "f8", 0, 1), ("a.k", "i4", 1, 0), ("a.s", "O", 2, 0)]


@pytest.mark.parametrize("spare", [0, -1])
def test_the_recorder_doubles_its_rows_within_the_memory_rule(monkeypatch, spare):
    """The controlled mode's rows grow by doubling; each growth to ``2 n`` rows first asks the memory
    rule for ``2 n`` rows of 3/2 x (8 B of time + 8 B a Real + 4 B an Integer): 42 B a row here, the old
    arrays counted while they are copied. From 2 rows: 4 x 42 = 168 B fit in half of 336 B, not of 335 B;
    8 x 42 B never. Strings are kept as text (``None`` as "")."""
    real, integer, text = _recorder_buffers()
    recorder = Recorder([real, integer, text], 2, RECORDED, "the test run")
    monkeypatch.setattr(memory, "available_memory", lambda: 2 * 168 + spare)
    for k in range(2):
        real.values[:], integer.values[0], text.values[0] = [k, -k], 10 + k, f"r{k}".encode() if k else None
        recorder.record(0.1 * k)
    if spare < 0:
        with pytest.raises(RowsFull, match=r"^the test run at t = 0.2 s: 4 recorded rows need 1.68e-07 GB"):
            recorder.record(0.2)
        return
    for k in range(2, 4):
        real.values[:], integer.values[0], text.values[0] = [k, -k], 10 + k, f"r{k}".encode()
        recorder.record(0.1 * k)
    assert recorder.capacity == 4
    with pytest.raises(RowsFull, match=r"^the test run at t = 0.4 s: 8 recorded rows need 3.36e-07 GB"):
        recorder.record(0.4)
    table = recorder.table()
    assert table["time"].tolist() == [0.0, 0.1, 0.2, 0.1 * 3]
    assert table["a.x"].tolist() == [0, 1, 2, 3] and table["a.y"].tolist() == [0, -1, -2, -3]
    assert table["a.k"].tolist() == [10, 11, 12, 13] and table["a.s"].tolist() == ["", "r1", "r2", "r3"]
