"""``--fmus {python,native}`` (issue 20 item 7): every command that runs the pair takes the native FMUs
of ``dist/native/`` by the option, an explicit ``--plant``/``--controller-fmu`` still wins, and a short
run of each command with the native pair equals the same run with the pythonfmu pair. The bound is the
one ``test_native_fmu`` established for the closed loop: identical results, so the outputs are
compared byte for byte (CSV, printed summary) or value for value (``==`` on the rows).

The commands run as a user runs them, in a folder whose ``dist`` is the session's build (pythonfmu
FMUs in ``dist/``, the native ones in ``dist/native/``), so the default paths are the ones exercised.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ballscrew_cosim.cosim.cli.common import FMU_FOLDERS
from ballscrew_cosim.cosim.cli.main import parser
from ballscrew_cosim.cosim.fmi.ssp_reader import read_ssp
from ballscrew_cosim.fmu_build.native_build import FOLDER
from tests.test_cli import ballscrew

KINDS = ("python", "native")
SHORT = ["--amplitude-nm", "400", "--stop-time", "0.05", "--step", "1e-3"]


@pytest.fixture
def project(fmu_dir, tmp_path):
    """A working folder whose ``dist`` is the session's build."""
    (tmp_path / "dist").symlink_to(fmu_dir, target_is_directory=True)
    return tmp_path


def test_the_native_folder_is_the_builds():
    assert FMU_FOLDERS == {"python": Path("dist"), "native": Path("dist") / FOLDER}


@pytest.mark.parametrize("command", ["run", "sweep", "paper"])
def test_the_option_chooses_the_pair_and_explicit_paths_win(command):
    """The paths each command's function receives (``chosen_fmus``): ``--fmus`` picks the folder,
    ``--plant``/``--controller-fmu`` keep theirs in either order of the options."""
    from ballscrew_cosim.cosim.cli.common import chosen_fmus

    def chosen(*argv):
        args = parser().parse_args([command, *argv])
        chosen_fmus(args)
        return args.plant, args.controller_fmu

    assert chosen() == (Path("dist/BallScrewPlant.fmu"), Path("dist/BallScrewController.fmu"))
    assert chosen("--fmus", "python") == chosen()
    assert chosen("--fmus", "native") == (Path("dist/native/BallScrewPlant.fmu"),
                                          Path("dist/native/BallScrewController.fmu"))
    assert chosen("--fmus", "native", "--plant", "p.fmu") == (Path("p.fmu"),
                                                              Path("dist/native/BallScrewController.fmu"))
    assert chosen("--controller-fmu", "c.fmu", "--fmus", "native") == (Path("dist/native/BallScrewPlant.fmu"),
                                                                       Path("c.fmu"))


def test_an_unknown_kind_is_one_line_exit_2():
    run = ballscrew("run", "--fmus", "cpp")
    assert run.returncode == 2 and "argument --fmus: invalid choice: 'cpp'" in run.stderr, run.stderr
    assert len(run.stderr.strip().splitlines()) == 1


def test_run_native_equals_python(project):
    """``ballscrew run`` with each pair (fixed and controlled mode): the same CSV bytes, the same summary."""
    for mode in ([], ["--tolerance", "1e-3", "--stop-time", "0.03"]):
        out = {}
        for kind in KINDS:
            run = ballscrew("run", "--fmus", kind, *SHORT, *mode, "--out", f"{kind}.csv", cwd=project)
            assert run.returncode == 0, run.stderr
            out[kind] = run.stdout.replace(f"{kind}.csv", "OUT"), (project / f"{kind}.csv").read_bytes()
        assert out["native"] == out["python"]
        assert len(out["python"][1].splitlines()) > 30


def test_a_missing_native_pair_is_refused_in_one_line(tmp_path):
    run = ballscrew("run", "--fmus", "native", *SHORT, "--out", "r.csv", cwd=tmp_path)
    assert run.returncode == 2, run.stderr
    assert run.stderr.strip().startswith("ballscrew: error: ") and len(run.stderr.strip().splitlines()) == 1
    assert str(Path("dist/native/BallScrewPlant.fmu")) in run.stderr


def test_sweep_native_equals_python(project):
    """A 3-sample sweep on one worker: the same table with either pair."""
    tables = {}
    for kind in KINDS:
        run = ballscrew("sweep", "--fmus", kind, "--vary", "Kr=0.5:1.5", "--samples", "3", "--workers", "1", *SHORT,
                        "--out", f"{kind}.csv", cwd=project)
        assert run.returncode == 0, run.stderr
        tables[kind] = (project / f"{kind}.csv").read_text()
    assert tables["native"] == tables["python"] and len(tables["python"].splitlines()) == 4


