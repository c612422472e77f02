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
    """The checked :class:`.system.System` (its arguments, its ``ConfigError``), run in fixed steps:
    :meth:`run` to the end, :meth:`start` a :class:`.fixed.FixedStepping` to step, save and restore."""

    def run(self, stop_time: float, start_time: float = 0.0, progress: Callable[[int], None] | None = None,
            stop: Callable[[], bool] | None = None) -> Result:
        """Simulate ``[start_time, stop_time]`` in fixed steps; ``progress(n)`` is told every ~1 % of the steps.

        A failed FMI call during the steps ends the run with ``Result.failure`` set and the rows
        recorded so far; a refused start value or initialization raises the error. ``stop()`` is asked
        every :data:`CHUNK` steps; when it says true the run ends there with the rows so far
        (``Result.steps`` short of the run's, no failure): how the command line stops on Ctrl-C (a
        ``KeyboardInterrupt`` raised in the loop would lose the rows, and raised inside an FMU's Python
        code it becomes an fmi2Fatal status)."""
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
        """Instantiate (or, with ``reuse``, reset) and initialize every FMU: a fixed-step session."""
        return FixedStepping(self, start_time, stop_time, reuse)
