"""The accuracy-controlled mode on the command line (``ballscrew run`` and ``ballscrew simulate`` with
``--tolerance``, ``--error-scale``, ``--min-step``, ``--max-step``, ``--summary``; ``run
--check-convergence``): hostile values refused in one line with exit status 2 and nothing written, the
summary's contents against the rows and the printed estimate, the convergence check's output in both
modes, and the fixed mode unchanged (the house checksum of the default scenario's CSV).

The commands run as subprocesses with a timeout and an address-space limit (the hostile ones all in
one child, each through ``main``): pythonfmu's FMUs share the interpreter of the process they run in.
Short stop times keep the file at about half a minute.
"""
from __future__ import annotations

import hashlib
import json
import math
import re

import numpy as np
import pytest

from ballscrew_cosim.cosim.files.table import read_table
from ballscrew_cosim.cosim.loop.controlled_loop import weighted_metrics
from ballscrew_cosim.cosim.loop.scenario import metrics, read_csv
from tests.cli_batch import cli_batch
from tests.test_cli import _fmus
from tests.test_cli_simulate import _closed_loop, ballscrew

#: ``make fmu && ballscrew run --preset dual-mode --controller aff --amplitude-nm 400 --step 1e-4
#: --stop-time 4`` (common rules of the house): the fixed mode is bit-identical.
HOUSE_MD5 = "8bf7b6c6f834ad2c3c05f16479a69a9e"
SHORT = ["--stop-time", "0.3"]


def test_hostile_values_one_line_exit_2_nothing_written(fmu_dir, tmp_path):
    work = tmp_path / "work"
    work.mkdir()
    (work / "folder").mkdir()
    (work / "text.json").write_text("{}")
    before = sorted(p.name for p in work.iterdir())
    out, summary = str(work / "out.csv"), str(work / "s.json")
    run = ["run", *SHORT, *_fmus(fmu_dir), "--out", out]
    sim = ["simulate", *_closed_loop(fmu_dir), "--stop-time", "0.3", "--out", out]
    T = ["--tolerance", "1e-3"]
    cases = [  # (argv, what the one line must contain)
        (run + ["--tolerance", "0"], "argument --tolerance: '0' must be a finite number > 0"),
        (run + ["--tolerance", "nan"], "argument --tolerance: 'nan' must be a finite number > 0"),
        (run + ["--tolerance", "abc"], "'abc' is not a number"),
        (run + ["--tolerance", "1"], "tolerance = 1.0 is out of range (must be a number in (0, 1))"),
        (run + ["--error-scale", "plant.x=1e-7"], "--error-scale needs --tolerance"),
        (run + ["--min-step", "1e-6"], "--min-step needs --tolerance"),
        (run + ["--max-step", "1e-3"], "--max-step needs --tolerance"),
        (run + ["--summary", summary], "--summary needs --tolerance"),
        (run + T + ["--error-scale", "x=1"], "--error-scale 'x=1': expected NAME.VAR=SCALE"),
        (run + T + ["--error-scale", "plant.x"], "expected NAME.VAR=SCALE"),
        (run + T + ["--error-scale", "plant.x=0"], "--error-scale 'plant.x=0': '0' must be a finite number > 0"),
        (run + T + ["--error-scale", "plant.x=-1e-7"], "must be a finite number > 0"),
        (run + T + ["--error-scale", "plant.x=inf"], "must be a finite number > 0"),
        (run + T + ["--error-scale", "plant.x=abc"], "'abc' is not a number"),
        (run + T + ["--error-scale", "plant.x=1", "--error-scale", "plant.x=2"], "plant.x is scaled twice"),
        (run + T + ["--error-scale", "plant.nope=1"], "error scale plant.nope: not a recorded variable"),
        (run + T + ["--error-scale", "nobody.x=1"], "error scale nobody.x: not a recorded variable"),
        (run + T + ["--error-scale", "plant.sticking=1"], "error scale plant.sticking: not a Real variable"),
        (run + T + ["--min-step", "0"], "argument --min-step: '0' must be a finite number > 0"),
        (run + T + ["--max-step", "nan"], "argument --max-step: 'nan' must be a finite number > 0"),
        (run + T + ["--min-step", "1e-3", "--max-step", "1e-4"], "out of range"),
        (run + T + ["--step", "1e-3", "--max-step", "1e-4"], "initial step = 0.001 s is out of range"),
        (run + T + ["--summary", str(work / "s.txt")], "--summary"),
        (run + T + ["--summary", str(work / "text.json" / "s.json")], "is a file, so the folder"),
        (run + T + ["--summary", str(work / "folder")], "the extension must be .json"),
        (run + T + ["--summary", ""], "'' is not a file or folder name"),
        (sim + T, "the controlled mode needs at least one error scale"),
        (sim + T + ["--error-scale", "plant.nope=1"], "error scale plant.nope: not a recorded variable"),
        (sim + T + ["--error-scale", "controller.mode=1"], "error scale controller.mode"),
        (sim + ["--error-scale", "plant.x=1e-7"], "--error-scale needs --tolerance"),
        (sim + T + ["--error-scale", "plant.x=1e-7", "--summary", str(work / "s.csv")], "the extension must be .json"),
        (sim + T + ["--error-scale", "plant.x=1e-7", "--record", "plant.theta"], "error scale plant.x: not a recorded"),
    ]
    wrong = [(argv[-4:], code, err)
             for (argv, needle), (code, err, _) in zip(cases, cli_batch([a for a, _ in cases]), strict=True)
             if not (code == 2 and len(err.strip().splitlines()) == 1 and needle in err)]
    assert not wrong
    assert sorted(p.name for p in work.iterdir()) == before  # nothing written, not even a partial file


