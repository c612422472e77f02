"""The scripts of ``examples/``, each run as a user runs it (a subprocess in a fresh temporary folder,
a short stop time through ``EXAMPLE_STOP_TIME``, the session's FMUs through ``BALLSCREW_DIST``), and
checked for its result against an independent reference, not only for its exit status: the plant's
stick phase and breakaway instant against scipy's integration of the stick-mode equation, the PID
with ``Kd = 0`` against the project's PI, libcosim against this master, the sweep's rows against
single runs, the controlled mode's error estimate against the monolithic reference of
``reference_closed_loop.py``. Each leaves its temporary folder empty.
"""
from __future__ import annotations

import csv
import json
import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from ballscrew_cosim.model.params import preset
from ballscrew_cosim.model.system import ADAPTATION_RATES
from tests.reference_closed_loop import adaptation_gains, eq14_micro, simulate_closed_loop

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
TIMEOUT = 300  # [s] per script


def run_example(name: str, fmu_dir: Path, tmp_path: Path, env: dict, stop: float, *args: str,
                **extra: str) -> tuple[str, Path]:
    """Run ``examples/name`` in ``tmp_path``; return its standard output and its output folder."""
    out = tmp_path / "out"
    env = {**env, "BALLSCREW_DIST": str(fmu_dir), "EXAMPLE_STOP_TIME": repr(stop), "EXAMPLE_OUT": str(out),
           "MPLBACKEND": "Agg", **extra}
    run = subprocess.run([sys.executable, str(EXAMPLES / name), *args], cwd=tmp_path, env=env, capture_output=True,
                         text=True, timeout=TIMEOUT)
    assert run.returncode == 0, run.stderr[-3000:]
    assert not any(Path(env["TMPDIR"]).iterdir()), f"{name} left {list(Path(env['TMPDIR']).iterdir())}"
    return run.stdout, out


def columns(path: Path) -> dict[str, np.ndarray]:
    data = np.genfromtxt(path, delimiter=",", names=True, deletechars="")
    return {name: data[name] for name in data.dtype.names}


def is_png(path: Path) -> bool:
    return path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_plant_in_fmpy(fmu_dir, tmp_path, child_env):
    """Four torque segments of 0.25 s: 0.5x breakaway (stick), 1.5x (breakaway, then slip), 0 (stick
    again), -1.5x (slip backwards). The stick phase from rest is the linear system
    ``J*theta'' + (B+Br)*theta' + Kr*(1+A)*theta = u`` with ``p = theta``: integrated here with scipy
    (rtol 1e-12), it gives ``x`` at the end of the first segment (to 1e-9 relative) and the instant at
    which ``p`` reaches ``theta0`` in the second (the first row in slip, to within one 1e-4 s step)."""
    stdout, out = run_example("plant_in_fmpy.py", fmu_dir, tmp_path, child_env, 1.0)
    r = columns(out / "plant_in_fmpy.csv")
    assert is_png(out / "plant_in_fmpy.png")
    P = preset("dual-mode")
    K = P.Kr * (1 + P.A)
    breakaway = K * P.theta0

    def stick(t, y, u):
        return [y[1], (u - (P.B + P.Br) * y[1] - K * y[0]) / P.J]

    first = solve_ivp(stick, (0.0, 0.25), [0.0, 0.0], args=(0.5 * breakaway,), method="Radau", rtol=1e-12,
                      atol=1e-20)
    t, x, sticking, omega = r["time"], r["x"], r["sticking"].astype(bool), r["omega"]
    end_of_first = np.searchsorted(t, 0.25)
    assert t[end_of_first] == pytest.approx(0.25, abs=1e-12)
    assert sticking[: end_of_first + 1].all()
    assert x[end_of_first] == pytest.approx(P.lead * first.y[0, -1], rel=1e-9)

    def reaches_theta0(t, y, u):
        return y[0] - P.theta0
    reaches_theta0.terminal = True
    second = solve_ivp(stick, (0.25, 0.5), first.y[:, -1], args=(1.5 * breakaway,), method="Radau", rtol=1e-12,
                       atol=1e-20, events=reaches_theta0)
    t_break = second.t_events[0][0]
    first_slip = t[np.argmax(~sticking)]
    assert t_break <= first_slip <= t_break + 1e-4 + 1e-12
    second_end = np.searchsorted(t, 0.5) - 1
    assert not sticking[second_end] and omega[second_end] > 0
    third_end = np.searchsorted(t, 0.75) - 1
    assert sticking[third_end]  # the nut has come to rest and sticks
    assert not sticking[-1] and omega[-1] < 0
    switches = int(np.count_nonzero(np.diff(sticking.astype(int))))
    assert switches == 3
    assert f"in stick {100 * sticking.mean():.1f} % of the time, {switches} switches" in stdout


