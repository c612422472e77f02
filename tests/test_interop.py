"""Interoperability: the FMUs and BallScrewSystem.ssp in other importers (libcosim, fmpy's own
simulators, a C host), against the project's master and ``model.plant.Plant``.

Every third-party importer runs in a subprocess (``cosim.interop.run_worker``): pythonfmu FMUs share
one interpreter per process and those importers load their own copies, so a crash there fails its
test without taking the session down or touching the fmpy instances of this process.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
import xml.etree.ElementTree as ET
import zipfile

import numpy as np
import pytest
import xmlschema

from ballscrew_cosim.cosim import interop
from ballscrew_cosim.cosim.interop import (CLOSED_LOOP_TOLERANCE, PLANT_STEP, PLANT_TOLERANCE, STEP, STEP_NS, Artifacts,
                           closed_loop_deviation, master_run, plant_reference, relative_deviation,
                           sine_torques)
from ballscrew_cosim.cosim.scenario import CONNECTIONS, Scenario
from ballscrew_cosim.fmu_build.ssp import NS, SCHEMAS, build_ssp, ssd_name, ssv_path, validate_ssp
from ballscrew_cosim.model.params import PRESETS

STOP = 4.0  # closed loop with libcosim: the whole default experiment (rise, turn, return, rest)
SHORT = 1.0  # the other closed-loop runs
START_STEPS = 100  # step-by-step start-order checks: the first 10 ms
DUAL = PRESETS["dual-mode"]
Q = {p: f"{{{uri}}}" for p, uri in NS.items()}


@pytest.fixture(scope="module")
def artifacts(fmu_dir, plant_fmu, controller_fmu, tmp_path_factory):
    return Artifacts(plant_fmu, controller_fmu, build_ssp(tmp_path_factory.mktemp("ssp"), plant_fmu, controller_fmu))


@pytest.fixture(scope="module")
def reference(plant_file, controller_file):
    """Master runs (Jacobi, h = 1e-4), computed once per module and scenario."""
    cache = {}

    def get(name: str, scenario: Scenario):
        if name not in cache:
            cache[name] = master_run(plant_file, controller_file, scenario)
        return cache[name]

    return get


def _scenario(stop=STOP, **kwargs) -> Scenario:
    return Scenario(algorithm="jacobi", stop_time=stop, **kwargs)


def _assert_closed_loop(data, ref, rows=None):
    dev = closed_loop_deviation(data, ref, rows)
    assert dev["x"] <= CLOSED_LOOP_TOLERANCE and dev["torque"] <= CLOSED_LOOP_TOLERANCE, dev
    return dev


# -- the SSP archive ------------------------------------------------------------------------------------

def test_ssp_archive_holds_both_fmus_one_ssd_per_preset_and_the_ssvs(artifacts):
    with zipfile.ZipFile(artifacts.ssp) as z:
        names = set(z.namelist())
        assert z.read("resources/BallScrewPlant.fmu") == artifacts.plant.read_bytes()
        assert z.read("resources/BallScrewController.fmu") == artifacts.controller.read_bytes()
    expected = {"SystemStructure.ssd", "table1.ssd", "resources/BallScrewPlant.fmu",
                "resources/BallScrewController.fmu"}
    expected |= {ssv_path(p, c) for p in PRESETS for c in ("plant", "controller")}
    assert names == expected


def test_ssp_validates_against_the_ssp_1_0_schemas(artifacts):
    assert validate_ssp(artifacts.ssp) == []
    # and the SSDs against the XML Schema 1.1 variant of the SSD schema shipped with SSP 1.0
    schema11 = xmlschema.XMLSchema11(str(SCHEMAS / "SystemStructureDescription11.xsd"))
    with zipfile.ZipFile(artifacts.ssp) as z:
        for name in ("SystemStructure.ssd", "table1.ssd"):
            schema11.validate(z.read(name).decode())


def test_validation_reports_a_broken_ssd(artifacts, tmp_path):
    broken = tmp_path / "broken.ssp"
    with zipfile.ZipFile(artifacts.ssp) as zin, zipfile.ZipFile(broken, "w") as zout:
        for info in zin.infolist():
            data = zin.read(info)
            if info.filename == "SystemStructure.ssd":
                data = data.replace(b' version="1.0" name="BallScrewSystem"', b' name="BallScrewSystem"').replace(b'kind="input"', b'kind="sideways"', 1)
            if info.filename == ssv_path("table1", "plant"):
                continue
            zout.writestr(info, data)
    problems = "\n".join(validate_ssp(broken))
    assert "version" in problems and "sideways" in problems, problems
    assert f"source {ssv_path('table1', 'plant')!r} is not in the archive" in problems


@pytest.mark.parametrize("preset", sorted(PRESETS))
def test_ssd_connects_the_loop_binds_the_preset_and_has_the_default_experiment(artifacts, preset):
    with zipfile.ZipFile(artifacts.ssp) as z:
        root = ET.fromstring(z.read(ssd_name(preset)))
        ssv = {c: ET.fromstring(z.read(ssv_path(preset, c))) for c in ("plant", "controller")}
    assert root.get("version") == "1.0"
    system = root.find(f"{Q['ssd']}System")
    connections = {(f"{c.get('startElement')}.{c.get('startConnector')}",
                    f"{c.get('endElement')}.{c.get('endConnector')}")
                   for c in system.iter(f"{Q['ssd']}Connection")}
    assert connections == set(CONNECTIONS)
    experiment = root.find(f"{Q['ssd']}DefaultExperiment")
    assert float(experiment.get("startTime")) == 0.0 and float(experiment.get("stopTime")) == 4.0
    components = {c.get("name"): c for c in system.iter(f"{Q['ssd']}Component")}
    assert {n: c.get("source") for n, c in components.items()} == {
        "plant": "resources/BallScrewPlant.fmu", "controller": "resources/BallScrewController.fmu"}
    for name, component in components.items():
        bindings = component.findall(f"{Q['ssd']}ParameterBindings/{Q['ssd']}ParameterBinding")
        assert [b.get("source") for b in bindings] == [ssv_path(preset, name)]  # one: SSP merges bindings
    # the SSVs hold exactly Scenario(preset=...).start_values(), typed as in the FMUs
    expected = Scenario(preset=preset).start_values()
    found = {}
    for component, tree in ssv.items():
        assert tree.get("name") == preset
        for parameter in tree.iter(f"{Q['ssv']}Parameter"):
            (typed,) = list(parameter)
            kind = typed.tag.split("}")[1]
            value = {"Real": float, "Integer": int, "Boolean": lambda v: v == "true"}[kind](typed.get("value"))
            found[f"{component}.{parameter.get('name')}"] = (kind, value)
    assert {k: v for k, (_, v) in found.items()} == expected
    assert found["controller.mode"][0] == "Integer" and found["controller.trajectory"][0] == "Integer"
    assert found["plant.Kr"] == ("Real", PRESETS[preset].Kr)
    for key in ("J_model", "B_model", "Br_model", "Kr_model", "A_model", "lead"):
        assert f"controller.{key}" in found


def test_ssp_build_is_reproducible(artifacts, tmp_path):
    again = build_ssp(tmp_path, artifacts.plant, artifacts.controller)
    assert again.read_bytes() == artifacts.ssp.read_bytes()


# -- libcosim -------------------------------------------------------------------------------------------

def test_libcosim_runs_the_fmus_like_the_master_jacobi_at_every_step(artifacts, reference):
    scenario = _scenario()
    steps = round(STOP / STEP)
    data = interop.libcosim_fmus(artifacts, scenario, steps)
    ref = reference("dual-mode", scenario)
    assert np.array_equal(data["time_ns"], np.arange(steps + 1) * STEP_NS)
    dev = _assert_closed_loop(data, ref)
    assert np.max(np.abs(ref["x"])) > 350e-9  # the 400 nm move, through its breakaways
    assert dev["max"] < 1e-10, dev  # measured: 3e-12 (communication points differ in the last bit)


def test_libcosim_exchanges_the_outputs_after_initialization_before_the_first_step(artifacts, reference):
    """Step-by-step start with the sine reference, whose torque at t = 0 is not zero: the torque the
    plant applies over step k (its observed input after step k) is the master's controller torque at
    t_(k-1); for k = 1 that is u(0) computed after fmi2ExitInitializationMode. This is the master's
    Jacobi order at the start, so no change of cosim/master.py is needed to match libcosim. Before the
    first step the plant's input already holds u(0): libcosim transfers outputs in initialization mode,
    and the controller's outputs there follow the parameters set so far."""
    scenario = _scenario(stop=START_STEPS * STEP, profile="sine")
    data = interop.libcosim_fmus(artifacts, scenario, START_STEPS)
    ref = reference("sine-start", scenario)
    u0 = ref["torque"][0]
    assert abs(u0) > 0.03  # nonzero, so a missing or early exchange would show
    assert data["plant_torque"][0] == pytest.approx(u0, rel=1e-15)  # transferred in initialization mode
    assert data["plant_torque"][1] == pytest.approx(u0, rel=1e-15)
    assert relative_deviation(data["plant_torque"][1:], ref["torque"][:-1]) <= 1e-14
    assert data["x"][1] == pytest.approx(ref["x"][1], rel=1e-14) and ref["x"][1] > 0.0
    dev = closed_loop_deviation(data, ref)
    assert dev["max"] <= 1e-14, dev


