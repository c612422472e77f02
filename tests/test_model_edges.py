"""Edges of ``model/`` that the first mutation round found unpinned (issue 23, items 4-6).

* A slip-mode state with ``|p| < theta0`` (``Plant.advance`` and the plant FMU's state check both
  accept it) moving back is settled at once: it is the stick state on the boundary ``p = +-theta0``
  with the same velocity (``Plant.settle``), so slip(+) at ``p = theta0/2``, ``omega = -1e-4 rad/s``,
  ``u = 0`` sticks for the whole step: theta -1.72e-9 rad after 1 ms (Table 1), not the -8.27e-8 rad
  of 1 ms of slip. Checked against the Radau reference (``tests/reference_hybrid.py``) started in
  stick at ``p = +-theta0``, to ``THETA_TOL`` of ``theta0`` (as ``test_stepper_boundary.py``), through
  ``Plant.advance`` and through the plant FMU's state restore.
* ``LinearMode.velocity_zeros`` returns the zeros in the open interval ``(0, t_end)``: a zero exactly
  at ``t_end`` is not returned, in each of its three branches (real, critical, complex eigenvalues).
  The oscillatory zeros are checked against the closed form ``n*pi/q`` of a free damped oscillator,
  and the zeros of every branch do not depend on the scale of the motion (the mode is homogeneous).
* A stick step whose ends are inside the stick region with a breakaway between them is not taken for
  a step without an event (the velocity changes sign: ``p`` is not monotone), against the reference.
* ``LinearMode.response`` of an overdamped mode stays finite and exact over long times (against the
  eigenvalue closed form in mpmath).
* The work of locating an event is bounded: Newton's steps from the bracket end (``_bracketed_root``)
  take 15 to 33 evaluations of ``LinearMode.response`` for a whole step with one breakaway (measured
  on the cases below), bisection alone (Newton's step reversed: every step leaves the bracket) 111 to
  131. The bound is 40 per step.
"""
from __future__ import annotations

import json
import math

import mpmath as mp
import pytest

from ballscrew_cosim.model.linear import LinearMode
from ballscrew_cosim.model.params import PRESETS, PlantParams
from ballscrew_cosim.model.plant import Mode, Plant, PlantState
from tests.fmi_helpers import initialized
from tests.reference_hybrid import simulate

THETA_TOL = 1e-9  # of theta0, as test_stepper_boundary.py (achieved: below 1e-6 of it, i.e. 1e-13 rad)
H = 1e-3  # [s]
OMEGA = 1e-4  # [rad/s] the speed of the slip state moving back
TABLE1 = PRESETS["table1"]


def _inside_slip(sign: float) -> PlantState:
    """Slip(+) (sign +1) or slip(-) at ``p = sign*theta0/2``, moving back at ``OMEGA``."""
    return PlantState(0.0, -sign * OMEGA, sign * TABLE1.theta0 / 2, Mode.SLIP_POS if sign > 0 else Mode.SLIP_NEG)


def _reference(sign: float) -> dict:
    """The Radau reference over one step from the settled state: stick at ``p = sign*theta0``."""
    return simulate(TABLE1.as_dict(), [0.0], H, omega_start=-sign * OMEGA, p_start=sign * TABLE1.theta0)


@pytest.mark.parametrize("sign", [1.0, -1.0], ids=["slip+", "slip-"])
def test_a_slip_state_inside_the_stick_region_is_settled_at_once(sign):
    ref = _reference(sign)
    plant = Plant(TABLE1)
    start = _inside_slip(sign)
    assert plant.settle(start, 0.0) == PlantState(0.0, -sign * OMEGA, sign * TABLE1.theta0, Mode.STICK)
    end = plant.advance(start, 0.0, H)
    assert end.mode == Mode.STICK and ref["sticking"][-1] == 1.0 and ref["switches"][-1] == 0
    assert abs(end.theta - ref["theta"][-1]) <= THETA_TOL * TABLE1.theta0, (end, ref["theta"][-1])
    assert abs(end.p - ref["p"][-1]) <= THETA_TOL * TABLE1.theta0, (end, ref["p"][-1])
    assert end.theta == pytest.approx(-sign * 1.7234e-9, rel=1e-4)  # the value of the issue, not 1 ms of slip


