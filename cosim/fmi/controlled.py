"""Accuracy-controlled stepping (issue 13): variable communication steps chosen by an error estimate,
with rollback of every FMU from a rejected step.

The coupling error of a zero-order-hold co-simulation is first order in the step ``h``: each step's
*local* error (the outputs' deviation after one step from exact, continuous coupling over it) is
``C*h**2``. Per step of size ``H`` from ``t``:

1. every FMU's state is taken (``fmi2GetFMUstate``: needed to roll back a rejected step; a rejected
   step is retried from the same states, which are taken once);
2. *trial*: the FMUs up to the last one holding an error-scaled output (in the stepping order; the
   later ones cannot change those outputs within the step) take one step ``H``, their scaled outputs
   ``y1`` are read and those FMUs are set back (``fmi2SetFMUstate``) with the master's output buffers;
3. *step doubling*: every FMU takes two steps ``H/2`` (Gauss-Seidel or Jacobi as the master's
   ``algorithm``), giving ``y2``. For a first-order method ``y2 - y1`` is the local error of ``y2``
   (Richardson: ``y1`` has ``C*H**2``, ``y2`` ``2*C*(H/2)**2``); the error per unit time
   ``r = max_i |y2_i - y1_i| / (scale_i*H)`` (a first-order method's global error grows like the
   integral of its local error per unit time, so holding ``r`` gives a deviation proportional to
   the tolerance: *error per unit step*);
4. accepted if ``r <= tolerance/horizon`` (or ``H`` is the minimum step): both points ``t + H/2`` and
   ``t + H`` are recorded rows; else every FMU is set back to the states of 1. Either way the next
   ``H`` is ``H*clamp(SAFETY*(tolerance/(horizon*r))**(1/p), SHRINK, GROW)`` (``p`` the order of
   the error per unit step: 1, or 2 with ``extrapolate``), within ``[min_step, max_step]``, the last
   step landing on the stop time.

``horizon`` [s] is the time over which local errors are taken to add up in the deviation (1 s by
default). Measured on the dual-mode PI+AFF loop (issue 13, against the monolithic reference of the
tests) the local criterion
is far from the deviation it leads to: at 25 nm (stick only) the deviation is ~200x below the
tolerance, at 400 nm ~10x above it with ``plant.x`` scaled alone, because the local error of ``x``
in stick misses what matters there, the time of the next breakaway. Two rules below therefore bound
the step besides the criterion; the estimate below does not depend on any of them.

*Refinement* (``refine``): while a named Boolean output is false at the start of a step, the step
is at most its cap (by default ``max_step/SLIP_RATIO``, 8). ``ballscrew run`` names ``plant.sticking``
(:mod:`..loop.controlled_loop`): the slip phases are the closed loop's fast phase (macro mode ~700 rad/s); the
plant steps first in Gauss-Seidel order, so the switch is seen after the step that crosses it and
needs no rollback. Measured at fixed steps with extrapolation (4 s, 400 nm, the caps held fixed):
h 1e-4 -> 7.7e-3 of the amplitude; h 1e-4 and h/16, /32, /128 in slip -> 2.27e-3, 2.09e-3, 1.96e-3
(1.21x, 1.43x, 2.74x the steps); h 5e-5 and h/8 -> 1.35e-3 (2.2x the steps of h = 1e-4), h/32 ->
1.07e-3: beyond /8 the stick phases' error dominates.

*Unchecked steps*: after a checked step (1.-4.) whose error per unit time was at most ``MARGIN``
(1/16) of the allowed one, up to ``UNCHECKED`` (8) steps at the same limit (``max_step`` or the
slip cap, unchanged) are taken as two half steps without states, trial or test (nothing can be
rejected: no rollback needed); a change of the limit or a larger error ends that. On the 400 nm run
this halved the wall time (43877 accepted steps: 18.1 s -> 8.9 s, two runs sharing two cores) with
the same deviation.

Defaults, chosen on the numbers above: ``extrapolate`` on; ``horizon`` 1 s (10 s changed the
deviation 1.35e-3 -> 1.22e-3 for 9 % more steps at tolerance 1e-3: the caps bind, not the
criterion); ``max_step = initial`` (``MAX_RATIO``) and ``min_step = initial/4096`` (``MIN_RATIO``)
when not given. With them, tolerance 1e-3, ``initial`` 1e-4 s, 400 nm, 4 s: deviation 1.354e-3 of
the amplitude (target 2e-3), estimate 1.317e-3 (0.97x), 43877 accepted and 8 rejected steps, 4.39 s
of CPU against 0.87 s for the fixed 1e-4 s run (5.1x, best of 4 interleaved rounds of both runs in one
process; 6.4x on 1 s, where the set-up of the companion counts more). With ``initial = max_step =
2e-4``: 2.64e-3 in 22004 steps. Per accepted step (1 s run): 3.4 steps of both FMUs at ~24 us (of
which ~19 us are the FMUs' calls), then the checked steps' states: the plant's fmi2SetFMUstate ~27 us
(the slave checks and rebuilds the state), fmi2GetFMUstate and fmi2FreeFMUstate of both ~11 us.

``extrapolate``: the fed-back Real inputs (:class:`_Hold`) hold the source's output extrapolated
to the middle of the step instead of its value at the start: second order in stick (measured at a
fixed 1e-4 s: 25 nm deviation 8.6e-6 -> 4.7e-8 of the amplitude, 400 nm 3.8e-2 -> 7.7e-3, same
cost). It models the continuous-time loop, not a controller sampled at ``1/h`` (the fixed mode).

The estimate of the RMS deviation from the converged solution is *Richardson between two whole
solutions*: a *companion*, a second set of instances of the same FMUs, takes one step ``H`` for every
accepted pair of half steps of the run, on its own trajectory (never set to the run's states, never
rolled back: it steps only after the run accepted). With a first-order error ``e(h) = c*h`` the
companion's deviation is twice the run's, so ``y_run - y_companion`` estimates the run's deviation
``e``, whatever amplifies it (a breakaway shifted in time shifts twice as far in the companion);
``error_estimate[i]`` is the time-weighted RMS of ``(y_run_i - y_companion_i)/scale_i`` at the ends of
the accepted steps. It costs one step of every FMU per accepted step (about a third of the run's
stepping). With an error of order ``p`` it is ``2**p - 1`` times the deviation: exact at first order
(slip, held inputs), 3x too large at second order (stick with ``extrapolate``). Measured against
the monolithic reference: 1.0x-2.8x the true deviation with held inputs, 0.55x-2.5x with
``extrapolate`` (issue 13, December 2026).
"""
from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from . import memory
from .fmu import FmuError

