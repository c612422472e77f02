"""Hostile and careless use of the command line (issue 11, items 6-10 and 12): bad output paths are
refused before any simulation, Ctrl-C keeps what was computed, concurrent runs do not corrupt a file,
a run too long for the memory is refused up front, a stuck sweep worker does not hang the sweep.

Every command runs as a subprocess with a timeout (the failures were tracebacks after minutes of
work, or hangs), the long ones with an address-space limit.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from ballscrew_cosim.cosim.files import csv_text, paths
from ballscrew_cosim.cosim.fmi import memory
from ballscrew_cosim.cosim.loop import scenario
from ballscrew_cosim.cosim.loop.scenario import check_memory, read_csv, write_csv
from ballscrew_cosim.cosim.studies.sweep import LOST, read_rows
from tests.cli_batch import ROOT, deliver, limit_memory

#: A run that takes minutes (1e7 steps): a command refused "before any simulation" must exit long
#: before it could have done it.
LONG = ["--stop-time", "1000"]


def ballscrew(*args, timeout=60, **kwargs):
    return subprocess.run([sys.executable, "-m", "ballscrew_cosim.cosim", *args], capture_output=True, text=True,
                          timeout=timeout, cwd=ROOT, **kwargs)


def start(*args, **kwargs) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "ballscrew_cosim.cosim", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=ROOT, preexec_fn=limit_memory, **kwargs)


def _fmus(fmu_dir):
    return ["--plant", str(fmu_dir / "BallScrewPlant.fmu"),
            "--controller-fmu", str(fmu_dir / "BallScrewController.fmu")]


def one_line(run, *needles):
    """Exit status 2, one line on stderr containing every needle, no traceback."""
    lines = run.stderr.strip().splitlines()
    assert run.returncode == 2 and len(lines) == 1, run.stderr
    for needle in needles:
        assert needle in lines[0], lines[0]


# -- 6. bad output paths: refused before any simulation -----------------------------------------------
@pytest.fixture
def a_file(tmp_path):
    path = tmp_path / "file"
    path.write_text("not a folder")
    return path


@pytest.mark.parametrize("make_out,needles", [
    (lambda tmp, f: "/proc/x.csv", ["--out '/proc/x.csv': cannot write in /proc"]),
    (lambda tmp, f: str(f / "x.csv"), ["is a file, so the folder", "cannot be created"]),
    (lambda tmp, f: str(tmp), ["the extension must be .csv"]),
    (lambda tmp, f: str(tmp / "d.csv"), ["is a folder, not a file"]),
    (lambda tmp, f: "", ["argument --out: '' is not a file or folder name"]),
    (lambda tmp, f: str(tmp / "x.parquet"), ["the extension must be .csv"]),  # it wrote CSV text
])
def test_run_bad_out_refused_before_the_run(fmu_dir, tmp_path, a_file, make_out, needles):
    (tmp_path / "d.csv").mkdir()
    t0 = time.monotonic()
    run = ballscrew("run", *LONG, "--out", make_out(tmp_path, a_file), *_fmus(fmu_dir))
    one_line(run, *needles)
    assert time.monotonic() - t0 < 30


def test_run_out_equal_to_an_input_or_the_plot(fmu_dir, tmp_path):
    """``--out`` equal to ``--plant`` overwrote the FMU; ``--out x.png --plot x.png`` lost the CSV."""
    plant = tmp_path / "plant.csv"  # the plant FMU under a name the --out check would accept
    plant.write_bytes((fmu_dir / "BallScrewPlant.fmu").read_bytes())
    before = plant.read_bytes()
    run = ballscrew("run", *LONG, "--out", str(plant), "--plant", str(plant),
                    "--controller-fmu", str(fmu_dir / "BallScrewController.fmu"))
    one_line(run, "is also an input or another output", "writing it would destroy it")
    assert plant.read_bytes() == before
    run = ballscrew("run", *LONG, "--out", str(tmp_path / "x.png"), "--plot", str(tmp_path / "x.png"),
                    *_fmus(fmu_dir))
    one_line(run, "--out", "the extension must be .csv")
    run = ballscrew("run", *LONG, "--out", str(tmp_path / "x.csv"), "--plot", str(tmp_path / "x.csv"), *_fmus(fmu_dir))
    one_line(run, "--plot", "the extension must be .png")
    assert not any(tmp_path.glob("x.*"))


def test_run_plot_path_is_written_as_given(fmu_dir, tmp_path):
    """``--plot DIR`` wrote ``DIR.png`` and reported ``DIR``: a folder or a name without .png is refused."""
    (tmp_path / "fig.png").mkdir()
    run = ballscrew("run", *LONG, "--plot", str(tmp_path / "fig.png"), "--out", str(tmp_path / "x.csv"),
                    *_fmus(fmu_dir))
    one_line(run, "--plot", "is a folder, not a file")
    run = ballscrew("run", *LONG, "--plot", str(tmp_path / "fig"), "--out", str(tmp_path / "x.csv"), *_fmus(fmu_dir))
    one_line(run, "--plot", "the extension must be .png")
    run = ballscrew("run", "--stop-time", "0.01", "--plot", str(tmp_path / "p.png"), "--out", str(tmp_path / "x.csv"),
                    *_fmus(fmu_dir))
    assert run.returncode == 0, run.stderr
    assert f"plot: {tmp_path / 'p.png'}" in run.stdout
    assert (tmp_path / "p.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fig.png", "p.png", "x.csv"]  # no temporary left


@pytest.mark.parametrize("command,needles", [
    (lambda tmp, f: ["paper", "--out", str(f)], ["--out", "is a file, not a folder"]),
    (lambda tmp, f: ["sweep", "--vary", "Kr=0.9:1.1", "--out", "/proc/s.csv"], ["cannot write in /proc"]),
    (lambda tmp, f: ["build", "--out", str(f)], ["--out", "is a file, not a folder"]),
    (lambda tmp, f: ["bench", "--out", str(f)], ["--out", "is a file, not a folder"]),
    (lambda tmp, f: ["sweep", "--vary", "Kr=0.9:1.1", "--out", str(tmp / "s.csv"), "--plot", str(f / "s.png")],
     ["--plot", "is a file, so the folder"]),
])
def test_other_commands_refuse_bad_outputs_first(fmu_dir, tmp_path, a_file, command, needles):
    args = command(tmp_path, a_file)
    run = ballscrew(*args, *(_fmus(fmu_dir) if args[0] in ("paper", "sweep") else []))
    one_line(run, *needles)
    assert a_file.read_text() == "not a folder"


# -- 7. Ctrl-C -----------------------------------------------------------------------------------------
def _wait_for(predicate, seconds: float, what: str) -> None:
    deadline = time.monotonic() + seconds
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.05)


def test_sigint_mid_run_writes_the_rows_so_far(fmu_dir, tmp_path, child_env):
    out = tmp_path / "r.csv"
    child = start("run", "--stop-time", "100", "--out", str(out), *_fmus(fmu_dir), env=child_env)
    time.sleep(6.0)  # imports and loading take ~2 s; the run takes ~15 s
    assert child.poll() is None, child.communicate()
    child.send_signal(signal.SIGINT)
    _, stderr = child.communicate(timeout=60)
    assert child.returncode == 130, stderr
    assert "Traceback" not in stderr and "interrupted at t = " in stderr
    last = out.read_text().splitlines()[-1]
    assert last.startswith("# run interrupted at t = ")
    rows = read_csv(out)
    t = float(last.split("t = ")[1].split()[0])
    assert 0.0 < t < 100.0 and rows["time"][-1] == pytest.approx(t, rel=1e-9)  # the marker has 9 digits
    assert len(rows) == round(t / 1e-4) + 1 and np.all(np.diff(rows["time"]) > 0)
    assert not any(Path(child_env["TMPDIR"]).iterdir())


def test_sigint_during_the_write_keeps_the_whole_file(fmu_dir, tmp_path):
    """The interrupt used to truncate the CSV without a marker; it now waits for the complete write."""
    out = tmp_path / "r.csv"
    child = start("run", "--stop-time", "30", "--out", str(out), *_fmus(fmu_dir))
    _wait_for(lambda: any(tmp_path.glob(".r.csv.*")) or child.poll() is not None, 120, "the CSV write to start")
    child.send_signal(signal.SIGINT)
    _, stderr = child.communicate(timeout=60)
    assert child.returncode == 130, stderr
    assert "interrupted after the run had finished: every row written" in stderr
    rows = read_csv(out)
    assert len(rows) == 300_001 and rows["time"][-1] == 30.0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.csv"]


def test_a_second_signal_during_the_write_leaves_no_temporary_file(fmu_dir, tmp_path, child_env):
    """Two SIGINTs while the CSV is written: the second ends the process at once (exit 130), and the
    temporary file beside the output goes with it (it was left behind: no ``finally`` runs at a forced
    exit); no partial ``r.csv`` either (there was no previous file)."""
    out = tmp_path / "r.csv"
    child = start("run", "--stop-time", "30", "--out", str(out), *_fmus(fmu_dir), env=child_env)
    _wait_for(lambda: any(tmp_path.glob(".r.csv.*")) or child.poll() is not None, 120, "the CSV write to start")
    deliver(child, signal.SIGINT)
    child.send_signal(signal.SIGINT)
    _, stderr = child.communicate(timeout=60)
    assert child.returncode == 130, stderr
    assert "SIGINT again: stopped at once" in stderr, stderr  # the write of 300,001 rows takes about 1 s
    assert list(tmp_path.iterdir()) == [tmp_path / "child_tmp"]
    assert not any(Path(child_env["TMPDIR"]).iterdir())


def test_ctrl_c_on_a_sweep_writes_the_finished_samples(fmu_dir, tmp_path, child_env):
    """Ctrl-C on a terminal signals the whole process group (client and workers); nothing is left in
    the temporary folder."""
    out = tmp_path / "s.csv"
    child = start("sweep", "--vary", "Kr=0.7:1.3", "--samples", "400", "--stop-time", "1", "--workers", "2",
                  "--out", str(out), *_fmus(fmu_dir), start_new_session=True, env=child_env)
    time.sleep(15.0)  # cluster start ~5 s; ~0.3 s per sample and worker
    assert child.poll() is None, child.communicate()
    os.killpg(child.pid, signal.SIGINT)
    _, stderr = child.communicate(timeout=120)
    assert child.returncode == 130, stderr
    assert "sweep interrupted:" in stderr and "of 400 samples finished" in stderr, stderr
    rows = read_rows(out)
    assert 0 < len(rows) < 400
    assert [r["sample"] for r in rows] == sorted(r["sample"] for r in rows)
    assert all(r["error"] == "" for r in rows), [r["error"] for r in rows if r["error"]][:3]
    assert not any(Path(child_env["TMPDIR"]).iterdir())


# -- 8. concurrent runs, atomic writes -----------------------------------------------------------------
def test_two_runs_writing_one_file(fmu_dir, tmp_path):
    out = tmp_path / "same.csv"
    runs = [start("run", "--stop-time", "20", "--out", str(out), *_fmus(fmu_dir)) for _ in range(2)]
    for child in runs:
        _, stderr = child.communicate(timeout=300)
        assert child.returncode == 0, stderr
    rows = read_csv(out)  # parses: no malformed row
    assert len(rows) == 200_001 and rows["time"][-1] == 20.0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["same.csv"]


def test_a_failed_write_leaves_the_old_file(tmp_path, monkeypatch):
    out = tmp_path / "r.csv"
    out.write_text("previous results\n")
    rows = np.zeros(5, dtype=[(name, "f8") for name, _ in scenario.COLUMNS])

    def interrupted_write(f, *args, **kwargs):
        f.write(b"1,2,3")
        raise KeyboardInterrupt

    monkeypatch.setattr(csv_text, "write", interrupted_write)
    with pytest.raises(KeyboardInterrupt):
        write_csv(rows, out)
    assert out.read_text() == "previous results\n"
    assert [p.name for p in tmp_path.iterdir()] == ["r.csv"]
    monkeypatch.undo()
    write_csv(rows, out, "note")
    assert len(read_csv(out)) == 5 and out.read_text().endswith("# note\n")
    assert oct(out.stat().st_mode & 0o777) == oct(0o666 & ~_umask())  # a normal file, not mkstemp's 0600


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def test_check_file_refusals(tmp_path):
    (tmp_path / "f").write_text("")
    with pytest.raises(ValueError, match="is a file, so the folder"):
        paths.check_file(tmp_path / "f" / "a" / "b.csv", "--out")
    paths.check_file(tmp_path / "new" / "deeper" / "x.csv", "--out")  # folders that can be created
    assert not (tmp_path / "new").exists()  # the check creates nothing
    with pytest.raises(ValueError, match="is also an input"):
        paths.check_file(tmp_path / "f", "--out", [tmp_path / "." / "f"])


# -- 9. memory ---------------------------------------------------------------------------------------
def test_run_too_long_for_the_memory_is_refused_up_front(fmu_dir, tmp_path):
    """``--stop-time 1e6`` ended in numpy's ArrayMemoryError; 2e4 reserved 20.7 GB at once."""
    t0 = time.monotonic()
    child = start("run", "--stop-time", "1e6", "--out", str(tmp_path / "x.csv"), *_fmus(fmu_dir))
    _, stderr = child.communicate(timeout=60)
    assert child.returncode == 2 and len(stderr.strip().splitlines()) == 1, stderr
    assert "--stop-time 1e+06 with --step 0.0001: 10000000001 recorded rows need" in stderr
    assert "GB of memory, more than the limit of" in stderr and "% of the available memory" in stderr
    assert time.monotonic() - t0 < 30 and not (tmp_path / "x.csv").exists()
    run = ballscrew("sweep", "--vary", "Kr=0.9:1.1", "--stop-time", "1e6", "--workers", "2",
                    "--out", str(tmp_path / "s.csv"), *_fmus(fmu_dir))
    one_line(run, "recorded rows need", "(2 processes)")


