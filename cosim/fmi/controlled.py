"""Accuracy-controlled stepping of a :class:`.session.Session` (issue 13): variable communication steps
chosen by an error estimate, with rollback of every FMU from a rejected step.

The coupling error of a zero-order-hold co-simulation is first order in the step ``h``: each step's
*local* error (the outputs' deviation after one step from exact, continuous coupling over it) is
``C*h**2``. Per step of size ``H`` from ``t``:

1. every FMU's state is taken (``fmi2GetFMUstate``; a rejected step is retried from the same states);
2. *trial*: the FMUs up to the last one holding an error-scaled output (in the stepping order; the
   later ones cannot change those outputs within the step) take one step ``H``, their scaled outputs
   ``y1`` are read and those FMUs are set back (``fmi2SetFMUstate``) with the master's output buffers;
3. *step doubling*: every FMU takes two steps ``H/2`` (the master's ``algorithm``), giving ``y2``. For
   a first-order method ``y2 - y1`` is the local error of ``y2`` (Richardson); the error per unit time
   ``r = max_i |y2_i - y1_i| / (scale_i*H)`` (a first-order method's global error grows like the
   integral of its local error per unit time: *error per unit step*);
4. accepted if ``r <= tolerance/horizon`` (or ``H`` is the minimum step): both points ``t + H/2`` and
   ``t + H`` are recorded rows; else every FMU is set back to the states of 1. Either way the next
   ``H`` is ``H*clamp(SAFETY*(tolerance/(horizon*r))**(1/p), SHRINK, GROW)`` (``p`` the order of
   the error per unit step: 1, or 2 with ``extrapolate``), within ``[min_step, max_step]``, the last
   step landing on the stop time.

``horizon`` [s] is the time over which local errors are taken to add up in the deviation (1 s by
default). The local criterion misses what matters in stick (the time of the next breakaway), so two
rules bound the step besides it:

*Refinement* (``refine``): while a named Boolean output is false at the start of a step, the step
is at most its cap (by default ``max_step/SLIP_RATIO``). ``ballscrew run`` names ``plant.sticking``
(:mod:`..loop.controlled_loop`): the slip phases are the closed loop's fast phase.

*Unchecked steps*: after a checked step (1.-4.) whose error per unit time was at most ``MARGIN`` of
the allowed one, up to ``UNCHECKED`` steps at the same limit (``max_step`` or the slip cap, unchanged)
are taken as two half steps without states, trial or test (nothing can be rejected); a change of the
limit or a larger error ends that.

``extrapolate``: the fed-back Real inputs hold the source's output extrapolated to the middle of the
step instead of its value at the start (:class:`.stepping.Hold`): second order in stick. It models the
continuous-time loop, not a controller sampled at ``1/h`` (the fixed mode).

The estimate of the RMS deviation from the converged solution is *Richardson between two whole
solutions*: a *companion*, a second session of the same FMUs, takes one step ``H`` for every accepted
pair of half steps of the run, on its own trajectory (never set to the run's states, never rolled
back). With a first-order error ``e(h) = c*h`` the companion's deviation is twice the run's, so
``y_run - y_companion`` estimates the run's deviation; ``error_estimate[i]`` is the time-weighted RMS
of ``(y_run_i - y_companion_i)/scale_i`` at the ends of the accepted steps. With an error of order
``p`` it is ``2**p - 1`` times the deviation: exact at first order, 3x too large at second order.

Settings that doubles cannot carry out are refused before any FMU is instantiated: a ``min_step`` whose
half is not above the run's time resolution (:func:`.grid.resolution`: the half steps would not
advance time), a ``tolerance`` below :data:`MIN_TOLERANCE`.
"""
from __future__ import annotations

import math
import numbers
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

from .errors import ConfigError, FmiCallError
from .grid import resolution
from .ports import BOOLEAN, Port
from .recording import RowsFull
from .result import Failure, Result, Summary, failure_of
from .session import Session
from .stepping import CallFailed, Hold, Read
from .system import System