from .master import REAL, Algorithm, Master, Result, Session, _Failure, _feed, _fetch, _fmi, _reported_error
from .ports import BOOLEAN

#: Step-size controller: safety factor and the limits of one change of the step (standard values,
#: Hairer-Norsett-Wanner I, II.4).
SAFETY, SHRINK, GROW = 0.9, 0.2, 2.0
#: Defaults when ``min_step``/``max_step`` are not given: ``initial/MIN_RATIO`` and ``initial*MAX_RATIO``.
MIN_RATIO, MAX_RATIO = 4096.0, 1.0
#: The default cap of a refinement: while its Boolean output is false the step is at most
#: ``max_step/SLIP_RATIO`` (module docstring).
SLIP_RATIO = 8.0
#: [s] of work between two calls of ``progress`` and ``stop`` (as :data:`.master.CHUNK` in ``Master.run``).
POLL = 0.02
#: Steps taken unchecked after a checked step whose error per unit time was at most ``MARGIN`` of the
#: allowed one, while the step stays at its limit (module docstring).
UNCHECKED, MARGIN = 8, 1.0 / 16.0
#: Rows the recording arrays hold at first (doubled whenever full).
ROWS = 4096


class _RowsFull(Exception):
    """The recorded rows of a controlled run would need more than the memory :mod:`.memory` allows."""


