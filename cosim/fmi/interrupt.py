"""Ctrl-C (SIGINT) and SIGTERM as requests, not exceptions: the commands that run for long stop at
their next look and keep what they computed; a second one ends the process at once.

A ``KeyboardInterrupt`` raised in the master loop lost every row computed; raised inside an FMU's
Python code (pythonfmu runs it in this interpreter, e.g. during ``fmi2Instantiate``) it became an
fmi2Fatal status or crashed the process (``ballscrew paper`` interrupted during an instantiation:
SIGSEGV, measured four times in a row). A SIGTERM killed the process outright, leaving its FMU
extractions in the temporary folder.

A run can block where nothing looks at the request: an ``--input`` FIFO without a writer, an FMU
whose ``fmi2DoStep`` does not return (Python's signal handlers run only when the main thread is back
in the interpreter). So the signals are also counted by a watcher thread, woken by the C-level
handler (``signal.set_wakeup_fd``): at the second SIGINT or SIGTERM it removes the temporary folders
registered with :mod:`..files.leftovers` (the FMU and SSP extractions of :func:`temporary_folder`,
the temporary file of an output being written) and ends the process with ``os._exit(128 + signal)``
(130 or 143), without writing anything (an output being written keeps its previous file).
"""
from __future__ import annotations

import os
import shutil
import signal
import tempfile
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from types import FrameType

from ..files import leftovers

INTERRUPTED = 128 + signal.SIGINT  # 130, the exit status a shell reports after Ctrl-C
_STOPPING = (signal.SIGINT, signal.SIGTERM)


def temporary_folder(prefix: str) -> Path:
    """A new folder in the temporary folder (``tempfile.mkdtemp``), removed by :func:`remove_folder`
    or, if the process is ended by a second signal, by the watcher before it exits
    (:mod:`..files.leftovers`)."""
    folder = Path(tempfile.mkdtemp(prefix=prefix))
    leftovers.register(folder)
    return folder


def remove_folder(folder: Path) -> None:
    """Remove ``folder`` (of :func:`temporary_folder`) and its contents; nothing if it is gone."""
    leftovers.unregister(folder)
    shutil.rmtree(folder, ignore_errors=True)


class Interrupt(threading.Event):
    """Set by the first SIGINT or SIGTERM; ``status`` is the exit status for it (128 + the signal)."""

    signum: int = signal.SIGINT

    @property
    def status(self) -> int:
        return 128 + int(self.signum)


@contextmanager
def interrupt_flag() -> Iterator[Interrupt]:
    """While inside, the first SIGINT or SIGTERM sets the yielded event instead of raising or killing;
    the caller looks at it at safe points (:func:`~.scenario.run_scenario`'s ``stop``, a progress
    callback). The second ends the process (module docstring). A signal ignored by the parent
    (``nohup``, a background job of a script) stays ignored. Main thread only (Python's rule for
    signal handlers)."""
    event = Interrupt()

    def handler(signum: int, frame: FrameType | None) -> None:
        if not event.is_set():
            event.signum = signum
        event.set()

    previous = {}
    for signum in _STOPPING:
        if signal.getsignal(signum) is not signal.SIG_IGN:
            previous[signum] = signal.signal(signum, handler)
    read_end, write_end = os.pipe()
    os.set_blocking(write_end, False)
    watcher = threading.Thread(target=_watch, args=(read_end,), name="second-signal", daemon=True)
    watcher.start()
    old_fd = signal.set_wakeup_fd(write_end, warn_on_full_buffer=False)
    try:
        yield event
    finally:
        signal.set_wakeup_fd(old_fd)
        for signum, old in previous.items():
            signal.signal(signum, old)
        os.close(write_end)  # the watcher reads the end of the pipe and returns
        watcher.join()
        os.close(read_end)


def _watch(read_end: int) -> None:
    """Count the SIGINTs and SIGTERMs written to the wakeup pipe; at the second, clean up and exit."""
    seen = 0
    while True:
        data = os.read(read_end, 64)
        if not data:
            return
        for signum in data:
            if signum in _STOPPING:
                seen += 1
                if seen >= 2:
                    _forced_exit(signum)


def _forced_exit(signum: int) -> None:
    """Remove the registered temporary folders and files and end the process with ``128 + signum``."""
    leftovers.remove_all()
    try:  # not sys.stderr: the main thread may hold its lock
        os.write(2, f"ballscrew: {signal.Signals(signum).name} again: stopped at once\n".encode())
    finally:
        os._exit(128 + signum)
