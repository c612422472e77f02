"""The controller law's defaults and its start-value check (survivors of ``make mutate``, issue 23).

``ControllerParams()`` is PI+AFF with ``Gamma = 0`` and ``Controller(params)`` starts at ``psi = 0``:
with both defaults the law is the plain PI law ``u = Kc*e + I/tau``, ``I += h*e`` (Eq. 6, 7, backward
rectangle as in ``test_controller_rule.py``) and ``psi`` never moves. Hand values on the two steps of
``test_controller_rule.py`` (Kc = 125, tau = 0.05 by default, h = 0.1): step 1, e = 0.75, I = 0.075,
u = 93.75 + 1.5 = 95.25; step 2, e = -0.5, I = 0.025, u = -62.5 + 0.5 = -62; to 1e-12 relative.
A non-finite start ``psi`` and a negative ``Gamma`` are refused by name; the gains are frozen.
"""
import dataclasses
import math

import pytest

from ballscrew_cosim.model.control import Controller, ControllerMode, ControllerParams, Reference

H = 0.1
STEPS = [(Reference(1.0, 2.0, 3.0), 0.25, 0.075, 95.25), (Reference(0.5, -1.0, 4.0), 1.0, 0.025, -62.0)]


def test_the_defaults_are_the_pi_law_with_no_adaptation():
    params = ControllerParams()
    assert params.mode == ControllerMode.PI_AFF
    law = Controller(params)
    for ref, theta, integral, torque in STEPS:
        law.advance(ref, theta, H)
        assert law.state.psi == (0.0, 0.0, 0.0, 0.0)
        assert law.state.integral == pytest.approx(integral, rel=1e-12)
        assert law.torque(ref, theta) == pytest.approx(torque, rel=1e-12)


@pytest.mark.parametrize("i", range(4))
@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_a_non_finite_start_psi_is_refused_by_name(i, value):
    psi0 = tuple(value if j == i else 0.0 for j in range(4))
    with pytest.raises(ValueError, match=f"w{i} start = {value!r} is not finite"):
        Controller(ControllerParams(), psi0)


@pytest.mark.parametrize("i", range(4))
def test_a_negative_gain_of_the_adaptation_is_refused_by_name(i):
    gamma = tuple(-1.0 if j == i else 0.0 for j in range(4))
    with pytest.raises(ValueError, match=f"gamma{i} = -1.0 is out of range"):
        ControllerParams(gamma=gamma)


def test_the_gains_are_immutable_and_hashable():
    """Frozen: a law's gains cannot change under it (and the gains can key a cache)."""
    params = ControllerParams()
    with pytest.raises(dataclasses.FrozenInstanceError):
        params.Kc = 1.0
    assert hash(params) == hash(ControllerParams())
