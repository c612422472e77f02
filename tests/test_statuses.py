"""FMI statuses through the master, in the fixed and the controlled mode (issue 23, items 1-3).

On the conformance FMUs (``tests/conformance/``): ``Warn`` (the Integrator, ``y += h*u``, with steps
and reads that answer fmi2Warning, a requested stop or a pythonfmu-style refusal at ``stop_at``),
``Stair`` and ``Gain``; everything through the public API (``run_system``), so that these tests
survive a restructuring of the master.

* fmi2Warning is a success (FMI 2.0, section 2.1.3): a run whose FMU warns from every ``fmi2DoStep``,
  every get call or every set call runs to the end with the same rows as without the warnings (exact equality: the
  same arithmetic), the warnings kept in its log; Warn alone (its output read for the record) and
  feeding a Gain (read for the exchange), Gauss-Seidel and Jacobi, fixed and controlled.
* After a discarded step with ``fmi2Terminated`` true, the last logged message decides (``Result.logs``):
  an error there is a failure even after several warnings, a stop request after several warnings
  (the last message not an error) is a clean stop.
* In the controlled mode, as in the fixed one (``test_conformance.py``'s Stair tests): Stair's
  requested stop at 9 s is a clean stop, its discard without ``fmi2Terminated`` a failure.
"""
from __future__ import annotations

import pytest

from ballscrew_cosim.cosim.fmi.errors import FmiCallError
from ballscrew_cosim.cosim.fmi.simulate import run_system

WARNINGS = {"w.warn_step": True, "w.warn_read": True}
STOP, STEP = 1.0, 0.25  # [s]
CONTROLLED = {"tolerance": 1e-3, "error_scales": {"w.y": 1.0}}
MODES = {"fixed": {}, "controlled": CONTROLLED}
ALGORITHMS = ["gauss-seidel", "jacobi"]


@pytest.fixture(scope="module")
def fmus(conformance_fmus):
    return {name: str(path) for name, path in conformance_fmus.items()}


def _system(fmus, shape: str) -> tuple[dict, list]:
    if shape == "alone":
        return {"w": fmus["Warn"]}, []
    return {"w": fmus["Warn"], "g": fmus["Gain"]}, [("w.y", "g.u")]


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("algorithm", ALGORITHMS)
@pytest.mark.parametrize("shape", ["alone", "feeding a gain"])
def test_warnings_from_steps_and_reads_are_successes(fmus, shape, algorithm, mode):
    system, connections = _system(fmus, shape)
    options = {"stop_time": STOP, "step": STEP, "algorithm": algorithm, **MODES[mode]}
    quiet = run_system(system, connections, **options)
    warned = run_system(system, connections, start_values=WARNINGS, **options)
    assert (warned.error, warned.stopped_by) == (None, None)
    assert warned.data["time"][-1] == STOP
    assert warned.data.tolist() == quiet.data.tolist()
    assert warned.data["w.y"].tolist() == warned.data["time"].tolist()  # u = 1: y = t, exact on these steps
    messages = [(r.status, r.message.split(":")[0]) for r in warned.logs["w"]]
    assert ("warning", "fmi2DoStep") in messages and ("warning", "fmi2GetReal") in messages
    assert {status for status, _ in messages} == {"warning"}
    assert all(r.status == "ok" for r in quiet.logs["w"])


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_warnings_from_sets_are_successes(fmus, algorithm, mode):
    """Warn fed by a Gain: the master sets ``w.u`` before every step; with every set call answering
    fmi2Warning the run ends with the rows of the quiet run, the warnings in its log (a set's status
    checked as ``> fmi2OK`` survived every other test: no FMU warned from a set)."""
    system, connections = {"g": fmus["Gain"], "w": fmus["Warn"]}, [("g.y", "w.u")]
    options = {"stop_time": STOP, "step": STEP, "algorithm": algorithm, **MODES[mode]}
    quiet = run_system(system, connections, **options)
    warned = run_system(system, connections, start_values={"w.warn_write": True}, **options)
    assert (warned.error, warned.stopped_by) == (None, None)
    assert warned.data["time"][-1] == STOP and warned.data.tolist() == quiet.data.tolist()
    messages = [(r.status, r.message.split(":")[0]) for r in warned.logs["w"]]
    assert ("warning", "fmi2SetReal") in messages and {status for status, _ in messages} == {"warning"}


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("shape, call", [("alone", "fmi2GetReal"), ("feeding a gain", "fmi2GetReal"),
                                         ("fed by a gain", "fmi2SetReal")])
