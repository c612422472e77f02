"""A parameter sweep on an existing Dask cluster: the example starts one on this machine
(``dask scheduler`` and ``dask worker`` processes on 127.0.0.1), runs ``ballscrew sweep --scheduler``
on it, plots the result, and tears the cluster down.

On real machines: start ``dask scheduler`` on one, ``dask worker tcp://HOST:8786 --nthreads 1`` on
each worker machine (the same Python and project version), and give ``--scheduler tcp://HOST:8786``.

Run from the project folder after ``make fmu``::

    .venv/bin/python examples/sweep_on_dask.py

Environment (all optional): ``BALLSCREW_DIST`` (default ``dist``), ``EXAMPLE_STOP_TIME`` [s]
(default 4), ``EXAMPLE_SAMPLES`` (default 16), ``EXAMPLE_OUT`` (default ``results/examples``).
"""
import csv
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

dist = Path(os.environ.get("BALLSCREW_DIST", "dist"))
stop = os.environ.get("EXAMPLE_STOP_TIME", "4")
samples = os.environ.get("EXAMPLE_SAMPLES", "16")
out = Path(os.environ.get("EXAMPLE_OUT", "results/examples"))
out.mkdir(parents=True, exist_ok=True)
python = sys.executable  # the scheduler, the workers and the sweep run in this Python


with tempfile.TemporaryDirectory(prefix="dask_example_") as scratch:  # removed at the end, with Dask's files
    env = {**os.environ, "DASK_TEMPORARY_DIRECTORY": scratch}  # where the scheduler and workers keep theirs

    def start(*args):
        """A Dask process of this Python, its output kept out of ours."""
        return subprocess.Popen([python, "-m", *args], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)

    address_file = Path(scratch) / "scheduler.json"
    scheduler = start("distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                      "--scheduler-file", str(address_file))
    worker = None
    try:
        deadline = time.monotonic() + 60
        while not address_file.exists():  # the scheduler writes its address once it listens
            if time.monotonic() > deadline or scheduler.poll() is not None:
                sys.exit("the Dask scheduler did not start")
            time.sleep(0.1)
        time.sleep(0.2)  # let the file be written whole
        address = json.loads(address_file.read_text())["address"]
        # Two worker processes of one thread each: every pythonfmu call holds the GIL.
        worker = start("distributed.cli.dask_worker", address, "--nworkers", "2", "--nthreads", "1",
                       "--no-dashboard")

        # The sweep: Kr and theta0 of the plant between 70 % and 130 % of the preset, PI against PI+AFF.
        # (The sweep waits for the workers to connect.)
        subprocess.run([python, "-m", "ballscrew_cosim.cosim", "sweep", "--scheduler", address,
                        "--preset", "dual-mode", "--controller", "pi,aff", "--vary", "Kr=0.7:1.3",
                        "--vary", "theta0=0.7:1.3", "--samples", samples, "--seed", "1", "--stop-time", stop,
                        "--plant", str(dist / "BallScrewPlant.fmu"),
                        "--controller-fmu", str(dist / "BallScrewController.fmu"),
                        "--out", str(out / "sweep.csv"), "--plot", str(out / "sweep.png")], env=env, check=True)
    finally:  # tear the cluster down whatever happened: the workers first, then the scheduler
        for process in (worker, scheduler):
            if process is not None:
                process.terminate()
                try:
                    process.wait(timeout=30)
                except subprocess.TimeoutExpired:
                    process.kill()
                    process.wait()

# The result: one row per controller and sample, the metrics in SI units (rms_error in m).
with open(out / "sweep.csv", newline="") as f:
    rows = list(csv.DictReader(f))
for controller in ("pi", "aff"):
    rms = [float(r["rms_error"]) for r in rows if r["controller"] == controller]
    print(f"{controller}: {len(rms)} samples, RMS tracking error median {1e9 * statistics.median(rms):.3g} nm, "
          f"max {1e9 * max(rms):.3g} nm")
