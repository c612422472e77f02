"""Interoperability: the FMUs and BallScrewSystem.ssp in other importers (libcosim, fmpy's own
simulators, a C host), against the project's master and ``model.plant.Plant``.

Every third-party importer runs in a subprocess (``cosim.interop.worker.run_worker``): pythonfmu FMUs share
one interpreter per process and those importers load their own copies, so a crash there fails its
test without taking the session down or touching the fmpy instances of this process.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import xml.etree.ElementTree as ET
import zipfile

import numpy as np
import pytest
import xmlschema

from ballscrew_cosim.cosim.fmi.ssp_schema import SCHEMAS, validate_ssp
from ballscrew_cosim.cosim.loop.scenario import Scenario
from ballscrew_cosim.cosim.studies.interop import InteropError, c_host, fmpy_simulators, libcosim
from ballscrew_cosim.cosim.studies.interop.files_under_test import Artifacts
from ballscrew_cosim.cosim.studies.interop.importer_checks import (
    CLOSED_LOOP_TOLERANCE,
    COMPLIANCE_CHECKERS,
    PLANT_TOLERANCE,
    START_STEPS,
)
from ballscrew_cosim.cosim.studies.interop.reference import (
    PLANT_STEP,
    STEP,
    STEP_NS,
    closed_loop_deviation,
    first_divergence,
    master_run,
    plant_reference,
    relative_deviation,
    sine_torques,
)
from ballscrew_cosim.cosim.studies.interop.worker import run_worker
from ballscrew_cosim.fmu_build.ssp import NS, build_ssp, ssd_name, ssv_path
from ballscrew_cosim.model.params import PRESETS
from ballscrew_cosim.model.system import CONNECTIONS

STOP = 4.0  # closed loop with libcosim: the whole default experiment (rise, turn, return, rest)
SHORT = 1.0  # the other closed-loop runs
DUAL = PRESETS["dual-mode"]
Q = {p: f"{{{uri}}}" for p, uri in NS.items()}


@pytest.fixture(scope="module")
def artifacts(fmu_dir, plant_fmu, controller_fmu):
    with tempfile.TemporaryDirectory(prefix="interop_ssp_") as tmp:
        yield Artifacts(plant_fmu, controller_fmu, build_ssp(tmp, plant_fmu, controller_fmu))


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
                data = data.replace(b' version="1.0" name="BallScrewSystem"', b' name="BallScrewSystem"')
                data = data.replace(b'kind="input"', b'kind="sideways"', 1)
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


# -- the workers -----------------------------------------------------------------------------------------

@pytest.fixture
def fresh_tmpdir(tmp_path, monkeypatch):
    """An empty folder as this process's and its subprocesses' temporary folder."""
    monkeypatch.setenv("TMPDIR", str(tmp_path))
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    return tmp_path


def test_a_failing_worker_raises_with_its_stderr_and_leaves_nothing_behind(artifacts, fresh_tmpdir):
    """The worker extracts the archive, then libcosim refuses the missing variant."""
    spec = {"ssp": str(artifacts.ssp), "ssd": "missing.ssd", "steps": 1, "step_ns": STEP_NS}
    with pytest.raises(InteropError, match=r"worker \S+:ssp_worker exited with status 1:\n"):
        run_worker(libcosim.ssp_worker, spec)
    assert os.listdir(fresh_tmpdir) == []


def test_a_worker_out_of_time_is_stopped_and_leaves_nothing_behind(artifacts, fresh_tmpdir):
    """Killed after it extracted the archive (40 s simulated; 4 s take about 3 s): it cannot clean
    up, and what it extracted goes with the worker's folder, which holds its TMPDIR."""
    spec = {"ssp": str(artifacts.ssp), "ssd": "table1.ssd", "steps": round(10 * STOP / STEP), "step_ns": STEP_NS}
    with pytest.raises(InteropError, match=r"ssp_worker: no result within 2 s"):
        run_worker(libcosim.ssp_worker, spec, timeout=2.0)
    assert os.listdir(fresh_tmpdir) == []


# -- libcosim -------------------------------------------------------------------------------------------