def test_libcosim_runs_the_ssp_with_its_default_preset_and_step(artifacts, reference):
    """from_ssp_file on the archive: SystemStructure.ssd (dual-mode, applied from the SSVs by
    libcosim) and the step size from the SSD's OSP annotation (no step given)."""
    scenario = _scenario()
    data = interop.libcosim_ssp(artifacts.ssp, round(STOP / STEP))
    _assert_closed_loop(data, reference("dual-mode", scenario))


def test_libcosim_runs_the_table1_variant_of_the_ssp(artifacts, reference):
    """libcosimpy's from_ssp_file(path, step_size) has no parameter-set selection: libcosim applies,
    per component, its first ParameterBinding. The table1 preset is the variant table1.ssd, which
    libcosim loads from the extracted archive by its path."""
    scenario = _scenario(stop=SHORT, preset="table1")
    data = interop.libcosim_ssp(artifacts.ssp, round(SHORT / STEP), ssd="table1.ssd", step_ns=STEP_NS)
    ref = reference("table1", scenario)
    _assert_closed_loop(data, ref)
    assert relative_deviation(ref["x"], reference("dual-mode", _scenario())["x"][: len(ref["x"])]) > 1e-3


# -- fmpy's simulators ----------------------------------------------------------------------------------

def test_fmpy_simulate_fmu_steps_the_plant_like_the_model(artifacts):
    """simulate_fmu with a staircase input table (each torque held over its 1 ms step) matches
    model.plant.Plant stepped with the same torques and the step sizes fmpy passes (t_(k+1) - t_k)."""
    n = round(2.0 / PLANT_STEP)
    torques = sine_torques(DUAL, n, PLANT_STEP)
    data = interop.fmpy_simulate_fmu(artifacts.plant, DUAL, torques, PLANT_STEP)
    t = np.arange(n + 1) * PLANT_STEP
    assert np.array_equal(data["time"], t)
    np.testing.assert_array_equal(data["torque"][1:], torques)  # sampled after each step: the held value
    ref = plant_reference(DUAL, torques, np.diff(t))
    assert relative_deviation(data["theta"], ref["theta"]) <= PLANT_TOLERANCE
    assert relative_deviation(data["x"], ref["x"]) <= PLANT_TOLERANCE
    assert np.array_equal(data["sticking"].astype(bool), ref["sticking"])
    assert 0.1 < np.mean(ref["sticking"]) < 0.9  # both modes, many switches


