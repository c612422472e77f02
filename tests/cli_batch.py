"""Running many ``ballscrew`` command lines in one child process under an address-space limit: the
hostile-input tests of the command line (a crash or a runaway is then a failed test, not a dead
session, and one interpreter start serves dozens of cases). Also for the tests that run one command in
a child: its memory limit, and a signal sent to it and delivered."""
from __future__ import annotations

import json
import resource
import subprocess
import sys
import textwrap
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MEMORY_LIMIT = 4 * 2**30  # [B] address space of the child (the machine has more: the limit is what binds)
TIMEOUT = 300  # [s] of the child (a batch takes seconds; unfixed runaways stepped for minutes)

_BATCH = textwrap.dedent("""
    import contextlib, io, json, os, sys, traceback
    from ballscrew_cosim.cosim.cli.main import main

    results = []
    for argv in json.load(sys.stdin):
        err, cwd = io.StringIO(), os.getcwd()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            try:
                code = main(argv)
            except SystemExit as exc:
                code = exc.code
            except BaseException:
                code = "traceback"
                traceback.print_exc(limit=3)
        results.append([code, err.getvalue()[-2000:], os.getcwd() == cwd])
        os.chdir(cwd)
    print(json.dumps(results))
""")


def limit_memory() -> None:
    """For ``preexec_fn``: the child's address space at most :data:`MEMORY_LIMIT`."""
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT, MEMORY_LIMIT))


def cli_batch(argvs: list[list[str]], env: dict | None = None) -> list[tuple[object, str, bool]]:
    """Each ``ballscrew`` command line of ``argvs`` in one child under :data:`MEMORY_LIMIT`: its exit
    code (``"traceback"`` for an uncaught exception), the end of its stderr and whether the working
    folder was unchanged after it."""
    child = subprocess.run([sys.executable, "-c", _BATCH], input=json.dumps(argvs), capture_output=True, text=True,
                           timeout=TIMEOUT, cwd=ROOT, env=env, preexec_fn=limit_memory)
    assert child.returncode == 0, child.stderr[-3000:]
    return json.loads(child.stdout)


def deliver(child: subprocess.Popen, signum: int, timeout: float = 30.0) -> None:
    """Send ``signum`` to ``child`` and return once the kernel has delivered it (no longer pending in
    ``/proc/PID/status``'s ``ShdPnd``), or the child has ended. Two signals sent before the child is
    scheduled merge into one (a standard signal is not queued): a test of what the second signal does
    saw one only (sent 10 ms apart, once in three runs of the hostile tests three at a time on two
    cores)."""
    child.send_signal(signum)
    status = Path(f"/proc/{child.pid}/status")
    deadline = time.monotonic() + timeout
    while True:
        try:
            lines = status.read_text().splitlines()
        except FileNotFoundError:  # ended and reaped
            return
        pending = int(next(line for line in lines if line.startswith("ShdPnd:")).split()[1], 16)
        if not pending >> (signum - 1) & 1:
            return
        assert time.monotonic() < deadline, f"signal {signum} still pending for {child.pid} after {timeout:g} s"
        time.sleep(0.001)