@dataclass(frozen=True)
class Control:
    """Options of the controlled mode: ``tolerance`` [1], ``scales`` ``{"inst.var": scale}`` of the
    error-scaled Real outputs (in their units), the ``initial``, ``min_step`` and ``max_step`` [s]
    (``None``: ``initial/MIN_RATIO`` and ``initial*MAX_RATIO``), ``horizon`` [s], the time over which
    local errors accumulate, ``extrapolate``, the fed-back inputs extrapolated to the middle of each
    step, and ``refine`` ``{"inst.var": cap}``, the largest step [s] while that recorded Boolean output
    is false (a cap ``None``: ``max_step/SLIP_RATIO``) (module docstring)."""

    tolerance: float
    scales: dict[str, float]
    initial: float
    min_step: float | None = None
    max_step: float | None = None
    horizon: float = 1.0
    extrapolate: bool = True
    refine: dict[str, float | None] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if isinstance(self.initial, (int, float)) and math.isfinite(self.initial) and self.initial > 0.0:
            if self.min_step is None:
                object.__setattr__(self, "min_step", self.initial / MIN_RATIO)
            if self.max_step is None:
                object.__setattr__(self, "max_step", self.initial * MAX_RATIO)
        if not (isinstance(self.tolerance, (int, float)) and 0.0 < self.tolerance < 1.0):
            raise FmuError(f"tolerance = {self.tolerance!r} is out of range (must be a number in (0, 1))")
        if not self.scales:
            raise FmuError("the controlled mode needs at least one error scale (NAME.VAR=SCALE)")
        for name, scale in self.scales.items():
            if not (isinstance(scale, (int, float)) and math.isfinite(scale) and scale > 0.0):
                raise FmuError(f"error scale of {name} = {scale!r} is out of range (must be a finite number > 0)")
        for name in ("initial", "min_step", "max_step", "horizon"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0.0):
                raise FmuError(f"{name} = {value!r} s is out of range (must be a finite number > 0)")
        if not self.min_step <= self.initial <= self.max_step:
            raise FmuError(f"initial step = {self.initial!r} s is out of range (must be from min_step "
                           f"{self.min_step!r} to max_step {self.max_step!r} s)")
        for name, step in self.refine.items():
            if step is not None and not (isinstance(step, (int, float)) and math.isfinite(step) and step >= self.min_step):
                raise FmuError(f"refined step of {name} = {step!r} s is out of range (must be a finite number "
                               f">= min_step {self.min_step!r} s)")

    def refined(self) -> dict[str, float]:
        """The Boolean outputs whose false value caps the step, and their caps [s]."""
        return {name: self.max_step / SLIP_RATIO if cap is None else cap for name, cap in self.refine.items()}


@dataclass
class Summary:
    """Accepted and rejected steps (an accepted step of ``H`` gives two recorded points), and per
    error-scaled output the estimated RMS deviation from the converged solution divided by its scale."""

    steps: int = 0
    rejected_steps: int = 0
    error_estimate: dict[str, float] = field(default_factory=dict)

    def as_dict(self) -> dict:
        return {"steps": self.steps, "rejected_steps": self.rejected_steps, "error_estimate": dict(self.error_estimate)}


def refusal(master: Master, control: Control) -> str | None:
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
        if master._type(*name.split(".", 1)) != "Real":
            return f"error scale {name}: not a Real variable"
        instance, variable = name.split(".", 1)
        causality = next(c.fmu for c in master.components if c.name == instance).variable(variable).causality
        if causality != "output":
            return f"error scale {name}: the variable is a {causality}, not an output (only outputs are error-scaled)"
    for name in control.refine:
        if name not in recorded or master._type(*name.split(".", 1)) != "Boolean":
            return f"refined step of {name}: not a recorded Boolean variable"
    strings = next((f"{i}.{v}" for i, v in master.record if master._type(i, v) == "String"), None)
    if strings:
        return f"the controlled mode does not record String variables ({strings})"
    if master.inputs is not None:
        return "the controlled mode takes no input table (its values are precomputed on a fixed grid)"
    if master.loop_iterations:
        return "the controlled mode does not iterate algebraic loops (loop_iterations)"
    return None