def test_check_memory_limit(monkeypatch):
    """The rows may take half the memory left once the CSV writer's working memory is set aside (as the
    command line does)."""
    monkeypatch.setattr(memory, "free_memory", lambda: int(1e9) + csv_text.WRITE_BYTES)
    with memory.set_aside(csv_text.WRITE_BYTES):
        check_memory(int(0.5e9 / scenario.BYTES_PER_ROW), "small")
        with pytest.raises(ValueError, match=r"big: 2000000 recorded rows need 0.64 GB .* limit of 0.5 GB"):
            check_memory(2_000_000, "big")
    monkeypatch.undo()
    assert 0 < scenario.available_memory() < 2**50


# -- 10. a stuck sweep worker ------------------------------------------------------------------------
STUCK_WORKER = """
    import faulthandler, math, os, signal, time
    import psutil
    faulthandler.dump_traceback_later(200, exit=True)  # a hang shows where, before the test's 240 s
    from distributed import Client
    from ballscrew_cosim.cosim.loop.scenario import Scenario
    from ballscrew_cosim.cosim.studies.sweep import METRICS, RESULT_TIMEOUT, Range, local_cluster, run_sweep

    TIMED_OUT = ("no result within the sample timeout of 8 s (worker stuck or too slow); its worker gets no "
                 "more samples")
    NOT_SENT = (f"no result: the sample finished, but its worker did not send the row within {RESULT_TIMEOUT:g} s "
                "(worker stuck); it gets no more samples")

    cluster = local_cluster(2)
    client = Client(cluster)
    # the worker processes, found without the scheduler connecting to them (client.run would)
    workers = [p.pid for p in psutil.Process().children(recursive=True) if "spawn_main" in " ".join(p.cmdline())]
    assert len(workers) == 2, workers
    victim = sorted(workers)[1]
    finished = []

    def progress(n):
        finished.append(n)
        if len(finished) == STOP_AFTER:
            os.kill(victim, signal.SIGSTOP)

    if STOP_AFTER == 0:  # stopped before the scheduler ever connected to it: the registration of the
        os.kill(victim, signal.SIGSTOP)  # sweep's FMUs waited on it for ever (REGISTER_TIMEOUT now)
    t0 = time.monotonic()
    rows = run_sweep(Scenario(stop_time=0.3, step=2e-4), ["aff"], [Range("Kr", 0.7, 1.3)], 12, 0,
                     {"plant": PLANT, "controller": CONTROLLER}, client=client, progress=progress,
                     sample_timeout=8.0)
    elapsed = time.monotonic() - t0
    os.kill(victim, signal.SIGCONT)
    failed = [r for r in rows if r["error"]]
    assert len(rows) == 12 and [r["sample"] for r in rows] == list(range(12)), rows
    assert 1 <= len(failed) <= 2, [r["error"] for r in rows]
    for r in failed:  # the sample in flight on the stopped worker, and one it finished but had not sent
        assert r["error"] in (TIMED_OUT, NOT_SENT), r["error"]
        assert all(math.isnan(r[m]) for m in METRICS)
    assert all(not math.isnan(r["rms_error"]) for r in rows if not r["error"])
    assert elapsed < 90, elapsed
    client.close()
    cluster.close()
    print("ok", len(failed), round(elapsed, 1))
"""