def test_libcosim_runs_the_fmus_like_the_master_jacobi_at_every_step(artifacts, reference):
    scenario = _scenario()
    steps = round(STOP / STEP)
    data = libcosim.run_fmus(artifacts, scenario, steps)
    ref = reference("dual-mode", scenario)
    assert np.array_equal(data["time_ns"], np.arange(steps + 1) * STEP_NS)
    dev = _assert_closed_loop(data, ref)
    assert np.max(np.abs(ref["x"])) > 350e-9  # the 400 nm move, through its breakaways
    assert dev["max"] < 1e-10, dev  # measured: 3e-12 (communication points differ in the last bit)


def test_libcosim_exchanges_the_outputs_after_initialization_before_the_first_step(artifacts, reference):
    """Step-by-step start with the sine reference, whose torque at t = 0 is not zero: the torque the
    plant applies over step k (its observed input after step k) is the master's controller torque at
    t_(k-1); for k = 1 that is u(0) computed after fmi2ExitInitializationMode. This is the master's
    Jacobi order at the start, so no change of cosim/fmi/master.py is needed to match libcosim. Before the
    first step the plant's input already holds u(0): libcosim transfers outputs in initialization mode,
    and the controller's outputs there follow the parameters set so far."""
    scenario = _scenario(stop=START_STEPS * STEP, profile="sine")
    data = libcosim.run_fmus(artifacts, scenario, START_STEPS)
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
    data = libcosim.run_ssp(artifacts.ssp, round(STOP / STEP))
    _assert_closed_loop(data, reference("dual-mode", scenario))


def test_libcosim_runs_the_table1_variant_of_the_ssp(artifacts, reference):
    """libcosimpy's from_ssp_file(path, step_size) has no parameter-set selection: libcosim applies,
    per component, its first ParameterBinding. The table1 preset is the variant table1.ssd, which
    libcosim loads from the extracted archive by its path."""
    scenario = _scenario(stop=SHORT, preset="table1")
    data = libcosim.run_ssp(artifacts.ssp, round(SHORT / STEP), ssd="table1.ssd", step_ns=STEP_NS)
    ref = reference("table1", scenario)
    _assert_closed_loop(data, ref)
    assert relative_deviation(ref["x"], reference("dual-mode", _scenario())["x"][: len(ref["x"])]) > 1e-3


# -- fmpy's simulators ----------------------------------------------------------------------------------

def test_fmpy_simulate_fmu_steps_the_plant_like_the_model(artifacts):
    """simulate_fmu with a staircase input table (each torque held over its 1 ms step) matches
    model.plant.Plant stepped with the same torques and the step sizes fmpy passes (t_(k+1) - t_k)."""
    n = round(2.0 / PLANT_STEP)
    torques = sine_torques(DUAL, n, PLANT_STEP)
    data = fmpy_simulators.run_plant(artifacts.plant, DUAL, torques, PLANT_STEP)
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
    data = fmpy_simulators.run_ssp(artifacts.ssp, SHORT, STEP, overrides={"controller.trajectory": 1})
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
    data = {k: v[:steps] for k, v in fmpy_simulators.run_ssp(artifacts.ssp, 0.1, STEP).items()}
    ref = reference("dual-mode", _scenario())
    rows = np.arange(1, steps + 1)
    first = first_divergence(data, ref, rows, CLOSED_LOOP_TOLERANCE)
    assert first is not None and rows[first] == 200  # the torque computed at the end of step 200
    end_of_step = data["time"][first] + STEP  # fmpy's t_199 + h
    assert end_of_step < 0.02 and 199 * STEP + STEP == 0.02
    before = closed_loop_deviation({k: v[:first] for k, v in data.items()}, ref, rows[:first])
    assert before["max"] <= CLOSED_LOOP_TOLERANCE, before


def test_fmpy_ssp_starts_its_connectors_at_zero(artifacts, reference):
    """simulate_ssp reads no output before its first step: every connector starts at 0.0, so with a
    nonzero torque at t = 0 (sine reference) the plant's first step runs with torque 0 (x(t1) = 0),
    where the master and libcosim apply u(0). With the SSD's rise-return u(0) = 0, so it does not show."""
    data = fmpy_simulators.run_ssp(artifacts.ssp, START_STEPS * STEP, STEP, overrides={"controller.trajectory": 2})
    ref = reference("sine-start", _scenario(stop=START_STEPS * STEP, profile="sine"))
    assert ref["torque"][0] != 0.0 and ref["x"][1] > 0.0
    assert data["x"][0] == 0.0  # after step 1
    assert data["plant.torque"][0] == pytest.approx(ref["torque"][1], rel=1e-12)  # then Jacobi as usual
    assert reference("dual-mode", _scenario())["torque"][0] == 0.0


