"""The co-simulation of the ball-screw drive on FMI 2.0, and a general FMI 2.0 master.

The names a user needs::

    from ballscrew_cosim.cosim import simulate_system, read_ssp, Scenario, run_loop

* any FMI 2.0 Co-Simulation FMUs: :func:`simulate_system` (the rows) and :func:`run_system` (the
  :class:`Result`), on :class:`FmuFile` files; :class:`Master` and :class:`Component` below them;
* an SSP 1.0 archive: :func:`read_ssp`, an :class:`SspSystem` whose :meth:`~SspSystem.system` is a
  :class:`System` (``simulate_system(**system.arguments(step=1e-4))``);
* the ball-screw loop: a :class:`Scenario` run by :func:`run_loop` into a :class:`RunReport`, with
  the plant presets :data:`PRESETS` (:func:`preset`) and the parameter types :class:`PlantParams`,
  :class:`ControllerParams`;
* the errors: :class:`FmuError` (a refused argument or FMU), :class:`CosimError` (a failed FMI call or
  an unconverged loop).

Layers below: ``fmi/`` (the general master), ``files/`` (tables, atomic writes), ``loop/`` (the
ball-screw closed loop), ``studies/`` (paper, interop, sweep, bench) and ``cli/`` (``ballscrew``).
"""
from ..model.control import ControllerParams
from ..model.params import PRESETS, PlantParams, preset
from .fmi.fmu import FmuError, FmuFile
from .fmi.master import Component, CosimError, Master, Result
from .fmi.simulate import run_system, simulate_system
from .fmi.ssp_reader import SspSystem, read_ssp
from .fmi.system import System
from .loop.run import RunReport, run_loop
from .loop.scenario import Scenario

__all__ = ["PRESETS", "Component", "ControllerParams", "CosimError", "FmuError", "FmuFile", "Master", "PlantParams",
           "Result", "RunReport", "Scenario", "SspSystem", "System", "preset", "read_ssp", "run_loop", "run_system",
           "simulate_system"]