@pytest.mark.parametrize("stop_after", [0, 2], ids=["before the sweep", "after two samples"])
def test_a_stopped_worker_does_not_hang_the_sweep(fmu_dir, child_env, stop_after):
    script = (f"PLANT = {str(fmu_dir / 'BallScrewPlant.fmu')!r}\n"
              f"CONTROLLER = {str(fmu_dir / 'BallScrewController.fmu')!r}\nSTOP_AFTER = {stop_after}\n")
    run = subprocess.run([sys.executable, "-c", script + textwrap.dedent(STUCK_WORKER)], capture_output=True,
                         text=True, timeout=240, cwd=ROOT, env=child_env, preexec_fn=limit_memory)
    assert run.returncode == 0 and run.stdout.startswith("ok"), run.stdout + run.stderr[-3000:]
    assert not os.listdir(child_env["TMPDIR"])  # the stopped worker, killed at the close, left its extractions


#: A sweep on a cluster of ``dask scheduler`` and ``dask worker`` processes whose scheduler is killed
#: when the first sample has finished.
LOST_SCHEDULER = """
    import faulthandler, json, math, os, pathlib, subprocess, sys, tempfile, time
    faulthandler.dump_traceback_later(150, exit=True)
    from ballscrew_cosim.cosim.cli import main as cli
    from ballscrew_cosim.cosim.studies import sweep

    scratch = tempfile.mkdtemp()
    env = {**os.environ, "DASK_TEMPORARY_DIRECTORY": scratch}
    address_file = os.path.join(scratch, "scheduler.json")
    start = lambda *args: subprocess.Popen([sys.executable, "-m", *args], env=env, stdout=subprocess.DEVNULL,
                                           stderr=subprocess.DEVNULL)
    scheduler = start("distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                      "--scheduler-file", address_file)
    while not os.path.exists(address_file):
        time.sleep(0.1)
    time.sleep(0.2)
    address = json.load(open(address_file))["address"]
    worker = start("distributed.cli.dask_worker", address, "--nthreads", "1", "--no-dashboard")
    run_sweep = sweep.run_sweep

    def killing_at_the_first_row(*args, progress, **kwargs):
        def advance(n):
            progress(n)
            scheduler.kill()
        return run_sweep(*args, progress=advance, **kwargs)

    sweep.run_sweep = killing_at_the_first_row
    out = os.path.join(scratch, "sweep.csv")
    status = cli.main(["sweep", "--scheduler", address, "--vary", "Kr=0.7:1.3", "--samples", "8", "--stop-time",
                       "0.5", "--step", "2e-4", "--sample-timeout", "30", "--plant", PLANT, "--controller-fmu",
                       CONTROLLER, "--out", out])
    assert status == 0, status
    rows = sweep.read_rows(pathlib.Path(out))
    assert [r["sample"] for r in rows] == list(range(8)), rows
    good = [r for r in rows if not r["error"]]
    lost = [r for r in rows if r["error"]]
    assert good and lost and all(r["error"] == sweep.LOST for r in lost), [r["error"] for r in rows]
    assert all(not math.isnan(r["rms_error"]) for r in good) and all(math.isnan(r["rms_error"]) for r in lost)
    print("ok", len(good), len(lost))
    worker.kill()
    worker.wait()
    scheduler.wait()
"""


