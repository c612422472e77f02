"""Hostile input to both FMUs, second round (issue 11): a crafted serialized state, a state refused
half-way, steps whose result is not finite, communication points that are not finite or go back, and
calls the FMI 2.0 state machine does not allow. Each case asserts the status, the logged message and
that the instance is unchanged and still works; the cases that crashed the host run in a child
process with a memory limit and a timeout."""
from __future__ import annotations

import json
import math
import textwrap

import pytest
from fmpy.fmi1 import FMICallException

from ballscrew_cosim.fmu_build.slaves import state_format
from ballscrew_cosim.model.params import PRESETS
from tests.fmi_helpers import FMU_FILES, call_refusal, initialized, refused, run_child

HOSTILE_BLOBS = {  # name: (blob, what the refusal names)
    "deep list of the issue": (b"[" * 100_000, "100000 bytes, more than the limit of 65536 bytes"),
    "deep list": (b"[" * 60_000, "nested 60000 deep, more than the limit of 8"),
    "deep object": (b'{"a":' * 10_000, "nested 10000 deep"),
    "deep in a valid object": (b'{"a": ' + b"[" * 9 + b"]" * 9 + b"}", "nested 10 deep"),
    "long integer": (b'{"a": ' + b"9" * 5000 + b"}", "a number of 5000 characters"),
    "long float": (b'{"a": 0.' + b"1" * 5000 + b"}", "a number of 5002 characters"),
    "oversized": (b" " * (state_format.MAX_BYTES + 1) + b"{}",
                  f"more than the limit of {state_format.MAX_BYTES} bytes"),
    "not utf-8": (b"\xff\xfe{}", "UnicodeDecodeError"),
    "not an object": (b"[1, 2, 3]", "a JSON list, not an object"),
}


@pytest.fixture
def fmu(any_fmu):
    """Each FMU, the pythonfmu and the native ones (the same matrix for both kinds, issue 20 item 3)."""
    return any_fmu


def _state(inst) -> bytes:
    return bytes(inst.slave.serializeFMUstate(inst.slave.getFMUstate()))


def _restore(inst, blob: bytes) -> None:
    inst.slave.setFMUstate(inst.slave.deSerializeFMUstate(blob))


def _end(inst) -> None:
    inst.slave.terminate()
    inst.free()


# -- 1. a malformed serialized state ------------------------------------------------------------------
@pytest.mark.parametrize("which", ["plant", "controller"])
def test_malformed_serialized_state_is_refused_without_crash(which, plant_fmu, controller_fmu, child_env):
    """Each hostile blob twice (the second parse error crashed the host, exit 139): refused with a
    logged message, the instance unchanged and still stepping; the child exits 0."""
    path = {"plant": plant_fmu, "controller": controller_fmu}[which]
    script = textwrap.dedent(f"""
        from ballscrew_cosim.cosim.fmi.fmu import FmuFile
        from tests.fmi_helpers import initialized
        from tests.test_hostile_state import HOSTILE_BLOBS, _restore, _state
        inst = initialized(FmuFile({str(path)!r}), "hostile")
        inst.slave.doStep(0.0, 1e-3)
        before = _state(inst)
        for name, (blob, _) in HOSTILE_BLOBS.items():
            for attempt in range(2):
                try:
                    _restore(inst, blob)
                except Exception:
                    pass
                else:
                    raise SystemExit(f"{{name}}: accepted")
                print(name, "|", inst.last_message())
                assert _state(inst) == before, name
        inst.slave.doStep(1e-3, 1e-3)
        inst.slave.terminate()
        inst.free()
        print("done")
    """)
    run = run_child(script, child_env)
    assert run.returncode == 0 and run.stdout.endswith("done\n"), (run.returncode, run.stderr[-2000:])
    messages = {}
    for line in run.stdout.splitlines()[:-1]:
        name, message = line.split(" | ", 1)
        messages.setdefault(name, []).append(message)
    for name, (_, needle) in HOSTILE_BLOBS.items():
        assert len(messages[name]) == 2, name
        for message in messages[name]:
            assert message.startswith("FMU state refused: not a valid serialized state") and needle in message, message
            assert len(message) < 500, message