# -- a C host -------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def c_host_exe():
    """The compiled host, in a temporary folder removed after the module. No skip without a compiler:
    CI has one, and a skip would hide a broken set-up."""
    if shutil.which("cc") is None:
        pytest.fail(f"no C compiler: `cc` is not on PATH; the C-host tests compile {c_host.SOURCE} with it")
    with c_host.compiled_host() as exe:
        yield exe


def test_c_host_runs_the_plant_fmu_like_the_model_and_exits_cleanly(artifacts, c_host_exe):
    n = round(2.0 / PLANT_STEP)
    torques = sine_torques(DUAL, n, PLANT_STEP)
    data = c_host.run_plant(c_host_exe, artifacts.plant, DUAL.as_dict(), torques, PLANT_STEP)
    assert data["returncode"] == 0, data["stderr"][-3000:]
    assert data["header"] == "time,theta,x,sticking"
    assert "--set" in data["command"] and f"{160.0!r}" in " ".join(data["command"])
    np.testing.assert_array_equal(data["time"], np.arange(n + 1) * PLANT_STEP)
    ref = plant_reference(DUAL, torques, np.full(n, PLANT_STEP))
    assert relative_deviation(data["theta"], ref["theta"]) <= PLANT_TOLERANCE
    assert relative_deviation(data["x"], ref["x"]) <= PLANT_TOLERANCE
    assert np.array_equal(data["sticking"], ref["sticking"])
    assert 0.1 < np.mean(ref["sticking"]) < 0.9


def test_c_host_logger_prints_the_fmus_message_and_the_host_stops_cleanly(artifacts, c_host_exe):
    bad = DUAL.as_dict() | {"theta0": -1.0}
    data = c_host.run_plant(c_host_exe, artifacts.plant, bad, np.zeros(3), PLANT_STEP)
    assert data["returncode"] == 1, (data["returncode"], data["stderr"][-2000:])  # not a signal
    assert "theta0 = -1.0 is out of range (must be > 0)" in data["stderr"]
    assert "fmi2ExitInitializationMode failed at t = 0 (status fatal)" in data["stderr"]


def test_c_host_environment_comes_from_sysconfig():
    env = c_host.python_host_environment()
    assert env["LD_PRELOAD"] == os.path.join(sysconfig.get_config_var("LIBDIR"), sysconfig.get_config_var("LDLIBRARY"))
    assert env["PYTHONHOME"] == sys.base_prefix
    assert env["PYTHONPATH"].split(os.pathsep) == [sysconfig.get_path("stdlib"), sysconfig.get_config_var("DESTSHARED")]


# -- the native FMUs: a process with nothing of Python ---------------------------------------------------

def _loaded(c_host_exe, plant, env_of, tmp_path) -> tuple[dict, list[str]]:
    """The host's run on ``plant`` with ``env_of(**LD_DEBUG)`` and the libraries its loader initialized."""
    tmp_path.mkdir(exist_ok=True)
    ld = {"LD_DEBUG": "libs", "LD_DEBUG_OUTPUT": str(tmp_path / "ld")}
    torques = sine_torques(DUAL, 200, PLANT_STEP)
    data = c_host.run_plant(c_host_exe, plant, DUAL.as_dict(), torques, PLANT_STEP, env=env_of(**ld))
    assert data["returncode"] == 0, data["stderr"][-3000:]
    ref = plant_reference(DUAL, torques, np.full(len(torques), PLANT_STEP))
    assert relative_deviation(data["theta"], ref["theta"]) <= PLANT_TOLERANCE
    return data, c_host.loaded_libraries(sorted(tmp_path.glob("ld.*")))


def test_the_native_plant_runs_in_a_host_process_with_nothing_of_python(native_plant_fmu, c_host_exe, tmp_path):
    """Environment PATH only: the loader initializes the FMU's binary and no library named like Python;
    the binary needs libc and libm only. The same record on the pythonfmu plant (libpython preloaded)
    names libpython: the detector sees Python where it is."""
    _, loaded = _loaded(c_host_exe, native_plant_fmu, c_host.bare_environment, tmp_path / "native")
    names = [os.path.basename(lib) for lib in loaded]
    assert "BallScrewPlant.so" in names and not [n for n in names if "python" in n.lower()], names
    with zipfile.ZipFile(native_plant_fmu) as z:
        (tmp_path / "plant.so").write_bytes(z.read("binaries/linux64/BallScrewPlant.so"))
    assert c_host.needed_libraries(tmp_path / "plant.so") == ["libc.so.6", "libm.so.6"]
    assert set(c_host.bare_environment()) == {"PATH"}