def _rms_printed(stdout: str, who: str) -> float:
    return float(re.search(rf"^{re.escape(who)}.*RMS tracking error (\S+) nm$", stdout, re.M).group(1))


def test_own_controller_without_derivative_is_the_projects_pi(fmu_dir, tmp_path, child_env):
    """``--kp 125 --ki 20 --kd 0`` is the project's PI (Kc = 125, tau = 1/20): the same nut position at
    every step to 1e-12 of its largest value (the same arithmetic in another order)."""
    stdout, out = run_example("own_controller.py", fmu_dir, tmp_path, child_env, 0.3, "--kp", "125", "--ki", "20",
                              "--kd", "0")
    r = columns(out / "own_controller.csv")
    scale = np.max(np.abs(r["x_pi"]))
    assert scale > 20e-9  # the nut has moved most of the 50 nm
    assert np.max(np.abs(r["x_pid"] - r["x_pi"])) <= 1e-12 * scale
    assert _rms_printed(stdout, "PID") == _rms_printed(stdout, "project's PI")
    assert (out / "PID.fmu").is_file()


def test_own_controller_pid_tracks_better(fmu_dir, tmp_path, child_env):
    """The file's PID gains: the printed RMS errors are those of the CSV, and the PID's is smaller."""
    stdout, out = run_example("own_controller.py", fmu_dir, tmp_path, child_env, 0.3)
    r = columns(out / "own_controller.csv")
    rms = {name: math.sqrt(float(np.mean((r["x_ref"] - r[name]) ** 2))) for name in ("x_pid", "x_pi")}
    assert _rms_printed(stdout, "PID") == pytest.approx(1e9 * rms["x_pid"], abs=5e-5)
    assert _rms_printed(stdout, "project's PI") == pytest.approx(1e9 * rms["x_pi"], abs=5e-5)
    assert rms["x_pid"] < 0.5 * rms["x_pi"]


def test_ssp_in_libcosim_and_in_the_master(fmu_dir, tmp_path, child_env):
    """The same archive in libcosim and in the master (Jacobi): the same nut position at every step to
    1e-10 of its largest value (measured 6e-13 over 0.3 s, 6.1e-12 over 4 s)."""
    stdout, out = run_example("ssp_in_libcosim.py", fmu_dir, tmp_path, child_env, 0.2)
    r = columns(out / "ssp_in_libcosim.csv")
    assert len(r["time"]) == 2000 and r["time"][-1] == pytest.approx(0.2, abs=1e-12)
    scale = np.max(np.abs(r["x_master"]))
    assert scale > 50e-9
    deviation = np.max(np.abs(r["x_master"] - r["x_libcosim"]))
    assert deviation <= 1e-10 * scale
    assert f"largest |x_master - x_libcosim| = {deviation:.3g} m" in stdout


