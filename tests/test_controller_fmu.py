"""The controller FMU: modelDescription, agreement with model/control.py, external reference, FMU
state, and refusal of bad parameters and inputs."""
from __future__ import annotations

import math
import xml.etree.ElementTree as ET
import zipfile

import pytest
from fmpy.validation import validate_fmu

from ballscrew_cosim.model.control import (
    Controller,
    ControllerMode,
    ControllerParams,
    FFCoefficients,
    Reference,
    model_coefficients,
)
from ballscrew_cosim.model.params import PRESETS
from ballscrew_cosim.model.trajectories import RiseAndReturn
from tests.fmi_helpers import assert_bundles, assert_imports_only_stdlib_and_own_package, initialized, refused

DUAL = PRESETS["dual-mode"]
MODEL = {f"{n}_model": getattr(DUAL, n) for n in ("J", "B", "Br", "Kr", "A")}
GAINS = {"gamma0": 1e12, "gamma1": 1e9, "gamma2": 1e4, "gamma3": 1e3}


def test_validate_fmu_reports_no_problems(controller_fmu):
    assert validate_fmu(str(controller_fmu)) == []


def test_bundled_code_imports_only_stdlib_and_its_own_package(controller_fmu):
    assert_imports_only_stdlib_and_own_package(controller_fmu)


def test_bundles_only_the_controller_and_what_it_imports(controller_fmu):
    # model/linear.py comes along with model/params.py, whose limit on the stick-mode rate is the
    # closed-form solver's range (linear.MAX_RATE); the plant's stepper itself stays out.
    assert_bundles(controller_fmu, {"fmu_build/slaves/controller.py", "fmu_build/slaves/pythonfmu_fixes.py",
                                    "model/control.py", "model/trajectories.py", "model/params.py", "model/checks.py"},
                   ("fmu_build/slaves/plant.py", "fmu_build/slaves/passthrough.py", "model/plant.py"))


def test_interface_units_dependencies(controller_fmu):
    with zipfile.ZipFile(controller_fmu) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    svs = list(root.find("ModelVariables"))
    index = {sv.get("name"): i + 1 for i, sv in enumerate(svs)}
    by_name = {sv.get("name"): sv for sv in svs}
    for name, causality, unit in [("theta", "input", "rad"), ("torque", "output", "N.m"),
                                  ("theta_ref", "output", "rad"), ("error", "output", "rad"),
                                  ("w0", "output", "N.m/rad"), ("w1", "output", "N.m.s/rad"),
                                  ("w2", "output", "N.m.s2/rad"), ("w3", "output", "N.m"),
                                  ("Kc", "parameter", "N.m/rad"), ("tau", "parameter", "rad.s/(N.m)"),
                                  ("theta_ref_in", "input", "rad"), ("dtheta_ref_in", "input", "rad/s"),
                                  ("ddtheta_ref_in", "input", "rad/s2")]:
        assert by_name[name].get("causality") == causality and by_name[name][0].get("unit") == unit, name
    assert by_name["mode"][0].tag == "Integer" and by_name["external_reference"][0].tag == "Boolean"
    deps = {int(u.get("index")): u.get("dependencies") for u in root.find("ModelStructure/Outputs")}
    torque_deps = {int(i) for i in deps[index["torque"]].split()}
    assert torque_deps == {index[n] for n in ("theta", "theta_ref_in", "dtheta_ref_in", "ddtheta_ref_in")}
    assert deps[index["w0"]] == ""  # the adapted parameters are states: no feedthrough
    units = {u.get("name") for u in root.find("UnitDefinitions")}
    assert {"rad.s/(N.m)", "N.m/(rad3.s)", "N.m.s3/rad3"} <= units


def _reference(profile, t, lead):
    x, v, a = profile.evaluate(t)
    return Reference(x / lead, v / lead, a / lead)