#: Step-size controller: safety factor and the limits of one change of the step (standard values,
#: Hairer-Norsett-Wanner I, II.4).
SAFETY, SHRINK, GROW = 0.9, 0.2, 2.0
#: Defaults when ``min_step``/``max_step`` are not given: ``initial/MIN_RATIO`` and ``initial*MAX_RATIO``.
MIN_RATIO, MAX_RATIO = 4096.0, 1.0
#: The default cap of a refinement: while its Boolean output is false the step is at most
#: ``max_step/SLIP_RATIO``.
SLIP_RATIO = 8.0
#: [s] of work between two calls of ``progress`` and ``stop`` (as :data:`.master.CHUNK` in ``Master.run``).
POLL = 0.02
#: Steps taken unchecked after a checked step whose error per unit time was at most ``MARGIN`` of the
#: allowed one, while the step stays at its limit (module docstring).
UNCHECKED, MARGIN = 8, 1.0 / 16.0
#: Rows the recording arrays hold at first (doubled whenever full).
ROWS = 4096
#: The smallest tolerance [1]: about 4500 times the double's epsilon, below which the FMUs' own
#: rounding is as large as the error to control.
MIN_TOLERANCE = 1e-12
#: What a controlled run whose rows outgrow the memory may change.
REMEDY = "raise min_step or the tolerance, or shorten the stop time"


def _positive(value: object) -> bool:
    return not isinstance(value, bool) and isinstance(value, (int, float)) and math.isfinite(value) and value > 0.0


