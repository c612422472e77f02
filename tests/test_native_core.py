"""The C core of the native FMUs against the Python model: one model in two implementations (issue 20
item 4), driven directly (ctypes, ``tests/native_core.py``).

Compiled with ``-ffp-contract=off`` and without fast-math, the C core performs the Python reference's
floating-point operations in the same order and calls the same libm (``math.exp``, ``expm1``, ``sin``...
of CPython are the C library's functions in this very process), so the results are required to be
bit-identical, not merely close: measured on x86-64 glibc, every value of every case here is
identical. The modes, the switch counts and the flags are compared exactly. Cases: the property
tests' scenarios (``tests/test_stepper_invariants.py``: random parameters, states, torque sequences
and steps), the stick-boundary cases of the breakaway fix (``tests/test_stepper_boundary.py``), long
seeded random sequences through stick, slip, breakaway and reversal, the reference moves and the
control law, and the checks' messages (the FMUs log the Python wording).
"""
from __future__ import annotations

import ctypes
import math
import random
import shutil
import struct

import pytest
from hypothesis import given

import ballscrew_cosim.model.plant as plant_module
from ballscrew_cosim.cosim.fmi.fmu import FmuFile
from ballscrew_cosim.fmu_build.native_build import NATIVE, compile_library
from ballscrew_cosim.model.control import Controller, ControllerMode, ControllerParams, Reference
from ballscrew_cosim.model.params import PRESETS, PlantParams, check_model, check_value
from ballscrew_cosim.model.plant import Mode, Plant, PlantState
from ballscrew_cosim.model.trajectories import PROFILE_INDEX, make_profile
from tests.fmi_helpers import initialized, refused
from tests.native_core import (
    CORE_SOURCES,
    CControllerParams,
    CControllerState,
    Core,
    CPlant,
    CPlantState,
    CProfile,
    c_params,
    c_reference,
    repacked,
    unpacked_sources,
)
from tests.properties import examples
from tests.test_stepper_boundary import CASES, _combinations
from tests.test_stepper_invariants import UNDAMPED, UNDAMPED_SOFT, scenarios

DUAL, TABLE1 = PRESETS["dual-mode"], PRESETS["table1"]


def _bits(state: PlantState) -> tuple:
    """The state's exact bits (``-0.0`` and ``0.0`` differ; NaNs of one pattern agree)."""
    return (*(struct.pack("<d", x) for x in state[:3]), int(state.mode))


@given(scenarios())
@examples(200)
def test_property_scenarios_bit_identical(native_core, scenario):
    """The property tests' random parameters, start states, torque sequences and steps: every state
    of the C stepper equals the Python stepper's, bit for bit."""
    P, start, torques, h = scenario
    python, c = Plant(P), CPlant(native_core, P)
    a = b = start
    for u in torques:
        a, b = python.advance(a, u, h), c.advance(b, u, h)
        assert _bits(a) == _bits(b), (P, start, u, h, a, b)
        assert python.friction_torque(a) == c.friction_torque(b)


@pytest.mark.parametrize("case, side, outward_velocity, multiple", list(_combinations()))
def test_stick_boundary_cases_bit_identical(native_core, case, side, outward_velocity, multiple):
    """The stick-boundary cases of the breakaway fix (test_stepper_boundary): settle and 5 steps."""
    P, h = CASES[case]
    torque = side * multiple * P.breakaway_torque
    start = PlantState(0.0, side * outward_velocity, side * P.theta0, Mode.STICK)
    python, c = Plant(P), CPlant(native_core, P)
    a, b = python.settle(start, torque), c.settle(start, torque)
    assert _bits(a) == _bits(b)
    for _ in range(5):
        a, b = python.settle(python.advance(a, torque, h), torque), c.settle(c.advance(b, torque, h), torque)
        assert _bits(a) == _bits(b), (a, b)


#: (parameters, step [s], torque amplitude [x breakaway]): Table 1's stick mode creeps ((B+Br)/K = 8.7 s),
#: so its torque is larger to break away within a half period of the torque (0.035 s).
LONG_CASES = {"dual-mode": (DUAL, 1e-3, 3.0), "table1": (TABLE1, 1e-4, 1000.0), "undamped": (UNDAMPED, 1e-2, 3.0),
              "undamped-soft": (UNDAMPED_SOFT, 1e-2, 3.0)}


