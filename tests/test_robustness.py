"""Misuse of both FMUs from a host we do not control: each case asserts the returned status, the
logged message and that the instance still works for valid calls afterwards."""
from __future__ import annotations

import math

import pytest
from fmpy.fmi1 import FMICallException

from ballscrew_cosim.model.params import PRESETS, PlantParams
from ballscrew_cosim.model.plant import Plant, PlantState
from tests.fmi_helpers import FMU_FILES, call_refusal, initialized, refused

PLANT_LIMITS = {"J": "> 0", "theta0": "> 0", "lead": "> 0", "B": ">= 0", "Br": ">= 0", "Kr": ">= 0", "A": ">= 0"}
CONTROLLER_LIMITS = {"Kc": ">= 0", "tau": "> 0", "gamma0": ">= 0", "gamma1": ">= 0", "gamma2": ">= 0",
                     "gamma3": ">= 0", "v_c": ">= 0", "time_scale": "> 0", "blend": "> 0", "lead": "> 0",
                     "J_model": "> 0", "Kr_model": ">= 0", "Br_model": ">= 0"}


def _cases(limits):
    for name, limit in limits.items():
        yield name, math.nan, "is not finite"
        yield name, math.inf, "is not finite"
        yield name, -math.inf, "is not finite"
        yield name, -1.0, f"is out of range (must be {limit})"
        if limit == "> 0":
            yield name, 0.0, "is out of range (must be > 0)"


@pytest.fixture
def fmu(any_fmu):
    """Each FMU, the pythonfmu and the native ones (the same matrix for both kinds, issue 20 item 3)."""
    return any_fmu


PARAMETER_CASES = [(kind, *c) for kind in ("plant", "native-plant") for c in _cases(PLANT_LIMITS)] + [
    (kind, *c) for kind in ("controller", "native-controller") for c in _cases(CONTROLLER_LIMITS)]


@pytest.mark.parametrize("which,name,value,needle", PARAMETER_CASES)
def test_every_parameter_refused_at_initialization(request, which, name, value, needle):
    fmu = request.getfixturevalue(FMU_FILES[which])
    inst = fmu.instantiate(f"m_{name}")
    s = inst.slave
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    default = s.getReal([inst.vr(name)])[0]
    s.setReal([inst.vr(name)], [value])
    refused(s.exitInitializationMode, status=call_refusal(fmu))
    message = inst.last_message()
    assert message.startswith(f"{name} = {value!r} ") and needle in message, message
    s.setReal([inst.vr(name)], [default])
    s.exitInitializationMode()
    s.doStep(0.0, 1e-3)
    s.terminate()
    inst.free()


def test_unknown_value_reference_refused(fmu):
    inst = initialized(fmu, "unknown_vr")
    for call, args in ((inst.slave.setReal, ([4242], [1.0])), (inst.slave.getReal, ([4242],)),
                       (inst.slave.getBoolean, ([4242],)), (inst.slave.setInteger, ([4242], [1]))):
        refused(call, *args, status=call_refusal(fmu))
        assert "value reference 4242 is unknown" in inst.last_message()
    inst.slave.doStep(0.0, 1e-3)
    inst.slave.terminate()
    inst.free()


def test_fixed_parameter_after_initialization_refused(fmu):
    inst = initialized(fmu, "fixed_after")
    name = "J" if fmu.model_identifier == "BallScrewPlant" else "J_model"
    refused(inst.slave.setReal, [inst.vr(name)], [1.0], status=call_refusal(fmu))
    assert f"{name} is a fixed parameter and cannot be set after initialization" in inst.last_message()
    inst.slave.doStep(0.0, 1e-3)
    inst.slave.terminate()
    inst.free()


@pytest.mark.parametrize("h,needle", [(0.0, "step size = 0.0"), (-1e-3, "step size = -0.001"),
                                      (math.inf, "step size = inf"), (math.nan, "step size = nan")])
def test_bad_step_sizes_discarded(fmu, h, needle):
    inst = initialized(fmu, "bad_h")
    refused(inst.slave.doStep, 0.0, h, status="discard")
    assert needle in inst.last_message() and inst.log[-1].status == "error"
    inst.slave.doStep(0.0, 1e-3)
    inst.slave.terminate()
    inst.free()


def test_step_before_initialization_and_after_terminate_discarded(fmu):
    inst = fmu.instantiate("phases")
    s = inst.slave
    s.setupExperiment(startTime=0.0)
    refused(s.doStep, 0.0, 1e-3, status="discard")
    assert "not initialized (call exitInitializationMode first)" in inst.last_message()
    s.enterInitializationMode()
    refused(s.doStep, 0.0, 1e-3, status="discard")
    s.exitInitializationMode()
    s.doStep(0.0, 1e-3)
    s.terminate()
    refused(s.doStep, 1e-3, 1e-3, status="discard")
    assert "the FMU is terminated" in inst.last_message()
    inst.free()


