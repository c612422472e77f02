"""Ctrl-C (SIGINT) and SIGTERM as requests, not exceptions: the commands that run for long stop at
their next look and keep what they computed.

A ``KeyboardInterrupt`` raised in the master loop lost every row computed; raised inside an FMU's
Python code (pythonfmu runs it in this interpreter, e.g. during ``fmi2Instantiate``) it became an
fmi2Fatal status or crashed the process (``ballscrew paper`` interrupted during an instantiation:
SIGSEGV, measured four times in a row). A SIGTERM killed the process outright, leaving its FMU
extractions in the temporary folder.
"""
from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager

INTERRUPTED = 128 + signal.SIGINT  # 130, the exit status a shell reports after Ctrl-C


class Interrupt(threading.Event):
    """Set by the first SIGINT or SIGTERM; ``status`` is the exit status for it (128 + the signal)."""

    signum: int = signal.SIGINT

    @property
    def status(self) -> int:
        return 128 + int(self.signum)


@contextmanager
def interrupt_flag() -> Iterator[Interrupt]:
    """While inside, SIGINT and SIGTERM set the yielded event instead of raising or killing; the caller
    looks at it at safe points (:func:`~.scenario.run_scenario`'s ``stop``, a progress callback). A
    signal ignored by the parent (``nohup``, a background job of a script) stays ignored."""
    event = Interrupt()

    def handler(signum, frame) -> None:
        if not event.is_set():
            event.signum = signum
        event.set()

    previous = {}
    for signum in (signal.SIGINT, signal.SIGTERM):
        if signal.getsignal(signum) is not signal.SIG_IGN:
            previous[signum] = signal.signal(signum, handler)
    try:
        yield event
    finally:
        for signum, old in previous.items():
            signal.signal(signum, old)
