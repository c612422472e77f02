"""The exact derivatives of the ``quintic`` and ``sine`` reference trajectories (``model/trajectories.py``).

Two checks per trajectory:

* analytic values at chosen points (hand-computed from the formulas in the module docstring: the
  minimum-jerk polynomial ``x = A*s^3*(10 - 15 s + 6 s^2)``, ``s = (t - t_start)/T``, and
  ``x = A*sin(w*(t - t_start))``, ``w = 2*pi*f``), also before the start and after the end;
* central finite differences of ``x`` (against ``v``) and of ``v`` (against ``a``) at interior points,
  with the tolerance derived from the difference step ``d``: Taylor's remainder bounds the truncation
  error of ``(f(t+d) - f(t-d))/(2d)`` by ``d^2/6*max|f'''|`` over ``[t-d, t+d]``, and rounding adds at
  most ``eps*(max|f| + |t|*max|f'|)/d`` (the two values of ``f`` and the representation of ``t +- d``).
  The maxima are the exact ones of each formula (quintic: ``|x'''| <= 60 A/T^3``, ``|x''''| <=
  360 A/T^4``; sine: ``|x'''| <= A w^3``, ``|x''''| <= A w^4``), so the bound is rigorous, and ``d`` is
  chosen so that it is about 1e-7 of the derivative's size: a wrong factor, sign or power in ``v`` or
  ``a`` misses it by orders of magnitude.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from ballscrew_cosim.model.trajectories import Quintic, Sine, make_profile

EPS = np.finfo(float).eps
A, T, T0 = 400e-9, 1.3, 0.25  # amplitude [m], move time / period [s], start time [s]
W = 2.0 * math.pi / T  # [rad/s] sine with period T


def _bound(d: float, third: float, f_max: float, df_max: float, t: float) -> float:
    """Truncation plus rounding bound of the central difference of ``f`` with step ``d``."""
    return d * d / 6.0 * third + EPS * (f_max + abs(t) * df_max) / d


# -- analytic values ---------------------------------------------------------------------------------
@pytest.mark.parametrize("s, expected", [
    (-0.5, (0.0, 0.0, 0.0)),  # before the start: at rest at 0
    (0.0, (0.0, 0.0, 0.0)),
    (0.25, (A * 6.625 / 64.0, A * 30.0 * 9.0 / 256.0 / T, A * 60.0 * 0.25 * 0.75 * 0.5 / T**2)),
    (0.5, (A / 2.0, A * 30.0 / 16.0 / T, 0.0)),
    (0.75, (A * (1.0 - 6.625 / 64.0), A * 30.0 * 9.0 / 256.0 / T, -A * 60.0 * 0.25 * 0.75 * 0.5 / T**2)),
    (1.0, (A, 0.0, 0.0)),
    (2.0, (A, 0.0, 0.0)),  # held at the end
])
def test_quintic_analytic_values(s, expected):
    x, v, a = Quintic(A, T, T0).evaluate(T0 + s * T)
    np.testing.assert_allclose((x, v, a), expected, rtol=1e-14, atol=1e-14 * A / T**2)


@pytest.mark.parametrize("fraction, expected", [
    (-0.1, (0.0, 0.0, 0.0)),  # before the start: 0
    (0.0, (0.0, A * W, 0.0)),  # starts moving
    (0.125, (A / math.sqrt(2.0), A * W / math.sqrt(2.0), -A * W * W / math.sqrt(2.0))),
    (0.25, (A, 0.0, -A * W * W)),
    (0.5, (0.0, -A * W, 0.0)),
    (0.75, (-A, 0.0, A * W * W)),
])
def test_sine_analytic_values(fraction, expected):
    x, v, a = Sine(A, 1.0 / T, T0).evaluate(T0 + fraction * T)
    # the phase 2*pi*f*(t - t_start) carries a rounding of a few eps of 2*pi: absolute tolerances
    scale = np.array([A, A * W, A * W * W])
    assert np.all(np.abs(np.array((x, v, a)) - expected) <= 1e-14 * scale), (x, v, a)


def test_make_profile_builds_the_same_trajectories():
    """The controller FMU's parameters (time_scale = move time / period, t_start) give these objects."""
    assert make_profile("quintic", A, T, t_start=T0) == Quintic(A, T, T0)
    assert make_profile("sine", A, T, t_start=T0) == Sine(A, 1.0 / T, T0)


# -- central finite differences ------------------------------------------------------------------------
#: (profile, max|x|, max|v|, max|a|, max|x'''|, max|x''''|), exact for each formula (quintic: max|v| at
#: s = 1/2; max|a| = 60 A/T^2 * max|s(1-s)(1-2s)| = 60 A/T^2/(6*sqrt(3)) at s = 1/2 -+ 1/(2*sqrt(3))).
_QUINTIC = (Quintic(A, T, T0), A, A * 1.875 / T, A * 10.0 / math.sqrt(3.0) / T**2, 60.0 * A / T**3, 360.0 * A / T**4)
_SINE = (Sine(A, 1.0 / T, T0), A, A * W, A * W**2, A * W**3, A * W**4)


@pytest.mark.parametrize("case", [_QUINTIC, _SINE], ids=["quintic", "sine"])
def test_derivatives_against_central_differences(case):
    profile, x_max, v_max, a_max, third, fourth = case
    d = 1e-4 * T  # truncation d^2/6*x''' ~ 1e-7 of max|v|, rounding eps*A/d ~ 1e-11 of it
    for t in T0 + np.linspace(0.01, 0.99, 197) * T:  # interior: the quintic's x''' jumps at both ends
        x_plus, v_plus, _ = profile.evaluate(t + d)
        x_minus, v_minus, _ = profile.evaluate(t - d)
        _, v, a = profile.evaluate(t)
        bound_v, bound_a = _bound(d, third, x_max, v_max, t), _bound(d, fourth, v_max, a_max, t)
        err_v, err_a = abs((x_plus - x_minus) / (2 * d) - v), abs((v_plus - v_minus) / (2 * d) - a)
        assert err_v <= bound_v, (t, err_v, bound_v)
        assert err_a <= bound_a, (t, err_a, bound_a)
    # the bounds are tight: about 1e-7 of the derivative's size
    t_end = T0 + T
    assert _bound(d, third, x_max, v_max, t_end) <= 2e-7 * v_max
    assert _bound(d, fourth, v_max, a_max, t_end) <= 2e-7 * a_max
