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
from functools import partial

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
        self.ratio: float = 0.0  # of the step being taken, and its previous values (set by Stepper.step)
        self.u_prev: list[float] = []

    def values(self) -> list[float]:
        return [values[i] for values, i in self.sources]


class _Extrapolation:
    """The fed-back inputs ``feeds`` of one destination extrapolated in their source buffers by the
    ratio of ``hold`` for the destination's set calls (:meth:`apply`), and put back (:meth:`restore`)
    before any FMU steps: both are calls of a :data:`Plan` (they answer fmi2OK)."""

    def __init__(self, hold: Hold, feeds: list[Feed]) -> None:
        self.hold, self.feeds = hold, feeds
        self.held: list[float] | None = None

    def apply(self) -> int:
        ratio, u_prev = self.hold.ratio, self.hold.u_prev
        self.held = [values[i] for values, i, _ in self.feeds]
        for values, i, k in self.feeds:
            values[i] += ratio * (values[i] - u_prev[k])
        return 0

    def restore(self) -> int:
        if self.held is not None:
            for (values, i, _), u in zip(self.feeds, self.held, strict=True):
                values[i] = u
            self.held = None
        return 0


#: ``(instance, call name, bound call)``: one call of a step, all of its arguments bound
Call = tuple[Instance, str, Callable[[], int]]
#: A step as a sequence of ``(copies, calls)``: the copies into input buffers, then the calls in turn
Plan = tuple[tuple[list[tuple[ctypes.Array, int, ctypes.Array, int]], tuple[Call, ...]], ...]  # type: ignore[type-arg]


class Stepper:
    """One communication step ``stepper.step(t, h)`` of ``ports`` (Gauss-Seidel: each port fed, stepped
    and read in turn; Jacobi: every port fed, then each stepped and read: no port's input is set after
    any port has stepped, and fmi2DoStep reads no buffer of the master), the fed-back inputs as
    ``hold`` says (``None``: held), then the recorded-only variables ``reads`` read.

    The step is planned once here as a flat :data:`Plan` of bound calls (fmi2DoStep's time, step size
    and flag bound as ctypes values written once per step), one plan with the extrapolation of the
    fed-back inputs and one without: a step is two plain loops, with no function call of the master's
    own between two FMI calls (`make bench`: the master over two trivial native FMUs 0.96-1.05x a
    hand-written loop of the same ctypes calls)."""

    def __init__(self, ports: Sequence[Port], gauss_seidel: bool, reads: Sequence[Read] = (),
                 hold: Hold | None = None) -> None:
        self.hold, self.reads = hold, list(reads)
        self._t, self._h, self._no_set_prior = ctypes.c_double(), ctypes.c_double(), ctypes.c_int(1)
        feeds = hold.feeds if hold is not None else {}
        self._extrapolations = {p.name: _Extrapolation(hold, feeds[p.name]) for p in ports  # type: ignore[arg-type]
                                if feeds.get(p.name)}
        self.plan = self._planned(ports, gauss_seidel, {})
        self.extrapolating_plan = (self._planned(ports, gauss_seidel, self._extrapolations) if self._extrapolations
                                   else self.plan)

    @property
    def no_set_prior(self) -> int:
        """fmi2DoStep's ``noSetFMUStatePriorToCurrentPoint``: fmi2True (the FMU may drop its history)
        while no state from before the step can be set again; the caller clears it once one can (after
        a save; the controlled mode's run, whose rejected step sets the states of its start after a half
        step)."""
        return self._no_set_prior.value

    @no_set_prior.setter
    def no_set_prior(self, flag: int) -> None:
        self._no_set_prior.value = flag

    def _planned(self, ports: Sequence[Port], gauss_seidel: bool,
                 extrapolations: dict[str, _Extrapolation]) -> Plan:
        """The step's plan; ``extrapolations`` by port name: those ports' fed-back inputs extrapolated
        for their set calls (then put back: a port may feed itself)."""
        def fed(p: Port) -> list[tuple[list, tuple[Call, ...]]]:  # type: ignore[type-arg]
            sets = tuple((p.inst, name, run) for name, run in p.sets)
            e = extrapolations.get(p.name)
            if e is None:
                return [(p.copies, sets)]
            return [([], ((p.inst, "extrapolation", e.apply),)),
                    (p.copies, (*sets, (p.inst, "extrapolation", e.restore)))]

        def stepped(p: Port) -> tuple[Call, ...]:
            return ((p.inst, "fmi2DoStep", partial(p.do_step, self._t, self._h, self._no_set_prior)),
                    *((p.inst, name, run) for name, run in p.gets))

        plan: list[tuple[list, tuple[Call, ...]]] = []  # type: ignore[type-arg]
        if gauss_seidel:
            for p in ports:
                *feeding, (copies, sets) = fed(p)
                plan += [*feeding, (copies, sets + stepped(p))]
        else:
            for p in ports:
                plan += fed(p)
            plan.append(([], tuple(c for p in ports for c in stepped(p))))
        return tuple(plan)

    def step(self, t: float, h: float) -> None:
        """The communication step from ``t`` [s] of ``h`` [s]."""
        self._t.value, self._h.value = t, h
        plan, hold = self.plan, self.hold
        if hold is not None and (previous := hold.previous) is not None and previous[0] != t:
            plan, hold.ratio, hold.u_prev = self.extrapolating_plan, 0.5 * h / (t - previous[0]), previous[1]
        try:
            for copies, calls in plan:
                for dst, j, src, i in copies:
                    dst[j] = src[i]
                for inst, name, run in calls:
                    if (status := run()) > 1:
                        raise CallFailed(inst, name, status)
        except BaseException:  # a set refused, or an interrupt, between apply and restore
            for e in self._extrapolations.values():
                e.restore()
            raise
        if self.reads:
            read(self.reads)