def test_a_scheduler_lost_mid_sweep_keeps_the_finished_rows(fmu_dir, child_env):
    """It ended in a ``FuturesCancelledError`` traceback, the finished rows not written; then its samples
    were "not run" (1 run in 12: the client's cached list of workers, empty) or a "worker failure" (the
    row's fetch failed), and the client's close logged a ``CancelledError`` traceback."""
    script = (f"PLANT = {str(fmu_dir / 'BallScrewPlant.fmu')!r}\n"
              f"CONTROLLER = {str(fmu_dir / 'BallScrewController.fmu')!r}\n")
    run = subprocess.run([sys.executable, "-c", script + textwrap.dedent(LOST_SCHEDULER)], capture_output=True,
                         text=True, timeout=180, cwd=ROOT, env=child_env)
    assert run.returncode == 0 and run.stdout.startswith("sweep: 8 runs ("), run.stdout + run.stderr[-3000:]
    lost = int(run.stdout.split("(")[1].split()[0])
    assert f"  failed: {lost} x {LOST}\n" in run.stdout and "ok " in run.stdout, run.stdout
    assert "Traceback" not in run.stderr, run.stderr[-3000:]


def test_sweep_summary_counts_the_failures_by_reason_each_on_one_line(capsys):
    """A reason is one line of at most 200 characters (an FMU's message may span lines or be 60 KB
    long); past the three most frequent, the others are counted."""
    from ballscrew_cosim.cosim.cli.sweep import REASON_CHARACTERS, print_failures

    errors = ["b"] * 3 + ["a\nsecond line"] * 4 + ["x" * 60000] * 2 + ["c", "d", "d"]
    print_failures(errors, Path("s.csv"))
    assert capsys.readouterr().out.splitlines() == [
        "  failed: 4 x a second line", "  failed: 3 x b", f"  failed: 2 x {'x' * REASON_CHARACTERS}...",
        "  failed: 3 more for 2 other reasons (the column 'error' of s.csv)"]


