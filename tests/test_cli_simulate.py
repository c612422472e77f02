"""``ballscrew simulate`` (cosim/cli/): hostile values of every option refused in one line with exit
status 2 and nothing written; the closed loop from the command line gives the rows of ``ballscrew
run``; an SSP archive extended and overridden by the options; every FMI type, a time-table input, an
FMU that asks to stop (exit 0) and a failed FMI call (exit 1, the rows so far and a final comment).

The commands run as subprocesses with a timeout and an address-space limit (the hostile ones all in
one child, each through ``main``): pythonfmu's FMUs share the interpreter of the process they run in.
"""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from ballscrew_cosim.cosim.cli.simulate import start_values
from ballscrew_cosim.cosim.files.table import read_table, read_table_and_note
from ballscrew_cosim.cosim.fmi.errors import ConfigError
from ballscrew_cosim.cosim.fmi.simulate import SystemSpec
from ballscrew_cosim.cosim.fmi.ssp_reader import read_ssp
from ballscrew_cosim.cosim.loop.scenario import Scenario, read_csv
from ballscrew_cosim.model.system import CONNECTIONS, RECORD, SIGNALS
from tests.cli_batch import ROOT, TIMEOUT, cli_batch, limit_memory


def ballscrew(*args) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "ballscrew_cosim.cosim", *map(str, args)], capture_output=True,
                          text=True, timeout=TIMEOUT, cwd=ROOT, preexec_fn=limit_memory)


def _closed_loop(fmu_dir) -> list[str]:
    """``--fmu`` and ``--connect`` options of the paper's closed loop."""
    args = [f"--fmu=plant={fmu_dir / 'BallScrewPlant.fmu'}", f"--fmu=controller={fmu_dir / 'BallScrewController.fmu'}"]
    for src, dst in CONNECTIONS:
        args += ["--connect", src, dst]
    return args


def _set_options(values: dict) -> list[str]:
    return [f"--set={name}={str(v).lower() if isinstance(v, bool) else repr(v)}" for name, v in values.items()]