@pytest.mark.parametrize("name", list(LONG_CASES))
def test_long_random_sequences_identical(native_core, name):
    """10,000 steps (seeded) of torques around breakaway with random steps: the same states at every
    step, so the same switches (counted: the run crosses stick <-> slip in both directions, and reverses:
    a slip follows one the other way)."""
    P, h0, amplitude = LONG_CASES[name]
    rng = random.Random(f"native-core-{name}")
    python, c = Plant(P), CPlant(native_core, P)
    a = b = PlantState()
    switches, reversals, modes, last_slip = 0, 0, set(), None
    for k in range(10_000):
        u = P.breakaway_torque * amplitude * (math.sin(2 * math.pi * k / 700.0) + rng.uniform(-0.2, 0.2))
        h = h0 * rng.choice((1.0, 0.5, 0.1, rng.uniform(0.01, 3.0)))
        before = a
        a, b = python.advance(a, u, h), c.advance(b, u, h)
        assert _bits(a) == _bits(b), (k, a, b)
        switches += a.mode != before.mode
        if a.mode != Mode.STICK:  # a reversal: a slip the other way than the last one
            reversals += last_slip is not None and a.mode != last_slip
            last_slip = a.mode
        modes.add(a.mode)
    assert modes == {Mode.SLIP_NEG, Mode.STICK, Mode.SLIP_POS}, modes
    assert switches >= 20 and reversals >= 10, (switches, reversals)


@pytest.mark.parametrize("profile", list(PROFILE_INDEX))
@pytest.mark.parametrize("amplitude,time_scale,blend,t_start", [(400e-9, 1.0, 0.02, 0.0), (-25e-9, 0.1, 0.02, 0.3),
                                                                (1e-3, 2.5, 0.4, -1.0)])
def test_reference_moves_identical(native_core, profile, amplitude, time_scale, blend, t_start):
    """Every trajectory of the controller FMU at 2,000 times (before, during and after the move)."""
    python = make_profile(profile, amplitude, time_scale, blend, t_start)
    c = CProfile(native_core, PROFILE_INDEX[profile], amplitude, time_scale, blend, t_start)
    assert c.error is None
    for k in range(2000):
        t = t_start - 0.5 + k * (python.duration + 1.0) / 2000
        assert python.evaluate(t) == c.evaluate(t), t


@pytest.mark.parametrize("args,message", [
    ((0, 25e-9, 1.0, 0.5, 0.0), "blend = 0.5 is out of range (must be < rise_time/2 = 0.5)"),
    ((2, 25e-9, 1e-320, 0.02, 0.0), "frequency = inf is not finite (must be a finite number > 0)"),
    ((3, 25e-9, 0.1, 0.06, 0.0), "blend = 0.06 is out of range (must be < rise_time/2 = 0.05)"),
])
def test_reference_move_refusals_word_for_word(native_core, args, message):
    kind, amplitude, time_scale, blend, t_start = args
    with pytest.raises(ValueError) as info:
        make_profile(list(PROFILE_INDEX)[kind], amplitude, time_scale, blend, t_start)
    assert str(info.value) == message
    assert CProfile(native_core, *args).error == message


@pytest.mark.parametrize("mode", list(ControllerMode))
def test_control_law_identical(native_core, mode):
    """1,000 steps of Eq. 6-10 with adaptation gains and a random measured angle."""
    params = ControllerParams(mode, 300.0, 0.05, (1e5, 1e3, 0.1, 1e2), 0.7)
    python = Controller(params, (1.68, 14.6, 2.5e-4, 0.3))
    four = ctypes.c_double * 4
    cp = CControllerParams(int(mode), params.Kc, params.tau, four(*params.gamma), params.v_c)
    cs = CControllerState(0.0, four(*python.state.psi))
    rng = random.Random(f"control-{mode}")
    for k in range(1000):
        ref = Reference(1e-4 * math.sin(k / 50), 1e-3 * math.cos(k / 50), -1e-2 * math.sin(k / 50))
        theta, h = ref.theta + rng.uniform(-1e-5, 1e-5), rng.choice((1e-4, 1e-3, 3.7e-4))
        assert python.torque(ref, theta) == native_core.lib.bs_controller_torque(cp, cs, c_reference(ref), theta)
        python.advance(ref, theta, h)
        native_core.lib.bs_controller_advance(cp, cs, c_reference(ref), theta, h)
        assert (python.state.integral, *python.state.psi) == (cs.integral, *cs.psi), k