class ControlledSession(Session):
    """A :class:`Session` stepped by :meth:`run` with controlled steps (module docstring); its rows grow
    with the accepted points. ``FmuError`` (one line) before any FMU is instantiated if it cannot run.

    Per step the work is the planned loops of :class:`_Stepper` (as :meth:`Session.advance`: bound calls,
    no objects built per FMU call) and rows copied into arrays that double when full."""

    def __init__(self, master: Master, control: Control, start_time: float, stop_time: float) -> None:
        why = refusal(master, control)
        if why is not None:
            raise FmuError(why)
        if not stop_time > start_time:
            raise FmuError(f"stop time {stop_time!r} s must be after the start time {start_time!r} s")
        # the Session's recording buffers are sized for its grid: one step over the run (2 rows), as the
        # rows here are recorded by _store
        one_step = copy.copy(master)
        one_step.step = stop_time - start_time
        super().__init__(one_step, start_time, stop_time)
        self.control, self.summary, self.stop_time = control, Summary(), stop_time
        self.taken: list[float] = []  # the accepted steps [s], in order
        self._filled = 0  # rows recorded; a row stored at this index is pending (the middle of a step)
        self._times = np.zeros(ROWS)
        self._columns = [np.zeros((ROWS, r.buffer.n), dtype=r.buffer.kind.dtype) for r in self._stored]
        self._plan_rows()
        self._scaled = [(name, *_locate(self, name), control.scales[name]) for name in control.scales]
        owners = {name.split(".", 1)[0] for name in control.scales}
        last = max(j for j, p in enumerate(self.order) if p.name in owners)
        self._trial_ports = self.order[:last + 1]
        self._caps = [(*_locate(self, name, BOOLEAN), cap) for name, cap in control.refined().items()]
        self._squares = [0.0] * len(self._scaled)
        self._difference = [0.0] * len(self._scaled)  # the companion's difference at the last accepted point
        # the exchanged buffers a rollback restores (the FMUs' inputs are read from them)
        self._exchanged = [b.values for p in self.order for b in (*p.outputs.values(), *p.recorded.values())]
        self._store(start_time)
        self._filled = 1
        try:
            self.companion = Session(one_step, start_time, stop_time)
        except BaseException:
            self.close()
            raise
        self._companion_scaled = [_locate(self.companion, name) for name in control.scales]
        self._hold, self._companion_hold = _Hold(self, control.extrapolate), _Hold(self.companion, control.extrapolate)
        self._step = _Stepper(self, self.order, self._hold)
        # the trial's and the companion's rows are not recorded: of the recorded-only variables they read
        # the scaled ones alone (the trial's reads are set back by the rollback anyway)
        self._trial = _Stepper(self, self._trial_ports, self._hold, _scaled_reads(self._trial_ports, control.scales))
        self._companion_step = _Stepper(self.companion, self.companion.order, self._companion_hold,
                                        _scaled_reads(self.companion.order, control.scales))

    # -- stepping ------------------------------------------------------------------------------------
    def advance(self, n: int, progress=None) -> bool:
        """Refused: the fixed-step loop of :class:`Session` would take one step over the whole run here."""
        raise FmuError("a controlled session steps with run(), not advance()")

    def _halves(self, t: float, h: float) -> tuple:
        """The two steps ``h/2`` from ``t``; the row at ``t + h/2`` is stored at the pending index
        ``_filled`` (:meth:`_accepted` keeps it); the held values' point there (``_hold.previous`` once
        the step is accepted)."""
        hold = self._hold
        start = hold.values()
        self._step(t, 0.5 * h)
        self._store(t + 0.5 * h)
        halfway = (t + 0.5 * h, hold.values())
        hold.previous = (t, start)
        self._step(t + 0.5 * h, 0.5 * h)
        return halfway

    def _accepted(self, t: float) -> None:
        """Keep the pending row (the middle of the step) and record the row at its end ``t``."""
        self._filled += 1
        self._store(t)
        self._filled += 1

    def _values(self) -> list[float]:
        return [values[i] for _, values, i, _ in self._scaled]

    def _companion(self, t: float, h: float) -> list[float]:
        """The companion's step ``h`` from ``t``: its scaled outputs minus the run's, over the scales."""
        hold = self._companion_hold
        start = hold.values()
        self._companion_step(t, h)
        hold.previous = (t, start)
        return [(theirs[j] - ours[i]) / scale
                for (_, ours, i, scale), (theirs, j) in zip(self._scaled, self._companion_scaled)]

    def _roll_back(self, ports, states: dict, outputs: list) -> None:
        """Set ``ports`` back to ``states`` (fmi2SetFMUstate) and every exchanged buffer to ``outputs``
        (the FMUs' inputs are read from those buffers)."""
        for port in ports:
            _fmi(port.inst, "fmi2SetFMUstate", port.inst.slave.setFMUstate, states[port.name])
        for values, saved in zip(self._exchanged, outputs):
            values[:] = saved

    def _plan_rows(self) -> None:
        """Every recorded buffer's rows and a numpy view of the buffer (a row is copied from the view:
        3x faster than ``ctypes.memmove``, measured)."""
        self._rows_plan = [(c, np.ctypeslib.as_array(r.buffer.values)) for c, r in zip(self._columns, self._stored)]

    def _store(self, t: float) -> None:
        """The recorded buffers as the row at the index ``_filled`` (time ``t``), the arrays doubled if full."""
        row = self._filled
        if row == len(self._times):
            row_bytes = 8 + sum(c.shape[1] * c.itemsize for c in self._columns)
            problem = memory.refusal(2 * row, row_bytes * 3 // 2, f"the controlled run at t = {t:.9g} s",
                                     memory.available_memory())  # 3/2: the old arrays while they are copied
            if problem:
                raise _RowsFull(problem.replace("shorten the stop time or lengthen the step",
                                                "raise --min-step or the tolerance, or shorten the stop time"))
            self._times = np.resize(self._times, 2 * row)
            self._columns = [np.resize(c, (2 * row, c.shape[1])) for c in self._columns]
            self._plan_rows()
        self._times[row] = t
        for rows, values in self._rows_plan:
            rows[row] = values

    def run(self, progress: Callable[[int], None] | None = None, stop: Callable[[], bool] | None = None) -> Summary:
        """Step to the stop time (or until an FMU call fails: ``error``, or an FMU asks to stop:
        ``stopped_by``, or ``stop()`` says true: the rows so far); the summary of the run. Every
        :data:`POLL` s of work ``progress(n)`` is told the ``n`` steps accepted since its last call and
        ``stop()`` is asked."""
        self._live("run")
        poll, told = time.perf_counter() + POLL, 0
        unchecked, last_limit = 0, None  # steps left to take unchecked; the step's limit before this one
        c, t, h, stop_time = self.control, self.start_time, self.control.initial, self.stop_time
        max_step, min_step, caps, summary, taken = c.max_step, c.min_step, self._caps, self.summary, self.taken
        allowed = c.tolerance / c.horizon  # local error per unit time, relative to the scales [1/s]
        exponent = 0.5 if c.extrapolate else 1.0  # 1/p: the error per unit step is O(h**p), p = 2 in stick
        polled = progress is not None or stop is not None
        try:
            while t < stop_time and self.error is None:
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
                    halfway = self._halves(t, h)  # no check: no states taken, nothing to roll back
                    unchecked, factor = unchecked - 1, GROW
                else:
                    h, halfway, factor, rate = self._checked(t, h, allowed, exponent)
                    unchecked = UNCHECKED if rate <= MARGIN * allowed else 0
                last_limit = limit
                self._hold.previous = halfway
                self._accumulate(self._companion(t, h), h)
                taken.append(h)
                t = stop_time if h == stop_time - t else t + h
                self._accepted(t)
                summary.steps += 1
                h = max(min_step, h * factor)
        except _Failure as exc:
            own = any(p.inst is exc.inst for p in self.order)  # else the companion's: an error
            if own and exc.call == "fmi2DoStep" and exc.status == 2:
                asked, reached = self._port(exc.inst).terminated()
                if asked and not _reported_error(exc.inst):
                    self.stopped_by, self.stop_time_reached = exc.inst.name, reached if reached is not None else t
                    for port in self.order:
                        self._get(port)
                    self._store(self.stop_time_reached)
                    self._filled += 1
                    return self._finish()
            self.error = self._describe(exc, t) + ("" if own else " (in the companion of the error estimate)")
        except _RowsFull as exc:  # the rows so far are kept
            self.error = str(exc)
        return self._finish()

    def _checked(self, t: float, h: float, allowed: float, exponent: float) -> tuple:
        """A checked step from ``t`` (module docstring, 1.-4.), tried from ``h`` down until accepted:
        the accepted ``h``, the held values at its middle, the factor of the next step and the error
        per unit time."""
        c = self.control
        states = self._take_states()
        try:
            before, previous = [list(values) for values in self._exchanged], self._hold.previous
            while True:
                self._trial(t, h)
                y1 = self._values()
                self._roll_back(self._trial_ports, states, before)
                halfway = self._halves(t, h)
                rate = 0.0  # the largest |y2 - y1|/scale (NaN if one is), then per unit time
                for (_, values, i, scale), y in zip(self._scaled, y1):
                    local = abs((values[i] - y) / scale)
                    if rate == rate and not local <= rate:
                        rate = local
                rate /= h
                factor = (GROW if rate == 0.0 else SHRINK if rate != rate  # NaN: shrink, never grow
                          else min(GROW, max(SHRINK, SAFETY * (allowed / rate) ** exponent)))
                if rate <= allowed or h <= c.min_step:
                    return h, halfway, factor, rate
                self.summary.rejected_steps += 1
                self._roll_back(self.order, states, before)
                self._hold.previous = previous
                h = max(c.min_step, h * factor)
        finally:
            self._free_states(states)

    def _accumulate(self, difference: list[float], h: float) -> None:
        """The time-weighted sum of squares of the companion's difference (trapezoid rule over ``h``)."""
        squares = self._squares
        for j, (old, new) in enumerate(zip(self._difference, difference)):
            squares[j] += 0.5 * h * (old * old + new * new)
        self._difference = difference

    def _finish(self) -> Summary:
        span = self._times[self._filled - 1] - self.start_time
        self.summary.error_estimate = {name: float(math.sqrt(s / span)) if span > 0.0 else 0.0
                                       for (name, *_), s in zip(self._scaled, self._squares)}
        return self.summary

    def close(self) -> None:
        """Close the run's instances and the companion's."""
        super().close()
        if getattr(self, "companion", None) is not None:
            self.companion.close()

    # -- results -------------------------------------------------------------------------------------
    def result(self) -> Result:
        rows = self._filled
        data = np.zeros(rows, dtype=[("time", "f8")] + [(name, dtype) for name, dtype, _, _ in self._fields])
        data["time"] = self._times[:rows]
        stored = {id(r): c for r, c in zip(self._stored, self._columns)}
        for name, dtype, r, index in self._fields:
            data[name] = stored[id(r)][:rows, index]
        return Result(data, self.summary.steps, self.error,
                      self.logs or {n: list(i.log) for n, i in self.instances.items()}, self.stopped_by)