@pytest.mark.parametrize("name", list(HOSTILE_BLOBS))
def test_state_format_decode_never_raises(name):
    blob, needle = HOSTILE_BLOBS[name]
    decoded = state_format.decode(blob)
    assert list(decoded) == ["_invalid"] and needle in decoded["_invalid"], decoded


def test_state_format_limits_are_far_above_real_states(plant_file, controller_file):
    """Real states (every tunable pending, so the largest) pass the bounds with a wide margin; brackets
    inside strings do not count as nesting; NaN and infinity (an input set so) round-trip."""
    for fmu, tunables in ((plant_file, {"B": 0.1, "Br": 14.5, "Kr": 1.6, "theta0": 1e-7, "A": 0.05}),
                          (controller_file, {"Kc": 125.0, "tau": 0.05, "gamma0": 1.0, "gamma1": 1.0,
                                             "gamma2": 1.0, "gamma3": 1.0})):
        inst = initialized(fmu, "sizes")
        inst.slave.doStep(0.0, 1e-3)
        inst.slave.setReal([inst.vr(k) for k in tunables], [v / 3 for v in tunables.values()])
        blob = _state(inst)
        assert len(blob) < state_format.MAX_BYTES / 16, len(blob)
        assert state_format._depth(blob.decode()) <= 3
        assert state_format.decode(blob) == json.loads(blob)
        _end(inst)
    assert state_format.decode(b'{"a": "[[[[[[[[[[[[{{{{{{{{"}') == {"a": "[[[[[[[[[[[[{{{{{{{{"}
    decoded = state_format.decode(state_format.encode({"u": math.nan, "v": -math.inf}))
    assert math.isnan(decoded["u"]) and decoded["v"] == -math.inf


def test_state_with_a_non_finite_input_saves_and_restores(fmu):
    """An input set to NaN (accepted by fmi2SetReal, refused by the next step) does not make the state
    unserializable; restored, the step still refuses it."""
    inst = initialized(fmu, "nan_input")
    inst.slave.doStep(0.0, 1e-3)
    name = "torque" if fmu.model_identifier == "BallScrewPlant" else "theta"
    inst.slave.setReal([inst.vr(name)], [math.nan])
    blob = _state(inst)
    inst.slave.setReal([inst.vr(name)], [0.0])
    _restore(inst, blob)
    refused(inst.slave.doStep, 1e-3, 1e-3, status="discard")
    assert f"input {name} = nan is not finite" in inst.last_message()
    inst.slave.setReal([inst.vr(name)], [0.0])
    inst.slave.doStep(1e-3, 1e-3)
    _end(inst)


# -- 2. a refused state is not applied at all -----------------------------------------------------------
PLANT_BAD_STATES = [  # (changes to a valid state, needle); each also carries a valid new theta and Kr
    ({"_time": "abc"}, "_time = 'abc' is not a finite number"),
    ({"_time": 1e400}, "_time = inf is not a finite number"),
    ({"_pending": "x"}, "_pending = 'x' is not an object"),
    ({"_pending": {"J": 1.0}}, "J is a fixed parameter and cannot be set after initialization"),
    ({"_pending": {"nope": 1.0}}, "_pending sets 'nope', which is not a parameter"),
    ({"_pending": {"B": "x"}}, "B = 'x' is not a Real"),
    ({"_pending": {"B": 1.0}, "_phase": "initialization"}, "parameters are deferred only after initialization"),
    ({"_phase": ["stepping"]}, "_phase = ['stepping'] is not one of"),
    ({"lead": 0.0}, "lead = 0.0 is out of range"),
    ({"sticking_typo": 1}, "keys differ"),
]


@pytest.mark.parametrize("change,needle", PLANT_BAD_STATES)
def test_refused_plant_state_leaves_the_instance_untouched(plant_file, change, needle):
    inst = initialized(plant_file, "atomic")
    inst.slave.setReal([inst.vr("torque")], [1e-7])
    inst.slave.doStep(0.0, 1e-3)
    before = _state(inst)
    state = json.loads(before)
    theta, omega, p, mode = state["state"]
    state.update({"state": [theta + 1e-3, omega, p, mode], "Kr": 3.2, **change})
    with pytest.raises(FMICallException):
        _restore(inst, json.dumps(state).encode())
    message = inst.last_message()
    assert message.startswith("FMU state refused: ") and needle in message, message
    assert _state(inst) == before
    assert inst.slave.getReal([inst.vr("Kr")]) == [1.6]
    inst.slave.doStep(1e-3, 1e-3)
    _end(inst)