def _printed(stdout: str, pattern: str) -> re.Match:
    match = re.search(pattern, stdout)
    assert match, stdout
    return match


def test_run_summary_rows_and_printed_estimate(fmu_dir, tmp_path):
    out, summary = tmp_path / "r.csv", tmp_path / "s.json"
    run = ballscrew("run", *SHORT, "--tolerance", "1e-3", "--summary", summary, "--out", out, *_fmus(fmu_dir))
    assert run.returncode == 0 and run.stderr == "", run.stderr
    s = json.loads(summary.read_text())
    assert set(s) == {"steps", "rejected_steps", "error_estimate"}
    assert set(s["error_estimate"]) == {"plant.x"}  # the default scale: the amplitude on the nut position
    estimate = s["error_estimate"]["plant.x"]
    assert 0.0 < estimate < 1.0 and s["steps"] > 0 and s["rejected_steps"] >= 0
    rows = read_csv(out)
    assert len(rows) == 2 * s["steps"] + 1  # the accepted points: two per accepted step, and the start
    assert np.all(np.diff(rows["time"]) > 0) and rows["time"][-1] == pytest.approx(0.3, abs=1e-12)
    head = _printed(run.stdout, r"tolerance 0\.001 \(error scales plant\.x=4e-07\), initial step 0\.0001 s, "
                                r"(\d+) accepted and (\d+) rejected steps, (\d+) rows")
    assert [int(g) for g in head.groups()] == [s["steps"], s["rejected_steps"], len(rows)]
    line = _printed(run.stdout, r"RMS tracking error (\S+) nm \+- (\S+) nm \(estimated numerical error: bounded by "
                                r"the deviation of plant.x, as estimated\)")
    m = weighted_metrics(rows)  # time-weighted over the variable steps
    assert float(line.group(1)) == pytest.approx(m.rms_error * 1e9, rel=1e-3)
    assert float(line.group(2)) == pytest.approx(estimate * 400.0, rel=0.05)  # 2 digits printed
    assert f"plant.x {estimate:.3g} (estimated RMS deviation" in run.stdout
    assert f"summary: {summary}" in run.stdout


def test_simulate_controlled_summary(fmu_dir, tmp_path):
    out, summary = tmp_path / "s.csv", tmp_path / "s.json"
    run = ballscrew("simulate", *_closed_loop(fmu_dir), "--stop-time", "0.2", "--step", "1e-4", "--tolerance", "1e-3",
                    "--error-scale", "plant.x=1e-7", "--error-scale", "plant.theta=1e-4", "--summary", summary,
                    "--out", out)
    assert run.returncode == 0 and run.stderr == "", run.stderr
    s = json.loads(summary.read_text())
    assert set(s["error_estimate"]) == {"plant.x", "plant.theta"}
    assert all(0.0 <= v < 1.0 for v in s["error_estimate"].values())
    assert f"tolerance 0.001: {s['rejected_steps']} rejected steps" in run.stdout
    assert len(read_table(out)) == 2 * s["steps"] + 1


@pytest.mark.parametrize("mode, rerun", [(["--tolerance", "1e-3"],
                                          r"tolerance 0\.0001, steps halved \(initial \S+ s\)"),
                                         (["--step", "1e-3"], r"step 0\.0005 s")])
