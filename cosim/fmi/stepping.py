"""One communication step of a system of ports, written once for every mode: Gauss-Seidel or Jacobi
(:mod:`.master`), with the fed-back inputs held or extrapolated (:class:`Hold`), and the bound fmi2
calls it is made of. A failed call raises :class:`CallFailed` (the instance, the call, the status),
which the session turns into a :class:`~.result.Failure` or an :class:`~.errors.FmiCallError`.

Per step the work is the planned loops of :class:`Stepper` (bound calls, no object built per FMU
call): the master's cost per step is within a few per cent of a hand-written loop of ctypes calls.
"""
from __future__ import annotations

import ctypes
from collections.abc import Callable, Sequence

from fmpy.fmi1 import FMICallException

from .fmu import Instance
from .ports import REAL, Port

#: ``(port, call name, bound call)``: a read of recorded-only variables after a step
Read = tuple[Port, str, Callable[[], int]]
#: ``(source values, index, position in Hold.sources)``: a fed-back Real input of a port
Feed = tuple[ctypes.Array, int, int]  # type: ignore[type-arg]


class CallFailed(Exception):
    """A failed FMI call inside the loop: the instance, the call and the status it returned."""

    def __init__(self, inst: Instance, call: str, status: int) -> None:
        super().__init__(inst.name, call, status)
        self.inst, self.call, self.status = inst, call, status


def call(inst: Instance, name: str, method: Callable[..., object], *args: object) -> object:
    """``method(*args)``, an fmpy call of ``inst`` named ``name``; its ``FMICallException`` (fmpy raises
    it for every status above fmi2Warning) as :class:`CallFailed`."""
    try:
        return method(*args)
    except FMICallException as exc:
        raise CallFailed(inst, name, exc.status) from None


def feed(port: Port, copies: list[tuple[ctypes.Array, int, ctypes.Array, int]],  # type: ignore[type-arg]
         sets: tuple[tuple[str, Callable[[], int]], ...]) -> None:
    """Fill ``port``'s inputs from their sources and set them (one ``fmi2Set<kind>`` per kind)."""
    for dst, j, src, i in copies:
        dst[j] = src[i]
    for name, run in sets:
        if (status := run()) > 1:
            raise CallFailed(port.inst, name, status)


def fetch(port: Port, gets: tuple[tuple[str, Callable[[], int]], ...]) -> None:
    """Read ``port``'s exchanged outputs (one ``fmi2Get<kind>`` per kind)."""
    for name, run in gets:
        if (status := run()) > 1:
            raise CallFailed(port.inst, name, status)


def read(reads: Sequence[Read]) -> None:
    """Read recorded-only variables (one ``fmi2Get<kind>`` per port and kind)."""
    for port, name, run in reads:
        if (status := run()) > 1:
            raise CallFailed(port.inst, name, status)


def reported_error(inst: Instance) -> bool:
    """Whether the last message ``inst`` logged has the status error or fatal: pythonfmu answers
    ``fmi2Terminated = true`` after every step its slave refuses, so a refused step is told from a
    requested stop by its log."""
    return bool(inst.log) and inst.log[-1].status in ("error", "fatal")