# -- 12. one-line errors ------------------------------------------------------------------------------
def test_sweep_plot_only_on_a_run_csv_or_a_missing_file(fmu_dir, tmp_path):
    run_csv = tmp_path / "run.csv"
    write_csv(np.zeros(3, dtype=[(name, "f8") for name, _ in scenario.COLUMNS]), run_csv)
    run = ballscrew("sweep", "--plot-only", "--out", str(run_csv))
    one_line(run, f"--plot-only: {run_csv}: not a sweep result (no column 'controller', 'sample', 'rms_error', "
                  "'error'")  # it said "error: error"
    run = ballscrew("sweep", "--plot-only", "--out", str(tmp_path / "none.csv"))
    one_line(run, str(tmp_path / "none.csv"), "No such file")


@pytest.mark.parametrize("args,needle", [
    (["sweep", "--vary", "Kr=0.9:1.1", "--seed", "-1"], "argument --seed: '-1' must be an integer >= 0"),
    (["sweep", "--vary", "Kr=0.9:1.1", "--seed", "1.5"], "argument --seed: '1.5' is not an integer"),
    (["run", "--amplitude-nm", "1e-300"], "argument --amplitude-nm: '1e-300' must be a finite number with "
                                          "|value| >= 0.001 nm"),
    (["sweep", "--vary", "Kr=0.9:1.1", "--amplitude-nm=-1e-4"], "argument --amplitude-nm: '-1e-4' must be"),
    (["sweep", "--vary", "Kr=0.9:1.1", "--sample-timeout", "0"], "argument --sample-timeout: '0' must be a finite"),
])
def test_option_values_named(fmu_dir, tmp_path, args, needle):
    run = ballscrew(*args, "--out", str(tmp_path / ("x.csv")), *_fmus(fmu_dir))
    one_line(run, needle)


