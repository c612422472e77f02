"""The command line's other commands (``plant``, ``ssp``, ``paper``, ``sweep``, ``bench``), successful runs
with ``--scale``, ``--profile`` and ``--algorithm``, and the printed summary of ``ballscrew run``
recomputed from the CSV it wrote. Each command runs as a user would (a subprocess), writing into
``tmp_path``; exit statuses and outputs are asserted.

``bench`` gets argument handling only: whatever ``--steps`` and ``--repeats`` say, it runs fixed-size
cases (2 s closed-loop scenarios, libcosim, a 24-sample sweep throughput, the worst-step grid):
``bench --steps 200 --repeats 1`` took 66 s on the 2-core machine, more than this file's budget.
"""
from __future__ import annotations

import csv
import math
import re
import shutil
import zipfile

import pytest

from ballscrew_cosim.model.params import PRESETS
from ballscrew_cosim.model.plant import Mode, Plant, PlantState
from ballscrew_cosim.model.trajectories import make_profile
from tests.test_cli import _fmus, ballscrew  # python -m ballscrew_cosim.cosim in a subprocess; the FMU options


def one_line_exit_2(run, needle):
    assert run.returncode == 2, (run.returncode, run.stderr)
    assert len(run.stderr.strip().splitlines()) == 1 and needle in run.stderr, run.stderr


def printed_agrees(text: str, value: float) -> bool:
    """``value`` rounds to the printed ``text`` (``%g`` or ``%f``): within half a unit of its last digit."""
    mantissa, _, exponent = text.lower().partition("e")
    decimals = len(mantissa.split(".")[1]) if "." in mantissa else 0
    return abs(value - float(text)) <= 0.5 * 10.0 ** (int(exponent or 0) - decimals) * (1 + 1e-9)


def read_columns(path, text: tuple[str, ...] = ()) -> dict[str, list]:
    """A CSV of ``ballscrew run`` or ``sweep`` by column name (units dropped), read with the csv module;
    the ``text`` columns as strings, the others as numbers (an empty field as NaN)."""
    with open(path, newline="") as f:
        lines = [line for line in f if not line.startswith("#")]
    header, *rows = list(csv.reader(lines))
    names = [h.split(" [")[0] for h in header]
    return {n: [r[i] for r in rows] if n in text else [float(r[i]) if r[i] else math.nan for r in rows]
            for i, n in enumerate(names)}


# -- bad values: one line, exit status 2 -----------------------------------------------------------
@pytest.mark.parametrize("args,needle", [
    (["plant", "--torque-factor", "0"], "argument --torque-factor: '0' must be a finite number > 0"),
    (["plant", "--preset", "nope"], "argument --preset: invalid choice: 'nope'"),
    (["paper", "--step", "nan"], "argument --step: 'nan' must be a finite number > 0"),
    (["paper", "--preset", "nope"], "argument --preset: invalid choice: 'nope'"),
    (["sweep", "--vary", "Kr=0.9:1.1", "--samples", "0"], "argument --samples: '0' must be an integer >= 1"),
    (["sweep", "--vary", "Kr=0.9:1.1", "--workers", "1", "--scheduler", "tcp://127.0.0.1:9"],
     "argument --scheduler: not allowed with argument --workers"),
    (["bench", "--steps", "0"], "argument --steps: '0' must be an integer >= 1"),
    (["bench", "--repeats", "1.5"], "argument --repeats: '1.5' is not an integer"),
])
def test_bad_values_refused(tmp_path, args, needle):
    out = [] if args[0] == "plant" else ["--out", str(tmp_path / "out")]  # plant writes no file
    one_line_exit_2(ballscrew(*args, *out), needle)
    assert list(tmp_path.iterdir()) == []


def test_missing_fmus_refused(tmp_path):
    missing = tmp_path / "none.fmu"
    one_line_exit_2(ballscrew("plant", "--fmu", str(missing)), f"FMU file '{missing}' does not exist")
    one_line_exit_2(ballscrew("ssp", "--out", str(tmp_path)), f"'{tmp_path / 'BallScrewPlant.fmu'}' does not exist")
    assert list(tmp_path.iterdir()) == []


