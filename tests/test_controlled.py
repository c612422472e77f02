"""Accuracy-controlled stepping (cosim/fmi/controlled.py, issue 13): the deviation from the independent
monolithic reference (tests/reference_closed_loop.py) against the tolerance, with and without slip; a
convergence study; rollback bit-exact and runs repeatable; the fixed mode unchanged; refusals.

The deviation is the time-weighted RMS over the recorded rows of ``(x - x_ref_monolithic)/amplitude``
(trapezoid rule on the variable steps)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from ballscrew_cosim.cosim.fmi.controlled import ControlledStepping, StepControl, run_controlled
from ballscrew_cosim.cosim.fmi.errors import ConfigError
from ballscrew_cosim.cosim.fmi.master import Component, Master
from ballscrew_cosim.cosim.fmi.session import Session
from ballscrew_cosim.cosim.loop.controlled_loop import REFINE
from ballscrew_cosim.cosim.loop.scenario import Scenario, closed_loop
from ballscrew_cosim.model.params import preset
from ballscrew_cosim.model.system import ADAPTATION_RATES
from tests.reference_closed_loop import adaptation_gains, eq14_micro, simulate_closed_loop

DESIGN = preset("dual-mode")
SMALL, LARGE = 25e-9, 400e-9
#: [s] 400 nm: three slips (reference switches at 0.255, 0.26, 0.439, 0.444, 0.574, 0.578 s)
STOP_SLIP = 0.6
STOP_STICK = 1.0  # 25 nm: stick throughout
#: [N.m] the breakaway torque Kr*(1+A)*theta0 of dual-mode: the torque's error scale
TORQUE_SCALE = DESIGN.breakaway_torque


def _master(plant_file, controller_file, amplitude, stop, algorithm="gauss-seidel"):
    scenario = Scenario(preset="dual-mode", controller="aff", amplitude=amplitude, stop_time=stop, step=1e-4,
                        algorithm=algorithm)
    return closed_loop(scenario, plant_file, controller_file)


def _control(tolerance, amplitude, torque=False, extrapolate=False):
    scales = {"plant.x": amplitude, **({"controller.torque": TORQUE_SCALE} if torque else {})}
    return StepControl(tolerance, scales, 1e-4, 1e-9, 1e-2, extrapolate=extrapolate, refine=REFINE)


def _deviation(data: np.ndarray, amplitude: float) -> float:
    """Time-weighted RMS of the nut displacement's deviation from the monolithic reference / amplitude."""
    d = DESIGN.as_dict()
    t = data["time"]
    ref = simulate_closed_loop(d, "aff", 125.0, 0.05, adaptation_gains(d, amplitude, ADAPTATION_RATES["dual-mode"]),
                               1.0, eq14_micro(d), amplitude, 1.0, 0.02, t, rtol=1e-10)
    dev2 = ((data["plant.x"] - d["lead"] * ref["theta"]) / amplitude) ** 2
    return math.sqrt(float(np.sum(0.5 * np.diff(t) * (dev2[1:] + dev2[:-1]))) / (t[-1] - t[0]))


def _run(*args, **kwargs):
    """:func:`run_controlled`'s result and its summary."""
    result = run_controlled(*args, **kwargs)
    return result, result.summary


def _identical(a: np.ndarray, b: np.ndarray) -> bool:
    return a.dtype == b.dtype and all(np.array_equal(a[n], b[n]) for n in a.dtype.names)


def test_reaches_its_tolerance_without_slip(plant_file, controller_file):
    result, summary = _run(_master(plant_file, controller_file, SMALL, STOP_STICK),
                                     _control(1e-2, SMALL), STOP_STICK)
    assert result.completed and result.data["time"][-1] == STOP_STICK
    assert np.all(result.data["plant.sticking"])
    deviation = _deviation(result.data, SMALL)
    assert deviation <= 1e-2
    assert summary.steps == len(result.data) // 2
    assert deviation / 3.0 <= summary.error_estimate["plant.x"] <= 3.0 * deviation