def test_a_discard_from_a_get_or_a_set_is_a_failure(fmus, shape, call, mode):
    """Warn's get calls (``discard_read``: alone, its output read for the record only; feeding a Gain,
    read for the exchange) or set calls (``discard_write``: fed by a Gain) answer fmi2Discard: the
    first such call, in the initial exchange or the first row, ends the run before any step with one
    ``FmiCallError`` naming the instance, the call and the status (a status checked as ``> fmi2Discard``
    let the values through)."""
    system, connections = {"alone": _system(fmus, "alone"), "feeding a gain": _system(fmus, "feeding a gain"),
                           "fed by a gain": ({"g": fmus["Gain"], "w": fmus["Warn"]}, [("g.y", "w.u")])}[shape]
    start = {"w.discard_write": True} if call == "fmi2SetReal" else {"w.discard_read": True}
    with pytest.raises(FmiCallError) as refused:
        run_system(system, connections, start_values=start, stop_time=STOP, step=STEP, **MODES[mode])
    assert (refused.value.instance, refused.value.call, refused.value.status) == ("w", call, "discard")
    assert str(refused.value).startswith(f"w: {call} failed at t = 0 s (status discard)"), str(refused.value)


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_the_last_log_entry_decides_whether_a_discard_failed(fmus, algorithm, mode):
    """Warn warns at 0.25 s and 0.5 s, then the step into ``stop_at = 0.6`` s is discarded with
    ``fmi2Terminated`` true. With ``refuse`` its last message is the error: a failure, the rows up to
    0.5 s; without, its last message is the stop request (status ok): a clean stop at 0.6 s."""
    start = {"w.warn_step": True, "w.stop_at": 0.6}  # reads do not warn: the log ends where it decided
    options = {"stop_time": STOP, "step": STEP, "algorithm": algorithm, **MODES[mode]}
    refused = run_system({"w": fmus["Warn"]}, start_values={**start, "w.refuse": True}, **options)
    log = refused.logs["w"]
    assert len(log) >= 3 and log[0].status == "warning" and log[-1].status == "error"
    assert refused.stopped_by is None
    assert refused.error.startswith("w: fmi2DoStep failed at t = 0.5 s (status discard); log: the model refuses")
    assert refused.data["time"][-1] == 0.5
    stopped = run_system({"w": fmus["Warn"]}, start_values=start, **options)
    log = stopped.logs["w"]
    assert len(log) >= 3 and log[0].status == "warning" and log[-1].status == "ok"
    assert (stopped.error, stopped.stopped_by) == (None, "w")
    assert stopped.data["time"][-1] == 0.6


STAIR = {"step": 0.2, "tolerance": 1e-3, "error_scales": {"s.y": 1.0}}


def test_a_requested_stop_in_the_controlled_mode_is_a_clean_stop(fmus):
    """Stair asks to stop at 9 s: the run ends there, no error, ``stopped_by`` the FMU."""
    result = run_system({"s": fmus["Stair"]}, **STAIR)
    assert (result.error, result.stopped_by) == (None, "s")
    assert result.data["time"][-1] == 9.0 and result.data["time"][-2] < 9.0


def test_a_discard_without_terminated_in_the_controlled_mode_is_a_failure(fmus):
    """With ``terminates = false`` Stair discards the step into 9 s without asking to end the run: an
    error naming the FMU, the call and the time, the rows before it kept (they end at 8.8 s)."""
    result = run_system({"s": fmus["Stair"]}, start_values={"s.terminates": False}, **STAIR)
    assert result.stopped_by is None
    assert result.error.startswith("s: fmi2DoStep failed at t = 8.8 s (status discard)")
    assert "no termination asked" in result.error
    assert result.data["time"][-1] == pytest.approx(8.8, abs=1e-12) and result.data["s.counter"][-1] == 9


def test_the_stop_row_of_the_controlled_mode_holds_the_outputs_at_the_stop(fmus):
    """The controlled mode's stop row reads the recorded-only outputs too (before the one stepping kernel
    it held those of the step before: counter 9 at 9 s; the fixed mode and fmpy: 10)."""
    controlled = run_system({"s": fmus["Stair"]}, **STAIR)
    fixed = run_system({"s": fmus["Stair"]}, step=0.2)
    assert controlled.data[-1].tolist() == fixed.data[-1].tolist() == (9.0, 10, 10.0)
