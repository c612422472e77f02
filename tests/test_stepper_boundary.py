"""The stepper started in stick on the boundary ``p = +/-theta0``, against the Radau reference.

Every combination of: side (``p = +theta0`` or ``-theta0``); velocity exactly 0, tiny inward
(1e-300, 1e-20, 1e-12 rad/s) or tiny outward (1e-20, 1e-12 rad/s); a held outward torque below
(0.5x), at (1x) and above (2x) the breakaway torque ``Kr*(1+A)*theta0``, and a held inward torque
(-1x). Exactly at breakaway with an inward velocity the answer depends on rounding (the equilibrium
``p = -theta0`` is approached with a velocity below any tolerance), so that torque is combined with
velocity 0 and outward velocities only.

The reproducer of the suppressed breakaway (issue 15) is the case ``undamped``, ``-theta0``,
velocity 1e-20 inward, torque 2x: the stepper returned ``theta = 0`` in stick for the whole step;
the exact answer breaks away at once (theta = -5e-6 rad after 0.01 s).

Tolerances: theta to ``THETA_TOL * max(max |theta_ref|, theta0)`` (achieved: below 1e-11),
omega to ``THETA_TOL * max(max |omega_ref|, theta0/h)``, the stick/slip flags and the switch
counts equal.
"""
import math
from itertools import pairwise

import numpy as np
import pytest

from ballscrew_cosim.model.params import PRESETS, PlantParams
from ballscrew_cosim.model.plant import Mode, Plant, PlantState
from tests.reference_hybrid import simulate

THETA_TOL = 1e-9
STEPS = 5

#: (parameters, step h [s]): the reproducer's undamped set, and both presets.
CASES = {
    "undamped": (PlantParams(J=0.01, B=0.0, Br=0.0, Kr=1.0, theta0=1e-3, A=0.0), 1e-2),
    "dual-mode": (PRESETS["dual-mode"], 1e-3),
    "table1": (PRESETS["table1"], 1e-4),
}
VELOCITIES = {"rest": 0.0, "in-1e-300": -1e-300, "in-1e-20": -1e-20, "in-1e-12": -1e-12,
              "out-1e-20": 1e-20, "out-1e-12": 1e-12}  # sign: + is outward
TORQUES = {"below": 0.5, "at": 1.0, "above": 2.0, "inward": -1.0}  # x breakaway, + is outward


def _combinations():
    for case in CASES:
        for side in (1.0, -1.0):
            for vname, v in VELOCITIES.items():
                for tname, m in TORQUES.items():
                    if tname == "at" and v < 0.0:
                        continue
                    yield pytest.param(case, side, v, m, id=f"{case}-{'+' if side > 0 else '-'}theta0-{vname}-{tname}")


@pytest.mark.parametrize("case, side, outward_velocity, multiple", list(_combinations()))
def test_stick_on_boundary_matches_reference(case, side, outward_velocity, multiple):
    P, h = CASES[case]
    torque = side * multiple * P.breakaway_torque
    omega0 = side * outward_velocity
    if multiple == 1.0 and omega0 == 0.0:
        # At rest on the boundary under exactly the breakaway torque: an equilibrium, which the
        # reference cannot hold (its boundary event fires on a state that rests on it), so the
        # reference here is the exact solution: nothing moves, in stick.
        ref = {"theta": np.zeros(STEPS + 1), "omega": np.zeros(STEPS + 1),
               "sticking": np.ones(STEPS + 1), "switches": np.zeros(STEPS + 1, dtype=int)}
    else:
        ref = simulate(P.as_dict(), [torque] * STEPS, h, omega_start=omega0, p_start=side * P.theta0)
    plant = Plant(P)
    state = PlantState(0.0, omega0, side * P.theta0, Mode.STICK)
    states = [plant.settle(state, torque)]
    for _ in range(STEPS):
        states.append(plant.settle(plant.advance(states[-1], torque, h), torque))
    theta = np.array([s.theta for s in states])
    omega = np.array([s.omega for s in states])
    sticking = np.array([1.0 if s.mode == Mode.STICK else 0.0 for s in states])
    theta_scale = max(float(np.max(np.abs(ref["theta"]))), P.theta0)
    omega_scale = max(float(np.max(np.abs(ref["omega"]))), P.theta0 / h)
    # The reference cannot resolve the turn of an inward start (an excursion of p far below its
    # atol): it breaks away at t = 0 as if the velocity were 0, so it is uncertain by that
    # velocity's effect, |omega0| in omega and |omega0|*t in theta (the stepper resolves the turn:
    # see test_inward_start_turns_exactly for the exact values).
    t = np.arange(STEPS + 1) * h
    where = f"stepper {states[-1]}, reference theta {ref['theta'][-1]!r} omega {ref['omega'][-1]!r}"
    assert np.all(np.abs(theta - ref["theta"]) <= THETA_TOL * theta_scale + 2.0 * abs(omega0) * t), where
    assert np.all(np.abs(omega - ref["omega"]) <= THETA_TOL * omega_scale + 2.0 * abs(omega0)), where
    assert np.array_equal(sticking, ref["sticking"]), f"flags {sticking} vs {ref['sticking']}"
    switches = sum(1 for a, b in pairwise(states) if (a.mode == Mode.STICK) != (b.mode == Mode.STICK))
    switches += int(state.mode != states[0].mode)
    assert switches == ref["switches"][-1], f"{switches} switches vs the reference's {ref['switches'][-1]}"


def test_reproducer_breaks_away_at_once():
    """The issue's reproducer, against its exact value: slip from t = 0, theta = -u*h**2/(2*J)
    net of the Coulomb torque: (u + Kr*theta0)*h**2/(2*J) = -0.001*1e-4/0.02 = -5e-6 rad."""
    P, h = CASES["undamped"]
    end = Plant(P).advance(PlantState(0.0, 1e-20, -P.theta0, Mode.STICK), -0.002, h)
    assert end.mode == Mode.SLIP_NEG
    assert math.isclose(end.theta, -5e-6, rel_tol=1e-12), end


@pytest.mark.parametrize("v0", [1e-300, 1e-20, 1e-12, 1e-9])
def test_inward_start_turns_exactly(v0):
    """Undamped stick mode (``B = Br = 0``, ``K = 1``, ``J = 0.01``) at ``p = -theta0`` with an inward
    velocity ``v0`` under ``u = -2*Kr*theta0``: p turns after ``v0*J/(Kr*theta0)`` and comes back to
    ``-theta0`` with the velocity ``-v0`` (a mirror image in time, the spring force being constant
    to first order over so short an excursion, error ``O(v0**3)``), then slips under the net torque
    ``u + Kr*theta0``: ``omega(h) = -v0 + a*(h - 2*t_turn)``, ``theta(h) = -v0*(h - 2*t_turn) +
    a*(h - 2*t_turn)**2/2`` with ``a = (u + Kr*theta0)/J``."""
    P, h = CASES["undamped"]
    u = -2.0 * P.Kr * P.theta0
    a = (u + P.Kr * P.theta0) / P.J
    t_turn = v0 * P.J / (P.Kr * P.theta0)
    tau = h - 2.0 * t_turn
    end = Plant(P).advance(PlantState(0.0, v0, -P.theta0, Mode.STICK), u, h)
    assert end.mode == Mode.SLIP_NEG
    assert math.isclose(end.omega, -v0 + a * tau, rel_tol=1e-13), end
    assert math.isclose(end.theta, -v0 * tau + 0.5 * a * tau * tau, rel_tol=1e-13), end
