"""The co-simulation master: any FMI 2.0 Co-Simulation FMUs joined by named connections, with inputs
from a time table, every variable type, loops and rollback; :class:`Master` is the checked system and
its options, stepped by :mod:`.fixed` (a fixed step) or :mod:`.controlled` (accuracy-controlled steps)
over one :class:`.session.Session`.

One readable loop in the manner of fmpy's ``simulation.py``, on fmpy's low-level ``FMU2Slave``: fmpy
loads, instantiates and initializes; the loop calls the fmi2 functions directly with value references
batched per FMU and kind and preallocated ctypes buffers (:mod:`.ports`): per FMU and step one
``fmi2Set<kind>`` per kind of its inputs, one ``fmi2DoStep`` and one ``fmi2Get<kind>`` per kind of its
connected outputs (:mod:`.stepping`). Variables that are only recorded are read when a row is recorded.

Ordering, at the communication point ``t_k``:

* ``gauss-seidel`` (default): the FMUs step one after the other in the order given; before its step
  each FMU's inputs are set from the latest outputs, which for FMUs already stepped are those at
  ``t_k+1``. With the order ``[plant, controller]`` the controller's step sees the plant's new angle,
  so the torque the plant uses over ``[t_k, t_k+1]`` was computed from the angle at ``t_k``. A cycle
  of direct feedthrough (an *algebraic loop*, :mod:`.dependencies`) has no such order and is refused
  unless ``loop_iterations`` is given: then each step is repeated from the saved FMU states until the
  fed-back values agree with the outputs at the end of the step (:mod:`.fixed`);
* ``jacobi``: every FMU's inputs are set from the outputs read after the previous step, then every
  FMU steps (libcosim's fixed-step algorithm): outputs with direct feedthrough lag one step, so a loop
  needs no iteration.

Row 0 holds the outputs after initialization and the initial exchange: Gauss-Seidel propagates the
outputs through the connections in order until they are consistent (as many passes as
:func:`.dependencies.exchange_passes` counts; a loop iterates as above); Jacobi transfers them once and
reads the outputs again. For one FMU either is fmpy's first row. Time-table inputs (:mod:`.inputs`) are
set at ``t0`` in initialization mode and at each ``t_k`` before the step (fmpy's ``input=`` rule).

An FMU that asks to end the simulation ends the run cleanly (the stop-request rule of
:mod:`.session`); ``Result.stopped_by`` names it.
"""
from __future__ import annotations

from collections.abc import Callable

from .fixed import FixedStepping
from .fmu import Instance
from .result import Result
from .system import Algorithm, Component, System

__all__ = ["CHUNK", "Algorithm", "Component", "Master"]

#: Steps between two looks at ``stop`` in :meth:`Master.run` (about 20 ms of our closed loop).
CHUNK = 2000


class Master(System):
    """The checked system, run in fixed steps: :meth:`run` to the end, :meth:`start` a
    :class:`.fixed.FixedStepping` to step, save and restore.

    Every argument is checked here (:class:`.system.System`), before any FMU is instantiated; what the
    orderings, loops and inputs mean: the module docstring.

    Parameters
    ----------
    components : Iterable[Component]
        The FMU instances, in the Gauss-Seidel stepping order; their names must be unique.
    connections : Iterable[tuple[str, str]]
        ``("a.y", "b.u")`` pairs, an output to an input of the same type; an input is fed at most once.
    step : float
        The communication step [s], finite and > 0.
    algorithm : Algorithm or str, optional
        ``"gauss-seidel"`` (default) or ``"jacobi"``.
    start_values : Mapping[str, object] or None, optional
        Values of parameters and inputs by ``instance.variable``, of the variable's type
        (:func:`.values.start_value`), set in initialization mode.
    record : Iterable[str], optional
        The ``instance.variable`` names recorded (any variable, each once); the connected outputs are
        read after every step anyway.
    record_every : int, optional
        A row every ``record_every`` steps (an integer >= 1), and one at the stop time.
    inputs : InputTable or None, optional
        A time table feeding inputs (:mod:`.inputs`), none of them also connected.
    interpolation : str, optional
        ``"linear"`` (default) or ``"hold"``, of the table's Real columns; the others always hold.
    loop_iterations : int, optional
        Tries of the fixed-point iteration of an algebraic loop (Gauss-Seidel), 0 to 1000; 0 (default)
        refuses a loop, and a system without one refuses iterations; needs FMUs that can get and set
        their state.
    loop_tolerance : float, optional
        The iteration's convergence test, relative to ``max(1, |value|)``, in (0, 1).
    integer_to_real : bool, optional
        Whether an Integer output may feed a Real input.

    Raises
    ------
    ConfigError
        For any argument out of range or inconsistent with the FMUs (one line naming it).
    """

    def run(self, stop_time: float, start_time: float = 0.0, progress: Callable[[int], None] | None = None,
            stop: Callable[[], bool] | None = None) -> Result:
        """Simulate ``[start_time, stop_time]`` in fixed steps.

        A failed FMI call during the steps ends the run with ``Result.failure`` set and the rows
        recorded so far; a refused start value or initialization raises the error.

        Parameters
        ----------
        stop_time : float
            The end of the run [s], after ``start_time``.
        start_time : float, optional
            The start of the run [s].
        progress : Callable[[int], None] or None, optional
            Told ``progress(n)`` every ~1 % of the steps, ``n`` the steps since the last call.
        stop : Callable[[], bool] or None, optional
            Asked every :data:`CHUNK` steps; when it says true the run ends there with the rows so far
            (``Result.steps`` short of the run's, no failure): how the command line stops on Ctrl-C (a
            ``KeyboardInterrupt`` raised in the loop would lose the rows, and raised inside an FMU's
            Python code it becomes an fmi2Fatal status).

        Returns
        -------
        Result
            The rows, the steps taken, the ``failure`` or ``stopped_by`` that ended the run early, the logs.

        Raises
        ------
        ConfigError
            For a grid the run cannot take (:class:`.fixed.FixedStepping`).
        FmiCallError
            For a failed call before the steps (instantiation, a start value, initialization).
        FmuError
            For an FMU whose binary does not load or whose ``fmi2Instantiate`` fails.
        """
        session = self.start(stop_time, start_time)
        try:
            while session.k < session.total_steps and not (stop is not None and stop()):
                if not session.advance(CHUNK, progress):
                    break
        finally:
            session.close()
        return session.result()

    def start(self, stop_time: float, start_time: float = 0.0,
              reuse: dict[str, Instance] | None = None) -> FixedStepping:
        """Instantiate (or, with ``reuse``, reset) and initialize every FMU: a fixed-step session.

        Parameters
        ----------
        stop_time : float
            The end of the run [s], after ``start_time``.
        start_time : float, optional
            The start of the run [s].
        reuse : dict[str, Instance] or None, optional
            Instances of an earlier session of this system by name, reset (``fmi2Reset``) instead of
            instantiated again; the caller frees them.

        Returns
        -------
        FixedStepping
            At ``start_time`` with row 0 recorded; close it when done.

        Raises
        ------
        ConfigError
            For a grid the run cannot take (:class:`.fixed.FixedStepping`).
        FmiCallError
            For a failed call of the set-up (what was instantiated is freed).
        FmuError
            For an FMU whose binary does not load or whose ``fmi2Instantiate`` fails.
        """
        return FixedStepping(self, start_time, stop_time, reuse)