CONTROLLER_BAD_STATES = [
    ({"Kc": math.nan}, "Kc = nan is not finite"),
    ({"lead": 0.0}, "lead = 0.0 is out of range"),
    ({"trajectory": 9}, "trajectory = 9 is out of range"),
    ({"mode": 7}, "mode = 7 is out of range"),
    ({"time_scale": -1.0}, "time_scale = -1.0 is out of range"),
    ({"_pending": {"mode": 0}}, "mode is a fixed parameter"),
    ({"controller_state": [0.0, [1.0, 2.0]]}, "psi = [1.0, 2.0] is not a list of 4 numbers"),
    ({"controller_state": [0.0, [1.0, 2.0, 3.0, 1e400]]}, "w3 = inf is not finite"),
]


@pytest.mark.parametrize("change,needle", CONTROLLER_BAD_STATES)
def test_refused_controller_state_leaves_the_instance_untouched(controller_file, change, needle):
    inst = initialized(controller_file, "catomic", amplitude=400e-9)
    for k in range(3):
        inst.slave.setReal([inst.vr("theta")], [1e-6 * k])
        inst.slave.doStep(k * 1e-3, 1e-3)
    before = _state(inst)
    outputs = inst.slave.getReal([inst.vr(n) for n in ("torque", "theta_ref", "w0", "w3")])
    state = json.loads(before)
    state.update({"Kc": 99.0, "controller_state": [1.0, [1.0, 2.0, 3.0, 4.0]]} | {
        k: json.loads(json.dumps(v, allow_nan=True)) for k, v in change.items()})
    with pytest.raises(FMICallException):
        _restore(inst, json.dumps(state).encode())
    message = inst.last_message()
    assert message.startswith("FMU state refused: ") and needle in message, message
    assert _state(inst) == before
    assert inst.slave.getReal([inst.vr(n) for n in ("torque", "theta_ref", "w0", "w3")]) == outputs
    inst.slave.doStep(3e-3, 1e-3)  # lead = 0 kept would make every step fatal
    _end(inst)


def test_state_with_an_invalid_pending_tunable_restores_as_fmi2set_would(any_plant):
    """A tunable set to an invalid value between steps is a real state (fmi2SetReal defers the check):
    it restores, and the next step discards the value as it would have."""
    inst = initialized(any_plant, "pending")
    inst.slave.doStep(0.0, 1e-3)
    inst.slave.setReal([inst.vr("B")], [-1.0])
    blob = _state(inst)
    other = initialized(any_plant, "pending_b")
    _restore(other, blob)
    for i in (inst, other):
        refused(i.slave.doStep, 1e-3, 1e-3, status="discard")
        assert "B = -1.0 is out of range" in i.last_message()
        i.slave.doStep(1e-3, 1e-3)
        assert i.slave.getReal([i.vr("B")]) == [0.1]
    assert _state(inst) == _state(other)
    for i in (inst, other):
        _end(i)


# -- 4. a step whose result is not finite ------------------------------------------------------------------
def test_plant_step_with_non_finite_result_discarded(plant_file):
    """A finite input whose result overflows (u/J beyond the float range), whatever the parameter
    limits: fmi2Discard naming the parameters, the state unchanged, the next step works."""
    inst = initialized(plant_file, "overflow")
    inst.slave.doStep(0.0, 1e-3)
    before = _state(inst)
    inst.slave.setReal([inst.vr("torque")], [1.7e308])
    refused(inst.slave.doStep, 1e-3, 1.0, status="discard")
    message = inst.last_message()
    assert "the result is not finite" in message and "J = 0.00025" in message and "B/J = " in message, message
    assert inst.log[-1].status == "error"
    assert _state(inst) == before.replace(b'"torque": 0.0', b'"torque": 1.7e+308')
    inst.slave.setReal([inst.vr("torque")], [1e-7])
    inst.slave.doStep(1e-3, 1e-3)
    assert all(map(math.isfinite, inst.slave.getReal([inst.vr(n) for n in ("theta", "omega", "p", "friction_torque")])))
    _end(inst)


