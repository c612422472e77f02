"""Invariants of the exact stepper :class:`model.plant.Plant`, property-based (hypothesis).

Random parameter sets within the valid ranges (``J`` in [1e-5, 1e-2] kg.m2, ``B`` in [0, 1] and
``Br`` in [0, 50] N.m.s/rad, ``Kr`` in [0.1, 1e3] N.m/rad, ``theta0`` in [1e-8, 1e-3] rad, ``A`` in
[0, 0.5]; log-uniform where the range spans decades, exact zeros for ``B`` and ``Br``), random
torque sequences of 5-60 held values in +/-5 x the breakaway torque ``Kr*(1+A)*theta0`` of the
drawn parameters (exact zeros, +/- breakaway and +/- Coulomb torque mixed in, optionally with
alternating signs), random steps ``h`` in [1e-6, 0.05] s, starting from rest or from a random
consistent state (stick anywhere in ``|p| <= theta0``, or slip at ``p = +/-theta0``). Checked after
every step:

* the state is finite; ``|p| <= theta0`` exactly (the stepper clamps, no tolerance);
* in slip, ``p == mode*theta0`` and ``|friction_torque| == Kr*theta0`` exactly;
* energy: with the input work ``W_k = sum_j u_j*(theta_{j+1} - theta_j)`` (exact for a held
  torque) and the stored energy ``E_k = J*omega**2/2 + K*p**2/2``, the dissipated energy
  ``D_k = W_k - (E_k - E_0)`` is >= -tol and nondecreasing up to tol, where
  ``tol = 1e-9 * max(max_k sum_j |u_j*(theta_{j+1} - theta_j)|, max_k E_k)``.

Splitting: one step ``h`` under a torque ``u`` equals ``n`` steps of ``h/n`` (``n`` in 2..7), from a
state reached by a random prefix of up to 20 steps: theta to ``1e-9*max(|theta|, theta0)``, omega to
``1e-9*max(|omega|, theta0/h)`` (``theta0/h``: the velocity that covers ``theta0`` in one step), p to
``1e-9*theta0``.

On fixed sequences from rest, ``D_k`` matches the dissipated energy integrated by the independent
Radau reference (``tests/reference_hybrid.py``, default tolerances) to ``1e-6 * max_k |work_k|``.

The explicit ``@example`` cases are failures these properties found (each is commented).
"""
import math

import numpy as np
import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from ballscrew_cosim.model.params import PRESETS, PlantParams
from ballscrew_cosim.model.plant import Mode, Plant, PlantState
from tests.properties import examples
from tests.reference_hybrid import simulate

ENERGY_TOL = 1e-9  # x max(work scale, stored-energy scale)
SPLIT_TOL = 1e-9
DISSIPATION_TOL = 1e-6  # x max |work| of the reference

HYPOTHESIS = examples(500)

DUAL = PRESETS["dual-mode"]
#: Found by these tests; kept as explicit examples (see the comments at their use).
UNDAMPED = PlantParams(J=0.01, B=0.0, Br=0.0, Kr=75.0, theta0=1e-3, A=0.5)
AT_BREAKAWAY = PlantParams(J=1e-3, B=1.0, Br=0.0, Kr=1.0, theta0=1e-4, A=0.125)
UNDAMPED_SOFT = PlantParams(J=0.01, B=0.0, Br=0.0, Kr=1.0, theta0=1e-3, A=0.0)


def _log_uniform(lo: float, hi: float):
    return st.floats(math.log10(lo), math.log10(hi)).map(lambda e: min(max(10.0 ** e, lo), hi))


params_strategy = st.builds(
    PlantParams,
    J=_log_uniform(1e-5, 1e-2),
    B=st.one_of(st.just(0.0), _log_uniform(1e-4, 1.0)),
    Br=st.one_of(st.just(0.0), _log_uniform(1e-4, 50.0)),
    Kr=_log_uniform(0.1, 1e3),
    theta0=_log_uniform(1e-8, 1e-3),
    A=st.floats(0.0, 0.5),
)
step_strategy = _log_uniform(1e-6, 0.05)


def torque_levels(P: PlantParams):
    """A held torque in +/-5 x breakaway, or exactly 0, +/- breakaway or +/- Coulomb torque."""
    special = [0.0, P.breakaway_torque, -P.breakaway_torque, P.coulomb_torque, -P.coulomb_torque]
    return st.one_of(st.floats(-5.0, 5.0).map(lambda m: m * P.breakaway_torque), st.sampled_from(special))


