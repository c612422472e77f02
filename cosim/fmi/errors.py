"""The errors of the FMI layer: one family, so that a caller catches ``CosimError`` for every refusal.

* :class:`ConfigError`: a bad argument or system description, found before anything runs;
* :class:`FmuError`: an FMU file, its archive or its model description;
* :class:`FmiCallError`: an FMI call that failed (the instance, the call, the status, the time).

Every message is one line naming the value and the limit, in the library's own terms (argument names,
never command-line options): :attr:`ConfigError.argument` names the argument, for a caller that
translates it (the command line names its option instead).
"""
from __future__ import annotations

#: The FMI 2.0 status names, by the value of ``fmi2Status`` (FMI 2.0 section 2.1.3).
STATUS_NAMES = ("ok", "warning", "discard", "error", "fatal", "pending")
#: ``fmi2Discard``: with ``fmi2Terminated`` true, the FMU asks to end the simulation (section 4.2.3).
DISCARD = 2


def status_name(status: int) -> str:
    """The name of the ``fmi2Status`` value ``status`` (the number itself if it is none)."""
    return STATUS_NAMES[status] if 0 <= status < len(STATUS_NAMES) else str(status)


class CosimError(Exception):
    """Any refusal or failure of the co-simulation (the base of the family)."""


class ConfigError(CosimError):
    """A bad argument or system description, refused before any FMU is instantiated (or, for a
    session's method, before anything is changed). ``argument`` names the argument at fault
    (e.g. ``"loop_iterations"``), ``None`` when the message names no single one."""

    def __init__(self, message: str, argument: str | None = None) -> None:
        super().__init__(message)
        self.argument = argument


class FmuError(CosimError):
    """A problem with an FMU file, its archive, its model description or one of its variables."""


class FmiCallError(CosimError):
    """An FMI call that failed: ``instance``, ``call`` (e.g. ``"fmi2DoStep"``), ``status`` (its name),
    ``time`` [s] (``None`` if not known); the message adds the FMU's last log message."""

    def __init__(self, message: str, instance: str, call: str, status: str, time: float | None) -> None:
        super().__init__(message)
        self.instance, self.call, self.status, self.time = instance, call, status, time