@pytest.mark.parametrize("sign", [1.0, -1.0], ids=["slip+", "slip-"])
def test_the_plant_fmu_restores_such_a_state_and_settles_it_at_once(plant_file, sign):
    """The FMU's state check accepts the state (Table 1 defaults); the step from it equals
    ``Plant.advance`` exactly (the same code) and so the reference."""
    inst = initialized(plant_file, f"inside_slip_{sign:+.0f}")
    s = inst.slave
    state = json.loads(bytes(s.serializeFMUstate(s.getFMUstate())))
    start = _inside_slip(sign)
    state["state"] = [start.theta, start.omega, start.p, int(start.mode)]
    restored = s.deSerializeFMUstate(json.dumps(state).encode())
    s.setFMUstate(restored)
    s.freeFMUstate(restored)
    assert s.getBoolean([inst.vr("sticking")]) == [False]
    s.setReal([inst.vr("torque")], [0.0])
    s.doStep(0.0, H)
    theta, p = s.getReal([inst.vr("theta"), inst.vr("p")])
    assert s.getBoolean([inst.vr("sticking")]) == [True]
    assert (theta, p) == (Plant(TABLE1).advance(start, 0.0, H).theta, Plant(TABLE1).advance(start, 0.0, H).p)
    assert abs(theta - _reference(sign)["theta"][-1]) <= THETA_TOL * TABLE1.theta0
    s.terminate()
    inst.free()



def test_a_breakaway_inside_a_slightly_underdamped_step():
    """``J = 1, B = 2, Kr = 1.5`` (stick eigenvalues ``-1 +- 0.707i``: ``disc = -0.5``), stick at ``p = 0``
    thrown outward at 1e-2 rad/s, one step between the second and third velocity zeros: both ends
    inside the stick region with outward velocities, ``p`` at 3.4 ``theta0`` in between (a breakaway,
    a slip, a return: 2 switches). Against the Radau reference as above."""
    P = PlantParams(J=1.0, B=2.0, Br=0.0, Kr=1.5, A=0.0, theta0=1e-3)
    h = 7.5347  # [s] between the zeros at 5.31 and 9.76 s
    ref = simulate(P.as_dict(), [0.0], h, omega_start=1e-2, p_start=0.0)
    assert ref["switches"][-1] == 2 and ref["sticking"][-1] == 1.0
    end = Plant(P).advance(PlantState(0.0, 1e-2, 0.0, Mode.STICK), 0.0, h)
    scale = max(abs(ref["theta"][-1]), P.theta0)
    assert end.mode == Mode.STICK and abs(end.theta - ref["theta"][-1]) <= THETA_TOL * scale, (end, ref["theta"][-1])


@pytest.mark.parametrize("sign", [1.0, -1.0], ids=["+theta0", "-theta0"])
def test_a_wide_stick_region_breaks_away_on_its_boundary(sign):
    """``theta0 = 2 rad`` (above 1, which no preset has): stick on ``p = sign*theta0`` moving outward
    settles into slip there, as for a small ``theta0``."""
    plant = Plant(TABLE1.scaled(theta0=2.0 / TABLE1.theta0))
    state = PlantState(0.0, sign * 1e-3, sign * 2.0, Mode.STICK)
    assert plant.settle(state, 0.0) == PlantState(0.0, sign * 1e-3, sign * 2.0,
                                                  Mode.SLIP_POS if sign > 0 else Mode.SLIP_NEG)


# -- transition coefficients over long times ---------------------------------------------------------

@pytest.mark.parametrize("t", [3.0, 10.0, 100.0, 700.0, 1000.0])
def test_an_overdamped_mode_over_long_times(t):
    """``J = 1, c = 3, k = 1`` (eigenvalues ``(-3 +- sqrt(5))/2``) over up to 1000 s, where
    ``sinh(q*t)`` overflows although every coefficient is tiny and finite: against the eigenvalue
    closed form in 50-digit mpmath, ``y1 = (e1 - e2)/(l1 - l2)``, to 1e-12 relative (the exponent
    ``l1*t`` carries ``t*|l1|`` ulps: 4e-14 at 1000 s)."""
    with mp.workdps(50):
        l1, l2 = (-3 + mp.sqrt(5)) / 2, (-3 - mp.sqrt(5)) / 2
        e1, e2 = mp.exp(l1 * t), mp.exp(l2 * t)
        y1, dy1 = (e1 - e2) / (l1 - l2), (l1 * e1 - l2 * e2) / (l1 - l2)
        Y = ((e1 - 1) / l1 - (e2 - 1) / l2) / (l1 - l2)
        exact = [float(v) for v in (dy1 + 3 * y1, y1, -y1, dy1, Y, y1)]
    got = LinearMode(1.0, 3.0, 1.0).response(t)
    for name, value, reference in zip(got._fields, got, exact, strict=True):
        assert math.isfinite(value) and abs(value - reference) <= 1e-12 * abs(reference), name