def test_state_from_another_instance_refused(fmu):
    a, b = initialized(fmu, "owner_a"), initialized(fmu, "owner_b")
    a.slave.doStep(0.0, 1e-3)
    state = a.slave.getFMUstate()
    with pytest.raises(FMICallException):
        b.slave.setFMUstate(state)
    assert "taken from another instance" in b.last_message()
    b.slave.doStep(0.0, 1e-3)
    b.slave.setFMUstate(b.slave.deSerializeFMUstate(a.slave.serializeFMUstate(state)))  # the way to move it
    a.slave.freeFMUstate(state)
    for inst in (a, b):
        inst.slave.terminate()
        inst.free()


@pytest.mark.parametrize("blob,needle", [
    (b"\xff\xfe garbage", "not a valid serialized state"), (b"[1, 2, 3]", "not a valid serialized state"),
    (b'{"_model": "Other"}', "not a BallScrew"), (b'{"_model": "MODEL"}', "keys differ"),
])
def test_corrupted_serialized_state_refused_instance_still_usable(plant_file, controller_file, blob, needle):
    for fmu in (plant_file, controller_file):  # the JSON states of pythonfmu (native: test_native_state.py)
        _corrupted(fmu, blob, needle)


def _corrupted(fmu, blob, needle):
    inst = initialized(fmu, "corrupt")
    inst.slave.doStep(0.0, 1e-3)
    before = inst.slave.serializeFMUstate(inst.slave.getFMUstate())
    blob = blob.replace(b"MODEL", fmu.model_identifier.encode())
    with pytest.raises(FMICallException):
        inst.slave.setFMUstate(inst.slave.deSerializeFMUstate(blob))
    assert needle in inst.last_message() or needle.replace("BallScrew", fmu.model_identifier) in inst.last_message()
    assert inst.slave.serializeFMUstate(inst.slave.getFMUstate()) == before
    inst.slave.doStep(1e-3, 1e-3)
    inst.slave.terminate()
    inst.free()


def test_tampered_state_values_refused(plant_file):
    import json

    inst = initialized(plant_file, "tamper")
    inst.slave.doStep(0.0, 1e-3)
    state = json.loads(bytes(inst.slave.serializeFMUstate(inst.slave.getFMUstate())))
    theta, omega, p, mode = state["state"]
    for key, value, needle in (("state", [theta, omega, p, 5], "mode = 5 is not one of -1, 0, 1"),
                               ("state", [theta, omega, 1.0, mode], "exceeds theta0"),
                               ("state", [theta, "x", p, mode], "omega = 'x' is not a number"),
                               ("J", -1.0, "J = -1.0 is out of range")):
        bad = dict(state, **{key: value})
        with pytest.raises(FMICallException):
            inst.slave.setFMUstate(inst.slave.deSerializeFMUstate(json.dumps(bad).encode()))
        assert needle in inst.last_message(), inst.last_message()
    inst.slave.doStep(1e-3, 1e-3)
    inst.slave.terminate()
    inst.free()


@pytest.mark.parametrize("preset", ["table1", "dual-mode"])
def test_a_1000_second_step_is_accurate(any_plant, preset):
    """One doStep of 1e3 s under a torque above breakaway equals the stepper's 1e3 s step, and that
    equals 1e5 steps of 1e-2 s to 1e-9 relative (the per-mode solution is exact for any step)."""
    params = PRESETS[preset]
    u = 1.5 * params.breakaway_torque
    inst = initialized(any_plant, "long", **params.as_dict())
    inst.slave.setReal([inst.vr("torque")], [u])
    inst.slave.doStep(0.0, 1e3)
    theta = inst.slave.getReal([inst.vr("theta")])[0]
    plant = Plant(params)
    one = plant.advance(PlantState(), u, 1e3)
    many = PlantState()
    for _ in range(100_000):
        many = plant.advance(many, u, 1e-2)
    assert theta == one.theta
    assert abs(one.theta - many.theta) <= 1e-9 * abs(many.theta)
    inst.slave.terminate()
    inst.free()


@pytest.mark.parametrize("name,value", [("torque", math.nan), ("torque", math.inf)])
def test_plant_non_finite_input(any_plant, name, value):
    inst = initialized(any_plant, "nonfinite")
    inst.slave.setReal([inst.vr(name)], [value])
    refused(inst.slave.doStep, 0.0, 1e-3, status="discard")
    assert f"input {name} = {value!r} is not finite" in inst.last_message()
    inst.slave.setReal([inst.vr(name)], [1e-7])
    inst.slave.doStep(0.0, 1e-3)
    inst.slave.terminate()
    inst.free()


@pytest.mark.parametrize("name", ["theta", "theta_ref_in", "dtheta_ref_in", "ddtheta_ref_in"])
def test_controller_non_finite_inputs(any_controller, name):
    inst = initialized(any_controller, "cnonfinite")
    inst.slave.setReal([inst.vr(name)], [math.nan])
    refused(inst.slave.doStep, 0.0, 1e-3, status="discard")
    assert f"input {name} = nan is not finite" in inst.last_message()
    inst.slave.setReal([inst.vr(name)], [0.0])
    inst.slave.doStep(0.0, 1e-3)
    inst.slave.terminate()
    inst.free()


def test_defaults_are_table1(any_plant):
    inst = initialized(any_plant, "defaults")
    names = list(PlantParams().as_dict())
    assert inst.slave.getReal([inst.vr(n) for n in names]) == list(PlantParams().as_dict().values())
    inst.slave.terminate()
    inst.free()