@pytest.mark.parametrize("mode", [0, 1, 2])
def test_fmu_equals_control_law(controller_file, mode):
    """Driven with a measured angle, the FMU's torque and w equal model/control.py exactly."""
    inst = controller_file.instantiate(f"law{mode}")
    s = inst.slave
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.setInteger([inst.vr("mode")], [mode])
    values = {"amplitude": 400e-9, **MODEL, **GAINS}
    s.setReal([inst.vr(k) for k in values], list(values.values()))
    s.exitInitializationMode()
    gamma = tuple(GAINS[f"gamma{i}"] for i in range(4))
    law = Controller(ControllerParams(ControllerMode(mode), 125.0, 0.05, gamma, 1.0),
                     model_coefficients(DUAL, FFCoefficients.MICRO))
    profile, h = RiseAndReturn(400e-9, 1.0, 0.02), 1e-3
    vrs = [inst.vr(n) for n in ("torque", "w0", "w1", "w2", "w3", "theta_ref", "error")]
    t = 0.0
    for k in range(1500):
        theta = 0.9 * profile.evaluate(t + h)[0] / DUAL.lead + 1e-6 * math.sin(7 * t)  # a "measured" angle
        s.setReal([inst.vr("theta")], [theta])
        s.doStep(t, h)
        ref = _reference(profile, t + h, DUAL.lead)
        law.advance(ref, theta, h)
        t += h
        expected = [law.torque(ref, theta), *law.state.psi, ref.theta, ref.theta - theta]
        assert s.getReal(vrs) == expected, k
    if mode == 2:
        assert law.state.psi != model_coefficients(DUAL, FFCoefficients.MICRO)  # it adapted
    s.terminate()
    inst.free()


def test_external_reference_equals_internal_trajectory(controller_file):
    profile, h, lead = RiseAndReturn(25e-9, 1.0, 0.02), 1e-3, DUAL.lead
    internal = initialized(controller_file, "internal", **MODEL, **GAINS)
    external = controller_file.instantiate("external")
    s = external.slave
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.setBoolean([external.vr("external_reference")], [True])
    s.setReal([external.vr(k) for k in {**MODEL, **GAINS}], list({**MODEL, **GAINS}.values()))
    s.exitInitializationMode()
    ins = [external.vr(n) for n in ("theta_ref_in", "dtheta_ref_in", "ddtheta_ref_in")]
    outs = ["torque", "w0", "w1", "w2", "w3", "error"]
    t = 0.0
    for k in range(1200):
        theta = 0.5 * profile.evaluate(t)[0] / lead
        for inst in (internal, external):
            inst.slave.setReal([inst.vr("theta")], [theta])
        s.setReal(ins, list(_reference(profile, t + h, lead)))  # the reference at the end of the step
        for inst in (internal, external):
            inst.slave.doStep(t, h)
        t += h
        assert (internal.slave.getReal([internal.vr(n) for n in outs])
                == external.slave.getReal([external.vr(n) for n in outs])), k
    for inst in (internal, external):
        inst.slave.terminate()
        inst.free()


def test_state_restore_and_serialize_are_bit_identical(controller_file):
    def run(inst, k0, n, h=1e-3):
        out = []
        for k in range(k0, k0 + n):
            inst.slave.setReal([inst.vr("theta")], [1e-5 * math.sin(3 * k * h)])
            inst.slave.doStep(k * h, h)
            out.append(inst.slave.getReal([inst.vr(v) for v in ("torque", "w0", "w1", "w2", "w3")]))
        return out

    inst = initialized(controller_file, "cstate_a", amplitude=400e-9, **MODEL, **GAINS)
    run(inst, 0, 200)
    saved = inst.slave.getFMUstate()
    first = run(inst, 200, 300)
    inst.slave.setFMUstate(saved)
    assert run(inst, 200, 300) == first
    other = initialized(controller_file, "cstate_b")
    other.slave.setFMUstate(other.slave.deSerializeFMUstate(inst.slave.serializeFMUstate(saved)))
    assert run(other, 200, 300) == first
    inst.slave.freeFMUstate(saved)
    for i in (inst, other):
        i.slave.terminate()
        i.free()