def test_reaches_its_tolerance_through_slips_with_the_torque_scaled(plant_file, controller_file):
    """400 nm with slips: x and the coupling torque error-scaled reach the tolerance (x alone does not:
    its local error in stick misses the breakaway shift, see the module docstring of controlled.py)."""
    result, summary = _run(_master(plant_file, controller_file, LARGE, STOP_SLIP),
                                     _control(1e-2, LARGE, torque=True), STOP_SLIP)
    assert result.completed
    switches = np.count_nonzero(np.diff(result.data["plant.sticking"].astype(int)))
    assert switches == 6
    deviation = _deviation(result.data, LARGE)
    assert deviation <= 1e-2
    assert summary.rejected_steps > 0
    assert deviation / 3.0 <= summary.error_estimate["plant.x"] <= 3.0 * deviation


def test_deviation_converges_with_the_tolerance(plant_file, controller_file):
    """Convergence study, 25 nm: a decade of tolerance cuts the deviation by at least 3 (measured 8)."""
    deviations = []
    for tolerance in (1e-1, 1e-2, 1e-3):
        result, _ = _run(_master(plant_file, controller_file, SMALL, STOP_STICK),
                                   _control(tolerance, SMALL), STOP_STICK)
        deviations.append(_deviation(result.data, SMALL))
    print("\n  25 nm deviation / amplitude at tolerances 1e-1, 1e-2, 1e-3: "
          + ", ".join(f"{d:.3e}" for d in deviations))
    for coarse, fine in zip(deviations, deviations[1:], strict=False):
        assert fine * 3.0 <= coarse


@pytest.mark.parametrize("algorithm, extrapolate", [("gauss-seidel", False), ("jacobi", False),
                                                    ("gauss-seidel", True)])
def test_rollback_is_bit_exact_and_runs_repeat(plant_file, controller_file, algorithm, extrapolate, monkeypatch):
    """The rows equal a replay of the accepted steps without any trial or rejection (so every rollback
    restored the FMUs, the master's buffers and the held values' history exactly), and a second run
    gives identical rows. The run's recording arrays start at 8 rows (doubled at least 4 times),
    the replay's hold all of them at once."""
    import ballscrew_cosim.cosim.fmi.controlled as controlled

    master = _master(plant_file, controller_file, LARGE, 0.3, algorithm)
    control = _control(1e-2, LARGE, extrapolate=extrapolate)
    with monkeypatch.context() as patch:
        patch.setattr(controlled, "ROWS", 8)
        session = ControlledStepping(master, control, 0.0, 0.3)
        try:
            summary = session.run()
            taken = list(session.taken)
        finally:
            session.close()
    first = session.result()
    assert summary.rejected_steps > 0 and first.completed and len(first.data) > 8 * 2 ** 4
    replay = ControlledStepping(master, control, 0.0, 0.3)
    try:
        t = 0.0
        for h in taken:
            replay.hold.previous = replay.halves(t, h, checked=False)  # a replay: no rollback
            t = 0.3 if h == 0.3 - t else t + h
            replay.accepted(t)
    finally:
        replay.close()
    assert _identical(replay.result().data, first.data)
    second, _ = _run(master, control, 0.3)
    assert _identical(second.data, first.data)


def test_extrapolated_torque_is_more_accurate_and_cheaper_in_stick(plant_file, controller_file):
    """25 nm: the fed-back torque extrapolated to the middle of each step (second order in stick)
    against the held torque, same tolerance: measured 6.5e-6 against 4.4e-5 of the amplitude in 115
    against 365 steps."""
    runs = [_run(_master(plant_file, controller_file, SMALL, STOP_STICK),
                           _control(1e-2, SMALL, extrapolate=extrapolate), STOP_STICK) for extrapolate in (False, True)]
    (held, held_summary), (extrapolated, extrapolated_summary) = runs
    assert _deviation(extrapolated.data, SMALL) * 3.0 <= _deviation(held.data, SMALL)
    assert extrapolated_summary.steps * 2 <= held_summary.steps


def test_fixed_mode_unchanged(plant_file, controller_file):
    master = _master(plant_file, controller_file, LARGE, 0.3)
    before = master.run(0.3)
    _run(master, _control(1e-2, LARGE), 0.3)
    assert master.step == 1e-4
    after = master.run(0.3)
    assert _identical(before.data, after.data) and len(after.data) == 3001