@dataclass(frozen=True)
class StepControl:
    """Options of the controlled mode (module docstring: what each one does to the steps).

    Parameters
    ----------
    tolerance : float
        The allowed scaled error over ``horizon`` [1] (a step is accepted if its error per unit time
        is at most ``tolerance/horizon``), from :data:`MIN_TOLERANCE` (1e-12) to below 1.
    scales : Mapping[str, float]
        ``{"inst.var": scale}`` of the error-scaled Real outputs, at least one, each scale finite and
        > 0 in the output's unit.
    initial : float
        The first step [s], finite, > 0 and from ``min_step`` to ``max_step``.
    min_step : float or None, optional
        The smallest step [s] (``None``: ``initial/MIN_RATIO``, 1/4096 of it); a step there is
        accepted whatever its error.
    max_step : float or None, optional
        The largest step [s] (``None``: ``initial*MAX_RATIO``, the initial step).
    horizon : float, optional
        The time [s] over which local errors are taken to accumulate, finite and > 0.
    extrapolate : bool, optional
        Whether the fed-back Real inputs are extrapolated to the middle of each step (second order
        in stick) instead of held.
    refine : Mapping[str, float | None], optional
        ``{"inst.var": cap}``: while that recorded Boolean output is false the step is at most the cap
        [s], at least ``min_step`` (``None``: ``max_step/SLIP_RATIO``).

    Raises
    ------
    ConfigError
        For a value out of range (one line, ``argument`` the argument named: ``step`` for ``initial``,
        ``error_scales`` for ``scales``).
    """

    tolerance: float
    scales: Mapping[str, float]
    initial: float
    min_step: float | None = None
    max_step: float | None = None
    horizon: float = 1.0
    extrapolate: bool = True
    refine: Mapping[str, float | None] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if _positive(self.initial):
            if self.min_step is None:
                object.__setattr__(self, "min_step", self.initial / MIN_RATIO)
            if self.max_step is None:
                object.__setattr__(self, "max_step", self.initial * MAX_RATIO)
        tolerance = self.tolerance
        if isinstance(tolerance, bool) or not (isinstance(tolerance, numbers.Real) and 0.0 < tolerance < 1.0):
            raise ConfigError(f"tolerance = {tolerance!r} is out of range (must be a number in (0, 1))", "tolerance")
        if not tolerance >= MIN_TOLERANCE:
            raise ConfigError(f"tolerance = {tolerance!r} is out of range (must be at least {MIN_TOLERANCE:g}: "
                              f"doubles cannot resolve a smaller error)", "tolerance")
        for name, value in (("error_scales", self.scales), ("refine", self.refine)):
            if not isinstance(value, Mapping) or not all(isinstance(k, str) for k in value):
                raise ConfigError(f"{name} = {value!r:.80}: must be a mapping of instance.variable names", name)
        if not self.scales:
            raise ConfigError("the controlled mode needs at least one error scale (instance.variable: scale)",
                              "error_scales")
        for name, scale in self.scales.items():
            if not _positive(scale):
                raise ConfigError(f"error scale of {name} = {scale!r} is out of range (must be a finite number > 0)",
                                  "error_scales")
        for name in ("initial", "min_step", "max_step", "horizon"):
            value = getattr(self, name)
            if not _positive(value):
                raise ConfigError(f"{name} = {value!r} s is out of range (must be a finite number > 0)",
                                  "step" if name == "initial" else name)
        if not self.min_step <= self.initial <= self.max_step:
            raise ConfigError(f"initial step = {self.initial!r} s is out of range (must be from min_step "
                              f"{self.min_step!r} to max_step {self.max_step!r} s)", "step")
        for name, step in self.refine.items():
            if step is not None and not (_positive(step) and step >= self.min_step):
                raise ConfigError(f"refined step of {name} = {step!r} s is out of range (must be a finite number "
                                  f">= min_step {self.min_step!r} s)", "refine")

    def refined(self) -> dict[str, float]:
        """The Boolean outputs whose false value caps the step, and their caps.

        Returns
        -------
        dict[str, float]
            ``instance.variable`` -> cap [s], a cap of ``None`` made ``max_step/SLIP_RATIO``.
        """
        top: float = self.max_step  # type: ignore[assignment]
        return {name: top / SLIP_RATIO if cap is None else float(cap) for name, cap in self.refine.items()}

    def check_run(self, start_time: float, stop_time: float) -> None:
        """Check that these options can run from ``start_time`` to ``stop_time`` (module docstring).

        Parameters
        ----------
        start_time : float
            The start of the run [s].
        stop_time : float
            The end of the run [s].

        Raises
        ------
        ConfigError
            Unless the stop is after the start and ``min_step`` is more than twice the run's time
            resolution (:func:`.grid.resolution`: its half steps must advance time exactly).
        """
        if not stop_time > start_time:
            raise ConfigError(f"stop time {stop_time!r} s must be after the start time {start_time!r} s", "stop_time")
        least = 2.0 * resolution(start_time, stop_time)
        if not self.min_step > least:  # type: ignore[operator]
            raise ConfigError(f"min_step = {self.min_step!r} s is below the time resolution of a run from "
                              f"{start_time!r} to {stop_time!r} s (must be more than {least:.3g} s: its half step "
                              f"would not advance time exactly)", "min_step")


def refusal(master: System, control: StepControl) -> str | None:
    """Why ``master`` cannot run controlled (one line), or ``None``: every FMU must get and set its
    state and take variable steps; the scaled outputs must be recorded Real variables; no input table
    (precomputed on a fixed grid) and no iterated loop (not yet supported)."""
    for c in master.components:
        cs = c.fmu.model_description.coSimulation
        if not cs.canGetAndSetFMUstate:
            return (f"{c.name} cannot get and set its state (canGetAndSetFMUstate is false): the controlled "
                    f"mode rolls rejected steps back")
        if not cs.canHandleVariableCommunicationStepSize:
            return f"{c.name} cannot take variable steps (canHandleVariableCommunicationStepSize is false)"
    recorded = {f"{i}.{v}" for i, v in master.record}
    for name in control.scales:
        if name not in recorded:
            return f"error scale {name}: not a recorded variable (record it to scale its error)"
        if master.type_of(*name.split(".", 1)) != "Real":
            return f"error scale {name}: not a Real variable"
        instance, variable = name.split(".", 1)
        causality = next(c.fmu for c in master.components if c.name == instance).variable(variable).causality
        if causality != "output":
            return f"error scale {name}: the variable is a {causality}, not an output (only outputs are error-scaled)"
    for name in control.refine:
        if name not in recorded or master.type_of(*name.split(".", 1)) != "Boolean":
            return f"refined step of {name}: not a recorded Boolean variable"
    strings = next((f"{i}.{v}" for i, v in master.record if master.type_of(i, v) == "String"), None)
    if strings:
        return f"the controlled mode does not record String variables ({strings})"
    if master.inputs is not None:
        return "the controlled mode takes no input table (its values are precomputed on a fixed grid)"
    if master.loop_iterations:
        return "the controlled mode does not iterate algebraic loops (loop_iterations)"
    return None


