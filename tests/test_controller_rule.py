"""The controller's discrete rule pinned by a hand-computed two-step sequence (Eq. 6-10).

The documented rule (``model/control.py``): over a step ``h`` the integral and the adaptation are
advanced by the backward rectangle rule on the sample at the END of the step, with the held angle,
``I += h*e(t+h)``, ``psi += h*Gamma*phi(t+h)*e(t+h)``; the torque at a communication point is
``u = Kc*e + I/tau + w0*theta_d + w1*theta_d' + w2*theta_d'' + w3*v_c``. The other tests compare the
FMU with the same model code, so a change of rule (forward rectangle, trapezoid) passes them; this
test fails on it.

Numbers (worked by hand): Kc = 2, tau = 0.5, Gamma = diag(1, 2, 3, 4), v_c = 1.5,
psi0 = (0.1, 0.2, 0.3, 0.4), h = 0.1.

* step 1, reference at its end (1, 2, 3), held angle 0.25: e = 0.75, I = 0.075,
  psi = (0.175, 0.5, 0.975, 0.85); u = 1.5 + 0.15 + 5.375 = 7.025;
* step 2, reference (0.5, -1, 4), held angle 1: e = -0.5, I = 0.025, psi = (0.15, 0.6, 0.375, 0.55);
  u = -1 + 0.05 + 1.8 = 0.85.

PI+FF: the same integral, psi fixed at psi0; PI: psi = 0. Tolerance 1e-12 relative (decimal inputs
are not exact binary fractions; measured error at most a few ulps).
"""
import pytest

from ballscrew_cosim.model.control import Controller, ControllerMode, ControllerParams, Reference

H = 0.1
STEPS = [(Reference(1.0, 2.0, 3.0), 0.25), (Reference(0.5, -1.0, 4.0), 1.0)]
PSI0 = (0.1, 0.2, 0.3, 0.4)


def _run(mode: ControllerMode):
    law = Controller(ControllerParams(mode, Kc=2.0, tau=0.5, gamma=(1.0, 2.0, 3.0, 4.0), v_c=1.5), PSI0)
    out = []
    for ref, theta in STEPS:
        law.advance(ref, theta, H)
        out.append((law.state.integral, law.state.psi, law.torque(ref, theta)))
    return out


def test_adaptive_two_steps_by_hand():
    (i1, psi1, u1), (i2, psi2, u2) = _run(ControllerMode.PI_AFF)
    assert i1 == pytest.approx(0.075, rel=1e-12) and i2 == pytest.approx(0.025, rel=1e-12)
    assert psi1 == pytest.approx((0.175, 0.5, 0.975, 0.85), rel=1e-12)
    assert psi2 == pytest.approx((0.15, 0.6, 0.375, 0.55), rel=1e-12)
    assert u1 == pytest.approx(7.025, rel=1e-12) and u2 == pytest.approx(0.85, rel=1e-12)


def test_fixed_feedforward_two_steps_by_hand():
    (i1, psi1, u1), (i2, psi2, u2) = _run(ControllerMode.PI_FF)
    assert (i1, i2) == pytest.approx((0.075, 0.025), rel=1e-12)
    assert psi1 == psi2 == PSI0
    # u = Kc*e + I/tau + psi0 . (theta_d, theta_d', theta_d'', v_c)
    assert u1 == pytest.approx(1.5 + 0.15 + (0.1 * 1 + 0.2 * 2 + 0.3 * 3 + 0.4 * 1.5), rel=1e-12)
    assert u2 == pytest.approx(-1.0 + 0.05 + (0.1 * 0.5 - 0.2 * 1 + 0.3 * 4 + 0.4 * 1.5), rel=1e-12)


def test_pi_two_steps_by_hand():
    (i1, psi1, u1), (i2, psi2, u2) = _run(ControllerMode.PI)
    assert psi1 == psi2 == (0.0, 0.0, 0.0, 0.0)
    assert (u1, u2) == pytest.approx((1.5 + 0.15, -1.0 + 0.05), rel=1e-12)
