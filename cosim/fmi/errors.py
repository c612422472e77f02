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
    """Any refusal or failure of the co-simulation (the base of the family): catch it for every one.

    Raised as such for a run that ended early outside an FMI call (a loop that did not converge,
    rows that outgrew the memory) by :func:`~.simulate.simulate_system`; the refusals before a run
    are its subclasses."""


class ConfigError(CosimError):
    """A bad argument or system description, refused before any FMU is instantiated (or, for a
    session's method, before anything is changed); ``argument`` is kept as the attribute of its name.

    Parameters
    ----------
    message : str
        One line naming the value and the limit, in the library's terms (argument names).
    argument : str or None, optional
        The argument at fault (e.g. ``"loop_iterations"``), ``None`` when the message names no single
        one: a caller that translates it (the command line names its option instead) reads it here.
    """

    def __init__(self, message: str, argument: str | None = None) -> None:
        super().__init__(message)
        self.argument = argument


class FmuError(CosimError):
    """A problem with an FMU file, its archive, its model description or one of its variables (or with
    an SSP archive): one line naming the file, or the archive's entry, and what is wrong."""


class FmiCallError(CosimError):
    """An FMI call that failed; the message adds the FMU's last log message.

    The arguments but ``message`` are kept as the attributes of their names, for a caller that
    reports or recovers (as :class:`~.result.Failure` does).

    Parameters
    ----------
    message : str
        One line: the instance, the call, its status and the time, and the FMU's last log message.
    instance : str
        The name of the instance whose call failed.
    call : str
        The FMI function, e.g. ``"fmi2DoStep"``.
    status : str
        The name of its ``fmi2Status`` (``"error"``, ``"fatal"``, ``"discard"``, ...).
    time : float or None
        The simulation time of the call [s], ``None`` if not known.
    """

    def __init__(self, message: str, instance: str, call: str, status: str, time: float | None) -> None:
        super().__init__(message)
        self.instance, self.call, self.status, self.time = instance, call, status, time