def test_repr_is_pythons(native_core):
    """The messages print values as Python's repr: 20,000 random floats over the whole range, and the
    edge cases of the layout (exponent form from 1e16 and below 1e-4, -0.0, subnormals)."""
    rng = random.Random("repr")
    values = [0.0, -0.0, 1e16, 1e15, 9999999999999998.0, 1e-4, 1e-5, 0.1, 1 / 3, 5e-324, 1.7976931348623157e308,
              2.2250738585072014e-308, 123.456, -1.5, 100.0, math.inf, -math.inf, math.nan]
    values += [struct.unpack("<d", struct.pack("<Q", rng.getrandbits(63)))[0] for _ in range(20_000)]
    for x in values:
        assert native_core.repr(x) == repr(x), x


@pytest.mark.parametrize("name", ["J", "B", "Br", "Kr", "theta0", "A", "lead", "J_model", "Kr_model"])
@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf, -1.0, 0.0, 1e-320, 5e-309, 1.0])
def test_parameter_checks_word_for_word(native_core, name, value):
    """``model.params.check_value`` (with the controller's ``_model`` names) and its C twin agree on
    every value: the same refusal, to the character, or both accept."""
    base = name.removesuffix("_model")
    try:
        check_value(base, value)
        expected = None
    except ValueError as exc:
        expected = f"{name}{str(exc)[len(base):]}"
    assert native_core.check(native_core.lib.bs_check_plant_value, name.encode(), value) == expected


@pytest.mark.parametrize("changes", [{"J": 1e-200}, {"B": 1e300}, {"Kr": 1e300}, {"A": 1e300, "Kr": 1.0},
                                     {"Kr": 1e300, "theta0": 1e10, "J": 1e300}, {"lead": 1e300, "theta0": 1e10},
                                     {}])
def test_model_limits_word_for_word(native_core, changes):
    P = PlantParams.__new__(PlantParams)
    for name, value in {**TABLE1.as_dict(), **changes}.items():
        object.__setattr__(P, name, value)
    try:
        check_model(P)
        expected = None
    except ValueError as exc:
        expected = str(exc)
    assert native_core.check(native_core.lib.bs_check_plant_model, c_params(P)) == expected


# -- the refusal of a step with too many stick/slip switches ----------------------------------------------
MAX_EVENTS_LINE = b"#define BS_MAX_EVENTS_PER_STEP 10000"


def _capped_core(tmp_path, cap: int) -> Core:
    """The C core built as the ``native_core`` fixture builds it, from a copy of its sources whose
    ``BS_MAX_EVENTS_PER_STEP`` is ``cap`` (the only change)."""
    folder = tmp_path / f"core_{cap}"
    shutil.copytree(NATIVE / "core", folder)
    header = (folder / "core.h").read_bytes()
    assert header.count(MAX_EVENTS_LINE) == 1
    (folder / "core.h").write_bytes(header.replace(MAX_EVENTS_LINE, b"#define BS_MAX_EVENTS_PER_STEP %d" % cap))
    target = folder / "libballscrew_core.so"
    compile_library(folder, target, list(CORE_SOURCES), extra=("-fvisibility=default",))
    return Core(target)


#: (parameters, start state, torque [x breakaway], step [s], the switches Python's stepper locates in
#: the step): none; a breakaway; a slip that stops, sticks and breaks away the other way; the same after
#: a stick that breaks away; and an undamped one that sticks again at the end (the most found: 4)
EVENT_CASES = [(DUAL, PlantState(), -3.0, 1e-3, 0), (DUAL, PlantState(), -3.0, 0.1, 1),
               (DUAL, PlantState(0.0, 1e-3, DUAL.theta0, Mode.SLIP_POS), -3.0, 0.1, 2),
               (DUAL, PlantState(0.0, 0.3, 0.99 * DUAL.theta0, Mode.STICK), -10.0, 0.1, 3),
               (UNDAMPED, PlantState(0.0, 0.05, 0.99 * UNDAMPED.theta0, Mode.STICK), -0.5, 1.0, 4)]


def test_the_event_caps_are_one(monkeypatch):
    """The two implementations stop at the same number of switches in one step (10,000). Unreachable
    with valid inputs: with B, Br >= 0 and a torque held over the step the energy never grows, so a
    step has at most a few switches (stick, slip one way, stick, slip the other way, stick: the cases
    below have 0 to 4, the most found over a grid of states, torques and steps up to 100 s); the cap
    is therefore compared by lowering it in both."""
    assert int(MAX_EVENTS_LINE.split()[-1]) == plant_module._MAX_EVENTS_PER_STEP == 10_000
    assert MAX_EVENTS_LINE in (NATIVE / "core" / "core.h").read_bytes()
    counted = []
    advance_to_event = Plant._advance_to_event

    def counting(self, *args):
        state, t_event = advance_to_event(self, *args)
        counted.append(t_event is not None)
        return state, t_event

    monkeypatch.setattr(Plant, "_advance_to_event", counting)
    for P, start, multiple, h, switches in EVENT_CASES:
        counted.clear()
        Plant(P).advance(start, multiple * P.breakaway_torque, h)
        assert sum(counted) == switches, (start, h, counted)