def test_negative_amplitude_still_runs(fmu_dir, tmp_path):
    run = ballscrew("run", "--amplitude-nm", "-25", "--stop-time", "0.01", "--out", str(tmp_path / "x.csv"),
                    *_fmus(fmu_dir))
    assert run.returncode == 0, run.stderr


def test_unreachable_scheduler_one_line_quickly(fmu_dir, tmp_path):
    """It waited 30 s and ended in an OSError traceback."""
    t0 = time.monotonic()
    run = ballscrew("sweep", "--vary", "Kr=0.9:1.1", "--scheduler", "tcp://127.0.0.1:9", "--out",
                    str(tmp_path / "s.csv"), *_fmus(fmu_dir))
    one_line(run, "--scheduler 'tcp://127.0.0.1:9': no Dask scheduler answered within 5 s")
    assert time.monotonic() - t0 < 25
    run = ballscrew("sweep", "--vary", "Kr=0.9:1.1", "--scheduler", "nonsense", "--out", str(tmp_path / "s.csv"),
                    *_fmus(fmu_dir))
    one_line(run, "--scheduler 'nonsense': not a scheduler address (missing port number")
    assert not (tmp_path / "s.csv").exists()
    for scheme in ("tls", "ucx"):  # distributed's connectors raised a TypeError (a traceback, exit 1)
        run = ballscrew("sweep", "--vary", "Kr=0.9:1.1", "--scheduler", f"{scheme}://127.0.0.1:9", "--out",
                        str(tmp_path / "s.csv"), *_fmus(fmu_dir))
        one_line(run, f"--scheduler '{scheme}://127.0.0.1:9': this client cannot connect by that scheme (")
        assert not (tmp_path / "s.csv").exists()


