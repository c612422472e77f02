"""What a run returns: the recorded rows, how the run ended (:class:`Failure`, the FMU that asked to
stop) and, in the controlled mode, its :class:`Summary`."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import FmiCallError


@dataclass(frozen=True)
class Failure:
    """Why a run ended early: ``message`` (one line), and for a failed FMI call its ``time`` [s],
    ``instance``, ``call`` and ``status`` name (``None`` for a failure that is no call's, e.g. a loop
    that did not converge or rows that outgrew the memory). ``str()`` is the message (the CSV note)."""

    message: str
    time: float | None = None
    instance: str | None = None
    call: str | None = None
    status: str | None = None

    def __str__(self) -> str:
        return self.message


@dataclass
class Summary:
    """The controlled mode's accepted and rejected steps (an accepted step of ``H`` gives two recorded
    points), and per error-scaled output the estimated RMS deviation from the converged solution
    divided by its scale [1]."""

    steps: int = 0
    rejected_steps: int = 0
    error_estimate: dict[str, float] = field(default_factory=dict)

    def as_dict(self) -> dict[str, object]:
        return {"steps": self.steps, "rejected_steps": self.rejected_steps, "error_estimate": dict(self.error_estimate)}


@dataclass
class Result:
    """The recorded values (a structured array: ``time`` and one field per ``instance.variable``), the
    completed steps, the ``failure`` that ended the run early (``None``), the FMUs' logs, the FMU that
    asked to end the run (``stopped_by``) and the controlled mode's ``summary`` (``None`` in the fixed
    mode)."""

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
        return self.failure is None


def failure_of(exc: FmiCallError) -> Failure:
    """A raised :class:`~.errors.FmiCallError` as the run's failure."""
    return Failure(str(exc), exc.time, exc.instance, exc.call, exc.status)