_RATE = "stick-mode rate (B+Br)/J + sqrt(Kr*(1+A)/J) = {} is out of range (must be <= 1.16497e+09 1/s)"


@pytest.mark.parametrize("name,value,refusal", [
    ("J", 1e-200, _RATE.format("1.46e+201")), ("J", 1e-300, _RATE.format("1.46e+301")),
    ("B", 1e200, _RATE.format("4e+203")), ("Br", 1e200, _RATE.format("4e+203")),
    ("B", 1e300, _RATE.format("4e+303")), ("Kr", 1e300, _RATE.format("6.48074069840786e+151")),
    ("B", 2e5, None),  # rate 8.0e8 1/s: accepted, just below the limit
])
def test_extreme_parameters_never_give_non_finite_outputs_with_ok(any_plant, name, value, refusal):
    """Either the parameter limits refuse the value at initialization (fmi2Fatal with the limit's exact
    message, the rate of the other parameters at Table 1), or every step is OK with finite outputs or
    discarded: never NaN with fmi2OK."""
    inst = any_plant.instantiate("extreme")
    s = inst.slave
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.setReal([inst.vr(name)], [value])
    if refusal is not None:
        refused(s.exitInitializationMode, status=call_refusal(any_plant))
        assert inst.last_message() == refusal, inst.last_message()
        inst.free()
        return
    s.exitInitializationMode()
    _assert_steps_finite_or_discarded(inst)
    _end(inst)


def _assert_steps_finite_or_discarded(inst):
    for k, u in enumerate((1e-7, 1.0, -1.0, 1e3)):
        inst.slave.setReal([inst.vr("torque")], [u])
        before = _state(inst)
        try:
            inst.slave.doStep(k * 1e-3, 1e-3)
        except FMICallException as exc:
            assert "(discard)" in str(exc) and "refused" in inst.last_message(), inst.last_message()
            assert _state(inst) == before
            return
        outputs = inst.slave.getReal([inst.vr(n) for n in ("theta", "omega", "p", "x", "friction_torque")])
        assert all(map(math.isfinite, outputs)), outputs


@pytest.mark.parametrize("name,value", [("B", 1e300), ("Br", 1e300), ("Kr", 1e300), ("A", 1e300)])
def test_tunable_set_mid_run_to_an_extreme_value_is_discarded_and_the_old_one_kept(any_plant, name, value):
    """Mid-run ``B = 1e300`` gave omega = NaN with fmi2OK: now the step is discarded (by the
    parameter limits or by the non-finite guard), the value rejected, the state unchanged."""
    params = PRESETS["table1"].as_dict()
    inst = initialized(any_plant, "midrun", **params)
    inst.slave.setReal([inst.vr("torque")], [1.5 * PRESETS["table1"].breakaway_torque])
    inst.slave.doStep(0.0, 1e-3)
    before = _state(inst)
    inst.slave.setReal([inst.vr(name)], [value])
    refused(inst.slave.doStep, 1e-3, 1e-3, status="discard")
    assert any(name in r.message for r in inst.log[-2:]), [r.message for r in inst.log[-2:]]
    assert inst.slave.getReal([inst.vr(name)]) == [params[name]]
    assert _state(inst) == before
    inst.slave.doStep(1e-3, 1e-3)
    assert all(map(math.isfinite, inst.slave.getReal([inst.vr(n) for n in ("theta", "omega", "p")])))
    _end(inst)


def test_tunables_of_a_step_with_non_finite_result_are_rejected(any_plant):
    """Valid new tunables whose step overflows (a finite torque beyond the float range): the step is
    discarded, the values rejected and the previous ones kept, as for an invalid tunable."""
    inst = initialized(any_plant, "tuned_overflow")
    inst.slave.doStep(0.0, 1e-3)
    inst.slave.setReal([inst.vr("torque")], [1.7e308])
    before = _state(inst)
    inst.slave.setReal([inst.vr("B"), inst.vr("Kr")], [0.2, 3.2])
    refused(inst.slave.doStep, 1e-3, 1.0, status="discard")
    assert inst.last_message() == ("the parameter values set since the last step (B = 0.2, Kr = 3.2) are rejected "
                                   "and the previous ones kept")
    assert "the result is not finite" in inst.log[-2].message
    assert _state(inst) == before
    inst.slave.setReal([inst.vr("torque")], [0.0])
    inst.slave.doStep(1e-3, 1e-3)
    assert inst.slave.getReal([inst.vr("B"), inst.vr("Kr")]) == [0.1, 1.6]
    _end(inst)