def test_hostile_values_one_line_exit_2_nothing_written(fmu_dir, conformance_fmus, tmp_path):
    plant, controller, ssp = (fmu_dir / n for n in ("BallScrewPlant.fmu", "BallScrewController.fmu",
                                                    "BallScrewSystem.ssp"))
    types = conformance_fmus["Types"]
    work = tmp_path / "work"
    work.mkdir()
    (work / "folder").mkdir()
    (work / "text.fmu").write_text("not a zip")
    (work / "bad_input.csv").write_text("time,p.nope\n0.0,1.0\n")
    (work / "decreasing.csv").write_text("time,p.torque\n1.0,0.0\n0.0,1.0\n")
    before = sorted(p.name for p in work.iterdir())
    out = str(work / "out.csv")
    P, T, T2 = f"--fmu=p={plant}", f"--fmu=a={types}", f"--fmu=b={types}"
    cases = [  # (arguments after "simulate", what the one line must contain)
        ([], "the following arguments are required: --out"),
        (["--out", out], "give a system: SYSTEM.ssp or at least one --fmu NAME=PATH"),
        (["--fmu", "plant", "--out", out], "--fmu 'plant': expected NAME=PATH"),
        (["--fmu", f"={plant}", "--out", out], "expected NAME=PATH"),
        (["--fmu", f"a.b={plant}", "--out", out], "with a NAME without '.'"),
        (["--fmu", "p=", "--out", out], "expected NAME=PATH"),
        ([P, f"--fmu=p={controller}", "--out", out], "the instance 'p' is given twice"),
        (["--fmu", f"p={work / 'none.fmu'}", "--out", out], "none.fmu' does not exist"),
        (["--fmu", f"p={work / 'text.fmu'}", "--out", out], "not a valid FMU"),
        (["--fmu", f"p={work / 'folder'}", "--out", out], "is a folder, not an FMU file"),
        ([P, "--connect", "p.theta", "--out", out], "expected 2 arguments"),
        ([P, "--connect", "p.theta", "x.torque", "--out", out], "'x.torque': no component 'x' (known: p)"),
        ([P, "--connect", "p.nope", "p.torque", "--out", out], "has no variable 'nope'"),
        ([P, "--connect", "theta", "p.torque", "--out", out], "'theta' is not of the form instance.variable"),
        ([P, "--connect", "p.torque", "p.torque", "--out", out], "'p.torque' is not an output"),
        ([P, "--connect", "p.theta", "p.J", "--out", out], "'p.J' is not an input"),
        ([P, "--connect", "p.theta", "p.torque", "--connect", "p.x", "p.torque", "--out", out],
         "--connect p.x p.torque: p.torque is connected twice"),
        ([T, "--connect", "a.y_int", "a.u_real", "--out", out], "Integer"),
        ([T, "--connect", "a.y_bool", "a.u_string", "--out", out], "Boolean"),
        ([T, T2, "--connect", "a.y_real", "b.u_real", "--connect", "b.y_real", "a.u_real", "--out", out],
         "algebraic loop of direct feedthrough: a.y_real -> b.u_real -> b.y_real -> a.u_real"),
        ([f"--fmu=c={controller}", "--connect", "c.torque", "c.theta", "--out", out], "c.torque -> c.theta"),
        ([T, T2, "--connect", "a.y_real", "b.u_real", "--connect", "b.y_real", "a.u_real", "--algorithm", "jacobi",
          "--loop-iterations", "3", "--out", out], "jacobi"),
        ([P, "--set", "p.J", "--out", out], "--set 'p.J': expected NAME.VAR=VALUE"),
        ([P, "--set", "J=1", "--out", out], "--set 'J=1': expected NAME.VAR=VALUE"),
        ([P, "--set", "x.J=1", "--out", out], "--set 'x.J=1': no component 'x' (known: p)"),
        ([P, "--set", "p.nope=1", "--out", out], "has no variable 'nope'"),
        ([P, "--set", "p.J=abc", "--out", out], "--set 'p.J=abc': 'abc' is not a number (J is Real)"),
        ([P, "--set", "p.J=1", "--set", "p.J=2", "--out", out], "--set 'p.J=2': p.J is set twice"),
        ([P, "--set", "p.J=-1", "--out", out], "J = -1.0 is out of range (must be > 0)"),
        ([P, "--set", "p.J=nan", "--out", out], "J = nan"),
        ([P, "--set", "p.x=1", "--out", out], "cannot be set"),
        ([T, "--set", "a.p_int=1.5", "--out", out], "--set 'a.p_int=1.5': '1.5' is not an integer"),
        ([T, "--set", "a.p_int=3000000000", "--out", out], "3000000000"),
        ([T, "--set", "a.p_bool=yes", "--out", out], "yes"),
        ([T, "--set", "a.p_enum=Medium", "--out", out], "Medium"),
        ([T, "--set", "a.p_enum=7", "--out", out], "is not an item of Mode"),
        ([P, "--input", str(work / "none.csv"), "--out", out], "none.csv"),
        ([P, "--input", str(work / "bad_input.csv"), "--out", out], "'p.nope'"),
        ([P, "--input", str(work / "decreasing.csv"), "--out", out], "is before time[0]"),
        ([P, "--interpolation", "cubic", "--out", out], "invalid choice: 'cubic'"),
        ([P, "--parameter-set", "dual-mode", "--out", out], "--parameter-set 'dual-mode': needs SYSTEM.ssp"),
        ([ssp, "--parameter-set", "nope", "--out", out],
         "parameter set 'nope' is unknown (available: dual-mode, table1)"),
        ([ssp, f"--fmu=plant={types}", "--out", out], "Types has no variable"),  # replaced: the SSP's wiring fails
        ([ssp, f"--fmu=extra={types}", "--connect", "extra.y_int", "plant.torque", "--out", out], "Integer"),  # added
        ([work / "none.ssp", "--out", out], "none.ssp' does not exist"),
        ([work / "text.fmu", "--out", out], "text.fmu"),
        ([P, "--start-time", "nan", "--out", out], "'nan' must be a finite number"),
        ([P, "--start-time", "abc", "--out", out], "'abc' is not a number"),
        ([P, "--stop-time", "inf", "--out", out], "'inf' must be a finite number"),
        ([P, "--stop-time", "0", "--out", out], "stop time 0.0 s is out of range (must be after the start time"),
        ([P, "--start-time", "2", "--stop-time", "1", "--out", out], "must be after the start time 2.0 s"),
        ([P, "--step", "0", "--out", out], "'0' must be a finite number > 0"),
        ([P, "--step=-1e-3", "--out", out], "must be a finite number > 0"),
        ([P, "--step", "nan", "--out", out], "must be a finite number > 0"),
        ([P, "--step", "1e-300", "--out", out], "1e-300"),
        ([P, "--algorithm", "newton", "--out", out], "invalid choice: 'newton'"),
        ([P, "--loop-iterations=-1", "--out", out], "'-1' must be an integer >= 0"),
        ([P, "--loop-iterations", "1.5", "--out", out], "'1.5' is not an integer"),
        ([P, "--loop-tolerance", "0", "--out", out], "'0' must be a finite number > 0"),
        ([P, "--loop-tolerance", "nan", "--out", out], "must be a finite number > 0"),
        ([P, "--record", "p.nope", "--out", out], "has no variable 'nope'"),
        ([P, "--record", "theta", "--out", out], "'theta' is not of the form instance.variable"),
        ([P, "--out", str(work / "out.txt")], "the extension must be .csv or .parquet"),
        ([P, "--out", str(work / "folder")], "the extension must be"),
        ([P, "--out", ""], "'' is not a file or folder name"),
        ([P, "--out", str(work / "text.fmu" / "x.csv")], "is a file, so the folder"),
        ([f"--fmu=p={work / 'x.csv'}", "--out", str(work / "x.csv")], "is also an input"),
        ([P, "--out", out, "--plot", str(work / "p.jpg")], "--plot"),
        ([P, "--out", out, "--plot", out.replace(".csv", ".png"), "--input", out.replace(".csv", ".png")],
         "is also an input"),
    ]
    argv = [["simulate", *map(str, args)] for args, _ in cases]
    wrong = [(args[-3:], code, err) for (args, needle), (code, err, _) in zip(cases, cli_batch(argv), strict=True)
             if not (code == 2 and len(err.strip().splitlines()) == 1 and needle in err)]
    assert not wrong
    assert sorted(p.name for p in work.iterdir()) == before  # nothing written, not even a partial file


