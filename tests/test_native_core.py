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
import struct

import pytest
from hypothesis import given

from ballscrew_cosim.model.control import Controller, ControllerMode, ControllerParams, Reference
from ballscrew_cosim.model.params import PRESETS, PlantParams, check_model, check_value
from ballscrew_cosim.model.plant import Mode, Plant, PlantState
from ballscrew_cosim.model.trajectories import PROFILE_INDEX, make_profile
from tests.native_core import CControllerParams, CControllerState, CPlant, CProfile, c_params, c_reference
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
