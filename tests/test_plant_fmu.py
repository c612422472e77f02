"""The plant FMU: modelDescription, agreement with the stepper, FMU state, self-containment and the
refusal of bad input (statuses as documented in the README)."""
from __future__ import annotations

import math
import subprocess
import sys
import textwrap
import xml.etree.ElementTree as ET
import zipfile

import pytest
from fmpy.validation import validate_fmu

from ballscrew_cosim.model.params import PRESETS, PlantParams
from ballscrew_cosim.model.plant import Mode, Plant, PlantState
from tests.fmi_helpers import assert_bundles, assert_imports_only_stdlib_and_own_package, initialized, refused

OUTPUTS = ("theta", "omega", "x", "friction_torque", "p")
DUAL = PRESETS["dual-mode"]


def _model_description(fmu_path) -> ET.Element:
    with zipfile.ZipFile(fmu_path) as z:
        return ET.fromstring(z.read("modelDescription.xml"))


def test_validate_fmu_reports_no_problems(plant_fmu):
    assert validate_fmu(str(plant_fmu)) == []


def test_interface_units_and_structure(plant_fmu):
    root = _model_description(plant_fmu)
    svs = {sv.get("name"): sv for sv in root.find("ModelVariables")}
    expected = {  # name: (causality, unit)
        "torque": ("input", "N.m"), "theta": ("output", "rad"), "omega": ("output", "rad/s"),
        "x": ("output", "m"), "friction_torque": ("output", "N.m"), "p": ("output", "rad"),
        "sticking": ("output", None), "J": ("parameter", "kg.m2"), "B": ("parameter", "N.m.s/rad"),
        "Br": ("parameter", "N.m.s/rad"), "Kr": ("parameter", "N.m/rad"), "theta0": ("parameter", "rad"),
        "A": ("parameter", "1"), "lead": ("parameter", "m/rad"), "theta_start": ("parameter", "rad"),
        "omega_start": ("parameter", "rad/s"),
    }
    assert set(svs) == set(expected)
    for name, (causality, unit) in expected.items():
        sv = svs[name]
        assert sv.get("causality") == causality, name
        assert sv.get("description"), name
        assert sv[0].get("unit") == unit, name
    assert svs["sticking"][0].tag == "Boolean"
    assert svs["x"][0].get("displayUnit") == "nm" and svs["theta"][0].get("displayUnit") == "urad"
    table1 = PlantParams()
    for name in ("J", "B", "Br", "Kr", "theta0", "A", "lead"):
        assert float(svs[name][0].get("start")) == getattr(table1, name)
    units = {u.get("name"): u for u in root.find("UnitDefinitions")}
    assert units["N.m"].find("BaseUnit").attrib == {"kg": "1", "m": "2", "s": "-2"}
    assert units["m"].find("DisplayUnit").attrib == {"name": "nm", "factor": "1000000000.0"}
    assert units["rad"].find("DisplayUnit").attrib == {"name": "urad", "factor": "1000000.0"}
    assert root.find("DefaultExperiment").get("stepSize") == "0.0001"
    cs = root.find("CoSimulation").attrib
    assert cs["canGetAndSetFMUstate"] == "true" and cs["canSerializeFMUstate"] == "true"
    assert cs["needsExecutionTool"] == "true"
    outputs = root.find("ModelStructure/Outputs")
    assert all(u.get("dependencies") == "" for u in outputs)  # no direct feedthrough from torque


def _torque(k: int, h: float) -> float:
    """Sine torque of twice the dual-mode breakaway torque: crosses breakaway repeatedly."""
    return 2.0 * DUAL.breakaway_torque * math.sin(2.0 * math.pi * 2.0 * k * h)