def test_refused_before_the_run(plant_file, controller_file, monkeypatch):
    master = _master(plant_file, controller_file, LARGE, 0.3)
    with pytest.raises(ConfigError, match="error scale plant.nope: not a recorded variable"):
        ControlledStepping(master, StepControl(1e-2, {"plant.nope": 1.0}, 1e-4, 1e-9, 1e-2),
                          0.0, 0.3)
    with pytest.raises(ConfigError, match=r"tolerance = 2 is out of range \(must be a number in \(0, 1\)\)"):
        StepControl(2, {"plant.x": 1.0}, 1e-4, 1e-9, 1e-2)
    with pytest.raises(ConfigError, match="initial step = 1 s is out of range"):
        StepControl(1e-3, {"plant.x": 1.0}, 1, 1e-9, 1e-2)
    # the limits themselves (survivors of a mutation run): 0 is not positive, the bounds are inclusive
    with pytest.raises(ConfigError, match=r"error scale of plant.x = 0.0 is out of range \(must be a finite"):
        StepControl(1e-3, {"plant.x": 0.0}, 1e-4, 1e-9, 1e-2)
    with pytest.raises(ConfigError, match=r"min_step = 0.0 s is out of range"):
        StepControl(1e-3, {"plant.x": 1.0}, 1e-4, 0.0, 1e-2)
    StepControl(1e-3, {"plant.x": 1.0}, 1e-4, 1e-4, 1e-4)  # initial = min_step = max_step
    with pytest.raises(ConfigError, match=r"^stop time 0.3 s must be after the start time 0.3 s$"):  # an empty run
        ControlledStepping(master, _control(1e-2, LARGE), 0.3, 0.3)
    for flag, words in (("canGetAndSetFMUstate", "cannot get and set its state"),
                        ("canHandleVariableCommunicationStepSize", "cannot take variable steps")):
        with monkeypatch.context() as patch:
            patch.setattr(controller_file.model_description.coSimulation, flag, False)
            with pytest.raises(ConfigError, match=f"^controller {words}"):
                ControlledStepping(master, _control(1e-2, LARGE), 0.0, 0.3)


def test_defaults_of_the_steps_and_the_slip_refinement(plant_file, controller_file):
    """min_step/max_step None: initial/4096 and initial; the refinement of ``ballscrew run`` (a cap None)
    caps the step in slip (plant.sticking false at the start of a step) at max_step/8."""
    control = StepControl(1e-3, {"plant.x": LARGE}, 1e-4, refine=REFINE)
    assert (control.min_step, control.max_step, control.extrapolate) == (1e-4 / 4096, 1e-4, True)
    master = _master(plant_file, controller_file, LARGE, 0.3)
    assert control.refined() == {"plant.sticking": 1.25e-5}
    assert StepControl(1e-3, {"plant.x": LARGE}, 1e-4).refined() == {}  # no refinement unless named
    session = ControlledStepping(master, control, 0.0, 0.3)
    try:
        session.run()
    finally:
        session.close()
    data = session.result().data
    slipping = ~data["plant.sticking"][0:-1:2]  # at the start of each accepted step (two rows per step)
    taken = np.array(session.taken)
    assert np.count_nonzero(slipping) > 10 and np.all(taken[slipping] <= 1.25e-5)
    assert np.all(taken <= 1e-4) and np.max(taken[~slipping]) == 1e-4
    with pytest.raises(ConfigError, match="refined step of plant.x: not a recorded Boolean variable"):
        ControlledStepping(master, StepControl(1e-3, {"plant.x": LARGE}, 1e-4, refine={"plant.x": 1e-5}), 0.0, 0.3)


def test_states_are_taken_only_for_checked_steps(plant_file, controller_file, monkeypatch):
    """Steps at their limit after a check far within the tolerance are taken without states (no
    rollback possible): fewer than half of the accepted steps take states at 400 nm."""
    takes = []
    original = Session.take_states
    monkeypatch.setattr(Session, "take_states", lambda self, t: takes.append(1) or original(self, t))
    result, summary = _run(_master(plant_file, controller_file, LARGE, 0.3),
                                     StepControl(1e-3, {"plant.x": LARGE}, 1e-4, refine=REFINE), 0.3)
    assert result.completed and 0 < len(takes) < summary.steps / 2