@pytest.mark.parametrize("omega", [6.0, 6.5])
def test_a_breakaway_between_two_ends_inside_the_stick_region(omega):
    """Dual-mode, stick at ``p = 0`` thrown outward at ``omega`` [rad/s], no torque, one 10 ms step:
    ``p`` passes ``theta0`` (a breakaway, then a slip and a return to stick: 2 switches) although the
    stick solution ends inside, at 0.92 and 0.99 ``theta0`` with the velocity reversed. Against the
    Radau reference, theta to ``THETA_TOL`` of ``max(|theta|, theta0)``, p to that of ``theta0``."""
    P, h = PRESETS["dual-mode"], 1e-2
    ref = simulate(P.as_dict(), [0.0], h, omega_start=omega, p_start=0.0)
    assert ref["switches"][-1] == 2 and ref["sticking"][-1] == 1.0
    end = Plant(P).advance(PlantState(0.0, omega, 0.0, Mode.STICK), 0.0, h)
    assert end.mode == Mode.STICK
    scale = max(abs(ref["theta"][-1]), P.theta0)
    assert abs(end.theta - ref["theta"][-1]) <= THETA_TOL * scale, (end, ref["theta"][-1])
    assert abs(end.p - ref["p"][-1]) <= THETA_TOL * P.theta0, (end, ref["p"][-1])

# -- velocity zeros: the open interval ------------------------------------------------------------------

def test_a_zero_at_t_end_is_outside_the_open_interval_oscillatory():
    """``J = 1, c = 0.2, k = 4`` from ``x0 = 1, v0 = 0, f = 0``: ``v = -(k/q)*exp(s*t)*sin(q*t)``, zeros
    at ``n*pi/q`` with ``q = sqrt(k/J - (c/(2J))**2)`` (to 1e-12 relative). With ``t_end`` on the second
    zero (the very float the function returns for it) only the first is returned; on the first, none."""
    mode = LinearMode(1.0, 0.2, 4.0)
    q = math.sqrt(4.0 - 0.1 ** 2)
    zeros = mode.velocity_zeros(1.0, 0.0, 0.0, 10.0)
    assert len(zeros) == math.floor(10.0 * q / math.pi)
    for n, z in enumerate(zeros, 1):
        assert z == pytest.approx(n * math.pi / q, rel=1e-12)
    assert mode.velocity_zeros(1.0, 0.0, 0.0, zeros[1]) == [zeros[0]]
    assert mode.velocity_zeros(1.0, 0.0, 0.0, zeros[0]) == []
    assert mode.velocity_zeros(1.0, 0.0, 0.0, math.nextafter(zeros[1], math.inf)) == zeros[:2]


def test_a_slow_oscillation_over_a_long_window_keeps_every_zero():
    """``J = 1, c = 0, k = 1e-6``: ``q = 1e-3`` 1/s, zeros of ``v = cos(q*t)`` from ``x0 = 0, v0 = 1``
    at ``(n - 1/2)*pi/q``: three in 1e4 s (to 1e-12 relative)."""
    zeros = LinearMode(1.0, 0.0, 1e-6).velocity_zeros(0.0, 1.0, 0.0, 1e4)
    assert zeros == pytest.approx([(n - 0.5) * math.pi / 1e-3 for n in (1, 2, 3)], rel=1e-12)


@pytest.mark.parametrize("c, k", [(3.0, 1.0), (2.0, 1.0)], ids=["real", "critical"])
def test_a_zero_at_t_end_is_outside_the_open_interval_non_oscillatory(c, k):
    """From ``x0 = 1, v0 = 1`` under ``f = -3`` the velocity turns once (real or double eigenvalue);
    with ``t_end`` on that zero nothing is returned, just after it the zero."""
    mode = LinearMode(1.0, c, k)
    (zero,) = mode.velocity_zeros(1.0, 1.0, -3.0, 10.0)
    r = mode.response(zero)
    assert abs(r.vx * 1.0 + r.vv * 1.0 + r.vf * -3.0) <= 1e-12  # it is a zero of the velocity
    assert mode.velocity_zeros(1.0, 1.0, -3.0, zero) == []
    assert mode.velocity_zeros(1.0, 1.0, -3.0, math.nextafter(zero, math.inf)) == [zero]



