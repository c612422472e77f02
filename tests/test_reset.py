"""``fmi2Reset``: after a reset an instance behaves exactly as a fresh one (both FMUs).

The sweeps rely on it (``cosim/studies/sweep.py`` reuses one pair of instances per worker and resets it between
samples). Each case drives an instance through a run with other parameters, a refused step and a
state in the middle of a slip burst, resets it, runs the case's parameters and inputs, and requires
every output at every step to be bit-identical to a fresh instance's; a parameter not set after the
reset must be back at its default (the second run of each case sets none).
"""
from __future__ import annotations

import math

import pytest
from fmpy.fmi1 import FMICallException

from ballscrew_cosim.model.params import preset
from tests.fmi_helpers import initialize

H, STEPS = 1e-3, 400
DUAL = preset("dual-mode")
PLANT_OUTPUTS = ("theta", "omega", "x", "friction_torque", "p")
CONTROLLER_OUTPUTS = ("torque", "theta_ref", "x_ref", "error", "w0", "w1", "w2", "w3")


def _plant_input(k: int) -> float:
    """A torque of twice the breakaway torque, a sine of 2.5 Hz: stick and slip both ways."""
    return 2.0 * DUAL.breakaway_torque * math.sin(2.0 * math.pi * 2.5 * k * H)


def _controller_input(k: int) -> float:
    """A measured angle lagging the 400 nm reference [rad]."""
    return 0.3e-3 * math.sin(math.pi * k * H)


PLANT = ("BallScrewPlant", PLANT_OUTPUTS, "torque", _plant_input,
         {"Kr": DUAL.Kr, "theta0": DUAL.theta0, "omega_start": 1e-3}, {}, {})
CONTROLLER = ("BallScrewController", CONTROLLER_OUTPUTS, "theta", _controller_input,
              {"amplitude": 400e-9, "Kc": 300.0, "gamma0": 1e5, "gamma1": 1e3, "gamma2": 0.1, "gamma3": 1e2,
               "Kr_model": DUAL.Kr}, {"mode": 2, "trajectory": 1}, {"w_from_model": False})


def _run(inst, outputs, input_name, signal, boolean_outputs=()) -> list:
    """Every output after every step (exact values)."""
    s, vr_in = inst.slave, inst.vr(input_name)
    vrs, vrs_bool = [inst.vr(n) for n in outputs], [inst.vr(n) for n in boolean_outputs]

    def row() -> list:
        return s.getReal(vrs) + (list(s.getBoolean(vrs_bool)) if vrs_bool else [])

    rows = [row()]
    for k in range(STEPS):
        s.setReal([vr_in], [signal(k)])
        s.doStep(k * H, H)
        rows.append(row())
    return rows


@pytest.mark.parametrize("native", [False, True], ids=["pythonfmu", "native"])
@pytest.mark.parametrize("case", [PLANT, CONTROLLER], ids=["plant", "controller"])
@pytest.mark.parametrize("second_with_defaults", [False, True], ids=["same-parameters", "defaults"])
def test_reset_instance_equals_a_fresh_one(request, case, second_with_defaults, native):
    name, outputs, input_name, signal, reals, integers, booleans = case
    booleans_out = ("sticking",) if name == "BallScrewPlant" else ()
    target = ({}, {}, {}) if second_with_defaults else (reals, integers, booleans)
    fmu = request.getfixturevalue(("native_" if native else "") + ("plant_file" if name == "BallScrewPlant"
                                                                   else "controller_file"))
    fresh = fmu.instantiate("fresh")
    initialize(fresh, *target)
    expected = _run(fresh, outputs, input_name, signal, booleans_out)
    fresh.slave.terminate()
    fresh.free()

    used = fmu.instantiate("used")
    initialize(used, reals, integers, booleans)
    _run(used, outputs, input_name, lambda k: 3.0 * signal(k), booleans_out)
    used.slave.setReal([used.vr(input_name)], [math.nan])
    with pytest.raises(FMICallException):  # a refused step (fmi2Discard) before the reset
        used.slave.doStep(STEPS * H, H)
    used.slave.reset()
    initialize(used, *target)
    got = _run(used, outputs, input_name, signal, booleans_out)
    used.slave.terminate()
    used.free()
    assert len(got) == len(expected) == STEPS + 1
    for k, (a, b) in enumerate(zip(got, expected, strict=True)):
        assert a == b, (k, a, b)
    if name == "BallScrewPlant" and not second_with_defaults:
        assert {row[-1] for row in expected} == {True, False}  # the run sticks and slips