def test_sweep_on_a_dask_cluster_it_starts(fmu_dir, tmp_path, child_env):
    """Two samples x two controllers on the example's own scheduler and workers: every row complete
    and in range, the plot written, one row equal to a single ``ballscrew run --scale`` run, and the
    temporary folder empty afterwards (the cluster's scratch files included)."""
    stop = 0.1
    stdout, out = run_example("sweep_on_dask.py", fmu_dir, tmp_path, child_env, stop, EXAMPLE_SAMPLES="2")
    with open(out / "sweep.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [(r["controller"], r["sample"]) for r in rows] == [("pi", "0"), ("pi", "1"), ("aff", "0"), ("aff", "1")]
    assert all(r["error"] == "" for r in rows), [r["error"] for r in rows]
    assert all(0.7 <= float(r[name]) <= 1.3 for r in rows for name in ("Kr", "theta0"))
    assert is_png(out / "sweep.png")
    row = rows[2]
    single = tmp_path / "single.csv"
    run = subprocess.run([sys.executable, "-m", "ballscrew_cosim.cosim", "run", "--controller", "aff",
                          "--scale", f"Kr={row['Kr']}", "--scale", f"theta0={row['theta0']}", "--stop-time",
                          repr(stop), "--plant", str(fmu_dir / "BallScrewPlant.fmu"), "--controller-fmu",
                          str(fmu_dir / "BallScrewController.fmu"), "--out", str(single)],
                         env=child_env, capture_output=True, text=True, timeout=TIMEOUT)
    assert run.returncode == 0, run.stderr
    with open(single, newline="") as f:
        lines = [line for line in f if not line.startswith("#")]
    header, *values = list(csv.reader(lines))
    error = np.array([float(v[[h.split(" [")[0] for h in header].index("error")]) for v in values])
    assert float(row["rms_error"]) == pytest.approx(math.sqrt(float(np.mean(error ** 2))), rel=1e-13)
    assert re.search(r"^aff: 2 samples, RMS tracking error median \S+ nm", stdout, re.M)


def test_accuracy_study_estimates_its_error(fmu_dir, tmp_path, child_env):
    """0.6 s of the default scenario (three slips): for each tolerance the summary's estimate of the
    RMS deviation of ``plant.x`` / amplitude is within 3x of the deviation from the monolithic
    reference (the accuracy-controlled mode's target; measured 1.17x at 1e-2 and 1.04x at 1e-3)."""
    stop, amplitude = 0.6, 400e-9
    stdout, out = run_example("accuracy_study.py", fmu_dir, tmp_path, child_env, stop)
    summaries = json.loads((out / "accuracy_study.json").read_text())
    assert sorted(summaries) == ["0.001", "0.01"]
    d = preset("dual-mode").as_dict()
    for tolerance, summary in summaries.items():
        r = columns(out / f"accuracy_tol{tolerance}.csv")
        t = r["time"]
        assert summary["steps"] == len(t) // 2 and t[-1] == pytest.approx(stop, abs=1e-12)
        ref = simulate_closed_loop(d, "aff", 125.0, 0.05, adaptation_gains(d, amplitude, ADAPTATION_RATES["dual-mode"]),
                                   1.0, eq14_micro(d), amplitude, 1.0, 0.02, t, rtol=1e-10)
        dev2 = ((r["plant.x"] - d["lead"] * ref["theta"]) / amplitude) ** 2
        deviation = math.sqrt(float(np.sum(0.5 * np.diff(t) * (dev2[1:] + dev2[:-1]))) / (t[-1] - t[0]))
        estimate = summary["error_estimate"]["plant.x"]
        print(f"\n  TOL {tolerance}: deviation {deviation:.3e}, estimate {estimate:.3e} ({estimate / deviation:.2f}x)")
        assert deviation / 3.0 <= estimate <= 3.0 * deviation
        assert f"controlled, TOL {float(tolerance):g}" in stdout


def test_every_example_has_a_test():
    """Each script of ``examples/`` is run by a test of this module (its file name in the test's
    source), or is a module that such a script loads by name (``pid_controller.py``, which
    ``own_controller.py`` builds into an FMU): a new example without a test fails here."""
    import inspect

    tests = {name: inspect.getsource(f) for name, f in globals().items()
             if name.startswith("test_") and callable(f) and name != "test_every_example_has_a_test"}
    scripts = sorted(p.name for p in EXAMPLES.glob("*.py"))
    assert len(scripts) >= 6
    run = {s for s in scripts if any(f'"{s}"' in source for source in tests.values())}
    loaded = {s for s in scripts for r in run if f'"{s}"' in (EXAMPLES / r).read_text()}
    untested = [s for s in scripts if s not in run | loaded]
    assert not untested, f"examples without a test in tests/test_examples.py: {untested}"