def test_progress_and_stop(plant_file, controller_file, monkeypatch):
    """progress(n) is told the steps accepted since its last call; stop() true ends the run with the
    rows so far (no error)."""
    import ballscrew_cosim.cosim.fmi.controlled as controlled

    monkeypatch.setattr(controlled, "POLL", 0.0)  # ask at every step
    told, asked = [], []
    control = StepControl(1e-3, {"plant.x": LARGE}, 1e-4, refine=REFINE)
    result, summary = _run(_master(plant_file, controller_file, LARGE, 0.3), control, 0.3,
                                     progress=told.append, stop=lambda: asked.append(1) or len(asked) > 50)
    assert result.completed and result.data["time"][-1] < 0.3
    assert summary.steps == 50 and sum(told) == 50 and len(result.data) == 101
    asked.clear()  # stop() alone, without progress, is asked too (Ctrl-C on a controlled run)
    result, summary = _run(_master(plant_file, controller_file, LARGE, 0.3), control, 0.3,
                           stop=lambda: asked.append(1) or len(asked) > 50)
    assert result.completed and summary.steps == 50 and result.data["time"][-1] < 0.3


def test_a_scaled_variable_read_only_for_the_record_is_read_after_the_trial(plant_file):
    """The plant alone (torque a start value above breakaway: it slips) exchanges nothing, so ``x`` is a
    recorded-only variable, read after the trial step too: the trial and the half steps agree (no
    coupling), nothing is rejected. Measured: 161 steps, 0 rejected, estimate 1.5e-14; a trial that did
    not read ``x`` compared the half steps' ``x`` with the value before the step and rejected steps."""
    master = Master([Component("plant", plant_file)], [], 1e-4, start_values={"plant.torque": 2.0 * TORQUE_SCALE},
                    record=["plant.x", "plant.sticking"])
    result, summary = _run(master, StepControl(1e-3, {"plant.x": LARGE}, 1e-4, 1e-5, 1e-3), 0.02)
    assert result.completed and not result.data["plant.sticking"][-1]
    assert summary.rejected_steps == 0 and summary.error_estimate["plant.x"] < 1e-9


def test_one_source_feeding_two_inputs_is_extrapolated_once(plant_file, controller_file):
    """Jacobi with extrapolation, plant.theta also wired to controller.theta_ref_in (which the controller
    ignores with its own trajectory): the run is bit-identical to the one without that connection. With
    the source extrapolated once per destination input, both inputs got it extrapolated twice."""
    base = closed_loop(Scenario(preset="dual-mode", controller="aff", amplitude=LARGE, stop_time=0.05, step=1e-4,
                                algorithm="jacobi"), plant_file, controller_file)
    connections = [(f"{si}.{sv}", f"{di}.{dv}") for (si, sv), (di, dv) in base.connections]
    start = {f"{i}.{v}": x for (i, v), x in base.start_values.items()}
    record = [f"{i}.{v}" for i, v in base.record]
    rows = []
    for extra in ([], [("plant.theta", "controller.theta_ref_in")]):
        master = Master(base.components, connections + extra, 1e-4, "jacobi", start, record)
        result, _ = _run(master, StepControl(1e-3, {"plant.x": LARGE}, 1e-4, refine=REFINE), 0.05)
        assert result.completed
        rows.append(result.data)
    assert rows[0].tolist() == rows[1].tolist()


def test_rows_beyond_the_memory_limit_end_the_run_with_the_rows_so_far(plant_file, controller_file, monkeypatch):
    """The rows of a controlled run are not known in advance (the fixed mode refuses a run before it
    starts): when doubling them would pass the memory limit the run ends there, one line naming the rows,
    the GB and the limit, the rows so far kept. Measured before: no bound (a run held at the default
    min_step over 4 s needed about 3e8 rows, 34 GB)."""
    import ballscrew_cosim.cosim.fmi.memory as memory

    monkeypatch.setattr(memory, "available_memory", lambda: 2_000_000)  # 1 MB for the rows: ~8000 of them
    result, summary = _run(_master(plant_file, controller_file, LARGE, 0.3),
                                     StepControl(1e-3, {"plant.x": LARGE}, 1e-4, refine=REFINE), 0.3)
    assert result.error is not None and "recorded rows need" in result.error and "raise min_step" in result.error
    assert "\n" not in result.error
    assert len(result.data) == 4096 <= 2 * summary.steps + 2 and result.data["time"][-1] < 0.3  # the first 4096 rows