@pytest.mark.parametrize("name,value,needle", [
    ("Kc", -1.0, "Kc = -1.0 is out of range"), ("tau", 0.0, "tau = 0.0 is out of range"),
    ("gamma0", math.nan, "gamma0 = nan is not finite"), ("J_model", -2.5e-4, "J_model = -0.00025"),
    ("amplitude", math.inf, "amplitude = inf is not finite"),
    ("time_scale", 0.0, "time_scale = 0.0 is out of range"), ("lead", 0.0, "lead = 0.0"),
])
def test_bad_parameter_refused_at_exit_initialization(controller_file, name, value, needle):
    inst = controller_file.instantiate(f"cbad_{name}")
    s = inst.slave
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.setReal([inst.vr(name)], [value])
    refused(s.exitInitializationMode, status="fatal")
    assert needle in inst.last_message(), inst.last_message()
    s.terminate()
    inst.free()


def test_bad_integer_parameter_refused(controller_file):
    inst = controller_file.instantiate("cbad_mode")
    s = inst.slave
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.setInteger([inst.vr("mode")], [7])
    refused(s.exitInitializationMode, status="fatal")
    assert "mode = 7 is out of range (must be one of: 0 PI, 1 PI+FF, 2 PI+AFF)" in inst.last_message()
    s.setInteger([inst.vr("mode")], [1])
    s.exitInitializationMode()
    s.doStep(0.0, 1e-3)
    s.terminate()
    inst.free()


def test_bad_input_and_tunable_discarded(controller_file):
    inst = initialized(controller_file, "cbad_input", **MODEL)
    s = inst.slave
    s.doStep(0.0, 1e-3)
    before = s.getReal([inst.vr("torque"), inst.vr("w0")])
    s.setReal([inst.vr("theta")], [math.nan])
    refused(s.doStep, 1e-3, 1e-3, status="discard")
    assert "theta = nan is not finite" in inst.last_message()
    s.setReal([inst.vr("theta")], [0.0])
    assert s.getReal([inst.vr("torque"), inst.vr("w0")]) == before
    s.setReal([inst.vr("Kc")], [-5.0])
    refused(s.doStep, 1e-3, 1e-3, status="discard")
    assert "Kc = -5.0 is out of range" in inst.last_message()
    s.doStep(1e-3, 1e-3)
    assert s.getReal([inst.vr("Kc")]) == [125.0]
    s.terminate()
    inst.free()


def test_outputs_in_initialization_mode_follow_the_parameters(controller_file, plant_file):
    """A host reading outputs before exitInitializationMode (libcosim does) sees the initial values
    of the parameters set so far, the same as right after initialization."""
    ctrl = controller_file.instantiate("init_outputs")
    s = ctrl.slave
    s.setupExperiment(startTime=0.5)
    s.enterInitializationMode()
    s.setInteger([ctrl.vr("mode")], [1])
    s.setReal([ctrl.vr("amplitude"), ctrl.vr("theta")], [400e-9, 1e-5])
    outs = [ctrl.vr(n) for n in ("torque", "theta_ref", "x_ref", "error", "w0")]
    during = s.getReal(outs)
    s.exitInitializationMode()
    assert during == s.getReal(outs) and during[1] > 0.0  # the reference at t = 0.5 s of the 400 nm move
    plant = plant_file.instantiate("init_outputs_plant")
    p = plant.slave
    p.setupExperiment(startTime=0.0)
    p.enterInitializationMode()
    p.setReal([plant.vr("theta_start"), plant.vr("omega_start")], [2e-6, 1e-4])
    during = p.getReal([plant.vr("theta"), plant.vr("omega"), plant.vr("x")])
    p.exitInitializationMode()
    assert during == p.getReal([plant.vr("theta"), plant.vr("omega"), plant.vr("x")]) == [2e-6, 1e-4, 2e-9]
    for inst in (ctrl, plant):
        inst.slave.terminate()
        inst.free()