def test_fmu_equals_stepper_step_for_step(plant_file):
    """The FMU runs the same code as model/: outputs must be identical (no tolerance) at every step."""
    inst = initialized(plant_file, "step_for_step", **{k: getattr(DUAL, k) for k in ("Kr", "theta0")})
    s, vrs = inst.slave, [inst.vr(n) for n in OUTPUTS]
    plant, state, h = Plant(DUAL), PlantState(), 1e-3
    switches = 0
    for k in range(1000):
        u = _torque(k, h)
        s.setReal([inst.vr("torque")], [u])
        s.doStep(k * h, h)
        new = plant.advance(state, u, h)
        switches += new.mode != state.mode
        state = new
        expected = [state.theta, state.omega, DUAL.lead * state.theta, plant.friction_torque(state), state.p]
        assert s.getReal(vrs) == expected, k
        assert s.getBoolean([inst.vr("sticking")]) == [state.mode == Mode.STICK]
    assert switches >= 4  # the profile really crosses breakaway
    s.terminate()
    inst.free()


def _run(inst, k0: int, n: int, h: float = 1e-3) -> list[list[float]]:
    out = []
    for k in range(k0, k0 + n):
        inst.slave.setReal([inst.vr("torque")], [_torque(k, h)])
        inst.slave.doStep(k * h, h)
        out.append(inst.slave.getReal([inst.vr(n) for n in OUTPUTS]) + inst.slave.getBoolean([inst.vr("sticking")]))
    return out


def test_state_restore_and_serialize_are_bit_identical(plant_file):
    params = {k: getattr(DUAL, k) for k in ("Kr", "theta0")}
    inst = initialized(plant_file, "state_a", **params)
    _run(inst, 0, 120)  # into the run, past the first breakaway
    saved = inst.slave.getFMUstate()
    first = _run(inst, 120, 300)
    assert len({row[-1] for row in first}) == 2  # the repeated stretch crosses stick and slip
    inst.slave.setFMUstate(saved)
    assert _run(inst, 120, 300) == first
    blob = inst.slave.serializeFMUstate(saved)
    other = initialized(plant_file, "state_b")  # Table 1 defaults: the state carries the parameters
    other.slave.setFMUstate(other.slave.deSerializeFMUstate(blob))
    assert _run(other, 120, 300) == first
    inst.slave.freeFMUstate(saved)
    for i in (inst, other):
        i.slave.terminate()
        i.free()


BAD_PARAMETERS = [
    ("J", -1.0, "must be > 0"), ("J", 0.0, "must be > 0"), ("theta0", 0.0, "must be > 0"),
    ("lead", -1e-3, "must be > 0"), ("Kr", math.nan, "not finite"), ("B", math.inf, "not finite"),
    ("Br", -14.5, "must be >= 0"), ("A", -0.05, "must be >= 0"), ("theta_start", math.nan, "not finite"),
]


@pytest.mark.parametrize("name,value,limit", BAD_PARAMETERS)
def test_bad_parameter_refused_at_exit_initialization(plant_file, name, value, limit):
    inst = plant_file.instantiate(f"bad_{name}")
    s = inst.slave
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.setReal([inst.vr(name)], [value])
    refused(s.exitInitializationMode, status="fatal")
    message = inst.last_message()
    assert f"{name} = {value!r}" in message and limit in message, message
    s.setReal([inst.vr(name)], [getattr(PlantParams(), name, 0.0)])  # correct it: the instance still works
    s.exitInitializationMode()
    s.setReal([inst.vr("torque")], [1e-7])
    s.doStep(0.0, 1e-3)
    assert s.getReal([inst.vr("theta")])[0] > 0.0
    s.terminate()
    inst.free()


def _outputs(inst):
    return inst.slave.getReal([inst.vr(n) for n in OUTPUTS])


@pytest.mark.parametrize("torque,h,needle", [
    (math.nan, 1e-3, "torque = nan"), (math.inf, 1e-3, "torque = inf"), (-math.inf, 1e-3, "torque = -inf"),
    (1e-7, 0.0, "step size = 0.0"), (1e-7, -1e-3, "step size = -0.001"), (1e-7, math.nan, "step size = nan"),
])
def test_bad_step_discarded_state_unchanged(plant_file, torque, h, needle):
    inst = initialized(plant_file, "bad_step")
    s = inst.slave
    s.setReal([inst.vr("torque")], [1e-7])
    s.doStep(0.0, 1e-3)
    before = _outputs(inst)
    s.setReal([inst.vr("torque")], [torque])
    refused(s.doStep, 1e-3, h, status="discard")
    assert needle in inst.last_message() and inst.log[-1].status == "error", inst.last_message()
    assert _outputs(inst) == before
    s.setReal([inst.vr("torque")], [1e-7])
    s.doStep(1e-3, 1e-3)  # usable again
    assert _outputs(inst)[0] > before[0]
    s.terminate()
    inst.free()