class Hold:
    """The values the fed-back Real inputs hold over a step: the source's output at the start of the
    step, or with ``extrapolate`` that output extrapolated linearly (through the previous communication
    point) to the middle of the step, ``u(t) + (h/2)*(u(t) - u(t_prev))/(t - t_prev)``: the mean over
    the step of the linear extrapolation, second order in ``h`` for a smooth input. *Fed back* are the
    inputs whose source has not yet taken the step (Gauss-Seidel: a source not before its destination;
    Jacobi: every source). ``previous`` is ``(t_prev, values)`` (``None`` at the start).

    ``connections`` are ``((source instance, output), (destination instance, input))`` pairs of Real
    variables; ``order`` the ports in stepping order."""

    def __init__(self, order: Sequence[Port], connections: Sequence[tuple[tuple[str, str], tuple[str, str]]],
                 jacobi: bool, extrapolate: bool) -> None:
        ports = {p.name: p for p in order}
        position = {p.name: j for j, p in enumerate(order)}
        self.sources: list[tuple[ctypes.Array, int]] = []  # type: ignore[type-arg]
        self.feeds: dict[str, list[Feed]] = {}
        for (si, sv), (di, _dv) in connections if extrapolate else ():
            if jacobi or position[si] >= position[di]:
                source = ports[si].output(REAL, sv)
                if source not in self.sources:
                    self.sources.append(source)
                entry = (*source, self.sources.index(source))
                if entry not in self.feeds.setdefault(di, []):  # one source feeding two inputs of di: once
                    self.feeds[di].append(entry)
        self.previous: tuple[float, list[float]] | None = None

    def values(self) -> list[float]:
        return [values[i] for values, i in self.sources]


def _feed_extrapolated(port: Port, feeds: list[Feed], ratio: float, u_prev: list[float]) -> None:
    """:func:`feed` with the fed-back inputs ``feeds`` extrapolated by ``ratio`` (:class:`Hold`): the
    source buffers are written for the call and restored after it."""
    held = [values[i] for values, i, _ in feeds]
    for values, i, k in feeds:
        values[i] += ratio * (values[i] - u_prev[k])
    try:
        feed(port, port.copies, port.sets)
    finally:
        for (values, i, _), u in zip(feeds, held, strict=False):
            values[i] = u


class Stepper:
    """One communication step ``stepper.step(t, h)`` of ``ports`` (Gauss-Seidel: each port fed, stepped
    and read in turn; Jacobi: all fed, all stepped, all read), the fed-back inputs as ``hold`` says
    (``None``: held), then the recorded-only variables ``reads`` read. The calls are bound once here."""

    def __init__(self, ports: Sequence[Port], gauss_seidel: bool, reads: Sequence[Read] = (),
                 hold: Hold | None = None) -> None:
        self.hold, self.reads, self.gauss_seidel = hold, list(reads), gauss_seidel
        #: fmi2DoStep's ``noSetFMUStatePriorToCurrentPoint``: fmi2True (the FMU may drop its history)
        #: while no state from before the step can be set again; the caller clears it once one can
        #: (a repeated step or the controlled mode's trials set the state at the step's start only).
        self.no_set_prior = 1
        feeds = hold.feeds if hold is not None else {}
        self.plan = [(p, p.copies, p.sets, p.do_step, p.gets, feeds.get(p.name)) for p in ports]

    def step(self, t: float, h: float) -> None:
        """The communication step from ``t`` [s] of ``h`` [s]."""
        feed_ = feed
        fetch_ = fetch
        extrapolated = False
        hold, no_set_prior = self.hold, self.no_set_prior
        if hold is not None and (previous := hold.previous) is not None and previous[0] != t:
            extrapolated, ratio, u_prev = True, 0.5 * h / (t - previous[0]), previous[1]
        if self.gauss_seidel:
            for port, copies, sets, step, gets, feeds in self.plan:
                if feeds and extrapolated:
                    _feed_extrapolated(port, feeds, ratio, u_prev)
                else:
                    feed_(port, copies, sets)
                if (status := step(t, h, no_set_prior)) > 1:
                    raise CallFailed(port.inst, "fmi2DoStep", status)
                fetch_(port, gets)
        else:
            for port, copies, sets, _, _, feeds in self.plan:
                if feeds and extrapolated:
                    _feed_extrapolated(port, feeds, ratio, u_prev)
                else:
                    feed_(port, copies, sets)
            for port, _, _, step, _, _ in self.plan:
                if (status := step(t, h, no_set_prior)) > 1:
                    raise CallFailed(port.inst, "fmi2DoStep", status)
            for port, _, _, _, gets, _ in self.plan:
                fetch_(port, gets)
        if self.reads:
            read(self.reads)