def test_controller_step_with_non_finite_state_discarded(any_controller):
    inst = initialized(any_controller, "coverflow", gamma0=1e300, amplitude=400e-9)
    inst.slave.doStep(0.0, 1e-3)
    inst.slave.setReal([inst.vr("theta")], [-1e300])  # w0 += gamma0*theta_ref*h*e overflows
    before = _state(inst)
    refused(inst.slave.doStep, 1e-3, 0.5, status="discard")
    message = inst.last_message()
    assert "the controller state or its torque is not finite" in message and "gamma0 = 1e+300" in message, message
    assert _state(inst) == before
    inst.slave.setReal([inst.vr("theta")], [0.0])
    inst.slave.doStep(1e-3, 1e-3)
    _end(inst)


@pytest.mark.parametrize("t", [math.nan, math.inf, -math.inf, 0.0, 1e-3, -1.0, 4e-3, 3e-3 * (1 + 2e-12), 1e300])
def test_communication_point_not_the_fmus_time_discarded(fmu, t):
    """Before the FMU's time, or after it (a crafted master state jumping the FMU forward: FMI 2.0 wants
    the end of the previous step), beyond the slack of 1e-12 relative: fmi2Discard, state unchanged."""
    inst = initialized(fmu, "time")
    for k in range(3):
        inst.slave.doStep(k * 1e-3, 1e-3)
    before = _state(inst)
    refused(inst.slave.doStep, t, 1e-3, status="discard")
    assert inst.last_message() == (f"doStep at t = {t!r} refused: the communication point must be the FMU's time "
                                   "0.003, the end of the previous step (FMI 2.0), to within 1e-12 of it (restore "
                                   "an FMU state to go back or forward)"), inst.last_message()
    assert _state(inst) == before
    inst.slave.doStep(math.nextafter(3e-3, 0.0), 1e-3)  # rounding of the host's t0 + k*h is accepted,
    inst.slave.doStep(math.nextafter(4e-3, 1.0), 1e-3)  # on either side
    _end(inst)


# -- 12. calls the FMI 2.0 state machine does not allow --------------------------------------------------
@pytest.mark.parametrize("call,needle", [
    ("setupExperiment", "fmi2SetupExperiment refused: the FMU is stepping, and FMI 2.0 accepts it only when "
                        "the FMU is instantiated; fmi2Reset starts over"),
    ("enterInitializationMode", "fmi2EnterInitializationMode refused: the FMU is stepping"),
    ("exitInitializationMode", "fmi2ExitInitializationMode refused: the FMU is stepping, and FMI 2.0 accepts "
                               "it only when the FMU is initialization"),
])
def test_life_cycle_calls_out_of_order_refused_while_stepping(fmu, call, needle):
    inst = initialized(fmu, "order")
    inst.slave.doStep(0.0, 1e-3)
    before = _state(inst)
    refused(getattr(inst.slave, call), *((0.0,) if call == "setupExperiment" else ()), status=call_refusal(fmu))
    assert needle in inst.last_message(), inst.last_message()
    assert _state(inst) == before
    inst.slave.doStep(1e-3, 1e-3)
    _end(inst)


def test_life_cycle_calls_out_of_order_refused_before_stepping(fmu):
    inst = fmu.instantiate("order0")
    s = inst.slave
    refused(s.exitInitializationMode, status=call_refusal(fmu))  # without enterInitializationMode
    assert "the FMU is instantiated" in inst.last_message()
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    for call in (lambda: s.setupExperiment(startTime=5.0), s.enterInitializationMode):
        refused(call, status=call_refusal(fmu))
        assert "the FMU is initialization" in inst.last_message()
    s.exitInitializationMode()
    s.doStep(0.0, 1e-3)  # the refused setupExperiment did not move the start time
    s.terminate()
    refused(s.setReal, [inst.vr("Kc" if fmu.model_identifier != "BallScrewPlant" else "B")], [1.0],
            status=call_refusal(fmu))
    assert "cannot be set: the FMU is terminated" in inst.last_message()
    inst.free()


