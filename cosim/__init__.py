"""The co-simulation of the ball-screw drive on FMI 2.0, and a general FMI 2.0 master.

The names a user needs::

    from ballscrew_cosim.cosim import simulate_system, read_ssp, Scenario, run_loop

* any FMI 2.0 Co-Simulation FMUs: :func:`simulate_system` (the rows) and :func:`run_system` (the
  :class:`Result`), on :class:`FmuFile` files; :class:`Master` and :class:`Component` below them;
* a system as data: a :class:`SystemSpec` (the arguments of both functions, checked once; its
  :meth:`~SystemSpec.extended` adds to it); an SSP 1.0 archive: :func:`read_ssp`, an :class:`SspSystem`
  whose :meth:`~SspSystem.system` is a :class:`SystemSpec` (``simulate_system(**ssp.arguments(step=1e-4))``);
* the ball-screw loop: a :class:`Scenario` run by :func:`run_loop` into a :class:`RunReport`, with
  the plant presets :data:`PRESETS` (:func:`preset`) and the parameter types :class:`PlantParams`,
  :class:`ControllerParams`;
* the errors: :class:`CosimError` and below it :class:`ConfigError` (a refused argument, naming it),
  :class:`FmuError` (a refused FMU file) and :class:`FmiCallError` (a failed FMI call).

Layers below: ``fmi/`` (the general master), ``files/`` (tables, atomic writes), ``loop/`` (the
ball-screw closed loop), ``studies/`` (paper, interop, sweep, bench) and ``cli/`` (``ballscrew``).
"""
from ..model.control import ControllerParams
from ..model.params import PRESETS, PlantParams, preset
from .fmi.errors import ConfigError, CosimError, FmiCallError, FmuError
from .fmi.fmu import FmuFile
from .fmi.master import Component, Master
from .fmi.result import Failure, Result, Summary
from .fmi.simulate import SystemSpec, run_system, simulate_system
from .fmi.ssp_reader import SspSystem, read_ssp
from .loop.run import RunReport, run_loop
from .loop.scenario import Scenario

__all__ = ["PRESETS", "Component", "ConfigError", "ControllerParams", "CosimError", "Failure", "FmiCallError",
           "FmuError", "FmuFile", "Master", "PlantParams", "Result", "RunReport", "Scenario", "SspSystem", "Summary",
           "SystemSpec", "preset", "read_ssp", "run_loop", "run_system", "simulate_system"]
