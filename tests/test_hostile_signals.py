"""Hostile input, third round (issue 21 item 2): a second Ctrl-C or SIGTERM ends a blocked run.

The first SIGINT or SIGTERM only asks the run to stop at its next look (:mod:`.interrupt`); a run
blocked where nothing looks (an ``--input`` FIFO without a writer; an FMU whose ``fmi2DoStep`` does
not return) swallowed every further signal, and only SIGKILL ended it, leaving its ``bscosim_fmu_*``
extraction in the temporary folder. Each case runs ``ballscrew simulate`` in a child process (its own
``TMPDIR``), signals it twice once it is blocked, and must see it end within :data:`PROMPT` seconds
with 128 + the signal, having removed its extraction.

The blocking FMU is built here from the conformance framework (``tests/conformance``): ``Hang``, an
Integrator whose step to a time beyond 0.5 s waits in ``pause()`` for ever (in C: Python's signal
handlers never run while it waits).
"""
from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

from tests.cli_batch import ROOT, deliver, limit_memory
from tests.conformance import build

PROMPT = 10.0  # [s] from the second signal to the end of the process (it takes well under 1 s)
SETTLE = 2.0  # [s] after the extraction appears: the run reaches its blocking call well within it

_HANG = r"""
#define _POSIX_C_SOURCE 200809L
#include <unistd.h>
#include "framework.h"

void model_start(Instance *inst) { R(y) = R(x0); }

void model_outputs(Instance *inst) { (void)inst; }

StepResult model_step(Instance *inst, fmi2Real t_end) {
    if (t_end > 0.5) for (;;) pause();
    R(y) += (t_end - inst->d.time) * R(u);
    return STEP_OK;
}
"""


@pytest.fixture(scope="module")
def hang_fmu(tmp_path_factory, conformance_fmus) -> Path:
    """``Hang.fmu``: built from a copy of the framework with the model above (the Integrator's XML)."""
    folder = tmp_path_factory.mktemp("hang_source")
    for name in ("framework.c", "framework.h"):
        shutil.copy(build.FOLDER / name, folder / name)
    (folder / "Hang").mkdir()
    xml = (build.FOLDER / "Integrator" / "modelDescription.xml").read_text()
    (folder / "Hang" / "modelDescription.xml").write_text(xml.replace('"Integrator"', '"Hang"'))
    (folder / "Hang" / "model.c").write_text(_HANG)
    original, build.FOLDER = build.FOLDER, folder
    try:
        return build.build_fmu("Hang", tmp_path_factory.mktemp("hang"))
    finally:
        build.FOLDER = original


@contextmanager
def _extracted(argv: list[str], env: dict) -> Iterator[subprocess.Popen]:
    """``ballscrew *argv`` started, yielded once it has extracted its FMU and had :data:`SETTLE` seconds
    more (killed at the end if it is still running)."""
    folder = Path(env["TMPDIR"])
    child = subprocess.Popen([sys.executable, "-m", "ballscrew_cosim.cosim", *argv], cwd=ROOT, env=env,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=limit_memory)
    try:
        deadline = time.monotonic() + 120
        while not any(p.name.startswith("bscosim_fmu_") for p in folder.iterdir()):
            assert child.poll() is None, child.communicate()
            assert time.monotonic() < deadline, "the run never extracted its FMU"
            time.sleep(0.05)
        time.sleep(SETTLE)
        assert child.poll() is None, child.communicate()
        yield child
    finally:
        if child.poll() is None:
            child.kill()
            child.communicate()


def _blocked_twice(argv: list[str], env: dict, signals: tuple[int, int]) -> tuple[int, str]:
    """``ballscrew *argv`` started, signalled twice once blocked; its exit status and stderr."""
    with _extracted(argv, env) as child:
        deliver(child, signals[0])
        time.sleep(0.5)
        assert child.poll() is None, "the first signal must only ask the run to stop"
        child.send_signal(signals[1])
        sent = time.monotonic()
        _, stderr = child.communicate(timeout=PROMPT)
        assert time.monotonic() - sent < PROMPT
        return child.returncode, stderr


@pytest.mark.parametrize("signals,status", [((signal.SIGINT, signal.SIGINT), 130),
                                            ((signal.SIGTERM, signal.SIGTERM), 143),
                                            ((signal.SIGINT, signal.SIGTERM), 143)])
def test_second_signal_ends_a_step_that_does_not_return(hang_fmu, child_env, tmp_path, signals, status):
    out = tmp_path / "out.csv"
    code, stderr = _blocked_twice(["simulate", "--fmu", f"h={hang_fmu}", "--stop-time", "3", "--step", "1",
                                   "--out", str(out)], child_env, signals)
    assert code == status, stderr
    assert stderr.endswith(f"ballscrew: {signal.Signals(signals[1]).name} again: stopped at once\n"), stderr
    assert not out.exists()
    assert list(Path(child_env["TMPDIR"]).iterdir()) == []


def test_second_signal_ends_a_run_waiting_for_its_input_fifo(conformance_fmus, child_env, tmp_path):
    fifo = tmp_path / "input.csv"
    os.mkfifo(fifo)  # no writer: opening it blocks
    out = tmp_path / "out.csv"
    code, stderr = _blocked_twice(["simulate", "--fmu", f"i={conformance_fmus['Integrator']}", "--input", str(fifo),
                                   "--out", str(out)], child_env, (signal.SIGINT, signal.SIGINT))
    assert code == 130, stderr
    assert not out.exists()
    assert list(Path(child_env["TMPDIR"]).iterdir()) == []


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_stops_the_plant_command_with_its_summary(fmu_dir, child_env, signum):
    """``ballscrew plant`` on a long run: one signal stops it at its next look with the summary of the
    steps so far and 128 + the signal, its extraction removed (a SIGTERM ended it at once, silent, the
    extraction left in the temporary folder)."""
    folder = Path(child_env["TMPDIR"])
    argv = ["plant", "--fmu", str(fmu_dir / "BallScrewPlant.fmu"), "--stop-time", "100", "--step", "1e-5"]
    with _extracted(argv, child_env) as child:  # stepping: 1e7 steps, minutes
        child.send_signal(signum)
        stdout, stderr = child.communicate(timeout=PROMPT)
    assert child.returncode == 128 + signum, stderr
    assert "plant run interrupted at t = " in stderr and "Traceback" not in stderr, stderr
    steps = int(stdout.split(" steps of 1e-05 s")[0].rsplit(", ", 1)[1])
    assert 0 < steps < 10_000_000 and steps % 2000 == 0, stdout
    assert f"interrupted at t = {steps * 1e-5:.9g} s" in stderr, stderr
    assert "stick/slip switches:" in stdout
    assert list(folder.iterdir()) == []