# -- plant ---------------------------------------------------------------------------------------------
def test_plant_summary_equals_the_stepper(fmu_dir):
    """The printed summary of the plant FMU on a 2x breakaway sine torque equals that of the exact
    stepper ``model.plant.Plant`` on the same held torques (the FMU is bit-identical to it)."""
    run = ballscrew("plant", "--fmu", str(fmu_dir / "BallScrewPlant.fmu"), "--preset", "dual-mode",
                    "--torque-factor", "2", "--frequency", "1", "--stop-time", "2", "--step", "1e-3")
    assert run.returncode == 0 and run.stderr == "", run.stderr
    params = PRESETS["dual-mode"]
    amplitude, h, steps = 2.0 * params.breakaway_torque, 1e-3, 2000
    plant, state = Plant(params), PlantState()
    switches, stick, xs, was_sticking = 0, 0, [], True  # the plant starts at rest in stick
    for k in range(steps):
        state = plant.advance(state, amplitude * math.sin(2.0 * math.pi * k * h), h)
        sticking = state.mode == Mode.STICK
        switches, stick, was_sticking = switches + (sticking != was_sticking), stick + sticking, sticking
        xs.append(params.lead * state.theta)
    m = re.search(r"torque (\S+) N\.m \(2 x breakaway\) at 1 Hz, 2000 steps of 0\.001 s\n.*breakaway torque "
                  r"Kr\*\(1\+A\)\*theta0 = (\S+) N\.m, breakaway travel lead\*theta0 = (\S+) nm\n"
                  r"  stick/slip switches: (\d+), time in stick: (\S+) %\n"
                  r"  max \|x\| = (\S+) nm, final x = (\S+) nm\n$", run.stdout)
    assert m, run.stdout
    torque, breakaway, travel, printed_switches, stick_percent, max_x, final_x = m.groups()
    assert printed_agrees(torque, amplitude) and printed_agrees(breakaway, 0.0168) and printed_agrees(travel, 100.0)
    assert int(printed_switches) == switches >= 2
    assert printed_agrees(stick_percent, 100.0 * stick / steps)
    assert printed_agrees(max_x, 1e9 * max(abs(x) for x in xs)) and printed_agrees(final_x, 1e9 * xs[-1])


# -- ssp -------------------------------------------------------------------------------------------------
def test_ssp_command(fmu_dir, tmp_path):
    for name in ("BallScrewPlant.fmu", "BallScrewController.fmu", "manifest.json"):
        shutil.copy(fmu_dir / name, tmp_path / name)
    run = ballscrew("ssp", "--out", str(tmp_path))
    assert run.returncode == 0 and run.stderr == "", run.stderr
    ssp = tmp_path / "BallScrewSystem.ssp"
    assert run.stdout == f"{ssp}\n"
    with zipfile.ZipFile(ssp) as z:
        names = set(z.namelist())
        assert z.read("resources/BallScrewPlant.fmu") == (fmu_dir / "BallScrewPlant.fmu").read_bytes()
    assert {"SystemStructure.ssd", "table1.ssd", "resources/BallScrewController.fmu"} <= names