def test_reset_starts_over(fmu):
    """fmi2Reset (the master's reuse path) gives an instantiated FMU: the full sequence works again."""
    inst = initialized(fmu, "reset")
    for k in range(3):
        inst.slave.doStep(k * 1e-3, 1e-3)
    inst.slave.terminate()
    inst.slave.reset()
    fresh = initialized(fmu, "fresh")
    again = inst
    again.slave.setupExperiment(startTime=0.0)
    again.slave.enterInitializationMode()
    again.slave.exitInitializationMode()
    assert _state(again).replace(b"reset", b"") == _state(fresh).replace(b"fresh", b"")
    for i in (again, fresh):
        i.slave.doStep(0.0, 1e-3)
        _end(i)


@pytest.mark.parametrize("native", [False, True], ids=["pythonfmu", "native"])
@pytest.mark.parametrize("which,name,kind", [("plant", "theta", "Real"), ("plant", "friction_torque", "Real"),
                                             ("plant", "sticking", "Boolean"), ("controller", "torque", "Real"),
                                             ("controller", "w2", "Real")])
def test_setting_an_output_refused_naming_it(request, native, which, name, kind):
    fmu = request.getfixturevalue(FMU_FILES[("native-" if native else "") + which])
    inst = initialized(fmu, "set_output")
    inst.slave.doStep(0.0, 1e-3)
    before = _state(inst)
    setter = getattr(inst.slave, f"set{kind}")
    refused(setter, [inst.vr(name)], [True if kind == "Boolean" else 1.0], status=call_refusal(fmu))
    assert inst.last_message() == f"value reference {inst.vr(name)} ({name}) cannot be set: its causality is output"
    assert _state(inst) == before
    inst.slave.doStep(1e-3, 1e-3)
    _end(inst)


# -- 13. a model constructor's arithmetic, and the owner of an in-process FMU state ------------------------
def test_quintic_with_a_tiny_time_scale_runs_as_a_step_reference(any_controller):
    """``ballscrew run --profile quintic --time-scale 1e-200`` was fmi2Fatal "ZeroDivisionError"
    (``/(T*T)`` with ``T*T`` underflowing to 0): now the move is over before the first communication
    point, so the reference is a step to the amplitude, and every step is OK with finite outputs."""
    inst = initialized(any_controller, "tiny_time_scale", integers={"trajectory": 1}, time_scale=1e-200,
                       amplitude=400e-9)
    s = inst.slave
    for k in range(3):
        s.doStep(k * 1e-3, 1e-3)
        values = s.getReal([inst.vr(n) for n in ("x_ref", "torque", "w2")])
        assert values[0] == 400e-9 and all(map(math.isfinite, values)), values
    _end(inst)


@pytest.mark.parametrize("amplitude,T", [(400e-9, 1e-200), (0.0, 1e-170), (1e-300, 1e-160)])
def test_quintic_arithmetic_never_raises(amplitude, T):
    """``Quintic.evaluate`` for any ``move_time > 0``: the acceleration ``60*A*s*(1-s)*(1-2s)/T/T`` is
    exact to rounding where it is representable, an honest overflow to inf where it is not (400 nm in
    1e-200 s), never a ZeroDivisionError (``T*T`` is 0 for ``T`` below 1.6e-162)."""
    from ballscrew_cosim.model.trajectories import Quintic

    q = Quintic(amplitude, T)
    s = 0.25
    expected = amplitude * 60.0 * s * (1.0 - s) * (1.0 - 2.0 * s) / T / T
    assert q.evaluate(s * T)[2] == expected
    assert q.evaluate(T) == (amplitude, 0.0, 0.0) and q.evaluate(0.0) == (0.0, 0.0, 0.0)
    if amplitude == 1e-300:  # representable: the hand value 60*(1/4)*(3/4)*(1/2)*A/T**2
        assert math.isclose(q.evaluate(s * T)[2], 5.625e20, rel_tol=1e-15)