@st.composite
def torque_sequences(draw, P: PlantParams, min_size: int, max_size: int) -> list[float]:
    """Held torque levels, with alternating signs imposed in half of the draws."""
    torques = draw(st.lists(torque_levels(P), min_size=min_size, max_size=max_size))
    if draw(st.booleans()):
        torques = [u if i % 2 == 0 else -u for i, u in enumerate(torques)]
    return torques


@st.composite
def initial_states(draw, P: PlantParams) -> PlantState:
    """Rest, or a consistent state with ``|omega|`` up to 10 x ``theta0*sqrt(K/J)``: stick with any
    ``|p| <= theta0`` and velocity, or slip at ``p = mode*theta0`` moving in the slip direction."""
    mode = draw(st.sampled_from([None, Mode.STICK, Mode.SLIP_POS, Mode.SLIP_NEG]))
    if mode is None:
        return PlantState()
    omega = draw(st.floats(-10.0, 10.0)) * P.theta0 * math.sqrt(P.K / P.J)
    if mode == Mode.STICK:
        p = draw(st.one_of(st.floats(-1.0, 1.0), st.sampled_from([-1.0, 1.0]))) * P.theta0
        return PlantState(0.0, omega, p, mode)
    return PlantState(0.0, mode * abs(omega), mode * P.theta0, mode)


@st.composite
def scenarios(draw):
    """``(params, initial state, torques, h)``."""
    P = draw(params_strategy)
    return P, draw(initial_states(P)), draw(torque_sequences(P, 5, 60)), draw(step_strategy)


def _run(P: PlantParams, start: PlantState, torques, h: float) -> list[PlantState]:
    """States after 0..n steps of ``h`` under the held ``torques``."""
    plant = Plant(P)
    states = [start]
    for u in torques:
        states.append(plant.advance(states[-1], u, h))
    return states


def _dissipated(P: PlantParams, torques, states) -> tuple[np.ndarray, float]:
    """``D_k = W_k - (E_k - E_0)`` for k = 0..n and the scale ``max(sum |u*dtheta|, max E)``."""
    theta = np.array([s.theta for s in states])
    omega = np.array([s.omega for s in states])
    p = np.array([s.p for s in states])
    increments = np.asarray(torques) * np.diff(theta)
    work = np.concatenate(([0.0], np.cumsum(increments)))
    stored = 0.5 * P.J * omega ** 2 + 0.5 * P.K * p ** 2
    scale = max(float(np.sum(np.abs(increments))), float(np.max(stored)))
    return work - (stored - stored[0]), scale


@HYPOTHESIS
@given(scenarios())
# From rest: slip(-), then the Coulomb torque holds the (decaying) slip velocity near -1e-35 rad/s,
# then a smaller torque reverses it: the reversal must be located at the start of the step.
@example((DUAL, PlantState(), [-5.0 * DUAL.breakaway_torque] * 2 + [-DUAL.coulomb_torque] * 4
          + [-0.5 * DUAL.coulomb_torque] * 2, 0.05))
# Sticking at p = theta0 at rest under exactly the breakaway torque (an equilibrium).
@example((DUAL, PlantState(0.0, 0.0, DUAL.theta0, Mode.STICK), [DUAL.breakaway_torque] * 5, 1e-3))
def test_state_invariants_and_energy_balance(scenario):
    """Finite state, ``|p| <= theta0``, exact slip friction and clamping, energy balance."""
    P, start, torques, h = scenario
    plant = Plant(P)
    states = _run(P, start, torques, h)
    for k, s in enumerate(states):
        where = f"after step {k}: {s}"
        assert all(math.isfinite(x) for x in (s.theta, s.omega, s.p)), where
        assert abs(s.p) <= P.theta0, f"|p| > theta0 = {P.theta0!r} {where}"
        if s.mode != Mode.STICK:
            assert s.p == s.mode * P.theta0, f"slip with p != mode*theta0 {where}"
            assert abs(plant.friction_torque(s)) == P.Kr * P.theta0, f"slip friction != Kr*theta0 {where}"
    D, scale = _dissipated(P, torques, states)
    tol = ENERGY_TOL * scale
    assert np.min(D) >= -tol, f"dissipated energy {np.min(D):.3e} J < 0 (tol {tol:.1e} J)"
    drop = np.min(np.diff(D))
    assert drop >= -tol, f"dissipated energy decreases by {-drop:.3e} J in a step (tol {tol:.1e} J)"