#: ``ballscrew sweep`` whose local cluster, if it were started, ends the child at once (a sweep that is
#: not refused up front would start 100,000 worker processes).
SWEEP_WITHOUT_CLUSTER = (
    "import sys\n"
    "from ballscrew_cosim.cosim.cli import main as cli\nfrom ballscrew_cosim.cosim.studies import sweep\n"
    "def no_cluster(*args, **kwargs):\n"
    "    raise SystemExit('a local cluster was started')\n"
    "sweep.local_cluster = no_cluster\n"
    "sys.exit(cli.main(sys.argv[1:]))\n")


@pytest.mark.parametrize("args,needles", [
    (["--method", "grid", "--samples", "100000", "--vary", "Kr=1:2", "--vary", "B=1:2"],
     ["--samples 100000 --method grid with 2 --vary and 1 controller(s): 10000000000 runs are more than the limit of",
      "% of the available memory, at 4096 B a run of the result table)"]),
    (["--samples", "100000000", "--vary", "Kr=1:2", "--controller", "pi,aff"],
     ["--samples 100000000 --method random with 1 --vary and 2 controller(s): 200000000 runs are more than"]),
    (["--workers", "100000", "--stop-time", "0.01", "--vary", "Kr=1:2"],
     ["--workers 100000: 100000 local worker processes are more than the limit of", "at 160 MiB a worker)"]),
], ids=["grid", "random", "workers"])
def test_sweep_too_large_refused_before_building_it(fmu_dir, tmp_path, args, needles):
    """The grid built a list of 1e10 points (MemoryError, exit 1); a huge random sweep or ``--workers
    100000`` went on until the memory ran out."""
    t0 = time.monotonic()
    run = subprocess.run([sys.executable, "-c", SWEEP_WITHOUT_CLUSTER, "sweep", *args, "--out", str(tmp_path / "s.csv"),
                          *_fmus(fmu_dir)], capture_output=True, text=True, timeout=120, cwd=ROOT,
                         preexec_fn=limit_memory)
    one_line(run, *needles)
    assert time.monotonic() - t0 < 30 and not (tmp_path / "s.csv").exists()


def test_sweep_plot_only_on_a_cell_of_the_wrong_type(tmp_path):
    """``rms_error=abc`` with the right columns went on to a TypeError traceback in the plot (exit 1)."""
    path = tmp_path / "s.csv"
    path.write_text("controller,sample,Kr,rms_error,max_error,error\naff,0,1.0,1e-9,2e-9,\naff,1,1.1,abc,2e-9,\n")
    run = ballscrew("sweep", "--plot-only", "--out", str(path))
    one_line(run, f"--plot-only: {path}: row 2, column 'rms_error': 'abc' is not a number")
    assert not path.with_suffix(".png").exists()