def test_bad_tunable_between_steps_rejected_previous_kept(plant_file):
    inst = initialized(plant_file, "bad_tunable")
    s = inst.slave
    s.setReal([inst.vr("torque")], [1e-7])
    s.doStep(0.0, 1e-3)
    s.setReal([inst.vr("theta0")], [-1e-7])
    refused(s.doStep, 1e-3, 1e-3, status="discard")
    assert "theta0 = -1e-07" in inst.last_message() and "must be > 0" in inst.last_message()
    s.doStep(1e-3, 1e-3)
    assert s.getReal([inst.vr("theta0")]) == [PlantParams().theta0]
    s.setReal([inst.vr("Kr")], [3.2])  # a valid tunable change is applied at the next step
    s.doStep(2e-3, 1e-3)
    assert s.getReal([inst.vr("Kr")]) == [3.2]
    s.terminate()
    inst.free()


def test_fixed_parameter_after_initialization_refused(plant_file):
    inst = initialized(plant_file, "fixed_after_init")
    refused(inst.slave.setReal, [inst.vr("J")], [1e-3], status="fatal")
    assert "J is a fixed parameter" in inst.last_message()
    assert inst.slave.getReal([inst.vr("J")]) == [PlantParams().J]
    inst.slave.doStep(0.0, 1e-3)
    inst.slave.terminate()
    inst.free()


def test_many_refusals_do_not_crash_the_host(plant_fmu):
    """pythonfmu 0.7 drops a reference per Python exception; without the framework's balancing, the
    second refused call in an instance crashed the process (segmentation fault). Run in a subprocess
    so that a crash is a failure, not a dead test session."""
    script = textwrap.dedent(f"""
        import math
        from ballscrew_cosim.cosim.fmi.fmu import FmuFile
        from tests.fmi_helpers import initialized
        from fmpy.fmi1 import FMICallException
        f = FmuFile({str(plant_fmu)!r})
        inst = initialized(f, "many")
        s = inst.slave
        # each refused call: fmi2Fatal and its own message (README "Bad input and statuses")
        calls = (("fmi2SetReal", lambda: s.setReal([inst.vr("J")], [1.0]),
                  "J is a fixed parameter and cannot be set after initialization (attempted value 1.0)"),
                 ("fmi2GetReal", lambda: s.getReal([9999]),
                  "value reference 9999 is unknown (BallScrewPlant has value references 0..15)"),
                 ("fmi2SetFMUstate", lambda: s.setFMUstate(s.deSerializeFMUstate(b"garbage")),
                  "FMU state refused: "))
        for k in range(60):
            for function, call, message in calls:
                try:
                    call()
                except FMICallException as exc:
                    assert str(exc) == f"{{function}} failed with status 4 (fatal).", str(exc)
                    text = inst.last_message()
                    assert text == message if not message.endswith(": ") else text.startswith(message), text
                else:
                    raise AssertionError(f"{{function}} was not refused")
            s.doStep(k * 1e-3, 1e-3)
        assert s.getReal([inst.vr("J")]) == [2.5e-4]  # the refused value was not applied
        s.terminate(); inst.free(); f.close()
        print("survived")
    """)
    run = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0 and "survived" in run.stdout, run.stderr[-2000:]


def test_bundled_code_imports_only_stdlib_and_its_own_package(plant_fmu):
    assert_imports_only_stdlib_and_own_package(plant_fmu)


