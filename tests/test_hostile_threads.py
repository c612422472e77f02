"""Hostile input, third round (issue 21 item 1): ``simulate_system`` called from many threads at once
(C test FMUs, and the closed loop with either pair of the project's FMUs).

fmpy changes the process's working folder while it loads a binary; without a lock around what fmpy
does to the process, 6 threads left the process in a deleted extraction folder (``os.getcwd()``
raising, every relative path broken) within a few rounds. The calls run in a child process with a
timeout and an address-space limit (a race that corrupts the heap is then a failed test, not a dead
session); the reference is the same system run once in the child before the threads start, and every
threaded run must give the same rows, bit for bit (a run is deterministic).
"""
from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from tests.cli_batch import ROOT, limit_memory

THREADS = 6

_SCRIPT = textwrap.dedent("""
    import json, os, sys, threading
    import numpy as np
    from ballscrew_cosim.cosim.fmi.simulate import simulate_system

    fmus, connections, rounds, threads, relative = json.loads(sys.argv[1])
    options = dict(stop_time=0.02, step=1e-3)
    reference = simulate_system(fmus, connections, **options)
    failures = []
    cwd = os.getcwd()

    def work():
        for _ in range(rounds):
            try:
                rows = simulate_system(fmus, connections, **options)
                if rows.tobytes() != reference.tobytes():
                    failures.append("rows differ from the serial run")
            except Exception as exc:
                failures.append(repr(exc)[:300])
            if not os.path.isfile(relative):  # a relative path, resolved against the working folder
                failures.append(f"{relative} is not found from {os.getcwd()}")

    pool = [threading.Thread(target=work) for _ in range(threads)]
    for t in pool:
        t.start()
    for t in pool:
        t.join()
    print(json.dumps({"failures": failures[:5], "count": len(failures), "cwd": os.getcwd() == cwd,
                      "rows": len(reference)}))
""")


def _threads(fmus: dict[str, str], connections: list, rounds: int, env: dict) -> dict:
    relative = "pyproject.toml"  # in the child's working folder, ROOT
    argv = [sys.executable, "-c", _SCRIPT, json.dumps([fmus, connections, rounds, THREADS, relative])]
    child = subprocess.run(argv, capture_output=True, text=True, timeout=600, env=env, cwd=ROOT,
                           preexec_fn=limit_memory)
    assert child.returncode == 0, child.stderr[-3000:]
    return json.loads(child.stdout)


def test_threads_on_c_fmus(conformance_fmus, child_env):
    """6 threads x 40 rounds of a Gain -> Integrator system (the C conformance FMUs)."""
    fmus = {"g": str(conformance_fmus["Gain"]), "i": str(conformance_fmus["Integrator"])}
    out = _threads(fmus, [["g.y", "i.u"]], 40, child_env)
    assert out == {"failures": [], "count": 0, "cwd": True, "rows": 21}, out
    assert list(Path(child_env["TMPDIR"]).iterdir()) == []


@pytest.mark.parametrize("kind", ["python", "native"])
def test_threads_on_this_projects_fmus(request, kind, child_env):
    """6 threads x 8 rounds of the closed loop, with the pythonfmu pair (every FMU in the one
    interpreter) and with the native pair (C FMUs, the GIL released in their calls)."""
    prefix = "" if kind == "python" else "native_"
    fmus = {"plant": str(request.getfixturevalue(f"{prefix}plant_fmu")),
            "controller": str(request.getfixturevalue(f"{prefix}controller_fmu"))}
    connections = [["plant.theta", "controller.theta"], ["controller.torque", "plant.torque"]]
    out = _threads(fmus, connections, 8, child_env)
    assert out == {"failures": [], "count": 0, "cwd": True, "rows": 21}, out
    assert list(Path(child_env["TMPDIR"]).iterdir()) == []