def test_the_library_record_names_libpython_in_a_pythonfmu_host(plant_fmu, c_host_exe, tmp_path):
    def python_env(**ld):
        return c_host.python_host_environment() | ld

    _, loaded = _loaded(c_host_exe, plant_fmu, python_env, tmp_path / "py")
    assert any("libpython" in os.path.basename(lib) for lib in loaded), loaded


def test_the_native_checks_are_skipped_without_native_fmus(artifacts):
    """A folder without ``native/`` (an older build): each native row is ``skip`` naming what is missing,
    not a failure; the compliance checker, not installed here, is a ``known`` row (a test of the rows
    is test_interop_command_prints_the_table_and_passes)."""
    from ballscrew_cosim.cosim.studies.interop.importer_checks import CHECKS, Context, run_check

    assert artifacts.native is None
    ctx = Context(artifacts, 0.1, {}, {"sine": {"torque": np.zeros(1)}}, DUAL, np.zeros(1))
    native = [d for d in CHECKS if d.native]
    assert len(native) == 6
    for definition in native:
        check = run_check(ctx, definition)
        assert check.status == "skip" and "no native FMUs" in check.note, check


# -- ballscrew interop ------------------------------------------------------------------------------------------

COMMAND = [sys.executable, "-m", "ballscrew_cosim.cosim", "interop"]


def _run_with_fresh_tmpdir(*options: str, timeout: float = 300) -> tuple[subprocess.CompletedProcess, list[str]]:
    """The command with ``TMPDIR`` a fresh folder: the run and what it left in that folder."""
    with tempfile.TemporaryDirectory(prefix="interop_tmpdir_") as tmp:
        run = subprocess.run([*COMMAND, *options], capture_output=True, text=True, timeout=timeout,
                             env=os.environ | {"TMPDIR": tmp})
        return run, sorted(os.listdir(tmp))


@pytest.mark.parametrize("dist", [True, False], ids=["dist", "built-in-a-temporary-folder"])
def test_interop_command_prints_the_table_and_passes(fmu_dir, dist):
    """With ``--dist`` the session's FMUs; without, the command builds the FMUs and the SSP into a
    temporary folder itself. Either way nothing is left in the temporary folder: no build, extraction,
    compiled host or worker file."""
    run, left = _run_with_fresh_tmpdir(*(["--dist", str(fmu_dir)] if dist else []), "--stop-time", "0.1",
                                       timeout=300 if dist else 600)
    assert run.returncode == 0, run.stdout + run.stderr[-3000:]
    lines = run.stdout.splitlines()
    assert lines[0].split()[:3] == ["importer", "what", "was"]
    for importer in ("libcosim (FMUs)", "libcosim (start)", "libcosim (SSP)", "fmpy.simulate_fmu", "fmpy.ssp",
                     "fmpy.ssp (start)", "C host", "fmpy.validate (native)", "fmpy.simulate_fmu (native)",
                     "libcosim (native FMUs)", "libcosim (native SSP)", "C host (native)"):
        row = next((line for line in lines if line.startswith(importer + " ")), None)
        assert row is not None, importer
        assert "native" not in importer or " pass " in row, row
    checker = next(line for line in lines if line.startswith("FMI Compliance Checker (native) "))
    installed = any(shutil.which(name) for name in COMPLIANCE_CHECKERS)
    assert " pass " in checker if installed else (" known " in checker and "not installed" in run.stdout), checker
    assert "FAIL" not in run.stdout and " skip " not in run.stdout
    assert left == []


def test_interop_command_refuses_a_dist_without_the_fmus(tmp_path):
    run = subprocess.run([*COMMAND, "--dist", str(tmp_path)], capture_output=True, text=True, timeout=120)
    assert run.returncode == 2, run.stdout + run.stderr[-3000:]
    assert run.stderr.strip() == (f"ballscrew: error: {tmp_path / 'BallScrewPlant.fmu'} "
                                  f"does not exist (ballscrew build --out {tmp_path})")
