"""The ``ballscrew`` command line, run as a user would (a subprocess, not a terminal)."""
from __future__ import annotations

import subprocess
import sys

import pytest

from ballscrew_cosim.cosim.cli.argtypes import UsageError, refused
from ballscrew_cosim.cosim.loop.scenario import COLUMNS, Scenario, read_csv
from ballscrew_cosim.model.params import preset


def ballscrew(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "ballscrew_cosim.cosim", *args], capture_output=True, text=True,
                          timeout=300, cwd=cwd)


def _fmus(fmu_dir):
    return ["--plant", str(fmu_dir / "BallScrewPlant.fmu"),
            "--controller-fmu", str(fmu_dir / "BallScrewController.fmu")]


@pytest.mark.parametrize("preset", ["table1", "dual-mode"])
@pytest.mark.parametrize("controller", ["pi", "ff", "aff"])
def test_run_every_controller_and_preset(fmu_dir, tmp_path, preset, controller):
    out, png = tmp_path / "r.csv", tmp_path / "r.png"
    run = ballscrew("run", "--preset", preset, "--controller", controller, "--amplitude-nm", "25",
                    "--stop-time", "0.5", "--step", "1e-3", "--out", str(out), "--plot", str(png), *_fmus(fmu_dir))
    assert run.returncode == 0, run.stderr
    assert "RMS tracking error" in run.stdout and "breakaway torque" in run.stdout
    assert run.stderr == ""  # no progress bar when stderr is not a terminal
    header = out.read_text().splitlines()[0]
    assert header == ",".join(f"{n} [{u}]" for n, u in COLUMNS)
    rows = read_csv(out)
    assert len(rows) == 501 and rows["time"][-1] == pytest.approx(0.5)
    assert png.stat().st_size > 10_000


@pytest.mark.parametrize("args,needle", [
    (["run", "--set", "controller.nope=1"], "BallScrewController has no variable 'nope'"),
    (["run", "--set", "lead=1e-3"], "'lead' is ambiguous (plant.lead or controller.lead)"),
    (["run", "--set", "Kx=1"], "no parameter 'Kx' in the plant or the controller FMU"),
    (["run", "--set", "Kc"], "expected NAME=VALUE"),
    (["run", "--set", "controller.Kc=abc"], "'abc' is not a number"),
    (["run", "--step", "-1"], "argument --step: '-1' must be a finite number > 0"),
    (["run", "--controller", "lqr"], "argument --controller: invalid choice: 'lqr'"),
    (["run", "--scale", "Q=0.7"], "--scale 'Q=0.7': expected NAME=FACTOR"),
    (["run", "--set", "controller.Kc=-3"], "Kc = -3.0 is out of range (must be >= 0)"),
])
def test_bad_input_one_line_exit_2(fmu_dir, tmp_path, args, needle):
    run = ballscrew(*args, "--stop-time", "0.01", "--out", str(tmp_path / "x.csv"), *_fmus(fmu_dir))
    assert run.returncode == 2
    assert len(run.stderr.strip().splitlines()) == 1 and needle in run.stderr, run.stderr


def test_bare_parameter_names_resolve_to_their_fmu(fmu_dir, tmp_path):
    run = ballscrew("run", "--controller", "ff", "--set", "Kc=1800", "--set", "plant.theta0=7e-5",
                    "--stop-time", "0.05", "--out", str(tmp_path / "x.csv"), *_fmus(fmu_dir))
    assert run.returncode == 0, run.stderr


def test_missing_fmu_one_line_exit_2(tmp_path):
    run = ballscrew("run", "--plant", str(tmp_path / "none.fmu"), "--out", str(tmp_path / "x.csv"))
    assert run.returncode == 2
    assert run.stderr.strip() == f"ballscrew: error: FMU file '{tmp_path / 'none.fmu'}' does not exist"


def test_failed_run_writes_partial_csv_and_exits_1(fmu_dir, tmp_path):
    out = tmp_path / "fail.csv"
    run = ballscrew("run", "--set", "controller.Kc=1e306", "--stop-time", "0.1", "--out", str(out), *_fmus(fmu_dir))
    assert run.returncode == 1
    assert "controller: fmi2DoStep failed at t = 0.0001 s" in run.stderr
    assert out.read_text().splitlines()[-1].startswith("# run stopped: controller: fmi2DoStep failed")


def test_build_command(tmp_path):
    run = ballscrew("build", "--out", str(tmp_path))
    assert run.returncode == 0, run.stderr
    assert {p.name for p in tmp_path.iterdir()} == {"BallScrewPlant.fmu", "BallScrewController.fmu",
                                                  "BallScrewSystem.ssp", "manifest.json", "native"}
    assert {p.name for p in (tmp_path / "native").iterdir()} == {"BallScrewPlant.fmu", "BallScrewController.fmu",
                                                               "BallScrewSystem.ssp", "manifest.json"}
    archives = sorted(str(p) for p in tmp_path.rglob("*") if p.suffix in (".fmu", ".ssp"))
    assert sorted(run.stdout.split()) == archives  # the FMUs and the SSPs it built, not the manifests


def _rewrite(src, dest, edit):
    import zipfile

    with zipfile.ZipFile(src) as z:
        items = [(info, z.read(info)) for info in z.infolist()]
    with zipfile.ZipFile(dest, "w") as z:
        for info, data in items:
            z.writestr(info, edit(info.filename, data))