# -- paper -----------------------------------------------------------------------------------------------
def test_paper_one_preset_coarse_step(fmu_dir, tmp_path):
    """One preset at 5 ms (about 15 s): exit 0, one verdict line per claim, each the report's verdict."""
    out = tmp_path / "paper"
    run = ballscrew("paper", "--preset", "dual-mode", "--step", "5e-3", "--out", str(out), *_fmus(fmu_dir))
    assert run.returncode == 0 and run.stderr == "", run.stderr
    lines = run.stdout.splitlines()
    verdicts = [re.match(r"dual-mode: claim (\d) (holds|does not hold): ", line) for line in lines[:4]]
    assert all(verdicts) and [v.group(1) for v in verdicts] == ["1", "2", "3", "4"], run.stdout
    assert re.fullmatch(rf"report: {re.escape(str(out / 'report.md'))} \(\d+ s\)", lines[4]) and len(lines) == 5
    report = (out / "report.md").read_text()
    assert "presets `dual-mode`, communication step 0.005 s" in report
    for v in verdicts:
        row = next(r for r in report.splitlines() if r.startswith(f"| {v.group(1)}. "))
        assert f"**{v.group(2)}**" in row, row
    assert (out / "fig4_dual-mode.png").stat().st_size > 10_000
    assert any((out / "csv" / "dual-mode").iterdir())
    assert not any("table1" in p.name for p in out.rglob("*"))  # only the preset asked for


# -- sweep, and run --scale ------------------------------------------------------------------------------
SHORT = ["--amplitude-nm", "400", "--stop-time", "0.05", "--step", "1e-3"]


def test_sweep_rows_equal_single_runs_with_scale(fmu_dir, tmp_path):
    """A small sweep (3 samples, 1 worker): its summary and each row's metrics against the CSV of
    ``ballscrew run --scale Kr=<the row's factor>`` with the same settings."""
    out = tmp_path / "s.csv"
    run = ballscrew("sweep", "--vary", "Kr=0.5:1.5", "--samples", "3", "--workers", "1", *SHORT,
                    "--out", str(out), *_fmus(fmu_dir))
    assert run.returncode == 0, run.stderr
    rows = read_columns(out, text=("controller", "error"))
    assert rows["controller"] == ["aff"] * 3 and rows["sample"] == [0, 1, 2] and rows["error"] == [""] * 3
    assert all(0.5 <= f <= 1.5 for f in rows["Kr"]) and len(set(rows["Kr"])) == 3
    m = re.search(r"^sweep: 3 runs \(0 failed\) of aff, preset dual-mode, 400 nm, varying Kr x0\.5\.\.1\.5\n"
                  r"  RMS tracking error: median (\S+) nm, max (\S+) nm\n", run.stdout)
    assert m, run.stdout
    assert printed_agrees(m.group(1), 1e9 * sorted(rows["rms_error"])[1])
    assert printed_agrees(m.group(2), 1e9 * max(rows["rms_error"]))
    for i, factor in enumerate(rows["Kr"]):
        csv_path = tmp_path / f"r{i}.csv"
        single = ballscrew("run", "--controller", "aff", "--scale", f"Kr={factor!r}", *SHORT, "--out", str(csv_path),
                           *_fmus(fmu_dir))
        assert single.returncode == 0, single.stderr
        breakaway = re.search(r"breakaway torque Kr\*\(1\+A\)\*theta0 = (\S+) N\.m", single.stdout).group(1)
        assert printed_agrees(breakaway, factor * PRESETS["dual-mode"].breakaway_torque)  # the scaled plant
        got = read_columns(csv_path)
        e = got["error"]
        assert rows["max_error"][i] == max(abs(v) for v in e)
        assert rows["rms_error"][i] == pytest.approx(math.sqrt(sum(v * v for v in e) / len(e)), rel=1e-13)
        assert rows["stick_fraction"][i] == sum(got["sticking"]) / len(e)
        assert [rows[f"w{j}"][i] for j in range(4)] == [got[f"w{j}"][-1] for j in range(4)]
    assert len({tuple(read_columns(tmp_path / f"r{i}.csv")["x"]) for i in range(3)}) == 3  # --scale took effect