def _locate(session: Session, name: str, kind=REAL) -> tuple:
    """The buffer and index from which ``session`` reads the variable ``name`` of ``kind`` after each step."""
    instance, variable = name.split(".", 1)
    port = next(p for p in session.order if p.name == instance)
    buffer = next(b for b in (port.outputs.get(kind), port.recorded.get(kind)) if b is not None and variable in b.names)
    return buffer.values, buffer.index(variable)


def _scaled_reads(ports, scales: dict[str, float]) -> list[tuple]:
    """The reads of recorded-only variables (as ``Session._reads``) of ``ports`` whose buffer holds one
    of the error-scaled variables ``scales``."""
    return [(p, b.call, b.run) for p in ports for b in p.recorded.values()
            if any(f"{p.name}.{name}" in scales for name in b.names)]


class _Hold:
    """The values the fed-back Real inputs hold over a step: the source's output at the start of the
    step, or with ``extrapolate`` that output extrapolated linearly (through the previous communication
    point) to the middle of the step, ``u(t) + (h/2)*(u(t) - u(t_prev))/(t - t_prev)``: the mean over
    the step of the linear extrapolation, which makes the coupling of a smooth input second order in
    ``h``. *Fed back* are the inputs whose source has not yet taken the step (Gauss-Seidel: a source
    not before its destination; Jacobi: every source); the others hold their source's value at the end
    of the step, as in the fixed mode. ``previous`` is ``(t_prev, values)`` (``None`` at the start)."""

    def __init__(self, session: Session, extrapolate: bool) -> None:
        m = session.master
        ports = {p.name: p for p in session.order}
        position = {p.name: j for j, p in enumerate(session.order)}
        self.sources: list[tuple] = []
        self.feeds: dict[str, list[tuple]] = {}
        for (si, sv), (di, dv) in m.connections if extrapolate else ():
            if m._type(si, sv) == "Real" and (m.algorithm is Algorithm.JACOBI or position[si] >= position[di]):
                source = ports[si].output(REAL, sv)
                if source not in self.sources:
                    self.sources.append(source)
                feed = (*source, self.sources.index(source))
                if feed not in self.feeds.setdefault(di, []):  # one source feeding two inputs of di: once
                    self.feeds[di].append(feed)
        self.previous: tuple[float, list[float]] | None = None

    def values(self) -> list[float]:
        return [values[i] for values, i in self.sources]