def test_closed_loop_gives_the_rows_of_ballscrew_run(fmu_dir, tmp_path):
    """The paper's loop from --fmu/--connect/--set, recording what ``ballscrew run`` records: the same rows."""
    scenario = Scenario(preset="dual-mode", controller="aff", amplitude=400 * 1e-9,  # as run computes it
                        stop_time=0.3, step=1e-4)
    run = ballscrew("run", "--preset", "dual-mode", "--controller", "aff", "--amplitude-nm", "400",
                    "--stop-time", "0.3", "--step", "1e-4", "--plant", fmu_dir / "BallScrewPlant.fmu",
                    "--controller-fmu", fmu_dir / "BallScrewController.fmu", "--out", tmp_path / "run.csv")
    assert run.returncode == 0, run.stderr
    out = tmp_path / "simulate.csv"
    sim = ballscrew("simulate", *_closed_loop(fmu_dir), *_set_options(scenario.start_values()), "--stop-time", "0.3",
                    "--step", "1e-4", *(f"--record={name}" for name in RECORD), "--out", out)
    assert sim.returncode == 0, sim.stderr
    assert sim.stdout.splitlines()[:2] == [
        "simulate: 2 components (plant = BallScrewPlant, controller = BallScrewController), 2 connections, "
        "gauss-seidel",
        f"  3000 steps from t = 0 s to t = 0.3 s, 3001 rows of {len(RECORD)} recorded variables"]
    expected, got = read_csv(tmp_path / "run.csv"), read_table(out)
    assert got.dtype.names == ("time", *RECORD)
    np.testing.assert_array_equal(got["time"], expected["time"])
    for s in SIGNALS:
        if s.minus is None and s.source != "time":
            np.testing.assert_array_equal(got[s.source].astype(float), expected[s.name], err_msg=s.name)


def test_ssp_with_overrides(fmu_dir, tmp_path):
    """An SSP run equals the same system given by options: --set overrides a binding, --fmu replaces an
    instance's FMU in place, --stop-time overrides the SSP's stop time, which is the default."""
    ssp = fmu_dir / "BallScrewSystem.ssp"
    with read_ssp(ssp, "dual-mode") as system:
        values = dict(system.start_values)
    values["controller.Kc"] = 1234.5
    common = ["--stop-time", "0.05", "--step", "1e-3"]
    by_ssp = ballscrew("simulate", ssp, "--parameter-set", "dual-mode", "--set", "controller.Kc=1234.5", "--fmu",
                       f"plant={fmu_dir / 'BallScrewPlant.fmu'}", *common, "--out", tmp_path / "ssp.csv")
    by_options = ballscrew("simulate", *_closed_loop(fmu_dir), *_set_options(values), *common,
                           "--out", tmp_path / "options.csv")
    assert by_ssp.returncode == 0 and by_options.returncode == 0, by_ssp.stderr + by_options.stderr
    a, b = read_table(tmp_path / "ssp.csv"), read_table(tmp_path / "options.csv")
    assert a.dtype == b.dtype and len(a) == 51
    for name in a.dtype.names:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)
    default = ballscrew("simulate", ssp, "--parameter-set", "dual-mode", "--step", "1e-3",
                        "--out", tmp_path / "default.csv")
    assert default.returncode == 0, default.stderr
    rows = read_table(tmp_path / "default.csv")
    assert rows["time"][-1] == 4.0  # the SSP's DefaultExperiment (the FMUs' earliest stop time is 2 s)
    assert not np.array_equal(rows["controller.torque"][:51], a["controller.torque"])  # --set Kc changed it