@st.composite
def split_scenarios(draw):
    """``(params, initial state, prefix torques, prefix step, u, h, n)``."""
    P = draw(params_strategy)
    return (P, draw(initial_states(P)), draw(torque_sequences(P, 0, 20)), draw(step_strategy),
            draw(torque_levels(P)), draw(step_strategy), draw(st.integers(2, 7)))


@HYPOTHESIS
@given(split_scenarios())
# Slip(+) at p = theta0 with 1e-17 rad/s and no torque: the velocity reverses after 1.6e-19 s.
@example((DUAL, PlantState(0.0, 1e-17, DUAL.theta0, Mode.SLIP_POS), [], 1e-3, 0.0, 1e-3, 2))
# Sticking at p = theta0 at rest under exactly the breakaway torque: the exact solution stays there.
@example((AT_BREAKAWAY, PlantState(0.0, 0.0, AT_BREAKAWAY.theta0, Mode.STICK), [], 1e-2,
          AT_BREAKAWAY.breakaway_torque, 0.03924189758484536, 2))
# Undamped stick mode released at p = theta0: p = theta0*cos(w*t) touches -theta0 at t = 29.6 ms.
@example((UNDAMPED, PlantState(0.0, 0.0, UNDAMPED.theta0, Mode.STICK), [], 1e-2, 0.0, 0.03, 2))
# Stick at p = -theta0 with a tiny inward velocity under twice the breakaway torque: the breakaway
# was suppressed for the whole step (issue 15, the flaky failure of this test); it breaks away at once.
@example((UNDAMPED_SOFT, PlantState(0.0, 1e-20, -UNDAMPED_SOFT.theta0, Mode.STICK), [], 1e-2,
          -2.0 * UNDAMPED_SOFT.breakaway_torque, 1e-2, 2))
def test_one_step_equals_n_substeps(scenario):
    """The exact solution for a held torque does not depend on how the step is subdivided."""
    P, initial, prefix, h_prefix, u, h, n = scenario
    plant = Plant(P)
    start = _run(P, initial, prefix, h_prefix)[-1]
    one = plant.advance(start, u, h)
    split = start
    for _ in range(n):
        split = plant.advance(split, u, h / n)
    where = f"from {start}, u = {u!r}, h = {h!r}, n = {n}: one step {one}, {n} substeps {split}"
    assert abs(split.theta - one.theta) <= SPLIT_TOL * max(abs(one.theta), P.theta0), f"theta: {where}"
    assert abs(split.omega - one.omega) <= SPLIT_TOL * max(abs(one.omega), P.theta0 / h), f"omega: {where}"
    assert abs(split.p - one.p) <= SPLIT_TOL * P.theta0, f"p: {where}"


#: (parameters, held torques in units of the breakaway torque, h [s]); each switches >= 2 times.
FIXED_SEQUENCES = {
    "dual-mode": (PRESETS["dual-mode"], [3.0] * 20 + [-3.0] * 20 + [0.6] * 10 + [0.0] * 10, 5e-3),
    "table1": (PRESETS["table1"], [600.0] * 30 + [-600.0] * 30 + [0.0] * 10, 1e-3),
    "custom": (PlantParams(J=1e-3, B=0.5, Br=2.0, Kr=50.0, theta0=1e-5, A=0.3),
               [4.0, -4.0, 2.0, 0.9, -3.0, -3.0, 1.0, 5.0, 0.0, -5.0] * 3, 2e-2),
}


@pytest.mark.parametrize("name", list(FIXED_SEQUENCES))
def test_dissipation_matches_reference(name):
    """``D_k`` of the stepper vs the reference's integrated dissipation, to 1e-6 of max |work|."""
    P, multiples, h = FIXED_SEQUENCES[name]
    torques = [m * P.breakaway_torque for m in multiples]
    ref = simulate(P.as_dict(), torques, h)
    assert ref["switches"][-1] >= 2, f"the sequence switched only {ref['switches'][-1]} times"
    D, _ = _dissipated(P, torques, _run(P, PlantState(), torques, h))
    err = np.max(np.abs(D - ref["dissipated"]))
    assert err <= DISSIPATION_TOL * np.max(np.abs(ref["work"])), (
        f"dissipated energy differs by {err:.3e} J, max |work| {np.max(np.abs(ref['work'])):.3e} J")
