"""The native FMUs as artifacts and in use (issue 20 items 2, 3, 4, 6): the modelDescription equals the
pythonfmu FMU's field by field, the archive holds a binary that needs no Python and sources that
compile with plain ``cc`` into a binary giving the same numbers, the manifest and the SSP list them,
instances run from several threads, and the closed loop through the master equals the pythonfmu
pair's for every controller, preset, amplitude and stepping mode.

The behaviour call by call (refusals, statuses, messages, FMU states, reset, many instances) is the
shared matrix of test_robustness, test_hostile_state, test_reset and test_instances, parametrized over
both kinds; the serialized state format is test_native_state.
"""
from __future__ import annotations

import hashlib
import json
import math
import shutil
import subprocess
import sys
import threading
import time
import xml.etree.ElementTree as ET
import zipfile

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from ballscrew_cosim.cosim.fmi.fmu import FmuFile
from ballscrew_cosim.cosim.fmi.ssp_schema import validate_ssp
from ballscrew_cosim.cosim.loop.controlled_loop import run_controlled_loop
from ballscrew_cosim.cosim.loop.manifest import MANIFEST, load_fmu
from ballscrew_cosim.cosim.loop.scenario import Scenario, run_scenario
from ballscrew_cosim.model.params import PRESETS
from ballscrew_cosim.model.plant import Plant, PlantState
from tests.fmi_helpers import FMU_FILES, initialized, is_native, refused
from tests.native_core import repacked, unpacked_sources

KINDS = ("plant", "controller")
VARIABLE_FIELDS = ("name", "valueReference", "description", "causality", "variability", "initial", "type", "start",
                   "unit", "displayUnit", "declaredType")


@pytest.fixture(params=KINDS)
def pair(request, fmu_dir):
    """(pythonfmu FMU path, native FMU path) of one model."""
    name = {"plant": "BallScrewPlant.fmu", "controller": "BallScrewController.fmu"}[request.param]
    return fmu_dir / name, fmu_dir / "native" / name


def _root(fmu) -> ET.Element:
    with zipfile.ZipFile(fmu) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    ET.indent(root)  # the same layout for both writers
    return root


def test_model_description_is_the_pythonfmu_ones_field_by_field(pair):
    """Names, value references, descriptions, causality, variability, types, start values, units,
    display units, unit definitions, ModelStructure and DefaultExperiment: the same tables."""
    python, native = (read_model_description(str(path)) for path in pair)
    assert python.modelName == native.modelName
    assert len(python.modelVariables) == len(native.modelVariables)
    for a, b in zip(python.modelVariables, native.modelVariables, strict=True):
        for name in VARIABLE_FIELDS:
            assert getattr(a, name) == getattr(b, name), (a.name, name)
    for kind in ("outputs", "initialUnknowns", "derivatives"):
        assert [(u.variable.name, [d.name for d in u.dependencies or []]) for u in getattr(python, kind)] == \
            [(u.variable.name, [d.name for d in u.dependencies or []]) for u in getattr(native, kind)], kind
    units, experiments = ({ET.tostring(_root(path).find(tag)) for path in pair} for tag in ("UnitDefinitions",
                                                                                          "DefaultExperiment"))
    assert len(units) == 1 and len(experiments) == 1
    cs = native.coSimulation
    assert cs.modelIdentifier == python.coSimulation.modelIdentifier
    assert cs.canHandleVariableCommunicationStepSize and cs.canGetAndSetFMUstate and cs.canSerializeFMUstate
    assert not cs.needsExecutionTool and not cs.canBeInstantiatedOnlyOncePerProcess


def test_archive_binary_needs_no_python_and_sources_are_listed(pair, tmp_path):
    """``binaries/linux64/<id>.so`` whose dynamic section needs libc and libm only (no libpython) and
    that exports the fmi2 functions only,
    ``sources/`` holding exactly the ``<SourceFiles>`` of the modelDescription and of
    ``buildDescription.xml`` (plus their headers); fmpy's validation finds no problem."""
    native = pair[1]
    md = read_model_description(str(native))
    identifier = md.coSimulation.modelIdentifier
    with zipfile.ZipFile(native) as z:
        names = set(z.namelist())
        binary = tmp_path / f"{identifier}.so"
        binary.write_bytes(z.read(f"binaries/linux64/{identifier}.so"))
        build = ET.fromstring(z.read("sources/buildDescription.xml"))
        root = ET.fromstring(z.read("modelDescription.xml"))
    dynamic = subprocess.run(["readelf", "-d", str(binary)], capture_output=True, text=True, check=True).stdout
    needed = sorted(line.split("[")[1].rstrip("]") for line in dynamic.splitlines() if "(NEEDED)" in line)
    assert needed == ["libc.so.6", "libm.so.6"], needed
    symbols = subprocess.run(["nm", "-D", "--defined-only", str(binary)], capture_output=True, text=True,
                             check=True).stdout.split()[2::3]
    assert symbols and all(name.startswith("fmi2") for name in symbols), symbols  # nothing else to collide
    listed = [f.get("name") for f in root.findall("CoSimulation/SourceFiles/File")]
    assert listed == [f.get("name") for f in build.findall("BuildConfiguration/SourceFileSet/SourceFile")]
    sources = {n.removeprefix("sources/") for n in names if n.startswith("sources/")}
    assert {n for n in sources if n.endswith(".c")} == set(listed)
    assert {"fmi2Functions.h", "variables.h", "core.h", "framework.h", "buildDescription.xml"} <= sources
    assert validate_fmu(str(native)) == []