def test_system_rules_with_an_ssp(plant_file, controller_file):
    """--connect to an input the SSP connects replaces that connection; others are added; --set
    overrides the SSP's start value; the text becomes the variable's type (:meth:`SystemSpec.extended`, the
    rule of ``ballscrew simulate`` on top of an SSP's system)."""
    ssp = SystemSpec({"plant": "p.fmu", "controller": "c.fmu"},
                     (("plant.theta", "controller.theta"), ("controller.torque", "plant.torque")),
                     {"plant.J": 1.0, "controller.Kc": 2.0}, start_time=0.0, stop_time=4.0)
    files = {"plant": plant_file, "controller": controller_file}
    connect = [("plant.x", "controller.theta"), ("plant.omega", "controller.dtheta_ref_in")]
    system = ssp.extended(fmus={"plant": plant_file, "extra": "e.fmu"}, connections=connect,
                          start_values=start_values(["controller.Kc=3", "plant.B=0.5"], files), stop_time=1.0)
    assert system.connections == (("plant.x", "controller.theta"), ("controller.torque", "plant.torque"),
                                  ("plant.omega", "controller.dtheta_ref_in"))
    assert system.start_values == {"plant.J": 1.0, "controller.Kc": 3.0, "plant.B": 0.5}
    assert type(system.start_values["controller.Kc"]) is float
    assert system.fmus == {"plant": plant_file, "controller": "c.fmu", "extra": "e.fmu"}
    assert list(system.fmus) == ["plant", "controller", "extra"]  # replaced in place, the new one after
    assert (system.start_time, system.stop_time) == (0.0, 1.0)
    assert system.extended(step=1e-3, record=None).arguments() == {
        "fmus": system.fmus, "connections": list(system.connections), "start_values": system.start_values,
        "start_time": 0.0, "stop_time": 1.0, "step": 1e-3}
    assert ssp.extended() == ssp
    with pytest.raises(ConfigError, match="^plant.theta controller.theta: controller.theta is connected twice$"):
        ssp.extended(connections=[("plant.x", "controller.theta"), ("plant.theta", "controller.theta")])