@pytest.mark.parametrize("cap", [1, 2, 3, 4])
def test_too_many_events_refused_alike(monkeypatch, tmp_path, cap):
    """With the cap lowered to 1, 2, 3 or 4 in both (``BS_MAX_EVENTS_PER_STEP`` compiled in, the module's
    ``_MAX_EVENTS_PER_STEP`` patched), each step of 0 to 4 switches: where Python's stepper raises
    its RuntimeError, the C stepper answers ``BS_STEP_TOO_MANY_EVENTS`` and leaves the state as it was;
    elsewhere both give the same state, bit for bit (a step whose switches reach the cap is refused
    by both, as the loops are written)."""
    core = _capped_core(tmp_path, cap)
    monkeypatch.setattr(plant_module, "_MAX_EVENTS_PER_STEP", cap)
    refused_cases = 0
    for P, start, multiple, h, switches in EVENT_CASES:
        python, c = Plant(P), CPlant(core, P)
        u = multiple * P.breakaway_torque
        state = CPlantState(start.theta, start.omega, start.p, int(start.mode))
        result = core.lib.bs_plant_advance(c.buffer, ctypes.byref(state), u, h)
        if switches >= cap:
            with pytest.raises(RuntimeError, match=f"^more than {cap} stick/slip switches in one step of {h!r} s$"):
                python.advance(start, u, h)
            assert result == 1  # BS_STEP_TOO_MANY_EVENTS
            assert (state.theta, state.omega, state.p, state.mode) == (*start[:3], int(start.mode))
            refused_cases += 1
        else:
            assert result == 0
            assert _bits(python.advance(start, u, h)) == _bits(PlantState(state.theta, state.omega, state.p,
                                                                        Mode(state.mode)))
    assert refused_cases == sum(s >= cap for *_, s in EVENT_CASES) >= 1


def test_the_native_plant_refuses_too_many_events_with_pythons_message(native_plant_fmu, monkeypatch, tmp_path):
    """The native plant FMU built (with the build's flags) from its own ``sources/`` with the cap at 1:
    the step with one switch is refused with fmi2Error and the message of Python's RuntimeError, the
    outputs keep the state before it, and a shorter step without a switch then runs. (The pythonfmu
    FMU lets the RuntimeError through, which pythonfmu turns into fmi2Fatal.)"""
    sources = tmp_path / "sources"
    entries = unpacked_sources(native_plant_fmu, tmp_path)
    header = (sources / "core.h").read_bytes()
    assert header.count(MAX_EVENTS_LINE) == 1
    (sources / "core.h").write_bytes(header.replace(MAX_EVENTS_LINE, b"#define BS_MAX_EVENTS_PER_STEP 1"))
    library = tmp_path / "BallScrewPlant.so"
    compile_library(sources, library, sorted(p.name for p in sources.glob("*.c")))
    rebuilt = repacked(entries, "BallScrewPlant", library, tmp_path / "BallScrewPlant.fmu")
    monkeypatch.setattr(plant_module, "_MAX_EVENTS_PER_STEP", 1)
    _, start, multiple, h, _ = EVENT_CASES[1]
    u = multiple * DUAL.breakaway_torque
    with pytest.raises(RuntimeError) as python_refusal:
        Plant(DUAL).advance(start, u, h)
    with FmuFile(rebuilt) as fmu:
        inst = initialized(fmu, "capped", Kr=DUAL.Kr, theta0=DUAL.theta0)
        outputs = [inst.vr(n) for n in ("theta", "omega", "p")]
        inst.slave.setReal([inst.vr("torque")], [u])
        refused(inst.slave.doStep, 0.0, h, status="error")
        assert str(python_refusal.value) in inst.last_message(), inst.last_message()
        assert inst.slave.getReal(outputs) == [0.0, 0.0, 0.0]
        inst.slave.doStep(0.0, 1e-3)
        assert inst.slave.getReal(outputs) == list(Plant(DUAL).advance(start, u, 1e-3)[:3])
        inst.slave.terminate()
        inst.free()