def test_plant_native_equals_python(project):
    runs = [ballscrew("plant", "--fmus", kind, "--stop-time", "0.5", cwd=project) for kind in KINDS]
    assert all(r.returncode == 0 for r in runs), [r.stderr for r in runs]
    assert runs[0].stdout == runs[1].stdout and "stick/slip switches" in runs[0].stdout


def test_readings_confirmation_native_equals_python(plant_file, controller_file, native_plant_file,
                                                    native_controller_file):
    """``paper --readings`` confirms its best readings through the pair given (``run_job_fmu``): the
    same rows and response with either pair, for readings that use every controller parameter the
    readings set (textbook Eq. 6, macro Eq. 14 coefficients, the poor-model scalings)."""
    from ballscrew_cosim.cosim.studies.paper.readings import Job, Reading, run_job_fmu

    readings = [Reading(), Reading(Kr=1.6, theta0=1e-7, integral="textbook", ff="macro", profile="quintic")]
    keys = ["pi_25", "ff_400", "aff_400", "aff_Kr70_400"]
    for reading in readings:
        for key in keys:
            job = Job(reading, key, 125.0, 1e-3)
            python, native = (run_job_fmu(job, p, c) for p, c in ((plant_file, controller_file),
                                                                  (native_plant_file, native_controller_file)))
            assert python[0] == native[0], (reading, key)
            assert len(python[1]) > 100 and np.array_equal(python[1], native[1]), (reading, key)


def _simulate(project, kind: str, *argv: str) -> tuple[str, bytes]:
    """``ballscrew simulate ARGV --out KIND.csv`` in ``project``: its stdout (the output path as ``OUT``)
    and the CSV's bytes."""
    run = ballscrew("simulate", *argv, "--out", f"{kind}.csv", cwd=project)
    assert run.returncode == 0, run.stderr
    return run.stdout.replace(f"{kind}.csv", "OUT"), (project / f"{kind}.csv").read_bytes()


@pytest.mark.parametrize("parameter_set", [[], ["--parameter-set", "table1"]], ids=["ssp-default", "table1"])
def test_simulate_native_ssp_equals_python(project, parameter_set):
    """``ballscrew simulate dist/native/BallScrewSystem.ssp`` (the SSP of the native pair, by path, with
    its default parameter set and with ``table1``) equals the same command on ``dist/BallScrewSystem.ssp``:
    the same printed summary, the same CSV bytes, through a breakaway (the nut slips: ``sticking`` is
    false in some rows and true in others)."""
    options = ["--stop-time", "0.3", "--step", "1e-3", *parameter_set]
    out = {kind: _simulate(project, kind, str(folder / "BallScrewSystem.ssp"), *options)
           for kind, folder in zip(KINDS, FMU_FOLDERS.values(), strict=True)}
    assert out["native"] == out["python"]
    header, *rows = out["python"][1].decode().splitlines()
    assert len(rows) == 301 and header.startswith("time,plant.theta")
    sticking = {row.split(",")[header.split(",").index("plant.sticking")] for row in rows}
    assert sticking == {"true", "false"}, sticking


@pytest.mark.parametrize("mode", [[], ["--tolerance", "1e-3", "--error-scale", "plant.x=4e-7"]],
                         ids=["fixed", "controlled"])
def test_simulate_native_fmus_by_option_equal_python(project, mode):
    """``ballscrew simulate --fmu plant=dist/native/... --fmu controller=dist/native/...`` with the closed
    loop's connections and the SSP's start values as ``--set`` (fixed and accuracy-controlled steps)
    equals the same command on the pythonfmu FMUs: the same summary, the same CSV bytes, through a
    breakaway."""
    with read_ssp(project / "dist" / "BallScrewSystem.ssp") as system:
        values = [f"--set={name}={value!r}" for name, value in system.start_values.items()]
    out = {}
    for kind, folder in zip(KINDS, FMU_FOLDERS.values(), strict=True):
        argv = [f"--fmu=plant={folder / 'BallScrewPlant.fmu'}",
                f"--fmu=controller={folder / 'BallScrewController.fmu'}",
                "--connect", "plant.theta", "controller.theta", "--connect", "controller.torque", "plant.torque",
                *values, "--stop-time", "0.3", "--step", "1e-3", *mode]
        out[kind] = _simulate(project, kind, *argv)
    assert out["native"] == out["python"]
    header, *rows = out["python"][1].decode().splitlines()
    assert len(rows) >= 301, len(rows)
    assert {row.split(",")[header.split(",").index("plant.sticking")] for row in rows} == {"true", "false"}
