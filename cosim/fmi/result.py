"""What a run returns: the recorded rows, how the run ended (:class:`Failure`, the FMU that asked to
stop) and, in the controlled mode, its :class:`Summary`."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import FmiCallError


@dataclass(frozen=True)
class Failure:
    """Why a run ended early; ``str()`` is the message (the CSV note).

    The four optional fields are ``None`` for a failure that is no call's (a loop that did not
    converge, rows that outgrew the memory), else those of the :class:`~.errors.FmiCallError`.

    Parameters
    ----------
    message : str
        One line: what failed, where and when.
    time : float or None, optional
        The simulation time of the failed call [s].
    instance : str or None, optional
        The instance whose call failed.
    call : str or None, optional
        The FMI function, e.g. ``"fmi2DoStep"``.
    status : str or None, optional
        The name of its ``fmi2Status``, e.g. ``"error"``.
    """

    message: str
    time: float | None = None
    instance: str | None = None
    call: str | None = None
    status: str | None = None

    def __str__(self) -> str:
        return self.message


@dataclass
class Summary:
    """The controlled mode's steps and its estimate of the numerical error (:mod:`.controlled`).

    Parameters
    ----------
    steps : int, optional
        Accepted steps (an accepted step of ``H`` gives two recorded points, ``H/2`` apart).
    rejected_steps : int, optional
        Rejected steps (each retried from the saved FMU states with a smaller ``H``).
    error_estimate : dict[str, float], optional
        Per error-scaled output (``instance.variable``), the estimated time-weighted RMS deviation from
        the converged solution divided by its scale [1].
    """

    steps: int = 0
    rejected_steps: int = 0
    error_estimate: dict[str, float] = field(default_factory=dict)

    def as_dict(self) -> dict[str, object]:
        """The fields by name (the run's JSON summary), ``error_estimate`` a copy."""
        return {"steps": self.steps, "rejected_steps": self.rejected_steps, "error_estimate": dict(self.error_estimate)}


@dataclass
class Result:
    """What a run returns (:func:`~.simulate.run_system`, :meth:`~.master.Master.run`): a failed step
    is reported here, not raised, so the rows up to it are kept.

    Parameters
    ----------
    data : numpy.ndarray
        The recorded rows, a structured array: ``time`` [s] and one field per ``instance.variable``
        (Real ``f8``, Integer and Enumeration ``i4``, Boolean ``?``, String ``O``).
    steps : int
        The completed communication steps.
    failure : Failure or None, optional
        What ended the run early, ``None`` if nothing did.
    logs : dict[str, list[object]], optional
        The FMUs' log records by instance name (each with ``instance``, ``status``, ``category``,
        ``message``), kept after the instances are freed.
    stopped_by : str or None, optional
        The instance that asked to end the run (``fmi2Discard`` with ``fmi2Terminated``), else ``None``.
    summary : Summary or None, optional
        The controlled mode's steps and error estimate, ``None`` in the fixed mode.
    """

    data: np.ndarray
    steps: int
    failure: Failure | None = None
    logs: dict[str, list[object]] = field(default_factory=dict)
    stopped_by: str | None = None
    summary: Summary | None = None

    @property
    def error(self) -> str | None:
        """The failure's message (``None`` if the run did not fail)."""
        return None if self.failure is None else self.failure.message

    @property
    def completed(self) -> bool:
        """Whether the run ended without a failure (at the stop time, or stopped early on request)."""
        return self.failure is None


def failure_of(exc: FmiCallError) -> Failure:
    """A raised :class:`~.errors.FmiCallError` as the run's failure."""
    return Failure(str(exc), exc.time, exc.instance, exc.call, exc.status)