def test_fmpy_ssp_matches_the_master_with_a_smooth_reference(artifacts, reference):
    """simulate_ssp on the archive's SystemStructure.ssd. It does not apply the SSD's
    ParameterBindings (read_ssd parses them); they go in as its parameter_set, here with the quintic
    reference. Its row i is stamped t_i but holds the values after step i+1."""
    steps = round(SHORT / STEP)
    data = interop.fmpy_ssp(artifacts.ssp, SHORT, STEP, overrides={"controller.trajectory": 1})
    data = {k: v[:steps] for k, v in data.items()}
    _assert_closed_loop(data, reference("quintic", _scenario(stop=SHORT, profile="quintic")),
                        rows=np.arange(1, steps + 1))


def test_fmpy_ssp_with_the_default_reference_differs_only_through_its_accumulated_time(artifacts, reference):
    """With the SSD as it is (rise-return), simulate_ssp agrees to 1e-9 until t = 0.02 s, the end of
    the first constant-acceleration blend, where the reference acceleration jumps: simulate_ssp
    advances time += step, so its communication point there is 0.019999999999999934, not 0.02, and the
    controller samples the acceleration before the jump for one step (1e-4 of the torque amplitude).
    A property of fmpy's loop, not of the FMUs or the SSP (libcosim and the master use k*h)."""
    steps = round(0.1 / STEP)
    data = {k: v[:steps] for k, v in interop.fmpy_ssp(artifacts.ssp, 0.1, STEP).items()}
    ref = reference("dual-mode", _scenario())
    rows = np.arange(1, steps + 1)
    first = interop.first_divergence(data, ref, rows, CLOSED_LOOP_TOLERANCE)
    assert first is not None and rows[first] == 200  # the torque computed at the end of step 200
    end_of_step = data["time"][first] + STEP  # fmpy's t_199 + h
    assert end_of_step < 0.02 and 199 * STEP + STEP == 0.02
    before = closed_loop_deviation({k: v[:first] for k, v in data.items()}, ref, rows[:first])
    assert before["max"] <= CLOSED_LOOP_TOLERANCE, before


