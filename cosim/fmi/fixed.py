"""Fixed-step stepping of a :class:`.session.Session`: every communication step ``h`` on the points of
:class:`.grid.Grid` (the last one exactly the stop time), with rollback of every FMU together
(:meth:`FixedStepping.save`/:meth:`~FixedStepping.restore`) and the state serialized to bytes.

A row is recorded every ``record_every`` steps and at the stop time. An algebraic loop iterated
(``loop_iterations``) repeats each Gauss-Seidel step from the saved FMU states
(``fmi2GetFMUstate``/``fmi2SetFMUstate``) until the fed-back values agree with the outputs at the end
of the step (:meth:`.session.Session.disagreement`); a failure after ``loop_iterations`` tries.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from . import saved_state
from .errors import ConfigError, CosimError, FmiCallError
from .fmu import Instance
from .grid import Grid
from .ports import REAL, Port
from .result import Failure, Result, failure_of
from .session import NotConverged, Session
from .stepping import CallFailed, call, read
from .system import System
from .table_feed import TableFeed


@dataclass
class Snapshot:
    """Saved FMU states of every instance, and the master's own state at that step: the exchanged
    outputs (Real ones in ``outputs``, those of the other kinds in ``others``)."""

    step: int
    rows: int
    states: dict[str, object]
    outputs: dict[str, list[float]]
    others: dict[str, dict[str, list[object]]] = field(default_factory=dict)


def _reals(port: Port) -> list[float]:
    return list(port.outputs[REAL].values) if REAL in port.outputs else []


class FixedStepping:
    """``master``'s FMUs over ``[start_time, stop_time]`` in steps of ``master.step``: :meth:`advance`
    steps, :meth:`save`/:meth:`restore` roll every FMU back together.

    Made by :meth:`.master.Master.start`, which instantiates and initializes the FMUs (row 0 recorded);
    the steps are those of :class:`.grid.Grid`, the last one landing on the stop time.

    Parameters
    ----------
    master : System
        The checked system (a :class:`.master.Master`).
    start_time : float
        The start of the run [s].
    stop_time : float
        The end of the run [s], after ``start_time``.
    reuse : dict[str, Instance] or None, optional
        Instances of an earlier session of this system by name, reset instead of instantiated again.

    Raises
    ------
    ConfigError
        Before any FMU is instantiated, for a grid it cannot run (too many steps, a step below the
        time resolution, a last step shorter than ``h`` with an FMU that cannot take variable steps,
        rows beyond the memory), one line.
    FmiCallError
        For a failed call of the set-up (what was instantiated is freed).
    """

    def __init__(self, master: System, start_time: float, stop_time: float,
                 reuse: dict[str, Instance] | None = None) -> None:
        self.master, self.start_time, self.h = master, start_time, master.step
        try:
            self.grid = Grid.of(start_time, stop_time, master.step)
        except ValueError as exc:
            raise ConfigError(str(exc), "step") from None
        if self.grid.last != self.h:
            fixed = [c.name for c in master.components
                     if not c.fmu.model_description.coSimulation.canHandleVariableCommunicationStepSize]
            if fixed:
                raise ConfigError(f"step {self.h!r} s does not divide the run from {start_time!r} to {stop_time!r} s "
                                  f"(the last step would be {self.grid.last!r} s) and {fixed[0]} cannot take a "
                                  f"variable step (canHandleVariableCommunicationStepSize is false): give a step "
                                  f"that divides the run", "step")
        self.total_steps = self.grid.n
        self.k = 0
        table = None
        if master.inputs is not None:
            held = [c for c, (i, v) in zip(master.inputs.columns, master.table_targets, strict=False)
                    if master.variable(i, v).variability == "discrete"]  # fmpy holds discrete Reals too
            table = TableFeed(master.inputs, master.table_targets, [master.type_of(*t) for t in master.table_targets],
                              held, master.interpolation, self.grid)
        rows = -(-self.total_steps // master.record_every) + 1
        self.session = Session(master, start_time, stop_time, rows,
                               f"stop time {self.grid.stop:g} s with step {self.h:g} s", table=table, reuse=reuse)
        self._stepper = self.session.stepper()
        self._step = self._stepper.step

    # -- the session's state -------------------------------------------------------------------------
    @property
    def time(self) -> float:
        """[s] The current communication point, ``t_k`` of :class:`.grid.Grid`."""
        return self.grid.time(self.k)

    @property
    def rows(self) -> int:
        """The rows recorded so far (row 0 after the initialization among them)."""
        return self.session.recorder.rows

    @property
    def failure(self) -> Failure | None:
        """What ended the run early, ``None`` while it runs (a restore clears it)."""
        return self.session.failure

    @property
    def error(self) -> str | None:
        return None if self.session.failure is None else self.session.failure.message

    @property
    def stopped_by(self) -> str | None:
        """The instance that asked to end the run, else ``None``."""
        return self.session.stopped_by

    @property
    def order(self) -> list[Port]:
        return self.session.order

    @property
    def instances(self) -> dict[str, Instance]:
        return self.session.instances

    # -- stepping ------------------------------------------------------------------------------------
    def advance(self, n: int, progress: Callable[[int], None] | None = None) -> bool:
        """Take up to ``n`` steps (not past the stop time), a row recorded every ``record_every`` steps.

        Parameters
        ----------
        n : int
            The most steps to take.
        progress : Callable[[int], None] or None, optional
            Told ``progress(m)`` every ~1 % of the run's steps, ``m`` the steps since the last call.

        Returns
        -------
        bool
            False if the run ended: an FMU call failed or a loop did not converge (``failure``), or an
            FMU asked to stop (``stopped_by``); True otherwise (also at the stop time).

        Raises
        ------
        ConfigError
            If the session is closed.
        """
        s = self.session
        s.live("Session.advance")
        if s.failure is not None or s.stopped_by is not None:
            return False
        step = self._iterated if self.master.loop_iterations else self._step
        start, h, every, stop = self.start_time, self.h, self.master.record_every, self.grid.stop
        final, last_h = self.total_steps, self.grid.last
        before_last = final - 1
        # the rows are preallocated (never grown): their times and buffers written here directly
        recorder, reads = s.recorder, s.reads
        times, rows = recorder.times, recorder.rows
        store = recorder.store if recorder.buffers else None
        load = s.table.load if s.table is not None else None
        report_every = max(1, final // 100) if progress is not None else 0
        k, last = self.k, min(final, self.k + n)
        t = hk = 0.0
        try:
            while k < last:
                t, hk = start + k * h, (h if k < before_last else last_h)  # grid.time(k), grid.size(k)
                if load is not None:
                    load(k)
                step(t, hk)
                k += 1
                if k % every == 0 or k == final:
                    times[rows] = stop if k == final else start + k * h
                    if reads:
                        read(reads)
                    if store is not None:
                        store(rows)
                    rows += 1
                if report_every and k % report_every == 0:
                    progress(report_every)  # type: ignore[misc]
        except CallFailed as exc:
            self.k, recorder.rows = k, rows
            s.end(exc, t, hk)
            return False
        except FmiCallError as exc:  # the states of a loop iteration refused
            s.failure, self.k, recorder.rows = failure_of(exc), k, rows
            return False
        except NotConverged as exc:
            s.failure, self.k, recorder.rows = Failure(str(exc), t), k, rows
            return False
        self.k, recorder.rows = k, rows
        return True

    def _iterated(self, t: float, h: float) -> None:
        """One Gauss-Seidel step repeated from the saved FMU states until the fed-back values agree with
        the outputs at the end of the step (``loop_tolerance``); ``NotConverged`` after ``loop_iterations``."""
        s, m = self.session, self.master
        states = s.take_states(t)
        worst: float | None = None
        try:
            for _ in range(m.loop_iterations):
                before = [src[i] for src, i in s.feedback]
                self._step(t, h)
                worst = s.disagreement(before)
                if worst is None:
                    return
                s.set_states(s.order, states)
            raise NotConverged(f"the loop did not converge at t = {t:.9g} s in {m.loop_iterations} "
                               f"iterations (the fed-back values still change by {worst:.3g} relative, "
                               f"loop_tolerance {m.loop_tolerance:g})")
        finally:
            s.free_states(states, t)

    # -- rollback ------------------------------------------------------------------------------------
    def save(self) -> Snapshot:
        """The FMU state of every instance (fmi2GetFMUstate) and the master's buffers.

        From here on every step tells the FMUs that an earlier state may be set again
        (``noSetFMUStatePriorToCurrentPoint`` false: it said true, and a restore of this snapshot then
        broke that promise).

        Returns
        -------
        Snapshot
            The states at the current step, for :meth:`restore`, :meth:`serialize` and :meth:`free`.

        Raises
        ------
        FmiCallError
            If an FMU refuses ``fmi2GetFMUstate`` (the states taken before it are freed).
        ConfigError
            If the session is closed.
        """
        s = self.session
        s.live("Session.save")
        self._stepper.no_set_prior = 0
        return Snapshot(self.k, self.rows, s.take_states(self.time), {p.name: _reals(p) for p in s.order},
                        {p.name: {k.name: list(b.values) for k, b in p.outputs.items() if k is not REAL}
                         for p in s.order})

    def restore(self, snapshot: Snapshot) -> None:
        """Roll every FMU and the recorded rows back to ``snapshot`` (fmi2SetFMUstate), all or nothing.

        An FMU may refuse its state only here (ours accept any bytes at fmi2DeSerializeFMUstate and
        check them when set), so the FMUs set before a refusal are set back to their current state and
        the session is unchanged. If setting one back fails too, the FMUs are at different times: the
        session keeps that as its ``failure`` and takes no more steps. A restore clears the session's
        ``failure`` and ``stopped_by``.

        Parameters
        ----------
        snapshot : Snapshot
            From :meth:`save` or :meth:`deserialize` of this session, not freed.

        Raises
        ------
        ConfigError
            If ``snapshot`` does not fit this run (its step, or its rows beyond the recording buffers),
            or the session is closed.
        FmiCallError
            If an FMU refuses its state (one line).
        CosimError
            If the snapshot was restored but the states it replaced were not all freed.
        """
        s = self.session
        s.live("Session.restore")
        try:
            self._check_fits(snapshot.step, snapshot.rows)
        except ValueError as exc:
            raise ConfigError(f"snapshot refused: {exc}", "snapshot") from None
        current = s.take_states(self.time)
        refusal: FmiCallError | None = None
        try:
            for j, port in enumerate(s.order):
                try:
                    call(port.inst, "fmi2SetFMUstate", port.inst.slave.setFMUstate, snapshot.states[port.name])
                except CallFailed as exc:
                    refusal = s.call_error(exc, self.time, self._set_back(s.order[:j], current))
                    break
        finally:
            unfreed = s.free_states(current, self.time)
        if refusal is not None:
            raise FmiCallError(f"snapshot refused: {refusal}{unfreed}", refusal.instance, refusal.call,
                               refusal.status, refusal.time)
        for port in s.order:
            if REAL in port.outputs:
                port.outputs[REAL].values[:] = snapshot.outputs[port.name]
            for kind, buffer in port.outputs.items():
                if kind is not REAL:
                    buffer.values[:] = snapshot.others[port.name][kind.name]
        self.k, s.recorder.rows, s.failure, s.stopped_by = snapshot.step, snapshot.rows, None, None
        if unfreed:
            raise CosimError(f"snapshot restored at t = {self.time:.9g} s, but the states it replaced were not all "
                             f"freed{unfreed}")

    def _set_back(self, ports: list[Port], current: dict[str, object]) -> str:
        """Set ``ports`` back to their ``current`` states after a refusal: ``""``, or the failures
        described (then the FMUs are at different times: kept as the session's ``failure``)."""
        s, failed = self.session, ""
        for port in ports:
            try:
                call(port.inst, "fmi2SetFMUstate", port.inst.slave.setFMUstate, current[port.name])
            except CallFailed as exc:
                failed += f"; then setting it back failed: {s.describe(exc, self.time)}"
        if failed:
            s.failure = Failure(f"the FMUs are at different times after a failed restore{failed}", self.time)
        return failed

    def free(self, snapshot: Snapshot) -> None:
        """fmi2FreeFMUstate of every state of ``snapshot`` (all are tried).

        Parameters
        ----------
        snapshot : Snapshot
            From :meth:`save` or :meth:`deserialize`; not to be restored afterwards.

        Raises
        ------
        CosimError
            If one fails (all the others are freed still); a :class:`~.errors.ConfigError` if the
            session is closed.
        """
        s = self.session
        s.live("Session.free")
        unfreed = s.free_states(snapshot.states, self.time)
        if unfreed:
            raise CosimError(f"snapshot not wholly freed{unfreed}")

    def serialize(self, snapshot: Snapshot) -> bytes:
        """``snapshot`` as bytes (fmi2SerializeFMUstate per FMU), to restore in another session.

        Parameters
        ----------
        snapshot : Snapshot
            From :meth:`save` of this session.

        Returns
        -------
        bytes
            The step, its time, the step size, the exchanged Real outputs and every FMU's serialized
            state (:mod:`.saved_state`), for :meth:`deserialize`.

        Raises
        ------
        ConfigError
            If an FMU exchanges values other than Real (the serialized form holds Real ones), or the
            session is closed.
        FmiCallError
            If an FMU refuses ``fmi2SerializeFMUstate``.
        """
        s = self.session
        s.live("Session.serialize")
        self._real_only("serialize")
        try:
            blobs = {p.name: bytes(call(p.inst, "fmi2SerializeFMUstate", p.inst.slave.serializeFMUstate,  # type: ignore[call-overload]
                                        snapshot.states[p.name])) for p in s.order}
        except CallFailed as exc:
            raise s.call_error(exc, self.time) from None
        return saved_state.encode(saved_state.SavedState(snapshot.step, self.grid.time(snapshot.step), self.h,
                                                         snapshot.outputs, blobs))

    def deserialize(self, data: bytes) -> Snapshot:
        """A snapshot of this session's FMUs from :meth:`serialize`'s bytes; restoring it continues the
        saved run, the recorded rows after the current ones.

        Parameters
        ----------
        data : bytes
            From :meth:`serialize` of any session of the same system and step. Untrusted:
            :func:`.saved_state.decode` bounds and checks it, then it must fit this session
            (components, outputs, step and time on this run's grid, room for the rows).

        Returns
        -------
        Snapshot
            For :meth:`restore` (and :meth:`free`).

        Raises
        ------
        ConfigError
            If ``data`` is refused (one line), an FMU exchanges values other than Real, or the session
            is closed; the session and its FMUs are unchanged.
        FmiCallError
            If an FMU refuses ``fmi2DeSerializeFMUstate`` (the states made before it are freed).
        """
        s = self.session
        s.live("Session.deserialize")
        self._real_only("deserialize")
        try:
            saved = saved_state.decode(data)
            self._check_fits(saved.step, self.rows)
            self._check_matches(saved)
        except ValueError as exc:
            raise ConfigError(f"serialized master state refused: {exc}", "data") from None
        states: dict[str, object] = {}
        for port in s.order:
            try:
                states[port.name] = call(port.inst, "fmi2DeSerializeFMUstate", port.inst.slave.deSerializeFMUstate,
                                         saved.blobs[port.name])
            except CallFailed as exc:
                refused = s.call_error(exc, self.time)
                raise FmiCallError(f"serialized master state refused: {refused}{s.free_states(states, self.time)}",
                                   refused.instance, refused.call, refused.status, refused.time) from None
        self._stepper.no_set_prior = 0  # a state that may be set again, as after save
        return Snapshot(saved.step, self.rows, states, saved.outputs)

    def _real_only(self, what: str) -> None:
        """``ConfigError`` if an FMU exchanges values other than Real: the serialized form holds Real ones."""
        other = next((f"{p.name} exchanges {k.name} values" for p in self.order for k in p.outputs if k is not REAL),
                     None)
        if other:
            raise ConfigError(f"{what}: {other}; only sessions that exchange Real values alone can be serialized")

    def _check_matches(self, saved: saved_state.SavedState) -> None:
        """``ValueError`` unless ``saved`` has this session's components, output counts, step size and
        the time of its step on this run's grid."""
        names = sorted(p.name for p in self.order)
        for field_name, got in (("outputs", saved.outputs), ("states", saved.blobs)):
            if sorted(got) != names:
                raise ValueError(f"{field_name} has the components {sorted(got)} (this session has {names})")
        for port in self.order:
            if len(saved.outputs[port.name]) != len(_reals(port)):
                raise ValueError(f"outputs[{port.name!r}] has {len(saved.outputs[port.name])} values "
                                 f"(this session exchanges {len(_reals(port))})")
        if saved.h != self.h:
            raise ValueError(f"h = {saved.h!r} differs from this session's step {self.h!r} s")
        if saved.time != self.grid.time(saved.step):
            raise ValueError(f"time = {saved.time!r} at step {saved.step} differs from this session's "
                             f"t_{saved.step} = {self.grid.time(saved.step)!r} s")

    def _check_fits(self, step: int, rows: int) -> None:
        """``ValueError`` unless ``step`` is a step of this run and the rows recorded from there to the
        stop time, after ``rows`` rows, fit the recording buffers."""
        n, every, room = self.total_steps, self.master.record_every, self.session.recorder.capacity
        if isinstance(step, bool) or not isinstance(step, int) or not 0 <= step <= n:
            raise ValueError(f"step = {step!r} is out of range (must be an integer from 0 to {n}, the steps of this "
                             f"run)")
        # the rows advance records after step: one at each multiple of every up to n, and one at n itself
        # unless n is such a multiple or the step is n already (its row is recorded; counting it again
        # refused restoring a snapshot saved at the end)
        more = n // every - step // every + (n % every != 0 and step < n)
        if not isinstance(rows, int) or not 1 <= rows <= room - more:
            raise ValueError(f"{rows!r} recorded rows and {more} more from step {step} exceed the "
                             f"{room} rows of this run")

    # -- the end -------------------------------------------------------------------------------------
    def result(self) -> Result:
        """The run so far.

        Returns
        -------
        Result
            The rows recorded, the steps taken, the ``failure`` or ``stopped_by`` that ended the run, the logs.
        """
        return self.session.result(self.k)

    def close(self) -> None:
        """Terminate and free every instance this session created (once); the logs are kept."""
        self.session.close()