# -- run --profile ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("profile", ["quintic", "sine", "rise-hold-return"])
def test_run_profile(fmu_dir, tmp_path, profile):
    out = tmp_path / "p.csv"
    run = ballscrew("run", "--profile", profile, "--time-scale", "0.5", "--amplitude-nm", "25", "--stop-time", "0.6",
                    "--step", "1e-3", "--out", str(out), *_fmus(fmu_dir))
    assert run.returncode == 0, run.stderr
    assert f"tracking 25 nm ({profile}), preset dual-mode" in run.stdout
    rows = read_columns(out)
    shape = make_profile(profile, 25e-9, 0.5)
    rise_return = make_profile("rise-return", 25e-9, 0.5)
    for t, x_ref in zip(rows["time"], rows["x_ref"], strict=True):  # lead*(x/lead): a few ulps of x
        assert abs(x_ref - shape.evaluate(t)[0]) <= 1e-12 * 25e-9, (t, x_ref)
    assert max(abs(x - rise_return.evaluate(t)[0]) for t, x in zip(rows["time"], rows["x_ref"], strict=True)) > 1e-9


# -- run --algorithm, and the printed summary against the CSV ---------------------------------------------
RUN = ["--controller", "aff", "--amplitude-nm", "400", "--stop-time", "1.5", "--step", "1e-3"]


@pytest.fixture(scope="module")
def runs(fmu_dir, tmp_path_factory):
    """``ballscrew run`` of PI+AFF at 400 nm (10 stick/slip switches by 1.5 s) with each algorithm."""
    folder = tmp_path_factory.mktemp("summary")
    out = {}
    for algorithm in ("gauss-seidel", "jacobi"):
        csv_path = folder / f"{algorithm}.csv"
        run = ballscrew("run", *RUN, "--algorithm", algorithm, "--out", str(csv_path), *_fmus(fmu_dir))
        out[algorithm] = (run, csv_path)
    return out


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_run_summary_equals_the_csv(runs, algorithm):
    run, csv_path = runs[algorithm]
    assert run.returncode == 0 and run.stderr == "", run.stderr
    m = re.fullmatch(
        rf"PI\+AFF tracking 400 nm \(rise-return\), preset dual-mode, {algorithm}, step 0\.001 s, 1500 steps\n"
        r"  breakaway torque Kr\*\(1\+A\)\*theta0 = 0\.0168 N\.m, breakaway travel lead\*theta0 = 100 nm\n"
        r"  RMS tracking error (\S+) nm \((\S+) % of amplitude\), max (\S+) nm\n"
        r"  time in stick (\S+) %, stick/slip switches (\d+)\n"
        r"  final w = \[(\S+), (\S+), (\S+), (\S+)\]\n"
        rf"  results: {re.escape(str(csv_path))}\n", run.stdout)
    assert m, run.stdout
    rms, rms_percent, peak, stick_percent, switches, *final_w = m.groups()
    rows = read_columns(csv_path)
    e, sticking = rows["error"], rows["sticking"]
    assert len(e) == 1501 and set(sticking) == {0.0, 1.0}
    rms_value = math.sqrt(sum(v * v for v in e) / len(e))
    assert printed_agrees(rms, 1e9 * rms_value) and printed_agrees(rms_percent, 100.0 * rms_value / 400e-9)
    assert printed_agrees(peak, 1e9 * max(abs(v) for v in e))
    assert printed_agrees(stick_percent, 100.0 * sum(sticking) / len(sticking))
    assert int(switches) == sum(a != b for a, b in zip(sticking, sticking[1:], strict=False)) > 0
    assert all(printed_agrees(w, rows[f"w{i}"][-1]) for i, w in enumerate(final_w))
    assert e == [r - x for r, x in zip(rows["x_ref"], rows["x"], strict=True)]  # the column the RMS is of: x_ref - x


def test_algorithm_changes_the_run(runs):
    """Jacobi lags the controller's feedthrough by one step, so its run differs from Gauss-Seidel's."""
    gs, jacobi = (read_columns(runs[a][1]) for a in ("gauss-seidel", "jacobi"))
    assert gs["time"] == jacobi["time"] and gs["x_ref"] == jacobi["x_ref"]  # the same scenario
    assert gs["x"] != jacobi["x"] and gs["torque"] != jacobi["torque"]