def test_check_convergence_prints_each_metric_and_its_change(fmu_dir, tmp_path, mode, rerun):
    out = tmp_path / "r.csv"
    run = ballscrew("run", *SHORT, *mode, "--check-convergence", "--out", out, *_fmus(fmu_dir))
    assert run.returncode == 0 and run.stderr == "", run.stderr
    rerun_rows = int(_printed(run.stdout, rf"convergence check, rerun at {rerun}: (\d+) rows").group(1))
    main = _printed(run.stdout, r"RMS tracking error (\S+) nm.*, max (\S+) nm")
    rows = read_csv(out)  # the CSV is the run's, not the rerun's
    assert rerun_rows > 1.5 * len(rows)  # finer: a tenth of the tolerance alone took about as many steps
    m = weighted_metrics(rows) if "--tolerance" in mode else metrics(rows)
    stick = _printed(run.stdout, r"time in stick (\S+) %, stick/slip switches (\d+)")
    values = {"RMS tracking error": main.group(1), "max error": main.group(2), "time in stick": stick.group(1),
              "stick/slip switches": stick.group(2)}
    for label, value in values.items():
        change = _printed(run.stdout, rf"\n    {label} (\S+)(?: nm| %)? -> (\S+)(?: nm| %)? \(difference ([^ )]+)")
        a, b, d = (float(g) for g in change.groups())
        assert a == pytest.approx(float(value), rel=1e-3), label
        # the values printed to 4 digits, the difference to 2
        assert abs(d - (b - a)) <= _last_digit(a) + _last_digit(b) + 0.05 * abs(d), label
    assert m.switches == int(stick.group(2))


def _last_digit(v: float) -> float:
    """Half a unit of the 4th significant digit of ``v``."""
    return 0.5 * 10.0 ** (math.floor(math.log10(abs(v))) - 3) if v else 0.0


def test_fixed_mode_unchanged_house_checksum(fmu_dir, tmp_path):
    """Without --tolerance the fixed-rate mode: the CSV of the default scenario is bit-identical to the
    house checksum, and the printout has no estimate."""
    out = tmp_path / "x.csv"
    run = ballscrew("run", "--preset", "dual-mode", "--controller", "aff", "--amplitude-nm", "400", "--step", "1e-4",
                    "--stop-time", "4", "--out", out, *_fmus(fmu_dir))
    assert run.returncode == 0, run.stderr
    assert hashlib.md5(out.read_bytes()).hexdigest() == HOUSE_MD5
    assert "+-" not in run.stdout and "tolerance" not in run.stdout and "convergence" not in run.stdout
    assert "step 0.0001 s, 40000 steps" in run.stdout


def test_run_system_api_summary_and_fixed_mode(plant_file, controller_file):
    """``run_system`` with ``tolerance``: the result carries the summary, the rows are the accepted
    points; without it ``summary`` is ``None`` and the controlled mode's options are refused."""
    from ballscrew_cosim.cosim.fmi.errors import ConfigError
    from ballscrew_cosim.cosim.fmi.simulate import run_system
    from ballscrew_cosim.model.system import CONNECTIONS

    loop = dict(fmus={"plant": plant_file, "controller": controller_file}, connections=CONNECTIONS,
                start_values={"controller.amplitude": 4e-7}, stop_time=0.1, step=1e-4, record=["plant.x"])
    controlled = run_system(**loop, tolerance=1e-3, error_scales={"plant.x": 4e-7})
    assert controlled.completed and len(controlled.data) == 2 * controlled.summary.steps + 1
    assert set(controlled.summary.as_dict()["error_estimate"]) == {"plant.x"}
    fixed = run_system(**loop)
    assert fixed.summary is None and len(fixed.data) == 1001
    for option in ({"error_scales": {"plant.x": 4e-7}}, {"min_step": 1e-6}, {"max_step": 1e-3}):
        with pytest.raises(ConfigError, match="needs a tolerance"):
            run_system(**loop, **option)


def test_weighted_metrics_weigh_time_not_rows():
    """Rows dense in one part of the run (as the accepted points of slip phases) count by the time they
    span: a trapezoid rule over the points, not the plain mean of ``scenario.metrics``."""
    t = np.concatenate(([0.0], np.linspace(1.0, 1.01, 101), [2.0]))
    rows = np.zeros(len(t), dtype=[("time", "f8"), ("error", "f8"), ("sticking", "f8")])
    rows["time"] = t
    rows["error"] = np.where(t < 1.0, 1.0, 3.0)  # 1 at t = 0, then 3
    rows["sticking"] = t >= 1.005  # in stick from 1.005 s: (2 - 1.005) / 2 of the time, about
    m = weighted_metrics(rows)
    w = np.diff(t)
    squares = 0.5 * np.sum(w * (rows["error"][1:] ** 2 + rows["error"][:-1] ** 2))
    assert m.rms_error == pytest.approx(math.sqrt(squares / 2.0), rel=1e-12)
    assert m.stick_fraction == pytest.approx((2.0 - 1.005) / 2.0, abs=0.005 / 2 + 1e-12)
    assert m.max_error == 3.0 and m.switches == 1
    assert metrics(rows).stick_fraction == pytest.approx(52 / 103)  # the plain mean over the rows differs