def _slave(kind: str):
    """A slave of the source tree in this process (no FMU binary), through initialization mode."""
    from ballscrew_cosim.fmu_build.slaves.controller import BallScrewControllerSlave
    from ballscrew_cosim.fmu_build.slaves.plant import BallScrewPlantSlave

    slave = {"plant": BallScrewPlantSlave, "controller": BallScrewControllerSlave}[kind](instance_name=kind)
    slave.setup_experiment(0.0)
    slave.enter_initialization_mode()
    return slave


def _vr(slave, name: str) -> int:
    return next(v.value_reference for v in slave.vars.values() if v.name == name)


def test_arithmetic_error_of_a_model_constructor_is_the_usual_refusal(monkeypatch):
    """Any ArithmeticError of a model constructor (here a ZeroDivisionError forced into the profile)
    is, like an invalid value, accepted by the setter (the outputs keep their last valid preview) and
    refused at exitInitializationMode in one line naming the values set; it used to escape the setter
    as fmi2Fatal "ZeroDivisionError: float division by zero" with the value applied."""
    from ballscrew_cosim.fmu_build.slaves import controller

    def divide_by_zero(*args):
        return 1.0 / 0.0

    slave = _slave("controller")
    slave.set_integer([_vr(slave, "trajectory")], [1])
    monkeypatch.setattr(controller, "make_profile", divide_by_zero)
    slave.set_real([_vr(slave, "time_scale")], [1e-200])  # no exception: kept for exitInitializationMode
    with pytest.raises(ValueError) as info:
        slave.exit_initialization_mode()
    assert str(info.value) == ("the parameters (trajectory = 1, time_scale = 1e-200) give no model: "
                               "ZeroDivisionError: float division by zero")
    assert slave.phase == "initialization"
    monkeypatch.undo()
    slave.set_real([_vr(slave, "time_scale")], [2.0])
    slave.exit_initialization_mode()
    assert slave.do_step(0.0, 1e-3) and slave.time == 1e-3


@pytest.mark.parametrize("kind", ["plant", "controller"])
def test_state_of_a_freed_instance_is_refused_even_with_the_same_id(kind):
    """An in-process state names its owner by a per-instance token, not by ``id(self)``: after an
    instance is freed its id can be reused, so a stale state (here: one whose owner is the new
    instance's id, what the old scheme stored) must not pass as the new instance's own."""
    import gc

    old = _slave(kind)
    old.exit_initialization_mode()
    stale = old._get_fmu_state()
    del old
    gc.collect()
    new = _slave(kind)
    new.exit_initialization_mode()
    for owner in (stale["_owner"], id(new)):
        with pytest.raises(ValueError, match="FMU state refused: it was taken from another instance"):
            new._set_fmu_state({**stale, "_owner": owner})
    assert new._get_fmu_state()["_owner"] is not stale["_owner"]
    new._set_fmu_state(new._get_fmu_state())  # its own state is accepted
    new._set_fmu_state({**stale, "_owner": None})  # and a deserialized one (no owner)


def test_arithmetic_error_of_a_tuned_model_discards_the_step(monkeypatch):
    """The same for a tunable set between steps: fmi2Discard naming the values, the old ones kept."""
    from ballscrew_cosim.fmu_build.slaves import plant

    slave = _slave("plant")
    slave.exit_initialization_mode()
    assert slave.do_step(0.0, 1e-3)
    monkeypatch.setattr(plant, "PlantParams", lambda **values: 1.0 / 0.0)
    slave.set_real([_vr(slave, "Kr")], [2.0])
    messages = []
    monkeypatch.setattr(slave, "log", lambda message, status: messages.append(message))
    assert not slave.do_step(1e-3, 1e-3)
    assert messages == ["the parameters (Kr = 2.0) give no model: ZeroDivisionError: float division by zero; "
                        "the new value is rejected, the step refused and the previous parameter values are kept"]
    monkeypatch.undo()
    assert slave.Kr == 1.6 and slave.do_step(1e-3, 1e-3) and slave.time == 2e-3
