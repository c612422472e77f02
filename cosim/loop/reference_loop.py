"""The closed loop run on the ``model`` classes directly, without FMI: the same algorithm as the
master with the same arithmetic, so that the FMU co-simulation can be checked against it exactly and
the cost of the physics alone can be measured."""
from __future__ import annotations

import math

import numpy as np

from ...model.control import Reference
from ...model.plant import Mode, Plant, PlantState
from ...model.trajectories import make_profile
from ..fmi.grid import Grid
from ..fmi.master import Algorithm
from .scenario import Scenario


class Diverged(Exception):
    """The closed loop diverged: the controller's torque is not finite. :meth:`~..model.plant.Plant.advance`
    takes only a finite torque (the plant FMU refuses any other input, fmi2Discard); fed one, the direct
    loop went on with NaN states to the end (with complex stick-mode eigenvalues ``math.floor(nan)``
    of the velocity-zero search raises ``ValueError``)."""


def run_direct(scenario: Scenario) -> np.ndarray:
    """Columns ``time, x_ref, x, torque, sticking, w0..w3`` at every communication point.

    The controller is the one the scenario's start values give the controller FMU
    (:meth:`~..model.system.LoopSetup.make_controller`: the ``ControllerParams`` defaults, the mode,
    the adaptation gains, Eq. 14 coefficients as initial w); scenarios with ``overrides`` are refused.
    :class:`Diverged` at the first torque that is not finite."""
    if scenario.overrides:
        raise ValueError(f"run_direct takes no overrides (got {sorted(scenario.overrides)})")
    design, params = scenario.design(), scenario.plant_params()
    controller = scenario.make_controller()
    profile = make_profile(scenario.profile, scenario.amplitude, scenario.time_scale)
    plant, state = Plant(params), PlantState()
    lead, h = design.lead, scenario.step

    def ref_at(t: float) -> Reference:
        x, v, a = profile.evaluate(t)
        return Reference(x / lead, v / lead, a / lead)

    grid = Grid.of(0.0, scenario.stop_time, h)  # the master's communication points
    out = np.zeros((grid.n + 1, 9))
    ref = ref_at(0.0)
    theta_in = state.theta  # the controller's input
    u = _finite(controller.torque(ref, theta_in), 0.0)
    gauss_seidel = Algorithm(scenario.algorithm) is Algorithm.GAUSS_SEIDEL
    t = 0.0
    out[0] = (t, lead * ref.theta, lead * state.theta, u, 1.0, *controller.state.psi)
    for k in range(1, grid.n + 1):
        h = grid.size(k - 1)
        state = plant.advance(state, u, h)
        if gauss_seidel:
            theta_in = state.theta
        ref = ref_at(t + h)
        controller.advance(ref, theta_in, h)
        t = grid.time(k)
        u = _finite(controller.torque(ref, theta_in), t)
        if not gauss_seidel:
            theta_in = state.theta
        out[k] = (t, lead * ref.theta, lead * state.theta, u, float(state.mode == Mode.STICK),
                  *controller.state.psi)
    return out


def _finite(torque: float, t: float) -> float:
    """``torque`` [N.m] at ``t`` [s], or :class:`Diverged` if it is not finite."""
    if not math.isfinite(torque):
        raise Diverged(f"torque = {torque!r} at t = {t:.9g} s is not finite: the closed loop diverged")
    return torque