def test_every_type_from_the_command_line(conformance_fmus, tmp_path):
    """Start values of every type from text, String, Enumeration, Integer and Boolean connections, the
    CSV's typed columns (a String with a comma and a quote stays whole) and a plot of the numeric ones."""
    types = conformance_fmus["Types"]
    out = tmp_path / "types.csv"
    run = ballscrew("simulate", f"--fmu=a={types}", f"--fmu=b={types}", "--connect", "a.y_string", "b.u_string",
                    "--connect", "a.y_enum", "b.u_enum", "--connect", "a.q_int", "b.u_int", "--connect", "a.q_bool",
                    "b.u_bool", "--set", 'a.u_string=x, "y"', "--set", "a.u_enum=Fast", "--set", "a.p_int=-7",
                    "--set", "a.p_bool=0", "--set", "a.p_enum=1", "--set", "a.p_real=2.5", "--set", "a.p_string=",
                    "--stop-time", "0.2", "--step", "0.1", *(f"--record={r}" for r in (
                        "b.y_string", "b.y_enum", "b.y_int", "b.y_bool", "a.q_real", "a.q_string", "a.q_enum")),
                    "--out", out, "--plot", tmp_path / "types.png")
    assert run.returncode == 0, run.stderr
    assert (tmp_path / "types.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"  # the String columns left out
    data = read_table(out)
    assert [str(data.dtype[n]) for n in data.dtype.names] == ["float64", "object", "int32", "int32", "bool",
                                                               "float64", "object", "int32"]
    assert data["time"].tolist() == [0.0, 0.1, 0.2]
    assert data["b.y_string"].tolist() == ['x, "y"'] * 3
    assert data["b.y_enum"].tolist() == [3] * 3 and data["b.y_int"].tolist() == [-7] * 3
    assert data["b.y_bool"].tolist() == [False] * 3 and data["a.q_real"].tolist() == [2.5] * 3
    assert data["a.q_string"].tolist() == [""] * 3 and data["a.q_enum"].tolist() == [1] * 3


def test_input_table_held_or_linear(conformance_fmus, tmp_path):
    """--input feeds Types' u_real (y_real = u_real, direct feedthrough) linearly between rows by default,
    held with ``hold``; Integer columns always held. A row at t_k holds the outputs of the step that
    ends there, which used the inputs at t_k-1: so does fmpy.simulate_fmu (measured: the same rows)."""
    types = conformance_fmus["Types"]
    table = tmp_path / "input.csv"
    table.write_text("time,a.u_real,a.u_int\n0.0,0.0,1\n0.5,2.0,5\n")
    rows = {}
    for interpolation in ("linear", "hold"):
        out = tmp_path / f"{interpolation}.parquet"
        run = ballscrew("simulate", f"--fmu=a={types}", "--input", table, "--interpolation", interpolation,
                        "--stop-time", "1", "--step", "0.25", "--record=a.y_real", "--record=a.y_int", "--out", out)
        assert run.returncode == 0, run.stderr
        rows[interpolation] = read_table(out)
    assert rows["linear"]["a.y_real"].tolist() == [0.0, 0.0, 1.0, 2.0, 2.0]
    assert rows["hold"]["a.y_real"].tolist() == [0.0, 0.0, 0.0, 2.0, 2.0]
    assert rows["linear"]["a.y_int"].tolist() == rows["hold"]["a.y_int"].tolist() == [1, 1, 1, 5, 5]


def test_fmu_that_asks_to_stop_exits_0(conformance_fmus, tmp_path):
    """Stair asks to terminate at t = 9 s: every output by default, rows to 9 s, a note, exit 0."""
    out = tmp_path / "stair.csv"
    run = ballscrew("simulate", f"--fmu=s={conformance_fmus['Stair']}", "--out", out, "--plot", tmp_path / "stair.png")
    assert run.returncode == 0, run.stderr
    assert "stopped by FMU s at t = 9 s" in run.stdout.splitlines()[1]
    data, note = read_table_and_note(out)
    assert data.dtype.names == ("time", "s.counter", "s.y")
    assert data["time"][-1] == 9.0 and data["s.counter"][-1] == 10 and len(data) == 46  # DefaultExperiment step 0.2
    assert note == "stopped by FMU s at t = 9 s"
    assert (tmp_path / "stair.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_failed_call_writes_the_rows_so_far_and_exits_1(fmu_dir, tmp_path):
    out = tmp_path / "fail.csv"
    run = ballscrew("simulate", *_closed_loop(fmu_dir), "--set", "controller.Kc=1e306", "--stop-time", "0.1",
                    "--step", "1e-4", "--out", out, "--plot", tmp_path / "fail.png")
    assert run.returncode == 1
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("ballscrew: error: controller: fmi2DoStep failed at t = 0.0001 s")
    data, note = read_table_and_note(out)
    assert note.startswith("run stopped: controller: fmi2DoStep failed at t = 0.0001 s")
    assert data["time"].tolist() == [0.0, 1e-4]
    assert out.read_text().splitlines()[-1] == f"# {note}"
    assert (tmp_path / "fail.png").is_file()


def test_a_library_refusal_names_the_option_of_its_argument():
    """The library's messages name its arguments; the command line puts the option first (issue 19
    item 4), unless the message already names it."""
    from ballscrew_cosim.cosim.cli.main import OPTIONS, refusal
    from ballscrew_cosim.cosim.fmi.errors import FmuError

    message = "loop of direct feedthrough: a.y -> b.u: give loop_iterations to iterate it, or use jacobi"
    assert refusal(ConfigError(message, "loop_iterations")) == f"--loop-iterations: {message}"
    assert refusal(ConfigError("--step 0.3 does not divide the run", "step")) == "--step 0.3 does not divide the run"
    assert refusal(ConfigError("component names must be unique", None)) == "component names must be unique"
    assert refusal(FmuError("x.fmu: not a valid FMU")) == "x.fmu: not a valid FMU"
    assert all(option.startswith("--") for option in OPTIONS.values())


def test_a_loop_iteration_without_a_loop_is_refused_naming_the_option(conformance_fmus, tmp_path):
    out = tmp_path / "out.csv"
    run = subprocess.run([sys.executable, "-m", "ballscrew_cosim.cosim", "simulate", "--fmu",
                          f"g={conformance_fmus['Gain']}", "--loop-iterations", "5", "--out", str(out)],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 2 and run.stderr.startswith("ballscrew: error: --loop-iterations: "), run.stderr
    assert len(run.stderr.splitlines()) == 1 and not out.exists()