def _set_extrapolated(port, copies: list, sets: tuple, feeds: list, ratio: float, u_prev: list[float]) -> None:
    """:func:`.master._feed` with the fed-back inputs ``feeds`` extrapolated by ``ratio`` (:class:`_Hold`):
    the source buffers are written for the call and restored after it."""
    held = [values[i] for values, i, _ in feeds]
    for values, i, k in feeds:
        values[i] += ratio * (values[i] - u_prev[k])
    try:
        _feed(port, copies, sets)
    finally:
        for (values, i, _), u in zip(feeds, held):
            values[i] = u


class _Stepper:
    """One communication step of ``ports`` of ``session`` (its master's algorithm; the fed-back inputs
    as ``hold`` says), then its recorded-only variables read (``reads``, by default all of them):
    ``stepper(t, h)``. The calls are bound once here, as in :meth:`Session.advance`'s plan."""

    def __init__(self, session: Session, ports, hold: _Hold, reads: list | None = None) -> None:
        self.hold, self.reads = hold, session._reads if reads is None else reads
        self.plan = [(p, p.copies, p.sets, p.do_step, p.gets, hold.feeds.get(p.name)) for p in ports]
        self.gauss_seidel = session.master.algorithm is Algorithm.GAUSS_SEIDEL

    def __call__(self, t: float, h: float) -> None:
        previous = self.hold.previous
        extrapolated = previous is not None and previous[0] != t
        ratio, u_prev = (0.5 * h / (t - previous[0]), previous[1]) if extrapolated else (0.0, None)
        if self.gauss_seidel:
            for port, copies, sets, step, gets, feeds in self.plan:
                if feeds and extrapolated:
                    _set_extrapolated(port, copies, sets, feeds, ratio, u_prev)
                else:
                    _feed(port, copies, sets)
                if (status := step(t, h, 1)) > 1:
                    raise _Failure(port.inst, "fmi2DoStep", status)
                _fetch(port, gets)
        else:
            for port, copies, sets, step, gets, feeds in self.plan:
                if feeds and extrapolated:
                    _set_extrapolated(port, copies, sets, feeds, ratio, u_prev)
                else:
                    _feed(port, copies, sets)
            for port, copies, sets, step, gets, feeds in self.plan:
                if (status := step(t, h, 1)) > 1:
                    raise _Failure(port.inst, "fmi2DoStep", status)
            for port, copies, sets, step, gets, feeds in self.plan:
                _fetch(port, gets)
        for port, call, run in self.reads:
            if (status := run()) > 1:
                raise _Failure(port.inst, call, status)


def run_controlled(master: Master, control: Control, stop_time: float, start_time: float = 0.0,
                   progress: Callable[[int], None] | None = None,
                   stop: Callable[[], bool] | None = None) -> tuple[Result, Summary]:
    """Simulate ``[start_time, stop_time]`` with controlled steps: the result (rows at the accepted
    communication points) and the summary; ``progress`` and ``stop`` as :meth:`ControlledSession.run`."""
    session = ControlledSession(master, control, start_time, stop_time)
    try:
        summary = session.run(progress, stop)
    finally:
        session.close()
    return session.result(), summary