def test_manifest_lists_the_native_fmus_and_the_ssp_holds_them(fmu_dir):
    """``native/manifest.json`` has an entry per native FMU with its GUID and the archive's sha256, which
    the runtime's check (``load_fmu``) accepts as for the pythonfmu FMUs; the SSP of the native pair is
    valid SSP 1.0 and holds exactly those archives."""
    folder = fmu_dir / "native"
    manifest = json.loads((folder / MANIFEST).read_text())
    assert manifest["version"] == json.loads((fmu_dir / MANIFEST).read_text())["version"]
    for which, name in (("plant", "BallScrewPlant"), ("controller", "BallScrewController")):
        entry = manifest["fmus"][which]
        path = folder / entry["file"]
        assert entry["file"] == f"{name}.fmu" and entry["model_identifier"] == name
        assert entry["sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()
        with load_fmu(path, which) as fmu:
            assert fmu.guid == entry["guid"] and is_native(fmu)
        with zipfile.ZipFile(folder / "BallScrewSystem.ssp") as ssp:
            assert ssp.read(f"resources/{name}.fmu") == path.read_bytes()
    assert validate_ssp(folder / "BallScrewSystem.ssp") == []

def _run_plant(fmu: FmuFile, steps: int = 3000, scale: float = 1.0) -> list[list[float]]:
    """The plant (dual-mode) on a sine torque of ``2*scale`` times the breakaway torque: its Real outputs
    at each step."""
    P = PRESETS["dual-mode"]
    inst = initialized(fmu, "numbers", Kr=P.Kr, theta0=P.theta0)
    rows = []
    for k in range(steps):
        u = 2.0 * scale * P.breakaway_torque * math.sin(2 * math.pi * 2.5 * k * 1e-3)
        inst.slave.setReal([inst.vr("torque")], [u])
        inst.slave.doStep(k * 1e-3, 1e-3)
        rows.append(inst.slave.getReal([inst.vr(n) for n in ("theta", "omega", "x", "friction_torque", "p")]))
    inst.slave.terminate()
    inst.free()
    return rows


#: The controller's parameters of the dual-mode PI+AFF run of a 400 nm move (adaptation gains nonzero).
AFF_VALUES = {name.removeprefix("controller."): value for name, value in
              Scenario(preset="dual-mode", controller="aff", amplitude=400e-9).start_values().items()
              if name.startswith("controller.")}
CONTROLLER_INTEGERS = ("mode", "trajectory")
CONTROLLER_OUTPUTS = ("torque", "theta_ref", "x_ref", "error", "w0", "w1", "w2", "w3")


def _run_controller(fmu: FmuFile, steps: int = 3000, scale: float = 1.0) -> list[list[float]]:
    """The controller (PI+AFF of a 400 nm move) fed a measured angle that lags the move (``scale`` times
    a 400 urad rise) and carries a small 37 Hz ripple: its Real outputs at each step (the law, the
    reference and the adaptation)."""
    integers = {name: int(AFF_VALUES[name]) for name in CONTROLLER_INTEGERS}
    reals = {name: value for name, value in AFF_VALUES.items() if name not in CONTROLLER_INTEGERS}
    inst = initialized(fmu, "numbers", integers, **reals)
    outputs = [inst.vr(n) for n in CONTROLLER_OUTPUTS]
    rows = []
    for k in range(steps):
        t = k * 1e-3
        theta = 2e-4 * scale * (1.0 - math.cos(math.pi * t)) + 1e-6 * math.sin(2 * math.pi * 37.0 * t)
        inst.slave.setReal([inst.vr("theta")], [theta])
        inst.slave.doStep(t, 1e-3)
        rows.append(inst.slave.getReal(outputs))
    inst.slave.terminate()
    inst.free()
    return rows


#: model -> (the native FMU's path fixture, its shared file fixture, the run that drives it)
RUNS = {"plant": ("native_plant_fmu", "native_plant_file", _run_plant),
        "controller": ("native_controller_fmu", "native_controller_file", _run_controller)}


@pytest.mark.parametrize("model", list(RUNS))
def test_source_fmu_compiles_with_plain_cc_and_gives_the_same_numbers(request, model, tmp_path):
    """What an importer on another platform does: unpack ``sources/``, compile every ``.c`` with plain
    ``cc -shared -fPIC ... -lm`` (none of the build's flags), put the library in place of the binary,
    load it and step it with the inputs the shipped binary gets: the same numbers, bit for bit (x86-64
    has no fused multiply-add in its baseline, so plain cc does not contract either). For each model."""
    fmu_fixture, file_fixture, run_model = RUNS[model]
    native_fmu, native_file = request.getfixturevalue(fmu_fixture), request.getfixturevalue(file_fixture)
    identifier = native_file.model_description.coSimulation.modelIdentifier
    sources = tmp_path / "sources"
    entries = unpacked_sources(native_fmu, tmp_path)
    c_files = sorted(p.name for p in sources.glob("*.c"))
    library = tmp_path / f"{identifier}.so"
    run = subprocess.run(["cc", "-shared", "-fPIC", "-o", str(library), *(str(sources / c) for c in c_files), "-lm"],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    rebuilt = repacked(entries, identifier, library, tmp_path / f"{identifier}.fmu")
    with FmuFile(rebuilt) as fmu:
        assert run_model(fmu) == run_model(native_file)
    shutil.rmtree(sources)


THREAD_STEPS = 5000  # each thread's run: 10 to 20 ms of FMU calls alone, far above the switch interval set
THREAD_ATTEMPTS = 3  # tries for the threads to overlap (each try's rows are checked)


def _threaded(runs: list) -> tuple[dict[int, list], dict[int, tuple[float, float]]]:
    """Each of ``runs`` in its own thread, started together on a barrier with the interpreter switching
    threads every microsecond: the rows of each and its ``(start, end)`` [s, perf_counter]."""
    barrier = threading.Barrier(len(runs))
    results: dict[int, list] = {}
    spans: dict[int, tuple[float, float]] = {}
    errors: list[BaseException] = []

    def work(k: int) -> None:
        run, fmu, scale = runs[k]
        try:
            barrier.wait(timeout=60)
            start = time.perf_counter()
            results[k] = run(fmu, THREAD_STEPS, scale)
            spans[k] = (start, time.perf_counter())
        except BaseException as exc:  # noqa: BLE001  (reported by the test)
            errors.append(exc)

    interval = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)
    try:
        threads = [threading.Thread(target=work, args=(k,)) for k in range(len(runs))]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    finally:
        sys.setswitchinterval(interval)
    assert not errors, errors
    return results, spans


def test_instances_stepped_from_several_threads(native_plant_file, native_controller_file):
    """8 instances, 4 of each native FMU, each stepped in its own thread on inputs of its own (scaled
    by 1, 1.25, 1.5, 1.75): the threads wait on a barrier and start together, and the interpreter
    switches threads every microsecond (ctypes releases the GIL in the FMU's calls), so the steps of
    the instances interleave (checked: every run starts before any ends; tried again, up to
    :data:`THREAD_ATTEMPTS` times, on a machine so busy that one thread ran to its end before another
    started). Each equals the same run alone, bit for bit: no state shared between instances, at a
    step or across steps."""
    runs = [(run, fmu, 1.0 + 0.25 * (k // 2)) for k, (run, fmu) in
            enumerate([(_run_plant, native_plant_file), (_run_controller, native_controller_file)] * 4)]
    alone = [run(fmu, THREAD_STEPS, scale) for run, fmu, scale in runs]
    for attempt in range(THREAD_ATTEMPTS):  # a machine busy enough to run one thread to its end alone: again
        results, spans = _threaded(runs)
        for k, (run, _, scale) in enumerate(runs):
            assert results[k] == alone[k], (k, run.__name__, scale, attempt)
        if max(start for start, _ in spans.values()) < min(end for _, end in spans.values()):
            break
    else:
        raise AssertionError(f"the threads did not overlap in {THREAD_ATTEMPTS} attempts: {spans}")
    assert len({str(rows[-1]) for rows in alone}) == len(runs)  # the runs differ from one another


LOOPS = [(controller, preset, amplitude) for controller in ("pi", "ff", "aff") for preset in ("table1", "dual-mode")
         for amplitude in (25e-9, 400e-9)]
LOOP_TOLERANCE = 1e-9  # x the amplitude: the target of issue 20 item 4


@pytest.mark.parametrize("controlled", [False, True], ids=["fixed", "controlled"])
@pytest.mark.parametrize("controller,preset,amplitude", LOOPS)
def test_closed_loop_native_pair_equals_pythonfmu_pair(plant_file, controller_file, native_plant_file,
                                                       native_controller_file, controller, preset, amplitude,
                                                       controlled):
    """The master's closed loop (1 s of the rise-return move, step 1 ms; controlled: 0.25 s, tolerance
    1e-3 of the amplitude, with rollback through the FMU states) with the native pair and with the
    pythonfmu pair: every recorded signal at every point within 1e-9 of its scale (the amplitude for the
    positions; measured: identical, deviation 0)."""
    mode = {"tolerance": 1e-3, "error_scales": {"plant.x": amplitude}} if controlled else {}
    scenario = Scenario(preset=preset, controller=controller, amplitude=amplitude,
                        stop_time=0.25 if controlled else 1.0, step=1e-3, **mode)

    def run(plant, ctrl):
        if controlled:
            return run_controlled_loop(scenario, plant, ctrl)[0]
        return run_scenario(scenario, plant, ctrl)[0]

    python, native = run(plant_file, controller_file), run(native_plant_file, native_controller_file)
    assert len(python) == len(native) > 100
    for name in python.dtype.names:
        scale = amplitude if name in ("x", "x_ref", "error") else max(float(np.max(np.abs(python[name]))), 1e-300)
        deviation = float(np.max(np.abs(python[name] - native[name])))
        assert deviation <= LOOP_TOLERANCE * scale, (name, deviation, scale)


def test_c_host_runs_the_native_plant_with_no_python_in_its_environment(native_plant_fmu, tmp_path):
    """The C host (cosim/studies/interop/fmi2_host.c) runs the native plant with an environment of
    PATH only (no LD_PRELOAD of libpython, no PYTHONHOME): exit 0 and the angles of
    ``model.plant.Plant``, bit for bit (17 significant digits read back exactly)."""
    from fmpy import extract

    from ballscrew_cosim.cosim.studies.interop.c_host import compiled_host

    P, h = PRESETS["dual-mode"], 1e-3
    torques = [2.0 * P.breakaway_torque * math.sin(2 * math.pi * 2.5 * k * h) for k in range(500)]
    (tmp_path / "torque.txt").write_text("".join(f"{u!r}\n" for u in torques))
    md = read_model_description(str(native_plant_fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    folder = extract(str(native_plant_fmu), unzipdir=str(tmp_path / "plant"))
    with compiled_host() as exe:
        run = subprocess.run([str(exe), "--fmu", folder, "--model", "BallScrewPlant", "--guid", md.guid, "--step",
                              repr(h), "--torque", str(tmp_path / "torque.txt"), "--vr-torque", str(vr["torque"]),
                              "--vr-theta", str(vr["theta"]), "--vr-x", str(vr["x"]), "--vr-sticking",
                              str(vr["sticking"]), "--set", f"{vr['Kr']}={P.Kr!r}", "--set",
                              f"{vr['theta0']}={P.theta0!r}"],
                             env={"PATH": "/usr/bin:/bin"}, capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    theta = [float(line.split(",")[1]) for line in run.stdout.strip().splitlines()[1:]]
    plant, state, expected = Plant(P), PlantState(), []
    for u in torques:
        state = plant.advance(state, u, h)
        expected.append(state.theta)
    assert theta[-len(expected):] == expected


@pytest.mark.parametrize("tiny", [1e-300, 1e-20, 5e-324])
def test_steps_below_the_time_resolution_as_pythonfmu(any_plant, tiny):
    """A step too short to move the time (t + h == t) is accepted by both kinds alike: the state
    advances as the stepper's over ``h``, the FMU's time stays, and the next step starts there."""
    P = PRESETS["dual-mode"]
    u = 1.5 * P.breakaway_torque
    inst = initialized(any_plant, "tiny", Kr=P.Kr, theta0=P.theta0)
    inst.slave.setReal([inst.vr("torque")], [u])
    plant, state = Plant(P), PlantState()
    inst.slave.doStep(0.0, 1e-3)
    state = plant.advance(state, u, 1e-3)
    inst.slave.doStep(1e-3, tiny)
    state = plant.advance(state, u, tiny)
    inst.slave.doStep(1e-3, 1e-3)
    state = plant.advance(state, u, 1e-3)
    assert inst.slave.getReal([inst.vr(n) for n in ("theta", "omega", "p")]) == [state.theta, state.omega, state.p]
    inst.slave.terminate()
    inst.free()


@pytest.mark.parametrize("which,name,value", [("plant", "J", -1.0), ("plant", "theta0", math.nan),
                                              ("controller", "tau", 0.0), ("controller", "Kr_model", math.inf)])
def test_refused_parameter_is_fmi2error_from_native_and_fatal_from_pythonfmu(request, which, name, value):
    """Issue 20 item 9: the same refusal at fmi2ExitInitializationMode, word for word, with the status
    FMI 2.0 means (fmi2Error: the call failed, the instance is usable) from the native FMU and the
    fmi2Fatal pythonfmu can only give; both then initialize with the value corrected."""
    messages = []
    for kind, status in ((which, "fatal"), (f"native-{which}", "error")):
        fmu = request.getfixturevalue(FMU_FILES[kind])
        inst = fmu.instantiate("item9")
        s = inst.slave
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        default = s.getReal([inst.vr(name)])[0]
        s.setReal([inst.vr(name)], [value])
        refused(s.exitInitializationMode, status=status)
        messages.append(inst.last_message())
        s.setReal([inst.vr(name)], [default])
        s.exitInitializationMode()
        s.doStep(0.0, 1e-3)
        s.terminate()
        inst.free()
    assert messages[0] == messages[1] and messages[0].startswith(f"{name} = {value!r} "), messages


@pytest.mark.parametrize("model", ["plant", "controller"])
def test_a_non_finite_result_is_refused_with_the_pythonfmu_message_word_for_word(request, model):
    """The message of a step whose result is not finite names every number of the step (time, step,
    inputs, parameters, rates): the native one equals the pythonfmu one character for character (each
    number of the message formatted into a buffer of its own; sharing one printed the time as a rate)."""
    params, (name, value) = ({"Kc": 1e308}, ("theta", -1e3)) if model == "controller" else ({}, ("torque", 1.7e308))
    messages = []
    for kind in (model, f"native-{model}"):
        inst = initialized(request.getfixturevalue(FMU_FILES[kind]), "overflow", **params)
        inst.slave.doStep(0.0, 1e-3)
        inst.slave.setReal([inst.vr(name)], [value])
        refused(inst.slave.doStep, 1e-3, 1.0, status="discard")
        messages.append(inst.last_message())
        inst.slave.terminate()
        inst.free()
    assert "is not finite" in messages[0] and "t = 0.001" in messages[0] and "1.0" in messages[0], messages[0]
    assert messages[1] == messages[0]


def test_native_passthrough_is_the_benchmark_floor_y_equals_u(tmp_path):
    """``native-passthrough`` (the bench's native floor, built on demand into ``native/`` with its manifest
    entry): binary needing libc only, the pythonfmu passthrough's variables, and two instances in a chain
    through the master (Jacobi) carry a value unchanged, one step per hop (``y(t_k+1) = u(t_k)``)."""
    from ballscrew_cosim.cosim.fmi.master import Component, Master
    from ballscrew_cosim.fmu_build.build import build_all

    (path,) = build_all(tmp_path, ["native-passthrough"])
    assert path == tmp_path / "native" / "Passthrough.fmu"
    assert json.loads((tmp_path / "native" / MANIFEST).read_text())["fmus"]["passthrough"]["file"] == path.name
    with zipfile.ZipFile(path) as z:
        (tmp_path / "p.so").write_bytes(z.read("binaries/linux64/Passthrough.so"))
        assert not any(n.startswith("sources/framework") for n in z.namelist())
    dynamic = subprocess.run(["readelf", "-d", str(tmp_path / "p.so")], capture_output=True, text=True,
                             check=True).stdout
    assert [line.split("[")[1].rstrip("]") for line in dynamic.splitlines() if "(NEEDED)" in line] == ["libc.so.6"]
    md = read_model_description(str(path))
    assert [(v.name, v.causality) for v in md.modelVariables] == [("u", "input"), ("y", "output")]
    assert md.coSimulation.canGetAndSetFMUstate is False
    with load_fmu(path, "passthrough") as fmu:
        master = Master([Component("a", fmu), Component("b", fmu)], [("a.y", "b.u")], 1e-3, "jacobi",
                        start_values={"a.u": 1.5}, record=["a.y", "b.y"])
        rows = master.run(4e-3).data
    assert list(rows["a.y"]) == [0.0, 1.5, 1.5, 1.5, 1.5] and list(rows["b.y"]) == [0.0, 0.0, 1.5, 1.5, 1.5]