def test_a_zero_that_rounds_to_the_start_is_outside_the_open_interval():
    """``J = 1, c = 3, k = 1`` (eigenvalue gap ``sqrt(5)``), ``x0 = 0``, ``f`` chosen so that
    ``alpha = 1``: the zero is at ``log1p(-v0)/sqrt(5)``, ``-v0/sqrt(5)`` to 1e-12 for a tiny ``v0``.
    At ``v0 = -1e-300`` it is returned; at ``v0 = -5e-324`` it rounds to ``t = 0``: not in ``(0, t_end)``."""
    mode = LinearMode(1.0, 3.0, 1.0)
    gap = mode.lam1 - mode.lam2
    (zero,) = mode.velocity_zeros(0.0, -1e-300, gap + mode.lam1 * 1e-300, 10.0)
    assert zero == pytest.approx(1e-300 / math.sqrt(5.0), rel=1e-12)
    assert mode.velocity_zeros(0.0, -5e-324, gap + mode.lam1 * 5e-324, 10.0) == []


@pytest.mark.parametrize("c, k", [(2.0, 1.0), (1e-9, 1.0)], ids=["critical", "complex, short window"])
def test_a_motion_at_rest_has_no_zero(c, k):
    """At rest at the equilibrium (``x0 = f/k``, ``v0 = 0``) the velocity is zero throughout: no sign
    change, in the branch of ``velocity_zeros`` that solves ``(alpha + beta*t) = 0`` (here ``beta = 0``)."""
    mode = LinearMode(1.0, c, k)
    t_end = 10.0 if c == 2.0 else 1e-7  # the complex mode over q*t_end <= 1e-6 takes the same branch
    assert mode.velocity_zeros(0.0, 0.0, 0.0, t_end) == []
    assert mode.velocity_zeros(0.5, 0.0, 0.5 * k, t_end) == []


@pytest.mark.parametrize("c, k", [(3.0, 1.0), (2.0, 1.0), (0.2, 4.0)], ids=["real", "critical", "complex"])
@pytest.mark.parametrize("scale", [2.0 ** -900, 2.0 ** -500, 2.0 ** 500, 2.0 ** 900])
def test_the_zeros_do_not_depend_on_the_scale_of_the_motion(c, k, scale):
    """The mode is linear and homogeneous in ``(x0, v0, f)``: scaling all three by a power of two
    scales every intermediate exactly, so the zeros are bit-identical (a product of two tiny values
    that underflows, in place of their ratio, would lose them)."""
    mode = LinearMode(1.0, c, k)
    for x0, v0, f in [(1.0, 1.0, -3.0), (0.0, 1.0, 0.0), (1.0, 0.0, 0.0), (-0.5, 2.0, 1.0)]:
        zeros = mode.velocity_zeros(x0, v0, f, 10.0)
        assert mode.velocity_zeros(scale * x0, scale * v0, scale * f, 10.0) == zeros

# -- the work of locating an event ----------------------------------------------------------------------

MAX_RESPONSES = 40  # per step with one breakaway (measured 15..33; 111..131 with bisection alone)


@pytest.mark.parametrize("preset, h, p0", [
    ("table1", 1.0, 0.99), ("dual-mode", 1e-3, 0.99), ("dual-mode", 1e-2, 0.99),
    ("dual-mode", 1.0, 0.0), ("dual-mode", 1.0, 0.5), ("dual-mode", 1.0, 0.99),
])
def test_a_breakaway_is_located_in_a_bounded_number_of_evaluations(monkeypatch, preset, h, p0):
    """Stick at rest at ``p0*theta0`` under twice the breakaway torque: one switch (to slip(+)) in
    the step, found with at most ``MAX_RESPONSES`` transition evaluations for the whole step."""
    P = PRESETS[preset]
    calls = []
    response = LinearMode.response

    def counted(self: LinearMode, t: float):
        calls.append(t)
        return response(self, t)

    monkeypatch.setattr(LinearMode, "response", counted)
    end = Plant(P).advance(PlantState(0.0, 0.0, p0 * P.theta0, Mode.STICK), 2.0 * P.breakaway_torque, h)
    assert end.mode == Mode.SLIP_POS and end.p == P.theta0
    assert len(calls) <= MAX_RESPONSES, f"{len(calls)} evaluations of LinearMode.response for one breakaway"