def _scaled_reads(scales: Mapping[str, float], ports: Sequence[Port]) -> list[Read]:
    """The reads of recorded-only variables of ``ports`` whose buffer holds one of the error-scaled
    variables ``scales`` (the trial's and the companion's rows are not recorded)."""
    return [(p, b.call, b.run) for p in ports for b in p.recorded.values()
            if any(f"{p.name}.{name}" in scales for name in b.names)]


def _hold(session: Session, extrapolate: bool) -> Hold:
    m = session.master
    reals = [(s, d) for s, d in m.connections if m.type_of(*s) == "Real"]
    return Hold(session.order, reals, not m.gauss_seidel, extrapolate)


class ControlledStepping:
    """``master``'s FMUs over ``[start_time, stop_time]`` stepped by :meth:`run` with controlled steps
    (module docstring); its rows grow with the accepted points. ``ConfigError`` (one line) before any
    FMU is instantiated if it cannot run."""

    def __init__(self, master: System, control: StepControl, start_time: float, stop_time: float) -> None:
        why = refusal(master, control)
        if why is not None:
            raise ConfigError(why)
        control.check_run(start_time, stop_time)
        self.control, self.summary = control, Summary()
        self.start_time, self.stop_time = start_time, stop_time
        self.taken: list[float] = []  # the accepted steps [s], in order
        self.session = run = Session(master, start_time, stop_time, ROWS, "the controlled run", False, REMEDY)
        self.companion: Session | None = None
        try:
            self.companion = Session(master, start_time, stop_time, 1, "the companion", False)
            self._plan(run, self.companion)
        except BaseException:
            self.close()
            raise

    def _plan(self, run: Session, companion: Session) -> None:
        """The scaled outputs and refinement caps located, the trial's FMUs, the held values and the
        steppers of the run, the trial and the companion."""
        control, scales = self.control, self.control.scales
        self._scaled = [(name, *run.locate(name), scales[name]) for name in scales]
        owners = {name.split(".", 1)[0] for name in scales}
        last = max(j for j, p in enumerate(run.order) if p.name in owners)
        self._trial_ports = run.order[:last + 1]
        self._caps = [(*run.locate(name, BOOLEAN), cap) for name, cap in control.refined().items()]
        self._squares = [0.0] * len(self._scaled)
        self._difference = [0.0] * len(self._scaled)  # the companion's difference at the last accepted point
        self._exchanged = run.exchanged_buffers()
        self._companion_scaled = [companion.locate(name) for name in scales]
        self.hold, self._companion_hold = _hold(run, control.extrapolate), _hold(companion, control.extrapolate)
        self._stepper = run.stepper(reads=run.reads, hold=self.hold)
        self._trial = run.stepper(self._trial_ports, _scaled_reads(scales, self._trial_ports), self.hold).step
        self._companion_step = companion.stepper(reads=_scaled_reads(scales, companion.order),
                                                 hold=self._companion_hold).step

    def run(self, progress: Callable[[int], None] | None = None, stop: Callable[[], bool] | None = None) -> Summary:
        """Step to the stop time (or until an FMU call fails: ``failure``, or an FMU asks to stop:
        ``stopped_by``, or ``stop()`` says true: the rows so far); the summary of the run. Every
        :data:`POLL` s of work ``progress(n)`` is told the ``n`` steps accepted since its last call and
        ``stop()`` is asked."""
        session = self.session
        session.live("ControlledStepping.run")
        poll, told = time.perf_counter() + POLL, 0
        unchecked, last_limit = 0, None  # steps left to take unchecked; the step's limit before this one
        c, t, h, stop_time = self.control, self.start_time, self.control.initial, self.stop_time
        max_step, min_step = float(c.max_step), float(c.min_step)  # type: ignore[arg-type]
        caps, summary, taken = self._caps, self.summary, self.taken
        allowed = c.tolerance / c.horizon  # local error per unit time, relative to the scales [1/s]
        exponent = 0.5 if c.extrapolate else 1.0  # 1/p: the error per unit step is O(h**p), p = 2 in stick
        polled = progress is not None or stop is not None
        try:
            while t < stop_time and session.failure is None:
                if polled and time.perf_counter() >= poll:
                    if progress is not None:
                        progress(summary.steps - told)
                        told = summary.steps
                    if stop is not None and stop():
                        break
                    poll = time.perf_counter() + POLL
                limit = max_step
                for values, i, cap in caps:
                    if not values[i] and cap < limit:
                        limit = cap
                h = min(h, limit)
                if stop_time - (t + h) < min_step:  # land on the stop time without a sliver of a step
                    h = stop_time - t
                if unchecked > 0 and h == limit == last_limit:
                    halfway = self.halves(t, h, checked=False)  # no check: no states taken, nothing to roll back
                    unchecked, factor = unchecked - 1, GROW
                else:
                    h, halfway, factor, rate = self._checked(t, h, allowed, exponent)
                    unchecked = UNCHECKED if rate <= MARGIN * allowed else 0
                last_limit = limit
                self.hold.previous = halfway
                self._accumulate(self._companion(t, h), h)
                taken.append(h)
                t = stop_time if h == stop_time - t else t + h
                self.accepted(t)
                summary.steps += 1
                h = max(min_step, h * factor)
        except CallFailed as exc:
            if session.owns(exc.inst):
                session.end(exc, t, h)
            else:
                session.failure = session.describe(exc, t, " (in the companion of the error estimate)")
        except FmiCallError as exc:  # the states of a checked step refused
            session.failure = failure_of(exc)
        except RowsFull as exc:  # the rows so far are kept
            session.failure = Failure(str(exc), t)
        return self._finish()

    def _checked(self, t: float, h: float, allowed: float, exponent: float) -> tuple[float, tuple[float, list[float]],
                                                                                    float, float]:
        """A checked step from ``t`` (module docstring, 1.-4.), tried from ``h`` down until accepted:
        the accepted ``h``, the held values at its middle, the factor of the next step and the error
        per unit time."""
        session, min_step = self.session, float(self.control.min_step)  # type: ignore[arg-type]
        states = session.take_states(t)
        try:
            before, previous = [list(values) for values in self._exchanged], self.hold.previous  # type: ignore[call-overload]
            while True:
                self._trial(t, h)
                y1 = [values[i] for _, values, i, _ in self._scaled]
                self._roll_back(self._trial_ports, states, before)
                halfway = self.halves(t, h, checked=True)
                rate = 0.0  # the largest |y2 - y1|/scale (NaN if one is), then per unit time
                for (_, values, i, scale), y in zip(self._scaled, y1, strict=False):
                    local = abs((values[i] - y) / scale)
                    if rate == rate and not local <= rate:
                        rate = local
                rate /= h
                factor = (GROW if rate == 0.0 else SHRINK if rate != rate  # NaN: shrink, never grow
                          else min(GROW, max(SHRINK, SAFETY * (allowed / rate) ** exponent)))
                if rate <= allowed or h <= min_step:
                    return h, halfway, factor, rate
                self.summary.rejected_steps += 1
                self._roll_back(session.order, states, before)
                self.hold.previous = previous
                h = max(min_step, h * factor)
        finally:
            session.free_states(states, t)

    def halves(self, t: float, h: float, checked: bool) -> tuple[float, list[float]]:
        """The two steps ``h/2`` from ``t``; the row at ``t + h/2`` is stored pending (:meth:`accepted`
        keeps it); the held values' point there (the hold's ``previous`` once the step is accepted).
        A ``checked`` step may be rejected and the FMUs set back to their states at ``t``: its second
        half tells them so (``noSetFMUStatePriorToCurrentPoint`` false; it said true, and the rollback
        from ``t + h/2`` to ``t`` broke that promise)."""
        hold, recorder, stepper = self.hold, self.session.recorder, self._stepper
        start = hold.values()
        stepper.no_set_prior = 1  # a rollback sets the states of this half's start
        stepper.step(t, 0.5 * h)
        recorder.pending(t + 0.5 * h)
        halfway = (t + 0.5 * h, hold.values())
        hold.previous = (t, start)
        stepper.no_set_prior = 0 if checked else 1
        stepper.step(t + 0.5 * h, 0.5 * h)
        return halfway

    def accepted(self, t: float) -> None:
        """Keep the pending row (the middle of the step) and record the row at its end ``t``."""
        recorder = self.session.recorder
        recorder.keep()
        recorder.record(t)

    def _companion(self, t: float, h: float) -> list[float]:
        """The companion's step ``h`` from ``t``: its scaled outputs minus the run's, over the scales."""
        hold = self._companion_hold
        start = hold.values()
        self._companion_step(t, h)
        hold.previous = (t, start)
        return [(theirs[j] - ours[i]) / scale
                for (_, ours, i, scale), (theirs, j) in zip(self._scaled, self._companion_scaled, strict=False)]

    def _roll_back(self, ports: Sequence[Port], states: dict[str, object], outputs: list[list[object]]) -> None:
        """Set ``ports`` back to ``states`` (fmi2SetFMUstate) and every exchanged buffer to ``outputs``
        (the FMUs' inputs are read from those buffers)."""
        self.session.set_states(ports, states)
        for values, saved in zip(self._exchanged, outputs, strict=False):
            values[:] = saved  # type: ignore[index]

    def _accumulate(self, difference: list[float], h: float) -> None:
        """The time-weighted sum of squares of the companion's difference (trapezoid rule over ``h``)."""
        squares = self._squares
        for j, (old, new) in enumerate(zip(self._difference, difference, strict=False)):
            squares[j] += 0.5 * h * (old * old + new * new)
        self._difference = difference

    def _finish(self) -> Summary:
        recorder = self.session.recorder
        span = recorder.times[recorder.rows - 1] - self.start_time
        self.summary.error_estimate = {name: float(math.sqrt(s / span)) if span > 0.0 else 0.0
                                       for (name, *_), s in zip(self._scaled, self._squares, strict=False)}
        return self.summary

    def result(self) -> Result:
        return self.session.result(self.summary.steps, self.summary)

    def close(self) -> None:
        """Close the run's instances and the companion's."""
        self.session.close()
        if self.companion is not None:
            self.companion.close()


def run_controlled(master: System, control: StepControl, stop_time: float, start_time: float = 0.0,
                   progress: Callable[[int], None] | None = None,
                   stop: Callable[[], bool] | None = None) -> Result:
    """Simulate ``[start_time, stop_time]`` with controlled steps: the result (rows at the accepted
    communication points, ``summary`` the :class:`~.result.Summary`); ``progress`` and ``stop`` as
    :meth:`ControlledStepping.run`."""
    stepping = ControlledStepping(master, control, start_time, stop_time)
    try:
        stepping.run(progress, stop)
    finally:
        stepping.close()
    return stepping.result()