@pytest.mark.parametrize("delay", [1.5, 4.0])
def test_sigint_during_paper_exits_130_without_a_crash(fmu_dir, tmp_path, child_env, delay):
    """Ctrl-C during ``ballscrew paper`` used to land inside ``fmi2Instantiate`` (the FMU's Python code)
    and kill the process with SIGSEGV, leaving its extractions behind; it now stops at the next safe
    point, exit 130, one line, the temporary folder empty."""
    child = start("paper", "--preset", "table1", "--step", "1e-4", "--out", str(tmp_path / "paper"),
                  *_fmus(fmu_dir), env=child_env)
    time.sleep(delay)
    assert child.poll() is None, child.communicate()
    child.send_signal(signal.SIGINT)
    _, stderr = child.communicate(timeout=120)
    assert child.returncode == 130, stderr[-2000:]
    assert "Traceback" not in stderr and "ballscrew: paper interrupted after" in stderr, stderr[-2000:]
    assert not any(Path(child_env["TMPDIR"]).iterdir())


@pytest.mark.parametrize("args, needle", [
    (["--set", "controller.mode=0"], "controller.mode is set by --controller; use that option"),
    (["--set", "mode=0"], "controller.mode is set by --controller; use that option"),
    (["--set", "controller.trajectory=2"], "controller.trajectory is set by --profile"),
    (["--set", "controller.amplitude=0"], "controller.amplitude is set by --amplitude-nm"),
    (["--set", "controller.time_scale=2"], "controller.time_scale is set by --time-scale"),
    (["--set", "Kc=100", "--set", "controller.Kc=200"], "controller.Kc is set twice"),
    (["--scale", "Kr=0.5", "--scale", "Kr=2"], "Kr is scaled twice"),
    (["--scale", "Kr=0.5", "--set", "plant.Kr=100"], "--scale Kr and --set plant.Kr both change Kr: give one"),
])
def test_conflicting_run_options_refused(fmu_dir, tmp_path, args, needle):
    """Each of these ran something other than what the summary reported (or silently took the last
    of two values)."""
    run = ballscrew("run", *args, "--stop-time", "0.01", "--out", str(tmp_path / "r.csv"), *_fmus(fmu_dir))
    assert run.returncode == 2 and len(run.stderr.strip().splitlines()) == 1 and needle in run.stderr, run.stderr
    assert not (tmp_path / "r.csv").exists()


@pytest.mark.parametrize("args, needle", [
    (["--controller", "pi,pi"], "a controller is named twice"),
    (["--vary", "Kr=0.5:1", "--vary", "Kr=1:2"], "a parameter is varied twice"),
])
def test_conflicting_sweep_options_refused(fmu_dir, tmp_path, args, needle):
    argv = args if "--vary" in args else [*args, "--vary", "Kr=0.9:1.1"]
    run = ballscrew("sweep", *argv, "--samples", "2", "--out", str(tmp_path / "s.csv"), *_fmus(fmu_dir))
    assert run.returncode == 2 and len(run.stderr.strip().splitlines()) == 1 and needle in run.stderr, run.stderr


def test_summary_breakaway_follows_set(fmu_dir, tmp_path):
    """``--set plant.theta0`` changes the breakaway torque and travel the summary prints."""
    run = ballscrew("run", "--set", "plant.theta0=5e-5", "--stop-time", "0.01", "--out", str(tmp_path / "r.csv"),
                    *_fmus(fmu_dir))
    assert run.returncode == 0, run.stderr
    assert ("breakaway torque Kr*(1+A)*theta0 = 0.0084 N.m, breakaway travel lead*theta0 = 50 nm"
            in run.stdout), run.stdout


def test_sigterm_mid_run_keeps_the_rows_and_the_temporary_folder_clean(fmu_dir, tmp_path, child_env):
    """SIGTERM used to kill the run outright (no CSV, its FMU extractions left in the temporary
    folder); it is now handled like Ctrl-C, with exit status 143 (128 + SIGTERM)."""
    out = tmp_path / "r.csv"
    child = start("run", "--stop-time", "100", "--out", str(out), *_fmus(fmu_dir), env=child_env)
    time.sleep(6.0)
    assert child.poll() is None, child.communicate()
    child.send_signal(signal.SIGTERM)
    _, stderr = child.communicate(timeout=60)
    assert child.returncode == 143, stderr
    assert out.read_text().splitlines()[-1].startswith("# run interrupted at t = ")
    assert not any(Path(child_env["TMPDIR"]).iterdir())