def test_corrupted_fmu_one_line_exit_2(fmu_dir, tmp_path):
    bad = tmp_path / "corrupt.fmu"
    bad.write_bytes((fmu_dir / "BallScrewPlant.fmu").read_bytes()[:4000])
    run = ballscrew("run", "--plant", str(bad), "--out", str(tmp_path / "x.csv"),
                    "--controller-fmu", str(fmu_dir / "BallScrewController.fmu"))
    assert run.returncode == 2
    assert run.stderr.strip() == f"ballscrew: error: {bad}: not a valid FMU (File is not a zip file)"


def test_fmu_with_another_guid_one_line_exit_2(fmu_dir, tmp_path):
    other = tmp_path / "other.fmu"
    (tmp_path / "manifest.json").write_bytes((fmu_dir / "manifest.json").read_bytes())  # the build's record
    _rewrite(fmu_dir / "BallScrewPlant.fmu", other,
             lambda name, data: data.replace(b'guid="', b'guid="0', 1) if name == "modelDescription.xml" else data)
    run = ballscrew("run", "--plant", str(other), "--out", str(tmp_path / "x.csv"),
                    "--controller-fmu", str(fmu_dir / "BallScrewController.fmu"))
    assert run.returncode == 2 and len(run.stderr.strip().splitlines()) == 1
    assert "differs from" in run.stderr and "stale FMU? run `ballscrew build`" in run.stderr


def test_internal_error_keeps_its_traceback_and_exits_1(fmu_dir, tmp_path):
    """A ``ValueError`` that is not a refusal of the user's input is a bug: traceback, exit status 1
    (the command line used to turn every ValueError and KeyError into a one-line usage error)."""
    script = (
        "import sys\n"
        "from ballscrew_cosim.cosim.cli import main as cli\nfrom ballscrew_cosim.cosim.loop import run as door\n"
        "def broken(*args, **kwargs):\n"
        "    raise ValueError('internal bug')\n"
        "door.run_scenario = broken\n"
        "sys.exit(cli.main(sys.argv[1:]))\n")
    run = subprocess.run([sys.executable, "-c", script, "run", "--stop-time", "0.01", "--out",
                          str(tmp_path / "x.csv"), *_fmus(fmu_dir)], capture_output=True, text=True, timeout=120)
    assert run.returncode == 1
    assert "Traceback" in run.stderr and "ValueError: internal bug" in run.stderr, run.stderr


@pytest.mark.parametrize("target", ["scenario.Scenario.plant_params", "cli_run.overrides"])
def test_internal_key_error_keeps_its_traceback_and_exits_1(fmu_dir, tmp_path, target):
    """A ``KeyError`` inside the checks of the user's input (``plant_params()``, ``overrides``) is a
    bug, not a refusal: ``refused`` turned it into a one-line usage error with exit status 2."""
    module, _, attribute = target.rpartition(".")
    script = (
        "import sys\n"
        "from ballscrew_cosim.cosim.cli import main as cli, run as cli_run\n"
        "from ballscrew_cosim.cosim.loop import scenario\n"
        "def broken(*args, **kwargs):\n"
        "    raise KeyError('internal bug')\n"
        f"setattr({module}, {attribute!r}, broken)\n"
        "sys.exit(cli.main(sys.argv[1:]))\n")
    run = subprocess.run([sys.executable, "-c", script, "run", "--stop-time", "0.01", "--out",
                          str(tmp_path / "x.csv"), *_fmus(fmu_dir)], capture_output=True, text=True, timeout=120)
    assert run.returncode == 1
    assert "Traceback" in run.stderr and "KeyError: 'internal bug'" in run.stderr, run.stderr


def test_an_unknown_preset_is_a_value_error_naming_the_known_ones():
    with pytest.raises(ValueError, match=r"^preset 'table2' is unknown \(known: table1, dual-mode\)$"):
        preset("table2")
    with pytest.raises(ValueError, match=r"^preset 'table2' is unknown"):
        Scenario(preset="table2").plant_params()
    with pytest.raises(UsageError, match=r"^preset 'table2' is unknown"), refused():
        preset("table2")


def test_sweep_bad_range_and_missing_plot_file_one_line_exit_2(fmu_dir, tmp_path):
    run = ballscrew("sweep", "--vary", "Kr=2:1", "--out", str(tmp_path / "s.csv"), *_fmus(fmu_dir))
    assert run.returncode == 2 and len(run.stderr.strip().splitlines()) == 1
    assert "--vary 'Kr=2:1': the factors must be finite with 0 < LOW <= HIGH" in run.stderr, run.stderr
    run = ballscrew("sweep", "--vary", "Kr=0.9:1.1", "--controller", "pi,lqr", "--out", str(tmp_path / "s.csv"),
                    *_fmus(fmu_dir))
    assert run.returncode == 2 and len(run.stderr.strip().splitlines()) == 1
    assert "'lqr' is unknown (known: pi, ff, aff)" in run.stderr, run.stderr
    missing = tmp_path / "none.csv"
    run = ballscrew("sweep", "--plot-only", "--out", str(missing))
    assert run.returncode == 2 and len(run.stderr.strip().splitlines()) == 1
    assert str(missing) in run.stderr and "No such file" in run.stderr, run.stderr