def test_fmpy_ssp_starts_its_connectors_at_zero(artifacts, reference):
    """simulate_ssp reads no output before its first step: every connector starts at 0.0, so with a
    nonzero torque at t = 0 (sine reference) the plant's first step runs with torque 0 (x(t1) = 0),
    where the master and libcosim apply u(0). With the SSD's rise-return u(0) = 0, so it does not show."""
    data = interop.fmpy_ssp(artifacts.ssp, START_STEPS * STEP, STEP, overrides={"controller.trajectory": 2})
    ref = reference("sine-start", _scenario(stop=START_STEPS * STEP, profile="sine"))
    assert ref["torque"][0] != 0.0 and ref["x"][1] > 0.0
    assert data["x"][0] == 0.0  # after step 1
    assert data["plant.torque"][0] == pytest.approx(ref["torque"][1], rel=1e-12)  # then Jacobi as usual
    assert reference("dual-mode", _scenario())["torque"][0] == 0.0


# -- a C host -------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def c_host_exe(tmp_path_factory):
    if shutil.which("cc") is None:
        pytest.skip("no C compiler (cc) on PATH")
    return interop.compile_c_host(tmp_path_factory.mktemp("c_host"))


def test_c_host_runs_the_plant_fmu_like_the_model_and_exits_cleanly(artifacts, c_host_exe, tmp_path):
    n = round(2.0 / PLANT_STEP)
    torques = sine_torques(DUAL, n, PLANT_STEP)
    data = interop.c_host(c_host_exe, artifacts.plant, DUAL.as_dict(), torques, PLANT_STEP, tmp_path)
    assert data["returncode"] == 0, data["stderr"][-3000:]
    assert data["header"] == "time,theta,x,sticking"
    assert "--set" in data["command"] and f"{160.0!r}" in " ".join(data["command"])
    np.testing.assert_array_equal(data["time"], np.arange(n + 1) * PLANT_STEP)
    ref = plant_reference(DUAL, torques, np.full(n, PLANT_STEP))
    assert relative_deviation(data["theta"], ref["theta"]) <= PLANT_TOLERANCE
    assert relative_deviation(data["x"], ref["x"]) <= PLANT_TOLERANCE
    assert np.array_equal(data["sticking"], ref["sticking"])
    assert 0.1 < np.mean(ref["sticking"]) < 0.9


def test_c_host_logger_prints_the_fmus_message_and_the_host_stops_cleanly(artifacts, c_host_exe, tmp_path):
    bad = DUAL.as_dict() | {"theta0": -1.0}
    data = interop.c_host(c_host_exe, artifacts.plant, bad, np.zeros(3), PLANT_STEP, tmp_path)
    assert data["returncode"] == 1, (data["returncode"], data["stderr"][-2000:])  # not a signal
    assert "theta0 = -1.0 is out of range (must be > 0)" in data["stderr"]
    assert "fmi2ExitInitializationMode failed at t = 0 (status fatal)" in data["stderr"]


def test_c_host_environment_comes_from_sysconfig():
    env = interop.python_host_environment()
    assert env["LD_PRELOAD"] == os.path.join(sysconfig.get_config_var("LIBDIR"), sysconfig.get_config_var("LDLIBRARY"))
    assert env["PYTHONHOME"] == sys.base_prefix
    assert env["PYTHONPATH"].split(os.pathsep) == [sysconfig.get_path("stdlib"), sysconfig.get_config_var("DESTSHARED")]


# -- python -m cosim.interop ----------------------------------------------------------------------------

def test_interop_command_prints_the_table_and_passes(fmu_dir):
    run = subprocess.run([sys.executable, "-m", "ballscrew_cosim.cosim.interop", "--dist", str(fmu_dir), "--stop-time", "0.1"],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stdout + run.stderr[-3000:]
    lines = run.stdout.splitlines()
    assert lines[0].split()[:3] == ["importer", "what", "was"]
    for importer in ("libcosim (FMUs)", "libcosim (start)", "libcosim (SSP)", "fmpy.simulate_fmu", "fmpy.ssp",
                     "fmpy.ssp (start)", "C host"):
        assert any(line.startswith(importer + " ") for line in lines), importer
    assert "FAIL" not in run.stdout