def test_bundles_only_the_plant_and_what_it_imports(plant_fmu):
    assert_bundles(plant_fmu, {"fmu_build/slaves/plant.py", "fmu_build/slaves/pythonfmu_fixes.py", "model/plant.py",
                               "model/linear.py", "model/params.py", "model/checks.py"},
                   ("fmu_build/slaves/controller.py", "fmu_build/slaves/passthrough.py", "model/control.py",
                    "model/trajectories.py"))


def test_runs_with_only_fmpy_on_an_isolated_path(plant_fmu, tmp_path, child_env):
    """Load and step the FMU in a subprocess whose sys.path holds only the standard library and
    fmpy with its own dependencies (no project packages, no site-packages)."""
    import attr
    import attrs
    import fmpy
    import lxml
    import numpy
    site = tmp_path / "site"
    site.mkdir()
    for module in (fmpy, numpy, attr, attrs, lxml):
        pkg = __import__("pathlib").Path(module.__file__).parent
        (site / pkg.name).symlink_to(pkg)
        libs = pkg.parent / f"{pkg.name}.libs"
        if libs.exists():
            (site / libs.name).symlink_to(libs)
    script = textwrap.dedent(f"""
        import sys
        sys.path = [p for p in sys.path if "site-packages" not in p] + [{str(site)!r}]
        for banned in ("ballscrew_cosim", "model", "fmu_build", "cosim", "tests"):
            try:
                __import__(banned)
            except ImportError:
                pass
            else:
                raise SystemExit(f"project package {{banned}} is importable: not isolated")
        from fmpy import read_model_description, extract
        from fmpy.fmi2 import FMU2Slave
        md = read_model_description({str(plant_fmu)!r})
        vr = {{v.name: v.valueReference for v in md.modelVariables}}
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract({str(plant_fmu)!r}),
                        modelIdentifier=md.coSimulation.modelIdentifier, instanceName="iso")
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        for k in range(100):
            fmu.setReal([vr["torque"]], [1e-6])
            fmu.doStep(k * 1e-3, 1e-3)
        print(repr(fmu.getReal([vr["theta"]])[0]), bool(fmu.getBoolean([vr["sticking"]])[0]))
        loaded = sorted(m for m in sys.modules if m.split(".")[0] in ("ballscrew_cosim", "model", "fmu_build", "cosim"))
        print("project modules:", loaded)
        fmu.terminate()
        fmu.freeInstance()
    """)
    run = subprocess.run([sys.executable, "-I", "-S", "-c", script], capture_output=True, text=True,
                         timeout=120, cwd=tmp_path, env=child_env)  # child_env: the extraction is removed
    assert run.returncode == 0, run.stderr[-2000:]
    theta, sticking = run.stdout.splitlines()[0].split()
    plant, state = Plant(PlantParams()), PlantState()
    for _ in range(100):
        state = plant.advance(state, 1e-6, 1e-3)
    assert float(theta) == state.theta and sticking == str(state.mode == Mode.STICK)
    assert "project modules: []" in run.stdout


def test_repeated_instantiation_and_separate_extractions_exit_cleanly(plant_fmu):
    """pythonfmu 0.7's findClass drops a reference to the entry module's globals per instantiation;
    without the balancing in the generated entry module, instantiate/free/instantiate crashed. Here:
    200 cycles on one extraction with garbage collection forced between them, then 20 instances from
    separate extractions held live, in a subprocess whose exit status (at exit included) must be 0."""
    script = textwrap.dedent(f"""
        import gc
        from ballscrew_cosim.cosim.fmi.fmu import FmuFile
        from tests.fmi_helpers import initialized
        shared = FmuFile({str(plant_fmu)!r})
        for k in range(200):
            inst = initialized(shared, f"cycle{{k}}")
            inst.slave.doStep(0.0, 1e-3)
            inst.slave.terminate()
            inst.free()
            gc.collect()
        files = [FmuFile({str(plant_fmu)!r}) for _ in range(20)]
        live = [initialized(f, f"live{{i}}") for i, f in enumerate(files)]
        for inst in live:
            inst.slave.doStep(0.0, 1e-3)
        print("done")
    """)
    run = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0 and "done" in run.stdout, (run.returncode, run.stderr[-2000:])
